//! The lean filter loop (`kernel::run_keep`: no statistics, no polarity filter) eight events at
//! a time with AVX-512, where the CPU has it (checked at run time; `DMT22_KERNEL=portable` or
//! `avx2`, or `DMT22_NO_AVX512`, in the environment keeps another loop, for benchmarks and
//! tests).
//! Same decisions, cell states, outputs and fix-ups as the portable loop, which `kernel.rs`
//! tests it against.
//!
//! Per vector of eight events:
//! - the cell indices in 32-bit lanes, clamped into the grid (so no gather or scatter can leave
//!   it, whatever the input);
//! - each cell's state before the vector by two gathers (`t` and `xy` of the 16-byte cells);
//! - an event whose cell an earlier event of the same vector hit takes that event's time and
//!   pixel instead (`vpconflictd` finds the earlier lanes, `lzcnt` the latest of them, a
//!   permute fetches it), so the vector decides as if its events came one by one;
//! - the decisions as one mask, by the folded range test of [`KeepRule`];
//! - the new states by two scatters; where lanes share a cell the highest (latest) one is
//!   written last, as the architecture orders a scatter's overlapping writes;
//! - the decisions written as eight bools, or the kept events compressed into the next output
//!   slots (`vpcompress`, AVX-512 VBMI2);
//! - with checks, `x < width`, `y < height` and non-decreasing `t` in the same registers.
//!
//! Measured in `docs/performance.md` (the fourth speed pass).

// The intrinsics that read or write memory (loads, stores, gathers, scatters) are unsafe; each
// block below says why its addresses are inside the slices, and `run_keep` checks the CPU
// features and every length before it enters the `target_feature` loop.
#![allow(unsafe_code)]

use std::arch::x86_64::{
    __m128i, __m512i, _mm_cvtsi32_si128, _mm_loadl_epi64, _mm_loadu_si128, _mm_maskz_compress_epi8,
    _mm_maskz_compress_epi16, _mm_maskz_set1_epi8, _mm_storel_epi64, _mm_storeu_si128, _mm256_add_epi32,
    _mm256_cmpeq_epi16, _mm256_cmpeq_epi32_mask, _mm256_cmpge_epu32_mask, _mm256_cmpneq_epi32_mask,
    _mm256_conflict_epi32, _mm256_cvtepu16_epi32, _mm256_i32gather_epi32, _mm256_i32scatter_epi32,
    _mm256_lzcnt_epi32, _mm256_mask_permutexvar_epi32, _mm256_min_epu32, _mm256_mullo_epi32, _mm256_or_si256,
    _mm256_set1_epi32, _mm256_slli_epi32, _mm256_srl_epi32, _mm256_sub_epi32, _mm256_test_epi32_mask,
    _mm512_alignr_epi64, _mm512_cmple_epu64_mask, _mm512_cmplt_epi64_mask, _mm512_cvtepi32_epi64,
    _mm512_i32gather_epi64, _mm512_i32scatter_epi64, _mm512_loadu_si512, _mm512_mask_permutexvar_epi64,
    _mm512_maskz_compress_epi64, _mm512_set1_epi64, _mm512_storeu_si512, _mm512_sub_epi64,
};

use super::{Cell, Done, Fixup, Grid, KeepRule, UNSEEN_XY, Wide, record_fixups};

/// Grids up to this many cells: the gather indices (`4 * cell + 2`, in units of 4 bytes) fit
/// in an `i32` lane. (A 1280 x 720 sensor at `s = 1` has 921,600.)
const MAX_CELLS: usize = 1 << 28;

/// Events per vector.
const LANES: usize = 8;

// The gathers and scatters address `t` at byte 0 and `xy` at byte 8 of a 16-byte cell.
const _: () = assert!(size_of::<Cell>() == 16);
const _: () = assert!(std::mem::offset_of!(Cell, t) == 0 && std::mem::offset_of!(Cell, xy) == 8);

/// Proof that this CPU has the AVX-512 subsets the loop uses (F, VL, CD, BW, DQ, VBMI2); only
/// [`Avx512::detect`] makes one.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx512(());

impl Avx512 {
    /// `Some` where the CPU has the subsets.
    pub fn detect() -> Option<Self> {
        let cpu = std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512cd")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512vbmi2");
        cpu.then_some(Self(()))
    }
}

/// Raw output of the loop: a mask as long as the events, or columns at least as long.
#[derive(Clone, Copy)]
enum Out {
    Mask(*mut bool),
    Columns(*mut u16, *mut u16, *mut i64, *mut bool),
}

/// The full vectors of `run_keep`'s events; the caller's scalar loop continues from
/// `Done::events` with `Done::slots` and `Done::before` (the cells hold the state, so it starts
/// with no forwarded cell). Takes nothing (returns at event 0) when a slice is shorter than the
/// events or the grid is too large for 32-bit indices.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_keep<const LITERAL: bool, const FIXUP: bool, const CHECK: bool>(
    _cpu: Avx512,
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
    // SAFETY: an `Avx512` exists only where `detect` found every feature the function enables;
    // the output holds `n` slots (checked above) and the grid's indices fit in `i32` lanes.
    unsafe { lanes::<LITERAL, FIXUP, CHECK>(rule, grid, (xs, ys, ts, ps), check, out, fixups, bases) }
}

/// Broadcast of a bool into an eight-lane mask.
fn all(b: bool) -> u8 {
    if b { 0xFF } else { 0 }
}

#[target_feature(enable = "avx512f,avx512vl,avx512cd,avx512bw,avx512dq,avx512vbmi2")]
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
    let n = xs.len() / LANES * LANES;
    let cells = grid.cells.as_mut_ptr();
    let shift = _mm_cvtsi32_si128(grid.shift as i32);
    let cells_w = _mm256_set1_epi32(grid.cells_w as i32);
    let last_cell = _mm256_set1_epi32((grid.cells.len() - 1) as i32);
    let (width, height) = (_mm256_set1_epi32(width as i32), _mm256_set1_epi32(height as i32));
    let unseen = _mm256_set1_epi32(UNSEEN_XY as i32);
    let (lo, span) = (_mm512_set1_epi64(rule.lo as i64), _mm512_set1_epi64(rule.span as i64));
    let (any, hot_pixel, unseen_keep) = (all(rule.any), all(rule.hot_pixel), all(rule.unseen_keep));
    let (thirty_one, two) = (_mm256_set1_epi32(31), _mm256_set1_epi32(2));
    let mut previous_t = _mm512_set1_epi64(before);
    let (mut k, mut bad) = (0usize, 0u8);
    let mut i = 0;
    while i < n {
        // SAFETY: i + 8 <= n <= the length of every input column.
        let (xw, yw, tv) = unsafe {
            (
                _mm_loadu_si128(xs.as_ptr().add(i).cast::<__m128i>()),
                _mm_loadu_si128(ys.as_ptr().add(i).cast::<__m128i>()),
                _mm512_loadu_si512(ts.as_ptr().add(i).cast::<__m512i>()),
            )
        };
        let (xv, yv) = (_mm256_cvtepu16_epi32(xw), _mm256_cvtepu16_epi32(yw));
        if CHECK {
            // Each lane's previous timestamp: the vector shifted up by one, the last one before.
            let earlier = _mm512_alignr_epi64::<7>(tv, previous_t);
            bad |= _mm256_cmpge_epu32_mask(xv, width)
                | _mm256_cmpge_epu32_mask(yv, height)
                | _mm512_cmplt_epi64_mask(tv, earlier);
            previous_t = tv;
        }
        let row = _mm256_mullo_epi32(_mm256_srl_epi32(yv, shift), cells_w);
        let ci = _mm256_min_epu32(_mm256_add_epi32(row, _mm256_srl_epi32(xv, shift)), last_cell);
        let xy = _mm256_or_si256(_mm256_slli_epi32::<16>(xv), yv);
        // `t` of cell c is the i64 at 2c, `xy` the i32 at 4c + 2.
        let at_t = _mm256_add_epi32(ci, ci);
        let at_xy = _mm256_add_epi32(_mm256_add_epi32(at_t, at_t), two);
        // SAFETY: every index is a cell index clamped to the grid's last cell (< MAX_CELLS).
        let (cell_t, cell_xy) = unsafe {
            (
                _mm512_i32gather_epi64::<8>(at_t, cells.cast::<i64>()),
                _mm256_i32gather_epi32::<4>(cells.cast::<i32>(), at_xy),
            )
        };
        // The latest earlier lane in the same cell, for the lanes that have one.
        let conflicts = _mm256_conflict_epi32(ci);
        let shared = _mm256_test_epi32_mask(conflicts, conflicts);
        let from = _mm256_sub_epi32(thirty_one, _mm256_lzcnt_epi32(conflicts));
        let prev_t = _mm512_mask_permutexvar_epi64(cell_t, shared, _mm512_cvtepi32_epi64(from), tv);
        let prev_xy = _mm256_mask_permutexvar_epi32(cell_xy, shared, from, xy);
        // SAFETY: as for the gathers.
        unsafe {
            _mm512_i32scatter_epi64::<8>(cells.cast::<i64>(), at_t, tv);
            _mm256_i32scatter_epi32::<4>(cells.cast::<i32>(), at_xy, xy);
        }
        let seen = _mm256_cmpneq_epi32_mask(prev_xy, unseen);
        let gap = _mm512_sub_epi64(tv, prev_t);
        let in_range = _mm512_cmple_epu64_mask(_mm512_sub_epi64(gap, lo), span);
        let hot = if LITERAL {
            let halves = _mm256_cmpeq_epi16(prev_xy, xy);
            _mm256_test_epi32_mask(halves, halves)
        } else {
            _mm256_cmpeq_epi32_mask(prev_xy, xy)
        };
        let keep = (seen & any & in_range & !(hot_pixel & hot)) | (!seen & unseen_keep);
        // A piece's first event in a cell is kept provisionally and recorded (rare: at most
        // once per cell and piece).
        let first = if FIXUP { !seen } else { 0 };
        let keep = keep | first;
        if first != 0 {
            let compact = matches!(out, Out::Columns(..));
            record_fixups(fixups, first, keep, (base + i, slot_base + k), compact);
        }
        match out {
            // SAFETY: slots i..i + 8 of a mask as long as the events.
            Out::Mask(mask) => unsafe {
                _mm_storel_epi64(mask.add(i).cast::<__m128i>(), _mm_maskz_set1_epi8(keep as u16, 1));
            },
            Out::Columns(ox, oy, ot, op) => {
                // SAFETY: k <= i (one slot per kept event), so slots k..k + 8 lie within the
                // first i + 8 <= n, which every output column holds. `p` is read as bytes
                // (bools are 0 or 1) and written back as compressed 0s and 1s.
                unsafe {
                    let pw = _mm_loadl_epi64(ps.as_ptr().add(i).cast::<__m128i>());
                    _mm_storeu_si128(ox.add(k).cast::<__m128i>(), _mm_maskz_compress_epi16(keep, xw));
                    _mm_storeu_si128(oy.add(k).cast::<__m128i>(), _mm_maskz_compress_epi16(keep, yw));
                    _mm512_storeu_si512(ot.add(k).cast::<__m512i>(), _mm512_maskz_compress_epi64(keep, tv));
                    _mm_storel_epi64(op.add(k).cast::<__m128i>(), _mm_maskz_compress_epi8(keep as u16, pw));
                }
                k += keep.count_ones() as usize;
            }
        }
        i += LANES;
    }
    let before = if n > 0 { ts[n - 1] } else { before };
    Done { events: n, slots: k, bad: bad != 0, before }
}
