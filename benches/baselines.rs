//! Criterion benches of the baseline denoisers (STCF, BAF, DWF, FWF; defaults) beside the paper's chain, and of
//! MESR, on the seeded synthetic 240 x 180 streams of `filters.rs`. One thread each.
//!
//! `cargo bench --bench baselines`. Throughput is in events per CPU-second of the benchmark's
//! thread (`CLOCK_THREAD_CPUTIME_ID`), not per wall-second: on a shared machine the wall clock
//! counts the time other processes hold the core, the CPU clock does not (much). The target
//! (docs/design.md, Performance targets) is >= 100 M/s of every baseline, on one thread.

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dmt22_benches::each_chain_stream;
use dmt22_core::filters::baselines::{BaselineConfig, DwfConfig, StcfConfig, baseline_mask};
use dmt22_core::filters::{FilterConfig, keep_mask};

/// CPU time of the calling thread, as a criterion measurement (formatted as durations).
struct ThreadCpu;

fn thread_cpu_now() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer; the clock id is a
    // constant Linux supports.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

impl Measurement for ThreadCpu {
    type Intermediate = Duration;
    type Value = Duration;
    fn start(&self) -> Duration {
        thread_cpu_now()
    }
    fn end(&self, start: Duration) -> Duration {
        thread_cpu_now().saturating_sub(start)
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, value: &Duration) -> f64 {
        value.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        static WALL: WallTime = WallTime;
        WALL.formatter()
    }
}

fn baselines(c: &mut Criterion<ThreadCpu>) {
    let mut group = c.benchmark_group("baselines");
    group.sample_size(10);
    each_chain_stream(&mut group, |group, n, _, events| {
        group.bench_with_input(BenchmarkId::new("chain/keep_mask/1t", n), &events, |b, e| {
            b.iter(|| keep_mask(black_box(*e), FilterConfig::default(), 1).unwrap())
        });
        let methods = [
            ("stcf", BaselineConfig::Stcf(StcfConfig::default())),
            ("baf", BaselineConfig::Stcf(StcfConfig { k: 1, dt_us: 30_000 })),
            ("dwf", BaselineConfig::Dwf(DwfConfig::default())),
            ("fwf", BaselineConfig::Dwf(DwfConfig { double_window: false, ..DwfConfig::default() })),
        ];
        for (name, config) in methods {
            group.bench_with_input(BenchmarkId::new(format!("{name}/keep_mask/1t"), n), &events, |b, e| {
                b.iter(|| baseline_mask(black_box(*e), config.clone()).unwrap())
            });
        }
        group.bench_with_input(BenchmarkId::new("mesr/30k", n), &events, |b, e| {
            b.iter(|| dmt22_core::metrics::esr_packets(black_box(*e), 30_000))
        });
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = baselines
}
criterion_main!(benches);
