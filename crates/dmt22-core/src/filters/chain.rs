//! The stateful filter chain: validation fused with filtering, streaming over packets, exact
//! statistics, and the split of one call across threads.
//!
//! Validation: a call's columns are checked block by block just before each block is filtered
//! (without statistics and polarity filter, inside the filtering pass itself), so the input is
//! read from memory once. An error in a later block restores the state saved at the start of
//! the call, so a failed call changes nothing.
//!
//! Threads: the state before event `i` is, per cell, the last event of that cell before `i`; it
//! never depends on a decision. So a call is cut in time into pieces; the first piece runs on the
//! chain's state, the others on blank grids, recording each cell's first event. Those (at most
//! one per cell and piece) are then decided again against the true state, which is the previous
//! pieces' grids laid over each other. The result equals the one-thread result bit for bit.
//! The polarity filter looks at neighbouring cells, so with it on a call runs on one thread.

use super::config::FilterConfig;
use super::kernel::{self, ColumnsOut, Fixup, Grid, MaskOut, Output, Params};
use super::stats::{FilterStats, Packets};
use crate::error::{Error, Result};
use crate::events::{Columns, Events, OwnedEvents, check_columns, check_sensor};
use crate::threads::MIN_EVENTS_PER_THREAD;

use crate::events::{VALIDATE_BLOCK as BLOCK, VALIDATE_FIRST};

/// A mask call on several threads is cut into this many pieces per thread, dealt out in turn,
/// so that busier stretches of the stream spread over the threads.
const MASK_PIECES_PER_THREAD: usize = 4;

/// The kept events of a call.
pub type Kept = OwnedEvents;

fn columns_out(out: &mut OwnedEvents) -> ColumnsOut<'_> {
    ColumnsOut { x: &mut out.x, y: &mut out.y, t: &mut out.t, p: &mut out.p }
}

/// A filter chain with its state, for one sensor. Feed it packets in time order with
/// [`FilterChain::push`] or [`FilterChain::push_mask`]; any split of a stream into packets
/// gives the same kept events and statistics as one call on the whole stream.
#[derive(Debug)]
pub struct FilterChain {
    config: FilterConfig,
    params: Params,
    width: u16,
    height: u16,
    grid: Grid,
    packets: Packets,
    last_t: Option<i64>,
    min_events_per_thread: usize,
}

/// One piece of a call processed apart from the chain's state.
struct Piece {
    grid: Grid,
    packets: Packets,
    /// Its cells' first events, in time order, decided against the true state by `pieces`.
    fixups: Vec<Fixup>,
    /// Output slots the piece wrote (compaction: its kept events plus its fix-ups).
    slots: usize,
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
    /// before it) block by block; returns the number kept and the output slots used (they
    /// differ only with fix-ups). `validated`: already checked whole.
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
        mut fixups: Option<&mut Vec<Fixup>>,
    ) -> Result<(usize, usize)> {
        let n = cols.len();
        let (mut kept, mut slots) = (0, 0);
        let mut start = 0;
        while start < n {
            let end = if validated { n } else { (start + BLOCK).min(n) };
            let b = cols.slice(start, end);
            let prev = if start == 0 { previous } else { Some(cols.t[start - 1]) };
            let fix = fixups.as_deref_mut().map(|f| (f, start, slots));
            let sink = out.sink(start, end, slots);
            let (k, s) = if !validated && !self.params.stats && !self.params.polarity {
                // Validated in the filtering pass; on a bad event the caller undoes the call.
                let sensor = (self.width, self.height);
                match kernel::run_checking(&self.params, grid, (b.x, b.y, b.t, b.p), sensor, prev, sink, fix)
                {
                    Some(done) => done,
                    None => {
                        check_columns(b.x, b.y, b.t, self.width, self.height, prev, base + start)?;
                        return Err(Error::InvalidConfig {
                            name: "events",
                            reason: format!("the block from event {} failed a check", base + start),
                        });
                    }
                }
            } else {
                if !validated {
                    check_columns(b.x, b.y, b.t, self.width, self.height, prev, base + start)?;
                }
                let events = Events::trusted(b, self.width, self.height);
                kernel::run(&self.params, grid, events, packets, sink, fix)
            };
            (kept, slots) = (kept + k, slots + s);
            start = end;
        }
        Ok((kept, slots))
    }
}

impl FilterChain {
    /// A chain for a `width` x `height` sensor (pixels). Errors on a bad size or configuration.
    pub fn new(width: u32, height: u32, config: FilterConfig) -> Result<Self> {
        let (width, height) = check_sensor(width, height)?;
        config.validate()?;
        Ok(Self {
            params: Params::new(&config),
            grid: Grid::new(width, height, &config)?,
            packets: Packets::new(config.step_us),
            config,
            width,
            height,
            last_t: None,
            min_events_per_thread: MIN_EVENTS_PER_THREAD,
        })
    }

    /// Let a call split across threads from `n` events per piece (at least 1) instead of
    /// [`MIN_EVENTS_PER_THREAD`]. For tests: it lets small streams take the threaded path, so the
    /// threaded result can be checked against the slow reference. Results never depend on it.
    pub fn set_min_events_per_thread(&mut self, n: usize) {
        self.min_events_per_thread = n.max(1);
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
        self.packets = Packets::new(self.config.step_us);
        self.last_t = None;
    }

    /// How many threads a call on `n` events uses when `threads` are allowed (0 = all cores).
    pub fn threads_for(&self, n: usize, threads: usize) -> usize {
        if self.config.polarity {
            return 1;
        }
        crate::threads::threads_for(n, threads, self.min_events_per_thread)
    }

    /// Filter one packet; returns one `keep` flag per event. `threads`: 0 = all cores.
    ///
    /// Errors, with the state unchanged: unequal column lengths, events for another sensor size,
    /// a coordinate outside the sensor, decreasing timestamps, or a start earlier than the
    /// previous packet's end.
    pub fn push_mask<'a>(&mut self, events: impl Into<Columns<'a>>, threads: usize) -> Result<Vec<bool>> {
        let cols = events.into();
        let mut mask = crate::limits::try_zeroed(cols.len(), || "keep mask".into())?;
        self.push_mask_into(cols, threads, &mut mask)?;
        Ok(mask)
    }

    /// [`FilterChain::process_mask`] into a caller mask at least as long as the packet (its
    /// first `len` flags are written; the rest are left alone). For callers that allocate the
    /// mask themselves (the Python bindings: numpy's allocator asks for huge pages). Errors as
    /// [`FilterChain::process_mask`], and for a short mask; on error the state is unchanged and
    /// the mask holds scratch.
    pub fn push_mask_into<'a>(
        &mut self,
        events: impl Into<Columns<'a>>,
        threads: usize,
        mask: &mut [bool],
    ) -> Result<()> {
        let cols = events.into();
        self.begin(&cols)?;
        let n = cols.len();
        if mask.len() < n {
            return Err(Error::InvalidConfig {
                name: "output mask",
                reason: format!("it holds {} flags, fewer than the {n} events given", mask.len()),
            });
        }
        let mask = &mut mask[..n];
        let parts = self.threads_for(cols.len(), threads);
        if parts == 1 {
            self.filter_call(cols, &mut MaskOut(mask))?;
        } else {
            // Every piece holds an event (`threads_for` leaves at least one per thread).
            let bounds = split_bounds(cols.len(), (parts * MASK_PIECES_PER_THREAD).min(cols.len()));
            let mut outs: Vec<MaskOut<'_>> = split_mut(mask, &bounds).into_iter().map(MaskOut).collect();
            let rest = outs.split_off(1);
            let (_, pieces) = self.in_pieces(cols, &bounds, parts, &mut outs[0], rest)?;
            for (piece, start) in pieces.iter().zip(&bounds[1..]) {
                for f in &piece.fixups {
                    mask[start + f.index] = f.keep;
                }
            }
        }
        self.end(&cols);
        Ok(())
    }

    /// Filter one packet; returns the kept events. `threads`: 0 = all cores.
    /// Errors as [`FilterChain::push_mask`].
    pub fn push<'a>(&mut self, events: impl Into<Columns<'a>>, threads: usize) -> Result<Kept> {
        let cols = events.into();
        self.begin(&cols)?;
        // Fresh pages are mapped as they are first written; the unused tail is given back.
        let mut out = OwnedEvents::zeroed(cols.len())?;
        let kept = self.compact(cols, threads, columns_out(&mut out))?;
        out.truncate(kept);
        Ok(out)
    }

    /// Filter one packet into caller columns, each at least as long as the packet; returns the
    /// number kept, which are the first that many slots (the slots after them are overwritten
    /// with scratch). For streams that reuse their buffers: no allocation, no fresh pages.
    /// `threads`: 0 = all cores. Errors as [`FilterChain::push_mask`], and for short columns;
    /// on error the state is unchanged and the columns hold scratch.
    pub fn push_into<'a>(
        &mut self,
        events: impl Into<Columns<'a>>,
        threads: usize,
        out: ColumnsOut<'_>,
    ) -> Result<usize> {
        let cols = events.into();
        self.begin(&cols)?;
        let n = cols.len();
        let room = out.x.len().min(out.y.len()).min(out.t.len()).min(out.p.len());
        if room < n {
            return Err(Error::InvalidConfig {
                name: "output columns",
                reason: format!("they hold {room} events, fewer than the {n} given"),
            });
        }
        let ColumnsOut { x, y, t, p } = out;
        self.compact(
            cols,
            threads,
            ColumnsOut { x: &mut x[..n], y: &mut y[..n], t: &mut t[..n], p: &mut p[..n] },
        )
    }

    /// The kept events of `cols` (checked by `begin`) compacted to the start of `out`, exactly
    /// `cols.len()` slots long; returns how many.
    fn compact(&mut self, cols: Columns<'_>, threads: usize, mut out: ColumnsOut<'_>) -> Result<usize> {
        let n = cols.len();
        let parts = self.threads_for(n, threads);
        let kept = if parts == 1 {
            self.filter_call(cols, &mut out)?.1
        } else {
            // Every piece compacts its kept events (and its fix-ups) to the start of its own
            // stretch of the output, on its own thread; then the later pieces' runs are moved
            // down behind the earlier ones, dropping the fix-ups that the true state removes.
            let bounds = split_bounds(n, parts);
            let mut outs = split_columns(&mut out, &bounds);
            let rest = outs.split_off(1);
            let (first, pieces) = self.in_pieces(cols, &bounds, parts, &mut outs[0], rest)?;
            drop(outs);
            let mut total = first.1;
            for (k, piece) in pieces.iter().enumerate() {
                total = move_run(&mut out, bounds[k + 1], piece, total, parts);
            }
            total
        };
        self.end(&cols);
        Ok(kept)
    }

    fn setup(&self) -> Setup {
        Setup { params: self.params, width: self.width, height: self.height }
    }

    /// Checks that need no pass over the events; nothing is changed.
    fn begin(&mut self, cols: &Columns<'_>) -> Result<()> {
        cols.check_call((self.width, self.height), self.last_t, "chain")
    }

    /// Start the packet clock of a non-empty call (undone by restoring a packets mark).
    fn start_packets(&mut self, first: i64) {
        // The packet clock starts at the stream's first event, before any piece is cut.
        self.packets.t0.get_or_insert(first);
        if self.config.step_us.is_none() {
            self.packets.start_call(first);
        }
    }

    fn end(&mut self, cols: &Columns<'_>) {
        if let Some(&last) = cols.t.last() {
            self.last_t = Some(last);
            if self.config.step_us.is_none() {
                self.packets.close();
            }
        }
    }

    /// A copy of the chain with its state; its grid is allocated fallibly (an allocator that
    /// refuses is [`crate::Error::OutOfMemory`], as in [`FilterChain::new`]).
    pub fn try_clone(&self) -> Result<Self> {
        Ok(Self {
            config: self.config.clone(),
            params: self.params,
            width: self.width,
            height: self.height,
            grid: self.grid.try_clone()?,
            packets: self.packets.clone(),
            last_t: self.last_t,
            min_events_per_thread: self.min_events_per_thread,
        })
    }

    /// What undoing a failed call needs: a copy of the grid, or nothing when the chain has seen
    /// no event yet (its grid is blank; a one-shot call on a large sensor copies no state).
    fn save_grid(&self) -> Result<Option<Grid>> {
        self.last_t.is_some().then(|| self.grid.try_clone()).transpose()
    }

    fn restore_grid(&mut self, saved: Option<Grid>) {
        match saved {
            Some(grid) => self.grid = grid,
            None => self.grid.reset(),
        }
    }

    /// The whole call on this thread; on error the state is as before the call.
    fn filter_call<O: Output>(&mut self, cols: Columns<'_>, out: &mut O) -> Result<(usize, usize)> {
        let Some(&first) = cols.t.first() else { return Ok((0, 0)) };
        let n = cols.len();
        let validated = n <= VALIDATE_FIRST;
        if validated {
            check_columns(cols.x, cols.y, cols.t, self.width, self.height, None, 0)?;
        }
        let saved = (!validated).then(|| self.save_grid()).transpose()?;
        self.undoable(first, saved, |chain| {
            let setup = chain.setup();
            setup.filter(&mut chain.grid, &mut chain.packets, cols, 0, None, validated, out, None)
        })
    }

    /// Run `work` as a call whose first event is at `first` us (its packets start there). On
    /// error the packets are as before and, with `saved` (see [`FilterChain::save_grid`]), the
    /// grid too.
    fn undoable<R>(
        &mut self,
        first: i64,
        saved: Option<Option<Grid>>,
        work: impl FnOnce(&mut Self) -> Result<R>,
    ) -> Result<R> {
        let mark = self.packets.mark();
        self.start_packets(first);
        let result = work(self);
        if result.is_err() {
            self.packets.restore(mark);
            if let Some(grid) = saved {
                self.restore_grid(grid);
            }
        }
        result
    }

    /// Filter `cols` in pieces `bounds[k]..bounds[k + 1]` on `threads` threads: the first
    /// piece into `first_out` on this thread, the others each into its own output, dealt out
    /// in turn (thread `j` takes pieces `j, j + threads, ...`; this thread the first and then
    /// `threads, 2 threads, ...`), so that stretches of the stream that cost more per event
    /// fall on all threads alike. Returns the first piece's kept count and slots (see
    /// [`Setup::filter`]) and the later pieces with their fix-ups decided. On error the state
    /// is as before the call.
    fn in_pieces<O: Output + Send>(
        &mut self,
        cols: Columns<'_>,
        bounds: &[usize],
        threads: usize,
        first_out: &mut O,
        tail_outs: Vec<O>,
    ) -> Result<((usize, usize), Vec<Piece>)> {
        let saved = Some(self.save_grid()?);
        self.undoable(cols.t[0], saved, |chain| {
            let setup = chain.setup();
            let template = chain.grid.blank_like()?;
            let detached = chain.packets.detached();
            let (grid, packets) = (&mut chain.grid, &mut chain.packets);
            // Piece k + 1 (k indexes `tail_outs`) on a blank grid, recording its fix-ups. The
            // grid is made on the thread that runs the piece, so that its cells lie in that
            // thread's memory: grids allocated together on one thread halved the speed of both
            // threads (false sharing).
            let later = |k: usize, mut out: O| -> Result<Piece> {
                let (start, end) = (bounds[k + 1], bounds[k + 2]);
                let (mut grid, mut packets) = (template.try_clone()?, detached.clone());
                let mut fixups = Vec::new();
                let previous = Some(cols.t[start - 1]);
                let piece = cols.slice(start, end);
                let (_, slots) = setup.filter(
                    &mut grid,
                    &mut packets,
                    piece,
                    start,
                    previous,
                    false,
                    &mut out,
                    Some(&mut fixups),
                )?;
                Ok(Piece { grid, packets, fixups, slots })
            };
            let mut dealt: Vec<Vec<(usize, O)>> = (0..threads).map(|_| Vec::new()).collect();
            for (k, out) in tail_outs.into_iter().enumerate() {
                dealt[(k + 1) % threads].push((k, out));
            }
            let mine = std::mem::take(&mut dealt[0]);
            let later = &later;
            let (first, mut rest) = std::thread::scope(|scope| {
                let handles: Vec<_> = dealt
                    .into_iter()
                    .skip(1)
                    .map(|jobs| {
                        scope.spawn(move || {
                            jobs.into_iter().map(|(k, out)| (k, later(k, out))).collect::<Vec<_>>()
                        })
                    })
                    .collect();
                let first =
                    setup.filter(grid, packets, cols.slice(0, bounds[1]), 0, None, false, first_out, None);
                let mut rest: Vec<(usize, Result<Piece>)> =
                    mine.into_iter().map(|(k, out)| (k, later(k, out))).collect();
                for h in handles {
                    rest.extend(h.join().expect("filter thread panicked"));
                }
                (first, rest)
            });
            rest.sort_by_key(|(k, _)| *k);
            // The first error in time order is the one to report.
            let first_kept = first?;
            let mut pieces = rest.into_iter().map(|(_, piece)| piece).collect::<Result<Vec<Piece>>>()?;
            // Decide each piece's first events against the true state, in time order.
            let provisional = setup.params.unseen_pattern();
            for (k, piece) in pieces.iter_mut().enumerate() {
                let start = bounds[k + 1];
                for f in &mut piece.fixups {
                    let j = start + f.index;
                    let (x, y, t) = (cols.x[j], cols.y[j], cols.t[j]);
                    let cell = grid.cells[grid.cell_index(x, y)];
                    let truth = kernel::cell_pattern_dyn(&setup.params, cell, x, y, t);
                    if truth != provisional && setup.params.stats {
                        piece.packets.repattern(t, provisional, truth);
                    }
                    f.keep = truth == 0;
                }
                grid.overlay(&piece.grid);
            }
            for piece in &mut pieces {
                packets.append(std::mem::replace(&mut piece.packets, detached.clone()));
            }
            Ok((first_kept, pieces))
        })
    }
}

/// Bounds of `parts` pieces of `n >= parts` events, as equal as can be.
fn split_bounds(n: usize, parts: usize) -> Vec<usize> {
    (0..=parts).map(|k| n * k / parts).collect()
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

/// Cut the output columns at `bounds` into one [`ColumnsOut`] per piece.
fn split_columns<'o>(out: &'o mut ColumnsOut<'_>, bounds: &[usize]) -> Vec<ColumnsOut<'o>> {
    let xs = split_mut(out.x, bounds);
    let ys = split_mut(out.y, bounds);
    let ts = split_mut(out.t, bounds);
    let ps = split_mut(out.p, bounds);
    xs.into_iter().zip(ys).zip(ts).zip(ps).map(|(((x, y), t), p)| ColumnsOut { x, y, t, p }).collect()
}

/// Move the compacted run of a piece that starts at `start` of the output down to slot `to`,
/// leaving out its fix-ups that the true state removes; returns the slot after it. Runs are
/// moved in time order, and `to` (the events kept before the piece) never passes the slot being
/// read, so each move reads only slots not yet written. Where the run's new place ends before
/// its old one begins (a call that keeps fewer than about half its events), the two do not
/// overlap and the copy is split in two halves, the second on another thread: on one thread
/// this move was a quarter of a 2-thread `apply` (docs/performance.md).
fn move_run(out: &mut ColumnsOut<'_>, start: usize, piece: &Piece, to: usize, threads: usize) -> usize {
    // (from, end, to): piece slots from..end go to output slot `to`
    let mut segments = Vec::with_capacity(piece.fixups.len() + 1);
    let (mut from, mut at) = (0, to);
    for f in piece.fixups.iter().filter(|f| !f.keep) {
        segments.push((from, f.slot, at));
        at += f.slot - from;
        from = f.slot + 1;
    }
    segments.push((from, piece.slots, at));
    let end = at + piece.slots - from;
    if threads < 2 || end > start || end - to < MIN_PARALLEL_MOVE {
        for &(a, b, d) in &segments {
            out.x.copy_within(start + a..start + b, d);
            out.y.copy_within(start + a..start + b, d);
            out.t.copy_within(start + a..start + b, d);
            out.p.copy_within(start + a..start + b, d);
        }
        return end;
    }
    // Each half's segments, cut where the destination passes `mid`.
    let mid = to + (end - to) / 2;
    let (mut low, mut high) = (Vec::new(), Vec::new());
    for &(a, b, d) in &segments {
        if d + (b - a) <= mid {
            low.push((a, b, d));
        } else if d >= mid {
            high.push((a, b, d));
        } else {
            low.push((a, a + mid - d, d));
            high.push((a + mid - d, b, mid));
        }
    }
    let ((xl, xh, xs), (yl, yh, ys)) = (halves(out.x, start, mid), halves(out.y, start, mid));
    let ((tl, th, ts), (pl, ph, ps)) = (halves(out.t, start, mid), halves(out.p, start, mid));
    std::thread::scope(|scope| {
        scope.spawn(|| {
            copy_segments(xh, xs, &high, mid);
            copy_segments(yh, ys, &high, mid);
            copy_segments(th, ts, &high, mid);
            copy_segments(ph, ps, &high, mid);
        });
        copy_segments(xl, xs, &low, 0);
        copy_segments(yl, ys, &low, 0);
        copy_segments(tl, ts, &low, 0);
        copy_segments(pl, ps, &low, 0);
    });
    end
}

/// A run this long or longer is moved on two threads (when its old and new places are apart).
const MIN_PARALLEL_MOVE: usize = 1 << 16;

/// A column cut for a move whose destination lies below `start`: the slots below `mid`, the
/// slots from `mid` to `start`, and the source from `start` on.
fn halves<T>(column: &mut [T], start: usize, mid: usize) -> (&mut [T], &mut [T], &[T]) {
    let (below, source) = column.split_at_mut(start);
    let (low, high) = below.split_at_mut(mid);
    (low, high, source)
}

/// Copy source slots `a..b` to `d - base` of `dest` for each segment `(a, b, d)`.
fn copy_segments<T: Copy>(dest: &mut [T], source: &[T], segments: &[(usize, usize, usize)], base: usize) {
    for &(a, b, d) in segments {
        dest[d - base..d - base + (b - a)].copy_from_slice(&source[a..b]);
    }
}

/// Filter a whole stream with a fresh chain (no statistics); returns the kept events.
pub fn apply(events: Events<'_>, config: FilterConfig, threads: usize) -> Result<Kept> {
    FilterChain::new(events.width().into(), events.height().into(), config)?
        .without_stats()
        .push(events, threads)
}

/// Filter a whole stream with a fresh chain (no statistics); returns one `keep` flag per event.
pub fn keep_mask(events: Events<'_>, config: FilterConfig, threads: usize) -> Result<Vec<bool>> {
    FilterChain::new(events.width().into(), events.height().into(), config)?
        .without_stats()
        .push_mask(events, threads)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The move of a later piece's run on two threads against the move on one: the same slots,
    /// with fix-ups dropped and kept, for runs whose new place ends before the old one begins
    /// (the split path) and runs that overlap it (one thread either way).
    #[test]
    fn a_run_moved_on_two_threads_equals_one_moved_on_one() {
        let n = 400_000;
        let mut state = 9u64;
        let mut next = move |m: usize| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % m as u64) as usize
        };
        for (start, slots, to) in
            [(250_000, 120_000, 60_000), (250_000, 120_000, 200_000), (300_000, 99_999, 0)]
        {
            let fixups: Vec<Fixup> = {
                let mut at: Vec<usize> = (0..300).map(|_| next(slots)).collect();
                at.sort_unstable();
                at.dedup();
                at.into_iter().map(|slot| Fixup { index: slot, slot, keep: next(2) == 0 }).collect()
            };
            let grid = Grid::new(240, 180, &FilterConfig::default()).unwrap();
            let piece = Piece { grid, packets: Packets::new(None), fixups, slots };
            let columns = |seed: usize| {
                let x: Vec<u16> = (0..n).map(|i| (i * 7 + seed) as u16).collect();
                let y: Vec<u16> = (0..n).map(|i| (i * 13 + seed) as u16).collect();
                let t: Vec<i64> = (0..n).map(|i| (i * 31 + seed) as i64).collect();
                let p: Vec<bool> = (0..n).map(|i| (i + seed).is_multiple_of(3)).collect();
                (x, y, t, p)
            };
            let (mut one, mut two) = (columns(1), columns(1));
            let moved = |c: &mut (Vec<u16>, Vec<u16>, Vec<i64>, Vec<bool>), threads| {
                let mut out = ColumnsOut { x: &mut c.0, y: &mut c.1, t: &mut c.2, p: &mut c.3 };
                move_run(&mut out, start, &piece, to, threads)
            };
            let (end1, end2) = (moved(&mut one, 1), moved(&mut two, 2));
            let dropped = piece.fixups.iter().filter(|f| !f.keep).count();
            assert_eq!((end1, end2), (to + slots - dropped, to + slots - dropped));
            assert_eq!(one.0[to..end1], two.0[to..end2]);
            assert_eq!(one.1[to..end1], two.1[to..end2]);
            assert_eq!(one.2[to..end1], two.2[to..end2]);
            assert_eq!(one.3[to..end1], two.3[to..end2]);
            // the slots kept are the source's, in order, without the removed fix-ups
            let removed: std::collections::HashSet<usize> =
                piece.fixups.iter().filter(|f| !f.keep).map(|f| f.slot).collect();
            let source = columns(1).2;
            let want: Vec<i64> =
                (0..slots).filter(|s| !removed.contains(s)).map(|s| source[start + s]).collect();
            assert_eq!(two.2[to..end2], want[..]);
        }
    }
}
