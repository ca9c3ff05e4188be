//! jAER's 32-bit microsecond timestamps (AEDAT 2.0 files, jAER UDP): how a raw timestamp
//! follows the one before it, a wrap (every 2^32 us, ~71.6 min) told apart from a step back,
//! and the [`Clock`] that unwraps them. What a step back means (a bad file, a restarted
//! sender) is the caller's; [`check_times`] is what a writer of such times refuses.

use crate::error::{Error, Result};

/// 32-bit timestamps unwrapped to i64 us: the last raw one, and what is added to it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Clock {
    /// The last raw timestamp taken, None before the first.
    pub prev: Option<u32>,
    /// Added to raw timestamps: 2^32 us per wrap (and what a caller sets on a step back).
    pub high: i64,
}

impl Clock {
    /// Take `ts` as the next raw timestamp: a wrap adds 2^32 us to `high`; a step back leaves
    /// `high` to the caller. Returns the step; `ts` becomes `prev` either way.
    #[inline]
    pub fn take(&mut self, ts: u32) -> Step {
        let s = step(self.prev, ts);
        if s == Step::Wrap {
            self.high += 1 << 32;
        }
        self.prev = Some(ts);
        s
    }

    /// `ts` unwrapped (after [`Clock::take`]).
    #[inline]
    pub fn t(&self, ts: u32) -> i64 {
        self.high + i64::from(ts)
    }
}

/// How a raw timestamp follows the previous one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Step {
    /// The first timestamp, or one not below the previous.
    Forward,
    /// Below the previous by more than 2^31 us: the counter wrapped.
    Wrap,
    /// Below the previous (this one) by at most 2^31 us.
    Back(u32),
}

/// How `ts` follows `prev` (`None` for the first timestamp).
#[inline]
pub(crate) fn step(prev: Option<u32>, ts: u32) -> Step {
    match prev {
        Some(prev) if ts < prev && prev - ts > 1 << 31 => Step::Wrap,
        Some(prev) if ts < prev => Step::Back(prev),
        _ => Step::Forward,
    }
}

/// Check that times sent as 32-bit us counts (`what`: "AEDAT 2.0", jAER's UDP stream) read
/// back as they are (non-decreasing, as checked before): none negative, and every gap, also
/// from `last_t` (the previous call's last), one the unwrapping ([`step`]) gives back: a gap
/// that does not wrap the counter, or one under 2^31 us (a wrap is a step back of more than
/// 2^31 us). `instead` is the way out the error names (another format). A time past 2^32 us
/// is kept modulo 2^32 as jAER does: the gaps, not the first time, read back.
pub(crate) fn check_times(t: &[i64], last_t: Option<i64>, what: &str, instead: &str) -> Result<()> {
    let bad =
        |index: usize, value: i64, reason: String| Error::NotWritable { column: "t", index, value, reason };
    if let Some((i, &v)) = t.iter().enumerate().find(|&(_, &v)| v < 0) {
        return Err(bad(i, v, format!("{what} stores times of 0 us or more (32-bit counts); {instead}")));
    }
    let mut previous = last_t;
    for (i, &v) in t.iter().enumerate() {
        if let Some(p) = previous {
            let gap = v - p;
            let raw = p & 0xFFFF_FFFF;
            if raw + gap >= 1 << 32 && gap >= 1 << 31 {
                return Err(bad(
                    i,
                    v,
                    format!(
                        "a pause of {gap} us after {p} us, which {what}'s 32-bit times would read back as another time (they keep pauses under 2^31 us, 35.8 min); {instead}, or cut the recording at the pause"
                    ),
                ));
            }
        }
        previous = Some(v);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_are_drops_of_more_than_half_the_range() {
        assert_eq!(step(None, 0), Step::Forward);
        assert_eq!(step(Some(5), 5), Step::Forward);
        assert_eq!(step(Some(u32::MAX), 0), Step::Wrap);
        assert_eq!(step(Some((1 << 31) + 1), 0), Step::Wrap);
        assert_eq!(step(Some(1 << 31), 0), Step::Back(1 << 31));
        assert_eq!(step(Some(10), 9), Step::Back(10));
        let mut c = Clock::default();
        assert_eq!([c.take(7), c.take(u32::MAX), c.take(3)], [Step::Forward, Step::Forward, Step::Wrap]);
        assert_eq!((c.t(3), c.prev), ((1 << 32) + 3, Some(3)));
        assert_eq!(c.take(2), Step::Back(3));
    }
}
