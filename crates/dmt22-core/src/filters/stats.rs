//! Filter statistics: events in, kept, removed by each filter (first remover in table order, and
//! alone), overall and per packet.
//!
//! The kernel only counts removal *patterns*: a 5-bit set of the enabled filters whose test
//! removes the event, one histogram of 32 counters per packet. Every reported count derives from
//! it, so the hot loop does one increment per event and counts always add up.

use super::config::FILTERS;

/// Number of distinct removal patterns (5 filters).
pub(crate) const PATTERNS: usize = 32;

/// Counts of removal patterns.
pub(crate) type Histogram = [u64; PATTERNS];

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
    pub(crate) fn from_histogram(h: &Histogram) -> Self {
        let mut c = Counts::default();
        for (pattern, &n) in h.iter().enumerate() {
            c.events_in += n;
            if pattern == 0 {
                c.events_kept += n;
                continue;
            }
            c.first_removed[pattern.trailing_zeros() as usize] += n;
            for f in FILTERS {
                if pattern & (1 << f as usize) != 0 {
                    c.alone_removed[f as usize] += n;
                }
            }
        }
        c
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
    /// Start of the packet (us): `t0 + k * packet_us`, with `t0` the stream's first timestamp;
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

/// One packet's histogram while it is being filled.
#[derive(Clone, Debug)]
pub(crate) struct PacketAcc {
    pub index: i64,
    pub start_us: i64,
    pub hist: Histogram,
}

/// Assigns events to packets and keeps their histograms. The kernel touches only `open_hist`
/// (two interleaved copies, so runs of equal patterns do not serialise on one counter) and
/// `open_end`.
#[derive(Clone, Debug)]
pub(crate) struct Packets {
    pub packet_us: Option<i64>,
    /// Packet origin: the first timestamp of the stream.
    pub t0: Option<i64>,
    pub done: Vec<PacketAcc>,
    pub open_index: i64,
    pub open_start: i64,
    /// Exclusive end (us) of the open packet; `i64::MIN` when none is open.
    pub open_end: i64,
    pub open_hist: [Histogram; 2],
}

impl Packets {
    pub fn new(packet_us: Option<i64>) -> Self {
        Self {
            packet_us,
            t0: None,
            done: Vec::new(),
            open_index: 0,
            open_start: 0,
            open_end: i64::MIN,
            open_hist: [[0; PATTERNS]; 2],
        }
    }

    /// An empty accumulator on the same clock, for a piece of the stream processed apart.
    pub fn detached(&self) -> Self {
        let mut p = Self::new(self.packet_us);
        p.t0 = self.t0;
        if self.packet_us.is_none() {
            // per-call mode: the piece belongs to the call's one packet
            p.open_index = self.open_index;
            p.open_start = self.open_start;
            p.open_end = i64::MAX;
        }
        p
    }

    fn is_open(&self) -> bool {
        self.open_end != i64::MIN
    }

    /// Index of the packet holding time `t` (us).
    pub fn index_of(&self, t: i64) -> i64 {
        match (self.packet_us, self.t0) {
            (Some(us), Some(t0)) => t.saturating_sub(t0).div_euclid(us),
            _ => self.open_index,
        }
    }

    /// Open the packet holding `t`, closing the current one. Called by the kernel when
    /// `t >= open_end`; never in per-call mode (its packet ends at `i64::MAX`).
    #[cold]
    pub fn roll(&mut self, t: i64) {
        if self.packet_us.is_none() && self.is_open() {
            return; // per-call mode: only t == i64::MAX gets here, and it stays in the call's packet
        }
        let us = self.packet_us.unwrap_or(i64::MAX);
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
        if !self.is_open() {
            return None;
        }
        let mut hist = self.open_hist[0];
        for (h, o) in hist.iter_mut().zip(self.open_hist[1].iter()) {
            *h += o;
        }
        Some(PacketAcc { index: self.open_index, start_us: self.open_start, hist })
    }

    /// Close the open packet (kept only if it holds events).
    pub fn close(&mut self) {
        if let Some(acc) = self.open_acc()
            && acc.hist.iter().any(|&n| n > 0)
        {
            self.done.push(acc);
        }
        self.open_end = i64::MIN;
        self.open_hist = [[0; PATTERNS]; 2];
    }

    /// Move one event of the packet holding `t` from pattern `from` to pattern `to`.
    pub fn repattern(&mut self, t: i64, from: u8, to: u8) {
        let index = self.index_of(t);
        let hist = if self.is_open() && index == self.open_index {
            &mut self.open_hist[0]
        } else {
            let k = self.done.partition_point(|a| a.index < index);
            &mut self.done[k].hist
        };
        hist[from as usize] -= 1;
        hist[to as usize] += 1;
    }

    /// Append the packets of a later piece of the stream processed apart (see [`Self::detached`]).
    pub fn append(&mut self, later: Packets) {
        let open = later.open_acc();
        let end = later.open_end;
        for acc in later.done.into_iter().chain(open) {
            if self.is_open() && acc.index == self.open_index {
                for (h, o) in self.open_hist[0].iter_mut().zip(acc.hist.iter()) {
                    *h += o;
                }
            } else {
                self.close();
                self.open_index = acc.index;
                self.open_start = acc.start_us;
                self.open_end = self.packet_us.map_or(i64::MAX, |us| acc.start_us.saturating_add(us));
                self.open_hist = [acc.hist, [0; PATTERNS]];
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
            let counts = Counts::from_histogram(&acc.hist);
            if counts.events_in == 0 {
                continue;
            }
            out.total.add(&counts);
            out.packets.push(PacketStats { start_us: acc.start_us, counts });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_from_patterns_add_up() {
        let mut h = [0u64; PATTERNS];
        h[0] = 5; // kept
        h[0b00011] = 2; // first event (also background activity)
        h[0b01010] = 3; // background activity first, refractory too
        h[0b00100] = 1; // hot pixel
        let c = Counts::from_histogram(&h);
        assert_eq!(c.events_in, 11);
        assert_eq!(c.events_kept, 5);
        assert_eq!(c.first_removed, [2, 3, 1, 0, 0]);
        assert_eq!(c.alone_removed, [2, 5, 1, 3, 0]);
        assert_eq!(c.events_kept + c.first_removed.iter().sum::<u64>(), c.events_in);
    }

    #[test]
    fn packets_roll_on_a_fixed_clock() {
        let mut p = Packets::new(Some(10));
        p.roll(5); // t0 = 5, packet [5, 15)
        p.open_hist[0][0] += 1;
        assert_eq!(p.open_end, 15);
        p.roll(40); // packet 3: [35, 45)
        p.open_hist[1][1] += 1;
        let s = p.stats();
        assert_eq!(s.packets.iter().map(|q| q.start_us).collect::<Vec<_>>(), vec![5, 35]);
        assert_eq!(s.total.events_in, 2);
    }
}
