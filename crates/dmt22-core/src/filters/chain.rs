//! The stateful filter chain: streaming over packets, exact statistics, and the split of one call
//! across threads.
//!
//! Threads: the state before event `i` is, per cell, the last event of that cell before `i`; it
//! never depends on a decision. So a call is cut in time into pieces; the first piece runs on the
//! chain's state, the others on blank grids, recording each cell's first event. Those (at most
//! one per cell and piece) are then decided again against the true state, which is the previous
//! pieces' grids laid over each other. The result equals the one-thread result bit for bit.
//! The polarity filter looks at neighbouring cells, so with it on a call runs on one thread.

use super::config::FilterConfig;
use super::kernel::{self, CompactSink, Grid, MaskSink, Params};
use super::stats::{FilterStats, Packets};
use crate::error::{Error, Result};
use crate::events::{Events, check_sensor};

/// Pieces are at least this many events, so threads pay off (the blank grid and fix-ups cost
/// O(cells) per piece).
pub const MIN_EVENTS_PER_THREAD: usize = 1 << 17;

/// The kept events, as owned columns.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Kept {
    pub x: Vec<u16>,
    pub y: Vec<u16>,
    pub t: Vec<i64>,
    pub p: Vec<bool>,
}

impl Kept {
    fn with_len(n: usize) -> Self {
        Self { x: vec![0; n], y: vec![0; n], t: vec![0; n], p: vec![false; n] }
    }

    fn truncate(&mut self, n: usize) {
        self.x.truncate(n);
        self.y.truncate(n);
        self.t.truncate(n);
        self.p.truncate(n);
        // Shrinking a large allocation is a remap, not a copy.
        self.x.shrink_to_fit();
        self.y.shrink_to_fit();
        self.t.shrink_to_fit();
        self.p.shrink_to_fit();
    }

    /// Number of kept events.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when nothing was kept.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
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
    kept: usize,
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
    /// Errors (state unchanged) when the events are for another sensor size or start earlier
    /// than the previous packet ended.
    pub fn process_mask(&mut self, events: Events<'_>, threads: usize) -> Result<Vec<bool>> {
        self.begin(&events)?;
        let mut mask = vec![false; events.len()];
        let parts = self.threads_for(events.len(), threads);
        if parts == 1 {
            let sink = MaskSink { mask: &mut mask };
            kernel::run(&self.params, &mut self.grid, events, &mut self.packets, sink, None);
        } else {
            self.masks_in_pieces(events, &mut mask, parts);
        }
        self.end(&events);
        Ok(mask)
    }

    /// Filter one packet; returns the kept events. `threads`: 0 = all cores.
    /// Errors as [`FilterChain::process_mask`].
    pub fn process(&mut self, events: Events<'_>, threads: usize) -> Result<Kept> {
        self.begin(&events)?;
        let n = events.len();
        let parts = self.threads_for(n, threads);
        let out = if parts == 1 {
            let mut out = Kept::with_len(n);
            let sink = CompactSink { x: &mut out.x, y: &mut out.y, t: &mut out.t, p: &mut out.p };
            let kept = kernel::run(&self.params, &mut self.grid, events, &mut self.packets, sink, None);
            out.truncate(kept);
            out
        } else {
            let mut mask = vec![false; n];
            let kept = self.masks_in_pieces(events, &mut mask, parts);
            compact_in_pieces(events, &mask, &kept)
        };
        self.end(&events);
        Ok(out)
    }

    fn begin(&mut self, events: &Events<'_>) -> Result<()> {
        if (events.width(), events.height()) != (self.width, self.height) {
            return Err(Error::InvalidConfig {
                name: "sensor size",
                reason: format!(
                    "the events are for a {} x {} sensor but the chain was built for {} x {}",
                    events.width(),
                    events.height(),
                    self.width,
                    self.height
                ),
            });
        }
        if let (Some(&first), Some(previous)) = (events.t().first(), self.last_t)
            && first < previous
        {
            return Err(Error::UnsortedAcrossCalls { value: first, previous });
        }
        if let Some(&first) = events.t().first() {
            // The packet clock starts at the stream's first event, before any piece is cut.
            self.packets.t0.get_or_insert(first);
            if self.config.packet_us.is_none() {
                self.packets.start_call(first);
            }
        }
        Ok(())
    }

    fn end(&mut self, events: &Events<'_>) {
        if let Some(&last) = events.t().last() {
            self.last_t = Some(last);
            if self.config.packet_us.is_none() {
                self.packets.close();
            }
        }
    }

    /// Decide `events` in `parts` pieces on as many threads, writing `mask`; returns the number
    /// of kept events of each piece.
    fn masks_in_pieces(&mut self, events: Events<'_>, mask: &mut [bool], parts: usize) -> Vec<usize> {
        let n = events.len();
        let bounds: Vec<usize> = (0..=parts).map(|k| n * k / parts).collect();
        let mut masks = split_mut(mask, &bounds);
        let first_mask = masks.remove(0);
        let params = self.params;
        let template = self.grid.blank_like();
        let detached = self.packets.detached();
        let (grid, packets) = (&mut self.grid, &mut self.packets);
        let (first_kept, mut pieces) = std::thread::scope(|scope| {
            let handles: Vec<_> = masks
                .into_iter()
                .enumerate()
                .map(|(k, m)| {
                    let piece_events = events.slice(bounds[k + 1], bounds[k + 2]);
                    let (mut grid, mut packets) = (template.clone(), detached.clone());
                    scope.spawn(move || {
                        let mut fixups = Vec::new();
                        let sink = MaskSink { mask: m };
                        let kept = kernel::run(
                            &params,
                            &mut grid,
                            piece_events,
                            &mut packets,
                            sink,
                            Some(&mut fixups),
                        );
                        Piece { grid, packets, fixups, kept }
                    })
                })
                .collect();
            let sink = MaskSink { mask: first_mask };
            let kept = kernel::run(&params, grid, events.slice(0, bounds[1]), packets, sink, None);
            let pieces: Vec<Piece> =
                handles.into_iter().map(|h| h.join().expect("filter thread panicked")).collect();
            (kept, pieces)
        });
        // Decide each piece's first events against the true state, in time order.
        let mut kept = vec![first_kept];
        let provisional = params.unseen_pattern();
        for (k, piece) in pieces.iter_mut().enumerate() {
            let start = bounds[k + 1];
            for &i in &piece.fixups {
                let j = start + i;
                let (x, y, t) = (events.x()[j], events.y()[j], events.t()[j]);
                let truth = kernel::cell_pattern_dyn(&params, grid.cells[grid.cell_index(x, y)], x, y, t);
                if truth != provisional {
                    piece.packets.repattern(t, provisional, truth);
                    let keep = truth == 0;
                    if keep != mask[j] {
                        mask[j] = keep;
                        piece.kept = if keep { piece.kept + 1 } else { piece.kept - 1 };
                    }
                }
            }
            grid.overlay(&piece.grid);
            kept.push(piece.kept);
        }
        for piece in pieces {
            packets.append(piece.packets);
        }
        kept
    }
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

/// Gather the events of `mask` into new columns, one thread per piece of `kept` (the kept count
/// of each of `kept.len()` equal pieces of the input).
fn compact_in_pieces(events: Events<'_>, mask: &[bool], kept: &[usize]) -> Kept {
    let n = events.len();
    let parts = kept.len();
    let total: usize = kept.iter().sum();
    let mut out = Kept::with_len(total);
    let mut offsets = vec![0];
    for k in kept {
        offsets.push(offsets.last().copied().unwrap_or(0) + k);
    }
    let xs = split_mut(&mut out.x, &offsets);
    let ys = split_mut(&mut out.y, &offsets);
    let ts = split_mut(&mut out.t, &offsets);
    let ps = split_mut(&mut out.p, &offsets);
    std::thread::scope(|scope| {
        for (k, (((x, y), t), p)) in xs.into_iter().zip(ys).zip(ts).zip(ps).enumerate() {
            let (start, end) = (n * k / parts, n * (k + 1) / parts);
            let piece = events.slice(start, end);
            let piece_mask = &mask[start..end];
            scope.spawn(move || gather(piece, piece_mask, x, y, t, p));
        }
    });
    out
}

/// Copy the masked events into columns exactly as long as the number of `true`s in `mask`.
fn gather(events: Events<'_>, mask: &[bool], x: &mut [u16], y: &mut [u16], t: &mut [i64], p: &mut [bool]) {
    // Branch-free writes need a free slot at every step; up to the last kept event there is one.
    let Some(last) = mask.iter().rposition(|&m| m) else {
        return;
    };
    let mut sink = CompactSink { x, y, t, p };
    use kernel::Sink;
    let (ex, ey, et, ep) = (events.x(), events.y(), events.t(), events.p());
    let mut k = 0;
    for i in 0..=last {
        k = sink.put(k, i, ex[i], ey[i], et[i], ep[i], mask[i]);
    }
}

/// Filter a whole stream with a fresh chain; returns the kept events.
pub fn apply(events: Events<'_>, config: FilterConfig, threads: usize) -> Result<Kept> {
    FilterChain::new(events.width().into(), events.height().into(), config)?.process(events, threads)
}

/// Filter a whole stream with a fresh chain; returns one `keep` flag per event.
pub fn keep_mask(events: Events<'_>, config: FilterConfig, threads: usize) -> Result<Vec<bool>> {
    FilterChain::new(events.width().into(), events.height().into(), config)?.process_mask(events, threads)
}
