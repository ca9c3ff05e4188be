//! Temporal Binary Representation: per pixel, bit `i` of a frame is set when any event fell in
//! bin `i` of the frame (`bits` bins of `dt_bin_us`, bin 0 the oldest, so the newest bin is the
//! most significant bit). Frames are aligned to `t0_us` (default: the first event), evenly
//! spaced, empty ones included, up to the frame holding the last event.

use super::Clock;
use crate::error::{Error, Result};
use crate::events::{Columns, Events};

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
}

impl TbrAccumulator {
    pub fn new(width: u16, height: u16, config: TbrConfig) -> Result<Self> {
        if config.dt_bin_us <= 0 || !(1..=8).contains(&config.bits) {
            return Err(Error::InvalidConfig {
                name: "tbr",
                reason: format!(
                    "dt_bin_us must be > 0 and bits in 1..=8, got {} and {}",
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
        })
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
        let sensor = (self.width, self.height);
        super::push_columns(self, sensor, cols, |acc, events| acc.push(events))
    }

    /// Add `events` (after everything pushed before); returns the frames they completed.
    /// Events before `t0_us` are an error.
    pub fn push(&mut self, events: Events<'_>) -> Result<Frames> {
        let mut out = Frames::default();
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
    pub fn advance(&mut self, t_us: i64) -> Frames {
        let mut out = Frames::default();
        let t0 = self.clock.advance(t_us);
        // frames before `reached` end at or before t_us
        let reached = (t_us - t0).div_euclid(self.span());
        if self.open {
            if self.frame >= reached {
                return out;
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
        out
    }

    /// The frame holding the last event (if any event came since the last completed frame).
    pub fn flush(&mut self) -> Frames {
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
    let mut out = acc.push(events)?;
    let rest = acc.flush();
    out.start_us.extend(rest.start_us);
    out.frames.extend(rest.frames);
    Ok(out)
}
