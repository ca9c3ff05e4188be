//! Hand-ROI features (docs/design.md, Features; the authors' hand tracker, their ref. R27), one step per
//! window of `step_us` aligned to `t0_us` (default: the first event), empty windows included.
//!
//! Per window: event counts per column and per row; the indices whose count is above the mean
//! of their axis; an edge is a run of `edge` consecutive such indices; the ROI spans from the
//! start of the first edge to the end of the last on each axis. The longer side is cut to the
//! shorter by the window of that length holding the most events (the first such window on a
//! tie). Features: centre x, centre y (pixels, `(lo + hi) / 2`), side (pixels), and the
//! percentage of the ROI's pixels with at least one event. A window with fewer than
//! `min_events` events or no edge on an axis keeps the previous centre (the sensor centre,
//! `((w - 1) / 2, (h - 1) / 2)`, at the start) with side 0 and 0 % active.

use super::blocks::{Block, in_steps, validated_blocks};
use super::{Clock, Windows};
use crate::error::{Error, Result};
use crate::events::{Columns, Events, VALIDATE_BLOCK, VALIDATE_FIRST};
use crate::limits;
use crate::threads::MIN_EVENTS_PER_THREAD;

/// Bytes one step costs at the peak of a call: the core's step (start time plus four features,
/// 24) and its copy in the arrays a caller returns it in (numpy's, 24), so the check counts what
/// the call really allocates.
const STEP_BYTES: u64 = 2 * (8 + 16);

/// ROI settings. Times in microseconds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RoiConfig {
    pub step_us: i64,
    pub t0_us: Option<i64>,
    /// Consecutive above-mean indices that make an edge.
    pub edge: usize,
    /// Fewer events than this in a window give no ROI.
    pub min_events: u32,
}

impl Default for RoiConfig {
    fn default() -> Self {
        Self { step_us: 30_000, t0_us: None, edge: 2, min_events: 50 }
    }
}

/// Features of one window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoiStep {
    pub start_us: i64,
    pub features: [f32; 4],
}

/// Streaming ROI features over one sensor.
#[derive(Clone, Debug)]
pub struct RoiAccumulator {
    config: RoiConfig,
    width: u16,
    height: u16,
    clock: Clock,
    window: i64,
    window_end: i64,
    open: bool,
    /// After `advance` with no window open: the first window not yet returned.
    pending: Option<i64>,
    cols: Vec<u32>,
    rows: Vec<u32>,
    /// Per pixel, 1 + the window in which it last had an event (0 = never).
    stamp: Vec<u32>,
    stamp_now: u32,
    count: u32,
    centre: (f32, f32),
    /// Most bytes of steps one call may return.
    max_bytes: u64,
    min_events_per_thread: usize,
}

impl RoiAccumulator {
    /// An accumulator for a `width` x `height` sensor (checked against
    /// [`limits::MAX_SENSOR_SIDE`]); one call returns at most [`limits::DEFAULT_MAX_BYTES`]
    /// (see [`RoiAccumulator::with_max_bytes`]).
    pub fn new(width: u16, height: u16, config: RoiConfig) -> Result<Self> {
        limits::check_sensor(u64::from(width), u64::from(height), "")?;
        if config.step_us <= 0 || config.step_us > 1 << 40 || config.edge == 0 {
            return Err(Error::InvalidConfig {
                name: "roi",
                reason: format!(
                    "step_us must be in 1..=2^40 and edge >= 1, got {} and {}",
                    config.step_us, config.edge
                ),
            });
        }
        let (w, h) = (width as usize, height as usize);
        let stamp = limits::try_zeroed(w * h, || "ROI pixel stamps".into())?;
        Ok(Self {
            clock: Clock::new(config.t0_us),
            config,
            width,
            height,
            window: 0,
            window_end: 0,
            open: false,
            pending: None,
            cols: vec![0; w],
            rows: vec![0; h],
            stamp,
            stamp_now: 1,
            count: 0,
            centre: ((f32::from(width) - 1.0) / 2.0, (f32::from(height) - 1.0) / 2.0),
            max_bytes: limits::DEFAULT_MAX_BYTES,
            min_events_per_thread: MIN_EVENTS_PER_THREAD,
        })
    }

    /// Let a push split across threads from `n` events per piece (at least 1) instead of
    /// [`MIN_EVENTS_PER_THREAD`]. For tests; results never depend on it.
    pub fn set_min_events_per_thread(&mut self, n: usize) {
        self.min_events_per_thread = n.max(1);
    }

    /// Bound the bytes (48 per step: the steps and their copy as returned) one call may return: a call that would return more (a
    /// long gap, many timestamp wraps) fails with [`Error::Limit`] before allocating, and
    /// changes nothing.
    pub fn with_max_bytes(mut self, max_bytes: u64) -> Self {
        self.max_bytes = max_bytes;
        self
    }

    /// Fail with [`Error::Limit`] when returning `steps` steps would pass `max_bytes`.
    pub(crate) fn check_steps(&self, steps: i128) -> Result<()> {
        let steps = limits::count_in_range(steps, "ROI steps", self.max_bytes)?;
        limits::check_bytes(
            || format!("ROI steps ({steps} steps of {} us)", self.config.step_us),
            limits::bytes_of(steps, STEP_BYTES),
            self.max_bytes,
            "stream the recording in chunks (RoiAccumulator.push per chunk, or --stream), or raise max_bytes",
        )
    }

    /// Room (reserved fallibly, after [`RoiAccumulator::check_steps`]) for the steps a push of
    /// events at times `t` completes: a push never grows its output by doubling.
    fn room_for(&self, t: &[i64]) -> Result<Vec<RoiStep>> {
        let (Some(&first), Some(&last)) = (t.first(), t.last()) else { return Ok(Vec::new()) };
        let steps = self.windows().completed(first, last);
        self.check_steps(steps)?;
        let mut out = Vec::new();
        let n = usize::try_from(steps.max(0)).unwrap_or(usize::MAX);
        limits::try_grow(&mut out, n, || format!("ROI steps ({n} steps)"))?;
        Ok(out)
    }

    /// Where the windows stand, for the bounds of a push or an advance.
    pub(crate) fn windows(&self) -> Windows {
        let open = self.open.then_some(self.window);
        Windows { t0: self.clock.t0, span: self.config.step_us, open, pending: self.pending }
    }

    /// Add columns not yet validated (a binding's input), validating them block by block as
    /// they are used, so the input is read from memory once; `threads`: 0 = all cores. A long
    /// push is cut at window starts into one piece per thread ([`RoiAccumulator::in_pieces`]);
    /// the steps are the same for any cut. On an error the accumulator is as before the call.
    pub fn push_columns(&mut self, cols: Columns<'_>, threads: usize) -> Result<Vec<RoiStep>> {
        self.push_in(cols, threads, true)
    }

    /// [`RoiAccumulator::push_columns`] for events validated already (a filter chain's kept
    /// events): they are not checked again.
    pub(crate) fn push_validated(&mut self, events: Events<'_>, threads: usize) -> Result<Vec<RoiStep>> {
        super::check_sensor(&events, (self.width, self.height))?;
        self.push_in(Columns::from(events), threads, false)
    }

    /// [`RoiAccumulator::push_columns`], checking the events as they are read when `check`.
    fn push_in(&mut self, cols: Columns<'_>, threads: usize, check: bool) -> Result<Vec<RoiStep>> {
        // bound the whole call (not each validated block) before anything is allocated
        if let (Some(&first), Some(&last)) = (cols.t.first(), cols.t.last()) {
            self.check_steps(self.windows().completed(first, last))?;
        }
        let n = cols.len();
        if cols.y.len() != n || cols.t.len() != n || cols.p.len() != n {
            return Err(Error::LengthMismatch { x: n, y: cols.y.len(), t: cols.t.len(), p: cols.p.len() });
        }
        if let Some(cuts) = self.cuts(cols.t, threads) {
            let saved = self.clone();
            match self.in_pieces(cols, &cuts, check) {
                Ok(steps) => return Ok(steps),
                // one thread finds the first error in time order, as a push of one piece
                Err(_) => *self = saved,
            }
        }
        self.push_validating(cols, check)
    }

    /// [`RoiAccumulator::push_columns`] on this thread; on an error the state is as before.
    fn push_validating(&mut self, cols: Columns<'_>, check: bool) -> Result<Vec<RoiStep>> {
        let saved = (check && cols.len() > VALIDATE_FIRST).then(|| self.clone());
        let result = self.push_blocks(cols, check);
        if result.is_err()
            && let Some(saved) = saved
        {
            *self = saved;
        }
        result
    }

    /// Validate (when `check`) and push `cols` block by block; on an error the state holds the
    /// blocks before the bad one (the caller undoes it).
    fn push_blocks(&mut self, cols: Columns<'_>, check: bool) -> Result<Vec<RoiStep>> {
        let (w, h) = (self.width, self.height);
        let n = cols.len();
        let block = if n <= VALIDATE_FIRST { n.max(1) } else { VALIDATE_BLOCK };
        let mut out = self.room_for(cols.t)?;
        validated_blocks(cols, check.then_some((w, h)), None, 0, block, |b, next| {
            out.extend(self.push_ahead(Events::trusted(b, w, h), next)?);
            Ok(())
        })?;
        Ok(out)
    }

    /// Push `cols` and, with `next`, complete the windows before the one starting at `next` us.
    /// No undo of its own: a piece of `in_pieces`, whose caller restores the state on an error.
    fn push_until(&mut self, cols: Columns<'_>, next: Option<i64>, check: bool) -> Result<Vec<RoiStep>> {
        let mut steps = self.push_blocks(cols, check)?;
        if let Some(next) = next {
            steps.extend(self.advance(next)?);
        }
        Ok(steps)
    }

    /// Where a push of events at times `t` (not yet validated) splits on `threads` threads: the
    /// first event of the window of each of `parts - 1` evenly spaced events, with that
    /// window's start (us), after a first piece from 0. `None` for one piece, and for times
    /// that do not lie after the origin (the one-thread push reports them).
    fn cuts(&self, t: &[i64], threads: usize) -> Option<Vec<(usize, i64)>> {
        let n = t.len();
        let parts = crate::threads::threads_for(n, threads, self.min_events_per_thread);
        if parts < 2 {
            return None;
        }
        let t0 = self.clock.t0.unwrap_or(t[0]);
        let dt = self.config.step_us;
        let mut cuts = vec![(0, t0)];
        for k in 1..parts {
            let rel = t[n * k / parts].checked_sub(t0).filter(|&r| r >= 0)?;
            let start = t0 + rel / dt * dt;
            // on times not sorted this is some index; the pieces' checks then fail
            let cut = t.partition_point(|&v| v < start);
            if cut > cuts[cuts.len() - 1].0 && cut < n {
                cuts.push((cut, start));
            }
        }
        (cuts.len() > 1).then_some(cuts)
    }

    /// Push `cols` in pieces from `cuts` (first event, window start) on as many threads: the
    /// first piece on this accumulator, each later one on a fresh accumulator that starts at
    /// its window with the sensor centre; each piece but the last then completes its windows
    /// up to the next piece's start (`advance`). A piece's leading steps without an ROI took
    /// the centre it started with, so they take, in time order, the centre the pieces before
    /// left (side 0 marks them: a found ROI has side >= 1). The last piece's accumulator goes
    /// on as this one. Any error ends the call (the caller restores the state).
    fn in_pieces(&mut self, cols: Columns<'_>, cuts: &[(usize, i64)], check: bool) -> Result<Vec<RoiStep>> {
        let n = cols.len();
        let t0 = self.clock.t0.unwrap_or(cols.t[0]);
        let bound = |k: usize| cuts.get(k).map_or(n, |c| c.0);
        let template = (self.width, self.height, self.config.clone(), self.max_bytes);
        let (first, later) = std::thread::scope(|scope| {
            let handles: Vec<_> = (1..cuts.len())
                .map(|k| {
                    let (template, piece) = (&template, cols.slice(bound(k), bound(k + 1)));
                    let (previous, next) = (cols.t[bound(k) - 1], cuts.get(k + 1).map(|c| c.1));
                    scope.spawn(move || -> Result<(RoiAccumulator, Vec<RoiStep>)> {
                        // made on its own thread, so its state lies in that thread's memory
                        let (w, h, config, max_bytes) = template.clone();
                        let mut acc = RoiAccumulator::new(w, h, config)?.with_max_bytes(max_bytes);
                        acc.clock = Clock { t0: Some(t0), last_t: Some(previous) };
                        let steps = acc.push_until(piece, next, check)?;
                        Ok((acc, steps))
                    })
                })
                .collect();
            let first = self.push_until(cols.slice(0, bound(1)), Some(cuts[1].1), check);
            let later: Vec<_> = handles.into_iter().map(|h| h.join().expect("ROI thread panicked")).collect();
            (first, later)
        });
        let mut out = first?;
        let later = later.into_iter().collect::<Result<Vec<_>>>()?;
        let more = later.iter().map(|(_, steps)| steps.len()).sum();
        let total = out.len() + more;
        limits::try_grow(&mut out, more, || format!("ROI steps ({total} steps)"))?;
        let mut centre = self.centre;
        let mut last = None;
        for (mut acc, mut steps) in later {
            let found = steps.iter().position(|s| s.features[2] != 0.0);
            let inherit = found.unwrap_or(steps.len());
            for s in &mut steps[..inherit] {
                (s.features[0], s.features[1]) = centre;
            }
            if found.is_none() {
                acc.centre = centre;
            }
            centre = acc.centre;
            out.extend(steps);
            last = Some(acc);
        }
        if let Some(acc) = last {
            *self = acc;
        }
        Ok(out)
    }

    /// Add `events` (after everything pushed before); returns the steps they completed.
    pub fn push(&mut self, events: Events<'_>) -> Result<Vec<RoiStep>> {
        self.push_ahead(events, None)
    }

    /// [`RoiAccumulator::push`], prefetching the block `ahead` (the next one of a long push) on
    /// the way ([`in_steps`]).
    fn push_ahead(&mut self, events: Events<'_>, ahead: Option<Block<'_>>) -> Result<Vec<RoiStep>> {
        let mut out = self.room_for(events.t())?;
        let Some((first, t0)) = self.clock.admit(&events, (self.width, self.height))? else { return Ok(out) };
        let dt = self.config.step_us;
        if !self.open {
            self.window = (first - t0) / dt;
            self.window_end = t0 + (self.window + 1) * dt;
            self.open = true;
            // the empty windows since an `advance`
            for k in self.pending.take().unwrap_or(self.window)..self.window {
                out.push(self.empty_step(t0 + k * dt));
            }
        }
        let w = self.width as usize;
        let (xs, ys, ts) = (events.x(), events.y(), events.t());
        let n = ts.len();
        let mut start = 0;
        while start < n {
            // the events of the open window: a run with t < window_end
            let end = start + ts[start..].partition_point(|&t| t < self.window_end);
            {
                // locals, so the loop is not reloading fields after every store
                let (cols, rows, stamp, now) =
                    (&mut self.cols[..], &mut self.rows[..], &mut self.stamp[..], self.stamp_now);
                in_steps(start, end, ahead, |from, to| {
                    for i in from..to {
                        let (x, y) = (xs[i] as usize, ys[i] as usize);
                        cols[x] += 1;
                        rows[y] += 1;
                        stamp[y * w + x] = now;
                    }
                });
            }
            self.count += (end - start) as u32;
            if end < n {
                let next = (ts[end] - t0) / dt;
                out.push(self.close());
                for k in self.window + 1..next {
                    out.push(self.empty_step(t0 + k * dt));
                }
                self.window = next;
                self.window_end = t0 + (next + 1) * dt;
            }
            start = end;
        }
        Ok(out)
    }

    /// The stream has reached `t_us` (no later event is before it): return every step that
    /// ends at or before `t_us`, empty ones included, so steps keep coming while no events do
    /// (a live stream whose events the filters removed). Before any event, `t_us` becomes the
    /// first window's start unless `t0_us` was given; from then on windows start at `t0_us`.
    /// Fails with [`Error::Limit`] (changing nothing) when the steps would pass `max_bytes`.
    pub fn advance(&mut self, t_us: i64) -> Result<Vec<RoiStep>> {
        let mut out = Vec::new();
        // checked before any change, the room reserved fallibly
        let (reached, from) = self.windows().reached(t_us);
        self.check_steps(reached - from)?;
        let due = usize::try_from((reached - from).max(0)).unwrap_or(usize::MAX);
        limits::try_grow(&mut out, due.saturating_add(1), || format!("ROI steps ({due} steps)"))?;
        // past the check, `reached` is at most a few more than `from`; far below, nothing is due
        let reached = i64::try_from(reached).unwrap_or(i64::MIN);
        let t0 = self.clock.advance(t_us);
        let dt = self.config.step_us;
        if self.open {
            if self.window >= reached {
                return Ok(out);
            }
            out.push(self.close());
            self.open = false;
            self.pending = Some(self.window + 1);
        }
        let from = self.pending.unwrap_or(0);
        for k in from..reached {
            out.push(self.empty_step(t0 + k * dt));
        }
        self.pending = Some(from.max(reached));
        Ok(out)
    }

    /// The step of the window holding the last event; ends the stream.
    pub fn finish(&mut self) -> Vec<RoiStep> {
        self.pending = None;
        if self.open {
            self.open = false;
            vec![self.close()]
        } else {
            Vec::new()
        }
    }

    fn empty_step(&self, start_us: i64) -> RoiStep {
        RoiStep { start_us, features: [self.centre.0, self.centre.1, 0.0, 0.0] }
    }

    /// Compute the open window's step and clear the counts.
    fn close(&mut self) -> RoiStep {
        let start_us = self.clock.t0.unwrap_or(0) + self.window * self.config.step_us;
        let step = self.compute(start_us);
        self.cols.fill(0);
        self.rows.fill(0);
        self.count = 0;
        self.stamp_now = self.stamp_now.wrapping_add(1);
        if self.stamp_now == 0 {
            self.stamp.fill(0);
            self.stamp_now = 1;
        }
        step
    }

    fn compute(&mut self, start_us: i64) -> RoiStep {
        if self.count < self.config.min_events.max(1) {
            return self.empty_step(start_us);
        }
        let (Some((mut x0, mut x1)), Some((mut y0, mut y1))) =
            (span(&self.cols, self.count, self.config.edge), span(&self.rows, self.count, self.config.edge))
        else {
            return self.empty_step(start_us);
        };
        let (wx, wy) = (x1 - x0 + 1, y1 - y0 + 1);
        if wx > wy {
            x0 = densest(&self.cols[x0..=x1], wy) + x0;
            x1 = x0 + wy - 1;
        } else if wy > wx {
            y0 = densest(&self.rows[y0..=y1], wx) + y0;
            y1 = y0 + wx - 1;
        }
        let side = x1 - x0 + 1;
        let w = self.width as usize;
        let mut active = 0u32;
        for y in y0..=y1 {
            let row = &self.stamp[y * w + x0..=y * w + x1];
            active += row.iter().filter(|&&s| s == self.stamp_now).count() as u32;
        }
        self.centre = ((x0 + x1) as f32 / 2.0, (y0 + y1) as f32 / 2.0);
        let pct = 100.0 * active as f32 / (side * side) as f32;
        RoiStep { start_us, features: [self.centre.0, self.centre.1, side as f32, pct] }
    }
}

/// First and last index of the edges (runs of `edge` consecutive counts above the mean).
fn span(counts: &[u32], total: u32, edge: usize) -> Option<(usize, usize)> {
    // count > total / len, compared exactly in integers
    let n = counts.len() as u64;
    let above = |c: u32| u64::from(c) * n > u64::from(total);
    let mut first = None;
    let mut last = None;
    let mut run = 0;
    for (i, &c) in counts.iter().enumerate() {
        run = if above(c) { run + 1 } else { 0 };
        if run >= edge {
            first.get_or_insert(i + 1 - edge);
            last = Some(i);
        }
    }
    Some((first?, last?))
}

/// Offset of the window of `len` consecutive counts with the largest sum (the first on a tie).
fn densest(counts: &[u32], len: usize) -> usize {
    let mut sum: u64 = counts[..len].iter().map(|&c| u64::from(c)).sum();
    let (mut best, mut at) = (sum, 0);
    for i in len..counts.len() {
        sum = sum + u64::from(counts[i]) - u64::from(counts[i - len]);
        if sum > best {
            best = sum;
            at = i + 1 - len;
        }
    }
    at
}

/// All ROI steps of a stream.
pub fn roi(events: Events<'_>, config: RoiConfig) -> Result<Vec<RoiStep>> {
    let mut acc = RoiAccumulator::new(events.width(), events.height(), config)?;
    if let (Some(&first), Some(&last)) = (events.t().first(), events.t().last()) {
        // the pushed steps and the one flush returns
        acc.check_steps(acc.windows().completed(first, last).saturating_add(1))?;
    }
    let mut out = acc.push(events)?;
    out.extend(acc.finish());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the `limits` fuzz target: `advance(i64::MIN)` once wrapped `t_us - t0` and
    /// made billions of empty steps.
    #[test]
    fn advance_far_back_or_far_ahead_is_bounded() {
        let config = RoiConfig { step_us: 256, t0_us: None, edge: 2, min_events: 1 };
        let mut acc = RoiAccumulator::new(8192, 746, config).unwrap().with_max_bytes(1000);
        let t = [549_755_813_887i64];
        acc.push(Events::new(&[0], &[0], &t, &[true], 8192, 746).unwrap()).unwrap();
        assert!(acc.advance(i64::MIN).unwrap().is_empty());
        assert!(matches!(acc.advance(i64::MAX), Err(Error::Limit { .. })));
        assert_eq!(acc.advance(t[0] + 256 * 3).unwrap().len(), 3);
    }

    /// 40 M steps are 960 MB of steps, and as much again as the caller's arrays: the check
    /// counts both (48 bytes a step), so the default 1 GiB refuses them before allocating.
    #[test]
    fn a_long_advance_counts_what_it_allocates() {
        let config = RoiConfig { step_us: 1000, t0_us: None, edge: 2, min_events: 1 };
        let mut acc = RoiAccumulator::new(240, 180, config).unwrap();
        acc.push(Events::new(&[0], &[0], &[0], &[true], 240, 180).unwrap()).unwrap();
        let e = acc.advance(40_000_000 * 1000).unwrap_err();
        assert!(matches!(e, Error::Limit { size: 1_920_000_000, .. }), "{e}");
        // within the bound, the room is reserved once, exactly
        let steps = acc.advance(1000 * 1000).unwrap();
        assert_eq!(steps.len(), 1000);
        assert!(steps.capacity() <= 1001);
    }

    #[test]
    fn edges_and_densest_window() {
        assert_eq!(span(&[0, 5, 5, 0, 0, 5, 5, 5, 0, 0], 25, 2), Some((1, 7)));
        assert_eq!(span(&[0, 5, 0, 5, 0, 0, 0, 0, 0, 0], 10, 2), None);
        assert_eq!(densest(&[1, 1, 5, 5, 1, 1], 2), 2);
        assert_eq!(densest(&[3, 3, 3], 2), 0);
    }
}
