//! Prophesee DAT (`.dat`): CD events of the Metavision and ATIS tools, streamed in bounded memory.
//!
//! A text header of lines starting with `%`: Metavision's (`% Data file containing CD events.`,
//! `% Version 2`, `% Date ...`, `% Height 480`, `% Width 640`) or faery's short one
//! (`% Version 2`, `% Width`, `% Height`, `% T0 <us>`, added to every timestamp as faery's
//! reader does). After the header two bytes: the event type (0x00 Event2D or 0x0C CD: both
//! are change detections) and the event size (8). Then little-endian records of two 32-bit
//! words: the timestamp (us; 32 bits, wraps unwrapped as AEDAT 2.0's) and the address. Version
//! 2 and later pack x in bits 0-13, y in 14-27 and polarity in 28-31; version 1 (or a header
//! without a `Version` line, as Prophesee's own tools read it) x in bits 0-8, y in 9-16 and
//! polarity in bit 17. Polarity > 0 is ON. A file whose header has no size needs `width` and
//! `height`; a last partial record is ignored and reported as truncated bytes.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::OpenFile;
use super::chip::{Chip, Layout};
use super::chunks::{Chunked, DecodeBlocks};
use super::wrap32::{Clock, Step};
use crate::error::{Error, Result};
use crate::events::{OwnedEvents, check_sensor};

const MAX_HEADER: usize = 1 << 20;
/// Records read and decoded per block.
const BLOCK_RECORDS: usize = 1 << 16;
const RECORD: usize = 8;

/// The parsed `%` header and the two type and size bytes after it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// The header lines as written (without the line ends).
    pub lines: Vec<String>,
    /// The `Version` line's number; None without one.
    pub version: Option<u32>,
    /// The `Width` / `Height` lines' numbers (pixels, checked against the sensor limit when
    /// the file is opened without a size given).
    pub width: Option<u64>,
    pub height: Option<u64>,
    /// Added to every timestamp (us): faery's `% T0` line, 0 when absent.
    pub t0: i64,
    /// The event type byte (0x00 Event2D, 0x0C CD).
    pub event_type: u8,
    /// Byte offset of the first record.
    pub data_offset: u64,
}

impl Header {
    /// True for the version 2 address layout (14-bit x and y).
    pub fn wide(&self) -> bool {
        self.version.is_some_and(|v| v >= 2)
    }
}

/// A `Width` / `Height` value: a whole number (its range is checked with the sensor's, so a
/// huge one is a limit error, not a missing size).
fn parse_size(text: &str) -> Option<u64> {
    text.trim().parse::<u64>().ok()
}

/// The name of a DAT event type byte, for errors.
fn type_name(t: u8) -> &'static str {
    match t {
        0x00 => "Event2D",
        0x0C => "CD",
        0x0E => "external trigger",
        _ => "unknown",
    }
}

/// Parse the header at the start of `head` (up to 1 MiB of the file).
pub fn parse_header(head: &[u8], path: &str) -> Result<Header> {
    let bad =
        |offset: usize, reason: String| Error::BadFile { path: path.into(), offset: offset as u64, reason };
    let mut h = Header {
        lines: Vec::new(),
        version: None,
        width: None,
        height: None,
        t0: 0,
        event_type: 0,
        data_offset: 0,
    };
    let mut pos = 0;
    while pos < head.len() && head[pos] == b'%' {
        let Some(len) = head[pos..].iter().position(|&b| b == b'\n') else {
            let why =
                if head.len() >= MAX_HEADER { "no line end within the first 1 MiB" } else { "the file ends" };
            return Err(bad(pos, format!("the header line starting here has no end ({why})")));
        };
        let line = &head[pos..pos + len];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let text = String::from_utf8_lossy(&line[1..]).trim().to_string();
        h.lines.push(String::from_utf8_lossy(line).into_owned());
        let at = pos;
        pos += len + 1;
        let (key, value) = text.split_once(char::is_whitespace).unwrap_or((&text, ""));
        let value = value.trim();
        match key.to_ascii_lowercase().as_str() {
            "version" => {
                h.version = Some(
                    value
                        .parse::<u32>()
                        .map_err(|_| bad(at, format!("DAT version {value:?} is not a number")))?,
                );
            }
            "width" | "height" => {
                let v = parse_size(value)
                    .ok_or_else(|| bad(at, format!("'% {key} {value}' is not a whole number of pixels")))?;
                if key.eq_ignore_ascii_case("width") { h.width = Some(v) } else { h.height = Some(v) }
            }
            "t0" => {
                h.t0 = value
                    .parse::<i64>()
                    .ok()
                    .filter(|&t| (0..1 << 62).contains(&t))
                    .ok_or_else(|| bad(at, format!("T0 {value:?} is not a time in us")))?;
            }
            _ => {}
        }
    }
    if pos == head.len() && head.len() < MAX_HEADER {
        // the header and nothing after it: a file of no events, as faery writes one
        h.event_type = 0x0C;
        h.data_offset = pos as u64;
        return Ok(h);
    }
    let Some(&[event_type, size]) = head.get(pos..pos + 2).map(|s| <&[u8; 2]>::try_from(s).unwrap()) else {
        return Err(bad(pos, "the file ends before the event type and size bytes after the header".into()));
    };
    if !matches!(event_type, 0x00 | 0x0C) {
        return Err(bad(
            pos,
            format!(
                "DAT event type {event_type:#04x} ({}) holds no change detections; dmt22 reads \
                 CD (0x0c) and Event2D (0x00) files",
                type_name(event_type)
            ),
        ));
    }
    if usize::from(size) != RECORD {
        return Err(bad(pos + 1, format!("DAT events of {size} bytes; CD events are {RECORD} bytes")));
    }
    h.event_type = event_type;
    h.data_offset = (pos + 2) as u64;
    Ok(h)
}

pub use super::ReadCounts;

/// The block decoder behind [`Reader`].
pub struct Decoder {
    file: File,
    path: String,
    header: Header,
    chip: Chip,
    offset: u64,
    len: u64,
    buf: Vec<u8>,
    clock: Clock,
    counts: ReadCounts,
}

/// A streaming DAT reader.
pub type Reader = Chunked<Decoder>;

impl Chunked<Decoder> {
    /// Open `path`. `sensor` (width, height in pixels) overrides the header's size, which is
    /// needed when the header gives none.
    pub fn open(path: &Path, sensor: Option<(u16, u16)>) -> Result<Reader> {
        Self::open_file(OpenFile::open(path)?, sensor)
    }

    /// [`Chunked::open`] of a file already open.
    pub fn open_file(src: OpenFile, sensor: Option<(u16, u16)>) -> Result<Reader> {
        let (mut file, len, head, shown) = src.into_head(MAX_HEADER)?;
        let header = parse_header(&head, &shown)?;
        let (width, height) = match (sensor, header.width, header.height) {
            (Some(s), _, _) => s,
            (None, Some(w), Some(h)) => crate::limits::check_sensor(w, h, &shown)?,
            _ => {
                return Err(Error::BadFile {
                    path: shown,
                    offset: 0,
                    reason: "the header gives no sensor size ('% Width' and '% Height' lines); give \
                             width and height"
                        .into(),
                });
            }
        };
        check_sensor(u32::from(width), u32::from(height))?;
        let version = header.version.map_or("1, no Version line".into(), |v| v.to_string());
        let class = format!("Prophesee DAT {} (version {version})", type_name(header.event_type));
        let chip = Chip { class, layout: Layout::Davis, width, height };
        file.seek(SeekFrom::Start(header.data_offset)).map_err(|e| Error::io(&shown, e))?;
        Ok(Chunked::new(Decoder {
            file,
            path: shown,
            offset: header.data_offset,
            len,
            header,
            chip,
            buf: Vec::new(),
            clock: Clock::default(),
            counts: ReadCounts::default(),
        }))
    }
}

super::reader::decode_from_fields!(Decoder, Header, |h| h.lines.clone());

impl DecodeBlocks for Decoder {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        let left = self.len.saturating_sub(self.offset);
        let n = (left.min((BLOCK_RECORDS * RECORD) as u64) as usize) / RECORD * RECORD;
        if n == 0 {
            self.counts.truncated_bytes = left;
            self.offset = self.len;
            return Ok(false);
        }
        self.buf.resize(n, 0);
        self.file.read_exact(&mut self.buf).map_err(|e| Error::io(&self.path, e))?;
        out.try_reserve(n / RECORD, || format!("{}: events", self.path))?;
        let (w, h) = (u32::from(self.chip.width), u32::from(self.chip.height));
        let (wide, t0) = (self.header.wide(), self.header.t0);
        for (i, r) in self.buf.chunks_exact(RECORD).enumerate() {
            let ts = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
            let a = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
            let at = self.offset + (i * RECORD) as u64;
            let bad = |reason: String| Error::BadFile { path: self.path.clone(), offset: at, reason };
            match self.clock.take(ts) {
                Step::Forward => {}
                Step::Wrap => self.counts.wraps += 1,
                Step::Back(prev) => {
                    self.offset = self.len; // nothing after a bad record is trusted
                    return Err(bad(format!(
                        "timestamp decreases from {} to {} us",
                        self.clock.high + i64::from(prev) + t0,
                        self.clock.t(ts) + t0
                    )));
                }
            }
            let (x, y, p) = if wide {
                (a & 0x3FFF, (a >> 14) & 0x3FFF, a >> 28)
            } else {
                (a & 0x1FF, (a >> 9) & 0xFF, (a >> 17) & 1)
            };
            if x >= w || y >= h {
                self.offset = self.len;
                return Err(bad(format!("event at ({x}, {y}) is outside the {w} x {h} sensor")));
            }
            out.push(x as u16, y as u16, self.clock.t(ts) + t0, p > 0);
        }
        self.offset += n as u64;
        Ok(true)
    }

    /// Exactly the records left on disk: one event each.
    fn events_room(&self) -> u64 {
        self.len.saturating_sub(self.offset) / RECORD as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(bytes: &[u8]) -> std::path::PathBuf {
        static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("dmt22-dat-{}-{n}.dat", std::process::id()));
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn records(r: &[(u32, u32)]) -> Vec<u8> {
        r.iter().flat_map(|(t, a)| [t.to_le_bytes(), a.to_le_bytes()].concat()).collect()
    }

    #[test]
    fn reads_both_layouts_with_wraps_and_t0() {
        let mut v2 =
            b"% Data file containing CD events.\n% Version 2\n% Height 480\n% Width 640\n\x0c\x08".to_vec();
        let a2 = |x: u32, y: u32, p: u32| x | (y << 14) | (p << 28);
        v2.extend(records(&[(5, a2(639, 479, 1)), (u32::MAX, a2(0, 0, 0)), (3, a2(1, 2, 1))]));
        v2.extend([1, 2, 3]); // a partial record
        let path = file(&v2);
        let mut r = Reader::open(&path, None).unwrap();
        let ev = r.read_all().unwrap();
        assert_eq!(ev.x, [639, 0, 1]);
        assert_eq!(ev.y, [479, 0, 2]);
        assert_eq!(ev.t, [5, i64::from(u32::MAX), (1 << 32) + 3]);
        assert_eq!(ev.p, [true, false, true]);
        let c = r.counts();
        assert_eq!((c.wraps, c.truncated_bytes, c.events), (1, 3, 3));
        assert_eq!(r.info().chip, "Prophesee DAT CD (version 2)");
        let mut v1 = b"% Version 1\n% Width 304\n% Height 240\n% T0 10\n\x00\x08".to_vec();
        v1.extend(records(&[(0, 300 | (200 << 9) | (1 << 17)), (7, 5 | (6 << 9))]));
        let ev = Reader::open(&file(&v1), None).unwrap().read_all().unwrap();
        assert_eq!((ev.x, ev.y, ev.t, ev.p), (vec![300, 5], vec![200, 6], vec![10, 17], vec![true, false]));
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn refuses_what_it_cannot_read_naming_the_byte() {
        let err = |bytes: &[u8], size: Option<(u16, u16)>| {
            let mut r = match Reader::open(&file(bytes), size) {
                Ok(r) => r,
                Err(e) => return e.to_string(),
            };
            r.read_all().unwrap_err().to_string()
        };
        let e = err(b"% Version 2\n\x0c\x08", None);
        assert!(e.contains("at byte 0: the header gives no sensor size"), "{e}");
        let e = err(b"% Version 2\n% Width 2\n% Height 2\n\x0e\x08", None);
        assert!(e.contains("at byte 33: DAT event type 0x0e (external trigger) holds no change"), "{e}");
        let e = err(b"% Version 2\n\x0c\x10", Some((4, 4)));
        assert!(e.contains("at byte 13: DAT events of 16 bytes"), "{e}");
        let e = err(b"% Version 2\n\x0c", Some((4, 4)));
        assert!(e.contains("at byte 12: the file ends before the event type"), "{e}");
        // the header alone: no events
        let mut r = Reader::open(&file(b"% Version 2\n% Width 9\n% Height 7\n"), None).unwrap();
        assert_eq!((r.read_all().unwrap().t.len(), r.info().width, r.info().height), (0, 9, 7));
        let mut b = b"% Version 2\n\x0c\x08".to_vec();
        b.extend(records(&[(10, 0), (9, 0)]));
        let e = err(&b, Some((4, 4)));
        assert!(e.contains("at byte 22: timestamp decreases from 10 to 9 us"), "{e}");
        let mut b = b"% Version 2\n\x0c\x08".to_vec();
        b.extend(records(&[(10, 4)]));
        let e = err(&b, Some((4, 4)));
        assert!(e.contains("at byte 14: event at (4, 0) is outside the 4 x 4 sensor"), "{e}");
        // a size the header gives is checked, not taken for no size (that said "no sensor size")
        let e = err(b"% Version 2\n% Width 100000\n% Height 100000\n\x0c\x08", None);
        assert!(e.contains("100000 pixels is over the limit of 8192"), "{e}");
        let e = err(b"% Version 2\n% Width 0\n% Height 180\n\x0c\x08", None);
        assert!(e.contains("both sides must be >= 1"), "{e}");
        let e = err(b"% Version 2\n% Width -5\n% Height 180\n\x0c\x08", None);
        assert!(e.contains("at byte 12: '% Width -5' is not a whole number of pixels"), "{e}");
    }
}
