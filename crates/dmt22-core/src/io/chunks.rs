//! Chunked reading on top of a block decoder: chunks by event count and by time, with the
//! decoded events that do not fit a chunk carried over to the next.

use crate::error::Result;
use crate::events::OwnedEvents;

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
