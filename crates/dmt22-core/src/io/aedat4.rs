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
//! Decompression is done by `lz4_flex` and `ruzstd` (pure Rust); the flatbuffer tables are read
//! with bounds-checked offsets (`flatbuf`). A packet may expand to at most 256 MiB, so a
//! corrupt or hostile file cannot make the reader allocate without bound.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::chip::{Chip, Layout};
use super::chunks::{Chunked, DecodeBlocks};
use super::flatbuf::Table;
use crate::error::{Error, Result};
use crate::events::OwnedEvents;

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

pub use super::aedat4_write::{Writer, write};
pub use super::aedat4_xml::streams_of;

/// Which stream of a file to read events from: its id, or its `originalOutputName`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StreamChoice {
    Id(i32),
    Name(String),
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
    inflated: Vec<u8>,
    last_t: Option<i64>,
    counts: ReadCounts,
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
        let shown = path.display().to_string();
        let bad = |offset: u64, reason: String| Error::BadFile { path: shown.clone(), offset, reason };
        let (mut file, len, _) = super::open_regular(path)?;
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
            last_t: None,
            counts: ReadCounts::default(),
        }))
    }
}

impl Decoder {
    fn bad(&self, offset: u64, reason: String) -> Error {
        Error::BadFile { path: self.path.clone(), offset, reason }
    }

    /// Decompress the packet read into `self.packet`, into `self.inflated`.
    fn inflate(&mut self, at: u64) -> Result<()> {
        if self.header.compression == Compression::None {
            std::mem::swap(&mut self.inflated, &mut self.packet);
            return Ok(());
        }
        inflate(self.header.compression, &self.packet, &mut self.inflated).map_err(|why| self.bad(at, why))
    }
}

super::reader::decode_from_fields!(Decoder, Header, |h| h.description.lines().map(str::to_string).collect());

impl DecodeBlocks for Decoder {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        loop {
            let left = self.end.saturating_sub(self.offset);
            if left == 0 {
                return Ok(false);
            }
            let at = self.offset;
            if left < 8 {
                self.counts.truncated_bytes = left;
                self.offset = self.end;
                return Ok(false);
            }
            let mut head = [0u8; 8];
            self.file.read_exact(&mut head).map_err(|e| Error::io(&self.path, e))?;
            let stream = i32::from_le_bytes([head[0], head[1], head[2], head[3]]);
            let size = u64::from(u32::from_le_bytes([head[4], head[5], head[6], head[7]]));
            if size > MAX_PACKET {
                return Err(self.bad(at, format!("a packet of {size} bytes is larger than 256 MiB")));
            }
            if size > left - 8 {
                // The file ends inside its last packet: keep the complete ones (the caller warns).
                self.counts.truncated_bytes = left;
                self.offset = self.end;
                return Ok(false);
            }
            self.offset = at + 8 + size;
            if stream != self.stream {
                self.file.seek(SeekFrom::Start(self.offset)).map_err(|e| Error::io(&self.path, e))?;
                self.counts.skipped += 1;
                continue;
            }
            self.packet.resize(size as usize, 0);
            self.file.read_exact(&mut self.packet).map_err(|e| Error::io(&self.path, e))?;
            self.inflate(at)?;
            let chip = (self.chip.width, self.chip.height);
            decode_packet(&self.inflated, chip, &mut self.last_t, out).map_err(|why| self.bad(at, why))?;
            return Ok(true);
        }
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
            .map(|s| format!("{} {:?} ({})", s.id, s.name.as_deref().unwrap_or(""), s.kind))
            .collect();
        return Err(format!("no stream {choice:?} is described; the streams are: {}", known.join(", ")));
    };
    if found.kind != "EVTS" {
        return Err(format!(
            "stream {} ({:?}) holds {}, not events (EVTS)",
            found.id, found.name, found.kind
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

/// Decompress one packet (LZ4 or zstd frame) into `out`, at most 256 MiB.
pub(crate) fn inflate(
    compression: Compression,
    packet: &[u8],
    out: &mut Vec<u8>,
) -> std::result::Result<(), String> {
    out.clear();
    let limit = MAX_PACKET + 1;
    let result = match compression {
        Compression::None => {
            out.extend_from_slice(packet);
            Ok(0)
        }
        Compression::Lz4 => {
            lz4_flex::frame::FrameDecoder::new(packet).take(limit).read_to_end(out).map_err(|e| e.to_string())
        }
        Compression::Zstd => match ruzstd::decoding::StreamingDecoder::new(packet) {
            Ok(d) => d.take(limit).read_to_end(out).map_err(|e| e.to_string()),
            Err(e) => Err(e.to_string()),
        },
    };
    result.map_err(|why| format!("cannot decompress the packet: {why}"))?;
    if out.len() as u64 > MAX_PACKET {
        return Err("the packet expands past 256 MiB".into());
    }
    Ok(())
}

/// Append the events of an (inflated) event packet to `out`, checking coordinates against the
/// sensor and that time never goes back (`last_t` carries across packets). On an error `out`
/// is as before.
pub(crate) fn decode_packet(
    full: &[u8],
    (width, height): (u16, u16),
    last_t: &mut Option<i64>,
    out: &mut OwnedEvents,
) -> std::result::Result<(), String> {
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
    // One branch-free checking pass, then each column decoded in its own (vectorised) loop
    // straight into the output; only a packet that fails looks for its first bad event.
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
    out.try_reserve(n, || format!("{n} more events")).map_err(|e| e.to_string())?;
    let each = || elements.chunks_exact(EVENT_BYTES);
    out.x.extend(each().map(|e| u16::from_le_bytes([e[8], e[9]])));
    out.y.extend(each().map(|e| u16::from_le_bytes([e[10], e[11]])));
    out.t.extend(each().map(|e| i64::from_le_bytes([e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7]])));
    out.p.extend(each().map(|e| e[12] != 0));
    if n > 0 {
        *last_t = Some(prev);
    }
    Ok(())
}
