//! The spatio-temporal correlation filter (STCF) and jAER's BackgroundActivityFilter (BAF, STCF
//! with k = 1), per pixel.
//!
//! An event at `(x, y, t)` is kept when at least `k` of the 8 pixels around it (3 x 3, itself
//! excluded; pixels off the sensor ignored) had their last event at or after `t - dt_us`.
//! Every event then writes `t` into its own pixel, kept or not, so decisions never feed back
//! into the state and any split into packets gives the same result. Polarity is ignored.

use crate::error::{Error, Result};
use crate::events::Events;

/// STCF parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StcfConfig {
    /// Supporting neighbours needed, 1..=8 (STCF default 2; BAF is 1).
    pub k: u32,
    /// Support window in microseconds, >= 0 (STCF default 10 000; BAF 30 000).
    pub dt_us: i64,
}

impl StcfConfig {
    /// The STCF defaults (k = 2, 10 ms).
    pub const DEFAULT: StcfConfig = StcfConfig { k: 2, dt_us: 10_000 };
    /// jAER's BackgroundActivityFilter defaults: STCF with k = 1 over 30 ms.
    pub const BAF: StcfConfig = StcfConfig { k: 1, dt_us: 30_000 };
}

impl Default for StcfConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A pixel that never fired. Support needs `last >= t - dt_us` with the bound kept above this,
/// so a never-seen pixel gives no support (an event at exactly `i64::MIN` us counts as unseen).
const NEVER: i64 = i64::MIN;

/// STCF state: the last timestamp of every pixel, on a grid with a one-pixel border of
/// never-seen pixels so the 3 x 3 look-up needs no bounds tests.
#[derive(Clone, Debug)]
pub struct Stcf {
    config: StcfConfig,
    stride: usize,
    last: Vec<i64>,
}

impl Stcf {
    /// A copy with its state; the grid is allocated fallibly (an allocator that refuses is
    /// [`crate::Error::OutOfMemory`]).
    pub fn try_clone(&self) -> Result<Self> {
        let last = crate::limits::try_copied(&self.last, || "STCF grid".into())?;
        Ok(Self { config: self.config, stride: self.stride, last })
    }

    /// State for a `width` x `height` sensor. Errors on `k` outside 1..=8 or `dt_us < 0`.
    pub fn new(width: u16, height: u16, config: StcfConfig) -> Result<Self> {
        if !(1..=8).contains(&config.k) {
            return Err(Error::InvalidConfig {
                name: "k",
                reason: format!("must be 1..=8 (neighbours of a pixel), got {}", config.k),
            });
        }
        if config.dt_us < 0 {
            return Err(Error::InvalidConfig {
                name: "dt_us",
                reason: format!("must be >= 0 microseconds, got {}", config.dt_us),
            });
        }
        let stride = usize::from(width) + 2;
        Ok(Self { config, stride, last: vec![NEVER; stride * (usize::from(height) + 2)] })
    }

    /// Forget every pixel's last event.
    pub fn reset(&mut self) {
        self.last.fill(NEVER);
    }

    /// Decide `events` (already validated for this sensor) into `keep`, updating the state.
    pub(crate) fn run(&mut self, events: Events<'_>, keep: &mut [bool]) {
        let (s, k, dt) = (self.stride, self.config.k, self.config.dt_us);
        let last = &mut self.last[..];
        let cols = events.x().iter().zip(events.y()).zip(events.t());
        for (((&x, &y), &t), keep) in cols.zip(keep.iter_mut()) {
            // top-left of the 3 x 3 block on the bordered grid; one bounds check per row
            let c = usize::from(y) * s + usize::from(x);
            let bound = t.saturating_sub(dt).max(NEVER + 1);
            let row = |r: usize| -> [i64; 3] {
                let start = c + r * s;
                last.get(start..start + 3).and_then(|w| w.try_into().ok()).unwrap_or([NEVER; 3])
            };
            let (a, b, d) = (row(0), row(1), row(2));
            let support = u32::from(a[0] >= bound)
                + u32::from(a[1] >= bound)
                + u32::from(a[2] >= bound)
                + u32::from(b[0] >= bound)
                + u32::from(b[2] >= bound)
                + u32::from(d[0] >= bound)
                + u32::from(d[1] >= bound)
                + u32::from(d[2] >= bound);
            *keep = support >= k;
            if let Some(own) = last.get_mut(c + s + 1) {
                *own = t;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask(config: StcfConfig, x: &[u16], y: &[u16], t: &[i64]) -> Vec<bool> {
        let p = vec![true; x.len()];
        let ev = Events::new(x, y, t, &p, 5, 4).unwrap();
        let mut f = Stcf::new(5, 4, config).unwrap();
        let mut keep = vec![false; x.len()];
        f.run(ev, &mut keep);
        keep
    }

    #[test]
    fn window_is_inclusive_and_self_excluded() {
        let c = StcfConfig { k: 1, dt_us: 10 };
        // (2,2) at 0 supports (3,3) at 10 (t - dt = 0 <= 0), not at 11; a pixel never supports itself
        assert_eq!(mask(c, &[2, 3], &[2, 3], &[0, 10]), vec![false, true]);
        assert_eq!(mask(c, &[2, 3], &[2, 3], &[0, 11]), vec![false, false]);
        assert_eq!(mask(c, &[2, 2], &[2, 2], &[0, 1]), vec![false, false]);
        // two pixels apart is outside the 3 x 3 neighbourhood
        assert_eq!(mask(c, &[0, 2], &[0, 0], &[0, 1]), vec![false, false]);
    }

    #[test]
    fn k_counts_distinct_neighbours_and_corners_work() {
        let c = StcfConfig { k: 2, dt_us: 100 };
        assert_eq!(mask(c, &[1, 1, 0], &[0, 1, 0], &[0, 1, 2]), vec![false, false, true]);
        assert_eq!(mask(c, &[1, 1, 0], &[0, 0, 0], &[0, 1, 2]), vec![false, false, false]);
        let far = StcfConfig { k: 1, dt_us: 100 };
        assert_eq!(mask(far, &[4, 3], &[3, 2], &[0, 1]), vec![false, true]);
    }

    #[test]
    fn early_timestamps_do_not_wrap() {
        let c = StcfConfig { k: 1, dt_us: i64::MAX };
        assert_eq!(mask(c, &[1, 2], &[1, 1], &[i64::MIN + 5, i64::MIN + 6]), vec![false, true]);
    }

    #[test]
    fn bad_parameters_are_named() {
        for (k, dt) in [(0, 1), (9, 1), (2, -1)] {
            let e = Stcf::new(4, 4, StcfConfig { k, dt_us: dt }).unwrap_err();
            assert!(matches!(e, Error::InvalidConfig { name: "k" | "dt_us", .. }), "{e}");
        }
    }
}
