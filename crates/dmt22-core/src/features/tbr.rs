//! Temporal Binary Representation: per pixel, bit `i` of a frame is set when any event fell in
//! bin `i` of the frame (`bits` bins of `dt_bin_us`, bin 0 the oldest, so the newest bin is the
//! most significant bit). Frames are aligned to `t0_us` (default: the first event), evenly
//! spaced, empty ones included, up to the frame holding the last event.
//!
//! A push writes each completed frame once, straight into the caller's output (numpy's array
//! from Python), and only the frame still open stays in the accumulator. The frames before it
//! split by time across threads: frames are independent given their window, so any split
//! gives the same bytes.

use super::blocks::{Block, in_steps, validated_blocks};
use super::{Clock, Windows};
use crate::error::{Error, Result};
use crate::events::{Columns, Events, VALIDATE_BLOCK, VALIDATE_FIRST, check_columns, for_each_valid_block};
use crate::limits;
use crate::threads::MIN_EVENTS_PER_THREAD;

/// Longest bin (us, about 12.7 days): frame arithmetic stays far from i64 overflow.
const MAX_BIN_US: i64 = 1 << 40;

/// TBR settings. Times in microseconds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TbrConfig {
    pub dt_bin_us: i64,
    /// Bins per frame, 1..=8.
    pub bits: u32,
    /// Start of the first frame; `None` = the first event's time.
    pub t0_us: Option<i64>,
}

impl Default for TbrConfig {
    fn default() -> Self {
        Self { dt_bin_us: 3750, bits: 8, t0_us: None }
    }
}

/// Completed frames: start times (us) and `frames.len() / (width * height)` frames, row-major.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Frames {
    pub start_us: Vec<i64>,
    pub frames: Vec<u8>,
}

impl Frames {
    /// `frames` zero frames of `cells` bytes (fresh pages, on huge pages where large), sized by
    /// [`TbrAccumulator::frames_for`], which bounded the bytes; made fallibly
    /// ([`Error::OutOfMemory`] when the allocator refuses).
    fn zeroed(frames: usize, cells: usize) -> Result<Self> {
        let bytes = usize::try_from(limits::bytes_of(frames as u64, cells as u64)).unwrap_or(usize::MAX);
        let start_us = limits::try_zeroed(frames, || "TBR frame starts".into())?;
        Ok(Self { start_us, frames: limits::try_zeroed(bytes, || format!("TBR frames ({frames} frames)"))? })
    }

    /// These frames as the output of a push (already zeroed).
    fn as_out(&mut self) -> FramesOut<'_> {
        FramesOut { start_us: &mut self.start_us, frames: &mut self.frames, zeroed: true }
    }
}

/// Where a push writes its frames: one start time (us) and one `width * height` frame per
/// frame, sized by [`TbrAccumulator::frames_for`]. Every byte is written.
pub struct FramesOut<'a> {
    pub start_us: &'a mut [i64],
    pub frames: &'a mut [u8],
    /// The frames are all zeros already (`numpy.zeros`, `vec![0; n]`, whose fresh pages the
    /// kernel zeroed): they are not cleared again. False for a reused buffer.
    pub zeroed: bool,
}

/// The frame arithmetic of one stream: times (us) to frames and bins.
#[derive(Clone, Copy)]
struct Geometry {
    t0: i64,
    dt: i64,
    span: i64,
    width: usize,
    cells: usize,
}

impl Geometry {
    /// The frame of `t`; `t` within `[t0, t0 + i64::MAX]` (a validated event).
    fn frame_of(&self, t: i64) -> i64 {
        (t - self.t0) / self.span
    }

    fn start_of(&self, frame: i64) -> i64 {
        self.t0 + frame * self.span
    }

    /// Set the bits of validated events (`t` sorted, in frames `first..`) in `out`, whose
    /// frame 0 is frame `first`. Per bin, the run of its events (found by a binary search in
    /// the block, which is in cache) writes one bit value. `ahead`: the next block, whose
    /// cache lines are read on the way ([`in_steps`]). `None` if a frame is outside `out`.
    fn bin(
        &self,
        (xs, ys, ts): Block<'_>,
        first: i64,
        out: &mut [u8],
        ahead: Option<Block<'_>>,
    ) -> Option<()> {
        let mut start = 0;
        while start < ts.len() {
            let rel = ts[start] - self.t0;
            let frame = rel / self.span;
            let bin = (rel - frame * self.span) / self.dt;
            let bin_end = self.t0 + frame * self.span + (bin + 1) * self.dt;
            let end = start + ts[start..].partition_point(|&t| t < bin_end);
            let at = usize::try_from(frame - first).ok()?.checked_mul(self.cells)?;
            let slot = out.get_mut(at..at + self.cells)?;
            let bit = 1u8 << bin;
            in_steps(start, end, ahead, |from, to| {
                for (&x, &y) in xs[from..to].iter().zip(&ys[from..to]) {
                    slot[y as usize * self.width + x as usize] |= bit;
                }
            });
            start = end;
        }
        Some(())
    }
}

/// One piece of a push: events not yet validated (after `previous`, the event before them),
/// all in the frames that `out` holds from frame `first` on.
struct Piece<'a> {
    cols: Columns<'a>,
    previous: Option<i64>,
    first: i64,
    out: &'a mut [u8],
}

impl Piece<'_> {
    /// Validate and bin the piece block by block (a block is checked just before it is
    /// binned, so the input is read from memory once). False at a block that is invalid or
    /// leaves the piece's frames: the caller then looks for the error from the start of the
    /// call (the frames are partly written).
    /// `sensor` `None`: the events were validated already and are not checked again.
    fn run(self, g: &Geometry, sensor: Option<(u16, u16)>) -> bool {
        let frames = (self.out.len() / g.cells) as i64;
        let (lo, hi) = (g.start_of(self.first), g.start_of(self.first + frames));
        let out = self.out;
        let outside = || Error::InvalidConfig { name: "tbr", reason: "an event outside its piece".into() };
        validated_blocks(self.cols, sensor, self.previous, 0, VALIDATE_BLOCK, |b, next| {
            if b.t[0] < lo || b.t[b.t.len() - 1] >= hi {
                return Err(outside());
            }
            g.bin((b.x, b.y, b.t), self.first, out, next).ok_or_else(outside)
        })
        .is_ok()
    }
}

/// Streaming TBR over one sensor.
#[derive(Clone, Debug)]
pub struct TbrAccumulator {
    config: TbrConfig,
    width: u16,
    height: u16,
    clock: Clock,
    /// Index of the open frame (its bits are in `current`).
    frame: i64,
    current: Vec<u8>,
    open: bool,
    /// After `advance` with no frame open: the first frame not yet returned.
    pending: Option<i64>,
    /// Most bytes (frames plus start times) one call may return.
    max_bytes: u64,
    min_events_per_thread: usize,
}

impl TbrAccumulator {
    /// An accumulator for a `width` x `height` sensor (checked against
    /// [`limits::MAX_SENSOR_SIDE`]); one call returns at most [`limits::DEFAULT_MAX_BYTES`]
    /// (see [`TbrAccumulator::with_max_bytes`]).
    pub fn new(width: u16, height: u16, config: TbrConfig) -> Result<Self> {
        limits::check_sensor(u64::from(width), u64::from(height), "")?;
        if config.dt_bin_us <= 0 || !(1..=8).contains(&config.bits) || config.dt_bin_us > MAX_BIN_US {
            return Err(Error::InvalidConfig {
                name: "tbr",
                reason: format!(
                    "dt_bin_us must be in 1..=2^40 and bits in 1..=8, got {} and {}",
                    config.dt_bin_us, config.bits
                ),
            });
        }
        Ok(Self {
            clock: Clock::new(config.t0_us),
            config,
            width,
            height,
            frame: 0,
            current: limits::try_zeroed(width as usize * height as usize, || "a TBR frame".into())?,
            open: false,
            pending: None,
            max_bytes: limits::DEFAULT_MAX_BYTES,
            min_events_per_thread: MIN_EVENTS_PER_THREAD,
        })
    }

    /// Bound the bytes (frames plus 8-byte start times) one call may return: a call that
    /// would return more (a long gap, many timestamp wraps) fails with [`Error::Limit`] before
    /// allocating, and changes nothing.
    pub fn with_max_bytes(mut self, max_bytes: u64) -> Self {
        self.max_bytes = max_bytes;
        self
    }

    /// Let a push split across threads from `n` events per piece (at least 1) instead of
    /// [`MIN_EVENTS_PER_THREAD`]: for tests, so that small streams take the threaded path.
    pub fn set_min_events_per_thread(&mut self, n: usize) {
        self.min_events_per_thread = n.max(1);
    }

    /// Pixels of one frame.
    pub fn cells(&self) -> usize {
        self.current.len()
    }

    /// Fail with [`Error::Limit`] when returning `frames` frames would pass `max_bytes`.
    pub(crate) fn check_frames(&self, frames: i128) -> Result<()> {
        let frames = limits::count_in_range(frames, "TBR frames", self.max_bytes)?;
        let bytes = limits::bytes_of(frames, self.current.len() as u64 + 8);
        limits::check_bytes(
            || format!("TBR frames ({frames} frames of {} x {} pixels)", self.width, self.height),
            bytes,
            self.max_bytes,
            "stream the recording in chunks (TbrAccumulator.push per chunk, or --stream), or raise max_bytes",
        )
    }

    /// Where the frames stand, for the bounds of a push or an advance.
    pub(crate) fn windows(&self) -> Windows {
        let open = self.open.then_some(self.frame);
        Windows { t0: self.clock.t0, span: self.span(), open, pending: self.pending }
    }

    /// How many frames a push of events with times `t` returns (with `finish`, the open frame
    /// too), so the caller can size the output of [`TbrAccumulator::push_into`]. Fails with
    /// [`Error::Limit`] when they would pass `max_bytes`.
    pub fn frames_for(&self, t: &[i64], finish: bool) -> Result<usize> {
        let completed = match (t.first(), t.last()) {
            (Some(&first), Some(&last)) => self.windows().completed(first, last).max(0),
            _ => 0,
        };
        let open_after = !t.is_empty() || self.open;
        let frames = completed.saturating_add(i128::from(finish && open_after));
        self.check_frames(frames)?;
        Ok(usize::try_from(frames).unwrap_or(usize::MAX))
    }

    fn span(&self) -> i64 {
        self.config.dt_bin_us * i64::from(self.config.bits)
    }

    fn start_of(&self, frame: i64) -> i64 {
        self.clock.t0.unwrap_or(0) + frame * self.span()
    }

    /// Add columns not yet validated (a binding's input); returns the frames they completed.
    /// On an error the accumulator is as before the call.
    pub fn push_columns(&mut self, cols: Columns<'_>) -> Result<Frames> {
        let frames = self.frames_for(cols.t, false)?;
        let mut out = Frames::zeroed(frames, self.cells())?;
        self.push_into(cols, 1, false, out.as_out())?;
        Ok(out)
    }

    /// Add `events` (after everything pushed before); returns the frames they completed.
    /// Events before `t0_us` are an error.
    pub fn push(&mut self, events: Events<'_>) -> Result<Frames> {
        super::check_sensor(&events, (self.width, self.height))?;
        self.push_columns(Columns { sensor: None, ..Columns::from(events) })
    }

    /// Add columns not yet validated (after everything pushed before) and write the frames
    /// they complete into `out`, sized by [`TbrAccumulator::frames_for`] with the same
    /// `finish`; with `finish` the open frame comes last and the stream ends. `threads`: 0 =
    /// all cores; the frames split by time, each piece validated as it is binned, so the input
    /// is read from memory once. Errors name the first bad event; on an error the accumulator
    /// is as before the call (`out` is then partly written).
    pub fn push_into(
        &mut self,
        cols: Columns<'_>,
        threads: usize,
        finish: bool,
        out: FramesOut<'_>,
    ) -> Result<()> {
        self.write(cols, threads, finish, out, true)
    }

    /// [`TbrAccumulator::push_into`] (without `finish`) for events validated already (a
    /// filter chain's kept events): they are not checked again.
    pub(crate) fn push_validated_into(
        &mut self,
        events: Events<'_>,
        threads: usize,
        out: FramesOut<'_>,
    ) -> Result<()> {
        super::check_sensor(&events, (self.width, self.height))?;
        self.write(Columns::from(events), threads, false, out, false)
    }

    /// [`TbrAccumulator::push_into`], checking the events as they are binned when `check`.
    fn write(
        &mut self,
        cols: Columns<'_>,
        threads: usize,
        finish: bool,
        mut out: FramesOut<'_>,
        check: bool,
    ) -> Result<()> {
        let want = self.frames_for(cols.t, finish)?;
        let cells = self.cells();
        if out.start_us.len() != want
            || out.frames.len() as u64 != limits::bytes_of(want as u64, cells as u64)
        {
            return Err(Error::InvalidConfig {
                name: "frames out",
                reason: format!(
                    "the push returns {want} frames of {cells} pixels, the output holds {} start times and {} bytes",
                    out.start_us.len(),
                    out.frames.len()
                ),
            });
        }
        let sensor = (self.width, self.height);
        let n = cols.len();
        if cols.y.len() != n || cols.t.len() != n || cols.p.len() != n {
            return Err(Error::LengthMismatch { x: n, y: cols.y.len(), t: cols.t.len(), p: cols.p.len() });
        }
        // the first block is checked before the clock (the order of errors of a chunked push)
        let head = if n <= VALIDATE_FIRST { n } else { VALIDATE_BLOCK };
        if check {
            check_columns(&cols.x[..head], &cols.y[..head], &cols.t[..head], sensor.0, sensor.1, None, 0)?;
        }
        let saved = (n > head).then(|| self.clone());
        let result = self.push_checked(cols, threads, &mut out, check);
        if result.is_err() {
            if let Some(saved) = saved {
                *self = saved;
            }
            return result;
        }
        if finish && self.open {
            // the open frame is the last slot
            let last = self.start_of(self.frame);
            let (starts, frames) = (&mut out.start_us[want - 1..], &mut out.frames[(want - 1) * cells..]);
            starts[0] = last;
            frames.copy_from_slice(&self.current);
            self.current.fill(0);
            self.open = false;
            self.frame += 1;
            self.pending = None;
        }
        Ok(())
    }

    /// [`TbrAccumulator::push_into`] past the output and first-block checks.
    fn push_checked(
        &mut self,
        cols: Columns<'_>,
        threads: usize,
        out: &mut FramesOut<'_>,
        check: bool,
    ) -> Result<()> {
        let Some((first, t0)) = self.clock.admit_times(cols.t)? else {
            return Ok(());
        };
        let sensor = (self.width, self.height);
        let checked = check.then_some(sensor);
        let last_t = cols.t[cols.len() - 1];
        if last_t < first {
            // not sorted: the error is found below
            return Err(first_error(cols, sensor));
        }
        let g = Geometry {
            t0,
            dt: self.config.dt_bin_us,
            span: self.span(),
            width: self.width as usize,
            cells: self.cells(),
        };
        let base = if self.open { self.frame } else { self.pending.unwrap_or_else(|| g.frame_of(first)) };
        let last = g.frame_of(last_t);
        let done = usize::try_from(last - base).unwrap_or(0);
        let (starts, frames) = (&mut out.start_us[..done], &mut out.frames[..done * g.cells]);
        for (k, s) in starts.iter_mut().enumerate() {
            *s = g.start_of(base + k as i64);
        }
        if !out.zeroed {
            frames.fill(0);
        }
        if self.open && self.frame < last {
            frames[..g.cells].copy_from_slice(&self.current);
            self.current.fill(0);
        }
        // the events before the last frame, in pieces of whole frames, then the last frame's
        let k = cols.t.partition_point(|&t| t < g.start_of(last));
        let parts = self.threads_for(k, threads, done);
        let mut pieces = Vec::with_capacity(parts + 1);
        let (mut rest, mut from, mut frame) = (frames, 0usize, base);
        for p in 1..=parts {
            let (to, next) = if p == parts {
                (k, last)
            } else {
                let f = g.frame_of(cols.t[k * p / parts].clamp(first, last_t)).clamp(frame, last);
                (cols.t[..k].partition_point(|&t| t < g.start_of(f)).max(from), f)
            };
            let (head, tail) = rest.split_at_mut(usize::try_from(next - frame).unwrap_or(0) * g.cells);
            let previous = from.checked_sub(1).map(|i| cols.t[i]);
            pieces.push(Piece { cols: cols.slice(from, to), previous, first: frame, out: head });
            (rest, from, frame) = (tail, to, next);
        }
        let previous = k.checked_sub(1).map(|i| cols.t[i]);
        let open = Piece { cols: cols.slice(k, cols.len()), previous, first: last, out: &mut self.current };
        let mut pieces = pieces.into_iter();
        let first_piece = pieces.next();
        let ok = std::thread::scope(|scope| {
            let handles: Vec<_> = pieces.map(|piece| scope.spawn(move || piece.run(&g, checked))).collect();
            let mut ok = first_piece.is_none_or(|piece| piece.run(&g, checked));
            for h in handles {
                ok &= h.join().unwrap_or(false);
            }
            ok && open.run(&g, checked)
        });
        if !ok {
            return Err(first_error(cols, sensor));
        }
        self.frame = last;
        self.open = true;
        self.pending = None;
        Ok(())
    }

    /// Threads for `events` events in `frames` frames when `threads` are allowed (0 = all cores).
    fn threads_for(&self, events: usize, threads: usize, frames: usize) -> usize {
        crate::threads::threads_for(events, threads, self.min_events_per_thread).min(frames).max(1)
    }

    /// The stream has reached `t_us` (no later event is before it): return every frame that
    /// ends at or before `t_us`, empty ones included, so frames keep coming while no events do.
    /// Before any event, `t_us` becomes the first frame's start unless `t0_us` was given.
    /// Fails with [`Error::Limit`] (changing nothing) when the frames would pass `max_bytes`.
    pub fn advance(&mut self, t_us: i64) -> Result<Frames> {
        let mut out = Frames::default();
        self.advance_into(t_us, &mut out)?;
        Ok(out)
    }

    /// [`TbrAccumulator::advance`], appending the frames to `out` (a buffer that is reused);
    /// its room is reserved fallibly ([`Error::OutOfMemory`]) before any change.
    pub(crate) fn advance_into(&mut self, t_us: i64, out: &mut Frames) -> Result<()> {
        // checked before any change
        let (reached, from) = self.windows().reached(t_us);
        self.check_frames(reached - from)?;
        let due = usize::try_from((reached - from).max(0)).unwrap_or(usize::MAX);
        let cells = self.cells();
        limits::try_grow(&mut out.start_us, due, || "TBR frame starts".into())?;
        limits::try_grow(&mut out.frames, due.saturating_mul(cells), || "TBR frames".into())?;
        // past the check, `reached` is at most a few more than `from`; far below, nothing is due
        let reached = i64::try_from(reached).unwrap_or(i64::MIN);
        self.clock.advance(t_us);
        if self.open {
            if self.frame >= reached {
                return Ok(());
            }
            self.emit(out);
            self.open = false;
            self.pending = Some(self.frame + 1);
        }
        let from = self.pending.unwrap_or(0);
        for f in from..reached {
            out.start_us.push(self.start_of(f));
            out.frames.extend(std::iter::repeat_n(0u8, cells));
        }
        self.pending = Some(from.max(reached));
        Ok(())
    }

    fn emit(&mut self, out: &mut Frames) {
        out.start_us.push(self.start_of(self.frame));
        out.frames.extend_from_slice(&self.current);
        self.current.fill(0);
    }

    /// The frame holding the last event (if any event came since the last completed frame).
    pub fn finish(&mut self) -> Result<Frames> {
        self.pending = None;
        let mut out = Frames::default();
        if self.open {
            limits::try_grow(&mut out.start_us, 1, || "TBR frame starts".into())?;
            limits::try_grow(&mut out.frames, self.cells(), || "a TBR frame".into())?;
            self.emit(&mut out);
            self.open = false;
            self.frame += 1;
        }
        Ok(out)
    }
}

/// The first bad event of `cols`, found block by block as a chunked push would meet it.
fn first_error(cols: Columns<'_>, sensor: (u16, u16)) -> Error {
    match for_each_valid_block(cols, sensor.0, sensor.1, |_| Ok(())) {
        Err(e) => e,
        // every event is valid: the pieces disagree with the frame arithmetic (a bug)
        Ok(()) => Error::InvalidConfig { name: "tbr", reason: "events left their frame's piece".into() },
    }
}

/// All TBR frames of a stream.
pub fn tbr(events: Events<'_>, config: TbrConfig) -> Result<Frames> {
    tbr_threads(events, config, 1)
}

/// All TBR frames of a stream, on `threads` threads (0 = all cores); the same frames as
/// [`tbr`].
pub fn tbr_threads(events: Events<'_>, config: TbrConfig, threads: usize) -> Result<Frames> {
    let mut acc = TbrAccumulator::new(events.width(), events.height(), config)?;
    let frames = acc.frames_for(events.t(), true)?;
    let mut out = Frames::zeroed(frames, acc.cells())?;
    acc.push_into(Columns::new(events.x(), events.y(), events.t(), events.p()), threads, true, out.as_out())?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_event(t: i64) -> (Vec<u16>, Vec<u16>, Vec<i64>, Vec<bool>) {
        (vec![1], vec![1], vec![t], vec![true])
    }

    #[test]
    fn a_long_gap_is_refused_before_allocating_and_changes_nothing() {
        let mut acc = TbrAccumulator::new(240, 180, TbrConfig::default()).unwrap();
        let (x, y, t, p) = one_event(0);
        acc.push(Events::new(&x, &y, &t, &p, 240, 180).unwrap()).unwrap();
        let (x, y, t, p) = one_event(71 * 60 * 1_000_000);
        let e = acc.push(Events::new(&x, &y, &t, &p, 240, 180).unwrap()).unwrap_err();
        assert!(matches!(e, Error::Limit { limit: limits::DEFAULT_MAX_BYTES, .. }), "{e}");
        // unchanged: a later event in the next frame still completes exactly one frame
        let (x, y, t, p) = one_event(30_000);
        assert_eq!(acc.push(Events::new(&x, &y, &t, &p, 240, 180).unwrap()).unwrap().start_us, vec![0]);
        // a larger max_bytes admits it
        let mut acc = TbrAccumulator::new(2, 2, TbrConfig::default()).unwrap().with_max_bytes(u64::MAX);
        let t = [0, 71 * 60 * 1_000_000];
        let f = acc.push(Events::new(&[0, 0], &[0, 0], &t, &[true, true], 2, 2).unwrap()).unwrap();
        assert_eq!(f.start_us.len(), 142_000);
    }

    #[test]
    fn advance_far_back_or_far_ahead_is_bounded() {
        let mut acc = TbrAccumulator::new(240, 180, TbrConfig::default()).unwrap();
        let (x, y, t, p) = one_event(549_755_813_887);
        acc.push(Events::new(&x, &y, &t, &p, 240, 180).unwrap()).unwrap();
        assert!(acc.advance(i64::MIN).unwrap().start_us.is_empty());
        assert!(matches!(acc.advance(i64::MAX), Err(Error::Limit { .. })));
        // huge spans are refused whatever max_bytes says
        let mut acc = TbrAccumulator::new(1, 1, TbrConfig::default()).unwrap().with_max_bytes(u64::MAX);
        let t = [i64::MIN, i64::MAX];
        assert!(acc.push(Events::new(&[0, 0], &[0, 0], &t, &[true, true], 1, 1).unwrap()).is_err());
    }
}
