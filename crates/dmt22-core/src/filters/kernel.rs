//! The per-event loop of the filter chain and the cell state it reads and writes.
//!
//! One general loop, monomorphised over the hot-pixel rule, the polarity filter, whether it
//! records the first event of each cell for a later fix-up (a piece of the stream processed
//! without the state before it; see `chain`), and what it does with each decision (a [`Sink`]);
//! and a lean loop for calls that want only the decisions (no statistics, no polarity filter),
//! which can validate the columns in the same pass.

use super::config::{Filter, FilterConfig, HotPixelRule};
use super::stats::{LANE_CAPACITY, Lanes, Packets};
use crate::events::Events;

/// State of one `s x s` cell: the last event's time and pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Cell {
    /// `S(X, Y)`: timestamp (us) of the cell's last event.
    pub t: i64,
    /// `C(X, Y)`: `x << 16 | y` of the cell's last event; [`UNSEEN_XY`] before any event.
    pub xy: u32,
}

/// `xy` of a cell that has seen nothing: it matches no pixel (x, y < 65535). An explicit "seen"
/// state, not `t > 0`, since real streams start at t = 0.
pub(crate) const UNSEEN_XY: u32 = u32::MAX;

/// A cell that has seen nothing.
pub(crate) const UNSEEN: Cell = Cell { t: 0, xy: UNSEEN_XY };

impl Cell {
    #[inline(always)]
    pub fn seen(&self) -> bool {
        self.xy != UNSEEN_XY
    }
}

/// Polarity filter state of one cell: `S_pol(X, Y, p)` for OFF (0) and ON (1).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PolCell {
    pub t: [i64; 2],
    pub seen: [bool; 2],
}

const POL_UNSEEN: PolCell = PolCell { t: [0; 2], seen: [false; 2] };

/// All filter state. Memory is O(cells): `ceil(w / s) * ceil(h / s)` cells, plus a
/// one-cell-padded copy for the polarity filter when it is on.
#[derive(Clone, Debug)]
pub(crate) struct Grid {
    pub shift: u32,
    pub cells_w: usize,
    pub cells_h: usize,
    pub cells: Vec<Cell>,
    /// `(cells_w + 2) x (cells_h + 2)`, border cells never seen; empty when polarity is off.
    pub pol: Vec<PolCell>,
}

impl Grid {
    pub fn new(width: u16, height: u16, config: &FilterConfig) -> Self {
        let shift = config.shift();
        let s = config.subsample as usize;
        let cells_w = (width as usize).div_ceil(s);
        let cells_h = (height as usize).div_ceil(s);
        let pol_len = if config.polarity { (cells_w + 2) * (cells_h + 2) } else { 0 };
        Self {
            shift,
            cells_w,
            cells_h,
            cells: vec![UNSEEN; cells_w * cells_h],
            pol: vec![POL_UNSEEN; pol_len],
        }
    }

    /// The same geometry with nothing seen.
    pub fn blank_like(&self) -> Self {
        Self {
            shift: self.shift,
            cells_w: self.cells_w,
            cells_h: self.cells_h,
            cells: vec![UNSEEN; self.cells.len()],
            pol: vec![POL_UNSEEN; self.pol.len()],
        }
    }

    pub fn reset(&mut self) {
        self.cells.fill(UNSEEN);
        self.pol.fill(POL_UNSEEN);
    }

    #[inline(always)]
    pub fn cell_index(&self, x: u16, y: u16) -> usize {
        ((y as usize) >> self.shift) * self.cells_w + ((x as usize) >> self.shift)
    }

    /// Take every cell that `later` has seen (the state after a later piece of the stream).
    pub fn overlay(&mut self, later: &Grid) {
        for (c, l) in self.cells.iter_mut().zip(later.cells.iter()) {
            if l.seen() {
                *c = *l;
            }
        }
    }
}

/// The time constants and switches the loop needs, copied out of a [`FilterConfig`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Params {
    pub dt_ba_us: i64,
    pub dt_refr_us: i64,
    pub dt_pol_us: i64,
    pub enabled: u8,
    pub literal: bool,
    pub polarity: bool,
    /// Count statistics (off for one-shot calls whose statistics nobody reads).
    pub stats: bool,
}

impl Params {
    pub fn new(config: &FilterConfig) -> Self {
        Self {
            dt_ba_us: config.dt_ba_us,
            dt_refr_us: config.dt_refr_us,
            dt_pol_us: config.dt_pol_us,
            enabled: config.enabled_bits(),
            literal: config.hot_pixel_rule == HotPixelRule::PaperLiteral,
            polarity: config.polarity,
            stats: true,
        }
    }

    /// The pattern of an event in a cell never seen: First Event and Background Activity.
    pub fn unseen_pattern(&self) -> u8 {
        (Filter::FirstEvent.bit() | Filter::BackgroundActivity.bit()) & self.enabled
    }
}

/// Removal pattern of the four cell-local filters for an event against its cell's state
/// (before the event), unmasked: bit k set when filter k of the table removes it.
#[inline(always)]
pub(crate) fn cell_pattern<const LITERAL: bool>(p: &Params, c: Cell, x: u16, y: u16, t: i64) -> u8 {
    let seen = c.seen();
    // The cell's last event is never later than this one, so the exact difference fits u64.
    let gap = (t as u64).wrapping_sub(c.t as u64);
    let fe = !seen;
    let ba = !seen | (gap >= p.dt_ba_us as u64);
    // An unseen cell's xy (0xFFFF, 0xFFFF) matches no pixel, row or column.
    let hp = if LITERAL {
        ((c.xy >> 16) as u16 == x) | (c.xy as u16 == y)
    } else {
        c.xy == ((x as u32) << 16 | y as u32)
    };
    let refr = seen & (gap <= p.dt_refr_us as u64);
    (fe as u8) | (ba as u8) << 1 | (hp as u8) << 2 | (refr as u8) << 3
}

/// [`cell_pattern`] with the rule chosen at run time, masked by the enabled filters.
pub(crate) fn cell_pattern_dyn(p: &Params, c: Cell, x: u16, y: u16, t: i64) -> u8 {
    let bits =
        if p.literal { cell_pattern::<true>(p, c, x, y, t) } else { cell_pattern::<false>(p, c, x, y, t) };
    bits & p.enabled
}

/// What the loop does with each event's decision. Sinks are moved into the loop and back out,
/// so their fields live in registers (a sink behind `&mut` would be reloaded after every store).
pub(crate) trait Sink {
    /// Take event `i`; `kept` is the number kept before it. Returns the new number kept.
    /// (Scalars, not a struct: they stay in registers in the hot loop.)
    #[allow(clippy::too_many_arguments)]
    fn put(&mut self, kept: usize, i: usize, x: u16, y: u16, t: i64, p: bool, keep: bool) -> usize;
}

/// Writes `keep` into a mask (and leaves the count to the kernel's lanes).
pub(crate) struct MaskSink<'m> {
    pub mask: &'m mut [bool],
}

impl Sink for MaskSink<'_> {
    #[inline(always)]
    fn put(&mut self, kept: usize, i: usize, _x: u16, _y: u16, _t: i64, _p: bool, keep: bool) -> usize {
        self.mask[i] = keep;
        kept
    }
}

/// Appends kept events to columns at least as long as the events up to the last kept one: every
/// event is written at the next free slot, which advances only when the event is kept (no
/// branch on the decision).
pub(crate) struct CompactSink<'o> {
    pub x: &'o mut [u16],
    pub y: &'o mut [u16],
    pub t: &'o mut [i64],
    pub p: &'o mut [bool],
}

impl Sink for CompactSink<'_> {
    #[inline(always)]
    fn put(&mut self, k: usize, _i: usize, x: u16, y: u16, t: i64, p: bool, keep: bool) -> usize {
        self.x[k] = x;
        self.y[k] = y;
        self.t[k] = t;
        self.p[k] = p;
        k + keep as usize
    }
}

/// Where a piece of a call writes its decisions; hands out one [`Sink`] per block.
pub(crate) trait Output {
    type Sink<'s>: Sink
    where
        Self: 's;
    /// The sink for events `start..end` of the piece, `kept` of which were kept before `start`.
    fn sink(&mut self, start: usize, end: usize, kept: usize) -> Self::Sink<'_>;
}

/// A keep mask as long as the piece.
pub(crate) struct MaskOut<'m>(pub &'m mut [bool]);

impl Output for MaskOut<'_> {
    type Sink<'s>
        = MaskSink<'s>
    where
        Self: 's;
    fn sink(&mut self, start: usize, end: usize, _kept: usize) -> MaskSink<'_> {
        MaskSink { mask: &mut self.0[start..end] }
    }
}

/// Columns that kept events are written into (as long as the events given, or the piece).
pub struct ColumnsOut<'o> {
    pub x: &'o mut [u16],
    pub y: &'o mut [u16],
    pub t: &'o mut [i64],
    pub p: &'o mut [bool],
}

impl Output for ColumnsOut<'_> {
    type Sink<'s>
        = CompactSink<'s>
    where
        Self: 's;
    fn sink(&mut self, _start: usize, _end: usize, kept: usize) -> CompactSink<'_> {
        // kept <= start, so the block's end - start slots from `kept` are inside the columns.
        CompactSink {
            x: &mut self.x[kept..],
            y: &mut self.y[kept..],
            t: &mut self.t[kept..],
            p: &mut self.p[kept..],
        }
    }
}

/// An event of a piece processed on a blank grid that was the first of its cell in the piece:
/// its decision waits for the true state (see `chain`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fixup {
    /// Index of the event in the piece.
    pub index: usize,
    /// Slot the event was written to in the piece's compacted output (unused for masks).
    pub slot: usize,
    /// The decision against the true state, once known.
    pub keep: bool,
}

/// Where the kernel records fix-ups: the list, the piece index of the first event and the
/// output slot of the block's first slot.
pub(crate) type FixupsAt<'f> = (&'f mut Vec<Fixup>, usize, usize);

/// The parts of a piece's fix-ups: the list to record into (`none`, a throwaway, when there are
/// none), the piece's base (kept, slot) and whether to record.
fn fixup_parts<'f>(
    fixups: Option<FixupsAt<'f>>,
    none: &'f mut Vec<Fixup>,
) -> (&'f mut Vec<Fixup>, (usize, usize), bool) {
    match fixups {
        Some((f, kept, slot)) => (f, (kept, slot), true),
        None => (none, (0, 0), false),
    }
}

/// Whether an event passes all enabled cell-local filters, folded into one range test on the
/// gap to the cell's last event: an event in a seen cell passes when `lo <= gap <= hi`
/// (Refractory: `gap > dt_refr`; Background Activity: `gap < dt_ba`) and Hot Pixel passes it; an
/// event in a cell never seen passes only when neither First Event nor Background Activity is on.
/// The same decisions as `cell_pattern(..) & enabled == 0`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct KeepRule {
    lo: u64,
    /// `hi - lo`; the test is `gap - lo <= span` (wrapping), so gaps below `lo` fail.
    span: u64,
    /// Some gap passes (false when `hi < lo`, e.g. `dt_ba = 0` with Background Activity on).
    any: bool,
    hot_pixel: bool,
    unseen_keep: bool,
}

impl KeepRule {
    pub fn new(p: &Params) -> Self {
        let on = |f: Filter| p.enabled & f.bit() != 0;
        let lo = if on(Filter::Refractory) { p.dt_refr_us as u64 + 1 } else { 0 };
        let (hi, any) = if on(Filter::BackgroundActivity) {
            (p.dt_ba_us.max(1) as u64 - 1, p.dt_ba_us > 0)
        } else {
            (u64::MAX, true)
        };
        let any = any && hi >= lo;
        Self {
            lo,
            span: hi.wrapping_sub(lo),
            any,
            hot_pixel: on(Filter::HotPixel),
            unseen_keep: !on(Filter::FirstEvent) && !on(Filter::BackgroundActivity),
        }
    }

    /// The decision for an event at `xy` (`x << 16 | y`) and time `now_t` against cell state `c`.
    #[inline(always)]
    fn keep_at<const LITERAL: bool>(&self, c: Cell, xy: u32, now_t: i64) -> bool {
        let gap = (now_t as u64).wrapping_sub(c.t as u64);
        let in_range = gap.wrapping_sub(self.lo) <= self.span;
        // An unseen cell's xy (0xFFFF, 0xFFFF) matches no pixel, row or column.
        let hot = if LITERAL { (c.xy >> 16 == xy >> 16) | (c.xy as u16 == xy as u16) } else { c.xy == xy };
        let seen = c.seen();
        (seen & self.any & in_range & !(self.hot_pixel & hot)) | (!seen & self.unseen_keep)
    }
}

/// Run the chain over `events`, updating `grid` and `packets` and feeding `sink`; returns the
/// number of kept events and the number of output slots the sink used. With `fixups`, each event
/// that is the first of its cell in this piece is recorded; it gets the provisional pattern of an
/// unseen cell (the piece was started on a blank grid), and the sink is told to keep it, so a
/// compacted output holds it in its slot until its true decision deletes it or leaves it.
pub(crate) fn run<S: Sink>(
    params: &Params,
    grid: &mut Grid,
    events: Events<'_>,
    packets: &mut Packets,
    sink: S,
    fixups: Option<FixupsAt<'_>>,
) -> (usize, usize) {
    let mut none = Vec::new();
    let (fix, base, record) = fixup_parts(fixups, &mut none);
    if params.stats {
        run_rule::<S, true>(params, grid, events, packets, sink, fix, base, record)
    } else {
        run_rule::<S, false>(params, grid, events, packets, sink, fix, base, record)
    }
}

#[allow(clippy::too_many_arguments)]
fn run_rule<S: Sink, const STATS: bool>(
    params: &Params,
    grid: &mut Grid,
    events: Events<'_>,
    packets: &mut Packets,
    sink: S,
    fix: &mut Vec<Fixup>,
    base: (usize, usize),
    record: bool,
) -> (usize, usize) {
    let (g, e, pk) = (grid, events, packets);
    if !STATS && !params.polarity {
        let cols = (e.x(), e.y(), e.t(), e.p());
        let check = (u16::MAX, u16::MAX, i64::MIN);
        let done = match (params.literal, record) {
            (false, false) => run_keep::<S, false, false, false>(params, g, cols, check, sink, fix, base),
            (true, false) => run_keep::<S, true, false, false>(params, g, cols, check, sink, fix, base),
            (false, true) => run_keep::<S, false, true, false>(params, g, cols, check, sink, fix, base),
            (true, true) => run_keep::<S, true, true, false>(params, g, cols, check, sink, fix, base),
        };
        // Without CHECK nothing can fail.
        return done.unwrap_or_default();
    }
    match (params.literal, params.polarity, record) {
        (false, false, false) => run_impl::<S, false, false, false, STATS>(params, g, e, pk, sink, fix, base),
        (true, false, false) => run_impl::<S, true, false, false, STATS>(params, g, e, pk, sink, fix, base),
        (false, true, false) => run_impl::<S, false, true, false, STATS>(params, g, e, pk, sink, fix, base),
        (true, true, false) => run_impl::<S, true, true, false, STATS>(params, g, e, pk, sink, fix, base),
        (false, false, true) => run_impl::<S, false, false, true, STATS>(params, g, e, pk, sink, fix, base),
        (true, false, true) => run_impl::<S, true, false, true, STATS>(params, g, e, pk, sink, fix, base),
        // Pieces processed apart are cut only when the polarity filter is off (its neighbourhood
        // crosses cells); the chain never asks for this.
        (_, true, true) => unreachable!("fix-ups are not used with the polarity filter"),
    }
}

/// The loop when only the decisions are wanted (no statistics, no polarity filter): no packet
/// clock, no pattern bits, one range test per event ([`KeepRule`]), and the previous event's
/// cell state forwarded in registers. Returns (slots used, slots used), as `run_impl` without
/// statistics. With `CHECK` the columns are validated in the same pass (`check` = width, height
/// and the timestamp before them): `None` when an event fails, and then the grid, the sink and
/// the fix-ups hold scratch for the caller to undo.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn run_keep<S: Sink, const LITERAL: bool, const FIXUP: bool, const CHECK: bool>(
    params: &Params,
    grid: &mut Grid,
    (xs, ys, ts, ps): (&[u16], &[u16], &[i64], &[bool]),
    check: (u16, u16, i64),
    mut sink: S,
    fixups: &mut Vec<Fixup>,
    (base, slot_base): (usize, usize),
) -> Option<(usize, usize)> {
    let n = xs.len();
    let (xs, ys, ts, ps) = (&xs[..n], &ys[..n], &ts[..n], &ps[..n]);
    let rule = KeepRule::new(params);
    let (shift, cells_w) = (grid.shift, grid.cells_w);
    let cells = &mut grid.cells[..];
    let last_cell = cells.len().saturating_sub(1);
    let (width, height, mut before) = check;
    let mut bad = false;
    let mut k = 0usize;
    let (mut last_ci, mut last) = (usize::MAX, UNSEEN);
    for i in 0..n {
        let (x, y, t) = (xs[i], ys[i], ts[i]);
        let mut ci = ((y as usize) >> shift) * cells_w + ((x as usize) >> shift);
        if CHECK {
            // Checked in registers while the next events stream in; a bad event's cell index
            // is clamped so that it stays inside the grid (its block is undone).
            bad |= (x >= width) | (y >= height) | (t < before);
            before = t;
            ci = ci.min(last_cell);
        }
        let loaded = cells[ci];
        let c = if ci == last_ci { last } else { loaded };
        let now = Cell { t, xy: (x as u32) << 16 | y as u32 };
        cells[ci] = now;
        (last_ci, last) = (ci, now);
        let first_here = FIXUP && !c.seen();
        if first_here {
            fixups.push(Fixup { index: base + i, slot: slot_base + k, keep: false });
        }
        let keep = rule.keep_at::<LITERAL>(c, now.xy, t);
        k = sink.put(k, i, x, y, t, ps[i], keep | first_here);
    }
    (!bad).then_some((k, k))
}

/// [`run`] for a chain without statistics or polarity filter, on columns not yet validated:
/// the checks of `check_columns` (x < `width`, y < `height`, t non-decreasing from `previous`)
/// are made in the same pass as the filtering, so the input is read from memory once. `None`
/// when an event fails them; the grid, the sink and the fix-ups then hold scratch, and the
/// caller undoes the call and finds the error with `check_columns`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_checking<S: Sink>(
    params: &Params,
    grid: &mut Grid,
    cols: (&[u16], &[u16], &[i64], &[bool]),
    (width, height): (u16, u16),
    previous: Option<i64>,
    sink: S,
    fixups: Option<FixupsAt<'_>>,
) -> Option<(usize, usize)> {
    debug_assert!(!params.stats && !params.polarity);
    let check = (width, height, previous.unwrap_or(i64::MIN));
    let mut none = Vec::new();
    let (fix, base, record) = fixup_parts(fixups, &mut none);
    let (g, c) = (grid, cols);
    match (params.literal, record) {
        (false, false) => run_keep::<S, false, false, true>(params, g, c, check, sink, fix, base),
        (true, false) => run_keep::<S, true, false, true>(params, g, c, check, sink, fix, base),
        (false, true) => run_keep::<S, false, true, true>(params, g, c, check, sink, fix, base),
        (true, true) => run_keep::<S, true, true, true>(params, g, c, check, sink, fix, base),
    }
}

#[inline(always)]
fn run_impl<S: Sink, const LITERAL: bool, const POL: bool, const FIXUP: bool, const STATS: bool>(
    params: &Params,
    grid: &mut Grid,
    events: Events<'_>,
    packets: &mut Packets,
    mut sink: S,
    fixups: &mut Vec<Fixup>,
    (base, slot_base): (usize, usize),
) -> (usize, usize) {
    let n = events.len();
    let xs = &events.x()[..n];
    let ys = &events.y()[..n];
    let ts = &events.t()[..n];
    let ps = &events.p()[..n];
    let params = *params;
    let enabled = params.enabled;
    let (shift, cells_w) = (grid.shift, grid.cells_w);
    let pol_w = cells_w + 2;
    let cells = &mut grid.cells[..];
    let pol = &mut grid.pol[..];
    // Locals, so nothing in the loop is reloaded through a pointer after a store.
    let mut open_end = packets.open_end;
    let (mut kept, mut k) = (0usize, 0usize);
    // The previous event's cell and the state it left there, in registers: when the next event
    // falls in the same cell (hand and hot-pixel events come in runs) its state is taken from
    // here instead of through the store just made (a select, no branch).
    let (mut last_ci, mut last) = (usize::MAX, UNSEEN);
    let mut start = 0;
    while start < n {
        let end = (start + LANE_CAPACITY).min(n);
        let mut lanes = Lanes::default();
        let mut lane_start = start;
        for i in start..end {
            let (x, y, t, p) = (xs[i], ys[i], ts[i], ps[i]);
            if STATS && t >= open_end {
                lanes.events = (i - lane_start) as u64;
                kept += lanes.kept();
                packets.flush(lanes);
                (lanes, lane_start) = (Lanes::default(), i);
                packets.roll(t);
                open_end = packets.open_end;
            }
            let ci = ((y as usize) >> shift) * cells_w + ((x as usize) >> shift);
            let loaded = cells[ci];
            let c = if ci == last_ci { last } else { loaded };
            let first_here = FIXUP && !c.seen();
            if first_here {
                fixups.push(Fixup { index: base + i, slot: slot_base + k, keep: false });
            }
            let now = Cell { t, xy: (x as u32) << 16 | y as u32 };
            cells[ci] = now;
            (last_ci, last) = (ci, now);
            let mut bits = cell_pattern::<LITERAL>(&params, c, x, y, t);
            if POL {
                let cx = ((x as usize) >> shift) + 1;
                let cy = ((y as usize) >> shift) + 1;
                let opposite = (!p) as usize;
                let mut support = false;
                for row in cy - 1..=cy + 1 {
                    for col in cx - 1..=cx + 1 {
                        let q = pol[row * pol_w + col];
                        support |= q.seen[opposite]
                            & ((t as u64).wrapping_sub(q.t[opposite] as u64) <= params.dt_pol_us as u64);
                    }
                }
                let own = &mut pol[cy * pol_w + cx];
                own.t[p as usize] = t;
                own.seen[p as usize] = true;
                bits |= (!support as u8) << 4;
            }
            bits &= enabled;
            if STATS {
                lanes.add(bits);
            }
            k = sink.put(k, i, x, y, t, p, (bits == 0) | first_here);
        }
        if STATS {
            lanes.events = (end - lane_start) as u64;
            kept += lanes.kept();
            packets.flush(lanes);
        }
        start = end;
    }
    // Without statistics only a counting sink (compaction) knows how many were kept.
    if !STATS {
        return (k, k);
    }
    debug_assert!(FIXUP || k == kept || k == 0, "a sink that counts agrees with the lanes");
    (kept, k)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The folded keep rule against the four-bit pattern, over every switch combination, both
    /// hot-pixel rules, zero and equal time constants and the extreme gaps.
    #[test]
    fn keep_rule_equals_the_pattern() {
        let times = [i64::MIN, -1, 0, 1, 9, 10, 11, 12, 1499, 1500, 1501, i64::MAX];
        let constants =
            [(1500, 10), (0, 0), (0, 10), (10, 10), (11, 10), (12, 10), (i64::MAX, 0), (5, i64::MAX)];
        let pixels = [(3u16, 4u16), (3, 5), (2, 4), (7, 7)];
        for (dt_ba_us, dt_refr_us) in constants {
            for bits in 0u8..16 {
                for literal in [false, true] {
                    let params = Params {
                        dt_ba_us,
                        dt_refr_us,
                        dt_pol_us: 0,
                        enabled: bits,
                        literal,
                        polarity: false,
                        stats: false,
                    };
                    let rule = KeepRule::new(&params);
                    let mut cells = vec![UNSEEN];
                    for &ct in &times {
                        for &(cx, cy) in &pixels {
                            cells.push(Cell { t: ct, xy: (cx as u32) << 16 | cy as u32 });
                        }
                    }
                    for &c in &cells {
                        for &t in times.iter().filter(|&&t| !c.seen() || t >= c.t) {
                            for &(x, y) in &pixels {
                                let xy = (x as u32) << 16 | y as u32;
                                let want = cell_pattern_dyn(&params, c, x, y, t) == 0;
                                let got = if literal {
                                    rule.keep_at::<true>(c, xy, t)
                                } else {
                                    rule.keep_at::<false>(c, xy, t)
                                };
                                assert_eq!(got, want, "{params:?} {c:?} at ({x}, {y}, {t})");
                            }
                        }
                    }
                }
            }
        }
    }
}
