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
//! clock restarted too). Whatever its sequence number, a datagram whose events would move the
//! clock by more than [`MAX_JUMP_US`] (a pause, forward, or any step back) is held, not decoded,
//! until the datagrams after it confirm the new time: [`RESYNC_AGREE`] in a row, each starting
//! within [`MAX_JUMP_US`] after the one before it ends, and then all of them are decoded (a
//! camera that went quiet and resumed, counted as `jumps`); a datagram that continues the
//! clock as it was drops the held ones instead (counted as `unconfirmed`). So one forged
//! datagram can neither make every later datagram look late nor move the clock, in sequence
//! or not. A datagram with such a jump between two of its own events (the first datagram of a
//! run included) is dropped whole (`unconfirmed`): the datagrams after it could confirm only
//! where it ends, never the jump inside it. A jump confirmed before any datagram went on from
//! the clock the first one set (a forged first datagram of one event) is taken as a reset:
//! time goes on from the first datagram's last event. So every datagram lands in one count:
//! `datagrams`, `reordered`, `unsynced`, `malformed`, `unconfirmed`, or still held. A
//! datagram whose length is not 4 + 8 k bytes is malformed and dropped; a confirmed timestamp
//! that decreases (not a 32-bit wrap) is jAER resetting its timestamps: time continues from
//! the last event.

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
    /// Time jumps of more than [`MAX_JUMP_US`] (a pause, a step back) that the datagrams after
    /// them confirmed: the clock moved there.
    pub jumps: u64,
    /// Datagrams that would have moved the clock by more than [`MAX_JUMP_US`] and that the
    /// datagrams after them did not confirm, dropped; also any datagram with such a jump
    /// between two of its own events (the first one included), which none can confirm.
    pub unconfirmed: u64,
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
    resets,
    jumps,
    unconfirmed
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
    /// Datagrams (their records) that jump the clock, held until the stream confirms them: at
    /// most [`RESYNC_AGREE`] - 1, each continuing the one before.
    held: Vec<Vec<u8>>,
    /// A datagram went on from the clock the first one set (or confirmed a jump): until then a
    /// confirmed jump is taken as a reset, so a forged first datagram moves no clock.
    anchored: bool,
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

/// Most time (us) one datagram may move the clock, from the last event decoded to its own
/// last, without the datagrams after it confirming the jump: a step back counts as a jump.
pub const MAX_JUMP_US: u64 = RESYNC_TIME_US as u64;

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
            held: Vec::new(),
            anchored: false,
            counts: UdpCounts::default(),
        }
    }

    pub fn chip(&self) -> &Chip {
        &self.chip
    }

    pub fn counts(&self) -> UdpCounts {
        self.counts
    }

    /// Datagrams held for now: they jump the clock and wait for the stream to confirm them.
    pub fn held(&self) -> usize {
        self.held.len()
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
        let before = out.x.len();
        self.gate(&datagram[header..], out);
        out.x.len() - before
    }

    /// Decode `records` now, or hold them while they jump the clock (see the module notes).
    fn gate(&mut self, records: &[u8], out: &mut OwnedEvents) {
        if self.jumps_inside(records) {
            // the datagrams after it can confirm only where it ends, never its own jump: it
            // neither confirms nor breaks a wait, and it cannot set the first clock
            self.counts.unconfirmed += 1;
            return;
        }
        let Some(prev) = self.clock.prev else {
            return self.emit(records, out, false); // the first events set the clock
        };
        let Some((jump, _)) = self.advance(Some(prev), records) else {
            return self.emit(records, out, false); // no event: moves nothing, confirms nothing
        };
        if jump <= MAX_JUMP_US {
            // the clock as it was goes on: whatever was held is not confirmed
            self.counts.unconfirmed += self.held.len() as u64;
            self.held.clear();
            self.anchored = true;
            return self.emit(records, out, false);
        }
        let end = self.held.last().and_then(|h| self.advance(None, h)).map(|(_, end)| end);
        if end.is_none_or(|end| self.advance(Some(end), records).is_none_or(|(a, _)| a > MAX_JUMP_US)) {
            // a jump of its own: it starts a new wait
            self.counts.unconfirmed += self.held.len() as u64;
            self.held.clear();
        }
        self.held.push(records.to_vec());
        if self.held.len() >= RESYNC_AGREE as usize {
            self.counts.jumps += 1;
            // over a start nothing went on from (perhaps forged), the jump is a reset
            let mut rebase = !std::mem::replace(&mut self.anchored, true);
            for h in std::mem::take(&mut self.held) {
                self.emit(&h, out, std::mem::take(&mut rebase));
            }
        }
    }

    /// The time (us) `records` move the clock from `from` (None: from their first event), each
    /// event's step taken forward modulo 2^32 as the sender's counter runs (a step back is
    /// nearly 2^32), and their last raw timestamp; None without a polarity event on the sensor.
    fn advance(&self, from: Option<u32>, records: &[u8]) -> Option<(u64, u32)> {
        let (mut at, mut total, mut any) = (from, 0u64, false);
        for rec in records.chunks_exact(RECORD) {
            let Address::Polarity { x, y, .. } = self.chip.decode(self.word(&rec[..4])) else { continue };
            if x >= self.chip.width || y >= self.chip.height {
                continue;
            }
            let ts = self.word(&rec[4..]);
            total += u64::from(ts.wrapping_sub(at.unwrap_or(ts)));
            (at, any) = (Some(ts), true);
        }
        at.filter(|_| any).map(|end| (total, end))
    }

    /// True when two polarity events of `records` on the sensor, one after the other, are
    /// more than [`MAX_JUMP_US`] apart (a step taken forward modulo 2^32, as in `advance`).
    fn jumps_inside(&self, records: &[u8]) -> bool {
        let mut at: Option<u32> = None;
        for rec in records.chunks_exact(RECORD) {
            let Address::Polarity { x, y, .. } = self.chip.decode(self.word(&rec[..4])) else { continue };
            if x >= self.chip.width || y >= self.chip.height {
                continue;
            }
            let ts = self.word(&rec[4..]);
            if at.is_some_and(|a| u64::from(ts.wrapping_sub(a)) > MAX_JUMP_US) {
                return true;
            }
            at = Some(ts);
        }
        false
    }

    /// Decode `records` (one datagram's, sequence number checked), appending its events;
    /// `rebase`: its first event continues from the last one's time, whatever its timestamp
    /// (counted as a reset).
    fn emit(&mut self, records: &[u8], out: &mut OwnedEvents, mut rebase: bool) {
        self.counts.datagrams += 1;
        let before = out.x.len();
        for rec in records.chunks_exact(RECORD) {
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
                _ if std::mem::take(&mut rebase) => {
                    self.clock.high = self.last_t - i64::from(ts);
                    self.counts.resets += 1;
                }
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
        self.counts.events += (out.x.len() - before) as u64;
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
        // a reset to 100 us, confirmed by the datagrams after it
        let r = events(2 * RESYNC_AGREE as usize, 100);
        grams.extend(encode(&chip, &r.x, &r.y, &r.t, &r.p, 2, 2, None).unwrap());
        let mut d = UdpDecoder::new(chip, true, false);
        let out = decode_all(&mut d, &grams);
        assert_eq!(d.counts().wraps, 1);
        assert_eq!((d.counts().resets, d.counts().jumps, d.counts().unconfirmed), (1, 1, 0));
        assert_eq!(out.t[..4], e.t[..]);
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(out.t[5] - out.t[4], 10);
    }

    /// `n` datagrams of 10 events 1 ms apart from `t0` (us), numbered from `seq`.
    fn stream(n: usize, t0: i64, seq: u32) -> (Vec<Vec<u8>>, Vec<i64>) {
        let e = events(10 * n, 0);
        let t: Vec<i64> = (0..10 * n as i64).map(|i| t0 + i * 100).collect();
        (encode(&Chip::davis240c(), &e.x, &e.y, &t, &e.p, 10, seq, None).unwrap(), t)
    }

    #[test]
    fn one_forged_datagram_in_sequence_moves_no_time() {
        let (grams, t) = stream(100, 2_000_000, 1); // late enough that 1 s back is a time jAER holds
        let e = events(2, 0);
        // the next sequence number, and events 35.8 minutes ahead, 1 s back, or one event
        // in time followed by one 35.8 minutes ahead in the same datagram
        let ahead = [i64::from(i32::MAX); 2];
        let back = [t[499] - 1_000_000 - 1; 2];
        let inside = [t[499] + 1, i64::from(i32::MAX)];
        for forged_t in [ahead, back, inside] {
            let forged =
                encode(&Chip::davis240c(), &e.x, &e.y, &forged_t, &e.p, 2, 51, None).unwrap().remove(0);
            // the genuine datagrams after it go on with the numbers after the forged one
            let mut sent = grams[..50].to_vec();
            sent.push(forged);
            sent.extend(stream(50, t[500], 52).0);
            let mut d = UdpDecoder::new(Chip::davis240c(), true, false);
            let out = decode_all(&mut d, &sent);
            let c = d.counts();
            assert_eq!((c.unconfirmed, c.jumps, c.resets, c.wraps, c.datagrams), (1, 0, 0, 0, 100));
            assert_eq!(out.t, t);
            assert_eq!(d.held(), 0);
        }
        // forged datagrams that never agree with each other: each dropped in turn
        let mut sent = grams[..50].to_vec();
        for k in 0..5u32 {
            let far = [i64::from(k) * 100_000_000 + 50_000_000; 2];
            sent.push(encode(&Chip::davis240c(), &e.x, &e.y, &far, &e.p, 2, 51 + k, None).unwrap().remove(0));
        }
        sent.extend(stream(50, t[500], 56).0);
        let mut d = UdpDecoder::new(Chip::davis240c(), true, false);
        let out = decode_all(&mut d, &sent);
        assert_eq!((d.counts().unconfirmed, d.counts().jumps), (5, 0));
        assert_eq!(out.t, t);
    }

    #[test]
    fn a_forged_first_datagram_with_a_jump_inside_moves_no_time() {
        // events at 5 us and 36 minutes on, as the first datagram of a run (numbered 1, or
        // without numbers), then the genuine stream from 300 us (numbered 2..)
        let e = events(2, 0);
        let forged = encode(&Chip::davis240c(), &e.x, &e.y, &[5, 2_160_000_000], &e.p, 2, 1, None).unwrap();
        let (grams, t) = stream(200, 300, 2);
        for numbered in [true, false] {
            let skip = if numbered { 0 } else { 4 };
            let sent: Vec<Vec<u8>> = forged.iter().chain(&grams).map(|g| g[skip..].to_vec()).collect();
            let mut d = UdpDecoder::new(Chip::davis240c(), numbered, false);
            let out = decode_all(&mut d, &sent);
            let c = d.counts();
            assert_eq!((c.unconfirmed, c.jumps, c.wraps, c.resets, c.datagrams), (1, 0, 0, 0, 200));
            // every datagram in one count, every record of a decoded one in one count
            assert_eq!(c.datagrams + c.unconfirmed + c.reordered + c.unsynced + c.malformed, 201);
            assert_eq!(c.events + c.skipped + c.out_of_range, 10 * 200);
            assert_eq!(out.t, t);
        }
        // a jump back inside the first datagram: dropped the same
        let mut forged = forged[0].clone();
        forged[8..12].copy_from_slice(&2_160_000_000u32.to_be_bytes());
        forged[16..20].copy_from_slice(&5u32.to_be_bytes());
        let mut d = UdpDecoder::new(Chip::davis240c(), true, false);
        let out = decode_all(&mut d, &[vec![forged], grams.clone()].concat());
        assert_eq!((d.counts().unconfirmed, d.counts().wraps, d.counts().jumps), (1, 0, 0));
        assert_eq!(out.t, t);
        // one forged event first, far ahead or behind: the genuine stream after it is a jump
        // confirmed over a start nothing went on from, taken as a reset (no clock moved)
        for (far, t0) in [(2_160_000_000, 300), (5, 600_000_000)] {
            let one =
                encode(&Chip::davis240c(), &e.x[..1], &e.y[..1], &[far], &e.p[..1], 1, 1, None).unwrap();
            let (genuine, t) = stream(200, t0, 2);
            let mut d = UdpDecoder::new(Chip::davis240c(), true, false);
            let out = decode_all(&mut d, &[one, genuine].concat());
            let c = d.counts();
            assert_eq!((c.datagrams, c.jumps, c.resets, c.wraps, c.unconfirmed), (201, 1, 1, 0, 0));
            let moved: Vec<i64> = out.t[1..].iter().map(|v| v - far).collect();
            assert_eq!(moved, t.iter().map(|v| v - t0).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_long_pause_is_followed_once_confirmed() {
        // a camera quiet for 10 minutes resumes with the next sequence numbers
        let (before, t0) = stream(20, 1000, 1);
        let (after, t1) = stream(20, 600_000_000, 21);
        let mut d = UdpDecoder::new(Chip::davis240c(), true, false);
        let mut out = OwnedEvents::with_capacity(0);
        for g in &before {
            d.decode(g, &mut out);
        }
        // the first datagrams after the pause wait for the ones after them, then all are decoded
        for (k, g) in after[..RESYNC_AGREE as usize].iter().enumerate() {
            let n = d.decode(g, &mut out);
            let last = k + 1 == RESYNC_AGREE as usize;
            assert_eq!((n, d.held()), if last { (10 * RESYNC_AGREE as usize, 0) } else { (0, k + 1) });
        }
        for g in &after[RESYNC_AGREE as usize..] {
            d.decode(g, &mut out);
        }
        let c = d.counts();
        assert_eq!((c.jumps, c.unconfirmed, c.resets, c.lost, c.datagrams), (1, 0, 0, 0, 40));
        let all = [t0, t1].concat();
        assert_eq!(out.t, all);
        // without sequence numbers, and with empty datagrams between: they neither confirm
        // nor break the wait
        let mut d = UdpDecoder::new(Chip::davis240c(), false, false);
        let mut sent = Vec::new();
        for g in before.iter().chain(&after) {
            sent.push(g[4..].to_vec());
            sent.push(Vec::new());
        }
        let out = decode_all(&mut d, &sent);
        assert_eq!((out.t, d.counts().jumps), (all, 1));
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
