//! Criterion benches of the filter chain on seeded synthetic 240 x 180 streams.
//!
//! `cargo bench` (all), `cargo bench -- chain/apply` (one group). Throughput is in events.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dmt22_benches::synthetic;
use dmt22_core::Events;
use dmt22_core::filters::{FilterConfig, apply, keep_mask};

fn chain(c: &mut Criterion) {
    let mut group = c.benchmark_group("chain");
    group.sample_size(10);
    for n in [1_000_000usize, 10_000_000] {
        let s = synthetic(n, 240, 180, 7);
        let events = Events::new(&s.x, &s.y, &s.t, &s.p, 240, 180).unwrap();
        group.throughput(Throughput::Elements(n as u64));
        for threads in [1usize, 2] {
            group.bench_with_input(BenchmarkId::new(format!("apply/{threads}t"), n), &events, |b, e| {
                b.iter(|| apply(black_box(*e), FilterConfig::default(), threads).unwrap())
            });
            group.bench_with_input(BenchmarkId::new(format!("keep_mask/{threads}t"), n), &events, |b, e| {
                b.iter(|| keep_mask(black_box(*e), FilterConfig::default(), threads).unwrap())
            });
        }
        group.bench_with_input(BenchmarkId::new("validate", n), &s, |b, s| {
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
    }
    group.finish();
}

criterion_group!(benches, chain);
criterion_main!(benches);
