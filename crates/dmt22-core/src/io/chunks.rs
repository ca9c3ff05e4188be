//! Chunked reading on top of a block decoder: chunks by event count and by time, with the
//! decoded events that do not fit a chunk carried over to the next. [`ChunkPlan`] is the one
//! rule of where chunks end, for files ([`Chunked::next_planned`]) and for events in memory
//! ([`ChunkPlan::cuts`]).

use crate::error::{Error, Result};
use crate::events::OwnedEvents;

/// Where chunks end: at most `max_events` events each and, with a `step_us`, at
/// `t0 + k * step_us` (`t0` the first timestamp). An interval with no events gives an empty
/// chunk, so chunks stay evenly spaced in time; a full chunk ends early and the next one keeps
/// its end time.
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

    /// The end (exclusive) of the chunk whose next event is at `next_t`.
    fn end_for(&mut self, next_t: i64) -> Option<i64> {
        if let (Some(step), None) = (self.step_us, self.end_us) {
            self.end_us = Some(next_t.saturating_add(step));
        }
        self.end_us
    }

    /// A chunk of `n` events was handed out: unless it was full, the next one is the next step.
    fn served(&mut self, n: usize) {
        if n < self.max_events {
            self.end_us = self.end_us.zip(self.step_us).map(|(end, step)| end.saturating_add(step));
        }
    }

    /// The end index of every chunk of the timestamps `t` (non-decreasing), in order; the last
    /// is `t.len()` (none for no events). Chunk `k` is `t[ends[k - 1]..ends[k]]`.
    pub fn cuts(mut self, t: &[i64]) -> Vec<usize> {
        let mut ends = Vec::new();
        let mut start = 0;
        while start < t.len() {
            let mut stop = (start + self.max_events).min(t.len());
            if let Some(end) = self.end_for(t[0]) {
                stop = start + t[start..stop].partition_point(|&v| v < end);
            }
            ends.push(stop);
            self.served(stop - start);
            start = stop;
        }
        ends
    }
}

/// A file format's decoder: appends the events of its next block to `out`.
pub trait DecodeBlocks {
    /// Decode the next block into `out`; false when the data is exhausted.
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool>;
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
        carry.x.clear();
        carry.y.clear();
        carry.t.clear();
        carry.p.clear();
        self.carry_pos = 0;
        let more = self.decoder.decode_block(&mut carry);
        self.carry = carry;
        more
    }

    /// Move carried events into `out` while there is room and they are before `end_us`;
    /// true when `out` is full or the next carried event is at or after `end_us`.
    fn take_carry(&mut self, out: &mut OwnedEvents, max_events: usize, end_us: Option<i64>) -> bool {
        while self.carry_pos < self.carry.len() {
            if out.len() >= max_events {
                return true;
            }
            let i = self.carry_pos;
            let t = self.carry.t[i];
            if end_us.is_some_and(|end| t >= end) {
                return true;
            }
            out.push(self.carry.x[i], self.carry.y[i], t, self.carry.p[i]);
            self.carry_pos += 1;
        }
        false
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
            Some(t) => plan.end_for(t),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_cut_by_count_and_by_time() {
        let t = [0, 1, 2, 10, 11, 35, 36, 37, 38];
        assert_eq!(ChunkPlan::new(None, 4).unwrap().cuts(&t), vec![4, 8, 9]);
        // steps [0, 10) [10, 20) [20, 30) (empty) [30, 40)
        assert_eq!(ChunkPlan::new(Some(10), 100).unwrap().cuts(&t), vec![3, 5, 5, 9]);
        // a full chunk ends early and the next keeps the step's end (here: empty, up to 20)
        assert_eq!(ChunkPlan::new(Some(10), 2).unwrap().cuts(&t), vec![2, 3, 5, 5, 5, 7, 9]);
        assert!(ChunkPlan::new(Some(10), 2).unwrap().cuts(&[]).is_empty());
        assert!(ChunkPlan::new(Some(0), 2).is_err());
        assert!(ChunkPlan::new(None, 0).is_err());
    }
}
