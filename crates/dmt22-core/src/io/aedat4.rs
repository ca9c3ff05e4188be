//! AEDAT 4 (the DV software and dv-processing): read the event stream, skip the others.
//!
//! `#!AER-DAT4.0\r\n`, then a u32 size and an `IOHeader` flatbuffer (compression, the offset of
//! the file's data table, and an XML description of the streams with their sensor size), then
//! packets: i32 stream id, u32 size, and the packet's flatbuffer, compressed as a whole LZ4 or
//! zstd frame when the header says so. An event packet holds a vector of 16-byte `Event`
//! structs (i64 timestamp in us, i16 x, i16 y, bool polarity). Reading stops at the data table.
//! The streams come from the XML description (`aedat4_xml`); events from the first `EVTS`
//! stream or the one a [`StreamChoice`] names. A file that ends inside its last packet is read
//! up to the last complete packet and the rest is reported as truncated (the caller warns).
//!
//! Decompression is done by `lz4_flex` (its block decoder, driven frame by frame by
//! `lz4_frame` into one reused buffer) and `ruzstd` (pure Rust); the flatbuffer tables are read
//! with bounds-checked offsets (`flatbuf`). An event packet is decoded column by column straight
//! into the caller's columns when it fits there ([`Chunked::read_into`]); a whole read of a
//! large file inflates the packets ahead on a second thread (`aedat4/ahead.rs`). A packet may
//! expand to at most 256 MiB, so a corrupt or hostile file cannot make the reader allocate
//! without bound.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::OpenFile;
use super::chip::{Chip, Layout};
use super::chunks::{Block, Chunked, DecodeBlocks};
use super::flatbuf::Table;
use crate::error::{Error, Result};
use crate::events::OwnedEvents;
use crate::filters::ColumnsOut;

/// First bytes of every AEDAT 4 file.
pub const MAGIC: &[u8] = b"#!AER-DAT4.0\r\n";
const MAX_HEADER: u64 = 16 << 20;
const MAX_PACKET: u64 = 256 << 20;
const EVENT_BYTES: usize = 16;

/// How the packets are compressed (IOHeader's `compression`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Lz4,
    Zstd,
}

/// One stream named in the header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StreamInfo {
    pub id: i32,
    /// Four-letter type, `EVTS` for events.
    pub kind: String,
    /// `originalOutputName` (`events`, `frames`...), when given.
    pub name: Option<String>,
    pub width: Option<u16>,
    pub height: Option<u16>,
    pub source: Option<String>,
}

/// The parsed header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    pub compression: Compression,
    /// Offset of the file's data table (where the packets end); None when absent.
    pub data_table: Option<u64>,
    pub streams: Vec<StreamInfo>,
    pub description: String,
    pub data_offset: u64,
}

pub use super::ReadCounts;

mod ahead;

pub use super::aedat4_write::{Writer, write};
pub use super::aedat4_xml::streams_of;

/// Which stream of a file to read events from: its id, or its `originalOutputName`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StreamChoice {
    Id(i32),
    Name(String),
}

impl std::fmt::Display for StreamChoice {
    /// `id 7` or `named "events"`, as errors say it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StreamChoice::Id(id) => write!(f, "with id {id}"),
            StreamChoice::Name(name) => write!(f, "named \"{name}\""),
        }
    }
}

/// A stream's name for errors: `"events"`, or `unnamed`.
fn shown_name(name: Option<&str>) -> String {
    name.map_or_else(|| "unnamed".into(), |n| format!("\"{n}\""))
}

/// The AEDAT 4 block decoder behind [`Reader`]: one packet per block.
pub struct Decoder {
    file: File,
    path: String,
    header: Header,
    chip: Chip,
    stream: i32,
    offset: u64,
    end: u64,
    packet: Vec<u8>,
    /// The inflated packet in its first `inflated_len` bytes (the buffer is reused as it is).
    inflated: Vec<u8>,
    inflated_len: usize,
    last_t: Option<i64>,
    counts: ReadCounts,
    /// Packets a read-ahead thread inflated but the last whole read had no room for, in file
    /// order (`ahead`), taken before the file is read again.
    ahead: VecDeque<Result<Inflated>>,
    /// A whole read reads ahead on another thread from this many bytes of packets left.
    ahead_from: u64,
}

/// A packet of the event stream read and inflated: its offset and its content.
struct Inflated {
    at: u64,
    buf: Vec<u8>,
    len: usize,
}

/// The packet reading part of a [`Decoder`], borrowed apart from the rest, so that a
/// read-ahead thread can take it (`ahead`).
struct Source<'d> {
    file: &'d mut File,
    path: &'d str,
    stream: i32,
    offset: &'d mut u64,
    end: u64,
    packet: &'d mut Vec<u8>,
    counts: &'d mut ReadCounts,
}

/// A bad file's error: what is wrong at byte `offset` of `path`.
fn bad_file(path: &str, offset: u64, reason: String) -> Error {
    Error::BadFile { path: path.to_string(), offset, reason }
}

impl Source<'_> {
    fn bad(&self, offset: u64, reason: String) -> Error {
        bad_file(self.path, offset, reason)
    }

    /// Read the next packet of the event stream into `packet`, skipping the other streams':
    /// its offset, None at the end of the packets.
    fn read(&mut self) -> Result<Option<u64>> {
        loop {
            let left = self.end.saturating_sub(*self.offset);
            if left == 0 {
                return Ok(None);
            }
            let at = *self.offset;
            if left < 8 {
                self.counts.truncated_bytes = left;
                *self.offset = self.end;
                return Ok(None);
            }
            let mut head = [0u8; 8];
            self.file.read_exact(&mut head).map_err(|e| Error::io(self.path, e))?;
            let stream = i32::from_le_bytes([head[0], head[1], head[2], head[3]]);
            let size = u64::from(u32::from_le_bytes([head[4], head[5], head[6], head[7]]));
            if size > MAX_PACKET {
                return Err(self.bad(at, format!("a packet of {size} bytes is larger than 256 MiB")));
            }
            if size > left - 8 {
                // The file ends inside its last packet: keep the complete ones (the caller warns).
                self.counts.truncated_bytes = left;
                *self.offset = self.end;
                return Ok(None);
            }
            *self.offset = at + 8 + size;
            if stream != self.stream {
                self.file.seek(SeekFrom::Start(*self.offset)).map_err(|e| Error::io(self.path, e))?;
                self.counts.skipped += 1;
                continue;
            }
            self.packet.resize(size as usize, 0);
            self.file.read_exact(self.packet).map_err(|e| Error::io(self.path, e))?;
            return Ok(Some(at));
        }
    }
}

/// A streaming AEDAT 4 reader.
pub type Reader = Chunked<Decoder>;

impl Chunked<Decoder> {
    /// Open `path`; events come from its first event stream. `chip` overrides the sensor size
    /// the header gives.
    pub fn open(path: &Path, chip: Option<Chip>) -> Result<Reader> {
        Self::open_stream(path, chip, None)
    }

    /// Open `path`, events from the stream `stream` picks (default: the first `EVTS` stream).
    pub fn open_stream(path: &Path, chip: Option<Chip>, stream: Option<&StreamChoice>) -> Result<Reader> {
        Self::open_file(OpenFile::open(path)?, chip, stream)
    }

    /// [`Chunked::open_stream`] of a file already open.
    pub fn open_file(src: OpenFile, chip: Option<Chip>, stream: Option<&StreamChoice>) -> Result<Reader> {
        let (mut file, len, shown) = src.into_parts()?;
        let bad = |offset: u64, reason: String| Error::BadFile { path: shown.clone(), offset, reason };
        let mut magic = [0u8; 14];
        let got = (&mut file).take(14).read(&mut magic).map_err(|e| Error::io(&shown, e))?;
        if got < 14 || magic != MAGIC {
            return Err(bad(
                0,
                format!("not an AEDAT 4 file: it starts with {:?}", String::from_utf8_lossy(&magic[..got])),
            ));
        }
        let mut size = [0u8; 4];
        file.read_exact(&mut size).map_err(|_| bad(14, "the file ends before the header size".into()))?;
        let size = u64::from(u32::from_le_bytes(size));
        if size > MAX_HEADER || 18 + size > len {
            return Err(bad(
                14,
                format!("the header claims {size} bytes but the file has {} after it", len - 18),
            ));
        }
        let mut buf = vec![0u8; size as usize];
        file.read_exact(&mut buf).map_err(|e| Error::io(&shown, e))?;
        let (compression, table, description) =
            parse_io_header(&buf).map_err(|why| bad(18, format!("bad IOHeader: {why}")))?;
        let data_offset = 18 + size;
        let data_table = u64::try_from(table).ok().filter(|&p| p >= data_offset && p <= len);
        let streams = streams_of(&description).map_err(|why| bad(18, why))?;
        let (events, chip) = pick_stream(&streams, stream, chip).map_err(|why| bad(18, why))?;
        crate::limits::check_sensor(u64::from(chip.width), u64::from(chip.height), &shown)?;
        file.seek(SeekFrom::Start(data_offset)).map_err(|e| Error::io(&shown, e))?;
        let header = Header { compression, data_table, streams, description, data_offset };
        Ok(Chunked::new(Decoder {
            file,
            path: shown,
            end: data_table.unwrap_or(len),
            stream: events.id,
            header,
            chip,
            offset: data_offset,
            packet: Vec::new(),
            inflated: Vec::new(),
            inflated_len: 0,
            last_t: None,
            counts: ReadCounts::default(),
            ahead: VecDeque::new(),
            ahead_from: ahead::ahead_from(),
        }))
    }
}

impl Decoder {
    fn bad(&self, offset: u64, reason: String) -> Error {
        bad_file(&self.path, offset, reason)
    }

    fn source(&mut self) -> Source<'_> {
        Source {
            file: &mut self.file,
            path: &self.path,
            stream: self.stream,
            offset: &mut self.offset,
            end: self.end,
            packet: &mut self.packet,
            counts: &mut self.counts,
        }
    }

    /// Read the next packet of the event stream and inflate it into `self.inflated` (a packet
    /// read ahead first): its offset, None at the end of the packets.
    fn next_packet(&mut self) -> Result<Option<u64>> {
        if let Some(ahead) = self.ahead.pop_front() {
            let Inflated { at, buf, len } = ahead?;
            (self.inflated, self.inflated_len) = (buf, len);
            return Ok(Some(at));
        }
        let Some(at) = self.source().read()? else { return Ok(None) };
        if self.header.compression == Compression::None {
            std::mem::swap(&mut self.inflated, &mut self.packet);
            self.inflated_len = self.inflated.len();
        } else {
            self.inflated_len = inflate(self.header.compression, &self.packet, &mut self.inflated)
                .map_err(|why| self.bad(at, why))?;
        }
        Ok(Some(at))
    }

    /// The checked 16-byte events of the packet read at `at` (see [`packet_events`]).
    fn events(&mut self, at: u64) -> Result<&[u8]> {
        let chip = (self.chip.width, self.chip.height);
        let full = &self.inflated[..self.inflated_len];
        packet_events(full, chip, &mut self.last_t).map_err(|why| bad_file(&self.path, at, why))
    }
}

super::reader::decode_from_fields!(Decoder, Header, |h| h.description.lines().map(str::to_string).collect());

impl DecodeBlocks for Decoder {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        let Some(at) = self.next_packet()? else { return Ok(false) };
        append_events(self.events(at)?, out).map_err(|why| self.bad(at, why))?;
        Ok(true)
    }

    fn decode_block_into(&mut self, out: ColumnsOut<'_>, spill: &mut OwnedEvents) -> Result<Block> {
        if self.reads_ahead(out.x.len()) {
            return self.decode_ahead_into(out, spill);
        }
        let Some(at) = self.next_packet()? else { return Ok(Block::End) };
        let events = self.events(at)?;
        if events.len() / EVENT_BYTES <= out.x.len() {
            return Ok(Block::Into(write_events(events, out)));
        }
        append_events(events, spill).map_err(|why| self.bad(at, why))?;
        Ok(Block::Spilled)
    }

    /// An estimate: LZ4 packs an event (16 bytes) into 6-8 bytes, zstd into fewer; a file that
    /// holds more grows the room.
    fn events_room(&self) -> u64 {
        self.end.saturating_sub(self.offset) / 4
    }
}

/// The fields of an `IOHeader` flatbuffer: (compression, data table offset, XML description).
pub(crate) fn parse_io_header(buf: &[u8]) -> std::result::Result<(Compression, i64, String), String> {
    let t = Table::root(buf)?;
    let compression = match t.i32_field(buf, 0, 0)? {
        0 => Compression::None,
        1 | 2 => Compression::Lz4,
        3 | 4 => Compression::Zstd,
        other => return Err(format!("unknown compression {other}")),
    };
    let table = t.i64_field(buf, 1, -1)?;
    let description = t.string_field(buf, 2)?.unwrap_or_default();
    Ok((compression, table, description))
}

/// The stream `choice` names (by default the first event stream) and its sensor.
pub(crate) fn pick_stream(
    streams: &[StreamInfo],
    choice: Option<&StreamChoice>,
    chip: Option<Chip>,
) -> std::result::Result<(StreamInfo, Chip), String> {
    let Some(choice) = choice else { return event_stream(streams, chip) };
    let found = streams.iter().find(|s| match choice {
        StreamChoice::Id(id) => s.id == *id,
        StreamChoice::Name(name) => s.name.as_deref() == Some(name.as_str()),
    });
    let Some(found) = found else {
        let known: Vec<String> = streams
            .iter()
            .map(|s| format!("id {} {} ({})", s.id, shown_name(s.name.as_deref()), s.kind))
            .collect();
        return Err(format!("no stream {choice} is described; the streams are: {}", known.join(", ")));
    };
    if found.kind != "EVTS" {
        return Err(format!(
            "stream {} ({}) holds {}, not events (EVTS)",
            found.id,
            shown_name(found.name.as_deref()),
            found.kind
        ));
    }
    event_stream(std::slice::from_ref(found), chip)
}

/// The first event stream of a description and its sensor (`chip` overrides the size given).
pub(crate) fn event_stream(
    streams: &[StreamInfo],
    chip: Option<Chip>,
) -> std::result::Result<(StreamInfo, Chip), String> {
    let Some(events) = streams.iter().find(|s| s.kind == "EVTS").cloned() else {
        return Err("no event stream (typeIdentifier EVTS) is described".into());
    };
    let chip = match (chip, events.width, events.height) {
        (Some(c), _, _) => c,
        (None, Some(w), Some(h)) if w > 0 && h > 0 => {
            let name = events.source.clone().unwrap_or_else(|| format!("AEDAT4 {w}x{h}"));
            Chip { class: name, layout: Layout::Davis, width: w, height: h }
        }
        _ => return Err("the event stream has no sensor size (sizeX, sizeY); give the chip".into()),
    };
    Ok((events, chip))
}

/// Decompress one packet (LZ4 or zstd frame) into `buf` from its start, at most 256 MiB;
/// returns the length of the content. `buf` keeps its length from call to call (at least the
/// content's), so that a reused buffer is not zeroed again.
pub(crate) fn inflate(
    compression: Compression,
    packet: &[u8],
    buf: &mut Vec<u8>,
) -> std::result::Result<usize, String> {
    let limit = MAX_PACKET as usize;
    let result = match compression {
        Compression::None => {
            buf.clear();
            buf.extend_from_slice(packet);
            Ok(buf.len())
        }
        Compression::Lz4 => super::lz4_frame::decompress(packet, buf, limit),
        Compression::Zstd => {
            buf.clear();
            // a panic in the third-party decoder on a hostile frame is a refused packet, never a
            // panic that crosses into Python (where it killed a live receiver thread)
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                match ruzstd::decoding::StreamingDecoder::new(packet) {
                    Ok(d) => d.take(limit as u64 + 1).read_to_end(buf).map_err(|e| e.to_string()),
                    Err(e) => Err(e.to_string()),
                }
            }))
            .unwrap_or_else(|_| Err("the zstd decoder failed on the frame".into()))
        }
    };
    let len = result.map_err(|why| {
        if why.contains("expands past") {
            "the packet expands past 256 MiB".to_string()
        } else {
            format!("cannot decompress the packet: {why}")
        }
    })?;
    if len > limit {
        return Err("the packet expands past 256 MiB".into());
    }
    Ok(len)
}

/// Append the events of an (inflated) event packet to `out`, checking coordinates against the
/// sensor and that time never goes back (`last_t` carries across packets). On an error `out`
/// is as before.
pub(crate) fn decode_packet(
    full: &[u8],
    sensor: (u16, u16),
    last_t: &mut Option<i64>,
    out: &mut OwnedEvents,
) -> std::result::Result<(), String> {
    append_events(packet_events(full, sensor, last_t)?, out)
}

/// The 16-byte `Event` structs of an (inflated) event packet, checked: coordinates inside the
/// sensor and time never going back (`last_t` carries across packets and moves on only when the
/// packet is good). One branch-free pass; only a packet that fails looks for its first bad event.
pub(crate) fn packet_events<'a>(
    full: &'a [u8],
    (width, height): (u16, u16),
    last_t: &mut Option<i64>,
) -> std::result::Result<&'a [u8], String> {
    // The packet is a size-prefixed flatbuffer: a u32 length, then the buffer.
    let prefixed = full.len() >= 4 && super::flatbuf::u32_at(full, 0).ok() == Some(full.len() as u32 - 4);
    let buf = if prefixed { &full[4..] } else { full };
    let (first, n) = match Table::root(buf).and_then(|t| t.vector_field(buf, 0, EVENT_BYTES)) {
        Ok(Some(v)) => v,
        Ok(None) => (0, 0),
        Err(why) => return Err(format!("bad event packet: {why}")),
    };
    let (w, h) = (i32::from(width), i32::from(height));
    let elements = &buf[first..first + n * EVENT_BYTES];
    let fields = |e: &[u8]| {
        let t = i64::from_le_bytes([e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7]]);
        let x = i32::from(i16::from_le_bytes([e[8], e[9]]));
        let y = i32::from(i16::from_le_bytes([e[10], e[11]]));
        (t, x, y)
    };
    let mut prev = last_t.unwrap_or(i64::MIN);
    let mut bad = false;
    for e in elements.chunks_exact(EVENT_BYTES) {
        let (t, x, y) = fields(e);
        bad |= (x as u32 >= w as u32) | (y as u32 >= h as u32) | (t < prev);
        prev = t;
    }
    if bad {
        let mut last = *last_t;
        for (k, e) in elements.chunks_exact(EVENT_BYTES).enumerate() {
            let (t, x, y) = fields(e);
            if !(0..w).contains(&x) || !(0..h).contains(&y) {
                return Err(format!("event {k} of the packet at ({x}, {y}) is outside the {w} x {h} sensor"));
            }
            if let Some(l) = last
                && t < l
            {
                return Err(format!("event {k} of the packet: timestamp decreases from {l} to {t} us"));
            }
            last = Some(t);
        }
    }
    if n > 0 {
        *last_t = Some(prev);
    }
    Ok(elements)
}

/// Append checked `Event` structs ([`packet_events`]) to `out`, fallibly.
fn append_events(elements: &[u8], out: &mut OwnedEvents) -> std::result::Result<(), String> {
    let (base, n) = (out.len(), elements.len() / EVENT_BYTES);
    out.try_resize(base + n, || format!("{n} more events")).map_err(|e| e.to_string())?;
    let cols = ColumnsOut {
        x: &mut out.x[base..],
        y: &mut out.y[base..],
        t: &mut out.t[base..],
        p: &mut out.p[base..],
    };
    write_events(elements, cols);
    Ok(())
}

/// Write checked `Event` structs ([`packet_events`]) to the start of `out` (room for them all),
/// each column in its own (vectorised) loop; returns how many.
fn write_events(elements: &[u8], out: ColumnsOut<'_>) -> usize {
    let n = elements.len() / EVENT_BYTES;
    let each = || elements.chunks_exact(EVENT_BYTES);
    for (x, e) in out.x[..n].iter_mut().zip(each()) {
        *x = u16::from_le_bytes([e[8], e[9]]);
    }
    for (y, e) in out.y[..n].iter_mut().zip(each()) {
        *y = u16::from_le_bytes([e[10], e[11]]);
    }
    for (t, e) in out.t[..n].iter_mut().zip(each()) {
        *t = i64::from_le_bytes([e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7]]);
    }
    for (p, e) in out.p[..n].iter_mut().zip(each()) {
        *p = e[12] != 0;
    }
    n
}
