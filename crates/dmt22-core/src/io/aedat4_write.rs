//! AEDAT 4 output, laid out as the DV software writes it: the magic line, a size-prefixed
//! `IOHeader` flatbuffer (LZ4, the data table's offset, the XML description of one event
//! stream), LZ4-framed size-prefixed `EventPacket`s (stream 0), and at the end the LZ4-framed
//! `FileDataTable` (offset, size, count and time span of every packet) that DV readers use to
//! seek. The header is written first with no data table (-1) and patched on `finish`. The file
//! is written under a temporary name and renamed, so an interrupted write leaves nothing.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::aedat4::MAGIC;
use super::aedat4_xml::event_description;
use super::atomic::{commit, create_temp, discard, put, put_unfinished};
use crate::error::{Error, Result};
use crate::events::Events;

/// Events per packet.
const PACKET_EVENTS: usize = 16_384;
/// `CompressionType::LZ4` of the IOHeader.
const LZ4: i32 = 1;
/// Offset, in the file, of the IOHeader's `dataTablePosition` (see [`io_header`]).
const TABLE_POSITION_AT: u64 = MAGIC.len() as u64 + 40;

/// One row of the data table.
struct Entry {
    offset: u64,
    size: u32,
    events: u64,
    first: i64,
    last: i64,
}

fn align8(n: usize) -> usize {
    n.div_ceil(8) * 8
}

/// The size-prefixed IOHeader flatbuffer (the layout dv-processing writes; i64 field at 40).
fn io_header(description: &str, table: i64) -> Vec<u8> {
    let text = description.as_bytes();
    let total = align8(52 + text.len() + 1);
    let mut b = Vec::with_capacity(total);
    b.extend(((total - 4) as u32).to_le_bytes());
    b.extend(24u32.to_le_bytes()); // root table at 4 + 24
    b.extend(b"IOHE");
    b.extend([0u8; 6]);
    for v in [10u16, 20, 4, 12, 8] {
        // vtable: its size, the table's size, compression, dataTablePosition, infoNode
        b.extend(v.to_le_bytes());
    }
    b.extend(10i32.to_le_bytes()); // table at 28, vtable at 18
    b.extend(LZ4.to_le_bytes());
    b.extend(12u32.to_le_bytes()); // the string at 48
    b.extend(table.to_le_bytes());
    b.extend((text.len() as u32).to_le_bytes());
    b.extend(text);
    b.resize(total, 0);
    b
}

/// The head of a size-prefixed flatbuffer whose root table holds one vector of `n` items, into
/// `out`: the size prefix `size`, the root offset, the identifier `id`, `pad` zero bytes, the
/// vtable (6, 8, 4), the table (its vtable offset, the offset 4 to the vector) and the vector's
/// length. The vector's items follow.
fn vector_root_head(out: &mut Vec<u8>, size: u32, id: &[u8; 4], pad: usize, n: usize) {
    out.extend(size.to_le_bytes());
    out.extend(((14 + pad) as u32).to_le_bytes());
    out.extend(id);
    out.extend(std::iter::repeat_n(0u8, pad));
    for v in [6u16, 8, 4] {
        out.extend(v.to_le_bytes());
    }
    out.extend(6i32.to_le_bytes());
    out.extend(4u32.to_le_bytes());
    out.extend((n as u32).to_le_bytes());
}

/// A size-prefixed `EventPacket` of `events[a..b]` into `out`.
fn event_packet(events: &Events<'_>, a: usize, b: usize, out: &mut Vec<u8>) {
    let n = b - a;
    out.clear();
    // root table at 4 + 16 = 20, vtable at 14, the vector at 28
    vector_root_head(out, (28 + 16 * n) as u32, b"EVTS", 2, n);
    let (x, y, t, p) = (events.x(), events.y(), events.t(), events.p());
    for i in a..b {
        out.extend(t[i].to_le_bytes());
        out.extend((x[i] as i16).to_le_bytes());
        out.extend((y[i] as i16).to_le_bytes());
        out.extend([u8::from(p[i]), 0, 0, 0]);
    }
}

/// The size-prefixed `FileDataTable` of `entries`: each row a 64-byte block (padding, its
/// vtable, its 44-byte table with the i64 fields 8-aligned).
fn data_table(entries: &[Entry]) -> Vec<u8> {
    let m = entries.len();
    let first = align8(36 + 4 * m);
    let total = first + 64 * m;
    let mut b = Vec::with_capacity(total);
    // root table at 4 + 20 = 24, vtable at 18, the vector at 32
    vector_root_head(&mut b, (total - 4) as u32, b"FTAB", 6, m);
    for k in 0..m {
        let at = 36 + 4 * k;
        b.extend(((first + 64 * k + 20 - at) as u32).to_le_bytes());
    }
    b.resize(first, 0);
    for e in entries {
        b.extend([0u8; 6]);
        // vtable: size, table size, ByteOffset, PacketInfo, NumElements, TimestampStart, End
        for v in [14u16, 44, 12, 4, 20, 28, 36] {
            b.extend(v.to_le_bytes());
        }
        b.extend(14i32.to_le_bytes());
        b.extend(0i32.to_le_bytes()); // PacketInfo: stream 0, size
        b.extend(e.size.to_le_bytes());
        b.extend((e.offset as i64).to_le_bytes());
        b.extend((e.events as i64).to_le_bytes());
        b.extend(e.first.to_le_bytes());
        b.extend(e.last.to_le_bytes());
    }
    b
}

fn lz4(bytes: &[u8], out: &mut Vec<u8>, path: &str) -> Result<()> {
    out.clear();
    let mut enc = lz4_flex::frame::FrameEncoder::new(std::mem::take(out));
    enc.write_all(bytes).map_err(|e| Error::io(path, e))?;
    *out = enc.finish().map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    Ok(())
}

/// A streaming AEDAT 4 writer: [`Writer::append`] chunks in time order, then [`Writer::finish`].
/// Dropped unfinished, it removes its temporary file.
pub struct Writer {
    target: PathBuf,
    tmp: PathBuf,
    path: String,
    file: Option<BufWriter<File>>,
    width: u16,
    height: u16,
    offset: u64,
    table: Vec<Entry>,
    last_t: Option<i64>,
    packet: Vec<u8>,
    packed: Vec<u8>,
}

impl Writer {
    /// Start writing `path` for a `width` x `height` sensor named `source` (the stream's
    /// `source` attribute, e.g. `DAVIS346_00000499`).
    pub fn create(path: &Path, width: u16, height: u16, source: &str) -> Result<Writer> {
        if width == 0 || height == 0 || width > 32_767 || height > 32_767 {
            return Err(Error::InvalidSensor {
                width: width.into(),
                height: height.into(),
                reason: "AEDAT 4 sensor sizes are 1..=32767 (i16 coordinates)",
            });
        }
        let shown = path.display().to_string();
        let (tmp, file) = create_temp(path)?;
        let mut w = Writer {
            target: path.to_path_buf(),
            tmp,
            path: shown,
            file: Some(BufWriter::with_capacity(1 << 20, file)),
            width,
            height,
            offset: 0,
            table: Vec::new(),
            last_t: None,
            packet: Vec::new(),
            packed: Vec::new(),
        };
        let header = io_header(&event_description(width, height, source, "LZ4"), -1);
        w.put(MAGIC)?;
        w.put(&header)?;
        Ok(w)
    }

    fn put(&mut self, bytes: &[u8]) -> Result<()> {
        put_unfinished(self.file.as_mut(), bytes, &self.path)?;
        self.offset += bytes.len() as u64;
        Ok(())
    }

    /// Append events (in time order, after those already written).
    pub fn append(&mut self, events: Events<'_>) -> Result<()> {
        super::check_append(&events, "sensor", (self.width, self.height), &self.path, self.last_t)?;
        for a in (0..events.len()).step_by(PACKET_EVENTS) {
            let b = (a + PACKET_EVENTS).min(events.len());
            let mut packet = std::mem::take(&mut self.packet);
            let mut packed = std::mem::take(&mut self.packed);
            event_packet(&events, a, b, &mut packet);
            let done = lz4(&packet, &mut packed, &self.path).and_then(|()| {
                let size = u32::try_from(packed.len()).map_err(|_| Error::InvalidConfig {
                    name: "packet",
                    reason: "a compressed packet is over 4 GiB".into(),
                })?;
                self.put(&0i32.to_le_bytes())?;
                self.put(&size.to_le_bytes())?;
                let offset = self.offset;
                self.put(&packed)?;
                let t = events.t();
                self.table.push(Entry { offset, size, events: (b - a) as u64, first: t[a], last: t[b - 1] });
                Ok(())
            });
            (self.packet, self.packed) = (packet, packed);
            done?;
        }
        if let Some(&last) = events.t().last() {
            self.last_t = Some(last);
        }
        Ok(())
    }

    /// Write the data table, patch the header, sync and move the file to its name.
    pub fn finish(mut self) -> Result<()> {
        let table_at = self.offset;
        let mut packed = Vec::new();
        lz4(&data_table(&self.table), &mut packed, &self.path)?;
        self.put(&packed)?;
        let Some(mut w) = self.file.take() else { unreachable!("put checked the file") };
        let path = self.path.clone();
        let done = (|| {
            w.seek(SeekFrom::Start(TABLE_POSITION_AT)).map_err(|e| Error::io(&path, e))?;
            put(&mut w, &(table_at as i64).to_le_bytes(), &path)?;
            w.into_inner().map_err(|e| Error::io(&path, e.into_error()))
        })();
        match done {
            // commit syncs, renames and keeps an existing file's permissions; it removes the
            // temporary file when it fails
            Ok(file) => commit(&self.tmp, file, &self.target),
            Err(e) => {
                discard(&self.tmp);
                Err(e)
            }
        }
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            discard(&self.tmp);
        }
    }
}

/// Write `events` as AEDAT 4 for a sensor named `source`, atomically (see [`Writer`]).
pub fn write(path: &Path, events: Events<'_>, source: &str) -> Result<()> {
    let mut writer = Writer::create(path, events.width(), events.height(), source)?;
    writer.append(events)?;
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::super::aedat4::{Compression, Reader};
    use super::*;

    #[test]
    fn written_files_read_back_with_their_table() {
        let n = 40_000;
        let t: Vec<i64> = (0..n as i64).map(|i| 10 + i * 7).collect();
        let x: Vec<u16> = (0..n).map(|i| (i % 346) as u16).collect();
        let y: Vec<u16> = (0..n).map(|i| (i % 260) as u16).collect();
        let p: Vec<bool> = (0..n).map(|i| i % 3 == 0).collect();
        let path = std::env::temp_dir().join(format!("dmt22-aedat4w-{}.aedat4", std::process::id()));
        let ev = Events::new(&x, &y, &t, &p, 346, 260).unwrap();
        let mut w = Writer::create(&path, 346, 260, "DAVIS346_test").unwrap();
        w.append(ev.slice(0, 100)).unwrap();
        w.append(ev.slice(100, n)).unwrap();
        assert!(!path.exists(), "nothing under the final name before finish");
        w.finish().unwrap();
        for piece in [1_000, 25_000, n] {
            let mut r = Reader::open(&path, None).unwrap();
            let back = crate::io::chunks::read_in_pieces(&mut r, piece);
            assert_eq!((&back.x, &back.y, &back.t, &back.p), (&x, &y, &t, &p), "piece {piece}");
        }
        let mut r = Reader::open(&path, None).unwrap();
        let back = r.read_all().unwrap();
        assert_eq!((back.x, back.y, back.t, back.p), (x, y, t, p));
        let h = r.header();
        assert_eq!(h.compression, Compression::Lz4);
        let len = std::fs::metadata(&path).unwrap().len();
        assert!(h.data_table.is_some_and(|at| at < len));
        assert_eq!((r.chip().width, r.chip().height, r.chip().class.as_str()), (346, 260, "DAVIS346_test"));
        assert_eq!(r.counts().truncated_bytes, 0);
        let _ = std::fs::remove_file(&path);
        let mut w = Writer::create(&path, 346, 260, "x").unwrap();
        assert!(matches!(
            w.append(Events::new(&[1], &[1], &[5], &[true], 640, 480).unwrap()),
            Err(Error::InvalidConfig { name: "sensor", .. })
        ));
        drop(w);
        assert!(!path.exists());
    }
}
