//! The size limits of dmt22, in one place, and the checks every reader, model loader and
//! user-given size goes through, so that no allocation is sized by hostile input alone.
//!
//! - A sensor side is at most [`MAX_SENSOR_SIDE`] pixels ([`check_sensor`]).
//! - A result built in one call (TBR frames, ROI steps) is at most `max_bytes`, by default
//!   [`DEFAULT_MAX_BYTES`] ([`check_bytes`]); past it the caller streams or raises the limit.
//! - Reads reserve room block by block for the data that really arrives, fallibly
//!   ([`try_grow`]), never a size a file claims.
//! - Every buffer sized from input or from a time span (frames, steps, per-pixel state) is
//!   made fallibly ([`try_filled`], [`try_grow`]): past the checks, an allocator that refuses
//!   (an address-space limit, a busy machine) is [`Error::OutOfMemory`], never an abort.

use crate::error::{Error, Result};

/// Largest sensor side (pixels) dmt22 accepts from a header, a model or a user: 8192 x 8192.
/// The largest event cameras sold (Prophesee IMX636, 1280 x 720) are far below it; per-pixel
/// state for it is at most 64 Mi cells.
pub const MAX_SENSOR_SIDE: u32 = 8192;

/// Default bound (bytes) on a result built in one call: 1 GiB.
pub const DEFAULT_MAX_BYTES: u64 = 1 << 30;

/// Most empty chunks in a row that reading by time (`step_us`) hands out over a pause with no
/// events: 2^27, 46 days of 30 ms steps. Each is cheap, but a pause of 2^62 us would be 10^14
/// of them (a read that never ends), so a longer pause is an [`Error::Limit`].
pub const MAX_EMPTY_CHUNKS: u64 = 1 << 27;

/// Check a sensor size given by `source` (a file name, `"model metadata"`, `""` for a caller):
/// both sides in `1..=MAX_SENSOR_SIDE`. Returns the sides as u16. O(1).
pub fn check_sensor(width: u64, height: u64, source: &str) -> Result<(u16, u16)> {
    let clip = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
    if width == 0 || height == 0 {
        return Err(Error::InvalidSensor {
            width: clip(width),
            height: clip(height),
            reason: "both sides must be >= 1",
        });
    }
    let side = width.max(height);
    if side > u64::from(MAX_SENSOR_SIDE) {
        let at = if source.is_empty() { String::new() } else { format!("{source}: ") };
        return Err(Error::Limit {
            what: format!("{at}sensor side ({width} x {height} pixels)"),
            size: side,
            limit: u64::from(MAX_SENSOR_SIDE),
            unit: "pixels",
            hint: format!("dmt22 handles sensors of at most {MAX_SENSOR_SIDE} x {MAX_SENSOR_SIDE} pixels"),
        });
    }
    Ok((width as u16, height as u16))
}

/// Check that a result of `size` bytes (`what` it is) fits `limit`; `hint` says the way out.
pub fn check_bytes(what: impl FnOnce() -> String, size: u64, limit: u64, hint: &str) -> Result<()> {
    if size > limit {
        return Err(Error::Limit { what: what(), size, limit, unit: "bytes", hint: hint.to_string() });
    }
    Ok(())
}

/// A count of `what` (e.g. "ROI steps") computed in i128 from hostile timestamps, as a u64
/// (negative counts are 0). A count past i64 (more than any index can hold: times past the i64
/// range) fails with [`Error::Limit`] against `limit` whatever the limit.
pub fn count_in_range(count: i128, what: &str, limit: u64) -> Result<u64> {
    if count > i128::from(i64::MAX) {
        return Err(Error::Limit {
            what: what.into(),
            size: u64::MAX,
            limit,
            unit: "bytes",
            hint: "the timestamps are too far apart or too close to 2^63 us".into(),
        });
    }
    Ok(u64::try_from(count.max(0)).unwrap_or(u64::MAX))
}

/// `count` items of `item_bytes` each, saturating (no overflow on hostile counts).
pub fn bytes_of(count: u64, item_bytes: u64) -> u64 {
    count.saturating_mul(item_bytes)
}

/// Grow `v` to hold `additional` more items, failing with [`Error::OutOfMemory`] (naming
/// `what`) instead of aborting the process when the allocator refuses.
pub fn try_grow<T>(v: &mut Vec<T>, additional: usize, what: impl FnOnce() -> String) -> Result<()> {
    v.try_reserve(additional).map_err(|_| Error::OutOfMemory {
        what: what(),
        size: bytes_of((v.len() + additional) as u64, std::mem::size_of::<T>() as u64),
    })
}

/// Types whose all-zero bytes are a valid value (`0`, `0.0`, `false`): what [`try_zeroed`]
/// hands out without writing it. Sealed: implemented here for those types alone.
pub trait Zero: Copy + sealed::Sealed {}

mod sealed {
    pub trait Sealed {}
}

macro_rules! zero {
    ($($t:ty),*) => { $(impl sealed::Sealed for $t {} impl Zero for $t {})* };
}
zero!(u8, u16, u32, u64, i64, f32, bool);

/// `n` zeros (`vec![0; n]`, fresh pages: nothing is written), failing with
/// [`Error::OutOfMemory`] (naming `what`) instead of aborting when the allocator refuses.
pub fn try_zeroed<T: Zero>(n: usize, what: impl FnOnce() -> String) -> Result<Vec<T>> {
    crate::huge_pages::try_zeroed(n).ok_or_else(|| Error::OutOfMemory {
        what: what(),
        size: bytes_of(n as u64, std::mem::size_of::<T>() as u64),
    })
}

/// `n` copies of `value` (`vec![value; n]`), failing with [`Error::OutOfMemory`] (naming
/// `what`) instead of aborting when the allocator refuses. Zeros come from fresh pages (on
/// huge pages where large, as `vec![0; n]`).
pub fn try_filled<T: Clone>(n: usize, value: T, what: impl FnOnce() -> String) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| Error::OutOfMemory {
        what: what(),
        size: bytes_of(n as u64, std::mem::size_of::<T>() as u64),
    })?;
    let mut v = crate::huge_pages::fresh(v);
    v.resize(n, value);
    Ok(v)
}

/// A copy of `items` (`items.to_vec()`, on huge pages where large), failing with
/// [`Error::OutOfMemory`] (naming `what`) instead of aborting when the allocator refuses.
pub fn try_copied<T: Clone>(items: &[T], what: impl FnOnce() -> String) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(items.len()).map_err(|_| Error::OutOfMemory {
        what: what(),
        size: bytes_of(items.len() as u64, std::mem::size_of::<T>() as u64),
    })?;
    let mut v = crate::huge_pages::fresh(v);
    v.extend_from_slice(items);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_sides_are_bounded() {
        assert_eq!(check_sensor(240, 180, "").unwrap(), (240, 180));
        assert_eq!(check_sensor(8192, 8192, "").unwrap(), (8192, 8192));
        let e = check_sensor(65534, 65534, "f.aedat4").unwrap_err();
        assert!(matches!(e, Error::Limit { size: 65534, limit: 8192, .. }), "{e:?}");
        assert!(e.to_string().starts_with("f.aedat4: sensor side"), "{e}");
        assert!(matches!(check_sensor(0, 5, ""), Err(Error::InvalidSensor { .. })));
        assert!(matches!(check_sensor(u64::MAX, 1, ""), Err(Error::Limit { .. })));
    }

    #[test]
    fn bytes_are_bounded() {
        assert!(check_bytes(|| "x".into(), 10, 10, "").is_ok());
        let e = check_bytes(|| "TBR frames".into(), 11, 10, "stream it").unwrap_err();
        assert_eq!(e.to_string(), "TBR frames: 11 bytes is over the limit of 10 bytes; stream it");
        assert_eq!(bytes_of(u64::MAX, 2), u64::MAX);
    }

    #[test]
    fn a_refused_reservation_is_an_error() {
        let mut v: Vec<u64> = Vec::new();
        let e = try_grow(&mut v, usize::MAX / 4, || "events".into()).unwrap_err();
        assert!(matches!(e, Error::OutOfMemory { .. }), "{e:?}");
        try_grow(&mut v, 10, || "events".into()).unwrap();
        assert!(v.capacity() >= 10);
        let e = try_filled(usize::MAX / 16, 0u64, || "frames".into()).unwrap_err();
        assert!(matches!(e, Error::OutOfMemory { .. }), "{e:?}");
        assert_eq!(try_filled(3, 7u8, || "frames".into()).unwrap(), vec![7, 7, 7]);
        let e = try_zeroed::<u8>(usize::MAX / 2, || "frames".into()).unwrap_err();
        assert!(matches!(e, Error::OutOfMemory { .. }), "{e:?}");
    }
}
