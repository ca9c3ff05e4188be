//! Criterion benches of the filter chain on seeded synthetic 240 x 180 streams, and (group
//! `scale`) on a 1280 x 720 stream at s = 4 and s = 1.
//!
//! `cargo bench` (all), `cargo bench -- chain/apply` (one group). Throughput is in events.
//! Where the CPU has AVX-512 or AVX2 the chain's lean loop runs eight events at a time;
//! `DMT22_KERNEL=portable cargo bench ...` times the portable loop that other CPUs run
//! (`avx2`, `avx512`: those kernels).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dmt22_benches::{each_chain_stream, synthetic};
use dmt22_core::Events;
use dmt22_core::filters::{FilterConfig, apply, keep_mask};

fn chain(c: &mut Criterion) {
    let mut group = c.benchmark_group("chain");
    group.sample_size(10);
    each_chain_stream(&mut group, |group, n, s, events| {
        for threads in [1usize, 2] {
            group.bench_with_input(BenchmarkId::new(format!("apply/{threads}t"), n), &events, |b, e| {
                b.iter(|| apply(black_box(*e), FilterConfig::default(), threads).unwrap())
            });
            group.bench_with_input(BenchmarkId::new(format!("keep_mask/{threads}t"), n), &events, |b, e| {
                b.iter(|| keep_mask(black_box(*e), FilterConfig::default(), threads).unwrap())
            });
        }
        group.bench_with_input(BenchmarkId::new("validate", n), s, |b, s| {
            b.iter(|| Events::new(&s.x, &s.y, &s.t, &s.p, 240, 180).unwrap().len())
        });
        let literal = FilterConfig {
            hot_pixel_rule: dmt22_core::filters::HotPixelRule::PaperLiteral,
            ..Default::default()
        };
        group.bench_with_input(BenchmarkId::new("apply-literal/1t", n), &events, |b, e| {
            b.iter(|| apply(black_box(*e), literal.clone(), 1).unwrap())
        });
        let polarity = FilterConfig { polarity: true, ..Default::default() };
        group.bench_with_input(BenchmarkId::new("apply-polarity/1t", n), &events, |b, e| {
            b.iter(|| apply(black_box(*e), polarity.clone(), 1).unwrap())
        });
    });
    group.finish();
}

/// Cost as the state grows: a 1280 x 720 stream at s = 1 (921,600 cells, 14.7 MB of state, out
/// of L2) beside the 240 x 180 stream at s = 4 (2,700 cells, in L1).
fn scale(c: &mut Criterion) {
    let mut group = c.benchmark_group("scale");
    group.sample_size(10);
    let n = 4_000_000usize;
    for (w, h, s) in [(240u16, 180u16, 4u32), (1280, 720, 4), (1280, 720, 1)] {
        let st = synthetic(n, w, h, 11);
        let events = Events::new(&st.x, &st.y, &st.t, &st.p, w.into(), h.into()).unwrap();
        let config = FilterConfig { subsample: s, ..Default::default() };
        group.throughput(Throughput::Elements(n as u64));
        for threads in [1usize, 2] {
            let id = BenchmarkId::new(format!("apply/{w}x{h}/s{s}"), format!("{threads}t"));
            group.bench_with_input(id, &events, |b, e| {
                b.iter(|| apply(black_box(*e), config.clone(), threads).unwrap())
            });
        }
        let id = BenchmarkId::new(format!("keep_mask/{w}x{h}/s{s}"), "1t");
        group.bench_with_input(id, &events, |b, e| {
            b.iter(|| keep_mask(black_box(*e), config.clone(), 1).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, chain, scale);
criterion_main!(benches);
