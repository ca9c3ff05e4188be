//! AEDAT 3.1 (libcaer / cAER): read the polarity events, skip and count every other packet.
//!
//! An ASCII header (`#!AER-DAT3.1`, ..., `#!END-HEADER`), then packets: a 28-byte little-endian
//! header (type i16, source i16, event size i32, timestamp offset i32, timestamp overflow i32,
//! capacity i32, number i32, valid i32) and `capacity * size` bytes of events. A polarity event
//! (type 1) is a u32 (bit 0 valid, bit 1 polarity, y = bits 2-16, x = bits 17-31) and an i32
//! timestamp; the full timestamp is `overflow << 31 | timestamp` (us). The sensor size comes
//! from the `#Source N: CHIP` header line, or from the caller.
//!
//! Packets are read in bounded pieces: memory stays bounded whatever the packet sizes claim.
//! A file that ends inside a packet (its header or its events) is read up to the last complete
//! packet, and the reader reports the bytes after it as truncated (the caller warns).

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::OpenFile;
use super::ascii_header::{self, Lines, Opened};
use super::chip::Chip;
use super::chunks::{Chunked, DecodeBlocks};
use crate::error::{Error, Result};
use crate::events::OwnedEvents;

/// First bytes of every AEDAT 3.1 file.
pub const MAGIC: &[u8] = b"#!AER-DAT3.1";
const END_OF_HEADER: &[u8] = b"#!END-HEADER";
const PACKET_HEADER: u64 = 28;
const POLARITY: i16 = 1;
/// Polarity events decoded per piece of a packet.
const PIECE_EVENTS: usize = 1 << 16;

pub use super::ReadCounts;

pub use super::ascii_header::Header;

/// Parse the header at the start of `head` (up to 1 MiB of the file); its `chip` is the device
/// the first `#Source N:` line names.
pub fn parse_header(head: &[u8], path: &str) -> Result<Header> {
    let mut h = Lines::start(head, path, MAGIC, "AEDAT 3.1")?;
    loop {
        let Some((line, next)) = h.line() else {
            return Err(h.bad("the header has no #!END-HEADER line".into()));
        };
        if !line.starts_with(b"#") {
            return Err(h.bad("a header line does not start with '#'".into()));
        }
        let text = String::from_utf8_lossy(line).into_owned();
        let body = text.trim_start_matches(['#', '-']);
        if let Some(rest) = body.strip_prefix("Format:")
            && rest.trim() != "RAW"
        {
            return Err(h.bad(format!("format {:?} is not supported (only RAW)", rest.trim())));
        }
        if h.header.chip.is_none()
            && body.starts_with("Source ")
            && let Some((_, name)) = body.split_once(':')
        {
            h.header.chip = Some(name.trim().to_string());
        }
        h.keep(text, next);
        if line == END_OF_HEADER {
            return Ok(h.done());
        }
    }
}

/// The packet being decoded.
#[derive(Clone, Copy, Debug)]
struct Packet {
    /// Offset of the next undecoded event.
    offset: u64,
    left: u64,
    size: u64,
    ts_offset: u64,
    overflow: i64,
}

/// The AEDAT 3.1 block decoder behind [`Reader`].
pub struct Decoder {
    /// The file and its length, its header and sensor, and the name errors show.
    src: Opened,
    offset: u64,
    packet: Option<Packet>,
    raw: Vec<u8>,
    last_t: Option<i64>,
    counts: ReadCounts,
}

/// A streaming AEDAT 3.1 reader.
pub type Reader = Chunked<Decoder>;

impl Chunked<Decoder> {
    /// Open `path`. `chip` overrides the header's `#Source` line (needed when it is missing or
    /// names an unknown device).
    pub fn open(path: &Path, chip: Option<Chip>) -> Result<Reader> {
        Self::open_file(OpenFile::open(path)?, chip)
    }

    /// [`Chunked::open`] of a file already open.
    pub fn open_file(file: OpenFile, chip: Option<Chip>) -> Result<Reader> {
        let src = ascii_header::open(file, chip, parse_header, "#Source")?;
        Ok(Chunked::new(Decoder {
            offset: src.header.data_offset,
            src,
            packet: None,
            raw: Vec::new(),
            last_t: None,
            counts: ReadCounts::default(),
        }))
    }
}

impl Decoder {
    fn bad(&self, offset: u64, reason: String) -> Error {
        Error::BadFile { path: self.src.shown.clone(), offset, reason }
    }

    fn read_at(&mut self, offset: u64, n: usize) -> Result<()> {
        self.raw.resize(n, 0);
        self.src.file.seek(SeekFrom::Start(offset)).map_err(|e| Error::io(&self.src.shown, e))?;
        self.src.file.read_exact(&mut self.raw).map_err(|e| Error::io(&self.src.shown, e))
    }

    /// Read the next packet header; skip packets that are not polarity events. False at the end.
    fn next_packet(&mut self) -> Result<bool> {
        loop {
            let left = self.src.len - self.offset;
            if left == 0 {
                return Ok(false);
            }
            if left < PACKET_HEADER {
                self.counts.truncated_bytes = left;
                self.offset = self.src.len;
                return Ok(false);
            }
            let at = self.offset;
            self.read_at(at, PACKET_HEADER as usize)?;
            let h = &self.raw;
            let i32_at = |k: usize| i32::from_le_bytes([h[k], h[k + 1], h[k + 2], h[k + 3]]);
            let kind = i16::from_le_bytes([h[0], h[1]]);
            let (size, ts_offset, overflow) = (i32_at(4), i32_at(8), i32_at(12));
            let (capacity, number) = (i32_at(16), i32_at(20));
            if size <= 0 || capacity < 0 || number < 0 || number > capacity || ts_offset < 0 || overflow < 0 {
                return Err(self.bad(
                    at,
                    format!(
                        "bad packet header (type {kind}, event size {size}, timestamp offset {ts_offset}, \
                         overflow {overflow}, capacity {capacity}, number {number})"
                    ),
                ));
            }
            let bytes = capacity as u64 * size as u64;
            if bytes > left - PACKET_HEADER {
                // The file ends inside its last packet: keep the complete ones (the caller warns).
                self.counts.truncated_bytes = left;
                self.offset = self.src.len;
                return Ok(false);
            }
            self.offset = at + PACKET_HEADER + bytes;
            if kind != POLARITY {
                self.counts.skipped += 1;
                continue;
            }
            if size < 8 || ts_offset as u64 + 4 > size as u64 {
                return Err(self.bad(
                    at,
                    format!("polarity packet with event size {size}, timestamp offset {ts_offset}"),
                ));
            }
            self.packet = Some(Packet {
                offset: at + PACKET_HEADER,
                left: number as u64,
                size: size as u64,
                ts_offset: ts_offset as u64,
                overflow: i64::from(overflow),
            });
            return Ok(true);
        }
    }
}

super::reader::decode_from_fields!(Decoder.src, Header, |h| h.lines.clone());

impl DecodeBlocks for Decoder {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        let mut packet = match self.packet {
            Some(p) if p.left > 0 => p,
            _ => {
                if !self.next_packet()? {
                    return Ok(false);
                }
                match self.packet {
                    Some(p) => p,
                    None => return Ok(false),
                }
            }
        };
        let n = (packet.left as usize).min(PIECE_EVENTS);
        self.read_at(packet.offset, n * packet.size as usize)?;
        let (w, h) = (self.src.chip.width, self.src.chip.height);
        out.try_reserve(n, || format!("{}: events", self.src.shown))?;
        for k in 0..n {
            let e = &self.raw[k * packet.size as usize..(k + 1) * packet.size as usize];
            let data = u32::from_le_bytes([e[0], e[1], e[2], e[3]]);
            let o = packet.ts_offset as usize;
            let ts = i32::from_le_bytes([e[o], e[o + 1], e[o + 2], e[o + 3]]);
            let at = packet.offset + k as u64 * packet.size;
            if data & 1 == 0 {
                self.counts.invalid += 1;
                continue;
            }
            let (x, y) = (((data >> 17) & 0x7FFF) as u16, ((data >> 2) & 0x7FFF) as u16);
            if x >= w || y >= h {
                return Err(self.bad(at, format!("event at ({x}, {y}) is outside the {w} x {h} sensor")));
            }
            if ts < 0 {
                return Err(self.bad(at + packet.ts_offset, format!("negative timestamp {ts}")));
            }
            let t = (packet.overflow << 31) | i64::from(ts);
            if let Some(last) = self.last_t
                && t < last
            {
                return Err(
                    self.bad(at + packet.ts_offset, format!("timestamp decreases from {last} to {t} us"))
                );
            }
            self.last_t = Some(t);
            out.push(x, y, t, (data >> 1) & 1 == 1);
        }
        packet.offset += n as u64 * packet.size;
        packet.left -= n as u64;
        self.packet = Some(packet);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(kind: i16, events: &[(u32, i32)], overflow: i32) -> Vec<u8> {
        let mut b = Vec::new();
        for v in [kind.to_le_bytes().to_vec(), 1i16.to_le_bytes().to_vec()] {
            b.extend(v);
        }
        for v in [8i32, 4, overflow, events.len() as i32, events.len() as i32, events.len() as i32] {
            b.extend(v.to_le_bytes());
        }
        for &(d, t) in events {
            b.extend(d.to_le_bytes());
            b.extend(t.to_le_bytes());
        }
        b
    }

    fn file(body: &[u8]) -> std::path::PathBuf {
        static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("dmt22-aedat3-{}-{n}.aedat", std::process::id()));
        let mut bytes = b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DAVIS240C\r\n#!END-HEADER\r\n".to_vec();
        bytes.extend(body);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn ev(x: u32, y: u32, on: bool) -> u32 {
        x << 17 | y << 2 | u32::from(on) << 1 | 1
    }

    #[test]
    fn reads_polarity_packets_and_skips_the_rest() {
        let mut body =
            packet(1, &[(ev(1, 2, true), 10), (ev(3, 4, false) & !1, 11), (ev(5, 6, false), 12)], 0);
        body.extend(packet(2, &[(0, 0), (0, 0)], 0)); // a frame packet
        body.extend(packet(1, &[(ev(239, 179, true), 5)], 1)); // after one overflow
        let p = file(&body);
        let mut r = Reader::open(&p, None).unwrap();
        let e = r.read_all().unwrap();
        assert_eq!(e.x, vec![1, 5, 239]);
        assert_eq!(e.t, vec![10, 12, (1 << 31) | 5]);
        assert_eq!(e.p, vec![true, false, true]);
        assert_eq!(
            r.counts(),
            ReadCounts { events: 3, skipped: 1, wraps: 0, invalid: 1, truncated_bytes: 0 }
        );
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn bad_packets_name_their_offset() {
        let header_len = 64u64;
        let mut body = packet(1, &[(ev(1, 1, true), 1)], 0);
        let mut cut_packet = packet(1, &[(ev(2, 2, true), 2), (ev(3, 3, true), 3)], 0);
        cut_packet.truncate(cut_packet.len() - 3); // the file ends inside the last packet
        body.extend(&cut_packet);
        let p = file(&body);
        let mut r = Reader::open(&p, None).unwrap();
        assert_eq!(r.read_all().unwrap().x, vec![1]);
        assert_eq!(r.counts().truncated_bytes, cut_packet.len() as u64);
        let mut neg = packet(1, &[(ev(1, 1, true), 1)], 0);
        neg[16..20].copy_from_slice(&(-5i32).to_le_bytes()); // a negative capacity
        let p4 = file(&neg);
        let err = Reader::open(&p4, None).unwrap().read_all().unwrap_err().to_string();
        assert!(err.contains(&format!("at byte {header_len}: bad packet header")), "{err}");
        let p2 = file(&packet(1, &[(ev(1, 1, true), 9), (ev(1, 1, true), 3)], 0));
        let err = Reader::open(&p2, None).unwrap().read_all().unwrap_err().to_string();
        assert!(err.contains("timestamp decreases from 9 to 3"), "{err}");
        let mut cut = packet(1, &[(ev(1, 1, true), 1)], 0);
        cut.extend([1, 2, 3, 4, 5]);
        let p3 = file(&cut);
        let mut r = Reader::open(&p3, None).unwrap();
        assert_eq!(r.read_all().unwrap().len(), 1);
        assert_eq!(r.counts().truncated_bytes, 5);
        for f in [p, p2, p3, p4] {
            let _ = std::fs::remove_file(f);
        }
    }
}
