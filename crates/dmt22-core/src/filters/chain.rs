//! The stateful filter chain: validation fused with filtering, streaming over packets, exact
//! statistics, and the split of one call across threads.
//!
//! Validation: a call's columns are checked block by block just before each block is filtered,
//! so the input is read from memory once. An error in a later block restores the state saved at
//! the start of the call, so a failed call changes nothing.
//!
//! Threads: the state before event `i` is, per cell, the last event of that cell before `i`; it
//! never depends on a decision. So a call is cut in time into pieces; the first piece runs on the
//! chain's state, the others on blank grids, recording each cell's first event. Those (at most
//! one per cell and piece) are then decided again against the true state, which is the previous
//! pieces' grids laid over each other. The result equals the one-thread result bit for bit.
//! The polarity filter looks at neighbouring cells, so with it on a call runs on one thread.

use super::config::FilterConfig;
use super::kernel::{self, ColumnsOut, CompactSink, Grid, MaskOut, Output, Params, Sink};
use super::stats::{FilterStats, Packets};
use crate::error::{Error, Result};
use crate::events::{Columns, Events, OwnedEvents, check_columns, check_sensor};

/// Pieces are at least this many events, so threads pay off (the blank grid and fix-ups cost
/// O(cells) per piece).
pub const MIN_EVENTS_PER_THREAD: usize = 1 << 19;

use crate::events::{VALIDATE_BLOCK as BLOCK, VALIDATE_FIRST};

/// The kept events of a call.
pub type Kept = OwnedEvents;

fn columns_out(out: &mut OwnedEvents) -> ColumnsOut<'_> {
    ColumnsOut { x: &mut out.x, y: &mut out.y, t: &mut out.t, p: &mut out.p }
}

/// A filter chain with its state, for one sensor. Feed it packets in time order with
/// [`FilterChain::process`] or [`FilterChain::process_mask`]; any split of a stream into packets
/// gives the same kept events and statistics as one call on the whole stream.
#[derive(Clone, Debug)]
pub struct FilterChain {
    config: FilterConfig,
    params: Params,
    width: u16,
    height: u16,
    grid: Grid,
    packets: Packets,
    last_t: Option<i64>,
}

/// One piece of a call processed apart from the chain's state.
struct Piece {
    grid: Grid,
    packets: Packets,
    fixups: Vec<usize>,
}

/// What filtering one piece needs besides its state.
#[derive(Clone, Copy)]
struct Setup {
    params: Params,
    width: u16,
    height: u16,
}

impl Setup {
    /// Validate and filter `cols` (indices `base..` of the call; `previous` = the timestamp
    /// before it) block by block; returns the number kept. `validated`: already checked whole.
    #[allow(clippy::too_many_arguments)]
    fn filter<O: Output>(
        &self,
        grid: &mut Grid,
        packets: &mut Packets,
        cols: Columns<'_>,
        base: usize,
        previous: Option<i64>,
        validated: bool,
        out: &mut O,
        mut fixups: Option<&mut Vec<usize>>,
    ) -> Result<usize> {
        let n = cols.len();
        let mut kept = 0;
        let mut start = 0;
        while start < n {
            let end = if validated { n } else { (start + BLOCK).min(n) };
            let b = cols.slice(start, end);
            if !validated {
                let prev = if start == 0 { previous } else { Some(cols.t[start - 1]) };
                check_columns(b.x, b.y, b.t, self.width, self.height, prev, base + start)?;
            }
            let events = Events::trusted(b.x, b.y, b.t, b.p, self.width, self.height);
            let fix = fixups.as_deref_mut().map(|f| (f, start));
            kept += kernel::run(&self.params, grid, events, packets, out.sink(start, end, kept), fix);
            start = end;
        }
        Ok(kept)
    }
}

impl FilterChain {
    /// A chain for a `width` x `height` sensor (pixels). Errors on a bad size or configuration.
    pub fn new(width: u32, height: u32, config: FilterConfig) -> Result<Self> {
        let (width, height) = check_sensor(width, height)?;
        config.validate()?;
        Ok(Self {
            params: Params::new(&config),
            grid: Grid::new(width, height, &config),
            packets: Packets::new(config.packet_us),
            config,
            width,
            height,
            last_t: None,
        })
    }

    pub fn config(&self) -> &FilterConfig {
        &self.config
    }
    pub fn width(&self) -> u16 {
        self.width
    }
    pub fn height(&self) -> u16 {
        self.height
    }

    /// The same chain without statistics: a little faster, and [`FilterChain::stats`] stays
    /// empty. For one-shot calls that only want the kept events.
    pub fn without_stats(mut self) -> Self {
        self.params.stats = false;
        self
    }

    /// Number of cells of the state: `ceil(width / s) * ceil(height / s)`.
    pub fn cells(&self) -> usize {
        self.grid.cells.len()
    }

    /// Statistics of everything processed since construction or [`FilterChain::reset`].
    pub fn stats(&self) -> FilterStats {
        self.packets.stats()
    }

    /// Forget all state and statistics.
    pub fn reset(&mut self) {
        self.grid.reset();
        self.packets = Packets::new(self.config.packet_us);
        self.last_t = None;
    }

    /// How many threads a call on `n` events uses when `threads` are allowed (0 = all cores).
    pub fn threads_for(&self, n: usize, threads: usize) -> usize {
        if self.config.polarity {
            return 1;
        }
        let threads =
            if threads == 0 { std::thread::available_parallelism().map_or(1, |t| t.get()) } else { threads };
        threads.min(n / MIN_EVENTS_PER_THREAD).max(1)
    }

    /// Filter one packet; returns one `keep` flag per event. `threads`: 0 = all cores.
    ///
    /// Errors, with the state unchanged: unequal column lengths, events for another sensor size,
    /// a coordinate outside the sensor, decreasing timestamps, or a start earlier than the
    /// previous packet's end.
    pub fn process_mask<'a>(&mut self, events: impl Into<Columns<'a>>, threads: usize) -> Result<Vec<bool>> {
        let cols = events.into();
        self.begin(&cols)?;
        let mut mask = vec![false; cols.len()];
        let parts = self.threads_for(cols.len(), threads);
        if parts == 1 {
            self.filter_call(cols, &mut MaskOut(&mut mask))?;
        } else {
            let bounds = split_bounds(cols.len(), parts, 1.0);
            let (head, tail) = mask.split_at_mut(bounds[1]);
            self.in_pieces(cols, &bounds, &mut MaskOut(head), tail)?;
        }
        self.end(&cols);
        Ok(mask)
    }

    /// Filter one packet; returns the kept events. `threads`: 0 = all cores.
    /// Errors as [`FilterChain::process_mask`].
    pub fn process<'a>(&mut self, events: impl Into<Columns<'a>>, threads: usize) -> Result<Kept> {
        let cols = events.into();
        self.begin(&cols)?;
        let n = cols.len();
        let parts = self.threads_for(n, threads);
        let out = if parts == 1 {
            let mut out = OwnedEvents::zeroed(n);
            let kept = self.filter_call(cols, &mut columns_out(&mut out))?;
            out.truncate(kept);
            out
        } else {
            // The first piece starts from the true state, so it writes its kept events straight
            // into the output; the others write masks, gathered after their fix-ups. The first
            // piece does more per event, so it gets a smaller share.
            let bounds = split_bounds(n, parts, FUSED_COST);
            let mut out = OwnedEvents::zeroed(n);
            let mut tail = vec![false; n - bounds[1]];
            let first_kept = self.in_pieces(cols, &bounds, &mut columns_out(&mut out), &mut tail)?;
            let total = gather_in_parallel(cols.slice(bounds[1], n), &tail, &mut out, first_kept, parts);
            out.truncate(total);
            out
        };
        self.end(&cols);
        Ok(out)
    }

    fn setup(&self) -> Setup {
        Setup { params: self.params, width: self.width, height: self.height }
    }

    /// Checks that need no pass over the events; nothing is changed.
    fn begin(&mut self, cols: &Columns<'_>) -> Result<()> {
        let n = cols.len();
        if cols.y.len() != n || cols.t.len() != n || cols.p.len() != n {
            return Err(Error::LengthMismatch { x: n, y: cols.y.len(), t: cols.t.len(), p: cols.p.len() });
        }
        if let Some((w, h)) = cols.sensor
            && (w, h) != (self.width, self.height)
        {
            return Err(Error::InvalidConfig {
                name: "sensor size",
                reason: format!(
                    "the events are for a {w} x {h} sensor but the chain was built for {} x {}",
                    self.width, self.height
                ),
            });
        }
        if let (Some(&first), Some(previous)) = (cols.t.first(), self.last_t)
            && first < previous
        {
            return Err(Error::UnsortedAcrossCalls { value: first, previous });
        }
        Ok(())
    }

    /// Start the packet clock of a non-empty call (undone by restoring a packets mark).
    fn start_packets(&mut self, first: i64) {
        // The packet clock starts at the stream's first event, before any piece is cut.
        self.packets.t0.get_or_insert(first);
        if self.config.packet_us.is_none() {
            self.packets.start_call(first);
        }
    }

    fn end(&mut self, cols: &Columns<'_>) {
        if let Some(&last) = cols.t.last() {
            self.last_t = Some(last);
            if self.config.packet_us.is_none() {
                self.packets.close();
            }
        }
    }

    /// The whole call on this thread; on error the state is as before the call.
    fn filter_call<O: Output>(&mut self, cols: Columns<'_>, out: &mut O) -> Result<usize> {
        let Some(&first) = cols.t.first() else { return Ok(0) };
        let n = cols.len();
        let validated = n <= VALIDATE_FIRST;
        if validated {
            check_columns(cols.x, cols.y, cols.t, self.width, self.height, None, 0)?;
        }
        let mark = self.packets.mark();
        let saved = (!validated).then(|| self.grid.clone());
        self.start_packets(first);
        let setup = self.setup();
        let result = setup.filter(&mut self.grid, &mut self.packets, cols, 0, None, validated, out, None);
        if result.is_err() {
            self.packets.restore(mark);
            if let Some(grid) = saved {
                self.grid = grid;
            }
        }
        result
    }

    /// Filter `cols` in pieces `bounds[k]..bounds[k + 1]` on as many threads: the first into
    /// `first_out`, the others into `tail_mask` (indices from `bounds[1]`). Returns the kept
    /// count of the first piece (0 for a mask without statistics). On error the state is as
    /// before the call.
    fn in_pieces<O: Output + Send>(
        &mut self,
        cols: Columns<'_>,
        bounds: &[usize],
        first_out: &mut O,
        tail_mask: &mut [bool],
    ) -> Result<usize> {
        let saved_grid = self.grid.clone();
        let mark = self.packets.mark();
        self.start_packets(cols.t[0]);
        let result = self.pieces(cols, bounds, first_out, tail_mask);
        if result.is_err() {
            self.grid = saved_grid;
            self.packets.restore(mark);
        }
        result
    }

    fn pieces<O: Output + Send>(
        &mut self,
        cols: Columns<'_>,
        bounds: &[usize],
        first_out: &mut O,
        tail_mask: &mut [bool],
    ) -> Result<usize> {
        let tail_bounds: Vec<usize> = bounds[1..].iter().map(|b| b - bounds[1]).collect();
        let masks = split_mut(tail_mask, &tail_bounds);
        let setup = self.setup();
        let template = self.grid.blank_like();
        let detached = self.packets.detached();
        let (grid, packets) = (&mut self.grid, &mut self.packets);
        let (first, rest) = std::thread::scope(|scope| {
            let handles: Vec<_> = masks
                .into_iter()
                .enumerate()
                .map(|(k, m)| {
                    let (start, end) = (bounds[k + 1], bounds[k + 2]);
                    let piece = cols.slice(start, end);
                    let previous = Some(cols.t[start - 1]);
                    let (mut grid, mut packets) = (template.clone(), detached.clone());
                    scope.spawn(move || {
                        let mut fixups = Vec::new();
                        let mut out = MaskOut(m);
                        let fix = Some(&mut fixups);
                        setup.filter(
                            &mut grid,
                            &mut packets,
                            piece,
                            start,
                            previous,
                            false,
                            &mut out,
                            fix,
                        )?;
                        Ok(Piece { grid, packets, fixups })
                    })
                })
                .collect();
            let first =
                setup.filter(grid, packets, cols.slice(0, bounds[1]), 0, None, false, first_out, None);
            let rest: Vec<Result<Piece>> =
                handles.into_iter().map(|h| h.join().expect("filter thread panicked")).collect();
            (first, rest)
        });
        // The first error in time order is the one to report.
        let first_kept = first?;
        let mut pieces = rest.into_iter().collect::<Result<Vec<Piece>>>()?;
        // Decide each piece's first events against the true state, in time order.
        let provisional = setup.params.unseen_pattern();
        for (k, piece) in pieces.iter_mut().enumerate() {
            let start = bounds[k + 1];
            for &i in &piece.fixups {
                let j = start + i;
                let (x, y, t) = (cols.x[j], cols.y[j], cols.t[j]);
                let cell = grid.cells[grid.cell_index(x, y)];
                let truth = kernel::cell_pattern_dyn(&setup.params, cell, x, y, t);
                if truth != provisional {
                    if setup.params.stats {
                        piece.packets.repattern(t, provisional, truth);
                    }
                    tail_mask[j - bounds[1]] = truth == 0;
                }
            }
            grid.overlay(&piece.grid);
        }
        for piece in pieces {
            packets.append(piece.packets);
        }
        Ok(first_kept)
    }
}

/// Cost per event of filtering with compaction relative to filtering into a mask (measured on
/// the benchmark stream), used to shorten the first piece of a threaded `process`.
const FUSED_COST: f64 = 1.5;

/// Bounds of `parts` pieces of `n` events in which the first costs `first_cost` times as much
/// per event as the others, so all take about as long.
fn split_bounds(n: usize, parts: usize, first_cost: f64) -> Vec<usize> {
    let first_share = 1.0 / (1.0 + (parts - 1) as f64 * first_cost);
    let first = ((n as f64 * first_share) as usize).clamp(1, n - (parts - 1));
    let mut bounds = vec![0, first];
    for k in 1..parts {
        bounds.push(first + (n - first) * k / (parts - 1));
    }
    bounds
}

/// Cut `slice` at `bounds` (first 0, last `len`) into disjoint mutable pieces.
fn split_mut<'s, T>(mut slice: &'s mut [T], bounds: &[usize]) -> Vec<&'s mut [T]> {
    let mut out = Vec::with_capacity(bounds.len() - 1);
    for w in bounds.windows(2) {
        let (head, tail) = slice.split_at_mut(w[1] - w[0]);
        out.push(head);
        slice = tail;
    }
    out
}

/// Gather the events of `mask` into `out` from slot `offset` on, cutting the work into `parts`
/// equal pieces on as many threads; returns `offset` plus the number gathered.
fn gather_in_parallel(
    cols: Columns<'_>,
    mask: &[bool],
    out: &mut Kept,
    offset: usize,
    parts: usize,
) -> usize {
    let n = cols.len();
    let bounds: Vec<usize> = (0..=parts).map(|k| n * k / parts).collect();
    let counts: Vec<usize> = std::thread::scope(|scope| {
        let handles: Vec<_> = bounds
            .windows(2)
            .map(|w| {
                let piece = &mask[w[0]..w[1]];
                scope.spawn(move || piece.iter().map(|&m| m as usize).sum::<usize>())
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("count thread panicked")).collect()
    });
    let mut offsets = vec![offset];
    for c in &counts {
        offsets.push(offsets.last().copied().unwrap_or(offset) + c);
    }
    let total = offsets[parts];
    let rel: Vec<usize> = offsets.iter().map(|o| o - offset).collect();
    let xs = split_mut(&mut out.x[offset..total], &rel);
    let ys = split_mut(&mut out.y[offset..total], &rel);
    let ts = split_mut(&mut out.t[offset..total], &rel);
    let ps = split_mut(&mut out.p[offset..total], &rel);
    std::thread::scope(|scope| {
        for (k, (((x, y), t), p)) in xs.into_iter().zip(ys).zip(ts).zip(ps).enumerate() {
            let piece = cols.slice(bounds[k], bounds[k + 1]);
            let piece_mask = &mask[bounds[k]..bounds[k + 1]];
            scope.spawn(move || gather(piece, piece_mask, CompactSink { x, y, t, p }));
        }
    });
    total
}

/// Copy the masked events into the sink's columns, exactly as long as the number of `true`s.
fn gather(cols: Columns<'_>, mask: &[bool], mut sink: CompactSink<'_>) {
    // Branch-free writes need a free slot at every step; up to the last kept event there is one.
    let Some(last) = mask.iter().rposition(|&m| m) else { return };
    let mut k = 0;
    #[allow(clippy::needless_range_loop)] // five slices indexed in step
    for i in 0..=last {
        k = sink.put(k, i, cols.x[i], cols.y[i], cols.t[i], cols.p[i], mask[i]);
    }
}

/// Filter a whole stream with a fresh chain (no statistics); returns the kept events.
pub fn apply(events: Events<'_>, config: FilterConfig, threads: usize) -> Result<Kept> {
    FilterChain::new(events.width().into(), events.height().into(), config)?
        .without_stats()
        .process(events, threads)
}

/// Filter a whole stream with a fresh chain (no statistics); returns one `keep` flag per event.
pub fn keep_mask(events: Events<'_>, config: FilterConfig, threads: usize) -> Result<Vec<bool>> {
    FilterChain::new(events.width().into(), events.height().into(), config)?
        .without_stats()
        .process_mask(events, threads)
}
