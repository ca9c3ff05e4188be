//! Criterion benches of the classifiers' inputs: TBR frames (1 and 2 threads) and ROI features
//! on a seeded synthetic 240 x 180 stream of 10 M events.
//!
//! `cargo bench --bench features` (all), `cargo bench --bench features -- tbr/1t` (one case).
//! Throughput is in events.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dmt22_benches::synthetic;
use dmt22_core::Events;
use dmt22_core::features::roi::roi;
use dmt22_core::features::tbr::tbr_threads;
use dmt22_core::features::{RoiConfig, TbrConfig};

fn features(c: &mut Criterion) {
    let n = 10_000_000usize;
    let s = synthetic(n, 240, 180, 7);
    let events = Events::new(&s.x, &s.y, &s.t, &s.p, 240, 180).unwrap();
    let mut group = c.benchmark_group("features");
    group.sample_size(10);
    group.throughput(Throughput::Elements(n as u64));
    for threads in [1usize, 2] {
        group.bench_function(format!("tbr/{threads}t"), |b| {
            b.iter(|| tbr_threads(black_box(events), TbrConfig::default(), threads).unwrap())
        });
    }
    group.bench_function("roi/1t", |b| b.iter(|| roi(black_box(events), RoiConfig::default()).unwrap()));
    group.finish();
}

criterion_group!(benches, features);
criterion_main!(benches);
