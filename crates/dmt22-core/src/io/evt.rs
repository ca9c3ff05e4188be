//! Prophesee RAW (`.raw`): CD events of EVT 2.0, EVT 2.1 and EVT 3.0, streamed in bounded memory.
//!
//! A text header of lines starting with `%` (ended by `% end`, or by the first line that does not
//! start with `%` or is not text: an event word's first byte may be `%`, its bytes hold control
//! bytes; a header that reaches 1 MiB without `% end` is refused): the version from `% evt 3.0` or `% format EVT3;height=H;width=W`, the sensor
//! from `% geometry WxH`, the `format` line or `% Width` / `% Height`; faery's `% t0 N` (us) is
//! added to every timestamp, as faery's reader does. Then little-endian words whose top 4 bits
//! are their type (Prophesee's "encoding formats" documentation):
//!
//! - EVT 2.0, 32-bit words: CD_OFF 0x0 / CD_ON 0x1 (bits 27-22 timestamp low 6 bits, 21-11 x,
//!   10-0 y), EVT_TIME_HIGH 0x8 (bits 27-0: timestamp bits 33-6), EXT_TRIGGER 0xA, OTHERS 0xE,
//!   CONTINUED 0xF.
//! - EVT 2.1, 64-bit words: the same upper half (type, 6 time bits, x, y) and a 32-bit mask in
//!   the lower half, bit i = an event at x + i. `endianness=legacy` in the format line (IMX636)
//!   stores the upper half first.
//! - EVT 3.0, 16-bit words: ADDR_Y 0x0 (y), ADDR_X 0x2 (one event at x, polarity bit 11),
//!   VECT_BASE_X 0x3 (base x and polarity), VECT_12 0x4 / VECT_8 0x5 (a mask of 12 / 8 events
//!   from the base x, which then moves on by 12 / 8), TIME_LOW 0x6 and TIME_HIGH 0x8 (12 bits
//!   each of a 24-bit time), CONTINUED_4 0x7, EXT_TRIGGER 0xA, OTHERS 0xE, CONTINUED_12 0xF.
//!
//! Time: the high part wraps (EVT 2: 34 bits, ~4.8 h; EVT 3: 24 bits, ~16.8 s). A high part that
//! drops by at least half its range is a wrap and adds the range; a smaller drop is time going
//! backwards, and the next event then gives an error naming its byte offset (dmt22 needs `t`
//! non-decreasing). A repeated EVT 3 TIME_HIGH keeps the low part; a new one resets it to 0.
//! Triggers and OTHERS / CONTINUED words are skipped and counted; reserved word types and
//! events outside the sensor are errors naming the byte offset. A last partial word is ignored
//! and reported as truncated bytes. Words are decoded straight into the output columns.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::OpenFile;
use super::ascii_header::is_text;
use super::chip::{Chip, Layout};
use super::chunks::{Chunked, DecodeBlocks};
use crate::error::{Error, Result};
use crate::events::{OwnedEvents, check_sensor};

const MAX_HEADER: usize = 1 << 20;
/// Bytes read and decoded per block (a multiple of every word size).
const PIECE_BYTES: usize = 1 << 17;

/// The word encoding of a RAW file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Version {
    Evt2,
    Evt21,
    Evt3,
}

impl Version {
    /// `"2.0"`, `"2.1"` or `"3.0"`.
    pub fn name(self) -> &'static str {
        match self {
            Version::Evt2 => "2.0",
            Version::Evt21 => "2.1",
            Version::Evt3 => "3.0",
        }
    }

    fn word_bytes(self) -> usize {
        match self {
            Version::Evt2 => 4,
            Version::Evt21 => 8,
            Version::Evt3 => 2,
        }
    }

    /// The version a header names (`3.0`, `EVT3`, `evt2.1`, `EVT21`...), case-insensitive.
    fn parse(text: &str) -> Option<Version> {
        let t = text.trim().to_ascii_lowercase();
        match t.strip_prefix("evt").unwrap_or(&t) {
            "2" | "2.0" | "20" => Some(Version::Evt2),
            "2.1" | "21" => Some(Version::Evt21),
            "3" | "3.0" | "30" => Some(Version::Evt3),
            _ => None,
        }
    }
}

/// The parsed `%` header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// The header lines as written (without the line ends).
    pub lines: Vec<String>,
    pub version: Option<Version>,
    /// EVT 2.1 with the 32-bit halves of each word swapped (`endianness=legacy`).
    pub legacy: bool,
    pub width: Option<u16>,
    pub height: Option<u16>,
    /// Added to every timestamp (us): faery's `% t0` line, 0 when absent.
    pub t0: i64,
    /// The camera plugin or sensor the header names, if any.
    pub sensor_name: Option<String>,
    pub data_offset: u64,
}

fn parse_size(text: &str) -> Option<u16> {
    text.trim().parse::<u16>().ok().filter(|&v| v > 0)
}

/// Parse the `%` header at the start of `head` (up to 1 MiB of the file).
pub fn parse_header(head: &[u8], path: &str) -> Result<Header> {
    let bad =
        |offset: usize, reason: String| Error::BadFile { path: path.into(), offset: offset as u64, reason };
    if !head.starts_with(b"%") {
        let shown = String::from_utf8_lossy(&head[..head.len().min(16)]).into_owned();
        return Err(bad(0, format!("not a Prophesee RAW file: no '%' header (it starts with {shown:?})")));
    }
    let mut h = Header {
        lines: Vec::new(),
        version: None,
        legacy: false,
        width: None,
        height: None,
        t0: 0,
        sensor_name: None,
        data_offset: 0,
    };
    let mut pos = 0;
    let mut ended = false;
    while pos < head.len() && head[pos] == b'%' {
        let Some(len) = head[pos..].iter().position(|&b| b == b'\n') else {
            // without `% end`, an event word can start with '%' (0x25): data, unless it is text
            if pos > 0 && !is_text(&head[pos..]) {
                break;
            }
            let why =
                if head.len() >= MAX_HEADER { "no line end within the first 1 MiB" } else { "the file ends" };
            return Err(bad(pos, format!("the header line starting here has no end ({why})")));
        };
        let line = &head[pos..pos + len];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        // a header line is text; a line with control bytes is the first event words
        if pos > 0 && !is_text(line) {
            break;
        }
        let text = String::from_utf8_lossy(&line[1..]).trim().to_string();
        h.lines.push(String::from_utf8_lossy(line).into_owned());
        let at = pos;
        pos += len + 1;
        if text == "end" {
            ended = true;
            break;
        }
        let (key, value) = text.split_once(char::is_whitespace).unwrap_or((&text, ""));
        let value = value.trim();
        match key.to_ascii_lowercase().as_str() {
            "evt" => {
                h.version = Some(Version::parse(value).ok_or_else(|| {
                    bad(at, format!("EVT version {value:?} is not one dmt22 reads (2.0, 2.1, 3.0)"))
                })?);
            }
            "format" => {
                let mut parts = value.split(';');
                let name = parts.next().unwrap_or("").trim();
                h.version = Some(Version::parse(name).ok_or_else(|| {
                    bad(at, format!("format {name:?} is not one dmt22 reads (EVT2, EVT21, EVT3)"))
                })?);
                for part in parts {
                    let (k, v) = part.split_once('=').unwrap_or((part, ""));
                    match k.trim().to_ascii_lowercase().as_str() {
                        "width" => h.width = parse_size(v).or(h.width),
                        "height" => h.height = parse_size(v).or(h.height),
                        "endianness" => match v.trim().to_ascii_lowercase().as_str() {
                            "legacy" => h.legacy = true,
                            "little" | "" => {}
                            other => {
                                return Err(bad(
                                    at,
                                    format!("endianness {other:?} is not supported (little, legacy)"),
                                ));
                            }
                        },
                        _ => {}
                    }
                }
            }
            "geometry" => {
                if let Some((w, hh)) = value.split_once(['x', 'X']) {
                    h.width = parse_size(w).or(h.width);
                    h.height = parse_size(hh).or(h.height);
                }
            }
            "width" => h.width = parse_size(value).or(h.width),
            "height" => h.height = parse_size(value).or(h.height),
            "t0" => {
                h.t0 = value
                    .parse::<i64>()
                    .ok()
                    .filter(|&t| (0..1 << 62).contains(&t))
                    .ok_or_else(|| bad(at, format!("t0 {value:?} is not a time in us")))?;
            }
            "plugin_name" => h.sensor_name = Some(value.to_string()),
            "sensor_name" if h.sensor_name.is_none() => h.sensor_name = Some(value.to_string()),
            _ => {}
        }
    }
    if !ended && pos >= MAX_HEADER {
        // the read stopped at 1 MiB inside the header: what follows is not known to be events
        return Err(bad(pos, "the header does not end within the first 1 MiB (no '% end' line)".into()));
    }
    if h.version != Some(Version::Evt21) {
        h.legacy = false;
    }
    h.data_offset = pos as u64;
    Ok(h)
}

pub use super::ReadCounts;

/// Decoding state carried from one block to the next.
#[derive(Clone, Copy, Debug, Default)]
struct State {
    /// Time of the next event without t0 (EVT 3; EVT 2 adds the 6 low bits of each event).
    t: i64,
    /// High part of the time with the wraps (EVT 2: bits 6..; EVT 3: bits 12..).
    base: i64,
    /// Last high part as written, to see wraps.
    raw_high: u32,
    /// Sum of the wrapped ranges.
    wrapped: i64,
    /// Time of the last event handed out (without t0), i64::MIN before the first.
    last_t: i64,
    /// EVT 3 addresses.
    y: u32,
    x_base: u32,
    on: bool,
}

/// Where decoding stopped on a bad word: its index in the block, and why.
type Stop = (usize, String);

/// The block decoder behind [`Reader`].
pub struct Decoder {
    file: File,
    path: String,
    header: Header,
    version: Version,
    chip: Chip,
    offset: u64,
    len: u64,
    buf: Vec<u8>,
    state: State,
    counts: ReadCounts,
}

/// A streaming EVT 2.0 / 2.1 / 3.0 reader.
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
        let bad = |reason: String| Error::BadFile { path: shown.clone(), offset: 0, reason };
        let version = header.version.ok_or_else(|| {
            bad("the header names no EVT version (a '% evt 3.0' or '% format EVT3' line)".into())
        })?;
        let (width, height) = match (sensor, header.width, header.height) {
            (Some(s), _, _) => s,
            (None, Some(w), Some(h)) => (w, h),
            _ => {
                return Err(bad(
                    "the header gives no sensor size ('% geometry WxH' or width=/height= in '% format'); \
                     give width and height"
                        .into(),
                ));
            }
        };
        check_sensor(u32::from(width), u32::from(height))?;
        let name = match &header.sensor_name {
            Some(s) => format!("Prophesee EVT {} ({s})", version.name()),
            None => format!("Prophesee EVT {}", version.name()),
        };
        let chip = Chip { class: name, layout: Layout::Davis, width, height };
        file.seek(SeekFrom::Start(header.data_offset)).map_err(|e| Error::io(&shown, e))?;
        let state = State { last_t: i64::MIN, ..State::default() };
        Ok(Chunked::new(Decoder {
            file,
            path: shown,
            offset: header.data_offset,
            len,
            version,
            header,
            chip,
            buf: Vec::new(),
            state,
            counts: ReadCounts::default(),
        }))
    }

    pub fn version(&self) -> Version {
        self.decoder.version
    }
}

super::reader::decode_from_fields!(Decoder, Header, |h| h.lines.clone());

impl DecodeBlocks for Decoder {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        let word = self.version.word_bytes();
        let left = self.len.saturating_sub(self.offset);
        let n = (left.min(PIECE_BYTES as u64) as usize) / word * word;
        if n == 0 {
            self.counts.truncated_bytes = left;
            self.offset = self.len;
            return Ok(false);
        }
        self.buf.resize(n, 0);
        self.file.read_exact(&mut self.buf).map_err(|e| Error::io(&self.path, e))?;
        // about one event per word: room for the block, fallibly (EVT 2.1 vectors grow past it)
        out.try_reserve(n / word, || format!("{}: events", self.path))?;
        let (w, h, t0) = (u32::from(self.chip.width), u32::from(self.chip.height), self.header.t0);
        let mut st = self.state;
        let words = Words { st: &mut st, counts: &mut self.counts, out, w, h, t0 };
        let r = match (self.version, self.header.legacy) {
            (Version::Evt2, _) => evt2x::<false>(words, &self.buf, false),
            (Version::Evt21, legacy) => evt2x::<true>(words, &self.buf, legacy),
            (Version::Evt3, _) => evt3(words, &self.buf),
        };
        self.state = st;
        if let Err((index, reason)) = r {
            let at = self.offset + (index * word) as u64;
            self.offset = self.len; // a bad word ends the file: nothing after it is trusted
            return Err(Error::BadFile { path: self.path.clone(), offset: at, reason });
        }
        self.offset += n as u64;
        Ok(true)
    }

    /// An estimate: about one event per word on disk (time-high and address words are few in
    /// a busy stream; EVT 2.1 and 3.0 vectors hold more, and a file that holds more grows the
    /// room).
    fn events_room(&self) -> u64 {
        self.len.saturating_sub(self.offset) / self.version.word_bytes() as u64
    }
}

/// What decoding a block of words works on besides the words: the state carried from block to
/// block, the counts, the output, the sensor (`w` x `h`) and the `t0` added to every time.
struct Words<'a> {
    st: &'a mut State,
    counts: &'a mut ReadCounts,
    out: &'a mut OwnedEvents,
    w: u32,
    h: u32,
    t0: i64,
}

fn backwards(t: i64, last: i64, t0: i64) -> String {
    format!("timestamp decreases from {} to {} us", last + t0, t + t0)
}

/// EVT 2 TIME_HIGH: the high 28 bits of a 34-bit time; a drop by half the range or more wraps.
#[inline]
fn evt2_time_high(st: &mut State, counts: &mut ReadCounts, v: u32) {
    if v < st.raw_high && st.raw_high - v >= 1 << 27 {
        st.wrapped += 1 << 34;
        counts.wraps += 1;
    }
    st.raw_high = v;
    st.base = st.wrapped + (i64::from(v) << 6);
}

/// EVT 2.0 (`WIDE` false: 32-bit words, one event each) and EVT 2.1 (`WIDE` true: 64-bit
/// words, the same upper half and a mask of up to 32 events from x on), one decoder
/// monomorphised per format: the EVT 2.0 loop compiles without the mask.
fn evt2x<const WIDE: bool>(words: Words<'_>, bytes: &[u8], legacy: bool) -> std::result::Result<(), Stop> {
    let Words { st, counts, out, w, h, t0 } = words;
    let name = if WIDE { "2.1" } else { "2.0" };
    for (i, c) in bytes.chunks_exact(if WIDE { 8 } else { 4 }).enumerate() {
        let first = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        let (head, mask) = match (WIDE, legacy) {
            (false, _) => (first, 1),
            (true, true) => (first, u32::from_le_bytes([c[4], c[5], c[6], c[7]])),
            (true, false) => (u32::from_le_bytes([c[4], c[5], c[6], c[7]]), first),
        };
        match head >> 28 {
            kind @ (0x0 | 0x1) => {
                if WIDE && mask == 0 {
                    continue;
                }
                let t = st.base + i64::from((head >> 22) & 0x3F);
                let (x, y) = ((head >> 11) & 0x7FF, head & 0x7FF);
                if t < st.last_t {
                    return Err((i, backwards(t, st.last_t, t0)));
                }
                let last_x = x + (31 - mask.leading_zeros());
                if last_x >= w || y >= h {
                    return Err((i, format!("event at ({last_x}, {y}) is outside the {w} x {h} sensor")));
                }
                st.last_t = t;
                let (y, t, on) = (y as u16, t + t0, kind == 1);
                if !WIDE {
                    out.push(x as u16, y, t, on);
                    continue;
                }
                let mut m = mask;
                while m != 0 {
                    out.push((x + m.trailing_zeros()) as u16, y, t, on);
                    m &= m - 1;
                }
            }
            0x8 => evt2_time_high(st, counts, head & 0x0FFF_FFFF),
            0xA | 0xE | 0xF => counts.skipped += 1, // EXT_TRIGGER; OTHERS, CONTINUED
            kind if WIDE => return Err((i, format!("reserved EVT {name} word type {kind:#x}"))),
            kind => return Err((i, format!("reserved EVT {name} word type {kind:#x} (word {head:#010x})"))),
        }
    }
    Ok(())
}

/// Emit the events of an EVT 3 vector mask (`bits` wide) from the base x, then move the base.
#[inline(always)]
fn evt3_vector(
    st: &mut State,
    out: &mut OwnedEvents,
    mask: u32,
    bits: u32,
    w: u32,
    t0: i64,
) -> std::result::Result<(), String> {
    if mask != 0 {
        if st.t < st.last_t {
            return Err(backwards(st.t, st.last_t, t0));
        }
        let last_x = st.x_base + (31 - mask.leading_zeros());
        if last_x >= w {
            return Err(format!("vector event at x = {last_x} is outside the sensor (width {w})"));
        }
        st.last_t = st.t;
        let (y, t, on) = (st.y as u16, st.t + t0, st.on);
        let mut m = mask;
        while m != 0 {
            out.push((st.x_base + m.trailing_zeros()) as u16, y, t, on);
            m &= m - 1;
        }
    }
    st.x_base += bits;
    Ok(())
}

fn evt3(words: Words<'_>, bytes: &[u8]) -> std::result::Result<(), Stop> {
    let Words { st, counts, out, w, h, t0 } = words;
    for (i, c) in bytes.chunks_exact(2).enumerate() {
        let word = u32::from(u16::from_le_bytes([c[0], c[1]]));
        let payload = word & 0xFFF;
        match word >> 12 {
            0x0 => {
                let y = payload & 0x7FF;
                if y >= h {
                    return Err((i, format!("y = {y} is outside the sensor (height {h})")));
                }
                st.y = y;
            }
            0x2 => {
                let x = payload & 0x7FF;
                if x >= w {
                    return Err((i, format!("x = {x} is outside the sensor (width {w})")));
                }
                if st.t < st.last_t {
                    return Err((i, backwards(st.t, st.last_t, t0)));
                }
                st.last_t = st.t;
                out.push(x as u16, st.y as u16, st.t + t0, payload & 0x800 != 0);
            }
            0x3 => {
                st.x_base = payload & 0x7FF;
                st.on = payload & 0x800 != 0;
            }
            0x4 => evt3_vector(st, out, payload, 12, w, t0).map_err(|e| (i, e))?,
            0x5 => evt3_vector(st, out, payload & 0xFF, 8, w, t0).map_err(|e| (i, e))?,
            0x6 => st.t = st.base + i64::from(payload),
            0x8 => {
                if payload != st.raw_high {
                    if payload < st.raw_high && st.raw_high - payload >= 1 << 11 {
                        st.wrapped += 1 << 24;
                        counts.wraps += 1;
                    }
                    st.raw_high = payload;
                    st.base = st.wrapped + (i64::from(payload) << 12);
                    st.t = st.base;
                }
            }
            0xA => counts.skipped += 1,
            0x7 | 0xE | 0xF => counts.skipped += 1,
            kind => return Err((i, format!("reserved EVT 3.0 word type {kind:#x} (word {word:#06x})"))),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(header: &str, body: &[u8]) -> std::path::PathBuf {
        static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("dmt22-evt-{}-{n}.raw", std::process::id()));
        let mut bytes = header.as_bytes().to_vec();
        bytes.extend(body);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn words16(w: &[u16]) -> Vec<u8> {
        w.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    fn words32(w: &[u32]) -> Vec<u8> {
        w.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    const H3: &str = "% evt 3.0\n% format EVT3;height=480;width=640\n% end\n";

    #[test]
    fn parses_headers() {
        let h = parse_header(b"% date today\n% format EVT21;endianness=legacy;height=720;width=1280\n% plugin_name hal_plugin_imx636\n% end\n\x00\x01", "f").unwrap();
        assert_eq!(
            (h.version, h.legacy, h.width, h.height),
            (Some(Version::Evt21), true, Some(1280), Some(720))
        );
        assert_eq!(h.sensor_name.as_deref(), Some("hal_plugin_imx636"));
        assert_eq!(h.lines.len(), 4);
        let h = parse_header(b"% evt 2.0\n% geometry 640x480\n% t0 42\n\x00\x00\x00\x80", "f").unwrap();
        assert_eq!(
            (h.version, h.width, h.height, h.t0, h.data_offset),
            (Some(Version::Evt2), Some(640), Some(480), 42, 37)
        );
        let err = parse_header(b"% format HISTO3D;height=1\n", "f").unwrap_err().to_string();
        assert!(err.contains("f: at byte 0: format \"HISTO3D\""), "{err}");
        assert!(parse_header(b"\x00\x80", "f").unwrap_err().to_string().contains("no '%' header"));
        assert!(parse_header(b"% evt 3.0", "f").unwrap_err().to_string().contains("has no end"));
    }

    #[test]
    fn evt3_vectors_time_and_skips() {
        // y=5, t high 1 -> 4096, low 7 -> 4103; one event at x=3 ON; base x 10 OFF, VECT_12
        // 0b101 (x 10, 12), VECT_8 0b1 (x 22); a trigger, an OTHERS word; TIME_HIGH 1 again
        // keeps the low part; ADDR_X 600.
        let body = words16(&[
            0x0005, 0x8001, 0x6007, 0x2803, 0x300A, 0x4005, 0x5001, 0xA001, 0xE000, 0x8001, 0x2258,
        ]);
        let p = file(H3, &body);
        let mut r = Reader::open(&p, None).unwrap();
        let e = r.read_all().unwrap();
        assert_eq!(e.x, vec![3, 10, 12, 22, 600]);
        assert_eq!(e.y, vec![5; 5]);
        assert_eq!(e.t, vec![4103; 5]);
        assert_eq!(e.p, vec![true, false, false, false, false]);
        let c = r.counts();
        assert_eq!((c.events, c.skipped, c.wraps), (5, 2, 0)); // a trigger and an OTHERS word
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn evt3_wraps_and_backwards() {
        // high 4095 then 0: a wrap (+2^24); high 0 -> 100 -> 50 goes back
        let body = words16(&[0x8FFF, 0x2001, 0x8000, 0x2002]);
        let p = file(H3, &body);
        let mut r = Reader::open(&p, None).unwrap();
        assert_eq!(r.read_all().unwrap().t, vec![4095 << 12, 1 << 24]);
        assert_eq!(r.counts().wraps, 1);
        let body = words16(&[0x8064, 0x2001, 0x8032, 0x0001, 0x2002]);
        let p2 = file(H3, &body);
        let err = Reader::open(&p2, None).unwrap().read_all().unwrap_err().to_string();
        let at = H3.len() + 8;
        assert!(
            err.contains(&format!("at byte {at}: timestamp decreases from 409600 to 204800 us")),
            "{err}"
        );
        for f in [p, p2] {
            let _ = std::fs::remove_file(f);
        }
    }

    #[test]
    fn evt3_bad_words_name_their_offset() {
        let p = file(H3, &words16(&[0x0001, 0x1000]));
        let err = Reader::open(&p, None).unwrap().read_all().unwrap_err().to_string();
        assert!(err.contains(&format!("at byte {}: reserved EVT 3.0 word type 0x1", H3.len() + 2)), "{err}");
        let p2 = file(H3, &words16(&[0x0001, 0x3000 | 636, 0x4FFF]));
        let err = Reader::open(&p2, None).unwrap().read_all().unwrap_err().to_string();
        assert!(err.contains("x = 647 is outside the sensor (width 640)"), "{err}");
        let mut odd = words16(&[0x0001, 0x2001]);
        odd.push(7);
        let p3 = file(H3, &odd);
        let mut r = Reader::open(&p3, None).unwrap();
        assert_eq!(r.read_all().unwrap().len(), 1);
        assert_eq!(r.counts().truncated_bytes, 1);
        for f in [p, p2, p3] {
            let _ = std::fs::remove_file(f);
        }
    }

    /// Without `% end`, an event word whose first byte is '%' (0x25) and a later 0x0A byte
    /// once made a "header line" of them: the events before the 0x0A were dropped and the rest
    /// read out of step. A header line is text; event words hold control bytes.
    #[test]
    fn an_event_starting_with_percent_is_an_event() {
        let cd = |on: u32, ts: u32, x: u32, y: u32| on << 28 | ts << 22 | x << 11 | y;
        let body = words32(&[0x8000_0002, cd(1, 5, 10, 37), cd(1, 5, 11, 10), cd(1, 6, 12, 5)]);
        // the first data byte is the TIME_HIGH word's low byte; start with the event instead
        let body = [&body[4..8], &body[..4], &body[8..]].concat();
        assert_eq!(body[0], b'%');
        let p = file("% evt 2.0\n% geometry 640x480\n", &body);
        let e = Reader::open(&p, None).unwrap().read_all().unwrap();
        assert_eq!(e.y, vec![37, 10, 5]);
        assert_eq!(e.x, vec![10, 11, 12]);
        let _ = std::fs::remove_file(p);
    }

    /// A header of `len` bytes: the EVT 2.0 lines, filler lines, then `last`.
    fn header_of(len: usize, last: &str) -> String {
        let mut header = String::from("% evt 2.0\n% geometry 640x480\n");
        while header.len() + last.len() < len {
            let room = len - last.len() - header.len();
            let line = if room >= 200 {
                100
            } else if room > 100 {
                room - 50
            } else {
                room
            };
            header.push('%');
            header.push_str(&"x".repeat(line - 2));
            header.push('\n');
        }
        header + last
    }

    /// A header that fills the first 1 MiB without `% end` may go on past it: its tail must
    /// not be decoded as events.
    #[test]
    fn a_header_of_exactly_1_mib_is_refused() {
        let header = header_of(MAX_HEADER, "");
        assert_eq!(header.len(), MAX_HEADER);
        let p = file(&header, b"% date 2026-12-22\n% more header\n");
        let Err(err) = Reader::open(&p, None) else { panic!("a 1 MiB header without an end was read") };
        assert!(err.to_string().contains("does not end within the first 1 MiB"), "{err}");
        // with `% end` as its last line, the same length is a header
        let ended = header_of(MAX_HEADER, "% end\n");
        assert_eq!(ended.len(), MAX_HEADER);
        let p2 = file(&ended, &words32(&[0x8000_0002, cd_word()]));
        assert_eq!(Reader::open(&p2, None).unwrap().read_all().unwrap().len(), 1);
        for f in [p, p2] {
            let _ = std::fs::remove_file(f);
        }
    }

    fn cd_word() -> u32 {
        1 << 28 | 5 << 22 | 3 << 11 | 4
    }

    #[test]
    fn evt2_time_high_low_t0_and_wrap() {
        let cd = |on: u32, ts: u32, x: u32, y: u32| on << 28 | ts << 22 | x << 11 | y;
        let body = words32(&[
            0x8000_0002, // t high = 2 << 6 = 128
            cd(1, 5, 639, 479),
            0xA000_0000,
            cd(0, 6, 0, 0),
            0x8FFF_FFFF,
            0x8000_0000, // wrap
            cd(1, 0, 1, 1),
        ]);
        let p = file("% evt 2.0\n% geometry 640x480\n% t0 1000\n", &body);
        let mut r = Reader::open(&p, None).unwrap();
        let e = r.read_all().unwrap();
        assert_eq!(e.t, vec![1133, 1134, 1000 + (1 << 34)]);
        assert_eq!((e.x, e.y, e.p), (vec![639, 0, 1], vec![479, 0, 1], vec![true, false, true]));
        assert_eq!((r.counts().skipped, r.counts().wraps), (1, 1));
        let p2 =
            file("% evt 2.0\n% geometry 640x480\n", &words32(&[0x8000_0002, cd(1, 5, 1, 1), cd(1, 4, 1, 1)]));
        let err = Reader::open(&p2, None).unwrap().read_all().unwrap_err().to_string();
        assert!(err.contains("at byte 37: timestamp decreases from 133 to 132 us"), "{err}");
        for f in [p, p2] {
            let _ = std::fs::remove_file(f);
        }
    }

    #[test]
    fn evt21_masks_both_orders() {
        let head = 1u32 << 28 | 3 << 22 | 32 << 11 | 7; // ON, t low 3, x 32, y 7
        for legacy in [false, true] {
            let mask = 1u32 | 1 << 31;
            let (a, b) = if legacy { (head, mask) } else { (mask, head) };
            let (b0, b1) = if legacy { (0x8000_0001, 0) } else { (0, 0x8000_0001) };
            let fmt = if legacy { "EVT21;endianness=legacy;" } else { "EVT21;" };
            let p = file(&format!("% format {fmt}width=64;height=8\n"), &words32(&[b0, b1, a, b]));
            let e = Reader::open(&p, None).unwrap().read_all().unwrap();
            let into = crate::io::chunks::read_in_pieces(&mut Reader::open(&p, None).unwrap(), 1);
            assert_eq!(into, e);
            assert_eq!((e.x, e.y, e.t), (vec![32, 63], vec![7, 7], vec![67, 67]), "legacy {legacy}");
            let _ = std::fs::remove_file(p);
        }
    }

    #[test]
    fn needs_a_version_and_a_size() {
        let p = file("% geometry 4x4\n", &[]);
        assert!(Reader::open(&p, None).err().unwrap().to_string().contains("names no EVT version"));
        let p2 = file("% evt 3.0\n", &[]);
        assert!(Reader::open(&p2, None).err().unwrap().to_string().contains("give width and height"));
        assert_eq!(Reader::open(&p2, Some((4, 4))).unwrap().chip().width, 4);
        for f in [p, p2] {
            let _ = std::fs::remove_file(f);
        }
    }
}
