//! The preprocessing of a classifier as one streaming step: raw packets in, the steps of
//! features they complete out. `dmt22.pipeline.PipelineStream` in Python is this object.
//!
//! A [`PipelineStream`] holds an optional [`Denoiser`] (the paper's filter chain or a
//! baseline), one feature accumulator (ROI features or TBR frames) and, for TBR, an optional
//! centred crop or zero-pad of each frame. Its invariants:
//!
//! - Steps are aligned to the first *raw* event of the stream (not the first kept one) and
//!   come evenly spaced, empty ones included, with or without filters, so labels line up the
//!   same way whatever the filters remove.
//! - [`PipelineStream::push`] returns every step that ends at or before the packet's last raw
//!   event (the stream's clock); [`PipelineStream::advance`] moves the clock on without events
//!   (a quiet sensor); [`PipelineStream::finish`] returns the steps up to the one holding the
//!   clock (the last raw event, or a later `advance`). Any split of a stream into packets gives
//!   exactly the steps of one push of the whole; packets come in time order, never before the
//!   clock.
//! - Each packet is validated once: by the denoiser as it filters, whose kept events then go
//!   to the accumulator unchecked (they never leave the core), or by the accumulator when there
//!   is no denoiser.
//! - A call is bounded before anything changes: the steps a packet completes follow from its
//!   first and last times, and are checked against `max_bytes` by the accumulators' own checks
//!   (the cropped frames too); every buffer sized from the input is reserved fallibly. A long
//!   gap is an [`Error::Limit`], never an abort, and a call that fails changes nothing.
//!
//! The crop is that of `dmt22.features.crop_frames`: per axis, a target smaller than the
//! sensor takes the centred `target` pixels (offset `(side - target) / 2`), a larger one puts
//! the frame at offset `(target - side) / 2` of a zero frame.

use crate::error::{Error, Result};
use crate::events::{Columns, Events, OwnedEvents};
use crate::features::tbr::{Frames, FramesOut};
use crate::features::{RoiAccumulator, RoiConfig, RoiStep, TbrAccumulator, TbrConfig, Windows};
use crate::filters::baselines::Baseline;
use crate::filters::{ColumnsOut, FilterChain};
use crate::limits;

/// Buffers kept between calls (the chain's kept events, full TBR frames before their crop)
/// are given back after a call of more than this many events (or this many bytes of frames):
/// a live stream's packets reuse them, one call on a whole recording does not keep its size.
const KEEP_BUFFERS_UP_TO: usize = 1 << 20;

/// What removes noise before the features: the paper's chain or a baseline.
#[derive(Debug)]
pub enum Denoiser {
    Chain(FilterChain),
    Baseline(Baseline),
}

impl Denoiser {
    /// A copy with its state, allocated fallibly ([`FilterChain::try_clone`],
    /// [`Baseline::try_clone`]).
    pub fn try_clone(&self) -> Result<Self> {
        Ok(match self {
            Denoiser::Chain(c) => Denoiser::Chain(c.try_clone()?),
            Denoiser::Baseline(b) => Denoiser::Baseline(b.try_clone()?),
        })
    }

    fn sensor(&self) -> (u16, u16) {
        match self {
            Denoiser::Chain(c) => (c.width(), c.height()),
            Denoiser::Baseline(b) => (b.width(), b.height()),
        }
    }
}

/// Which features, with their settings; the steps' `t0_us` must be `None` (the stream aligns
/// them to its first raw event).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FeatureConfig {
    /// ROI features, one step of four per `step_us`.
    Roi(RoiConfig),
    /// TBR frames, one per `dt_bin_us * bits`, cropped or zero-padded (centred) to `crop`
    /// (width, height in pixels) when given.
    Tbr { config: TbrConfig, crop: Option<(u16, u16)> },
}

impl FeatureConfig {
    /// TBR frames of `step_us` (us) in `bits` bins (1..=8, dividing `step_us`), cropped or
    /// zero-padded to `crop` when given.
    pub fn tbr(step_us: i64, bits: u32, crop: Option<(u16, u16)>) -> Result<Self> {
        if bits == 0 || step_us % i64::from(bits) != 0 {
            return Err(Error::InvalidConfig {
                name: "tbr_bits",
                reason: format!("tbr_bits must be 1-8 and divide step_us ({step_us}), got {bits}"),
            });
        }
        let config = TbrConfig { dt_bin_us: step_us / i64::from(bits), bits, t0_us: None };
        Ok(FeatureConfig::Tbr { config, crop })
    }
}

/// The steps a call completed: start times (us) and their features, one after the other.
#[derive(Clone, Debug, PartialEq)]
pub struct Steps {
    pub start_us: Vec<i64>,
    pub features: StepFeatures,
}

/// The features of [`Steps`], row-major.
#[derive(Clone, Debug, PartialEq)]
pub enum StepFeatures {
    /// Four per step: centre x, centre y, side (pixels), active pixels (%).
    Roi(Vec<f32>),
    /// One frame per step, `height x width` of the sensor or of the crop.
    Tbr(Vec<u8>),
}

impl Steps {
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.start_us.len()
    }

    /// True when no step completed.
    pub fn is_empty(&self) -> bool {
        self.start_us.is_empty()
    }
}

/// A centred crop or zero-pad of `width x height` frames to `target` sides, per axis.
#[derive(Clone, Copy, Debug)]
struct Crop {
    width: usize,
    target: (usize, usize),
    /// First source column and row, first target column and row, columns and rows copied.
    from: (usize, usize),
    to: (usize, usize),
    copied: (usize, usize),
}

impl Crop {
    fn new((width, height): (u16, u16), (tw, th): (u16, u16)) -> Result<Self> {
        let side = u32::from(tw.max(th));
        if tw == 0 || th == 0 || side > limits::MAX_SENSOR_SIDE {
            return Err(Error::InvalidConfig {
                name: "tbr_crop",
                reason: format!("both sides must be in 1..={}, got {tw} x {th}", limits::MAX_SENSOR_SIDE),
            });
        }
        // per axis: (source start, target start, length), as `dmt22.features.crop_frames`
        let axis = |side: usize, target: usize| {
            if target <= side { ((side - target) / 2, 0, target) } else { (0, (target - side) / 2, side) }
        };
        let (sx, dx, cw) = axis(width.into(), tw.into());
        let (sy, dy, ch) = axis(height.into(), th.into());
        Ok(Self {
            width: width.into(),
            target: (tw.into(), th.into()),
            from: (sx, sy),
            to: (dx, dy),
            copied: (cw, ch),
        })
    }

    fn cells(&self) -> usize {
        self.target.0 * self.target.1
    }

    /// Write the crop of `frame` (a full frame) into `out` (one zeroed target frame).
    fn apply(&self, frame: &[u8], out: &mut [u8]) {
        let ((sx, sy), (dx, dy), (cw, ch)) = (self.from, self.to, self.copied);
        let tw = self.target.0;
        for r in 0..ch {
            let src = (sy + r) * self.width + sx;
            let dst = (dy + r) * tw + dx;
            out[dst..dst + cw].copy_from_slice(&frame[src..src + cw]);
        }
    }
}

/// The accumulator of a stream, with what TBR needs besides: the crop and the full frames of
/// the call being made (a buffer kept between calls when frames are cropped).
#[derive(Clone, Debug)]
enum Accumulator {
    Roi(RoiAccumulator),
    Tbr { acc: TbrAccumulator, crop: Option<Crop>, frames: Frames },
}

impl Accumulator {
    fn windows(&self) -> Windows {
        match self {
            Accumulator::Roi(a) => a.windows(),
            Accumulator::Tbr { acc, .. } => acc.windows(),
        }
    }

    fn empty(&self) -> Steps {
        let features = match self {
            Accumulator::Roi(_) => StepFeatures::Roi(Vec::new()),
            Accumulator::Tbr { .. } => StepFeatures::Tbr(Vec::new()),
        };
        Steps { start_us: Vec::new(), features }
    }

    /// Check that `due` steps fit `max_bytes` (the accumulator's check, and the cropped frames'),
    /// and reserve room for them (fallibly). Changes nothing but buffers.
    fn begin(&mut self, due: i128, max_bytes: u64) -> Result<Steps> {
        let due = due.max(0);
        match self {
            Accumulator::Roi(acc) => {
                acc.check_steps(due)?;
                let n = usize::try_from(due).unwrap_or(usize::MAX);
                let mut start_us = Vec::new();
                let mut features = Vec::new();
                limits::try_grow(&mut start_us, n, || "ROI step starts".into())?;
                limits::try_grow(&mut features, n.saturating_mul(4), || "ROI features".into())?;
                Ok(Steps { start_us, features: StepFeatures::Roi(features) })
            }
            Accumulator::Tbr { acc, crop, frames } => {
                acc.check_frames(due)?;
                let n = usize::try_from(due).unwrap_or(usize::MAX);
                let mut cropped = Vec::new();
                if let Some(crop) = crop {
                    let count = limits::count_in_range(due, "TBR frames", max_bytes)?;
                    let (tw, th) = crop.target;
                    // the full frames are made first and cropped after: both at once
                    let full = limits::bytes_of(count, acc.cells() as u64 + 8);
                    limits::check_bytes(
                        || {
                            format!(
                                "cropped TBR frames ({count} frames of {tw} x {th} pixels, and the full frames)"
                            )
                        },
                        limits::bytes_of(count, crop.cells() as u64).saturating_add(full),
                        max_bytes,
                        "stream the recording in shorter packets, or raise max_bytes",
                    )?;
                    limits::try_grow(&mut cropped, n.saturating_mul(crop.cells()), || {
                        "cropped TBR frames".into()
                    })?;
                }
                frames.start_us.clear();
                frames.frames.clear();
                limits::try_grow(&mut frames.start_us, n, || "TBR frame starts".into())?;
                limits::try_grow(&mut frames.frames, n.saturating_mul(acc.cells()), || "TBR frames".into())?;
                Ok(Steps { start_us: Vec::new(), features: StepFeatures::Tbr(cropped) })
            }
        }
    }

    /// Push a packet; appends its steps to `out` (TBR: to the frames buffer).
    fn push(&mut self, packet: Packet<'_>, threads: usize, out: &mut Steps) -> Result<()> {
        match self {
            Accumulator::Roi(acc) => {
                let steps = match packet {
                    Packet::Validated(ev) => acc.push_validated(ev, threads)?,
                    Packet::Raw(cols) => acc.push_columns(cols, threads)?,
                };
                append_roi(out, &steps);
            }
            Accumulator::Tbr { acc, frames, .. } => {
                let t = match packet {
                    Packet::Validated(ev) => ev.t(),
                    Packet::Raw(cols) => cols.t,
                };
                let want = acc.frames_for(t, false)?;
                let cells = acc.cells();
                // within the room `begin` reserved; zeros, so the push need not clear them
                let (s0, f0) = (frames.start_us.len(), frames.frames.len());
                limits::try_grow(&mut frames.start_us, want, || "TBR frame starts".into())?;
                limits::try_grow(&mut frames.frames, want.saturating_mul(cells), || "TBR frames".into())?;
                frames.start_us.resize(s0 + want, 0);
                frames.frames.resize(f0 + want * cells, 0);
                let into = FramesOut {
                    start_us: &mut frames.start_us[s0..],
                    frames: &mut frames.frames[f0..],
                    zeroed: true,
                };
                let result = match packet {
                    Packet::Validated(ev) => acc.push_validated_into(ev, threads, into),
                    Packet::Raw(cols) => acc.push_into(cols, threads, false, into),
                };
                if result.is_err() {
                    frames.start_us.truncate(s0);
                    frames.frames.truncate(f0);
                }
                result?;
            }
        }
        Ok(())
    }

    /// The clock reached `t_us`: append the steps that end at or before it.
    fn advance(&mut self, t_us: i64, out: &mut Steps) -> Result<()> {
        match self {
            Accumulator::Roi(acc) => append_roi(out, &acc.advance(t_us)?),
            Accumulator::Tbr { acc, frames, .. } => acc.advance_into(t_us, frames)?,
        }
        Ok(())
    }

    /// The steps gathered: for TBR, the frames buffer moved out, or cropped.
    fn end(&mut self, mut out: Steps) -> Steps {
        if let Accumulator::Tbr { crop, frames, acc } = self {
            out.start_us = std::mem::take(&mut frames.start_us);
            match (crop, &mut out.features) {
                (Some(crop), StepFeatures::Tbr(cropped)) => {
                    let n = out.start_us.len();
                    // within the room `begin` reserved
                    cropped.resize(n * crop.cells(), 0);
                    for (full, part) in
                        frames.frames.chunks_exact(acc.cells()).zip(cropped.chunks_exact_mut(crop.cells()))
                    {
                        crop.apply(full, part);
                    }
                    frames.frames.clear();
                    if frames.frames.capacity() > KEEP_BUFFERS_UP_TO {
                        *frames = Frames::default();
                    }
                }
                (_, features) => *features = StepFeatures::Tbr(std::mem::take(&mut frames.frames)),
            }
        }
        out
    }
}

/// A packet for the accumulator: events validated already (a denoiser's kept events), or raw
/// columns that the accumulator validates as it reads them.
#[derive(Clone, Copy)]
enum Packet<'a> {
    Validated(Events<'a>),
    Raw(Columns<'a>),
}

fn append_roi(out: &mut Steps, steps: &[RoiStep]) {
    if let StepFeatures::Roi(features) = &mut out.features {
        for s in steps {
            out.start_us.push(s.start_us);
            features.extend_from_slice(&s.features);
        }
    }
}

/// Raw packets in, completed steps of features out: the denoiser, the accumulator and the crop
/// of a classifier's pipeline as one streaming object (see the module docs for its rules).
#[derive(Debug)]
pub struct PipelineStream {
    denoiser: Option<Denoiser>,
    features: Accumulator,
    width: u16,
    height: u16,
    step_us: i64,
    max_bytes: u64,
    /// Start of the first step: the first raw event.
    t0: Option<i64>,
    /// The last raw event or a later `advance` (what `finish` ends at).
    last: Option<i64>,
    /// The accumulator's clock: `last`, or the end `finish` advanced to; no packet is before it.
    reached: Option<i64>,
    events_in: u64,
    events_kept: u64,
    /// The chain's kept events of the call being made (a buffer kept between calls).
    kept: OwnedEvents,
}

impl PipelineStream {
    /// A stream for a `width` x `height` sensor (pixels); `denoiser` (for the same sensor) runs
    /// first when given. One call returns at most [`limits::DEFAULT_MAX_BYTES`] (see
    /// [`PipelineStream::with_max_bytes`]). Errors on a bad size or setting.
    pub fn new(width: u16, height: u16, denoiser: Option<Denoiser>, features: FeatureConfig) -> Result<Self> {
        limits::check_sensor(u64::from(width), u64::from(height), "")?;
        if let Some(d) = &denoiser
            && d.sensor() != (width, height)
        {
            let (w, h) = d.sensor();
            return Err(Error::InvalidConfig {
                name: "sensor size",
                reason: format!(
                    "the filters are for a {w} x {h} sensor, the pipeline for {width} x {height}"
                ),
            });
        }
        let aligned = |t0: Option<i64>| match t0 {
            None => Ok(()),
            Some(t) => Err(Error::InvalidConfig {
                name: "t0_us",
                reason: format!("a pipeline aligns its steps to its first raw event; got t0_us = {t}"),
            }),
        };
        let (features, step_us) = match features {
            FeatureConfig::Roi(config) => {
                aligned(config.t0_us)?;
                let step = config.step_us;
                (Accumulator::Roi(RoiAccumulator::new(width, height, config)?), step)
            }
            FeatureConfig::Tbr { config, crop } => {
                aligned(config.t0_us)?;
                let acc = TbrAccumulator::new(width, height, config.clone())?;
                let crop = crop.map(|c| Crop::new((width, height), c)).transpose()?;
                let step = config.dt_bin_us * i64::from(config.bits);
                (Accumulator::Tbr { acc, crop, frames: Frames::default() }, step)
            }
        };
        Ok(Self {
            denoiser,
            features,
            width,
            height,
            step_us,
            max_bytes: limits::DEFAULT_MAX_BYTES,
            t0: None,
            last: None,
            reached: None,
            events_in: 0,
            events_kept: 0,
            kept: OwnedEvents::default(),
        })
    }

    /// Bound the bytes one call may return (steps and their start times; the frames before
    /// their crop too): a call that would return more (a long gap) fails with [`Error::Limit`]
    /// before allocating, and changes nothing.
    pub fn with_max_bytes(mut self, max_bytes: u64) -> Self {
        self.max_bytes = max_bytes;
        self.features = match self.features {
            Accumulator::Roi(a) => Accumulator::Roi(a.with_max_bytes(max_bytes)),
            Accumulator::Tbr { acc, crop, frames } => {
                Accumulator::Tbr { acc: acc.with_max_bytes(max_bytes), crop, frames }
            }
        };
        self
    }

    /// Let the calls of the denoiser (the chain) and of the accumulator split across threads
    /// from `n` events per piece (at least 1). For tests; results never depend on it.
    pub fn set_min_events_per_thread(&mut self, n: usize) {
        if let Some(Denoiser::Chain(c)) = &mut self.denoiser {
            c.set_min_events_per_thread(n);
        }
        match &mut self.features {
            Accumulator::Roi(a) => a.set_min_events_per_thread(n),
            Accumulator::Tbr { acc, .. } => acc.set_min_events_per_thread(n),
        }
    }

    /// Start of the first step (us): the first raw event, once a packet came.
    pub fn t0_us(&self) -> Option<i64> {
        self.t0
    }

    /// Raw events pushed so far.
    pub fn events_in(&self) -> u64 {
        self.events_in
    }

    /// Events the denoiser kept so far (all of them without one).
    pub fn events_kept(&self) -> u64 {
        self.events_kept
    }

    /// Length of a step (us).
    pub fn step_us(&self) -> i64 {
        self.step_us
    }

    /// Add the next raw packet (columns not yet validated, in time order, not before the
    /// clock); returns the steps it completed: every step ending at or before its last event.
    /// `threads`: 0 = all cores (the results do not depend on it). Errors name the first bad
    /// event, or the limit a long gap passes; on an error nothing changed.
    pub fn push(&mut self, cols: Columns<'_>, threads: usize) -> Result<Steps> {
        cols.check_call((self.width, self.height), self.reached, "pipeline")?;
        let (Some(&first), Some(&last)) = (cols.t.first(), cols.t.last()) else {
            return Ok(self.features.empty());
        };
        // every step the packet completes, bounded and reserved before anything changes
        let t0 = self.t0.unwrap_or(first);
        let due = Windows { t0: Some(t0), ..self.features.windows() }.completed(first, last);
        let mut out = self.features.begin(due, self.max_bytes)?;
        let n = cols.len();
        let (w, h) = (self.width, self.height);
        let kept = match &mut self.denoiser {
            None => None,
            Some(Denoiser::Chain(chain)) => {
                if self.kept.len() < n {
                    self.kept.try_resize(n, || "filtered events".into())?;
                }
                let k = &mut self.kept;
                let into = ColumnsOut { x: &mut k.x, y: &mut k.y, t: &mut k.t, p: &mut k.p };
                Some(chain.push_into(cols, threads, into)?)
            }
            Some(Denoiser::Baseline(b)) => {
                self.kept = b.push(cols)?;
                Some(self.kept.len())
            }
        };
        match kept {
            Some(k) => {
                let k_cols =
                    Columns::new(&self.kept.x[..k], &self.kept.y[..k], &self.kept.t[..k], &self.kept.p[..k]);
                let events = Events::trusted(k_cols, w, h);
                if self.t0.is_none() {
                    // the first step starts at the first raw event, kept or not
                    self.features.advance(t0, &mut out)?;
                }
                self.features.push(Packet::Validated(events), threads, &mut out)?;
                self.events_kept += k as u64;
            }
            None => {
                // the accumulator validates; its first event is the first raw event
                self.features.push(Packet::Raw(cols), threads, &mut out)?;
                self.events_kept += n as u64;
            }
        }
        self.features.advance(last, &mut out)?;
        if n > KEEP_BUFFERS_UP_TO {
            self.kept = OwnedEvents::default();
        }
        self.events_in += n as u64;
        self.t0 = Some(t0);
        self.last = Some(last);
        self.reached = Some(self.reached.map_or(last, |r| r.max(last)));
        Ok(self.features.end(out))
    }

    /// Mark that the stream reached `t_us` with no events (a quiet sensor); returns the steps
    /// ending at or before it, empty ones included. Later packets must not be before `t_us`.
    /// Before the first packet it does nothing. Fails with [`Error::Limit`] (changing nothing)
    /// when the steps would pass `max_bytes`.
    pub fn advance(&mut self, t_us: i64) -> Result<Steps> {
        let steps = self.advance_to(t_us)?;
        self.last = self.last.map(|l| l.max(t_us)).or(self.t0.map(|_| t_us));
        Ok(steps)
    }

    /// End of the recording: returns the steps up to the one holding the clock (the last
    /// event, or a later `advance`). Pushing on continues the stream after that step.
    pub fn finish(&mut self) -> Result<Steps> {
        let (Some(t0), Some(last)) = (self.t0, self.last) else {
            return Ok(self.features.empty());
        };
        let step = i128::from(self.step_us);
        let end = i128::from(t0) + ((i128::from(last) - i128::from(t0)).div_euclid(step) + 1) * step;
        let end = i64::try_from(end).map_err(|_| Error::Limit {
            what: "the end of the last step".into(),
            size: u64::MAX,
            limit: i64::MAX as u64,
            unit: "us",
            hint: "the timestamps are too close to 2^63 us".into(),
        })?;
        self.advance_to(end)
    }

    /// The accumulator's clock to `t_us` (after the first packet): its steps, bounded first.
    fn advance_to(&mut self, t_us: i64) -> Result<Steps> {
        if self.t0.is_none() {
            return Ok(self.features.empty());
        }
        let (reached, from) = self.features.windows().reached(t_us);
        let mut out = self.features.begin(reached - from, self.max_bytes)?;
        self.features.advance(t_us, &mut out)?;
        self.reached = Some(self.reached.map_or(t_us, |r| r.max(t_us)));
        Ok(self.features.end(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::FilterConfig;
    use crate::filters::baselines::{BaselineConfig, StcfConfig};

    const W: u16 = 24;
    const H: u16 = 18;

    /// A seeded stream of `n` events over about `span_us` us: noise, a hot pixel, bursts of
    /// equal times and a few long gaps.
    /// A seeded xorshift generator.
    fn rng(seed: u64) -> impl FnMut() -> u64 {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        }
    }

    fn stream(n: usize, seed: u64, span_us: i64) -> OwnedEvents {
        let mut next = rng(seed);
        let mut ev = OwnedEvents::default();
        let mut t = 1_000_000 + (next() % 50_000) as i64;
        let mean = (span_us / n.max(1) as i64).max(1);
        for _ in 0..n {
            let r = next();
            t += match r % 100 {
                0 => 5 * 30_000 + (r >> 8) as i64 % 30_000,
                1..=20 => 0,
                _ => (r >> 8) as i64 % (2 * mean),
            };
            let (x, y) = if r.is_multiple_of(7) {
                (3, 4)
            } else {
                ((next() % W as u64) as u16, (next() % H as u64) as u16)
            };
            ev.push(x, y, t, r.is_multiple_of(2));
        }
        ev
    }

    fn cols(ev: &OwnedEvents, a: usize, b: usize) -> Columns<'_> {
        Columns::new(&ev.x[a..b], &ev.y[a..b], &ev.t[a..b], &ev.p[a..b])
    }

    fn chain() -> Denoiser {
        let config = FilterConfig { subsample: 2, ..FilterConfig::DEFAULT };
        Denoiser::Chain(FilterChain::new(W.into(), H.into(), config).unwrap().without_stats())
    }

    fn baseline() -> Denoiser {
        let config = BaselineConfig::Stcf(StcfConfig { k: 1, dt_us: 5_000 });
        Denoiser::Baseline(Baseline::new(W.into(), H.into(), config).unwrap())
    }

    fn roi() -> FeatureConfig {
        FeatureConfig::Roi(RoiConfig { step_us: 30_000, t0_us: None, edge: 2, min_events: 5 })
    }

    fn tbr(crop: Option<(u16, u16)>) -> FeatureConfig {
        FeatureConfig::Tbr { config: TbrConfig { dt_bin_us: 3750, bits: 8, t0_us: None }, crop }
    }

    fn setups() -> Vec<(Option<Denoiser>, FeatureConfig)> {
        let mut out = Vec::new();
        for features in [roi(), tbr(None), tbr(Some((20, 21))), tbr(Some((7, 3)))] {
            for d in [None, Some(chain()), Some(baseline())] {
                out.push((d, features.clone()));
            }
        }
        out
    }

    /// Steps joined.
    fn join(parts: Vec<Steps>) -> Steps {
        let mut all = parts[0].clone();
        for p in &parts[1..] {
            all.start_us.extend(&p.start_us);
            match (&mut all.features, &p.features) {
                (StepFeatures::Roi(a), StepFeatures::Roi(b)) => a.extend(b),
                (StepFeatures::Tbr(a), StepFeatures::Tbr(b)) => a.extend(b),
                _ => panic!("kinds differ"),
            }
        }
        all
    }

    /// The old composition of Python's `PipelineStream`, step by step: the denoiser's kept
    /// events, an accumulator started at the first raw event, `advance` to the last raw event,
    /// then the frames cropped (by a plain loop over the crop's definition).
    fn composition(d: Option<Denoiser>, features: &FeatureConfig, ev: &OwnedEvents, cuts: &[usize]) -> Steps {
        let mut d = d;
        let step = match features {
            FeatureConfig::Roi(c) => c.step_us,
            FeatureConfig::Tbr { config, .. } => config.dt_bin_us * i64::from(config.bits),
        };
        let first = ev.t[0];
        let (mut times, mut flat_roi, mut flat_tbr) = (Vec::new(), Vec::new(), Vec::new());
        let mut roi_acc = None;
        let mut tbr_acc = None;
        match features {
            FeatureConfig::Roi(c) => {
                let mut a = RoiAccumulator::new(W, H, RoiConfig { t0_us: Some(first), ..c.clone() }).unwrap();
                a.advance(first).unwrap();
                roi_acc = Some(a);
            }
            FeatureConfig::Tbr { config, .. } => {
                let mut a =
                    TbrAccumulator::new(W, H, TbrConfig { t0_us: Some(first), ..config.clone() }).unwrap();
                a.advance(first).unwrap();
                tbr_acc = Some(a);
            }
        }
        let mut take_roi = |steps: Vec<RoiStep>, times: &mut Vec<i64>| {
            for s in steps {
                times.push(s.start_us);
                flat_roi.extend(s.features);
            }
        };
        let mut bounds = vec![0];
        bounds.extend_from_slice(cuts);
        bounds.push(ev.len());
        let mut last = first;
        for w in bounds.windows(2) {
            if w[0] == w[1] {
                continue;
            }
            let c = cols(ev, w[0], w[1]);
            let kept = match &mut d {
                None => OwnedEvents { x: c.x.to_vec(), y: c.y.to_vec(), t: c.t.to_vec(), p: c.p.to_vec() },
                Some(Denoiser::Chain(ch)) => ch.push(c, 1).unwrap(),
                Some(Denoiser::Baseline(b)) => b.push(c).unwrap(),
            };
            let k = Events::new(&kept.x, &kept.y, &kept.t, &kept.p, W.into(), H.into()).unwrap();
            last = c.t[c.len() - 1];
            if let Some(a) = &mut roi_acc {
                let s = a.push(k).unwrap();
                take_roi(s, &mut times);
                let s = a.advance(last).unwrap();
                take_roi(s, &mut times);
            }
            if let Some(a) = &mut tbr_acc {
                for f in [a.push(k).unwrap(), a.advance(last).unwrap()] {
                    times.extend(f.start_us);
                    flat_tbr.extend(f.frames);
                }
            }
        }
        let end = first + ((last - first) / step + 1) * step;
        if let Some(a) = &mut roi_acc {
            let s = a.advance(end).unwrap();
            take_roi(s, &mut times);
            return Steps { start_us: times, features: StepFeatures::Roi(flat_roi) };
        }
        let f = tbr_acc.as_mut().unwrap().advance(end).unwrap();
        times.extend(f.start_us);
        flat_tbr.extend(f.frames);
        let frames = match features {
            FeatureConfig::Tbr { crop: Some(c), .. } => crop_reference(&flat_tbr, *c),
            _ => flat_tbr,
        };
        Steps { start_us: times, features: StepFeatures::Tbr(frames) }
    }

    /// `dmt22.features.crop_frames` pixel by pixel: target pixel (tx, ty) reads source pixel
    /// (tx - dx + sx, ty - dy + sy) when that lies in the copied range, else 0.
    fn crop_reference(frames: &[u8], (tw, th): (u16, u16)) -> Vec<u8> {
        let (w, h, tw, th) = (W as i64, H as i64, tw as i64, th as i64);
        let (sx, dx) = if tw <= w { ((w - tw) / 2, 0) } else { (0, (tw - w) / 2) };
        let (sy, dy) = if th <= h { ((h - th) / 2, 0) } else { (0, (th - h) / 2) };
        let (cw, ch) = (w.min(tw), h.min(th));
        let mut out = Vec::new();
        for f in frames.chunks_exact((w * h) as usize) {
            for ty in 0..th {
                for tx in 0..tw {
                    let inside = (dx..dx + cw).contains(&tx) && (dy..dy + ch).contains(&ty);
                    out.push(if inside { f[((ty - dy + sy) * w + tx - dx + sx) as usize] } else { 0 });
                }
            }
        }
        out
    }

    fn run(stream: &mut PipelineStream, ev: &OwnedEvents, cuts: &[usize], threads: usize) -> Steps {
        let mut parts = Vec::new();
        let mut from = 0;
        for &c in cuts.iter().chain(std::iter::once(&ev.len())) {
            parts.push(stream.push(cols(ev, from, c), threads).unwrap());
            from = c;
        }
        parts.push(stream.finish().unwrap());
        join(parts)
    }

    /// `k` sorted cut points in `0..=n` (repeats make empty packets).
    fn random_cuts(n: usize, seed: u64, k: usize) -> Vec<usize> {
        let mut next = rng(seed ^ 0x55);
        let mut cuts: Vec<usize> = (0..k).map(|_| (next() % (n as u64 + 1)) as usize).collect();
        cuts.sort_unstable();
        cuts
    }

    #[test]
    fn any_split_equals_one_push_of_the_whole_and_the_old_composition() {
        for seed in 0..4 {
            let ev = stream(3_000, seed, 900_000);
            for (d, features) in setups() {
                let whole = run(
                    &mut PipelineStream::new(
                        W,
                        H,
                        d.as_ref().map(|d| d.try_clone().unwrap()),
                        features.clone(),
                    )
                    .unwrap(),
                    &ev,
                    &[],
                    1,
                );
                assert!(!whole.is_empty());
                assert_eq!(
                    whole,
                    composition(d.as_ref().map(|d| d.try_clone().unwrap()), &features, &ev, &[]),
                    "{features:?}"
                );
                for k in [1, 5, 40] {
                    let cuts = random_cuts(ev.len(), seed * 10 + k as u64, k);
                    let mut s = PipelineStream::new(
                        W,
                        H,
                        d.as_ref().map(|d| d.try_clone().unwrap()),
                        features.clone(),
                    )
                    .unwrap();
                    assert_eq!(run(&mut s, &ev, &cuts, 1), whole, "{features:?} cuts {cuts:?}");
                    assert_eq!(s.events_in(), ev.len() as u64);
                    assert_eq!(s.t0_us(), Some(ev.t[0]));
                    // on several threads, each call split from one event per piece
                    let mut s = PipelineStream::new(
                        W,
                        H,
                        d.as_ref().map(|d| d.try_clone().unwrap()),
                        features.clone(),
                    )
                    .unwrap();
                    s.set_min_events_per_thread(1);
                    assert_eq!(run(&mut s, &ev, &cuts, 3), whole, "{features:?} threaded");
                }
            }
        }
    }

    #[test]
    fn kept_counts_follow_the_denoiser() {
        let ev = stream(2_000, 7, 500_000);
        let mut s = PipelineStream::new(W, H, Some(chain()), roi()).unwrap();
        run(&mut s, &ev, &[700], 1);
        let mut c =
            FilterChain::new(W.into(), H.into(), FilterConfig { subsample: 2, ..FilterConfig::DEFAULT })
                .unwrap();
        let kept = c.push(cols(&ev, 0, ev.len()), 1).unwrap();
        assert_eq!((s.events_in(), s.events_kept()), (2_000, kept.len() as u64));
        assert!(kept.len() < 2_000);
        let mut s = PipelineStream::new(W, H, None, roi()).unwrap();
        run(&mut s, &ev, &[], 1);
        assert_eq!(s.events_kept(), 2_000);
    }

    #[test]
    fn a_crop_equals_the_crop_of_full_frames() {
        let ev = stream(2_000, 3, 600_000);
        let full = run(&mut PipelineStream::new(W, H, None, tbr(None)).unwrap(), &ev, &[500], 1);
        let StepFeatures::Tbr(frames) = &full.features else { panic!() };
        // smaller on both axes, larger on both, larger on one, the same size, odd differences
        for crop in [(20, 14), (31, 27), (9, 25), (W, H), (1, 1), (25, 17)] {
            let got = run(&mut PipelineStream::new(W, H, None, tbr(Some(crop))).unwrap(), &ev, &[500], 1);
            assert_eq!(got.start_us, full.start_us);
            assert_eq!(got.features, StepFeatures::Tbr(crop_reference(frames, crop)), "{crop:?}");
        }
        let e = PipelineStream::new(W, H, None, tbr(Some((0, 5)))).unwrap_err();
        assert!(matches!(e, Error::InvalidConfig { name: "tbr_crop", .. }), "{e}");
    }

    #[test]
    fn empty_packets_return_nothing_and_change_nothing() {
        let ev = stream(500, 1, 200_000);
        for (d, features) in setups() {
            let mut s =
                PipelineStream::new(W, H, d.as_ref().map(|d| d.try_clone().unwrap()), features.clone())
                    .unwrap();
            let none = OwnedEvents::default();
            assert!(s.push(cols(&none, 0, 0), 1).unwrap().is_empty());
            assert!(s.advance(5_000_000).unwrap().is_empty());
            assert!(s.finish().unwrap().is_empty());
            assert_eq!((s.t0_us(), s.events_in()), (None, 0));
            let mut parts = Vec::new();
            for (a, b) in [(0, 100), (100, 100), (100, 500)] {
                parts.push(s.push(cols(&ev, a, b), 1).unwrap());
                assert!(s.push(cols(&none, 0, 0), 1).unwrap().is_empty());
            }
            parts.push(s.finish().unwrap());
            let whole = run(&mut PipelineStream::new(W, H, d, features).unwrap(), &ev, &[], 1);
            assert_eq!(join(parts), whole);
        }
    }

    #[test]
    fn advance_and_finish_follow_the_clock() {
        let ev = stream(300, 2, 100_000);
        let t0 = ev.t[0];
        let last = ev.t[ev.len() - 1];
        let mut s = PipelineStream::new(W, H, Some(chain()), roi()).unwrap();
        let a = s.push(cols(&ev, 0, ev.len()), 1).unwrap();
        assert_eq!(a.len() as i64, (last - t0) / 30_000);
        // a quiet sensor: steps keep coming, then finish holds the advanced clock's step
        let b = s.advance(last + 95_000).unwrap();
        assert_eq!(b.len() as i64, (last + 95_000 - t0) / 30_000 - a.len() as i64);
        let c = s.finish().unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!(c.start_us[0], t0 + (last + 95_000 - t0) / 30_000 * 30_000);
        assert!(s.finish().unwrap().is_empty());
        // packets before the clock are refused, changing nothing
        let late = OwnedEvents { x: vec![1], y: vec![1], t: vec![last + 1], p: vec![true] };
        let e = s.push(cols(&late, 0, 1), 1).unwrap_err();
        assert!(matches!(e, Error::UnsortedAcrossCalls { .. }), "{e}");
        assert_eq!(s.events_in(), 300);
    }

    #[test]
    fn a_long_gap_is_a_limit_error_and_changes_nothing() {
        for (d, features) in setups() {
            let mut s =
                PipelineStream::new(W, H, d.as_ref().map(|d| d.try_clone().unwrap()), features.clone())
                    .unwrap()
                    .with_max_bytes(1 << 20);
            let ev = stream(400, 4, 150_000);
            s.push(cols(&ev, 0, 200), 1).unwrap();
            let gap = OwnedEvents {
                x: vec![1, 2],
                y: vec![1, 2],
                t: vec![ev.t[200], ev.t[200] + 3_600_000_000],
                p: vec![true, false],
            };
            let e = s.push(cols(&gap, 0, 2), 1).unwrap_err();
            assert!(matches!(e, Error::Limit { .. }), "{features:?}: {e}");
            assert!(matches!(s.advance(i64::MAX), Err(Error::Limit { .. })));
            assert!(matches!(s.advance(ev.t[200] + 3_600_000_000), Err(Error::Limit { .. })));
            // unchanged: the rest of the stream gives what it gives after the first part alone
            let mut fresh = PipelineStream::new(W, H, d, features).unwrap().with_max_bytes(1 << 20);
            fresh.push(cols(&ev, 0, 200), 1).unwrap();
            let rest = |s: &mut PipelineStream| {
                join(vec![s.push(cols(&ev, 200, 400), 1).unwrap(), s.finish().unwrap()])
            };
            assert_eq!(rest(&mut s), rest(&mut fresh));
            assert_eq!(s.events_in(), 400);
        }
        // times near the end of i64: refused, not looped on or wrapped
        let t = [i64::MAX - 5];
        let near = Columns::new(&[0], &[0], &t, &[true]);
        for features in [roi(), tbr(Some((5, 5)))] {
            let mut s = PipelineStream::new(W, H, None, features).unwrap().with_max_bytes(u64::MAX);
            assert!(matches!(s.push(near, 1), Err(Error::Limit { .. })));
            assert_eq!(s.t0_us(), None);
        }
    }

    #[test]
    fn bad_events_are_refused_once_and_change_nothing() {
        let ev = stream(300, 5, 100_000);
        for (d, features) in setups() {
            let mut s =
                PipelineStream::new(W, H, d.as_ref().map(|d| d.try_clone().unwrap()), features.clone())
                    .unwrap();
            let mut bad = ev.clone();
            bad.x[150] = W;
            let e = s.push(cols(&bad, 0, 300), 1).unwrap_err();
            assert!(matches!(e, Error::OutOfBounds { index: 150, .. }), "{e}");
            assert_eq!((s.t0_us(), s.events_in()), (None, 0));
            let mut unsorted = ev.clone();
            unsorted.t[100] = 0;
            assert!(matches!(s.push(cols(&unsorted, 0, 300), 1), Err(Error::Unsorted { index: 100, .. })));
            let other = Columns { sensor: Some((W + 1, H)), ..cols(&ev, 0, 300) };
            assert!(matches!(s.push(other, 1), Err(Error::InvalidConfig { name: "sensor size", .. })));
            let whole = run(&mut PipelineStream::new(W, H, d, features).unwrap(), &ev, &[], 1);
            assert_eq!(run(&mut s, &ev, &[], 1), whole);
        }
    }
}
