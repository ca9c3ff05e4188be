//! The classifiers' inputs (docs/design.md, Features): TBR frames and hand-ROI features, as streaming
//! accumulators over event slices. Batch results are the accumulator fed everything at once,
//! so any chunking gives the same result.

mod blocks;
pub mod grey;
pub mod roi;
pub mod tbr;

pub use grey::{grey_histogram, normalise_frames};
pub use roi::{RoiAccumulator, RoiConfig, RoiStep};
pub use tbr::{TbrAccumulator, TbrConfig};

use crate::error::{Error, Result};
use crate::events::Events;

/// The time bookkeeping both accumulators share: the alignment origin and the last timestamp.
#[derive(Clone, Debug)]
pub(crate) struct Clock {
    pub t0: Option<i64>,
    last_t: Option<i64>,
}

impl Clock {
    pub fn new(t0: Option<i64>) -> Self {
        Self { t0, last_t: None }
    }

    /// Admit a packet for a `sensor`: it must be for that sensor, continue the stream and not
    /// start before `t0` (set to the first event when not given). Returns `(first t, t0)`, or
    /// `None` for an empty packet. Changes nothing on an error.
    pub fn admit(&mut self, events: &Events<'_>, sensor: (u16, u16)) -> Result<Option<(i64, i64)>> {
        check_sensor(events, sensor)?;
        self.admit_times(events.t())
    }

    /// [`Clock::admit`] for the times `t` of a packet (sorted, or found not sorted later).
    pub fn admit_times(&mut self, t: &[i64]) -> Result<Option<(i64, i64)>> {
        let Some(&first) = t.first() else { return Ok(None) };
        if let Some(previous) = self.last_t
            && first < previous
        {
            return Err(Error::UnsortedAcrossCalls { value: first, previous });
        }
        let t0 = self.t0.unwrap_or(first);
        if first < t0 {
            return Err(Error::InvalidConfig {
                name: "t0_us",
                reason: format!("an event at {first} us is before the first window's start {t0} us"),
            });
        }
        self.t0 = Some(t0);
        self.last_t = t.last().copied();
        Ok(Some((first, t0)))
    }

    /// The stream has reached `t` us: no later event is before it. Sets `t0` to `t` when
    /// neither it nor an event set it; returns `t0`. A `t` before the last event changes nothing.
    pub fn advance(&mut self, t: i64) -> i64 {
        self.last_t = Some(self.last_t.map_or(t, |last| last.max(t)));
        *self.t0.get_or_insert(t)
    }
}

/// The window count both accumulators bound before a push or an advance: windows of `span` us
/// from `t0` (the stream's origin, or `first` when none is set yet); `open`: the open window
/// (if any), `pending`: after an `advance`, the first window not yet returned.
#[derive(Clone, Copy)]
pub(crate) struct Windows {
    pub t0: Option<i64>,
    pub span: i64,
    pub open: Option<i64>,
    pub pending: Option<i64>,
}

impl Windows {
    /// Windows a push of events from `first` to `last` us would complete (exact, in i128 so
    /// hostile timestamps cannot overflow; `i128::MAX` when times relative to `t0`, or the end
    /// of the last window, would overflow i64: a bin end that wrapped once made a push loop).
    pub fn completed(&self, first: i64, last: i64) -> i128 {
        let t0 = i128::from(self.t0.unwrap_or(first));
        let span = i128::from(self.span);
        if i128::from(last) - t0 > i128::from(i64::MAX) || i128::from(last) + 2 * span > i128::from(i64::MAX)
        {
            return i128::MAX;
        }
        let last_window = (i128::from(last) - t0).div_euclid(span);
        let from =
            self.open.or(self.pending).map_or_else(|| (i128::from(first) - t0).div_euclid(span), i128::from);
        last_window - from
    }

    /// For `advance(t_us)`: the window `t_us` is in and the first one not yet returned (in
    /// i128: `t_us - t0` may not fit i64 for a hostile `t_us`).
    pub fn reached(&self, t_us: i64) -> (i128, i128) {
        let t0 = i128::from(self.t0.unwrap_or(t_us));
        let reached = (i128::from(t_us) - t0).div_euclid(i128::from(self.span));
        (reached, self.open.or(self.pending).map_or(0, i128::from))
    }
}

/// Events must be for the accumulator's `sensor`.
pub(crate) fn check_sensor(events: &Events<'_>, sensor: (u16, u16)) -> Result<()> {
    if (events.width(), events.height()) != sensor {
        return Err(Error::InvalidConfig {
            name: "sensor size",
            reason: format!(
                "the events are for a {} x {} sensor, the accumulator for {} x {}",
                events.width(),
                events.height(),
                sensor.0,
                sensor.1
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the `limits` fuzz target: a window end past i64::MAX wrapped, and `push` looped
    /// (ROI) or never returned (an event within a frame of i64::MAX wrapped TBR's bin end).
    /// Both accumulators must refuse such a push with a limit error.
    #[test]
    fn times_near_the_end_of_i64_are_refused_not_looped_on() {
        let t = [i64::MAX - 5];
        let events = Events::new(&[0], &[0], &t, &[true], 2, 2).unwrap();
        let config = RoiConfig { step_us: 30_000, t0_us: None, edge: 2, min_events: 1 };
        let mut roi = RoiAccumulator::new(2, 2, config).unwrap().with_max_bytes(u64::MAX);
        assert!(matches!(roi.push(events), Err(Error::Limit { .. })));
        let mut tbr = TbrAccumulator::new(2, 2, TbrConfig::default()).unwrap().with_max_bytes(u64::MAX);
        assert!(matches!(tbr.push(events), Err(Error::Limit { .. })));
    }
}
