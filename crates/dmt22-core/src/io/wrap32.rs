//! jAER's 32-bit microsecond timestamps (AEDAT 2.0 files, jAER UDP): how a raw timestamp
//! follows the one before it, a wrap (every 2^32 us, ~71.6 min) told apart from a step back.
//! What a step back means (a bad file, a restarted sender) is the caller's.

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
    }
}
