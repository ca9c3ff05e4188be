//! The lean filter loop (`kernel::run_keep`: no statistics, no polarity filter) eight events at
//! a time with AVX2, for x86-64 CPUs without AVX-512 (checked at run time; `DMT22_KERNEL`
//! forces a loop, for benchmarks and tests). Same decisions, cell states, outputs and fix-ups as
//! the portable loop, which `kernel.rs` tests it against.
//!
//! Per vector of eight events:
//! - the cell indices in 32-bit lanes, clamped into the grid (so no gather or store can leave
//!   it, whatever the input);
//! - each cell's state before the vector by three gathers (the eight `xy`, the `t` of lanes 0-3
//!   and of lanes 4-7 of the 16-byte cells);
//! - an event whose cell an earlier event of the same vector hit takes that event's time and
//!   pixel instead: AVX2 has no conflict detection, so each lane is compared with the lanes
//!   one to seven before it (seven permutes and compares, independent of each other), the
//!   latest match is kept by a maximum, and permutes fetch its `t` and `xy`;
//! - the decisions as one 8-bit mask, by the folded range test of [`KeepRule`] (an unsigned
//!   64-bit compare made signed by flipping the sign bits);
//! - the new states as eight 16-byte stores (`t`, `xy` and zero padding) in lane order, so
//!   where lanes share a cell the latest is written last;
//! - the decisions written as eight bools (one 8-byte store from a table), or the kept events
//!   packed into the next output slots by table-driven shuffles (`vpshufb` for `x`, `y` and
//!   `p`, `vpermd` for each half of `t`);
//! - with checks, `x < width`, `y < height` and non-decreasing `t` in the same registers.
//!
//! Measured in `docs/performance.md` (the seventh speed pass).

// The intrinsics that read or write memory (loads, stores, gathers) are unsafe; each block
// below says why its addresses are inside the slices, and `run_keep` checks the CPU features and
// every length before it enters the `target_feature` loop.
#![allow(unsafe_code)]

use std::arch::x86_64::{
    __m128i, __m256i, _mm_cvtsi32_si128, _mm_cvtsi64_si128, _mm_load_si128, _mm_loadl_epi64, _mm_loadu_si128,
    _mm_shuffle_epi8, _mm_storel_epi64, _mm_storeu_si128, _mm256_add_epi32, _mm256_alignr_epi8,
    _mm256_and_si256, _mm256_blendv_epi8, _mm256_castsi256_pd, _mm256_castsi256_ps, _mm256_castsi256_si128,
    _mm256_cmpeq_epi16, _mm256_cmpeq_epi32, _mm256_cmpgt_epi32, _mm256_cmpgt_epi64, _mm256_cvtepu16_epi32,
    _mm256_cvtepu32_epi64, _mm256_extracti128_si256, _mm256_i32gather_epi32, _mm256_i32gather_epi64,
    _mm256_load_si256, _mm256_loadu_si256, _mm256_max_epi32, _mm256_min_epu32, _mm256_movemask_pd,
    _mm256_movemask_ps, _mm256_mullo_epi32, _mm256_or_si256, _mm256_permute2x128_si256,
    _mm256_permutevar8x32_epi32, _mm256_set1_epi32, _mm256_set1_epi64x, _mm256_setr_epi32,
    _mm256_setzero_si256, _mm256_slli_epi32, _mm256_srl_epi32, _mm256_storeu_si256, _mm256_sub_epi32,
    _mm256_sub_epi64, _mm256_testz_si256, _mm256_unpackhi_epi64, _mm256_unpacklo_epi64, _mm256_xor_si256,
};

use super::{Cell, Done, Fixup, Grid, KeepRule, UNSEEN_XY, Wide, record_fixups};

/// Grids up to this many cells: the gather indices (`4 * cell + 2`, in units of 4 bytes) fit
/// in an `i32` lane.
const MAX_CELLS: usize = 1 << 28;

/// Events per vector.
const LANES: usize = 8;

// The gathers address `t` at byte 0 and `xy` at byte 8 of a 16-byte cell, and each cell is
// written as one 16-byte store.
const _: () = assert!(size_of::<Cell>() == 16);
const _: () = assert!(std::mem::offset_of!(Cell, t) == 0 && std::mem::offset_of!(Cell, xy) == 8);

/// Proof that this CPU has AVX2; only [`Avx2::detect`] makes one.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2(());

impl Avx2 {
    /// `Some` where the CPU has AVX2.
    pub fn detect() -> Option<Self> {
        std::arch::is_x86_feature_detected!("avx2").then_some(Self(()))
    }
}

/// Lookup tables, built at compile time. A keep mask `m` has bit `j` set when lane `j` is kept.
/// `repr(C)`: every field starts at a multiple of 32 bytes (checked below).
#[repr(C)]
struct Tables {
    /// The eight bools of `m`, as the bytes of a `u64`.
    bools: [u64; 256],
    /// `vpshufb` control that packs the kept 16-bit lanes of `m` to the front.
    pack16: [[u8; 16]; 256],
    /// `vpshufb` control (low 8 bytes) that packs the kept bytes of `m` to the front.
    pack8: [u64; 256],
    /// `vpermd` control that packs the kept 64-bit lanes of a 4-bit `m` to the front.
    pack64: [[i32; 8]; 16],
    /// For `d` in 1..8: lane `j` of `back[d]` is `(j - d) mod 8` (the lane `d` before).
    back: [[i32; 8]; 8],
    /// For `d` in 1..8: lane `j` of `from[d]` is `j - d + 1` where `j >= d`, else 0.
    from: [[i32; 8]; 8],
}

/// 32-byte alignment for the aligned vector loads of the tables.
#[repr(C, align(32))]
struct Aligned(Tables);

static TABLES: Aligned = Aligned(tables());

const _: () = assert!(std::mem::offset_of!(Tables, pack16) % 32 == 0);
const _: () = assert!(std::mem::offset_of!(Tables, pack64) % 32 == 0);
const _: () = assert!(std::mem::offset_of!(Tables, back) % 32 == 0);
const _: () = assert!(std::mem::offset_of!(Tables, from) % 32 == 0);

const fn tables() -> Tables {
    let mut t = Tables {
        bools: [0; 256],
        pack16: [[0x80; 16]; 256],
        pack8: [u64::MAX; 256],
        pack64: [[0; 8]; 16],
        back: [[0; 8]; 8],
        from: [[0; 8]; 8],
    };
    let mut m = 0;
    while m < 256 {
        let (mut j, mut k) = (0usize, 0usize);
        while j < 8 {
            if (m >> j) & 1 != 0 {
                t.bools[m] |= 1 << (8 * j);
                t.pack16[m][2 * k] = 2 * j as u8;
                t.pack16[m][2 * k + 1] = 2 * j as u8 + 1;
                t.pack8[m] = (t.pack8[m] & !(0xFF << (8 * k))) | (j as u64) << (8 * k);
                if m < 16 && j < 4 {
                    t.pack64[m][2 * k] = 2 * j as i32;
                    t.pack64[m][2 * k + 1] = 2 * j as i32 + 1;
                }
                k += 1;
            }
            j += 1;
        }
        m += 1;
    }
    let mut d = 1;
    while d < 8 {
        let mut j = 0;
        while j < 8 {
            t.back[d][j] = (j as i32 - d as i32) & 7;
            t.from[d][j] = if j >= d { (j - d + 1) as i32 } else { 0 };
            j += 1;
        }
        d += 1;
    }
    t
}

/// Raw output of the loop: a mask as long as the events, or columns at least as long.
#[derive(Clone, Copy)]
enum Out {
    Mask(*mut bool),
    Columns(*mut u16, *mut u16, *mut i64, *mut bool),
}

/// The full vectors of `run_keep`'s events; the caller's scalar loop continues from
/// `Done::events` with `Done::slots` and `Done::before`. Takes nothing (returns at event 0)
/// when a slice is shorter than the events or the grid is too large for 32-bit indices.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_keep<const LITERAL: bool, const FIXUP: bool, const CHECK: bool>(
    _cpu: Avx2,
    rule: &KeepRule,
    grid: &mut Grid,
    (xs, ys, ts, ps): (&[u16], &[u16], &[i64], &[bool]),
    check: (u16, u16, i64),
    out: Wide<'_>,
    fixups: &mut Vec<Fixup>,
    bases: (usize, usize),
) -> Done {
    let n = xs.len();
    let none = Done { events: 0, slots: 0, bad: false, before: check.2 };
    let fits = |len: usize| len >= n;
    let out = match out {
        Wide::Mask(m) if fits(m.len()) => Out::Mask(m.as_mut_ptr()),
        Wide::Columns(x, y, t, p) if fits(x.len()) && fits(y.len()) && fits(t.len()) && fits(p.len()) => {
            Out::Columns(x.as_mut_ptr(), y.as_mut_ptr(), t.as_mut_ptr(), p.as_mut_ptr())
        }
        _ => return none,
    };
    let cells = grid.cells.len();
    if n < LANES || cells == 0 || cells > MAX_CELLS || ys.len() != n || ts.len() != n || ps.len() != n {
        return none;
    }
    // SAFETY: an `Avx2` exists only where `detect` found AVX2; the output holds `n` slots
    // (checked above) and the grid's indices fit in `i32` lanes.
    unsafe { lanes::<LITERAL, FIXUP, CHECK>(rule, grid, (xs, ys, ts, ps), check, out, fixups, bases) }
}

/// Broadcast of a bool into an eight-lane mask.
fn all(b: bool) -> u32 {
    if b { 0xFF } else { 0 }
}

/// One 32-byte row of a table.
#[inline(always)]
unsafe fn row(r: &[i32; 8]) -> __m256i {
    // SAFETY: the tables are 32-byte aligned and each row is 32 bytes from a 32-byte boundary.
    unsafe { _mm256_load_si256(r.as_ptr().cast::<__m256i>()) }
}

#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn lanes<const LITERAL: bool, const FIXUP: bool, const CHECK: bool>(
    rule: &KeepRule,
    grid: &mut Grid,
    (xs, ys, ts, ps): (&[u16], &[u16], &[i64], &[bool]),
    (width, height, before): (u16, u16, i64),
    out: Out,
    fixups: &mut Vec<Fixup>,
    (base, slot_base): (usize, usize),
) -> Done {
    let tab = &TABLES.0;
    let n = xs.len() / LANES * LANES;
    let cells = grid.cells.as_mut_ptr();
    let shift = _mm_cvtsi32_si128(grid.shift as i32);
    let cells_w = _mm256_set1_epi32(grid.cells_w as i32);
    let last_cell = _mm256_set1_epi32((grid.cells.len() - 1) as i32);
    // x > width - 1 and y > height - 1 as signed compares (both sides below 2^16).
    let (max_x, max_y) = (_mm256_set1_epi32(width as i32 - 1), _mm256_set1_epi32(height as i32 - 1));
    let unseen = _mm256_set1_epi32(UNSEEN_XY as i32);
    // `gap - lo <= span` unsigned is `(gap - lo) ^ sign <= span ^ sign` signed.
    let sign = _mm256_set1_epi64x(i64::MIN);
    let lo = _mm256_set1_epi64x(rule.lo as i64);
    let span = _mm256_set1_epi64x((rule.span ^ (1 << 63)) as i64);
    let (any, hot_pixel, unseen_keep) = (all(rule.any), all(rule.hot_pixel), all(rule.unseen_keep));
    let (two, odd) = (_mm256_set1_epi32(2), _mm256_setr_epi32(0, 1, 0, 1, 0, 1, 0, 1));
    let (low_pairs, high_pairs) =
        (_mm256_setr_epi32(0, 0, 1, 1, 2, 2, 3, 3), _mm256_setr_epi32(4, 4, 5, 5, 6, 6, 7, 7));
    let mut previous_t = _mm256_set1_epi64x(before);
    let mut bad = _mm256_setzero_si256();
    let mut k = 0usize;
    let mut i = 0;
    while i < n {
        // SAFETY: i + 8 <= n <= the length of every input column.
        let (xw, yw, t0, t1) = unsafe {
            (
                _mm_loadu_si128(xs.as_ptr().add(i).cast::<__m128i>()),
                _mm_loadu_si128(ys.as_ptr().add(i).cast::<__m128i>()),
                _mm256_loadu_si256(ts.as_ptr().add(i).cast::<__m256i>()),
                _mm256_loadu_si256(ts.as_ptr().add(i + 4).cast::<__m256i>()),
            )
        };
        let (xv, yv) = (_mm256_cvtepu16_epi32(xw), _mm256_cvtepu16_epi32(yw));
        if CHECK {
            // Each lane's previous timestamp: the vector shifted up by one lane, across halves.
            let earlier0 = _mm256_alignr_epi8::<8>(t0, _mm256_permute2x128_si256::<0x21>(previous_t, t0));
            let earlier1 = _mm256_alignr_epi8::<8>(t1, _mm256_permute2x128_si256::<0x21>(t0, t1));
            let outside = _mm256_or_si256(_mm256_cmpgt_epi32(xv, max_x), _mm256_cmpgt_epi32(yv, max_y));
            let back = _mm256_or_si256(_mm256_cmpgt_epi64(earlier0, t0), _mm256_cmpgt_epi64(earlier1, t1));
            bad = _mm256_or_si256(bad, _mm256_or_si256(outside, back));
            previous_t = t1;
        }
        let row_start = _mm256_mullo_epi32(_mm256_srl_epi32(yv, shift), cells_w);
        let ci = _mm256_min_epu32(_mm256_add_epi32(row_start, _mm256_srl_epi32(xv, shift)), last_cell);
        let xy = _mm256_or_si256(_mm256_slli_epi32::<16>(xv), yv);
        // `t` of cell c is the i64 at 2c, `xy` the i32 at 4c + 2.
        let at_t = _mm256_add_epi32(ci, ci);
        let at_xy = _mm256_add_epi32(_mm256_add_epi32(at_t, at_t), two);
        // SAFETY: every index is a cell index clamped to the grid's last cell (< MAX_CELLS).
        let (cell_xy, cell_t0, cell_t1) = unsafe {
            (
                _mm256_i32gather_epi32::<4>(cells.cast::<i32>(), at_xy),
                _mm256_i32gather_epi64::<8>(cells.cast::<i64>(), _mm256_castsi256_si128(at_t)),
                _mm256_i32gather_epi64::<8>(cells.cast::<i64>(), _mm256_extracti128_si256::<1>(at_t)),
            )
        };
        // The latest earlier lane in the same cell, plus one (0: none): the largest `j - d + 1`
        // over the distances `d` at which lane `j` matches.
        let mut from = _mm256_setzero_si256();
        for d in 1..LANES {
            // SAFETY: rows of the aligned tables.
            let (back, at) = unsafe { (row(&tab.back[d]), row(&tab.from[d])) };
            let same = _mm256_cmpeq_epi32(ci, _mm256_permutevar8x32_epi32(ci, back));
            from = _mm256_max_epi32(from, _mm256_and_si256(same, at));
        }
        let shared = _mm256_cmpgt_epi32(from, _mm256_setzero_si256());
        let src = _mm256_sub_epi32(from, _mm256_set1_epi32(1));
        let prev_xy = _mm256_blendv_epi8(cell_xy, _mm256_permutevar8x32_epi32(xy, src), shared);
        // The 32-bit halves of the source lanes' `t`: lanes 0-3 come from `t0`, lanes 4-7 from
        // `t0` or `t1` (source lane 4 or later: a word index of 8 or more).
        let words = _mm256_add_epi32(src, src);
        let words0 = _mm256_add_epi32(_mm256_permutevar8x32_epi32(words, low_pairs), odd);
        let words1 = _mm256_add_epi32(_mm256_permutevar8x32_epi32(words, high_pairs), odd);
        let from_t0 = _mm256_permutevar8x32_epi32(t0, words0);
        let from_t1 = _mm256_blendv_epi8(
            _mm256_permutevar8x32_epi32(t0, words1),
            _mm256_permutevar8x32_epi32(t1, words1),
            _mm256_cmpgt_epi32(words1, _mm256_set1_epi32(7)),
        );
        let shared0 = _mm256_permutevar8x32_epi32(shared, low_pairs);
        let shared1 = _mm256_permutevar8x32_epi32(shared, high_pairs);
        let prev_t0 = _mm256_blendv_epi8(cell_t0, from_t0, shared0);
        let prev_t1 = _mm256_blendv_epi8(cell_t1, from_t1, shared1);
        // The new states, lane by lane in order: `t` and `xy` (zero-extended over the padding)
        // of lanes (0, 2), (1, 3), (4, 6), (5, 7) side by side.
        let xy0 = _mm256_cvtepu32_epi64(_mm256_castsi256_si128(xy));
        let xy1 = _mm256_cvtepu32_epi64(_mm256_extracti128_si256::<1>(xy));
        let (even0, odd0) = (_mm256_unpacklo_epi64(t0, xy0), _mm256_unpackhi_epi64(t0, xy0));
        let (even1, odd1) = (_mm256_unpacklo_epi64(t1, xy1), _mm256_unpackhi_epi64(t1, xy1));
        let mut at = [0u32; LANES];
        // SAFETY: `at` holds eight u32; every index is clamped to the grid's last cell, and a
        // 16-byte store covers exactly that cell.
        unsafe {
            _mm256_storeu_si256(at.as_mut_ptr().cast::<__m256i>(), ci);
            let cell = |j: usize| cells.add(at[j] as usize).cast::<__m128i>();
            _mm_storeu_si128(cell(0), _mm256_castsi256_si128(even0));
            _mm_storeu_si128(cell(1), _mm256_castsi256_si128(odd0));
            _mm_storeu_si128(cell(2), _mm256_extracti128_si256::<1>(even0));
            _mm_storeu_si128(cell(3), _mm256_extracti128_si256::<1>(odd0));
            _mm_storeu_si128(cell(4), _mm256_castsi256_si128(even1));
            _mm_storeu_si128(cell(5), _mm256_castsi256_si128(odd1));
            _mm_storeu_si128(cell(6), _mm256_extracti128_si256::<1>(even1));
            _mm_storeu_si128(cell(7), _mm256_extracti128_si256::<1>(odd1));
        }
        let beyond = |t, prev| {
            _mm256_cmpgt_epi64(_mm256_xor_si256(_mm256_sub_epi64(_mm256_sub_epi64(t, prev), lo), sign), span)
        };
        let beyond0 = _mm256_movemask_pd(_mm256_castsi256_pd(beyond(t0, prev_t0))) as u32;
        let beyond1 = _mm256_movemask_pd(_mm256_castsi256_pd(beyond(t1, prev_t1))) as u32;
        let in_range = !(beyond0 | beyond1 << 4);
        let seen =
            !(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(prev_xy, unseen))) as u32) & 0xFF;
        let hot = if LITERAL {
            // Row or column: either 16-bit half of the lane equal.
            let halves = _mm256_cmpeq_epi16(prev_xy, xy);
            !(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(halves, _mm256_setzero_si256())))
                as u32)
        } else {
            _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(prev_xy, xy))) as u32
        };
        let keep = (seen & any & in_range & !(hot_pixel & hot)) | (!seen & unseen_keep);
        // A piece's first event in a cell is kept provisionally and recorded (rare: at most
        // once per cell and piece).
        let first = if FIXUP { !seen & 0xFF } else { 0 };
        let keep = (keep | first) & 0xFF;
        if first != 0 {
            let compact = matches!(out, Out::Columns(..));
            record_fixups(fixups, first as u8, keep as u8, (base + i, slot_base + k), compact);
        }
        let m = keep as usize;
        match out {
            // SAFETY: slots i..i + 8 of a mask as long as the events.
            Out::Mask(mask) => unsafe { mask.add(i).cast::<u64>().write_unaligned(tab.bools[m]) },
            Out::Columns(ox, oy, ot, op) => {
                // SAFETY: k <= i (one slot per kept event), so slots k..k + 8 lie within the
                // first i + 8 <= n, which every output column holds; the two stores of `t`
                // write slots k..k + 4 and k0..k0 + 4 with k0 <= k + 4. `p` is read as bytes
                // (bools are 0 or 1) and written back as packed 0s and 1s. The table rows are
                // 16- and 32-byte aligned.
                unsafe {
                    let shuffle = _mm_load_si128(tab.pack16[m].as_ptr().cast::<__m128i>());
                    _mm_storeu_si128(ox.add(k).cast::<__m128i>(), _mm_shuffle_epi8(xw, shuffle));
                    _mm_storeu_si128(oy.add(k).cast::<__m128i>(), _mm_shuffle_epi8(yw, shuffle));
                    let pw = _mm_loadl_epi64(ps.as_ptr().add(i).cast::<__m128i>());
                    let bytes = _mm_cvtsi64_si128(tab.pack8[m] as i64);
                    _mm_storel_epi64(op.add(k).cast::<__m128i>(), _mm_shuffle_epi8(pw, bytes));
                    let (m0, m1) = (m & 15, m >> 4);
                    let packed0 = _mm256_permutevar8x32_epi32(t0, row(&tab.pack64[m0]));
                    _mm256_storeu_si256(ot.add(k).cast::<__m256i>(), packed0);
                    let k0 = k + m0.count_ones() as usize;
                    let packed1 = _mm256_permutevar8x32_epi32(t1, row(&tab.pack64[m1]));
                    _mm256_storeu_si256(ot.add(k0).cast::<__m256i>(), packed1);
                }
                k += m.count_ones() as usize;
            }
        }
        i += LANES;
    }
    let before = if n > 0 { ts[n - 1] } else { before };
    Done { events: n, slots: k, bad: _mm256_testz_si256(bad, bad) == 0, before }
}
