//! The per-event loop of the filter chain and the cell state it reads and writes.
//!
//! One general loop, monomorphised over the hot-pixel rule, the polarity filter, whether it
//! records the first event of each cell for a later fix-up (a piece of the stream processed
//! without the state before it; see `chain`), and what it does with each decision (a [`Sink`]);
//! and a lean loop for calls that want only the decisions (no statistics, no polarity filter),
//! which can validate the columns in the same pass.

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

use super::config::{Filter, FilterConfig, HotPixelRule};
use super::stats::{LANE_CAPACITY, Lanes, Packets};
use crate::events::Events;

/// State of one `s x s` cell: the last event's time and pixel. `repr(C)`: the AVX-512 loop
/// gathers and scatters `t` at byte 0 and `xy` at byte 8 of each 16-byte cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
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
/// one-cell-padded copy for the polarity filter when it is on. Large grids lie on huge pages
/// (`huge_pages`): at 1280 x 720, s = 1 the cells are 14.7 MB, read at random.
#[derive(Debug)]
pub(crate) struct Grid {
    pub shift: u32,
    pub cells_w: usize,
    pub cells: Vec<Cell>,
    /// `(cells_w + 2) x (rows + 2)`, border cells never seen; empty when polarity is off.
    pub pol: Vec<PolCell>,
}

impl Grid {
    /// The grid of a `width` x `height` sensor, nothing seen; made fallibly (an allocator that
    /// refuses, e.g. under an address-space limit, is [`crate::Error::OutOfMemory`], not an abort).
    pub fn new(width: u16, height: u16, config: &FilterConfig) -> crate::error::Result<Self> {
        let shift = config.shift();
        let s = config.subsample as usize;
        let cells_w = (width as usize).div_ceil(s);
        let cells_h = (height as usize).div_ceil(s);
        let pol_len = if config.polarity { (cells_w + 2) * (cells_h + 2) } else { 0 };
        let cells = crate::limits::try_filled(cells_w * cells_h, UNSEEN, || "filter grid".into())?;
        let pol = crate::limits::try_filled(pol_len, POL_UNSEEN, || "polarity grid".into())?;
        Ok(Self { shift, cells_w, cells, pol })
    }

    /// The same geometry with nothing seen; made fallibly, as [`Grid::new`].
    pub fn blank_like(&self) -> crate::error::Result<Self> {
        let cells = crate::limits::try_filled(self.cells.len(), UNSEEN, || "filter grid".into())?;
        let pol = crate::limits::try_filled(self.pol.len(), POL_UNSEEN, || "polarity grid".into())?;
        Ok(Self { cells, pol, ..*self })
    }

    /// A copy (the state saved to undo a failed call); made fallibly, as [`Grid::new`].
    pub fn try_clone(&self) -> crate::error::Result<Self> {
        let cells = crate::limits::try_copied(&self.cells, || "filter grid".into())?;
        let pol = crate::limits::try_copied(&self.pol, || "polarity grid".into())?;
        Ok(Self { cells, pol, ..*self })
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
    /// Which lean loop runs ([`Lean::chosen`]).
    pub lean: Lean,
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
            lean: Lean::chosen(),
        }
    }

    /// The pattern of an event in a cell never seen: First Event and Background Activity.
    pub fn unseen_pattern(&self) -> u8 {
        (Filter::FirstEvent.bit() | Filter::BackgroundActivity.bit()) & self.enabled
    }
}

/// Forces the lean loop a chain made now runs: `portable`, `avx2` or `avx512` (any case).
/// Unset, the chain takes the fastest the CPU has (AVX-512, then AVX2, then portable); a forced
/// loop the CPU lacks falls back to the next one down, and [`filter_kernel_note`] says so. For
/// benchmarks and tests; read when a chain is made.
pub const KERNEL_ENV: &str = "DMT22_KERNEL";

/// Set (to anything), the same as `DMT22_KERNEL=portable` (the older switch, kept).
pub const NO_AVX512_ENV: &str = "DMT22_NO_AVX512";

/// The lean loop a chain runs, with the proof that the CPU has what it needs.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Lean {
    /// [`scalar_keep`], one event at a time, on any target.
    Portable,
    /// Eight events at a time with AVX2 (`kernel/avx2.rs`).
    #[cfg(target_arch = "x86_64")]
    Avx2(avx2::Avx2),
    /// Eight events at a time with AVX-512 (`kernel/avx512.rs`).
    #[cfg(target_arch = "x86_64")]
    Avx512(avx512::Avx512),
}

/// The lean loops by their [`KERNEL_ENV`] value and name, the slowest first.
const KERNELS: [(&str, &str); 3] = [("portable", "portable"), ("avx2", "AVX2"), ("avx512", "AVX-512")];

impl Lean {
    /// Its name: `"portable"`, `"AVX2"` or `"AVX-512"`.
    pub fn name(self) -> &'static str {
        KERNELS[self.rank()].1
    }

    fn rank(self) -> usize {
        match self {
            Lean::Portable => 0,
            #[cfg(target_arch = "x86_64")]
            Lean::Avx2(_) => 1,
            #[cfg(target_arch = "x86_64")]
            Lean::Avx512(_) => 2,
        }
    }

    /// The fastest loop this CPU runs at or below `rank` (0 portable, 1 AVX2, 2 AVX-512).
    fn best_up_to(rank: usize) -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(cpu) = avx512::Avx512::detect().filter(|_| rank >= 2) {
                return Lean::Avx512(cpu);
            }
            if let Some(cpu) = avx2::Avx2::detect().filter(|_| rank >= 1) {
                return Lean::Avx2(cpu);
            }
        }
        let _ = rank;
        Lean::Portable
    }

    /// The loop asked for by the environment (its rank), if it names one; `Err` with the value
    /// when it names none.
    fn asked() -> Result<Option<usize>, String> {
        if std::env::var_os(NO_AVX512_ENV).is_some() {
            return Ok(Some(0));
        }
        let Some(value) = std::env::var_os(KERNEL_ENV) else { return Ok(None) };
        let value = value.to_string_lossy();
        let want = value.trim();
        KERNELS
            .iter()
            .position(|(key, _)| key.eq_ignore_ascii_case(want))
            .map(Some)
            .ok_or_else(|| want.to_owned())
    }

    /// The loop a chain made now runs: the one the environment forces ([`KERNEL_ENV`]) or the
    /// next one down that the CPU has, else the fastest the CPU has.
    pub fn chosen() -> Self {
        Self::best_up_to(Self::asked().ok().flatten().unwrap_or(KERNELS.len() - 1))
    }
}

/// The lean loop a chain made now would run (no statistics, no polarity filter: what `apply`
/// and `keep_mask` run): `"AVX-512"`, `"AVX2"` or `"portable"`, by the CPU and the
/// environment ([`KERNEL_ENV`]). Chains with statistics or the polarity filter run the general
/// loop.
pub fn filter_kernel() -> &'static str {
    Lean::chosen().name()
}

/// The lean loops this CPU runs, the slowest first (`"portable"` always; `"AVX2"` and
/// `"AVX-512"` on x86-64 CPUs with them), whatever the environment asks.
pub fn filter_kernels() -> Vec<&'static str> {
    (0..KERNELS.len()).filter(|&r| Lean::best_up_to(r).rank() == r).map(|r| KERNELS[r].1).collect()
}

/// Why the loop [`filter_kernel`] names is not the one the environment asks for: the CPU lacks
/// it, or [`KERNEL_ENV`] names no loop. `None` when it runs what was asked (or nothing was).
pub fn filter_kernel_note() -> Option<String> {
    let ran = filter_kernel();
    match Lean::asked() {
        Ok(None) => None,
        Ok(Some(rank)) if KERNELS[rank].1 == ran => None,
        Ok(Some(rank)) => Some(format!(
            "{KERNEL_ENV}={} asks for {}, which this CPU lacks: {ran} runs",
            KERNELS[rank].0, KERNELS[rank].1
        )),
        Err(value) => Some(format!(
            "{KERNEL_ENV}={value:?} names no loop (portable, avx2, avx512): {ran} runs, the fastest this CPU has"
        )),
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
    /// Writes each event at the next free slot (compaction), not at the event's index.
    const COMPACTS: bool;

    /// For a compacting sink: events `xs[j], ...` written from slot `k`, each kept where bit 0
    /// of `flags[j]` is set; returns the next free slot. Column by column, so each pass holds
    /// few values. Unused by other sinks.
    fn put_chunk(&mut self, k: usize, flags: &[u8], cols: (&[u16], &[u16], &[i64], &[bool])) -> usize;

    /// Take event `i`; `kept` is the number kept before it. Returns the new number kept.
    /// (Scalars, not a struct: they stay in registers in the hot loop.)
    #[allow(clippy::too_many_arguments)]
    fn put(&mut self, kept: usize, i: usize, x: u16, y: u16, t: i64, p: bool, keep: bool) -> usize;

    /// The sink for events `first..first + n` of this one, indexed from 0 (a mask cut to those
    /// `n` flags, so that the loop's stores need no bounds checks); panics when it is shorter.
    fn fit(self, first: usize, n: usize) -> Self;

    /// The slices behind the sink, for the AVX-512 loop.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    fn wide(&mut self) -> Wide<'_>;
}

/// Where a piece of a call writes its decisions; hands out one [`Sink`] per block.
pub(crate) trait Output {
    type Sink<'s>: Sink
    where
        Self: 's;
    /// The sink for events `start..end` of the piece, `kept` of which were kept before `start`.
    fn sink(&mut self, start: usize, end: usize, kept: usize) -> Self::Sink<'_>;
}

/// A keep mask as long as the piece (an [`Output`]) or the block (its [`Sink`]); a sink
/// writes `keep` and leaves the count to the kernel's lanes.
pub(crate) struct MaskOut<'m>(pub &'m mut [bool]);

impl Sink for MaskOut<'_> {
    const COMPACTS: bool = false;

    fn put_chunk(&mut self, _k: usize, _flags: &[u8], _cols: (&[u16], &[u16], &[i64], &[bool])) -> usize {
        unreachable!("a mask is written by `put`")
    }

    #[inline(always)]
    fn put(&mut self, kept: usize, i: usize, _x: u16, _y: u16, _t: i64, _p: bool, keep: bool) -> usize {
        self.0[i] = keep;
        kept
    }

    fn fit(self, first: usize, n: usize) -> Self {
        MaskOut(&mut self.0[first..first + n])
    }

    fn wide(&mut self) -> Wide<'_> {
        Wide::Mask(self.0)
    }
}

impl Output for MaskOut<'_> {
    type Sink<'s>
        = MaskOut<'s>
    where
        Self: 's;
    /// The piece's decisions `start..end`: one bool per event.
    fn sink(&mut self, start: usize, end: usize, _kept: usize) -> MaskOut<'_> {
        MaskOut(&mut self.0[start..end])
    }
}

/// Columns that kept events are written into. As an [`Output`], as long as the events given
/// or the piece; as a [`Sink`], at least as long as the events up to the last kept one: every
/// event is written at the next free slot, which advances only when the event is kept (no
/// branch on the decision).
pub struct ColumnsOut<'o> {
    pub x: &'o mut [u16],
    pub y: &'o mut [u16],
    pub t: &'o mut [i64],
    pub p: &'o mut [bool],
}

impl Sink for ColumnsOut<'_> {
    const COMPACTS: bool = true;

    fn put_chunk(
        &mut self,
        k: usize,
        flags: &[u8],
        (xs, ys, ts, ps): (&[u16], &[u16], &[i64], &[bool]),
    ) -> usize {
        compact_columns((self.x, self.y), k, flags, (xs, ys));
        compact_columns((self.t, self.p), k, flags, (ts, ps))
    }

    #[inline(always)]
    fn put(&mut self, k: usize, _i: usize, x: u16, y: u16, t: i64, p: bool, keep: bool) -> usize {
        self.x[k] = x;
        self.y[k] = y;
        self.t[k] = t;
        self.p[k] = p;
        k + keep as usize
    }

    /// Columns are written at the next free slot, not at the event's index: nothing to cut.
    fn fit(self, _first: usize, _n: usize) -> Self {
        self
    }

    fn wide(&mut self) -> Wide<'_> {
        Wide::Columns(self.x, self.y, self.t, self.p)
    }
}

impl Output for ColumnsOut<'_> {
    type Sink<'s>
        = ColumnsOut<'s>
    where
        Self: 's;
    /// The columns from slot `kept` on. `kept <= start`, so the block's `end - start` slots
    /// from `kept` are inside the columns.
    fn sink(&mut self, _start: usize, _end: usize, kept: usize) -> ColumnsOut<'_> {
        ColumnsOut {
            x: &mut self.x[kept..],
            y: &mut self.y[kept..],
            t: &mut self.t[kept..],
            p: &mut self.p[kept..],
        }
    }
}

/// `(a[j], b[j])` written at the next free slot of the outputs from `k`, which advances where
/// bit 0 of `flags[j]` is set (every event is written; no branch on the decision). Two columns
/// a pass: few enough values to stay in registers. Returns the next free slot. Panics unless
/// the outputs hold `k + flags.len()` slots.
#[inline(always)]
fn compact_columns<A: Copy, B: Copy>(
    (out_a, out_b): (&mut [A], &mut [B]),
    k: usize,
    flags: &[u8],
    (a, b): (&[A], &[B]),
) -> usize {
    let m = flags.len();
    let (out_a, out_b, a, b) = (&mut out_a[k..k + m], &mut out_b[k..k + m], &a[..m], &b[..m]);
    let mut at = 0;
    for j in 0..m {
        out_a[at] = a[j];
        out_b[at] = b[j];
        at += (flags[j] & 1) as usize;
    }
    k + at
}

/// A sink's slices, for the AVX-512 loop, which writes eight decisions at a time.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) enum Wide<'s> {
    Mask(&'s mut [bool]),
    Columns(&'s mut [u16], &'s mut [u16], &'s mut [i64], &'s mut [bool]),
}

/// Where a vector loop stopped: the events it took (a multiple of eight), the output slots it
/// used, whether a checked event failed, and the last timestamp taken (the check's `before`).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct Done {
    pub events: usize,
    pub slots: usize,
    pub bad: bool,
    pub before: i64,
}

/// Record the lanes of `first` (a vector's provisional first events of their cells; event
/// `index` and output slot `slot` for lane 0) as fix-ups, for the vector loops. Out of the loop:
/// it runs at most once per cell and piece.
#[cold]
#[inline(never)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn record_fixups(fixups: &mut Vec<Fixup>, first: u8, keep: u8, (index, slot): (usize, usize), compact: bool) {
    let mut bits = first;
    while bits != 0 {
        let lane = bits.trailing_zeros() as usize;
        // Compacted slots advance with each kept lane before this one; a mask's do not.
        let before = if compact { (keep & ((1u8 << lane) - 1)).count_ones() as usize } else { 0 };
        fixups.push(Fixup { index: index + lane, slot: slot + before, keep: false });
        bits &= bits - 1;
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

    /// [`KeepRule::keep_at`] as a table: bit `seen << 2 | in_range << 1 | hot` is the decision
    /// for an event in a cell seen or not, its gap in the range or not, on the cell's hot pixel
    /// (by the rule) or not.
    fn table(&self) -> u32 {
        let mut table = 0;
        for at in 0..8u32 {
            let (seen, in_range, hot) = (at & 4 != 0, at & 2 != 0, at & 1 != 0);
            let keep = (seen & self.any & in_range & !(self.hot_pixel & hot)) | (!seen & self.unseen_keep);
            table |= (keep as u32) << at;
        }
        table
    }

    /// The decision for an event at `xy` (`x << 16 | y`) and time `now_t` against cell state `c`,
    /// given `table` = [`KeepRule::table`] (computed once per call, outside the loop).
    #[inline(always)]
    fn keep_at<const LITERAL: bool>(&self, table: u32, c: Cell, xy: u32, now_t: i64) -> bool {
        let gap = (now_t as u64).wrapping_sub(c.t as u64);
        let in_range = gap.wrapping_sub(self.lo) <= self.span;
        // An unseen cell's xy (0xFFFF, 0xFFFF) matches no pixel, row or column.
        let hot = if LITERAL { (c.xy >> 16 == xy >> 16) | (c.xy as u16 == xy as u16) } else { c.xy == xy };
        let at = (c.seen() as u32) << 2 | (in_range as u32) << 1 | hot as u32;
        (table >> at) & 1 != 0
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
/// clock, no pattern bits, one range test per event ([`KeepRule`]): AVX-512 for the full
/// vectors where the CPU has it, then [`scalar_keep`] for the rest. Returns (slots used, slots used), as `run_impl` without
/// statistics. With `CHECK` the columns are validated in the same pass (`check` = width, height
/// and the timestamp before them): `None` when an event fails, and then the grid, the sink and
/// the fix-ups hold scratch for the caller to undo.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
// The sink is borrowed mutably only by the vector loops, which are x86-64 only.
#[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))]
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
    let (width, height, before) = check;
    // All full vectors of eight in AVX-512 or AVX2 where the CPU has it; the scalar loop below
    // takes the rest (or everything) from event `done`, output slot `k` and timestamp `before`.
    let wide: Option<Done> = match params.lean {
        Lean::Portable => None,
        #[cfg(target_arch = "x86_64")]
        Lean::Avx2(cpu) => Some(avx2::run_keep::<LITERAL, FIXUP, CHECK>(
            cpu,
            &rule,
            grid,
            (xs, ys, ts, ps),
            check,
            sink.wide(),
            fixups,
            (base, slot_base),
        )),
        #[cfg(target_arch = "x86_64")]
        Lean::Avx512(cpu) => Some(avx512::run_keep::<LITERAL, FIXUP, CHECK>(
            cpu,
            &rule,
            grid,
            (xs, ys, ts, ps),
            check,
            sink.wide(),
            fixups,
            (base, slot_base),
        )),
    };
    let wide = wide.map(|d| (d.events, d.slots, d.bad, d.before));
    let (done, k, bad, before) = wide.unwrap_or((0, 0, false, before));
    let rest = (&xs[done..], &ys[done..], &ts[done..], &ps[done..]);
    let fix = (fixups, (base + done, slot_base));
    let (k, tail_bad) = scalar_keep::<S, LITERAL, FIXUP, CHECK>(
        &rule,
        grid,
        rest,
        (width, height, before),
        sink,
        done,
        k,
        fix,
    );
    let bad = bad || tail_bad;
    (!bad).then_some((k, k))
}

/// Events per chunk of the compacting loop's two passes.
const CHUNK: usize = 512;

/// The portable lean loop: events `xs` (index `first` of the sink on), from output slot `k`;
/// returns the slots used and whether a checked event failed. Kept short so that everything it
/// reads lives in registers: no forwarding of the previous event's cell (a select there became
/// a branch on "same cell as the last event", mispredicted in runs of one pixel; the store just
/// made is read back through the CPU's store forwarding instead), the sensor check as one add
/// on the packed pixel, and the mask sink cut to the events so its stores need no bounds check.
/// Not inlined: alone, its values get registers (inlined into the chain's block loop, the
/// constants were spilled and reloaded every event).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn scalar_keep<S: Sink, const LITERAL: bool, const FIXUP: bool, const CHECK: bool>(
    rule: &KeepRule,
    grid: &mut Grid,
    (xs, ys, ts, ps): (&[u16], &[u16], &[i64], &[bool]),
    (width, height, before): (u16, u16, i64),
    sink: S,
    first: usize,
    mut k: usize,
    (fixups, (base, slot_base)): (&mut Vec<Fixup>, (usize, usize)),
) -> (usize, bool) {
    let n = xs.len();
    let (xs, ys, ts, ps) = (&xs[..n], &ys[..n], &ts[..n], &ps[..n]);
    if n == 0 || grid.cells.is_empty() {
        return (k, false);
    }
    let mut sink = sink.fit(first, n);
    let (shift, cells_w) = (grid.shift, grid.cells_w);
    let cells = &mut grid.cells[..];
    let last_cell = cells.len() - 1;
    // x < width and y < height at once: `(x << 32 | y) + limits` sets bit 63 or bit 31 exactly
    // when x >= width or y >= height (x, y < 2^16 <= 2^31, so no carry crosses bit 32). A
    // timestamp before the previous one sets bit 63 too.
    let limits = ((1u64 << 31) - width as u64) << 32 | ((1u64 << 31) - height as u64);
    let mut off = if CHECK { ((ts[0] < before) as u64) << 63 } else { 0 };
    // The decision as one bit of a table indexed by (seen, in range, hot pixel), so the switches
    // take one register.
    let table = rule.table();
    // One event's cell update and decision: bit 0 keep (or kept provisionally), bit 1 the
    // piece's first event in its cell (a fix-up to record).
    let mut decide = |i: usize, off: &mut u64| -> u8 {
        let (x, y, t) = (xs[i], ys[i], ts[i]);
        let mut ci = ((y as usize) >> shift) * cells_w + ((x as usize) >> shift);
        if CHECK {
            *off |= ((x as u64) << 32 | y as u64).wrapping_add(limits);
            // The previous timestamp read again (from L1) rather than held in a register.
            *off |= ((t < ts[i.saturating_sub(1)]) as u64) << 63;
            // A bad event's cell index is clamped so that it stays inside the grid (its block
            // is undone).
            ci = ci.min(last_cell);
        }
        let xy = (x as u32) << 16 | y as u32;
        let c = cells[ci];
        cells[ci] = Cell { t, xy };
        let first_here = FIXUP && !c.seen();
        (rule.keep_at::<LITERAL>(table, c, xy, t) | first_here) as u8 | (first_here as u8) << 1
    };
    if !S::COMPACTS {
        for i in 0..n {
            let d = decide(i, &mut off);
            if FIXUP && d & 2 != 0 {
                fixups.push(Fixup { index: base + i, slot: slot_base + k, keep: false });
            }
            k = sink.put(k, i, xs[i], ys[i], ts[i], ps[i], d & 1 != 0);
        }
    } else {
        // Compaction in two passes over chunks that stay in L1: the decisions, then the
        // writes. In one pass each event's output slot hangs on the decision before it, which
        // hangs on a cell load, and a cell load the CPU has seen read a store just made may
        // wait for the addresses of the slot stores before it (a guess: this machine's guest
        // has no counters). Measured on an AMD EPYC without AVX-512: one pass 105 M events/s,
        // these two 112-118, the mask loop alone 224-234.
        let mut flags = [0u8; CHUNK];
        let mut start = 0;
        while start < n {
            let m = (n - start).min(CHUNK);
            for (j, f) in flags[..m].iter_mut().enumerate() {
                *f = decide(start + j, &mut off);
            }
            if FIXUP {
                let mut slot = k;
                for (j, &d) in flags[..m].iter().enumerate() {
                    if d & 2 != 0 {
                        fixups.push(Fixup { index: base + start + j, slot: slot_base + slot, keep: false });
                    }
                    slot += (d & 1) as usize;
                }
            }
            let end = start + m;
            let chunk = (&xs[start..end], &ys[start..end], &ts[start..end], &ps[start..end]);
            k = sink.put_chunk(k, &flags[..m], chunk);
            start = end;
        }
    }
    (k, off & (1 << 63 | 1 << 31) != 0)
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
    use proptest::prelude::*;

    use super::*;
    use crate::events::Columns;

    /// One lean-loop call for [`wide_loop_equals_scalar_loop`].
    #[derive(Clone, Debug)]
    struct Call {
        width: u16,
        height: u16,
        shift: u32,
        enabled: u8,
        literal: bool,
        dt_ba_us: i64,
        dt_refr_us: i64,
        /// Events run first through the scalar loop, so the call starts on a used grid.
        prefix: usize,
        x: Vec<u16>,
        y: Vec<u16>,
        t: Vec<i64>,
        p: Vec<bool>,
        compact: bool,
        check: bool,
        /// Record fix-ups from these bases (piece index, output slot).
        fixups: Option<(usize, usize)>,
    }

    /// Streams whose events often share a cell within eight (few cells, runs of one pixel),
    /// with gaps around the time constants; with checks, sometimes one bad event.
    fn call() -> impl Strategy<Value = Call> {
        call_of(300)
    }

    /// [`call`] with up to `max_n` events.
    fn call_of(max_n: usize) -> impl Strategy<Value = Call> {
        let sensor = (1u16..40, 1u16..30, 0u32..3);
        let rule = (0u8..16, any::<bool>(), 0i64..40, 0i64..15);
        let shape = (any::<bool>(), any::<bool>(), prop::option::of((0usize..1000, 0usize..1000)));
        (sensor, rule, shape, 0usize..max_n, prop::option::of((0usize..max_n, 0u8..3)), any::<u64>())
            .prop_map(
                |((width, height, shift), (enabled, literal, dt_ba_us, dt_refr_us), shape, n, bad, seed)| {
                    let (compact, check, fixups) = shape;
                    let mut state = seed | 1;
                    let mut next = move |m: u64| {
                        state ^= state << 13;
                        state ^= state >> 7;
                        state ^= state << 17;
                        state % m
                    };
                    let (mut x, mut y, mut t, mut p) = (vec![], vec![], vec![], vec![]);
                    let mut now = next(1000) as i64 - 500;
                    while x.len() < n {
                        let (px, py) = (next(width as u64) as u16, next(height as u64) as u16);
                        for _ in 0..1 + next(4) {
                            now += next(14) as i64;
                            x.push(px);
                            y.push(py);
                            t.push(now);
                            p.push(next(2) == 1);
                        }
                    }
                    let prefix = next(x.len() as u64 + 1) as usize;
                    if let Some((at, kind)) = bad.filter(|_| check && x.len() > prefix) {
                        let i = prefix + at % (x.len() - prefix);
                        match kind {
                            0 => x[i] = width,
                            1 => y[i] = height + 3,
                            _ => t[i] = t[i.saturating_sub(1)] - 1,
                        }
                    }
                    Call {
                        width,
                        height,
                        shift,
                        enabled,
                        literal,
                        dt_ba_us,
                        dt_refr_us,
                        prefix,
                        x,
                        y,
                        t,
                        p,
                        compact,
                        check,
                        fixups,
                    }
                },
            )
    }

    /// What a lean-loop call left: its result, the cells, the fix-ups and the output slots it
    /// filled (a mask whole; compacted columns up to the slots used).
    type Outcome = (Option<(usize, usize)>, Vec<Cell>, Vec<(usize, usize)>, Vec<(u16, u16, i64, bool)>);

    /// The vector loops this CPU runs, whatever the environment asks.
    fn vector_loops() -> Vec<Lean> {
        (1..KERNELS.len()).map(Lean::best_up_to).filter(|l| l.rank() > 0).fold(Vec::new(), |mut v, l| {
            if v.last().is_none_or(|o: &Lean| o.rank() < l.rank()) {
                v.push(l);
            }
            v
        })
    }

    /// The loops named as available are the ones the CPU runs, the portable one first.
    #[test]
    fn loops_by_name() {
        let names = filter_kernels();
        assert_eq!(names[0], "portable");
        let vector: Vec<&str> = vector_loops().into_iter().map(Lean::name).collect();
        assert_eq!(names[1..], vector[..]);
        assert!(names.contains(&filter_kernel()) || filter_kernel_note().is_some());
    }

    fn run_call(c: &Call, wide: Lean) -> Outcome {
        run_call_with(c, wide, false)
    }

    /// [`run_call`]; with `general` (and no checks) the call runs the general loop (statistics
    /// on) instead of the lean one.
    fn run_call_with(c: &Call, wide: Lean, general: bool) -> Outcome {
        let config = FilterConfig { subsample: 1 << c.shift, ..FilterConfig::default() };
        let mut params = Params::new(&config);
        (params.enabled, params.literal, params.stats, params.lean) =
            (c.enabled, c.literal, false, Lean::Portable);
        (params.dt_ba_us, params.dt_refr_us) = (c.dt_ba_us, c.dt_refr_us);
        let mut grid = Grid::new(c.width, c.height, &config).unwrap();
        let mut packets = Packets::new(None);
        let k = c.prefix;
        let head = Columns::new(&c.x[..k], &c.y[..k], &c.t[..k], &c.p[..k]);
        let mut scratch = vec![false; k];
        run(
            &params,
            &mut grid,
            Events::trusted(head, c.width, c.height),
            &mut packets,
            MaskOut(&mut scratch),
            None,
        );
        params.lean = wide;
        params.stats = general && !c.check;
        let cols = (&c.x[k..], &c.y[k..], &c.t[k..], &c.p[k..]);
        let n = cols.0.len();
        let mut fixups = Vec::new();
        let fix = c.fixups.map(|(base, slot)| (&mut fixups, base, slot));
        let (mut mask, mut ox, mut oy, mut ot, mut op) =
            (vec![false; n], vec![0; n], vec![0; n], vec![0; n], vec![false; n]);
        let previous = k.checked_sub(1).map(|i| c.t[i]);
        let done = match (c.compact, c.check) {
            (false, true) => {
                run_checking(&params, &mut grid, cols, (c.width, c.height), previous, MaskOut(&mut mask), fix)
            }
            (true, true) => {
                let out = ColumnsOut { x: &mut ox, y: &mut oy, t: &mut ot, p: &mut op };
                run_checking(&params, &mut grid, cols, (c.width, c.height), previous, out, fix)
            }
            (compact, false) => {
                let events = Events::trusted(Columns::new(cols.0, cols.1, cols.2, cols.3), c.width, c.height);
                Some(if compact {
                    let out = ColumnsOut { x: &mut ox, y: &mut oy, t: &mut ot, p: &mut op };
                    run(&params, &mut grid, events, &mut packets, out, fix)
                } else {
                    run(&params, &mut grid, events, &mut packets, MaskOut(&mut mask), fix)
                })
            }
        };
        let slots = done.map_or(0, |d| d.1);
        let written = if c.compact {
            (0..slots).map(|i| (ox[i], oy[i], ot[i], op[i])).collect()
        } else {
            mask.iter().map(|&m| (0, 0, 0, m)).collect()
        };
        if done.is_none() {
            // A failed check leaves scratch for the caller to undo; only the verdict counts.
            return (None, vec![], vec![], vec![]);
        }
        let fixups = fixups.iter().map(|f| (f.index, f.slot)).collect();
        (done, grid.cells, fixups, written)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Each vector loop this CPU runs (AVX2, AVX-512) against the portable loop: the same
        /// decisions, cells, fix-ups, compacted columns and check verdicts, for masks and
        /// columns, with and without fix-ups and checks, both hot-pixel rules and every switch
        /// set. (A CPU without them has none to compare; `vector_loops` names them.)
        #[test]
        fn wide_loop_equals_scalar_loop(c in call()) {
            let portable = run_call(&c, Lean::Portable);
            for wide in vector_loops() {
                prop_assert_eq!(run_call(&c, wide), portable.clone(), "{} {:?}", wide.name(), c);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// The lean loop (the portable one: its compaction goes in chunks of [`CHUNK`]
        /// events, so the streams are longer than a chunk) against the general loop: the same
        /// decisions, cells, fix-ups and compacted columns.
        #[test]
        fn lean_loop_equals_general_loop(c in call_of(3 * CHUNK)) {
            let (lean, general) = (run_call_with(&c, Lean::Portable, false), run_call_with(&c, Lean::Portable, true));
            if c.check {
                prop_assert_eq!(lean, general, "{:?}", c);
            } else {
                // The general loop also counts the kept events (its first result).
                prop_assert_eq!((lean.0.map(|d| d.1), lean.1, lean.2, lean.3), (general.0.map(|d| d.1), general.1, general.2, general.3), "{:?}", c);
            }
        }
    }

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
                        lean: Lean::Portable,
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
                                let table = rule.table();
                                let got = if literal {
                                    rule.keep_at::<true>(table, c, xy, t)
                                } else {
                                    rule.keep_at::<false>(table, c, xy, t)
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
