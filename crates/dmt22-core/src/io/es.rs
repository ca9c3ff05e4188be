//! Event Stream (`.es`, the neuromorphic-systems / Sepia format), version 2: DVS and ATIS
//! streams, streamed in bounded memory.
//!
//! The header: `Event Stream` (12 bytes), the version (major, minor, patch), the stream type
//! (0 generic, 1 DVS, 2 ATIS, 3 display, 4 color) and, for DVS and ATIS, the width and height
//! (little-endian u16 each). Then a byte state machine; every event's time is the time since
//! the one before it (from 0 at the start):
//!
//! - DVS: `0xFF` adds 127 us (overflow), `0xFE` is a reset (ignored); any other byte starts an
//!   event: bits 7-1 the time step, bit 0 ON, then x and y as little-endian u16.
//! - ATIS: a byte whose bits 7-2 are all set adds 63 us times its bits 1-0 (`0xFC` is the
//!   reset); any other starts an event: bits 7-2 the time step, bit 1 the polarity, bit 0 set
//!   for a threshold crossing (an exposure measurement, skipped and counted), then x and y.
//!
//! Event Stream puts y = 0 at the bottom of the sensor; dmt22 returns `height - 1 - y` (y = 0
//! at the top, as every other format), as faery does. Generic, display and color streams
//! carry no change detections and are refused by name, as are other major versions. Events
//! outside the sensor are errors naming their byte; a last partial event is reported as
//! truncated bytes.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::OpenFile;
use super::chip::{Chip, Layout};
use super::chunks::{Chunked, DecodeBlocks};
use crate::error::{Error, Result};
use crate::events::{OwnedEvents, check_sensor};

/// The signature every Event Stream file starts with.
pub const MAGIC: &[u8; 12] = b"Event Stream";
/// Bytes read per block.
const PIECE_BYTES: usize = 1 << 17;
/// Bytes of an event after its first byte (x and y).
const ADDRESS: usize = 4;

/// The stream types dmt22 reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Dvs,
    Atis,
}

/// The parsed header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// Major, minor, patch.
    pub version: [u8; 3],
    pub kind: Kind,
    pub width: u16,
    pub height: u16,
    pub data_offset: u64,
}

/// Parse the header at the start of `head` (the first 20 bytes are enough).
pub fn parse_header(head: &[u8], path: &str) -> Result<Header> {
    let bad = |offset: u64, reason: String| Error::BadFile { path: path.into(), offset, reason };
    if !head.starts_with(MAGIC) {
        return Err(bad(0, "not an Event Stream file (no 'Event Stream' signature)".into()));
    }
    let Some(&[major, minor, patch, kind]) = head.get(12..16).map(|s| <&[u8; 4]>::try_from(s).unwrap())
    else {
        return Err(bad(12, "the file ends inside the Event Stream header".into()));
    };
    if major != 2 {
        return Err(bad(
            12,
            format!("Event Stream version {major}.{minor}.{patch} is not one dmt22 reads (2.x)"),
        ));
    }
    let kind = match kind {
        1 => Kind::Dvs,
        2 => Kind::Atis,
        other => {
            let name = match other {
                0 => "generic events (payloads without pixel addresses)",
                3 => "asynchronous display events",
                4 => "color events",
                _ => "an unknown stream type",
            };
            return Err(bad(
                15,
                format!("an Event Stream of {name} (type {other}); dmt22 reads DVS (1) and ATIS (2) streams"),
            ));
        }
    };
    let Some(&[w0, w1, h0, h1]) = head.get(16..20).map(|s| <&[u8; 4]>::try_from(s).unwrap()) else {
        return Err(bad(16, "the file ends inside the Event Stream header (its sensor size)".into()));
    };
    let (width, height) = (u16::from_le_bytes([w0, w1]), u16::from_le_bytes([h0, h1]));
    Ok(Header { version: [major, minor, patch], kind, width, height, data_offset: 20 })
}

pub use super::ReadCounts;

/// The block decoder behind [`Reader`].
pub struct Decoder {
    file: File,
    path: String,
    header: Header,
    chip: Chip,
    /// File offset of `buf[0]`.
    offset: u64,
    len: u64,
    /// Bytes read but not decoded yet: the start of an event cut by the block's end.
    buf: Vec<u8>,
    /// File offset up to which bytes were read into `buf`.
    read_to: u64,
    /// Time of the last event or overflow (us since the start).
    t: i64,
    counts: ReadCounts,
}

/// A streaming Event Stream reader.
pub type Reader = Chunked<Decoder>;

impl Chunked<Decoder> {
    /// Open `path`; `sensor` (width, height in pixels) replaces the header's size.
    pub fn open(path: &Path, sensor: Option<(u16, u16)>) -> Result<Reader> {
        Self::open_file(OpenFile::open(path)?, sensor)
    }

    /// [`Chunked::open`] of a file already open.
    pub fn open_file(src: OpenFile, sensor: Option<(u16, u16)>) -> Result<Reader> {
        let (mut file, len, head, shown) = src.into_head(20)?;
        let header = parse_header(&head, &shown)?;
        let (width, height) = sensor.unwrap_or((header.width, header.height));
        check_sensor(u32::from(width), u32::from(height))?;
        let [a, b, c] = header.version;
        let kind = if header.kind == Kind::Dvs { "DVS" } else { "ATIS" };
        let chip =
            Chip { class: format!("Event Stream {a}.{b}.{c} {kind}"), layout: Layout::Davis, width, height };
        file.seek(SeekFrom::Start(header.data_offset)).map_err(|e| Error::io(&shown, e))?;
        Ok(Chunked::new(Decoder {
            file,
            path: shown,
            offset: header.data_offset,
            read_to: header.data_offset,
            len,
            header,
            chip,
            buf: Vec::new(),
            t: 0,
            counts: ReadCounts::default(),
        }))
    }
}

super::reader::decode_from_fields!(Decoder, Header, |h| {
    let [a, b, c] = h.version;
    let kind = if h.kind == Kind::Dvs { "DVS" } else { "ATIS" };
    vec![format!("Event Stream {a}.{b}.{c}, {kind} events, {} x {}", h.width, h.height)]
});

impl DecodeBlocks for Decoder {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        let left = self.len.saturating_sub(self.read_to);
        if left == 0 {
            self.counts.truncated_bytes = self.buf.len() as u64;
            self.offset += self.buf.len() as u64;
            self.buf.clear();
            return Ok(false);
        }
        let n = left.min(PIECE_BYTES as u64) as usize;
        let kept = self.buf.len();
        self.buf.resize(kept + n, 0);
        self.file.read_exact(&mut self.buf[kept..]).map_err(|e| Error::io(&self.path, e))?;
        self.read_to += n as u64;
        // at most one event per 5 bytes
        out.try_reserve(self.buf.len() / (ADDRESS + 1), || format!("{}: events", self.path))?;
        let (w, h) = (self.chip.width, self.chip.height);
        let flip = i64::from(self.header.height) - 1;
        let atis = self.header.kind == Kind::Atis;
        let bytes = &self.buf[..];
        let mut i = 0;
        let mut t = self.t;
        let mut err = None;
        while i < bytes.len() {
            let b = bytes[i];
            let (step, on, exposure) = if atis {
                if b & 0xFC == 0xFC {
                    t += 63 * i64::from(b & 3);
                    i += 1;
                    continue;
                }
                (i64::from(b >> 2), b & 2 != 0, b & 1 != 0)
            } else {
                match b {
                    0xFF => {
                        t += 127;
                        i += 1;
                        continue;
                    }
                    0xFE => {
                        i += 1;
                        continue;
                    }
                    _ => (i64::from(b >> 1), b & 1 != 0, false),
                }
            };
            let Some(a) = bytes.get(i + 1..i + 1 + ADDRESS) else { break };
            let x = u16::from_le_bytes([a[0], a[1]]);
            let y_es = i64::from(u16::from_le_bytes([a[2], a[3]]));
            let y = flip - y_es;
            if x >= w || !(0..i64::from(h)).contains(&y) {
                err = Some((
                    i,
                    format!("event at x = {x}, y = {y_es} (from the bottom) is outside the {w} x {h} sensor"),
                ));
                break;
            }
            t += step;
            i += 1 + ADDRESS;
            if exposure {
                self.counts.skipped += 1;
            } else {
                out.push(x, y as u16, t, on);
            }
        }
        self.t = t;
        if let Some((at, reason)) = err {
            let offset = self.offset + at as u64;
            self.buf.clear();
            self.read_to = self.len; // nothing after a bad event is trusted
            return Err(Error::BadFile { path: self.path.clone(), offset, reason });
        }
        self.buf.drain(..i);
        self.offset += i as u64;
        Ok(true)
    }

    /// An estimate: one event per 5 bytes on disk (a file that holds more grows the room).
    fn events_room(&self) -> u64 {
        self.len.saturating_sub(self.offset) / (ADDRESS as u64 + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(bytes: &[u8]) -> std::path::PathBuf {
        static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("dmt22-es-{}-{n}.es", std::process::id()));
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn head(kind: u8, w: u16, h: u16) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.extend([2, 0, 0, kind]);
        b.extend(w.to_le_bytes());
        b.extend(h.to_le_bytes());
        b
    }

    fn ev(first: u8, x: u16, y: u16) -> Vec<u8> {
        [vec![first], x.to_le_bytes().to_vec(), y.to_le_bytes().to_vec()].concat()
    }

    #[test]
    fn reads_dvs_and_atis_with_overflows_resets_and_a_flipped_y() {
        let mut b = head(1, 640, 480);
        b.extend(ev(1, 1, 477)); // t 0, ON, y 2 from the top
        b.extend([0xFF, 0xFF, 0xFE]);
        b.extend(ev(10 << 1, 639, 0)); // t 254 + 10
        b.extend([0x01, 0x02]); // a cut event
        let mut r = Reader::open(&file(&b), None).unwrap();
        let e = r.read_all().unwrap();
        assert_eq!((e.x, e.y, e.t, e.p), (vec![1, 639], vec![2, 479], vec![0, 264], vec![true, false]));
        assert_eq!(r.counts().truncated_bytes, 2);
        assert_eq!(r.info().chip, "Event Stream 2.0.0 DVS");
        let mut b = head(2, 304, 240);
        b.extend(ev(3 << 2 | 2, 5, 239)); // t 3, ON
        b.extend([0xFE, 0xFC]); // 2 x 63, and a reset
        b.extend(ev(1 << 2 | 1, 6, 0)); // a threshold crossing
        b.extend(ev(2 << 2, 7, 1)); // OFF
        let mut r = Reader::open(&file(&b), None).unwrap();
        let e = r.read_all().unwrap();
        assert_eq!(
            (e.x, e.y, e.t, e.p),
            (vec![5, 7], vec![0, 238], vec![3, 3 + 126 + 1 + 2], vec![true, false])
        );
        assert_eq!(r.counts().skipped, 1);
    }

    #[test]
    fn refuses_other_kinds_and_versions_and_names_the_byte() {
        let err = |b: &[u8]| match Reader::open(&file(b), None) {
            Ok(mut r) => r.read_all().unwrap_err().to_string(),
            Err(e) => e.to_string(),
        };
        let e = err(&head(0, 1, 1));
        assert!(e.contains("at byte 15: an Event Stream of generic events"), "{e}");
        let e = err(&head(4, 1, 1));
        assert!(e.contains("color events (type 4)"), "{e}");
        let mut b = head(1, 1, 1);
        b[12] = 1;
        assert!(err(&b).contains("at byte 12: Event Stream version 1.0.0 is not one dmt22 reads"));
        assert!(err(&b[..14]).contains("ends inside the Event Stream header"));
        let mut b = head(1, 4, 4);
        b.extend(ev(0, 1, 1));
        b.extend(ev(0, 4, 1));
        let e = err(&b);
        assert!(
            e.contains("at byte 25: event at x = 4, y = 1 (from the bottom) is outside the 4 x 4"),
            "{e}"
        );
    }
}
