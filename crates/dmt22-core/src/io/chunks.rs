//! Chunked reading on top of a block decoder: chunks by event count and by time, with the
//! decoded events that do not fit a chunk carried over to the next. [`ChunkPlan`] is the one
//! rule of where chunks end, for files ([`Chunked::next_planned`]) and for events in memory
//! ([`ChunkPlan::cuts`]). [`Chunked::read_into`] decodes into columns the caller allocated
//! (the bindings: numpy arrays), block by block straight into them where the format can.

use crate::error::{Error, Result};
use crate::events::OwnedEvents;
use crate::filters::ColumnsOut;
use crate::limits;

/// Where chunks end: at most `max_events` events each and, with a `step_us`, at
/// `t0 + k * step_us` (`t0` the first timestamp). An interval with no events gives an empty
/// chunk, so chunks stay evenly spaced in time; a full chunk ends early and the next one keeps
/// its end time. A pause of more than [`limits::MAX_EMPTY_CHUNKS`] empty steps is an
/// [`Error::Limit`] before its first empty chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkPlan {
    max_events: usize,
    step_us: Option<i64>,
    /// End of the current time step (exclusive); set from the first timestamp.
    end_us: Option<i64>,
}

impl ChunkPlan {
    /// A plan of at most `max_events` (>= 1) events per chunk, cut every `step_us` (> 0) us.
    pub fn new(step_us: Option<i64>, max_events: usize) -> Result<ChunkPlan> {
        if max_events == 0 {
            return Err(Error::InvalidConfig { name: "max_events", reason: "must be > 0".into() });
        }
        if let Some(us) = step_us.filter(|&us| us <= 0) {
            return Err(Error::InvalidConfig {
                name: "step_us",
                reason: format!("must be > 0 us, got {us}"),
            });
        }
        Ok(ChunkPlan { max_events, step_us, end_us: None })
    }

    /// The end (exclusive) of the chunk whose next event is at `next_t`; an error when the
    /// empty chunks before that event would be more than [`limits::MAX_EMPTY_CHUNKS`].
    fn end_for(&mut self, next_t: i64) -> Result<Option<i64>> {
        match (self.step_us, self.end_us) {
            (Some(step), None) => self.end_us = Some(next_t.saturating_add(step)),
            (Some(step), Some(end)) => check_pause(end, next_t, step)?,
            _ => {}
        }
        Ok(self.end_us)
    }

    /// A chunk of `n` events was handed out: unless it was full, the next one is the next step.
    fn served(&mut self, n: usize) {
        if n < self.max_events {
            self.end_us = self.end_us.zip(self.step_us).map(|(end, step)| end.saturating_add(step));
        }
    }

    /// The end index of every chunk of the timestamps `t` (non-decreasing), in order; the last
    /// is `t.len()` (none for no events). Chunk `k` is `t[ends[k - 1]..ends[k]]`. The ends'
    /// room is reserved (fallibly) for every chunk the span can hold before any is made; more
    /// than `max_bytes` of ends, or a pause past [`limits::MAX_EMPTY_CHUNKS`], is an
    /// [`Error::Limit`].
    pub fn cuts(mut self, t: &[i64], max_bytes: u64) -> Result<Vec<usize>> {
        let mut ends = Vec::new();
        let (Some(&first), Some(&last)) = (t.first(), t.last()) else { return Ok(ends) };
        // chunks by count, plus at most one per step of the span (each full chunk may keep
        // its step's end, so steps and counts add)
        let by_count = (t.len() / self.max_events) as i128 + 1;
        let by_time = self.step_us.map_or(0, |s| (i128::from(last) - i128::from(first)) / i128::from(s) + 1);
        let count = limits::count_in_range(by_count + by_time, "time chunks", max_bytes)?;
        let bytes = limits::bytes_of(count, std::mem::size_of::<usize>() as u64);
        limits::check_bytes(
            || format!("time chunks ({count} chunk ends)"),
            bytes,
            max_bytes,
            "read it by event count (chunk_events, no step_us), or cut the recording at its pauses",
        )?;
        let mut start = 0;
        while start < t.len() {
            let mut stop = (start + self.max_events).min(t.len());
            if let Some(end) = self.end_for(t[start])? {
                stop = start + t[start..stop].partition_point(|&v| v < end);
            }
            if ends.len() == ends.capacity() {
                let more = ends.len().clamp(1024, usize::try_from(count).unwrap_or(usize::MAX).max(1024));
                limits::try_grow(&mut ends, more, || "time chunk ends".into())?;
            }
            ends.push(stop);
            self.served(stop - start);
            start = stop;
        }
        Ok(ends)
    }
}

/// Check the pause before the event at `next_t` when the current chunk ends at `end_us`
/// (chunks of `step_us` > 0): more than [`limits::MAX_EMPTY_CHUNKS`] empty chunks before it
/// is an [`Error::Limit`]. The one check of every reader that cuts chunks by time. O(1).
pub fn check_pause(end_us: i64, next_t: i64, step_us: i64) -> Result<()> {
    if next_t < end_us || step_us <= 0 {
        return Ok(());
    }
    let empty = (i128::from(next_t) - i128::from(end_us)) / i128::from(step_us) + 1;
    if empty > i128::from(limits::MAX_EMPTY_CHUNKS) {
        return Err(Error::Limit {
            what: format!(
                "time chunks: a pause with no events before the event at {next_t} us ({empty} empty chunks of {step_us} us)"
            ),
            size: u64::try_from(empty).unwrap_or(u64::MAX),
            limit: limits::MAX_EMPTY_CHUNKS,
            unit: "chunks",
            hint: "read it by event count (chunk_events, no step_us), or cut the recording at the pause"
                .into(),
        });
    }
    Ok(())
}

/// Where [`DecodeBlocks::decode_block_into`] put a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Block {
    /// Its events, this many, went to the start of the columns given.
    Into(usize),
    /// They did not all fit (or the format decodes only into `OwnedEvents`): they were
    /// appended to the spill columns.
    Spilled,
    /// The data is exhausted.
    End,
}

/// Room for events a read starts with when its format gives no bound: 1 Mi events.
pub const FIRST_ROOM: u64 = 1 << 20;

/// A file format's decoder: appends the events of its next block to `out`.
pub trait DecodeBlocks {
    /// Decode the next block into `out`; false when the data is exhausted.
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool>;

    /// Decode the next block straight into `out` (from its start) when all its events fit
    /// there, else append them to `spill` as [`DecodeBlocks::decode_block`] does (the default).
    fn decode_block_into(&mut self, out: ColumnsOut<'_>, spill: &mut OwnedEvents) -> Result<Block> {
        let _ = out;
        Ok(if self.decode_block(spill)? { Block::Spilled } else { Block::End })
    }

    /// How many events to make room for before reading the rest of the data: an upper bound
    /// where the format gives one from the bytes left on disk (AEDAT 2.0 records, EVT 2.0
    /// words), else an estimate from them, never a count the file claims. O(1).
    fn events_room(&self) -> u64 {
        FIRST_ROOM
    }
}

/// What [`Chunked::read_into`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Filled {
    /// Events written from the start of the columns.
    pub events: usize,
    /// True when the data is exhausted; false when the columns are full and more may follow.
    pub done: bool,
}

/// The columns `out` from index `n` on.
pub(crate) fn tail<'a>(out: &'a mut ColumnsOut<'_>, n: usize) -> ColumnsOut<'a> {
    ColumnsOut { x: &mut out.x[n..], y: &mut out.y[n..], t: &mut out.t[n..], p: &mut out.p[n..] }
}

/// Chunks from a [`DecodeBlocks`].
pub struct Chunked<D> {
    pub(crate) decoder: D,
    carry: OwnedEvents,
    carry_pos: usize,
    /// Events handed out so far.
    pub(crate) served: u64,
}

impl<D: DecodeBlocks> Chunked<D> {
    pub fn new(decoder: D) -> Self {
        Self { decoder, carry: OwnedEvents::default(), carry_pos: 0, served: 0 }
    }

    /// The decoder itself, for a reader opened but not yet read from (nothing carried).
    pub(crate) fn into_decoder(self) -> D {
        debug_assert!(self.carry.is_empty() && self.served == 0, "a reader already read from");
        self.decoder
    }

    /// Refill the carry with the next block; false at the end.
    fn refill(&mut self) -> Result<bool> {
        let mut carry = std::mem::take(&mut self.carry);
        carry.resize(0);
        self.carry_pos = 0;
        let more = self.decoder.decode_block(&mut carry);
        self.carry = carry;
        more
    }

    /// Move carried events into `out` while there is room and they are before `end_us`;
    /// true when `out` is full or the next carried event is at or after `end_us`.
    fn take_carry(&mut self, out: &mut OwnedEvents, max_events: usize, end_us: Option<i64>) -> bool {
        let (from, left) = (self.carry_pos, &self.carry.t[self.carry_pos..]);
        let room = max_events.saturating_sub(out.len()).min(left.len());
        // carried times never decrease: the events before `end_us` are a prefix
        let k = end_us.map_or(room, |end| left[..room].partition_point(|&t| t < end));
        let c = &self.carry;
        out.x.extend_from_slice(&c.x[from..from + k]);
        out.y.extend_from_slice(&c.y[from..from + k]);
        out.t.extend_from_slice(&c.t[from..from + k]);
        out.p.extend_from_slice(&c.p[from..from + k]);
        self.carry_pos += k;
        self.carry_pos < self.carry.len()
    }

    /// Copy carried events into `out` from index `n` while there is room; the new `n`.
    fn drain_carry(&mut self, out: &mut ColumnsOut<'_>, n: usize) -> usize {
        let (from, c) = (self.carry_pos, &self.carry);
        let k = (c.len() - from).min(out.x.len() - n);
        out.x[n..n + k].copy_from_slice(&c.x[from..from + k]);
        out.y[n..n + k].copy_from_slice(&c.y[from..from + k]);
        out.t[n..n + k].copy_from_slice(&c.t[from..from + k]);
        out.p[n..n + k].copy_from_slice(&c.p[from..from + k]);
        self.carry_pos += k;
        n + k
    }

    /// How many events to make room for to read the rest (see [`DecodeBlocks::events_room`]).
    pub fn events_room(&self) -> u64 {
        (self.carry.len() - self.carry_pos) as u64 + self.decoder.events_room()
    }

    /// Decode the next events into `out` (four columns of one length) from its start, until it
    /// is full or the data ends; blocks that fit go straight into it. A caller that finds it full
    /// and not done gives more room and calls again. On an error the columns hold garbage.
    pub fn read_into(&mut self, mut out: ColumnsOut<'_>) -> Result<Filled> {
        let cap = out.x.len();
        if [out.y.len(), out.t.len(), out.p.len()] != [cap; 3] {
            let (x, y, t, p) = (cap, out.y.len(), out.t.len(), out.p.len());
            return Err(Error::LengthMismatch { x, y, t, p });
        }
        let mut n = self.drain_carry(&mut out, 0);
        let mut done = false;
        while self.carry_pos == self.carry.len() {
            self.carry.resize(0);
            self.carry_pos = 0;
            match self.decoder.decode_block_into(tail(&mut out, n), &mut self.carry)? {
                Block::Into(k) => n += k,
                Block::Spilled => n = self.drain_carry(&mut out, n),
                Block::End => {
                    done = true;
                    break;
                }
            }
        }
        self.served += n as u64;
        Ok(Filled { events: n, done })
    }

    /// Every remaining event. The output grows with what is decoded (a decoder reserves room
    /// for each block as it goes, fallibly), never by a size read from the file alone, and gives
    /// back its spare capacity at the end.
    pub fn read_all(&mut self) -> Result<OwnedEvents> {
        let carried = self.carry.len() - self.carry_pos;
        let mut out = OwnedEvents::with_capacity(carried);
        self.take_carry(&mut out, usize::MAX, None);
        while self.decoder.decode_block(&mut out)? {}
        let n = out.len();
        out.truncate(n);
        self.served += n as u64;
        Ok(out)
    }

    /// The next chunk: at most `max_events` events (at least 1), all before `end_us` when
    /// given. `None` at the end. A chunk may be empty when no event falls before `end_us`.
    pub fn next_chunk(&mut self, max_events: usize, end_us: Option<i64>) -> Result<Option<OwnedEvents>> {
        let mut out = OwnedEvents::default();
        loop {
            if self.take_carry(&mut out, max_events.max(1), end_us) {
                break;
            }
            if !self.refill()? {
                if out.is_empty() {
                    return Ok(None);
                }
                break;
            }
        }
        self.served += out.len() as u64;
        Ok(Some(out))
    }

    /// The next chunk as `plan` cuts the stream; `None` at the end.
    pub fn next_planned(&mut self, plan: &mut ChunkPlan) -> Result<Option<OwnedEvents>> {
        let end_us = match self.peek_t()? {
            Some(t) => plan.end_for(t)?,
            None => return Ok(None),
        };
        let chunk = self.next_chunk(plan.max_events, end_us)?;
        if let Some(c) = &chunk {
            plan.served(c.len());
        }
        Ok(chunk)
    }

    /// Timestamp (us) of the next event, if any, without consuming it.
    pub fn peek_t(&mut self) -> Result<Option<i64>> {
        loop {
            if self.carry_pos < self.carry.len() {
                return Ok(Some(self.carry.t[self.carry_pos]));
            }
            if !self.refill()? {
                return Ok(None);
            }
        }
    }
}

/// Every remaining event of `r`, read with [`Chunked::read_into`] into columns of `piece` events
/// of room (a test of the into path: blocks that fit go straight in, the others spill).
#[cfg(test)]
pub(crate) fn read_in_pieces<D: DecodeBlocks>(r: &mut Chunked<D>, piece: usize) -> OwnedEvents {
    let mut all = OwnedEvents::default();
    let mut buf = OwnedEvents::default();
    buf.resize(piece);
    loop {
        let out = ColumnsOut { x: &mut buf.x, y: &mut buf.y, t: &mut buf.t, p: &mut buf.p };
        let f = r.read_into(out).unwrap();
        assert!(f.events <= piece);
        all.x.extend_from_slice(&buf.x[..f.events]);
        all.y.extend_from_slice(&buf.y[..f.events]);
        all.t.extend_from_slice(&buf.t[..f.events]);
        all.p.extend_from_slice(&buf.p[..f.events]);
        if f.done {
            return all;
        }
        assert_eq!(f.events, piece, "not done, so full");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MB: u64 = 1 << 20;

    /// A decoder that hands out `t` (at pixel 0, 0) as one block.
    struct OneBlock(Option<Vec<i64>>);

    impl DecodeBlocks for OneBlock {
        fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
            let Some(t) = self.0.take() else { return Ok(false) };
            let n = t.len();
            out.x.extend(std::iter::repeat_n(0, n));
            out.y.extend(std::iter::repeat_n(0, n));
            out.p.extend(std::iter::repeat_n(true, n));
            out.t.extend(t);
            Ok(true)
        }
    }

    fn is_limit(e: &Error, unit: &str) -> bool {
        matches!(e, Error::Limit { unit: u, .. } if *u == unit)
    }

    #[test]
    fn a_pause_of_more_empty_chunks_than_the_limit_is_refused_before_any() {
        let step = 30_000;
        let most = limits::MAX_EMPTY_CHUNKS as i64;
        // in memory: the span's chunk ends past max_bytes, or the pause past the limit
        let far = [0, 1 << 62];
        let e = ChunkPlan::new(Some(step), 100).unwrap().cuts(&far, u64::MAX).unwrap_err();
        assert!(is_limit(&e, "chunks"), "{e}");
        let e = ChunkPlan::new(Some(step), 100).unwrap().cuts(&far, MB).unwrap_err();
        assert!(is_limit(&e, "bytes"), "{e}");
        let e = ChunkPlan::new(Some(step), 100).unwrap().cuts(&[i64::MIN, i64::MAX], u64::MAX).unwrap_err();
        assert!(matches!(e, Error::Limit { .. }), "{e}");
        // from a file: the chunk before the pause comes, then the error, not 10^14 empty chunks
        let mut r = Chunked::new(OneBlock(Some(vec![0, 5, 1 << 62])));
        let mut plan = ChunkPlan::new(Some(step), 100).unwrap();
        assert_eq!(r.next_planned(&mut plan).unwrap().unwrap().len(), 2);
        assert!(is_limit(&r.next_planned(&mut plan).unwrap_err(), "chunks"));
        // a pause of exactly the limit's empty chunks is read through (steps of 1 us: the
        // chunks [1, 2) .. [most, most + 1) are empty, the event at most + 1 ends the pause)
        let mut plan = ChunkPlan::new(Some(1), 100).unwrap();
        let mut r = Chunked::new(OneBlock(Some(vec![0, most + 1])));
        assert_eq!(r.next_planned(&mut plan).unwrap().unwrap().len(), 1);
        assert!(r.next_planned(&mut plan).unwrap().unwrap().is_empty());
        let mut r = Chunked::new(OneBlock(Some(vec![0, most + 2])));
        let mut plan = ChunkPlan::new(Some(1), 100).unwrap();
        assert_eq!(r.next_planned(&mut plan).unwrap().unwrap().len(), 1);
        assert!(is_limit(&r.next_planned(&mut plan).unwrap_err(), "chunks"));
    }

    #[test]
    fn plans_cut_by_count_and_by_time() {
        let t = [0, 1, 2, 10, 11, 35, 36, 37, 38];
        assert_eq!(ChunkPlan::new(None, 4).unwrap().cuts(&t, MB).unwrap(), vec![4, 8, 9]);
        // steps [0, 10) [10, 20) [20, 30) (empty) [30, 40)
        assert_eq!(ChunkPlan::new(Some(10), 100).unwrap().cuts(&t, MB).unwrap(), vec![3, 5, 5, 9]);
        // a full chunk ends early and the next keeps the step's end (here: empty, up to 20)
        assert_eq!(ChunkPlan::new(Some(10), 2).unwrap().cuts(&t, MB).unwrap(), vec![2, 3, 5, 5, 5, 7, 9]);
        assert!(ChunkPlan::new(Some(10), 2).unwrap().cuts(&[], MB).unwrap().is_empty());
        assert!(ChunkPlan::new(Some(0), 2).is_err());
        assert!(ChunkPlan::new(None, 0).is_err());
    }
}
