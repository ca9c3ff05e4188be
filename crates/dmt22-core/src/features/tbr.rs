//! Temporal Binary Representation: per pixel, bit `i` of a frame is set when any event fell in
//! bin `i` of the frame (`bits` bins of `dt_bin_us`, bin 0 the oldest, so the newest bin is the
//! most significant bit). Frames are aligned to `t0_us` (default: the first event), evenly
//! spaced, empty ones included, up to the frame holding the last event.

use super::Clock;
use crate::error::{Error, Result};
use crate::events::{Columns, Events};
use crate::limits;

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

/// Streaming TBR over one sensor.
#[derive(Clone, Debug)]
pub struct TbrAccumulator {
    config: TbrConfig,
    width: u16,
    height: u16,
    clock: Clock,
    /// Index of the open frame, its bin, and the end (us) of that bin.
    frame: i64,
    bin: u32,
    bin_end: i64,
    current: Vec<u8>,
    open: bool,
    /// After `advance` with no frame open: the first frame not yet returned.
    pending: Option<i64>,
    /// Most bytes (frames plus start times) one call may return.
    max_bytes: u64,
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
            bin: 0,
            bin_end: 0,
            current: vec![0; width as usize * height as usize],
            open: false,
            pending: None,
            max_bytes: limits::DEFAULT_MAX_BYTES,
        })
    }

    /// Bound the bytes (frames plus 8-byte start times) one call may return: a call that
    /// would return more (a long gap, many timestamp wraps) fails with [`Error::Limit`] before
    /// allocating, and changes nothing.
    pub fn with_max_bytes(mut self, max_bytes: u64) -> Self {
        self.max_bytes = max_bytes;
        self
    }

    /// Fail with [`Error::Limit`] when returning `frames` frames would pass `max_bytes`.
    fn check_frames(&self, frames: i128) -> Result<()> {
        let frames = limits::count_in_range(frames, "TBR frames", self.max_bytes)?;
        let bytes = limits::bytes_of(frames, self.current.len() as u64 + 8);
        limits::check_bytes(
            || format!("TBR frames ({frames} frames of {} x {} pixels)", self.width, self.height),
            bytes,
            self.max_bytes,
            "stream the recording in chunks (TbrAccumulator.push per chunk, or --stream), or raise max_bytes",
        )
    }

    /// Frames a push of events from `first` to `last` us would complete (exact, in i128 so
    /// hostile timestamps cannot overflow).
    fn frames_completed(&self, first: i64, last: i64) -> i128 {
        let t0 = i128::from(self.clock.t0.unwrap_or(first));
        let span = i128::from(self.span());
        if i128::from(last) - t0 > i128::from(i64::MAX) || i128::from(last) + 2 * span > i128::from(i64::MAX)
        {
            // times relative to t0, or the end of the last bin, would overflow i64 (a bin end
            // that wraps once made `push` loop forever): refused
            return i128::MAX;
        }
        let last_frame = (i128::from(last) - t0).div_euclid(span);
        let from = if self.open {
            i128::from(self.frame)
        } else {
            self.pending.map_or_else(|| (i128::from(first) - t0).div_euclid(span), i128::from)
        };
        last_frame - from
    }

    fn span(&self) -> i64 {
        self.config.dt_bin_us * i64::from(self.config.bits)
    }

    fn start_of(&self, frame: i64) -> i64 {
        self.clock.t0.unwrap_or(0) + frame * self.span()
    }

    /// Add columns not yet validated (a binding's input), validating them block by block as
    /// they are used, so the input is read from memory once. On an error the accumulator is
    /// as before the call.
    pub fn push_columns(&mut self, cols: Columns<'_>) -> Result<Frames> {
        // bound the whole call (not each validated block) before anything is allocated
        if let (Some(&first), Some(&last)) = (cols.t.first(), cols.t.last()) {
            self.check_frames(self.frames_completed(first, last))?;
        }
        let sensor = (self.width, self.height);
        super::push_columns(self, sensor, cols, |acc, events| acc.push(events))
    }

    /// Add `events` (after everything pushed before); returns the frames they completed.
    /// Events before `t0_us` are an error.
    pub fn push(&mut self, events: Events<'_>) -> Result<Frames> {
        let mut out = Frames::default();
        if let (Some(&first), Some(&last)) = (events.t().first(), events.t().last()) {
            self.check_frames(self.frames_completed(first, last))?;
        }
        let Some((first, t0)) = self.clock.admit(&events, (self.width, self.height))? else { return Ok(out) };
        let w = self.width as usize;
        let dt = self.config.dt_bin_us;
        let bits = i64::from(self.config.bits);
        // room for every frame this packet completes, so the output is never moved as it grows
        let last = *events.t().last().unwrap_or(&first);
        let completes = usize::try_from((last - t0) / (dt * bits) - self.frame.max(0)).unwrap_or(0);
        out.start_us.reserve(completes);
        out.frames.reserve(completes * self.current.len());
        if !self.open {
            self.open_frame_at(first);
            // the empty frames since an `advance`
            for f in self.pending.take().unwrap_or(self.frame)..self.frame {
                self.push_empty(&mut out, f);
            }
        }
        let (xs, ys, ts) = (events.x(), events.y(), events.t());
        let n = ts.len();
        let mut start = 0;
        while start < n {
            let t = ts[start];
            if t >= self.bin_end {
                let rel = t - t0;
                let frame = rel / (dt * bits);
                if frame != self.frame {
                    self.emit(&mut out);
                    for f in self.frame + 1..frame {
                        self.push_empty(&mut out, f);
                    }
                    self.frame = frame;
                }
                self.bin = ((rel - frame * dt * bits) / dt) as u32;
                self.bin_end = t0 + frame * dt * bits + (i64::from(self.bin) + 1) * dt;
            }
            // the run of events in this bin, with the frame and the bit in locals
            let end = start + ts[start..].partition_point(|&t| t < self.bin_end);
            let (current, bit) = (&mut self.current[..], 1u8 << self.bin);
            for i in start..end {
                current[ys[i] as usize * w + xs[i] as usize] |= bit;
            }
            start = end;
        }
        Ok(out)
    }

    fn open_frame_at(&mut self, t: i64) {
        let t0 = self.clock.t0.unwrap_or(t);
        let rel = t - t0;
        let span = self.span();
        self.frame = rel / span;
        self.bin = ((rel - self.frame * span) / self.config.dt_bin_us) as u32;
        self.bin_end = t0 + self.frame * span + (i64::from(self.bin) + 1) * self.config.dt_bin_us;
        self.open = true;
    }

    fn push_empty(&self, out: &mut Frames, frame: i64) {
        out.start_us.push(self.start_of(frame));
        out.frames.extend(std::iter::repeat_n(0u8, self.current.len()));
    }

    fn emit(&mut self, out: &mut Frames) {
        out.start_us.push(self.start_of(self.frame));
        out.frames.extend_from_slice(&self.current);
        self.current.fill(0);
    }

    /// The stream has reached `t_us` (no later event is before it): return every frame that
    /// ends at or before `t_us`, empty ones included, so frames keep coming while no events do.
    /// Before any event, `t_us` becomes the first frame's start unless `t0_us` was given.
    /// Fails with [`Error::Limit`] (changing nothing) when the frames would pass `max_bytes`.
    pub fn advance(&mut self, t_us: i64) -> Result<Frames> {
        let mut out = Frames::default();
        // in i128: `t_us - t0` may not fit i64 (a hostile `t_us`); checked before any change
        let t0 = i128::from(self.clock.t0.unwrap_or(t_us));
        let reached = (i128::from(t_us) - t0).div_euclid(i128::from(self.span()));
        let from = if self.open { i128::from(self.frame) } else { self.pending.map_or(0, i128::from) };
        self.check_frames(reached - from)?;
        // past the check, `reached` is at most a few more than `from`; far below, nothing is due
        let reached = i64::try_from(reached).unwrap_or(i64::MIN);
        self.clock.advance(t_us);
        if self.open {
            if self.frame >= reached {
                return Ok(out);
            }
            self.emit(&mut out);
            self.open = false;
            self.pending = Some(self.frame + 1);
        }
        let from = self.pending.unwrap_or(0);
        for f in from..reached {
            self.push_empty(&mut out, f);
        }
        self.pending = Some(from.max(reached));
        Ok(out)
    }

    /// The frame holding the last event (if any event came since the last completed frame).
    pub fn finish(&mut self) -> Frames {
        self.pending = None;
        let mut out = Frames::default();
        if self.open {
            self.emit(&mut out);
            self.open = false;
            self.frame += 1;
        }
        out
    }
}

/// All TBR frames of a stream.
pub fn tbr(events: Events<'_>, config: TbrConfig) -> Result<Frames> {
    let mut acc = TbrAccumulator::new(events.width(), events.height(), config)?;
    if let (Some(&first), Some(&last)) = (events.t().first(), events.t().last()) {
        // the pushed frames and the one flush returns
        acc.check_frames(acc.frames_completed(first, last).saturating_add(1))?;
    }
    let mut out = acc.push(events)?;
    let rest = acc.finish();
    out.start_us.extend(rest.start_us);
    out.frames.extend(rest.frames);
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

    /// Found by the `limits` fuzz target: an event within a frame of i64::MAX wrapped the bin
    /// end and `push` never returned.
    #[test]
    fn times_near_the_end_of_i64_are_refused_not_looped_on() {
        let mut acc = TbrAccumulator::new(2, 2, TbrConfig::default()).unwrap().with_max_bytes(u64::MAX);
        let t = [i64::MAX - 5];
        assert!(matches!(
            acc.push(Events::new(&[0], &[0], &t, &[true], 2, 2).unwrap()),
            Err(Error::Limit { .. })
        ));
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
