//! Baseline denoisers of the literature, beside the paper's chain (docs/design.md, Denoising benchmark): STCF and
//! jAER's BackgroundActivityFilter (STCF with k = 1) on a per-pixel timestamp map, and Guo &
//! Delbruck's double-window filter (DWF) on two short FIFOs of past event addresses.
//!
//! A [`Baseline`] is stateful and streaming like the chain: any split of a stream into packets
//! gives exactly the same decisions as one call on the whole stream. A call is validated whole
//! before the state is touched, so a failed call changes nothing.

pub mod dwf;
pub mod stcf;

pub use dwf::{Dwf, DwfConfig};
pub use stcf::{Stcf, StcfConfig};

use crate::error::Result;
use crate::events::{Columns, Events, OwnedEvents, check_columns, check_sensor};

/// Which baseline, with its parameters.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BaselineConfig {
    /// Spatio-temporal correlation filter (BAF is `k = 1`).
    Stcf(StcfConfig),
    /// Double-window (or, with `double_window = false`, fixed-window) filter.
    Dwf(DwfConfig),
}

#[derive(Clone, Debug)]
enum Kernel {
    Stcf(Stcf),
    Dwf(Dwf),
}

/// A baseline denoiser with its streaming state, for one sensor.
#[derive(Clone, Debug)]
pub struct Baseline {
    kernel: Kernel,
    width: u16,
    height: u16,
    last_t: Option<i64>,
}

impl Baseline {
    /// A copy with its state, allocated fallibly (the copy of a live object the pipeline
    /// takes): an allocator that refuses is [`crate::Error::OutOfMemory`], not an abort.
    pub fn try_clone(&self) -> Result<Self> {
        let kernel = match &self.kernel {
            Kernel::Stcf(s) => Kernel::Stcf(s.try_clone()?),
            Kernel::Dwf(d) => Kernel::Dwf(d.clone()),
        };
        Ok(Self { kernel, width: self.width, height: self.height, last_t: self.last_t })
    }

    /// A baseline for a `width` x `height` sensor (pixels). Errors on a bad size or parameter.
    /// Memory: STCF `8 (width + 2)(height + 2)` bytes; DWF `16 window_len` bytes.
    pub fn new(width: u32, height: u32, config: BaselineConfig) -> Result<Self> {
        let (width, height) = check_sensor(width, height)?;
        let kernel = match config {
            BaselineConfig::Stcf(c) => Kernel::Stcf(Stcf::new(width, height, c)?),
            BaselineConfig::Dwf(c) => Kernel::Dwf(Dwf::new(c)?),
        };
        Ok(Self { kernel, width, height, last_t: None })
    }

    /// Sensor width in pixels.
    pub fn width(&self) -> u16 {
        self.width
    }

    /// Sensor height in pixels.
    pub fn height(&self) -> u16 {
        self.height
    }

    /// Forget the state (start a new stream).
    pub fn reset(&mut self) {
        match &mut self.kernel {
            Kernel::Stcf(k) => k.reset(),
            Kernel::Dwf(k) => k.reset(),
        }
        self.last_t = None;
    }

    /// Check a call's columns against the sensor and the previous call; borrow them as events.
    fn check<'a>(&self, cols: Columns<'a>) -> Result<Events<'a>> {
        cols.check_call((self.width, self.height), self.last_t, "filter")?;
        check_columns(cols.x, cols.y, cols.t, self.width, self.height, None, 0)?;
        Ok(Events::trusted(cols, self.width, self.height))
    }

    /// Filter the next packet; one `keep` flag per event. O(n) (DWF: O(n window_len)).
    ///
    /// Errors, with the state unchanged: unequal column lengths, events for another sensor
    /// size, a coordinate outside the sensor, decreasing timestamps, or a start earlier than
    /// the previous packet's end.
    pub fn push_mask<'a>(&mut self, events: impl Into<Columns<'a>>) -> Result<Vec<bool>> {
        let events = self.check(events.into())?;
        let mut mask = crate::limits::try_zeroed(events.len(), || "keep mask".into())?;
        match &mut self.kernel {
            Kernel::Stcf(k) => k.run(events, &mut mask),
            Kernel::Dwf(k) => k.run(events, &mut mask),
        }
        if let Some(&last) = events.t().last() {
            self.last_t = Some(last);
        }
        Ok(mask)
    }

    /// Filter the next packet; returns the kept events. Errors as [`Baseline::push_mask`].
    pub fn push<'a>(&mut self, events: impl Into<Columns<'a>>) -> Result<OwnedEvents> {
        let cols = events.into();
        let mask = self.push_mask(cols)?;
        let kept = mask.iter().filter(|&&m| m).count();
        let mut out = OwnedEvents::default();
        out.try_reserve(kept, || "kept events".into())?;
        for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
            out.push(cols.x[i], cols.y[i], cols.t[i], cols.p[i]);
        }
        Ok(out)
    }
}

/// Filter a whole stream with a fresh baseline; one `keep` flag per event.
pub fn baseline_mask(events: Events<'_>, config: BaselineConfig) -> Result<Vec<bool>> {
    Baseline::new(events.width().into(), events.height().into(), config)?.push_mask(events)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    fn cfg() -> BaselineConfig {
        BaselineConfig::Stcf(StcfConfig { k: 1, dt_us: 100 })
    }

    #[test]
    fn failed_call_changes_nothing() {
        let mut b = Baseline::new(4, 4, cfg()).unwrap();
        b.push_mask(Columns::new(&[1], &[1], &[10], &[true])).unwrap();
        let bad = b.push_mask(Columns::new(&[0, 9], &[0, 0], &[20, 21], &[true, true]));
        assert!(matches!(bad, Err(Error::OutOfBounds { column: "x", index: 1, .. })));
        // the neighbour at (1, 1) still supports (0, 0): the failed call wrote nothing
        let m = b.push_mask(Columns::new(&[0], &[0], &[30], &[true])).unwrap();
        assert_eq!(m, vec![true]);
        let back = b.push_mask(Columns::new(&[0], &[0], &[29], &[true]));
        assert!(matches!(back, Err(Error::UnsortedAcrossCalls { value: 29, previous: 30 })));
    }

    #[test]
    fn process_gathers_the_mask() {
        let mut a = Baseline::new(8, 8, cfg()).unwrap();
        let mut b = a.clone();
        let (x, y, t, p) = ([1u16, 2, 7, 2], [1u16, 1, 7, 2], [0i64, 5, 6, 7], [true, false, true, true]);
        let mask = a.push_mask(Columns::new(&x, &y, &t, &p)).unwrap();
        assert_eq!(mask, vec![false, true, false, true]);
        let kept = b.push(Columns::new(&x, &y, &t, &p)).unwrap();
        assert_eq!(kept.x, vec![2, 2]);
        assert_eq!(kept.t, vec![5, 7]);
    }

    #[test]
    fn sensor_claim_is_checked() {
        let s = [0u16];
        let ev = Events::new(&s, &s, &[0], &[true], 5, 5).unwrap();
        let mut b = Baseline::new(4, 4, cfg()).unwrap();
        assert!(matches!(b.push_mask(ev), Err(Error::InvalidConfig { name: "sensor size", .. })));
    }
}
