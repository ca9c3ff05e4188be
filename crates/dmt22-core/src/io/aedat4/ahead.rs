//! Whole reads of AEDAT 4 on two threads: a read-ahead thread reads the event stream's packets
//! and inflates most of them (LZ4 or zstd, most of a read's time), while this thread inflates
//! the rest, checks each packet and writes its events into the caller's columns, in file order.
//! The packets go over in batches of about 2 MiB inflated (one hand-over per packet cost as
//! much as it saved), and two batches of buffers go round, so at most two batches are read
//! ahead (a batch ends with the packet that passes 2 MiB; a packet expands to at most 256 MiB,
//! as in a sequential read). Packets that each inflate to near that limit are held about three
//! at a time, where a sequential read holds one: 776 MiB peak resident in the hostile case
//! `aedat4_read_ahead_of_bombs` (`tests/hostile_cases.py`, run under a 2 GiB address space).
//! When the columns have no room for the next packet, or a packet is bad, the packets already
//! read are kept in file order for the reads that follow
//! (`Decoder::ahead`): nothing is read twice or lost, and errors come in the order a
//! sequential read gives them. 1.34-1.53x dv-processing's batch decoding on a 2-core guest
//! (0.86-0.91x on one thread; docs/performance.md, sixth speed pass).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{TryRecvError, channel, sync_channel};

use super::{Decoder, Inflated, Source, append_events, bad_file, inflate, packet_events, write_events};
use crate::error::Result;
use crate::events::OwnedEvents;
use crate::filters::ColumnsOut;
use crate::io::chunks::{Block, tail};

/// A whole read reads ahead when this many bytes of packets are left, or more.
const AHEAD_BYTES: u64 = 4 << 20;
/// ... into columns with room for this many events, or more (the caller reads the whole rest).
const AHEAD_ROOM: usize = 1 << 16;
/// Inflated bytes handed over at a time.
const BATCH_BYTES: usize = 2 << 20;
/// Of every this many packets, the read-ahead thread leaves up to half for this thread to
/// inflate, as many as keep the two threads equally busy.
const RAW_OF: usize = 8;

/// A packet handed over: inflated, or left for this thread to inflate (its offset and bytes).
enum Handed {
    Inflated(Inflated),
    Raw(u64, Vec<u8>),
}

/// From how many bytes of packets left a whole read reads ahead: [`AHEAD_BYTES`], or never
/// on a machine with one core (asked once, when a file is opened).
pub(super) fn ahead_from() -> u64 {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores > 1 { AHEAD_BYTES } else { u64::MAX }
}

impl Decoder {
    /// Whether a read into columns with room for `room` events reads ahead on another thread.
    pub(super) fn reads_ahead(&self, room: usize) -> bool {
        self.ahead.is_empty()
            && room >= AHEAD_ROOM.min(self.ahead_from as usize)
            && self.end.saturating_sub(self.offset) >= self.ahead_from
    }

    /// The events of the packets that follow, into `out` from its start while they fit (a
    /// first packet that does not fit goes to `spill`), with a read-ahead thread inflating
    /// the packets after the one being written.
    pub(super) fn decode_ahead_into(
        &mut self,
        out: ColumnsOut<'_>,
        spill: &mut OwnedEvents,
    ) -> Result<Block> {
        let Decoder {
            file,
            path,
            header,
            chip,
            stream,
            offset,
            end,
            packet,
            inflated,
            last_t,
            counts,
            ahead,
            ..
        } = self;
        let compression = header.compression;
        let mut source =
            Source { file, path: path.as_str(), stream: *stream, offset, end: *end, packet, counts };
        let sensor = (chip.width, chip.height);
        // Packets go over in batches of about BATCH_BYTES inflated (handed over one by one,
        // dv-processing's small packets read slower than on one thread); two batches of buffers
        // go round. Of every RAW_OF packets the read-ahead thread leaves `raw` uninflated for
        // this thread, which takes more of them while it waits for batches and fewer while
        // batches wait for it.
        let (handed_tx, handed_rx) = sync_channel::<Vec<Result<Handed>>>(1);
        let (free_tx, free_rx) = channel::<Vec<Vec<u8>>>();
        for bufs in [vec![std::mem::take(inflated)], Vec::new()] {
            free_tx.send(bufs).expect("the receiver is here");
        }
        let raw = AtomicUsize::new(1);
        let mut out = out;
        let (mut written, mut spilled, mut failed) = (0, false, None);
        std::thread::scope(|scope| {
            let raw_share = &raw;
            scope.spawn(move || {
                let mut count = 0usize;
                while let Ok(mut bufs) = free_rx.recv() {
                    let (mut batch, mut bytes, mut last) = (Vec::new(), 0, false);
                    while bytes < BATCH_BYTES && !last {
                        let next = match source.read() {
                            Ok(Some(at)) if count % RAW_OF < raw_share.load(Ordering::Relaxed) => {
                                let fresh = bufs.pop().unwrap_or_default();
                                let packet = std::mem::replace(source.packet, fresh);
                                // An LZ4 packet inflates to about twice its size.
                                bytes += 2 * packet.len();
                                Ok(Handed::Raw(at, packet))
                            }
                            Ok(Some(at)) => {
                                let mut buf = bufs.pop().unwrap_or_default();
                                inflate(compression, source.packet, &mut buf)
                                    .map(|len| {
                                        bytes += len;
                                        Handed::Inflated(Inflated { at, buf, len })
                                    })
                                    .map_err(|why| source.bad(at, why))
                            }
                            Ok(None) => break,
                            Err(e) => Err(e),
                        };
                        count += 1;
                        last = next.is_err();
                        batch.push(next);
                    }
                    let end = last || bytes < BATCH_BYTES;
                    if batch.is_empty() || handed_tx.send(batch).is_err() || end {
                        break;
                    }
                }
            });
            // A packet left uninflated, inflated here into one of the buffers going back.
            let inflate_here = |handed: Result<Handed>, bufs: &mut Vec<Vec<u8>>| match handed? {
                Handed::Inflated(packet) => Ok(packet),
                Handed::Raw(at, packet) => {
                    let mut buf = bufs.pop().unwrap_or_default();
                    let len =
                        inflate(compression, &packet, &mut buf).map_err(|why| bad_file(path, at, why))?;
                    bufs.push(packet);
                    Ok(Inflated { at, buf, len })
                }
            };
            // Buffers go back while this thread writes; once it stops, the read-ahead thread
            // ends when it has used the buffers it holds, and what it sent is kept, in order.
            let mut free_tx = Some(free_tx);
            loop {
                let batch = match handed_rx.try_recv() {
                    Ok(batch) => {
                        let _ = raw.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |r| r.checked_sub(1));
                        batch
                    }
                    Err(TryRecvError::Empty) => {
                        let _ = raw.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |r| {
                            (r < RAW_OF / 2).then_some(r + 1)
                        });
                        match handed_rx.recv() {
                            Ok(batch) => batch,
                            Err(_) => break,
                        }
                    }
                    Err(TryRecvError::Disconnected) => break,
                };
                let mut bufs = Vec::with_capacity(batch.len());
                for next in batch {
                    if free_tx.is_none() {
                        ahead.push_back(inflate_here(next, &mut bufs));
                        continue;
                    }
                    let packet = match inflate_here(next, &mut bufs) {
                        Ok(packet) => packet,
                        Err(e) => {
                            (failed, free_tx) = (Some(e), None);
                            continue;
                        }
                    };
                    let mut probe = *last_t;
                    let events = match packet_events(&packet.buf[..packet.len], sensor, &mut probe) {
                        Ok(events) => events,
                        Err(why) => {
                            (failed, free_tx) = (Some(bad_file(path, packet.at, why)), None);
                            continue;
                        }
                    };
                    let n = events.len() / super::EVENT_BYTES;
                    if n <= out.x.len() - written {
                        write_events(events, tail(&mut out, written));
                        (written, *last_t) = (written + n, probe);
                        bufs.push(packet.buf);
                    } else if written == 0 {
                        // Not even the first packet fits: it goes to the spill, as one block.
                        if let Err(why) = append_events(events, spill) {
                            failed = Some(bad_file(path, packet.at, why));
                        } else {
                            (spilled, *last_t) = (true, probe);
                        }
                        free_tx = None;
                    } else {
                        ahead.push_back(Ok(packet));
                        free_tx = None;
                    }
                }
                if let Some(back) = &free_tx {
                    // The read-ahead thread has ended once its channel is gone: a send fails.
                    let _ = back.send(bufs);
                }
            }
        });
        if let Some(e) = failed {
            return Err(e);
        }
        // Packets are kept for later only once one has been written, so with none written and
        // none spilled the packets have ended.
        Ok(match (written, spilled) {
            (0, true) => Block::Spilled,
            (0, false) => Block::End,
            (n, _) => Block::Into(n),
        })
    }
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::super::{Reader, write};
    use crate::events::Events;
    use crate::filters::ColumnsOut;
    use crate::io::chip::{Chip, Layout};

    type Columns = (Vec<u16>, Vec<u16>, Vec<i64>, Vec<bool>);

    /// `n` events on a 240 x 180 sensor; those from `wide` on (if any) at x >= 200.
    fn stream(n: usize, wide: Option<usize>) -> Columns {
        let mut state = 7u64;
        let mut c: Columns = Default::default();
        for i in 0..n {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let x = (state % 200) as u16 + if wide.is_some_and(|w| i >= w) { 200 - 160 } else { 0 };
            c.0.push(x);
            c.1.push((state >> 20) as u16 % 180);
            c.2.push(i as i64 / 3);
            c.3.push(state >> 40 & 1 == 1);
        }
        c
    }

    /// A file written by this crate's writer, removed when dropped (a failed test too).
    struct Temp(PathBuf);

    impl Drop for Temp {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    fn file(name: &str, c: &Columns) -> Temp {
        let path = std::env::temp_dir().join(format!("dmt22-ahead-{}-{name}.aedat4", std::process::id()));
        write(&path, Events::new(&c.0, &c.1, &c.2, &c.3, 240, 180).unwrap(), "test").unwrap();
        Temp(path)
    }

    /// The file of [`stream`]`(250_000, None)` and its bytes.
    fn written(name: &str) -> (Temp, Vec<u8>) {
        let temp = file(name, &stream(250_000, None));
        let bytes = std::fs::read(&temp.0).unwrap();
        (temp, bytes)
    }

    /// A whole read by `read_into` calls with room for `room` events each, reading ahead from
    /// `ahead_from` bytes left; the events, and each call's error as text. `chip`: a sensor
    /// size that overrides the file's.
    fn read(path: &Path, ahead_from: u64, room: usize, chip: Option<Chip>) -> (Columns, Vec<String>, u64) {
        let mut reader = Reader::open(path, chip).unwrap();
        reader.decoder.ahead_from = ahead_from;
        let (mut got, mut errors): (Columns, Vec<String>) = Default::default();
        let mut buf: Columns = (vec![0; room], vec![0; room], vec![0; room], vec![false; room]);
        loop {
            let out = ColumnsOut { x: &mut buf.0, y: &mut buf.1, t: &mut buf.2, p: &mut buf.3 };
            match reader.read_into(out) {
                Ok(filled) => {
                    got.0.extend_from_slice(&buf.0[..filled.events]);
                    got.1.extend_from_slice(&buf.1[..filled.events]);
                    got.2.extend_from_slice(&buf.2[..filled.events]);
                    got.3.extend_from_slice(&buf.3[..filled.events]);
                    if filled.done {
                        break;
                    }
                }
                Err(e) => errors.push(e.to_string()),
            }
            assert!(errors.len() < 100, "the read does not end");
        }
        (got, errors, reader.counts().truncated_bytes)
    }

    #[test]
    fn reading_ahead_gives_what_a_sequential_read_gives() {
        let c = stream(250_000, None);
        let temp = file("whole", &c);
        let path = &temp.0;
        // room for all, for 2.4 packets per call, and for less than one packet (the spill)
        for room in [1 << 20, 40_000, 10_000] {
            let (ahead, errors, _) = read(path, 0, room, None);
            assert!(errors.is_empty(), "{errors:?}");
            assert_eq!(ahead, c, "room {room}");
            assert_eq!(read(path, u64::MAX, room, None).0, c, "room {room}, sequential");
        }
    }

    #[test]
    fn a_bad_packet_read_ahead_fails_where_a_sequential_read_fails() {
        // Events from 100,000 on (the seventh packet of 16,384) lie outside a 200-wide sensor.
        let c = stream(250_000, Some(100_000));
        let temp = file("bad", &c);
        let path = &temp.0;
        let narrow = Chip { class: "narrow".into(), layout: Layout::Davis, width: 200, height: 180 };
        for room in [1 << 20, 40_000] {
            let ahead = read(path, 0, room, Some(narrow.clone()));
            let sequential = read(path, u64::MAX, room, Some(narrow.clone()));
            assert!(
                !ahead.1.is_empty() && ahead.1[0].contains("outside the 200 x 180 sensor"),
                "{:?}",
                ahead.1
            );
            assert_eq!(ahead.1, sequential.1, "room {room}");
            assert_eq!(ahead.0, sequential.0, "room {room}");
        }
    }

    /// Offsets and sizes of the packets of an AEDAT 4 file's bytes.
    fn packets(data: &[u8]) -> Vec<(usize, usize)> {
        let header = u32::from_le_bytes(data[14..18].try_into().unwrap()) as usize;
        let (mut at, mut found) = (18 + header, Vec::new());
        while at + 8 <= data.len() {
            let size = u32::from_le_bytes(data[at + 4..at + 8].try_into().unwrap()) as usize;
            if at + 8 + size > data.len() {
                break;
            }
            found.push((at, size));
            at += 8 + size;
        }
        found
    }

    #[test]
    fn a_corrupt_packet_read_ahead_fails_where_a_sequential_read_fails() {
        // Whichever thread inflates the packet (the read-ahead thread leaves some to this one).
        let (temp, data) = written("corrupt");
        let path = &temp.0;
        let found = packets(&data);
        for k in [3, 8, 9] {
            let (at, size) = found[k];
            let mut bad = data.clone();
            for b in &mut bad[at + 8 + size / 3..at + 8 + size / 3 + 64] {
                *b ^= 0x5a;
            }
            std::fs::write(path, &bad).unwrap();
            let ahead = read(path, 0, 1 << 20, None);
            let sequential = read(path, u64::MAX, 1 << 20, None);
            assert!(!sequential.1.is_empty(), "packet {k}: the corruption is not found");
            assert_eq!(ahead, sequential, "packet {k}");
        }
    }

    #[test]
    fn a_truncated_file_read_ahead_keeps_its_complete_packets() {
        let (temp, bytes) = written("cut");
        let path = &temp.0;
        std::fs::write(path, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let (ahead, errors, truncated) = read(path, 0, 1 << 20, None);
        let (sequential, _, truncated_too) = read(path, u64::MAX, 1 << 20, None);
        assert!(errors.is_empty() && truncated > 0 && !ahead.2.is_empty(), "{errors:?} {truncated}");
        assert_eq!((ahead, truncated), (sequential, truncated_too));
    }
}
