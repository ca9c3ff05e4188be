//! Bare filter loops, outside the chain, to show what bounds the kernel: the default chain
//! (s = 4, dt_ba 1500 us, dt_refr 10 us, same-pixel rule) written four ways, each into a reused
//! mask (no fresh pages), on a seeded 10 M-event 240 x 180 stream.
//!
//! `cargo bench --bench kernel_variants`. `cell16`: the 16-byte cell, four tests (what numba's
//! loop does); `forward`: the previous cell's state forwarded in registers and one range test
//! (the core's scalar keep-only loop; on CPUs with AVX-512 the core runs
//! `filters/kernel/avx512.rs` instead); `forward+block-check`: the same after a separate check
//! of each 16 Ki-event block; `forward+inline-check`: the checks folded into the loop (the
//! core's way).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dmt22_benches::{Stream, synthetic};

#[derive(Clone, Copy)]
struct Cell {
    t: i64,
    xy: u32,
}

const UNSEEN: Cell = Cell { t: 0, xy: u32::MAX };
const SHIFT: u32 = 2;
const CELLS_W: usize = 60;
const CELLS: usize = 60 * 45;
const BA: u64 = 1500;
const REFR: u64 = 10;

fn cell16(s: &Stream, out: &mut [bool]) -> usize {
    let mut cells = vec![UNSEEN; CELLS];
    let mut kept = 0;
    for (i, o) in out.iter_mut().enumerate().take(s.t.len()) {
        let (x, y, t) = (s.x[i], s.y[i], s.t[i]);
        let ci = ((y as usize) >> SHIFT) * CELLS_W + ((x as usize) >> SHIFT);
        let c = cells[ci];
        let xy = (x as u32) << 16 | y as u32;
        let gap = (t as u64).wrapping_sub(c.t as u64);
        let keep = (c.xy != u32::MAX) & (gap < BA) & (c.xy != xy) & (gap > REFR);
        cells[ci] = Cell { t, xy };
        *o = keep;
        kept += keep as usize;
    }
    kept
}

/// The forwarded loop over one stretch; `check` folds the checks in. Returns (kept, bad).
fn forward_on(
    cells: &mut [Cell],
    (x, y, t): (&[u16], &[u16], &[i64]),
    out: &mut [bool],
    last: &mut (usize, Cell),
    check: bool,
) -> (usize, bool) {
    let (mut kept, mut bad, mut before) = (0, false, t.first().copied().unwrap_or(0));
    for (((&xi, &yi), &ti), o) in x.iter().zip(y).zip(t).zip(out.iter_mut()) {
        let mut ci = ((yi as usize) >> SHIFT) * CELLS_W + ((xi as usize) >> SHIFT);
        if check {
            bad |= (xi >= 240) | (yi >= 180) | (ti < before);
            before = ti;
            ci = ci.min(CELLS - 1);
        }
        let loaded = cells[ci];
        let c = if ci == last.0 { last.1 } else { loaded };
        let now = Cell { t: ti, xy: (xi as u32) << 16 | yi as u32 };
        cells[ci] = now;
        *last = (ci, now);
        let gap = (ti as u64).wrapping_sub(c.t as u64);
        let keep =
            (c.xy != u32::MAX) & (gap.wrapping_sub(REFR + 1) <= BA - 1 - (REFR + 1)) & (c.xy != now.xy);
        *o = keep;
        kept += keep as usize;
    }
    (kept, bad)
}

fn forward(s: &Stream, out: &mut [bool], block_check: bool, inline_check: bool) -> usize {
    let mut cells = vec![UNSEEN; CELLS];
    let mut last = (usize::MAX, UNSEEN);
    let (n, mut kept, mut start) = (s.t.len(), 0, 0);
    while start < n {
        let end = (start + (1 << 14)).min(n);
        let (x, y, t) = (&s.x[start..end], &s.y[start..end], &s.t[start..end]);
        if block_check {
            let mx = x.iter().fold(0u16, |m, &v| m.max(v));
            let my = y.iter().fold(0u16, |m, &v| m.max(v));
            let down = t.windows(2).fold(0i64, |acc, w| acc | w[1].wrapping_sub(w[0]) | (w[1] & !w[0]));
            assert!(mx < 240 && my < 180 && down >= 0);
        }
        let (k, bad) = forward_on(&mut cells, (x, y, t), &mut out[start..end], &mut last, inline_check);
        assert!(!bad);
        kept += k;
        start = end;
    }
    kept
}

fn variants(c: &mut Criterion) {
    let n = 10_000_000usize;
    let s = synthetic(n, 240, 180, 7);
    let mut out = vec![false; n];
    let expected = cell16(&s, &mut out);
    let mut group = c.benchmark_group("kernel_variants");
    group.sample_size(10);
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("cell16", |b| b.iter(|| cell16(black_box(&s), &mut out)));
    let cases = [
        ("forward", false, false),
        ("forward+block-check", true, false),
        ("forward+inline-check", false, true),
    ];
    for (name, block, inline) in cases {
        assert_eq!(forward(&s, &mut out, block, inline), expected, "{name}");
        group.bench_function(name, |b| b.iter(|| forward(black_box(&s), &mut out, block, inline)));
    }
    group.finish();
}

criterion_group!(benches, variants);
criterion_main!(benches);
