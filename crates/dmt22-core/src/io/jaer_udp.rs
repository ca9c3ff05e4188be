//! jAER's live UDP event stream (its `AEUnicastOutput`, "File > Remote > Enable unicast
//! output"): each datagram is a sequence number followed by address / timestamp pairs, the
//! addresses in the chip's raw layout (the same records as AEDAT 2.0).
//!
//! Assumes jAER's defaults for that output: sequence numbers on, address first, 4-byte
//! addresses and timestamps, big-endian ("swap bytes" off; `little_endian` for on), timestamps
//! on with multiplier 1 (us). Network faults are counted, never errors: a datagram with a
//! sequence number after a gap counts the missing ones as lost; one older than the last
//! (reordered or duplicated) arrives too late for a time-ordered stream and is dropped. One
//! more than [`RESYNC_WINDOW`] datagrams away either way (a sender restart, or a forged
//! number) is dropped (counted as `unsynced`) unless it agrees with the stream: the sequence
//! restarts there (counted as `resync`) when its first timestamp lies within
//! [`RESYNC_TIME_US`] after the last one (a restart that keeps its clock), or when
//! [`RESYNC_AGREE`] such datagrams in a row continue each other's numbers (a restart whose
//! clock restarted too). So one forged datagram can neither make every later datagram look
//! late nor move the clock; a datagram whose length is not 4 + 8 k bytes is malformed and dropped; a timestamp that
//! decreases (not a 32-bit wrap) is jAER resetting its timestamps: time continues from the last
//! event.

use super::chip::{Address, Chip};
use super::wrap32::{Clock, Step, check_times};
use crate::error::Result;
use crate::events::OwnedEvents;

/// What a decoder has seen so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UdpCounts {
    /// Datagrams decoded.
    pub datagrams: u64,
    /// Polarity events decoded.
    pub events: u64,
    /// Records that are not polarity events (APS, IMU, external input), skipped.
    pub skipped: u64,
    /// Datagrams missing from the sequence numbers.
    pub lost: u64,
    /// Datagrams older than one already decoded (reordered or duplicated), dropped.
    pub reordered: u64,
    /// Sequence jumps of more than [`RESYNC_WINDOW`] datagrams that the stream agreed with:
    /// the sequence restarts there.
    pub resync: u64,
    /// Datagrams more than [`RESYNC_WINDOW`] off the sequence that the stream did not (yet)
    /// agree with, dropped.
    pub unsynced: u64,
    /// Datagrams of a length that is not 4 + 8 k bytes, dropped.
    pub malformed: u64,
    /// Events with coordinates outside the sensor, dropped.
    pub out_of_range: u64,
    /// Timestamp wraps (every 2^32 us) unwrapped.
    pub wraps: u64,
    /// Timestamp resets (a decrease that is not a wrap), continued from the last event.
    pub resets: u64,
}

super::reader::named_counts!(UdpCounts {
    datagrams,
    events,
    skipped,
    lost,
    reordered,
    resync,
    unsynced,
    malformed,
    out_of_range,
    wraps,
    resets
});

/// Decodes jAER UDP datagrams into one time-ordered event stream.
#[derive(Clone, Debug)]
pub struct UdpDecoder {
    chip: Chip,
    sequence_numbers: bool,
    little_endian: bool,
    next_seq: Option<u32>,
    /// Out-of-window datagrams in a row that continue each other: the next number they
    /// expect, and how many there were.
    candidate: Option<(u32, u32)>,
    /// Unwraps the raw timestamps; its `high` counts the wraps and resets so far.
    clock: Clock,
    last_t: i64,
    counts: UdpCounts,
}

/// Datagrams a sequence number may be ahead (lost in between) or behind (reordered) before
/// the decoder takes it as a new start instead: a few seconds of jAER's output.
pub const RESYNC_WINDOW: i64 = 4096;

/// Out-of-window datagrams in a row, each within [`RESYNC_WINDOW`] after the one before, that
/// restart the sequence: a forger must send as many, numbered in order.
pub const RESYNC_AGREE: u32 = 3;

/// An out-of-window datagram whose first timestamp lies at most this far (us) after the last
/// one restarts the sequence at once: its clock agrees with the stream's.
pub const RESYNC_TIME_US: u32 = 1_000_000;

const HEADER: usize = 4;
const RECORD: usize = 8;

impl UdpDecoder {
    pub fn new(chip: Chip, sequence_numbers: bool, little_endian: bool) -> Self {
        Self {
            chip,
            sequence_numbers,
            little_endian,
            next_seq: None,
            candidate: None,
            clock: Clock::default(),
            last_t: i64::MIN,
            counts: UdpCounts::default(),
        }
    }

    pub fn chip(&self) -> &Chip {
        &self.chip
    }

    pub fn counts(&self) -> UdpCounts {
        self.counts
    }

    fn word(&self, b: &[u8]) -> u32 {
        let w = [b[0], b[1], b[2], b[3]];
        if self.little_endian { u32::from_le_bytes(w) } else { u32::from_be_bytes(w) }
    }

    /// Decode one datagram, appending its events to `out`; returns how many it added.
    pub fn decode(&mut self, datagram: &[u8], out: &mut OwnedEvents) -> usize {
        let header = if self.sequence_numbers { HEADER } else { 0 };
        if datagram.len() < header || !(datagram.len() - header).is_multiple_of(RECORD) {
            self.counts.malformed += 1;
            return 0;
        }
        if self.sequence_numbers {
            let seq = self.word(datagram);
            let after = if seq >= i32::MAX as u32 { 0 } else { seq + 1 };
            if let Some(next) = self.next_seq {
                let ahead = distance(next, seq);
                if ahead.abs() > RESYNC_WINDOW {
                    let agreed = match self.candidate {
                        Some((expect, n)) if (0..=RESYNC_WINDOW).contains(&distance(expect, seq)) => n + 1,
                        _ => 1,
                    };
                    if agreed < RESYNC_AGREE && !self.close_in_time(&datagram[header..]) {
                        self.candidate = Some((after, agreed));
                        self.counts.unsynced += 1;
                        return 0;
                    }
                    self.counts.resync += 1;
                } else if ahead < 0 {
                    self.counts.reordered += 1;
                    return 0;
                } else {
                    self.counts.lost += ahead as u64;
                }
            }
            self.candidate = None;
            self.next_seq = Some(after);
        }
        self.counts.datagrams += 1;
        let before = out.x.len();
        for rec in datagram[header..].chunks_exact(RECORD) {
            let (a, ts) = (self.word(&rec[..4]), self.word(&rec[4..]));
            let Address::Polarity { x, y, on } = self.chip.decode(a) else {
                self.counts.skipped += 1;
                continue;
            };
            if x >= self.chip.width || y >= self.chip.height {
                self.counts.out_of_range += 1;
                continue;
            }
            match self.clock.take(ts) {
                Step::Forward => {}
                Step::Wrap => self.counts.wraps += 1,
                Step::Back(_) => {
                    // a reset: continue from the last event's time
                    self.clock.high = self.last_t - i64::from(ts);
                    self.counts.resets += 1;
                }
            }
            let t = self.clock.t(ts).max(self.last_t);
            self.last_t = t;
            out.x.push(x);
            out.y.push(y);
            out.t.push(t);
            out.p.push(on);
        }
        let added = out.x.len() - before;
        self.counts.events += added as u64;
        added
    }
}

impl UdpDecoder {
    /// True when the first polarity event of `records` lies within [`RESYNC_TIME_US`] after
    /// the last timestamp taken (modulo 2^32, as the sender's counter runs).
    fn close_in_time(&self, records: &[u8]) -> bool {
        let Some(prev) = self.clock.prev else { return false };
        records
            .chunks_exact(RECORD)
            .find(|rec| matches!(self.chip.decode(self.word(&rec[..4])), Address::Polarity { .. }))
            .is_some_and(|rec| self.word(&rec[4..]).wrapping_sub(prev) <= RESYNC_TIME_US)
    }
}

/// How far sequence number `seq` is ahead of `next` (negative: behind). jAER counts 1, 2, ...
/// i32::MAX, 0, 1, ...: distances modulo 2^31, the upper half taken as negative.
fn distance(next: u32, seq: u32) -> i64 {
    let m = 1i64 << 31;
    let d = (i64::from(seq) - i64::from(next)).rem_euclid(m);
    if d >= m / 2 { d - m } else { d }
}

/// Encode events as jAER datagrams of at most `max_events` each (a replay sender, tests),
/// numbering them from `first_seq`. Timestamps are sent modulo 2^32 us, as jAER does; times a
/// receiver would unwrap as other times (a negative time, a pause of 2^31 us or more across a
/// wrap, also from `last_t`, the last time already sent) are
/// [`crate::error::Error::NotWritable`] before
/// any datagram is made: the rule of the AEDAT 2.0 writer ([`check_times`]).
#[allow(clippy::too_many_arguments)]
pub fn encode(
    chip: &Chip,
    x: &[u16],
    y: &[u16],
    t: &[i64],
    p: &[bool],
    max_events: usize,
    first_seq: u32,
    last_t: Option<i64>,
) -> Result<Vec<Vec<u8>>> {
    check_times(t, last_t, "jAER's UDP stream", "shift the times (t - t[0])")?;
    let max_events = max_events.max(1);
    let mut out = Vec::new();
    let mut seq = first_seq;
    for start in (0..t.len()).step_by(max_events) {
        let end = (start + max_events).min(t.len());
        let mut d = Vec::with_capacity(HEADER + RECORD * (end - start));
        d.extend_from_slice(&seq.to_be_bytes());
        for i in start..end {
            d.extend_from_slice(&chip.encode(x[i], y[i], p[i]).to_be_bytes());
            d.extend_from_slice(&(t[i] as u32).to_be_bytes());
        }
        out.push(d);
        seq = if seq >= i32::MAX as u32 { 0 } else { seq + 1 };
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn events(n: usize, t0: i64) -> OwnedEvents {
        let mut e = OwnedEvents::with_capacity(n);
        for i in 0..n {
            e.x.push((i * 7 % 240) as u16);
            e.y.push((i * 3 % 180) as u16);
            e.t.push(t0 + i as i64 * 10);
            e.p.push(i % 3 == 0);
        }
        e
    }

    fn decode_all(d: &mut UdpDecoder, grams: &[Vec<u8>]) -> OwnedEvents {
        let mut out = OwnedEvents::with_capacity(0);
        for g in grams {
            d.decode(g, &mut out);
        }
        out
    }

    #[test]
    fn round_trip_loss_reorder_and_malformed() {
        let chip = Chip::davis240c();
        let e = events(1000, 5);
        let grams = encode(&chip, &e.x, &e.y, &e.t, &e.p, 100, 1, None).unwrap();
        assert_eq!(grams.len(), 10);
        let mut d = UdpDecoder::new(chip.clone(), true, false);
        let out = decode_all(&mut d, &grams);
        assert_eq!((out.x.clone(), out.t.clone(), out.p.clone()), (e.x.clone(), e.t.clone(), e.p.clone()));
        assert_eq!(d.counts().lost, 0);

        // lose datagram 3, deliver 5 before 4, add a broken one
        let mut d = UdpDecoder::new(chip, true, false);
        let order = [0, 1, 3, 5, 4, 6];
        let mut sent: Vec<Vec<u8>> = order.iter().map(|&i| grams[i].clone()).collect();
        sent.push(vec![0; 7]);
        let out = decode_all(&mut d, &sent);
        let c = d.counts();
        assert_eq!((c.lost, c.reordered, c.malformed, c.datagrams), (2, 1, 1, 5));
        assert_eq!(out.t.len(), 500);
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]));
    }

    #[test]
    fn a_forged_jump_is_dropped_and_moves_nothing() {
        let chip = Chip::davis240c();
        let e = events(600, 5);
        let grams = encode(&chip, &e.x, &e.y, &e.t, &e.p, 100, 1, None).unwrap();
        // a sequence number 2^30 ahead, with no events or with an event 36 minutes ahead
        let mut empty =
            encode(&chip, &e.x[..1], &e.y[..1], &e.t[..1], &e.p[..1], 1, 1 << 30, None).unwrap().remove(0);
        empty.truncate(4);
        let late = [5 + (36 * 60 * 1_000_000)];
        let far = encode(&chip, &e.x[..1], &e.y[..1], &late, &e.p[..1], 1, 1 << 30, None).unwrap().remove(0);
        for forged in [empty, far] {
            let mut sent = vec![grams[0].clone(), forged];
            sent.extend(grams[1..].iter().cloned());
            let mut d = UdpDecoder::new(chip.clone(), true, false);
            let out = decode_all(&mut d, &sent);
            let c = d.counts();
            assert_eq!((c.resync, c.unsynced, c.reordered, c.lost, c.datagrams), (0, 1, 0, 0, 6));
            assert_eq!(out.t, e.t);
        }
        // a gap within the window still counts as lost, not a resync
        let mut d = UdpDecoder::new(Chip::davis240c(), true, false);
        decode_all(&mut d, &[grams[0].clone(), grams[5].clone()]);
        assert_eq!((d.counts().lost, d.counts().resync), (4, 0));
    }

    #[test]
    fn a_restarted_sender_is_followed() {
        let chip = Chip::davis240c();
        let e = events(600, 5);
        let grams = encode(&chip, &e.x, &e.y, &e.t, &e.p, 100, 5000, None).unwrap();
        // restarted numbering from 1, its clock going on: followed at once
        let on =
            encode(&chip, &e.x, &e.y, &e.t.iter().map(|t| t + 6000).collect::<Vec<_>>(), &e.p, 100, 1, None)
                .unwrap();
        let mut d = UdpDecoder::new(chip.clone(), true, false);
        let out = decode_all(&mut d, &[&grams[..], &on[..]].concat());
        assert_eq!((d.counts().resync, d.counts().unsynced, out.t.len()), (1, 0, 1200));
        // restarted numbering and clock: followed after RESYNC_AGREE datagrams in a row
        let restarted = encode(&chip, &e.x, &e.y, &e.t, &e.p, 100, 1, None).unwrap();
        let mut d = UdpDecoder::new(chip, true, false);
        let out = decode_all(&mut d, &[&grams[..], &restarted[..]].concat());
        let c = d.counts();
        assert_eq!((c.resync, c.unsynced), (1, u64::from(RESYNC_AGREE) - 1));
        assert_eq!(out.t.len(), 1200 - 100 * (RESYNC_AGREE as usize - 1));
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]));
        // genuine datagrams between forged ones in order keep the stream where it is
        let mut d = UdpDecoder::new(Chip::davis240c(), true, false);
        let mut sent = Vec::new();
        for (k, g) in grams.iter().enumerate() {
            sent.push(g.clone());
            let mut forged = g.clone();
            forged[..4].copy_from_slice(&(1_000_000 + k as u32).to_be_bytes());
            forged[8..12].copy_from_slice(&u32::MAX.to_be_bytes());
            sent.push(forged);
        }
        let out = decode_all(&mut d, &sent);
        assert_eq!((d.counts().resync, d.counts().unsynced, out.t.clone()), (0, 6, e.t.clone()));
    }

    #[test]
    fn sequence_numbers_wrap_as_jaer_does() {
        let chip = Chip::davis240c();
        let e = events(3, 0);
        let mut d = UdpDecoder::new(chip.clone(), true, false);
        let grams = encode(&chip, &e.x, &e.y, &e.t, &e.p, 1, i32::MAX as u32 - 1, None).unwrap();
        decode_all(&mut d, &grams);
        assert_eq!((d.counts().lost, d.counts().reordered, d.counts().datagrams), (0, 0, 3));
    }

    #[test]
    fn wraps_and_resets_keep_time_increasing() {
        let chip = Chip::davis240c();
        let mut e = events(4, (1i64 << 32) - 15);
        e.t[3] = (1i64 << 32) + 1_000_000 - 40; // wraps
        let mut grams = encode(&chip, &e.x, &e.y, &e.t, &e.p, 4, 1, None).unwrap();
        let r = events(2, 100); // a reset to 100 us
        grams.extend(encode(&chip, &r.x, &r.y, &r.t, &r.p, 2, 2, None).unwrap());
        let mut d = UdpDecoder::new(chip, true, false);
        let out = decode_all(&mut d, &grams);
        assert_eq!(d.counts().wraps, 1);
        assert_eq!(d.counts().resets, 1);
        assert_eq!(out.t[..4], e.t[..]);
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(out.t[5] - out.t[4], 10);
    }

    #[test]
    fn times_a_receiver_would_unwrap_otherwise_are_refused() {
        let chip = Chip::davis240c();
        let e = events(2, 0);
        let at = |t: &[i64], last: Option<i64>| encode(&chip, &e.x, &e.y, t, &e.p, 10, 1, last);
        // a negative time, an 11-hour pause, a pause across a wrap after the last time sent
        let refused = [
            (vec![-5, 0], None, 0),
            (vec![0, 11 * 3_600_000_000], None, 1),
            (vec![(1 << 32) + 20, (1 << 32) + 21], Some(10), 0),
        ];
        for (t, last, index) in refused {
            let err = at(&t, last).unwrap_err();
            assert!(
                matches!(err, crate::error::Error::NotWritable { column: "t", index: i, .. } if i == index),
                "{err}"
            );
        }
        // a wrap under 2^31 us, and a long pause that does not wrap, are sent
        assert_eq!(at(&[(1 << 32) - 10, (1 << 32) + 5], None).unwrap().len(), 1);
        assert_eq!(at(&[0, (1 << 32) - 1], None).unwrap().len(), 1);
    }
}
