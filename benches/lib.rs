//! Seeded synthetic event streams for the criterion benches (no data files, no downloads).

use criterion::measurement::Measurement;
use criterion::{BenchmarkGroup, Throughput};
use dmt22_core::Events;

/// Owned columns of a stream.
pub struct Stream {
    pub x: Vec<u16>,
    pub y: Vec<u16>,
    pub t: Vec<i64>,
    pub p: Vec<bool>,
}

/// A `width` x `height` stream of `n` events at about 1 event per microsecond: 55 % from a
/// moving 40-pixel blob (a hand), 40 % uniform background noise, 5 % from four hot pixels.
/// Deterministic for a seed (xorshift64*).
pub fn synthetic(n: usize, width: u16, height: u16, seed: u64) -> Stream {
    let mut state = seed.max(1);
    let mut next = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_F491_4F6C_DD1D)
    };
    let hot = [(13u16, 17u16), (200, 40), (77, 150), (120, 90)];
    let mut s = Stream {
        x: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        t: Vec::with_capacity(n),
        p: Vec::with_capacity(n),
    };
    let mut t = 0i64;
    for i in 0..n {
        let r = next();
        t += (r >> 62) as i64; // 0..3 us, ties included
        let kind = (r >> 32) % 100;
        let (x, y) = if kind < 55 {
            // blob centre moves on a slow ellipse, period ~ 2 M events
            let phase = i as f64 * 3.0e-6;
            let cx = f64::from(width) * (0.5 + 0.3 * phase.cos());
            let cy = f64::from(height) * (0.5 + 0.3 * phase.sin());
            let dx = ((r >> 8) % 41) as f64 - 20.0;
            let dy = ((r >> 16) % 41) as f64 - 20.0;
            (
                (cx + dx).clamp(0.0, f64::from(width - 1)) as u16,
                (cy + dy).clamp(0.0, f64::from(height - 1)) as u16,
            )
        } else if kind < 95 {
            (((r >> 8) % u64::from(width)) as u16, ((r >> 24) % u64::from(height)) as u16)
        } else {
            hot[(r % 4) as usize]
        };
        s.x.push(x);
        s.y.push(y);
        s.t.push(t);
        s.p.push(r & 1 == 1);
    }
    s
}

/// For each chain-bench size (1 M and 10 M events): the seeded 240 x 180 stream (seed 7), set
/// as `group`'s throughput, then handed to `bench` with its size, its columns and its checked
/// events.
pub fn each_chain_stream<'a, M: Measurement>(
    group: &mut BenchmarkGroup<'a, M>,
    mut bench: impl FnMut(&mut BenchmarkGroup<'a, M>, usize, &Stream, Events<'_>),
) {
    for n in [1_000_000usize, 10_000_000] {
        let s = synthetic(n, 240, 180, 7);
        let events = Events::new(&s.x, &s.y, &s.t, &s.p, 240, 180).unwrap();
        group.throughput(Throughput::Elements(n as u64));
        bench(group, n, &s, events);
    }
}
