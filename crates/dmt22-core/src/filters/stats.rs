//! Filter statistics: events in, kept, removed by each filter (first remover in table order, and
//! alone), overall and per packet.
//!
//! The kernel sees each event's removal *pattern* (a 5-bit set of the enabled filters whose test
//! removes it) and adds it into two registers of five 12-bit lanes, one for "alone" and one for
//! "first remover" (the pattern's lowest bit); [`Lanes`] are flushed into [`Counts`] at least every
//! [`LANE_CAPACITY`] events. Every reported count derives from the patterns, so counts add up.

use super::config::FILTERS;

/// Events a lane register holds before it must be flushed (12-bit lanes).
pub(crate) const LANE_CAPACITY: usize = 4095;

const SPREAD_MUL: u64 = 1 | 1 << 11 | 1 << 22 | 1 << 33 | 1 << 44;
const LANE_BITS: u64 = 1 | 1 << 12 | 1 << 24 | 1 << 36 | 1 << 48;

/// Bit k of a 5-bit pattern moved to bit 12 k (copies of the pattern 11 bits apart never overlap).
#[inline(always)]
pub(crate) fn spread(pattern: u8) -> u64 {
    (u64::from(pattern) * SPREAD_MUL) & LANE_BITS
}

/// Pattern counts of up to [`LANE_CAPACITY`] events, in registers. `events` is set by the
/// kernel from its loop index when it flushes (one counter fewer in the hot loop).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Lanes {
    pub events: u64,
    pub alone: u64,
    pub first: u64,
}

impl Lanes {
    #[inline(always)]
    pub fn add(&mut self, pattern: u8) {
        self.alone += spread(pattern);
        self.first += spread(pattern & pattern.wrapping_neg());
    }

    /// Events kept: those no filter was first to remove.
    #[inline]
    pub fn kept(&self) -> usize {
        let removed: u64 = (0..5).map(|k| (self.first >> (12 * k)) & 0xFFF).sum();
        (self.events - removed) as usize
    }
}

/// Event counts of a stretch of the stream. `events_in = events_kept + sum(first_removed)`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Events given to the chain.
    pub events_in: u64,
    /// Events that passed every enabled filter.
    pub events_kept: u64,
    /// Per filter (table order), events it was the first enabled filter to remove.
    pub first_removed: [u64; 5],
    /// Per filter, events its own test removes, as if it ran alone (0 for disabled filters).
    pub alone_removed: [u64; 5],
}

impl Counts {
    pub(crate) fn add_lanes(&mut self, lanes: &Lanes) {
        let mut removed = 0;
        for f in FILTERS {
            let shift = 12 * f as u32;
            let first = (lanes.first >> shift) & 0xFFF;
            self.first_removed[f as usize] += first;
            self.alone_removed[f as usize] += (lanes.alone >> shift) & 0xFFF;
            removed += first;
        }
        self.events_in += lanes.events;
        self.events_kept += lanes.events - removed;
    }

    /// Move one event from removal pattern `from` to `to`.
    pub(crate) fn repattern(&mut self, from: u8, to: u8) {
        for f in FILTERS {
            let bit = 1u8 << f as u8;
            if from & bit != 0 {
                self.alone_removed[f as usize] -= 1;
            }
            if to & bit != 0 {
                self.alone_removed[f as usize] += 1;
            }
        }
        match from.trailing_zeros() {
            5.. => self.events_kept -= 1,
            k => self.first_removed[k as usize] -= 1,
        }
        match to.trailing_zeros() {
            5.. => self.events_kept += 1,
            k => self.first_removed[k as usize] += 1,
        }
    }

    /// Add another stretch's counts.
    pub fn add(&mut self, other: &Counts) {
        self.events_in += other.events_in;
        self.events_kept += other.events_kept;
        for i in 0..5 {
            self.first_removed[i] += other.first_removed[i];
            self.alone_removed[i] += other.alone_removed[i];
        }
    }

    /// Events removed by the chain.
    pub fn events_removed(&self) -> u64 {
        self.events_in - self.events_kept
    }
}

/// Counts of one packet. Only packets holding at least one event are reported.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PacketStats {
    /// Start of the packet (us): `t0 + k * step_us`, with `t0` the stream's first timestamp;
    /// in per-call mode the first timestamp of the call.
    pub start_us: i64,
    pub counts: Counts,
}

/// Statistics of everything a chain has processed since it was built or reset.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FilterStats {
    pub total: Counts,
    /// Non-empty packets in time order.
    pub packets: Vec<PacketStats>,
}

/// One packet's counts while it is being filled.
#[derive(Clone, Debug)]
pub(crate) struct PacketAcc {
    pub index: i64,
    pub start_us: i64,
    pub counts: Counts,
}

/// Assigns events to packets and keeps their counts. The kernel reads `open_end` and calls
/// [`Packets::roll`] and [`Packets::flush`].
#[derive(Clone, Debug)]
pub(crate) struct Packets {
    pub step_us: Option<i64>,
    /// Packet origin: the first timestamp of the stream.
    pub t0: Option<i64>,
    pub done: Vec<PacketAcc>,
    pub open_index: i64,
    pub open_start: i64,
    /// Exclusive end (us) of the open packet; `i64::MIN` when none is open.
    pub open_end: i64,
    pub open: Counts,
}

/// What [`Packets::restore`] needs to undo a call: processing only appends to `done` and
/// changes the open packet.
#[derive(Clone, Debug)]
pub(crate) struct PacketsMark {
    t0: Option<i64>,
    done: usize,
    open_index: i64,
    open_start: i64,
    open_end: i64,
    open: Counts,
}

impl Packets {
    pub fn new(step_us: Option<i64>) -> Self {
        Self {
            step_us,
            t0: None,
            done: Vec::new(),
            open_index: 0,
            open_start: 0,
            open_end: i64::MIN,
            open: Counts::default(),
        }
    }

    /// An empty accumulator on the same clock, for a piece of the stream processed apart.
    pub fn detached(&self) -> Self {
        let mut p = Self::new(self.step_us);
        p.t0 = self.t0;
        if self.step_us.is_none() {
            // per-call mode: the piece belongs to the call's one packet
            p.open_index = self.open_index;
            p.open_start = self.open_start;
            p.open_end = i64::MAX;
        }
        p
    }

    pub fn mark(&self) -> PacketsMark {
        PacketsMark {
            t0: self.t0,
            done: self.done.len(),
            open_index: self.open_index,
            open_start: self.open_start,
            open_end: self.open_end,
            open: self.open.clone(),
        }
    }

    pub fn restore(&mut self, mark: PacketsMark) {
        self.t0 = mark.t0;
        self.done.truncate(mark.done);
        self.open_index = mark.open_index;
        self.open_start = mark.open_start;
        self.open_end = mark.open_end;
        self.open = mark.open;
    }

    fn is_open(&self) -> bool {
        self.open_end != i64::MIN
    }

    /// Index of the packet holding time `t` (us).
    pub fn index_of(&self, t: i64) -> i64 {
        match (self.step_us, self.t0) {
            (Some(us), Some(t0)) => t.saturating_sub(t0).div_euclid(us),
            _ => self.open_index,
        }
    }

    /// Add the kernel's registers to the open packet (taken by value, so the kernel's copy
    /// never has its address taken and stays in registers).
    #[inline]
    pub fn flush(&mut self, lanes: Lanes) {
        self.open.add_lanes(&lanes);
    }

    /// Open the packet holding `t`, closing the current one. Called by the kernel when
    /// `t >= open_end`, after a flush.
    #[cold]
    pub fn roll(&mut self, t: i64) {
        if self.step_us.is_none() && self.is_open() {
            return; // per-call mode: only t == i64::MAX gets here, and it stays in the call's packet
        }
        let us = self.step_us.unwrap_or(i64::MAX);
        let t0 = *self.t0.get_or_insert(t);
        let index = self.index_of(t);
        self.close();
        self.open_index = index;
        self.open_start = t0.saturating_add(index.saturating_mul(us));
        self.open_end = self.open_start.saturating_add(us);
    }

    /// Start the packet of one call in per-call mode, at the call's first timestamp.
    pub fn start_call(&mut self, t: i64) {
        self.t0.get_or_insert(t);
        let index = if self.is_open() || !self.done.is_empty() { self.open_index + 1 } else { 0 };
        self.close();
        self.open_index = index;
        self.open_start = t;
        self.open_end = i64::MAX;
    }

    fn open_acc(&self) -> Option<PacketAcc> {
        self.is_open().then(|| PacketAcc {
            index: self.open_index,
            start_us: self.open_start,
            counts: self.open.clone(),
        })
    }

    /// Close the open packet (kept only if it holds events).
    pub fn close(&mut self) {
        if let Some(acc) = self.open_acc()
            && acc.counts.events_in > 0
        {
            self.done.push(acc);
        }
        self.open_end = i64::MIN;
        self.open = Counts::default();
    }

    /// Move one event of the packet holding `t` from pattern `from` to pattern `to`.
    pub fn repattern(&mut self, t: i64, from: u8, to: u8) {
        let index = self.index_of(t);
        let counts = if self.is_open() && index == self.open_index {
            &mut self.open
        } else {
            let k = self.done.partition_point(|a| a.index < index);
            &mut self.done[k].counts
        };
        counts.repattern(from, to);
    }

    /// Append the packets of a later piece of the stream processed apart (see [`Self::detached`]).
    pub fn append(&mut self, later: Packets) {
        let open = later.open_acc();
        let end = later.open_end;
        for acc in later.done.into_iter().chain(open) {
            if self.is_open() && acc.index == self.open_index {
                self.open.add(&acc.counts);
            } else {
                self.close();
                self.open_index = acc.index;
                self.open_start = acc.start_us;
                self.open_end = self.step_us.map_or(i64::MAX, |us| acc.start_us.saturating_add(us));
                self.open = acc.counts;
            }
        }
        // Keep the later piece's view of whether its last packet is still open.
        if end == i64::MIN {
            self.close();
        }
    }

    /// The statistics so far: closed packets plus the open one.
    pub fn stats(&self) -> FilterStats {
        let mut out = FilterStats::default();
        for acc in self.done.iter().chain(self.open_acc().as_ref()) {
            if acc.counts.events_in == 0 {
                continue;
            }
            out.total.add(&acc.counts);
            out.packets.push(PacketStats { start_us: acc.start_us, counts: acc.counts.clone() });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_count_patterns_and_add_up() {
        let mut lanes = Lanes::default();
        let patterns = [0u8, 0, 0, 0, 0, 0b00011, 0b00011, 0b01010, 0b01010, 0b01010, 0b00100, 0b11111];
        for p in patterns {
            lanes.add(p);
        }
        lanes.events = patterns.len() as u64;
        assert_eq!(lanes.kept(), 5);
        let mut c = Counts::default();
        c.add_lanes(&lanes);
        assert_eq!(c.events_in, 12);
        assert_eq!(c.events_kept, 5);
        assert_eq!(c.first_removed, [3, 3, 1, 0, 0]);
        assert_eq!(c.alone_removed, [3, 6, 2, 4, 1]);
        c.repattern(0b00011, 0);
        assert_eq!((c.events_kept, c.first_removed[0], c.alone_removed[1]), (6, 2, 5));
    }

    #[test]
    fn lanes_hold_their_capacity() {
        let mut lanes = Lanes::default();
        for _ in 0..LANE_CAPACITY {
            lanes.add(0b11111);
        }
        lanes.events = LANE_CAPACITY as u64;
        let mut c = Counts::default();
        c.add_lanes(&lanes);
        assert_eq!(c.alone_removed, [LANE_CAPACITY as u64; 5]);
        assert_eq!(c.first_removed, [LANE_CAPACITY as u64, 0, 0, 0, 0]);
    }

    #[test]
    fn packets_roll_on_a_fixed_clock() {
        let mut p = Packets::new(Some(10));
        let mut lanes = Lanes::default();
        p.roll(5); // t0 = 5, packet [5, 15)
        lanes.add(0);
        lanes.events = 1;
        p.flush(lanes);
        assert_eq!(p.open_end, 15);
        p.roll(40); // packet 3: [35, 45)
        lanes = Lanes::default();
        lanes.add(1);
        lanes.events = 1;
        p.flush(lanes);
        let s = p.stats();
        assert_eq!(s.packets.iter().map(|q| q.start_us).collect::<Vec<_>>(), vec![5, 35]);
        assert_eq!((s.total.events_in, s.total.events_kept), (2, 1));
    }
}
