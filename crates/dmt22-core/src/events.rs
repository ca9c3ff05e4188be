//! Borrowed event streams (struct of arrays) and their one-pass validation.

mod folds;

use crate::error::{Error, Result};

/// One event stream, struct-of-arrays, borrowed and never copied.
///
/// `x < width`, `y < height` (pixels), `t` in microseconds never decreasing, `p` true for ON.
/// Built only through [`Events::new`], which checks all of that once in O(n).
#[derive(Clone, Copy, Debug)]
pub struct Events<'a> {
    /// The four columns, checked; their `sensor` claim is `None` (the sensor is below).
    cols: Columns<'a>,
    width: u16,
    height: u16,
}

/// Events are checked in blocks of this many so the common (valid) case vectorises and the
/// first bad index is only searched for inside a failing block.
const BLOCK: usize = 4096;

impl<'a> Events<'a> {
    /// Validate the columns against a `width` x `height` sensor (pixels) and borrow them.
    ///
    /// Errors, in this order of checking: unequal lengths, a zero or oversized sensor, the first
    /// `x >= width`, the first `y >= height`, the first decreasing `t`. O(n), no allocation.
    pub fn new(
        x: &'a [u16],
        y: &'a [u16],
        t: &'a [i64],
        p: &'a [bool],
        width: u32,
        height: u32,
    ) -> Result<Self> {
        Columns::new(x, y, t, p).check_lengths()?;
        let (width, height) = check_sensor(width, height)?;
        check_columns(x, y, t, width, height, None, 0)?;
        Ok(Self { cols: Columns::new(x, y, t, p), width, height })
    }

    /// Borrow columns already checked by [`check_columns`] (lengths equal, sensor valid); their
    /// own sensor claim is not read.
    pub(crate) fn trusted(cols: Columns<'a>, width: u16, height: u16) -> Self {
        Self { cols: Columns { sensor: None, ..cols }, width, height }
    }

    /// An empty stream on a `width` x `height` sensor.
    pub fn empty(width: u32, height: u32) -> Result<Self> {
        Self::new(&[], &[], &[], &[], width, height)
    }

    /// Column x (pixels, `< width`).
    pub fn x(&self) -> &'a [u16] {
        self.cols.x
    }
    /// Column y (pixels, `< height`).
    pub fn y(&self) -> &'a [u16] {
        self.cols.y
    }
    /// Column t (microseconds, non-decreasing).
    pub fn t(&self) -> &'a [i64] {
        self.cols.t
    }
    /// Column p (true = ON).
    pub fn p(&self) -> &'a [bool] {
        self.cols.p
    }
    /// Sensor width in pixels.
    pub fn width(&self) -> u16 {
        self.width
    }
    /// Sensor height in pixels.
    pub fn height(&self) -> u16 {
        self.height
    }
    /// Number of events.
    pub fn len(&self) -> usize {
        self.cols.len()
    }
    /// True when there are no events.
    pub fn is_empty(&self) -> bool {
        self.cols.is_empty()
    }

    /// Events `start..end` (indices), still borrowed. O(1). The range must be within `len()`.
    pub fn slice(&self, start: usize, end: usize) -> Events<'a> {
        Events { cols: self.cols.slice(start, end), ..*self }
    }
}

/// Event columns not yet validated: what a binding hands over. [`Events`] converts into it.
#[derive(Clone, Copy, Debug)]
pub struct Columns<'a> {
    pub x: &'a [u16],
    pub y: &'a [u16],
    pub t: &'a [i64],
    pub p: &'a [bool],
    /// The sensor the events claim to come from, checked against the chain's; `None` = the chain's.
    pub sensor: Option<(u16, u16)>,
}

impl<'a> Columns<'a> {
    /// Columns with no sensor claim.
    pub fn new(x: &'a [u16], y: &'a [u16], t: &'a [i64], p: &'a [bool]) -> Self {
        Self { x, y, t, p, sensor: None }
    }

    /// Number of events.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when there are no events.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Equal column lengths, else [`Error::LengthMismatch`] with all four.
    pub(crate) fn check_lengths(&self) -> Result<()> {
        let n = self.len();
        if self.y.len() != n || self.t.len() != n || self.p.len() != n {
            return Err(Error::LengthMismatch { x: n, y: self.y.len(), t: self.t.len(), p: self.p.len() });
        }
        Ok(())
    }

    /// The checks of a streaming call that need no pass over the events: equal lengths, the
    /// sensor claim against `sensor` (of the `what` called), and a start not before `last_t`,
    /// the end of the previous call.
    pub(crate) fn check_call(&self, sensor: (u16, u16), last_t: Option<i64>, what: &str) -> Result<()> {
        self.check_lengths()?;
        if let Some((w, h)) = self.sensor
            && (w, h) != sensor
        {
            return Err(Error::InvalidConfig {
                name: "sensor size",
                reason: format!(
                    "the events are for a {w} x {h} sensor but the {what} was built for {} x {}",
                    sensor.0, sensor.1
                ),
            });
        }
        if let (Some(&first), Some(previous)) = (self.t.first(), last_t)
            && first < previous
        {
            return Err(Error::UnsortedAcrossCalls { value: first, previous });
        }
        Ok(())
    }

    pub(crate) fn slice(&self, start: usize, end: usize) -> Columns<'a> {
        Columns {
            x: &self.x[start..end],
            y: &self.y[start..end],
            t: &self.t[start..end],
            p: &self.p[start..end],
            sensor: self.sensor,
        }
    }
}

impl<'a> From<Events<'a>> for Columns<'a> {
    fn from(e: Events<'a>) -> Self {
        Columns { sensor: Some((e.width, e.height)), ..e.cols }
    }
}

/// Events are validated this many at a time just before they are used (about 200 KB of input,
/// in L2), so a long call reads its input from memory once.
pub(crate) const VALIDATE_BLOCK: usize = 1 << 14;

/// Calls up to this size are validated whole before use (they stay in cache), so they need no
/// saved state to undo.
pub(crate) const VALIDATE_FIRST: usize = 1 << 17;

/// Feed `cols` to `work` as validated [`Events`], block by block (or whole when small), for a
/// `width` x `height` sensor. Stops at the first bad block with its error; the caller undoes
/// what `work` did for the earlier blocks.
pub(crate) fn for_each_valid_block(
    cols: Columns<'_>,
    width: u16,
    height: u16,
    mut work: impl FnMut(Events<'_>) -> Result<()>,
) -> Result<()> {
    cols.check_lengths()?;
    let n = cols.len();
    let block = if n <= VALIDATE_FIRST { n.max(1) } else { VALIDATE_BLOCK };
    let mut start = 0;
    while start < n {
        let end = (start + block).min(n);
        let b = cols.slice(start, end);
        let prev = if start == 0 { None } else { Some(cols.t[start - 1]) };
        check_columns(b.x, b.y, b.t, width, height, prev, start)?;
        work(Events::trusted(b, width, height))?;
        start = end;
    }
    Ok(())
}

/// An event stream that owns its columns: what readers and filters return.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OwnedEvents {
    pub x: Vec<u16>,
    pub y: Vec<u16>,
    pub t: Vec<i64>,
    pub p: Vec<bool>,
}

impl OwnedEvents {
    /// Empty columns with room for `n` events.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            t: Vec::with_capacity(n),
            p: Vec::with_capacity(n),
        }
    }

    /// Columns of `n` zero events (pages are mapped only when written, on huge pages where
    /// large), made fallibly ([`crate::Error::OutOfMemory`] when the allocator refuses).
    pub(crate) fn zeroed(n: usize) -> Result<Self> {
        use crate::limits::try_zeroed;
        let what = || format!("{n} events");
        Ok(Self {
            x: try_zeroed(n, what)?,
            y: try_zeroed(n, what)?,
            t: try_zeroed(n, what)?,
            p: try_zeroed(n, what)?,
        })
    }

    /// Keep the first `n` events and give back the rest of the memory (a remap, not a copy,
    /// for large buffers).
    pub(crate) fn truncate(&mut self, n: usize) {
        self.x.truncate(n);
        self.y.truncate(n);
        self.t.truncate(n);
        self.p.truncate(n);
        self.x.shrink_to_fit();
        self.y.shrink_to_fit();
        self.t.shrink_to_fit();
        self.p.shrink_to_fit();
    }

    /// Resize to `n` events like [`OwnedEvents::resize`], but fail with
    /// [`Error::OutOfMemory`] (naming `what`) when the allocator refuses, instead of aborting.
    pub fn try_resize(&mut self, n: usize, what: impl Fn() -> String) -> Result<()> {
        self.try_reserve(n.saturating_sub(self.len()), what)?;
        self.resize(n);
        Ok(())
    }

    /// Reserve room for `additional` more events, failing with [`Error::OutOfMemory`] (naming
    /// `what`) when the allocator refuses, instead of aborting.
    pub fn try_reserve(&mut self, additional: usize, what: impl Fn() -> String) -> Result<()> {
        crate::limits::try_grow(&mut self.x, additional, &what)?;
        crate::limits::try_grow(&mut self.y, additional, &what)?;
        crate::limits::try_grow(&mut self.t, additional, &what)?;
        crate::limits::try_grow(&mut self.p, additional, &what)
    }

    /// Grow (with zero events) or shrink to `n` events, keeping the capacity.
    pub fn resize(&mut self, n: usize) {
        self.x.resize(n, 0);
        self.y.resize(n, 0);
        self.t.resize(n, 0);
        self.p.resize(n, false);
    }

    /// Keep the first `n` events, keeping the capacity.
    pub fn truncate_to(&mut self, n: usize) {
        self.x.truncate(n);
        self.y.truncate(n);
        self.t.truncate(n);
        self.p.truncate(n);
    }

    /// Append one event.
    #[inline]
    pub fn push(&mut self, x: u16, y: u16, t: i64, p: bool) {
        self.x.push(x);
        self.y.push(y);
        self.t.push(t);
        self.p.push(p);
    }

    /// Number of events.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when there are no events.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Check a sensor size a caller gives: both sides in `1..=limits::MAX_SENSOR_SIDE` pixels.
pub fn check_sensor(width: u32, height: u32) -> Result<(u16, u16)> {
    crate::limits::check_sensor(u64::from(width), u64::from(height), "")
}

/// Check columns whose first element is at index `base` of the caller's stream, against a
/// `width` x `height` sensor and, when given, the timestamp of the event before them. Errors
/// name indices of the caller's stream. O(n), vectorised, no allocation.
pub(crate) fn check_columns(
    x: &[u16],
    y: &[u16],
    t: &[i64],
    width: u16,
    height: u16,
    previous: Option<i64>,
    base: usize,
) -> Result<()> {
    check_below(x, width, "x", base)?;
    check_below(y, height, "y", base)?;
    if let (Some(prev), Some(&first)) = (previous, t.first())
        && first < prev
    {
        return Err(Error::Unsorted { index: base, value: first, previous: prev });
    }
    check_sorted(t, base)
}

fn check_below(values: &[u16], limit: u16, column: &'static str, base: usize) -> Result<()> {
    for (b, block) in values.chunks(BLOCK).enumerate() {
        if folds::largest(block) >= limit {
            let k = block.iter().position(|&v| v >= limit).unwrap_or(0);
            let index = b * BLOCK + k;
            return Err(Error::OutOfBounds { column, index: base + index, value: values[index], limit });
        }
    }
    Ok(())
}

fn check_sorted(t: &[i64], base: usize) -> Result<()> {
    // Baseline x86-64 (SSE2) has no 64-bit compare, so the fast test uses sign bits
    // (`folds::step_flags`); any sign bit set sends the block to the exact scalar search.
    let mut start = 0;
    while start + 1 < t.len() {
        let end = (start + BLOCK + 1).min(t.len());
        let (prev, next) = (&t[start..end - 1], &t[start + 1..end]);
        let flags = folds::step_flags(prev, next);
        if flags < 0
            && let Some(k) = prev.iter().zip(next).position(|(p, n)| n < p)
        {
            let index = start + k + 1;
            return Err(Error::Unsorted { index: base + index, value: t[index], previous: t[index - 1] });
        }
        start = end - 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_valid_and_empty() {
        let e = Events::new(&[0, 239], &[0, 179], &[0, 0], &[true, false], 240, 180).unwrap();
        assert_eq!(e.len(), 2);
        assert!(Events::empty(240, 180).unwrap().is_empty());
    }

    #[test]
    fn names_the_first_bad_index() {
        let x: Vec<u16> = (0..10_000).map(|i| if i == 7000 || i == 9000 { 240 } else { 1 }).collect();
        let y = vec![0u16; x.len()];
        let t: Vec<i64> = (0..x.len() as i64).collect();
        let p = vec![true; x.len()];
        let err = Events::new(&x, &y, &t, &p, 240, 180).unwrap_err();
        assert_eq!(err, Error::OutOfBounds { column: "x", index: 7000, value: 240, limit: 240 });
        assert!(err.to_string().contains("x[7000] = 240"));
        let mut t2 = t.clone();
        t2[4097] = 0;
        let err = Events::new(&y, &y, &t2, &p, 240, 180).unwrap_err();
        assert_eq!(err, Error::Unsorted { index: 4097, value: 0, previous: 4096 });
        assert!(err.to_string().contains("t[4096] = 4096"), "{err}");
    }

    #[test]
    fn sortedness_holds_at_the_extremes_of_i64() {
        let ok = |t: &[i64]| check_sorted(t, 0).is_ok();
        assert!(ok(&[i64::MIN, -1, 0, i64::MAX])); // increases whose differences wrap
        assert!(ok(&[i64::MIN, i64::MAX]));
        assert!(!ok(&[i64::MAX, i64::MIN])); // a decrease whose difference wraps to +1
        assert!(!ok(&[0, -1]));
        assert!(!ok(&[5, 5, 4]));
        let mut long: Vec<i64> = (0..20_000).collect();
        long[12_345] = -3;
        assert_eq!(
            check_sorted(&long, 7),
            Err(Error::Unsorted { index: 12_352, value: -3, previous: 12_344 })
        );
    }

    #[test]
    fn rejects_length_mismatch_and_bad_sensor() {
        assert!(matches!(
            Events::new(&[0], &[], &[0], &[true], 240, 180),
            Err(Error::LengthMismatch { x: 1, y: 0, t: 1, p: 1 })
        ));
        assert!(Events::empty(0, 180).is_err());
        assert!(Events::empty(70_000, 180).is_err());
    }
}
