//! Event Stream (`.es`, the neuromorphic-systems / Sepia format), versions 1 and 2: DVS and
//! ATIS streams, streamed in bounded memory.
//!
//! Every file starts with `Event Stream` (12 bytes) and the version. Version 2: major, minor,
//! patch, the stream type (0 generic, 1 DVS, 2 ATIS, 3 display, 4 color) and, for DVS and
//! ATIS, the width and height (little-endian u16 each). Version 1: major, minor and the stream
//! type (0 DVS, 1 ATIS, 2 display, 3 color, 4 generic, 5 liquid): no patch and no sensor size.
//! Then a byte state machine; every event's time is the time since the one before it (from 0
//! at the start):
//!
//! - 2, DVS: `0xFF` adds 127 us (overflow), `0xFE` is a reset (ignored); any other byte starts
//!   an event: bits 7-1 the time step, bit 0 ON, then x and y as little-endian u16.
//! - 2, ATIS: a byte whose bits 7-2 are all set adds 63 us times its bits 1-0 (`0xFC` is the
//!   reset); any other starts an event: bits 7-2 the time step, bit 1 the polarity, bit 0 set
//!   for a threshold crossing (an exposure measurement, skipped and counted), then x and y.
//! - 1, DVS: a byte whose bits 3-0 are all set adds 15 us times its bits 7-4 (`0x0F` is the
//!   reset); any other starts a 3-byte event: bits 3-0 the time step, x = bits 7-4 of byte 0
//!   and bits 5-0 of byte 1 (10 bits), y = bits 7-6 of byte 1 and bits 6-0 of byte 2 (9 bits),
//!   byte 2 bit 7 ON.
//! - 1, ATIS: a byte whose bits 4-0 are all set adds 31 us times its bits 7-5 (`0x1F` is the
//!   reset); any other starts a 3-byte event: bits 4-0 the time step, x = bits 7-5 of byte 0
//!   and bits 5-0 of byte 1 (9 bits), y = bits 7-6 of byte 1 and bits 5-0 of byte 2 (8 bits),
//!   byte 2 bit 6 a threshold crossing (skipped and counted), bit 7 the polarity.
//!
//! Event Stream puts y = 0 at the bottom of the sensor; dmt22 returns `height - 1 - y` (y = 0
//! at the top, as every other format), as faery does. A version 1 file stores no size: the
//! caller gives it (ATIS streams default to the 304 x 240 ATIS sensor). Generic, display,
//! color and liquid streams carry no change detections and are refused by name, as are other
//! major versions. Events outside the sensor are errors naming their byte; a last partial
//! event is reported as truncated bytes.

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
/// Bytes of an event after its first byte (x and y): version 2 and version 1.
const ADDRESS: usize = 4;
const ADDRESS_V1: usize = 2;
/// The sensor of version 1 ATIS streams, which store no size: the ATIS of that time.
pub const ATIS_V1_SENSOR: (u16, u16) = (304, 240);

/// The stream types dmt22 reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Dvs,
    Atis,
}

/// The parsed header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// Major, minor, patch (version 1 has no patch: 0).
    pub version: [u8; 3],
    pub kind: Kind,
    /// Width and height in pixels; None for version 1, which stores no size.
    pub size: Option<(u16, u16)>,
    pub data_offset: u64,
}

impl Header {
    /// The version as the file writes it: `2.0.0`, `1.0`.
    pub fn version_text(&self) -> String {
        let [a, b, c] = self.version;
        if a == 1 { format!("{a}.{b}") } else { format!("{a}.{b}.{c}") }
    }
}

/// The name of stream type `kind` in `version` (1 or 2), for refusals.
fn refused_kind(version: u8, kind: u8) -> &'static str {
    let generic = "generic events (payloads without pixel addresses)";
    match (version, kind) {
        (2, 0) | (1, 4) => generic,
        (2, 3) | (1, 2) => "asynchronous display events",
        (2, 4) | (1, 3) => "color events",
        (1, 5) => "liquid events",
        _ => "an unknown stream type",
    }
}

/// Parse the header at the start of `head` (the first 20 bytes are enough).
pub fn parse_header(head: &[u8], path: &str) -> Result<Header> {
    let bad = |offset: u64, reason: String| Error::BadFile { path: path.into(), offset, reason };
    if !head.starts_with(MAGIC) {
        return Err(bad(0, "not an Event Stream file (no 'Event Stream' signature)".into()));
    }
    let ends = || bad(12, "the file ends inside the Event Stream header".into());
    let (&major, &minor) = (head.get(12).ok_or_else(ends)?, head.get(13).ok_or_else(ends)?);
    let (patch, kind_at) = match major {
        1 => (0, 14),
        2 => (*head.get(14).ok_or_else(ends)?, 15),
        _ => {
            let shown = head.get(14).map_or(format!("{major}.{minor}"), |p| format!("{major}.{minor}.{p}"));
            return Err(bad(12, format!("Event Stream version {shown} is not one dmt22 reads (1.x, 2.x)")));
        }
    };
    let kind = *head.get(kind_at).ok_or_else(ends)?;
    let kind = match (major, kind) {
        (2, 1) | (1, 0) => Kind::Dvs,
        (2, 2) | (1, 1) => Kind::Atis,
        (_, other) => {
            let (dvs, atis) = if major == 1 { (0, 1) } else { (1, 2) };
            return Err(bad(
                kind_at as u64,
                format!(
                    "an Event Stream {major} of {} (type {other}); dmt22 reads DVS ({dvs}) and ATIS \
                     ({atis}) streams",
                    refused_kind(major, other)
                ),
            ));
        }
    };
    if major == 1 {
        return Ok(Header { version: [1, minor, 0], kind, size: None, data_offset: 15 });
    }
    let Some(&[w0, w1, h0, h1]) = head.get(16..20).map(|s| <&[u8; 4]>::try_from(s).unwrap()) else {
        return Err(bad(16, "the file ends inside the Event Stream header (its sensor size)".into()));
    };
    let (width, height) = (u16::from_le_bytes([w0, w1]), u16::from_le_bytes([h0, h1]));
    Ok(Header { version: [major, minor, patch], kind, size: Some((width, height)), data_offset: 20 })
}

pub use super::ReadCounts;

/// The block decoder behind [`Reader`].
pub struct Decoder {
    file: File,
    path: String,
    header: Header,
    chip: Chip,
    /// `height - 1` of the sensor whose y counts from the bottom: the header's, or the one the
    /// caller gave for a version 1 file.
    flip: i64,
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
    /// Open `path`; `sensor` (width, height in pixels) replaces the header's size (a version 1
    /// file needs it, but for ATIS).
    pub fn open(path: &Path, sensor: Option<(u16, u16)>) -> Result<Reader> {
        Self::open_file(OpenFile::open(path)?, sensor)
    }

    /// [`Chunked::open`] of a file already open.
    pub fn open_file(src: OpenFile, sensor: Option<(u16, u16)>) -> Result<Reader> {
        let (mut file, len, head, shown) = src.into_head(20)?;
        let header = parse_header(&head, &shown)?;
        let v1_default = (header.kind == Kind::Atis).then_some(ATIS_V1_SENSOR);
        let Some((width, height)) = sensor.or(header.size).or(v1_default) else {
            return Err(Error::BadFile {
                path: shown,
                offset: 12,
                reason: "an Event Stream 1 DVS file stores no sensor size; give width and height".into(),
            });
        };
        check_sensor(u32::from(width), u32::from(height))?;
        let flip = i64::from(header.size.map_or(height, |s| s.1)) - 1;
        let kind = if header.kind == Kind::Dvs { "DVS" } else { "ATIS" };
        let class = format!("Event Stream {} {kind}", header.version_text());
        let chip = Chip { class, layout: Layout::Davis, width, height };
        file.seek(SeekFrom::Start(header.data_offset)).map_err(|e| Error::io(&shown, e))?;
        Ok(Chunked::new(Decoder {
            file,
            path: shown,
            offset: header.data_offset,
            read_to: header.data_offset,
            len,
            header,
            chip,
            flip,
            buf: Vec::new(),
            t: 0,
            counts: ReadCounts::default(),
        }))
    }
}

super::reader::decode_from_fields!(Decoder, Header, |h| {
    let kind = if h.kind == Kind::Dvs { "DVS" } else { "ATIS" };
    let size = h.size.map_or("no sensor size".into(), |(w, h)| format!("{w} x {h}"));
    vec![format!("Event Stream {}, {kind} events, {size}", h.version_text())]
});

/// Where a scan of a block stopped: the bytes it consumed and, when it met a bad event, the
/// event's offset in the block and why.
type Scanned = (usize, Option<(usize, String)>);

impl Decoder {
    /// Decode the version 2 events of `bytes`, stopping before a cut event.
    fn scan_v2(&mut self, bytes: &[u8], out: &mut OwnedEvents) -> Scanned {
        let (w, h, flip) = (self.chip.width, self.chip.height, self.flip);
        let atis = self.header.kind == Kind::Atis;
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
            let y_es = u16::from_le_bytes([a[2], a[3]]);
            let y = flip - i64::from(y_es);
            if x >= w || !(0..i64::from(h)).contains(&y) {
                err = Some((i, outside(x, y_es, w, h)));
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
        (i, err)
    }

    /// Decode the version 1 events of `bytes` (3-byte events), stopping before a cut event.
    fn scan_v1(&mut self, bytes: &[u8], out: &mut OwnedEvents) -> Scanned {
        let (w, h, flip) = (self.chip.width, self.chip.height, self.flip);
        let atis = self.header.kind == Kind::Atis;
        // the time step's bits, the overflow's unit (us) and the bits of x in byte 0
        let (step_bits, unit) = if atis { (5, 31) } else { (4, 15) };
        let mask = (1u8 << step_bits) - 1;
        let mut i = 0;
        let mut t = self.t;
        let mut err = None;
        while i < bytes.len() {
            let b = bytes[i];
            if b & mask == mask {
                t += unit * i64::from(b >> step_bits); // 0: the reset
                i += 1;
                continue;
            }
            let Some(&[b1, b2]) =
                bytes.get(i + 1..i + 1 + ADDRESS_V1).map(|s| <&[u8; 2]>::try_from(s).unwrap())
            else {
                break;
            };
            let x_low = u16::from(b >> step_bits);
            let x = x_low | (u16::from(b1 & 0x3F) << (8 - step_bits));
            let y_es = u16::from(b1 >> 6) | (u16::from(b2 & if atis { 0x3F } else { 0x7F }) << 2);
            let (on, exposure) = (b2 & 0x80 != 0, atis && b2 & 0x40 != 0);
            let y = flip - i64::from(y_es);
            if x >= w || !(0..i64::from(h)).contains(&y) {
                err = Some((i, outside(x, y_es, w, h)));
                break;
            }
            t += i64::from(b & mask);
            i += 1 + ADDRESS_V1;
            if exposure {
                self.counts.skipped += 1;
            } else {
                out.push(x, y as u16, t, on);
            }
        }
        self.t = t;
        (i, err)
    }
}

fn outside(x: u16, y_es: u16, w: u16, h: u16) -> String {
    format!("event at x = {x}, y = {y_es} (from the bottom) is outside the {w} x {h} sensor")
}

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
        let v1 = self.header.version[0] == 1;
        // at most one event per 5 bytes (version 1: 3)
        let per_event = 1 + if v1 { ADDRESS_V1 } else { ADDRESS };
        out.try_reserve(self.buf.len() / per_event, || format!("{}: events", self.path))?;
        let bytes = std::mem::take(&mut self.buf);
        let (i, err) = if v1 { self.scan_v1(&bytes, out) } else { self.scan_v2(&bytes, out) };
        self.buf = bytes;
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

    /// An estimate: one event per 5 bytes on disk, version 1: 3 (a file that holds more grows
    /// the room).
    fn events_room(&self) -> u64 {
        let per_event = 1 + if self.header.version[0] == 1 { ADDRESS_V1 } else { ADDRESS };
        self.len.saturating_sub(self.offset) / per_event as u64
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
        assert!(e.contains("at byte 15: an Event Stream 2 of generic events"), "{e}");
        let e = err(&head(4, 1, 1));
        assert!(e.contains("color events (type 4)"), "{e}");
        let mut b = head(1, 1, 1);
        b[12] = 3;
        assert!(err(&b).contains("at byte 12: Event Stream version 3.0.0 is not one dmt22 reads (1.x, 2.x)"));
        let v1 = |kind: u8| [&MAGIC[..], &[1, 0, kind]].concat();
        assert!(err(&v1(4)).contains("at byte 14: an Event Stream 1 of generic events (payloads without"));
        assert!(err(&v1(5)).contains("liquid events (type 5)"));
        assert!(err(&v1(0)).contains("at byte 12: an Event Stream 1 DVS file stores no sensor size"));
        assert!(err(&head(1, 1, 1)[..14]).contains("ends inside the Event Stream header"));
        let mut b = head(1, 4, 4);
        b.extend(ev(0, 1, 1));
        b.extend(ev(0, 4, 1));
        let e = err(&b);
        assert!(
            e.contains("at byte 25: event at x = 4, y = 1 (from the bottom) is outside the 4 x 4"),
            "{e}"
        );
    }

    /// A version 1 event, built from the published bit tables: `step` bits of time, then x,
    /// y and the flags (DVS: ON in bit 23; ATIS: threshold crossing bit 22, polarity bit 23).
    fn ev1(atis: bool, dt: u32, x: u32, y: u32, flags: u32) -> Vec<u8> {
        let (tb, xb) = if atis { (5, 9) } else { (4, 10) };
        let v = dt | (x << tb) | (y << (tb + xb)) | (flags << 22);
        v.to_le_bytes()[..3].to_vec()
    }

    #[test]
    fn reads_version_1_dvs_and_atis() {
        let head1 = |kind: u8| [&MAGIC[..], &[1, 0, kind]].concat();
        let mut b = head1(0);
        b.extend(ev1(false, 3, 1023, 0, 0b10)); // t 3, ON, at the bottom row
        b.extend([0x0F, 0x2F, 0xFF]); // a reset, 2 x 15 and 15 x 15 us
        b.extend(ev1(false, 14, 5, 511, 0)); // t 3 + 255 + 14, OFF, the top row
        b.extend([0x01]); // a cut event
        let mut r = Reader::open(&file(&b), Some((1024, 512))).unwrap();
        let e = r.read_all().unwrap();
        assert_eq!((e.x, e.y, e.t, e.p), (vec![1023, 5], vec![511, 0], vec![3, 272], vec![true, false]));
        assert_eq!(r.counts().truncated_bytes, 1);
        assert_eq!(r.info().chip, "Event Stream 1.0 DVS");
        let mut b = head1(1);
        b.extend(ev1(true, 30, 303, 239, 0b10)); // t 30, ON
        b.extend([0x1F, 0xFF]); // a reset, 7 x 31 us
        b.extend(ev1(true, 0, 1, 2, 0b01)); // a threshold crossing
        b.extend(ev1(true, 1, 0, 0, 0)); // OFF
        let mut r = Reader::open(&file(&b), None).unwrap(); // ATIS: 304 x 240
        let e = r.read_all().unwrap();
        assert_eq!((e.x, e.y, e.t, e.p), (vec![303, 0], vec![0, 239], vec![30, 248], vec![true, false]));
        assert_eq!(r.counts().skipped, 1);
        let mut b = head1(0);
        b.extend(ev1(false, 0, 128, 0, 0));
        let e = Reader::open(&file(&b), Some((128, 128))).unwrap().read_all().unwrap_err().to_string();
        assert!(
            e.contains("at byte 15: event at x = 128, y = 0 (from the bottom) is outside the 128 x 128"),
            "{e}"
        );
    }
}
