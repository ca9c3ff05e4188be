//! How the accumulators read a long push: block by block, each block validated just before it
//! is used, so the input comes from memory once; TBR and ROI also prefetch the next block's
//! cache lines on the way, so their misses overlap their work.

use crate::error::Result;
use crate::events::{Columns, check_columns};
use crate::prefetch;

/// The x, y and t columns of a block of events.
pub(crate) type Block<'a> = (&'a [u16], &'a [u16], &'a [i64]);

/// Events worked on between two touches of the next block.
const AHEAD_STEP: usize = 64;

/// Feed `cols` (not yet validated; `previous`: the time of the event before them, `base`: the
/// index of their first event in the call, for errors) to `work` in validated blocks of
/// `block` events, each with the block after it to pass to [`in_steps`]. Stops at the first
/// bad block with its error. `sensor` `None`: the columns were validated already (the kept
/// events of a filter chain, [`crate::pipeline`]) and are not checked again.
pub(crate) fn validated_blocks(
    cols: Columns<'_>,
    sensor: Option<(u16, u16)>,
    previous: Option<i64>,
    base: usize,
    block: usize,
    mut work: impl FnMut(Columns<'_>, Option<Block<'_>>) -> Result<()>,
) -> Result<()> {
    let n = cols.len();
    let (mut start, mut previous) = (0, previous);
    while start < n {
        let end = (start + block).min(n);
        let b = cols.slice(start, end);
        if let Some((w, h)) = sensor {
            check_columns(b.x, b.y, b.t, w, h, previous, base + start)?;
        }
        let next = (end < n).then(|| {
            let to = (end + block).min(n);
            (&cols.x[end..to], &cols.y[end..to], &cols.t[end..to])
        });
        work(b, next)?;
        previous = b.t.last().copied();
        start = end;
    }
    Ok(())
}

/// Run `f` over `start..end` of a block in steps of [`AHEAD_STEP`] events, each after touching
/// the same stretch of the next block (`ahead`).
#[inline(always)]
pub(crate) fn in_steps(start: usize, end: usize, ahead: Option<Block<'_>>, mut f: impl FnMut(usize, usize)) {
    for from in (start..end).step_by(AHEAD_STEP) {
        let to = (from + AHEAD_STEP).min(end);
        if let Some(next) = ahead {
            touch(next, from, to);
        }
        f(from, to);
    }
}

/// Prefetch the cache lines of events `from..to` of `block` (t: 8 events a line, x and y: 32),
/// so that they come from memory while the current block is worked on and the block's check
/// then finds them in cache. In a TBR call the check had been ~45 % of the time, taking the
/// misses alone (docs/performance.md).
fn touch((x, y, t): Block<'_>, from: usize, to: usize) {
    for i in (from..to).step_by(8) {
        prefetch::line(t, i);
    }
    for i in (from..to).step_by(32) {
        prefetch::line(x, i);
        prefetch::line(y, i);
    }
}
