//! jAER AEDAT 2.0: the raw format of the DMT22 and EDAT24 recordings.
//!
//! A header of lines starting with `#` (first `#!AER-DAT2.0`, jAER ends it with
//! `#End Of ASCII Header`; lines are bytes, UTF-8 or Latin-1 user and host names), then big-endian records of (u32 address, i32 timestamp in us).
//! Addresses decode per chip: the DAVIS (240C, 346) and DVS128 layouts of `chip.rs`. DAVIS records with
//! bit 31 set (APS and IMU samples) and DVS records with bit 10 set (external input) are not
//! polarity events: they are skipped and counted. Timestamps are 32-bit and wrap every
//! 2^32 us (~71.6 min); they are unwrapped to i64 over the polarity events, and a decrease that
//! is not a wrap is an error naming the byte offset.
//!
//! Reading is streamed in blocks of 32 Ki records (256 KiB, in L2), so memory stays bounded
//! whatever the file size. A block of polarity events only, in range and in time order (the usual
//! case) is decoded column by column straight into the output (vectorised loops, the checks
//! folded in); any other block takes the record-by-record path that skips, unwraps and names
//! errors. Both write into columns the caller gives ([`Chunked::read_into`]: the bindings
//! allocate them in numpy, one record of room per record on disk) or that grow block by block
//! through fallible reservations (the `Vec` API). A file whose data part is not a whole number of records is read up to the
//! last complete record and the reader reports the truncated bytes (the caller warns).

use std::fs::File;
use std::io::Read;
use std::path::Path;

use super::OpenFile;
use super::ascii_header::{self, Lines, MAX_HEADER, Opened, is_text};
use super::atomic::put_unfinished;
use super::chunks::{Block, Chunked, DecodeBlocks, tail};
use super::wrap32::check_times;
use crate::error::{Error, Result};
use crate::events::{Events, OwnedEvents};
use crate::filters::ColumnsOut;

use super::chip::{Address, Chip, Layout};
use super::wrap32::{Clock, Step};

/// First line of every AEDAT 2.0 file.
pub const MAGIC: &[u8] = b"#!AER-DAT2.0";
const END_OF_HEADER: &[u8] = b"#End Of ASCII Header";
/// Bytes per record.
pub const RECORD_BYTES: u64 = 8;
const BLOCK_RECORDS: usize = 1 << 15;

pub use super::ascii_header::Header;

/// Parse the header at the start of `head` (the first bytes of the file, up to 1 MiB); its
/// `chip` is the class the `#AEChip:` line names. Errors name `path` and the offset of the bad
/// byte.
pub fn parse_header(head: &[u8], path: &str) -> Result<Header> {
    let mut h = Lines::start(head, path, MAGIC, "AEDAT 2.0")?;
    // no end marker and nothing after the header: an empty recording
    while h.pos < head.len() && head[h.pos] == b'#' {
        let Some((line, next)) = h.line() else {
            if head.len() >= MAX_HEADER {
                return Err(h.bad("the header does not end within 1 MiB".into()));
            }
            // a last '#' line with no line end: header only if it is text
            if is_text(&head[h.pos..]) {
                h.keep(line_text(&head[h.pos..]), head.len());
            }
            break;
        };
        // Without an end marker, a record can start with '#' (0x23): a header line is text.
        if !is_text(line) {
            break;
        }
        let text = line_text(line);
        let body = text.trim_start_matches('#').trim_start();
        if let Some(class) = body.strip_prefix("AEChip:") {
            h.header.chip = Some(class.trim().to_string());
        }
        h.keep(text, next);
        if line == END_OF_HEADER {
            return Ok(h.done());
        }
    }
    if h.pos >= MAX_HEADER {
        // the read stopped at 1 MiB inside the header: what follows is not known to be records
        return Err(h.bad("the header does not end within 1 MiB".into()));
    }
    Ok(h.done())
}

/// A header line as text: UTF-8 when it is valid UTF-8, else Latin-1 (one char per byte).
fn line_text(line: &[u8]) -> String {
    match std::str::from_utf8(line) {
        Ok(s) => s.to_string(),
        Err(_) => line.iter().map(|&b| char::from(b)).collect(),
    }
}

pub use super::ReadCounts;

/// The AEDAT 2.0 block decoder behind [`Reader`].
pub struct Decoder {
    /// The file, its header and sensor, and the name errors show.
    src: Opened,
    /// Offset of the next unread record.
    offset: u64,
    /// Offset where the complete records end.
    data_end: u64,
    raw: Vec<u8>,
    clock: Clock,
    counts: ReadCounts,
    /// Whether a read of the whole rest may still try threads (false once a try failed).
    parallel: bool,
}

/// A streaming AEDAT 2.0 reader: [`Chunked::next_chunk`], [`Chunked::read_all`].
pub type Reader = Chunked<Decoder>;

impl Chunked<Decoder> {
    /// Open `path` and parse its header. `chip` overrides the header's `#AEChip:` line (needed
    /// when it is missing or names an unknown chip).
    pub fn open(path: &Path, chip: Option<Chip>) -> Result<Reader> {
        Self::open_file(OpenFile::open(path)?, chip)
    }

    /// [`Chunked::open`] of a file already open.
    pub fn open_file(file: OpenFile, chip: Option<Chip>) -> Result<Reader> {
        let src = ascii_header::open(file, chip, parse_header, "#AEChip")?;
        let records = (src.len - src.header.data_offset) / RECORD_BYTES;
        let data_end = src.header.data_offset + records * RECORD_BYTES;
        let counts = ReadCounts { truncated_bytes: src.len - data_end, ..Default::default() };
        Ok(Chunked::new(Decoder {
            offset: src.header.data_offset,
            data_end,
            src,
            raw: Vec::new(),
            clock: Clock::default(),
            counts,
            parallel: true,
        }))
    }

    /// Number of complete records in the file (polarity or not).
    pub fn records(&self) -> u64 {
        (self.decoder.data_end - self.decoder.src.header.data_offset) / RECORD_BYTES
    }
}

super::reader::decode_from_fields!(Decoder.src, Header, |h| h.lines.clone());

impl DecodeBlocks for Decoder {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        let Some(n) = self.read_block()? else { return Ok(false) };
        let base = out.len();
        out.try_resize(base + n, || format!("{}: events", self.src.shown))?;
        let cols = ColumnsOut {
            x: &mut out.x[base..],
            y: &mut out.y[base..],
            t: &mut out.t[base..],
            p: &mut out.p[base..],
        };
        let decoded = self.decode_into(cols);
        out.resize(base + *decoded.as_ref().unwrap_or(&0));
        decoded.map(|_| true)
    }

    fn decode_block_into(&mut self, out: ColumnsOut<'_>, spill: &mut OwnedEvents) -> Result<Block> {
        if self.next_block_records() > out.x.len() {
            return Ok(if self.decode_block(spill)? { Block::Spilled } else { Block::End });
        }
        let left = self.events_room() as usize;
        let threads = read_threads();
        #[cfg(unix)]
        if self.parallel && left >= PARALLEL_RECORDS && left <= out.x.len() && threads > 1 {
            let mut out = out;
            if self.decode_rest_parallel(&mut out, left, threads) {
                return Ok(Block::Into(left));
            }
            self.parallel = false; // once: the rest goes block by block
            return self.decode_one_into(out);
        }
        self.decode_one_into(out)
    }

    fn events_room(&self) -> u64 {
        (self.data_end - self.offset) / RECORD_BYTES
    }
}

/// Address and timestamp of a big-endian record.
#[inline(always)]
fn record(rec: &[u8]) -> (u32, u32) {
    (
        u32::from_be_bytes([rec[0], rec[1], rec[2], rec[3]]),
        u32::from_be_bytes([rec[4], rec[5], rec[6], rec[7]]),
    )
}

impl Decoder {
    /// The next block into `out` (room for all its records).
    fn decode_one_into(&mut self, out: ColumnsOut<'_>) -> Result<Block> {
        match self.read_block()? {
            None => Ok(Block::End),
            Some(_) => self.decode_into(out).map(Block::Into),
        }
    }

    /// Records in the next block (0 at the end).
    fn next_block_records(&self) -> usize {
        (((self.data_end - self.offset) / RECORD_BYTES) as usize).min(BLOCK_RECORDS)
    }

    /// Read the next block of records into `raw`: how many, None at the end.
    fn read_block(&mut self) -> Result<Option<usize>> {
        let n = self.next_block_records();
        if n == 0 {
            return Ok(None);
        }
        self.raw.resize(n * RECORD_BYTES as usize, 0);
        self.src.file.read_exact(&mut self.raw).map_err(|e| Error::io(&self.src.shown, e))?;
        Ok(Some(n))
    }

    /// Decode the block in `raw` into `out` (room for every record of it); the events written.
    fn decode_into(&mut self, mut out: ColumnsOut<'_>) -> Result<usize> {
        let n = self.raw.len() / RECORD_BYTES as usize;
        let written = if self.decode_fast(&mut out) { n } else { self.decode_records(&mut out)? };
        self.offset += (n as u64) * RECORD_BYTES;
        Ok(written)
    }

    /// The block in `raw` by [`decode_fast`], moving the clock on when it succeeds.
    fn decode_fast(&mut self, out: &mut ColumnsOut<'_>) -> bool {
        match decode_fast(&self.raw, out, &self.src.chip, self.clock) {
            Some(last) => {
                self.clock.prev = last.or(self.clock.prev);
                true
            }
            None => false,
        }
    }

    /// Decode all `left` records that remain (room for them in `out`) on `threads` threads,
    /// each a range of whole blocks read with `pread` and decoded by [`decode_fast`]: true when
    /// every block passes it and each range starts at or after the time the one before ends.
    /// False otherwise (a skip, a wrap, a bad record, a failed read): nothing is consumed and
    /// the caller decodes block by block, which handles or names it.
    #[cfg(unix)]
    fn decode_rest_parallel(&mut self, out: &mut ColumnsOut<'_>, left: usize, threads: usize) -> bool {
        let per = range_records(left, threads);
        let (mut ranges, mut rest, mut at) = (Vec::new(), tail(out, 0), self.offset);
        while !rest.x.is_empty() {
            let k = per.min(rest.x.len());
            let (here, next) = split(rest, k);
            ranges.push((at, here));
            (rest, at) = (next, at + (k as u64) * RECORD_BYTES);
        }
        let (file, chip, clock) = (&self.src.file, &self.src.chip, self.clock);
        let ends: Vec<Option<(u32, u32)>> = std::thread::scope(|s| {
            let mut ranges = ranges.into_iter();
            let first = ranges.next();
            let others: Vec<_> = ranges
                .map(|(at, o)| {
                    s.spawn(move || decode_range(file, at, o, chip, Clock { prev: None, ..clock }))
                })
                .collect();
            let mut ends = vec![first.and_then(|(at, o)| decode_range(file, at, o, chip, clock))];
            ends.extend(others.into_iter().map(|h| h.join().ok().flatten()));
            ends
        });
        let Some(ends) = ends.into_iter().collect::<Option<Vec<_>>>() else { return false };
        if ends.windows(2).any(|w| w[1].0 < w[0].1) {
            return false;
        }
        self.offset = self.data_end;
        self.clock.prev = ends.last().map(|e| e.1).or(self.clock.prev);
        true
    }

    /// The block in `raw` record by record: skips what is not a polarity event, unwraps
    /// timestamps and names the first bad record. Returns the events written to `out`.
    fn decode_records(&mut self, out: &mut ColumnsOut<'_>) -> Result<usize> {
        let start = self.offset;
        let mut k = 0;
        for (i, rec) in self.raw.chunks_exact(RECORD_BYTES as usize).enumerate() {
            let (a, ts) = record(rec);
            let Address::Polarity { x, y, on } = self.src.chip.decode(a) else {
                self.counts.skipped += 1;
                continue;
            };
            if x >= self.src.chip.width || y >= self.src.chip.height {
                return Err(Error::BadFile {
                    path: self.src.shown.clone(),
                    offset: start + i as u64 * RECORD_BYTES,
                    reason: format!(
                        "event at ({x}, {y}) is outside the {} x {} sensor of {}",
                        self.src.chip.width, self.src.chip.height, self.src.chip.class
                    ),
                });
            }
            match self.clock.take(ts) {
                Step::Forward => {}
                Step::Wrap => self.counts.wraps += 1,
                Step::Back(prev) => {
                    return Err(Error::BadFile {
                        path: self.src.shown.clone(),
                        offset: start + i as u64 * RECORD_BYTES + 4,
                        reason: format!("timestamp decreases from {prev} to {ts} us"),
                    });
                }
            }
            (out.x[k], out.y[k], out.t[k], out.p[k]) = (x, y, self.clock.t(ts), on);
            k += 1;
        }
        Ok(k)
    }
}

/// Records from which a whole read of the rest is split among threads (16 MiB; 512 KiB in the
/// tests, so that they split their files).
const PARALLEL_RECORDS: usize = if cfg!(test) { 1 << 16 } else { 1 << 21 };

/// Records per thread when `left` records are split among `threads`: whole blocks.
fn range_records(left: usize, threads: usize) -> usize {
    left.div_ceil(threads).div_ceil(BLOCK_RECORDS) * BLOCK_RECORDS
}

/// The threads a read splits among: the cores, at most 4.
fn read_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get()).min(4)
}

/// `out` split at `k`: the first `k` slots and the rest.
fn split<'a>(out: ColumnsOut<'a>, k: usize) -> (ColumnsOut<'a>, ColumnsOut<'a>) {
    let ((x0, x1), (y0, y1)) = (out.x.split_at_mut(k), out.y.split_at_mut(k));
    let ((t0, t1), (p0, p1)) = (out.t.split_at_mut(k), out.p.split_at_mut(k));
    (ColumnsOut { x: x0, y: y0, t: t0, p: p0 }, ColumnsOut { x: x1, y: y1, t: t1, p: p1 })
}

/// The records from byte `at` on, one per slot of `out`, read block by block with `pread` and
/// decoded by [`decode_fast`] after `clock`: the first and last raw timestamps, or None when a
/// block fails it or a read fails.
#[cfg(unix)]
fn decode_range(
    file: &File,
    at: u64,
    mut out: ColumnsOut<'_>,
    chip: &Chip,
    mut clock: Clock,
) -> Option<(u32, u32)> {
    use std::os::unix::fs::FileExt;
    let mut raw = vec![0u8; BLOCK_RECORDS * RECORD_BYTES as usize];
    let (mut done, mut first) = (0, None);
    while done < out.x.len() {
        let k = (out.x.len() - done).min(BLOCK_RECORDS);
        let raw = &mut raw[..k * RECORD_BYTES as usize];
        file.read_exact_at(raw, at + (done as u64) * RECORD_BYTES).ok()?;
        let last = decode_fast(raw, &mut tail(&mut out, done), chip, clock)?;
        first = first.or(Some(record(raw).1));
        clock.prev = last;
        done += k;
    }
    Some((first?, clock.prev?))
}

/// The records in `raw` when they are polarity events only, inside the sensor, with
/// timestamps that never decrease (from `clock.prev` on): each column is decoded in its own
/// branch-free loop straight into `out` (vectorised), the checks folded in. Returns the last
/// raw timestamp (None for no records); None when a check fails (`out` then holds garbage,
/// rewritten by the record path).
#[allow(clippy::option_option)]
fn decode_fast(raw: &[u8], out: &mut ColumnsOut<'_>, chip: &Chip, clock: Clock) -> Option<Option<u32>> {
    let (other_bits, x_shift, x_mask, y_shift, y_mask) = match chip.layout {
        Layout::Davis => (1u32 << 31 | 1 << 10, 12, 0x3FF, 22, 0x1FF),
        Layout::Dvs128 => (0xFFFF_8000, 1, 0x7F, 8, 0x7F),
    };
    let (p_bit, p_on) = match chip.layout {
        Layout::Davis => (11, 1),
        Layout::Dvs128 => (0, 0),
    };
    let (w, h) = (u32::from(chip.width), u32::from(chip.height));
    let n = raw.len() / RECORD_BYTES as usize;
    let recs = || raw.chunks_exact(RECORD_BYTES as usize).map(record);
    let (mut other, mut outside) = (0u32, 0u32);
    for ((x, y), (a, _)) in out.x[..n].iter_mut().zip(&mut out.y[..n]).zip(recs()) {
        let (ax, ay) = ((a >> x_shift) & x_mask, (a >> y_shift) & y_mask);
        other |= a & other_bits;
        outside |= u32::from(ax >= w) | u32::from(ay >= h);
        *x = ax as u16;
        *y = ay as u16;
    }
    for (p, (a, _)) in out.p[..n].iter_mut().zip(recs()) {
        *p = (a >> p_bit) & 1 == p_on;
    }
    let high = clock.high;
    for (t, (_, ts)) in out.t[..n].iter_mut().zip(recs()) {
        *t = high + i64::from(ts);
    }
    // time order: each timestamp against the one before (the previous block's last), as
    // the sign bit of the difference (64-bit compares are not in SSE2; subtracts are)
    let first = recs().next().map_or(0, |(_, ts)| ts);
    let mut down = u64::from(clock.prev.is_some_and(|prev| first < prev));
    let t = &out.t[..n];
    for (a, b) in t.iter().zip(t.get(1..).unwrap_or_default()) {
        down |= (b.wrapping_sub(*a) as u64) >> 63;
    }
    if other != 0 || outside != 0 || down != 0 {
        return None;
    }
    Some(n.checked_sub(1).map(|last| (out.t[last] - high) as u32))
}

/// The header dmt22 writes: the lines jAER writes, CRLF line ends.
fn header_text(chip: &Chip) -> String {
    let lines = [
        "#!AER-DAT2.0".to_string(),
        format!("# This is a raw AE data file created by dmt22 {}", env!("CARGO_PKG_VERSION")),
        "# Data format is int32 address, int32 timestamp (8 bytes total), repeated for each event"
            .to_string(),
        "# Timestamps tick is 1 us".to_string(),
        format!("#AEChip: {}", chip.class),
        String::from_utf8_lossy(END_OF_HEADER).into_owned(),
    ];
    lines.iter().map(|l| format!("{l}\r\n")).collect()
}

/// A streaming AEDAT 2.0 writer: appends chunks to a temporary file beside the target and
/// renames it on [`Writer::finish`]; dropped unfinished, it removes the temporary file.
/// Timestamps are stored modulo 2^32 us, as jAER does; a reader unwraps them, so a stream
/// starting in `0..2^32` us with gaps under 2^31 us reads back exactly. A negative time or a
/// gap of 2^31 us or more (35.8 min: a wrap the reader could not tell from a step back) would
/// read back as other times, so it is an [`Error::NotWritable`] before anything is written.
pub struct Writer {
    target: std::path::PathBuf,
    tmp: std::path::PathBuf,
    path: String,
    file: Option<std::io::BufWriter<File>>,
    chip: Chip,
    last_t: Option<i64>,
    buf: Vec<u8>,
}

impl Writer {
    /// Start writing `path` for `chip` (the header is written now).
    pub fn create(path: &Path, chip: Chip) -> Result<Writer> {
        let shown = path.display().to_string();
        let (tmp, file) = super::atomic::create_temp(path)?;
        let mut w = Writer {
            target: path.to_path_buf(),
            tmp,
            path: shown,
            file: Some(std::io::BufWriter::with_capacity(1 << 20, file)),
            chip,
            last_t: None,
            buf: Vec::with_capacity(BLOCK_RECORDS * RECORD_BYTES as usize),
        };
        let header = header_text(&w.chip);
        w.put(header.as_bytes())?;
        Ok(w)
    }

    fn put(&mut self, bytes: &[u8]) -> Result<()> {
        put_unfinished(self.file.as_mut(), bytes, &self.path)
    }

    /// Append events (after those already written).
    pub fn append(&mut self, events: Events<'_>) -> Result<()> {
        let sensor = (self.chip.width, self.chip.height);
        super::check_append(&events, "chip", sensor, &self.chip.class, self.last_t)?;
        check_times(events.t(), self.last_t, "AEDAT 2.0", "write .aedat4 or .npz")?;
        for start in (0..events.len()).step_by(BLOCK_RECORDS) {
            let end = (start + BLOCK_RECORDS).min(events.len());
            let mut buf = std::mem::take(&mut self.buf);
            buf.clear();
            for i in start..end {
                let a = self.chip.encode(events.x()[i], events.y()[i], events.p()[i]);
                buf.extend_from_slice(&a.to_be_bytes());
                buf.extend_from_slice(&(events.t()[i] as u32).to_be_bytes());
            }
            let written = self.put(&buf);
            self.buf = buf;
            written?;
        }
        if let Some(&last) = events.t().last() {
            self.last_t = Some(last);
        }
        Ok(())
    }

    /// Flush, sync and move the file to its name.
    pub fn finish(mut self) -> Result<()> {
        let w = self.file.take().ok_or_else(|| Error::InvalidConfig {
            name: "writer",
            reason: format!("{} is already finished", self.path),
        })?;
        let file = match w.into_inner() {
            Ok(file) => file,
            Err(e) => {
                super::atomic::discard(&self.tmp);
                return Err(Error::io(&self.path, e.into_error()));
            }
        };
        super::atomic::commit(&self.tmp, file, &self.target)
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            super::atomic::discard(&self.tmp);
        }
    }
}

/// Write `events` as AEDAT 2.0 for `chip`, atomically (see [`Writer`]). Errors when an event
/// lies outside the chip's sensor.
pub fn write(path: &Path, events: Events<'_>, chip: &Chip) -> Result<()> {
    let mut w = Writer::create(path, chip.clone())?;
    w.append(events)?;
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file_with(bytes: &[u8]) -> (tempdir::Dir, std::path::PathBuf) {
        let dir = tempdir::Dir::new();
        let path = dir.0.join("f.aedat");
        std::fs::write(&path, bytes).unwrap();
        (dir, path)
    }

    /// A throwaway folder under the system temp dir, removed on drop.
    mod tempdir {
        pub struct Dir(pub std::path::PathBuf);
        impl Dir {
            pub fn new() -> Dir {
                static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
                let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let p = std::env::temp_dir().join(format!("dmt22-aedat2-{}-{n}", std::process::id()));
                std::fs::create_dir_all(&p).unwrap();
                Dir(p)
            }
        }
        impl Drop for Dir {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    fn record(a: u32, t: u32) -> [u8; 8] {
        let mut r = [0; 8];
        r[..4].copy_from_slice(&a.to_be_bytes());
        r[4..].copy_from_slice(&t.to_be_bytes());
        r
    }

    #[test]
    fn header_ends_at_the_marker_even_if_data_starts_with_a_hash() {
        let chip = Chip::davis240c();
        let mut bytes = header_text(&chip).into_bytes();
        let data_offset = bytes.len();
        // y = 141 puts 0x23 ('#') in the first byte of the address
        bytes.extend(record(chip.encode(5, 141, true), 7));
        let h = parse_header(&bytes, "f").unwrap();
        assert_eq!(h.data_offset as usize, data_offset);
        assert_eq!(h.chip.as_deref(), Some("eu.seebetter.ini.chips.davis.DAVIS240C"));
        assert_eq!(bytes[data_offset], b'#');
    }

    #[test]
    fn header_without_marker_stops_at_binary() {
        let mut bytes = b"#!AER-DAT2.0\r\n# AEChip: DVS128\r\n".to_vec();
        bytes.extend(record(0x2300_0101, 9)); // starts with '#' then binary
        let h = parse_header(&bytes, "f").unwrap();
        assert_eq!(h.data_offset, 32);
        assert_eq!(h.chip.as_deref(), Some("DVS128"));
        let err = parse_header(b"#!AER-DAT3.1\r\n", "f.aedat").unwrap_err().to_string();
        assert!(err.contains("f.aedat: at byte 0: not an AEDAT 2.0 file"), "{err}");
    }

    /// A header that fills the first 1 MiB (what is read of it) without its end marker may go
    /// on past it: its tail must not be decoded as records. With the marker last it is a header.
    #[test]
    fn a_header_of_exactly_1_mib_is_refused() {
        let filled = |last: &[u8]| {
            let mut bytes = b"#!AER-DAT2.0\r\n# AEChip: DVS128\r\n".to_vec();
            while bytes.len() + last.len() < MAX_HEADER {
                let room = MAX_HEADER - last.len() - bytes.len();
                let line = if room >= 200 {
                    100
                } else if room > 100 {
                    room - 50
                } else {
                    room
                };
                bytes.push(b'#');
                bytes.extend(std::iter::repeat_n(b'x', line - 2));
                bytes.push(b'\n');
            }
            bytes.extend(last);
            assert_eq!(bytes.len(), MAX_HEADER);
            bytes
        };
        let err = parse_header(&filled(b""), "f").unwrap_err().to_string();
        assert!(err.contains("does not end within 1 MiB"), "{err}");
        let mut marker = END_OF_HEADER.to_vec();
        marker.extend(b"\r\n");
        assert_eq!(parse_header(&filled(&marker), "f").unwrap().data_offset as usize, MAX_HEADER);
    }

    #[test]
    fn non_ascii_header_lines_neither_end_the_header_nor_hide_the_chip() {
        let chip = Chip::from_name("DAVIS346").unwrap();
        for (user, shown) in [(&b"J\xc3\xbcrgen"[..], "Jürgen"), (&b"J\xfcrgen"[..], "Jürgen")] {
            let mut bytes = b"#!AER-DAT2.0\r\n# User name: ".to_vec();
            bytes.extend(user);
            bytes.extend(b"\r\n# Path: C:\\Users\\");
            bytes.extend(user);
            bytes.extend(b"\r\n#AEChip: eu.seebetter.ini.chips.davis.Davis346blue\r\n");
            let with_marker = [&bytes[..], b"#End Of ASCII Header\r\n"].concat();
            for head in [with_marker, bytes.clone()] {
                let mut file = head.clone();
                file.extend(record(chip.encode(345, 259, true), 7));
                let h = parse_header(&file, "f").unwrap();
                assert_eq!(h.data_offset as usize, head.len());
                assert_eq!(h.lines[1], format!("# User name: {shown}"));
                assert_eq!(h.chip.as_deref(), Some("eu.seebetter.ini.chips.davis.Davis346blue"));
                let (_d, path) = file_with(&file);
                let mut r = Reader::open(&path, None).unwrap();
                assert_eq!((r.chip().width, r.chip().height), (346, 260));
                assert_eq!(r.read_all().unwrap().x, vec![345]);
            }
        }
    }

    #[test]
    fn round_trip_with_wraps_skips_and_truncation() {
        let chip = Chip::davis240c();
        let t: Vec<i64> = vec![0, 5, (1 << 32) - 1, 1 << 32, (1 << 32) + 7, 3 << 32];
        let x = vec![0u16, 239, 10, 11, 12, 13];
        let y = vec![0u16, 179, 20, 21, 22, 23];
        let p = vec![true, false, true, true, false, true];
        let ev = Events::new(&x, &y, &t, &p, 240, 180).unwrap();
        let dir = tempdir::Dir::new();
        let path = dir.0.join("rt.aedat");
        // gaps of more than 2^31 us that wrap cannot be told from steps back: the last event
        // (2^33 - 7 us after the one before) is refused, the others (5 -> 2^32 - 1 does not
        // wrap) read back
        let e = write(&path, ev, &chip).unwrap_err();
        assert!(matches!(e, Error::NotWritable { index: 5, .. }), "{e}");
        assert!(!path.exists());
        write(&path, ev.slice(0, 5), &chip).unwrap();
        let mut r = Reader::open(&path, None).unwrap();
        let back = r.read_all().unwrap();
        assert_eq!(
            (back.x, back.y, back.t, back.p),
            (x[..5].to_vec(), y[..5].to_vec(), t[..5].to_vec(), p[..5].to_vec())
        );
        assert_eq!(r.counts().wraps, 1);
        // an APS record and a truncated tail
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.extend(record(1 << 31, 10));
        bytes.extend([1, 2, 3]);
        let (_d, path2) = file_with(&bytes);
        let mut r = Reader::open(&path2, None).unwrap();
        let into = crate::io::chunks::read_in_pieces(&mut Reader::open(&path2, None).unwrap(), 6);
        assert_eq!(into, r.read_all().unwrap());
        assert_eq!(into.len(), 5);
        assert_eq!(
            r.counts(),
            ReadCounts { events: 5, skipped: 1, wraps: 1, invalid: 0, truncated_bytes: 3 }
        );
    }

    #[test]
    fn times_that_would_read_back_otherwise_are_refused_before_writing() {
        let chip = Chip::davis240c();
        let dir = tempdir::Dir::new();
        let path = dir.0.join("t.aedat");
        let at = |t: Vec<i64>| {
            let n = t.len();
            let (x, y, p) = (vec![0u16; n], vec![0u16; n], vec![true; n]);
            let ev = Events::new(&x, &y, &t, &p, 240, 180).unwrap();
            write(&path, ev, &chip).map(|()| Reader::open(&path, None).unwrap().read_all().unwrap().t)
        };
        // a wrap under 2^31 us, a long gap that does not wrap, 2^31 - 1 across a wrap: kept
        let ok = vec![(1 << 32) - 10, (1 << 32) + 5, (1 << 32) + 5 + ((1 << 31) - 1)];
        assert_eq!(at(ok.clone()).unwrap(), ok.iter().map(|v| v - (1 << 32) + (1 << 32)).collect::<Vec<_>>());
        assert_eq!(at(vec![0, (1 << 32) - 1]).unwrap(), vec![0, (1 << 32) - 1]);
        // 2^31 across a wrap, 2^32 + 4, a negative time: refused, nothing written
        for (t, index) in [
            (vec![(1 << 32) - 10, (1 << 32) - 10 + (1 << 31)], 1),
            (vec![5, (1 << 32) + 9], 1),
            (vec![-10, -5], 0),
        ] {
            std::fs::remove_file(&path).ok();
            let e = at(t).unwrap_err();
            assert!(matches!(e, Error::NotWritable { column: "t", index: i, .. } if i == index), "{e}");
            assert!(!path.exists());
        }
        // across appends: the gap from the last event written before
        let mut w = Writer::create(&path, chip.clone()).unwrap();
        let (x, y, p) = ([0u16], [0u16], [true]);
        w.append(Events::new(&x, &y, &[7], &p, 240, 180).unwrap()).unwrap();
        assert!(w.append(Events::new(&x, &y, &[(1 << 32) + 8], &p, 240, 180).unwrap()).is_err());
    }

    #[test]
    fn chunks_by_count_and_time_equal_the_whole() {
        let chip = Chip::davis240c();
        let n = 200_000;
        let t: Vec<i64> = (0..n as i64).map(|i| i * 3).collect();
        let x: Vec<u16> = (0..n).map(|i| (i % 240) as u16).collect();
        let y: Vec<u16> = (0..n).map(|i| (i % 180) as u16).collect();
        let p: Vec<bool> = (0..n).map(|i| i % 3 == 0).collect();
        let dir = tempdir::Dir::new();
        let path = dir.0.join("c.aedat");
        write(&path, Events::new(&x, &y, &t, &p, 240, 180).unwrap(), &chip).unwrap();
        let whole = Reader::open(&path, None).unwrap().read_all().unwrap();
        // into caller columns: smaller than a block (all spilled), a few blocks, all at once
        // (split among threads)
        for piece in [7_777, 100_000, n] {
            let mut r = Reader::open(&path, None).unwrap();
            assert_eq!(r.events_room(), n as u64);
            assert_eq!(crate::io::chunks::read_in_pieces(&mut r, piece), whole, "piece {piece}");
            assert_eq!(r.counts().events, n as u64);
        }
        let mut r = Reader::open(&path, None).unwrap();
        let mut joined = OwnedEvents::default();
        let mut end = 0;
        loop {
            end += 30_000;
            match r.next_chunk(7_777, Some(end)).unwrap() {
                None => break,
                Some(c) => {
                    assert!(c.len() <= 7_777 && c.t.iter().all(|&v| v < end));
                    for i in 0..c.len() {
                        joined.push(c.x[i], c.y[i], c.t[i], c.p[i]);
                    }
                }
            }
        }
        assert_eq!(joined, whole);
        assert_eq!(r.counts().events, n as u64);
    }

    #[test]
    fn a_split_read_falls_back_on_what_only_the_record_path_handles() {
        let chip = Chip::davis240c();
        let n = 300_000usize;
        let x: Vec<u16> = (0..n).map(|i| (i % 240) as u16).collect();
        let y: Vec<u16> = (0..n).map(|i| (i % 180) as u16).collect();
        let p: Vec<bool> = (0..n).map(|i| i % 5 == 0).collect();
        // a wrap in the second half, a skipped APS record in the last block, time going back at a
        // range boundary, and none of them
        let wrap: Vec<i64> = (0..n as i64).map(|i| (1 << 32) - 200_000 + i).collect();
        let plain: Vec<i64> = (0..n as i64).map(|i| i * 2).collect();
        for (t, extra) in [(&wrap, None), (&plain, Some(record(1 << 31, 700_000))), (&plain, None)] {
            let mut bytes = header_text(&chip).into_bytes();
            for i in 0..n {
                bytes.extend(record(chip.encode(x[i], y[i], p[i]), t[i] as u32));
            }
            if let Some(e) = extra {
                bytes.extend(e);
            }
            let (_d, path) = file_with(&bytes);
            let whole = Reader::open(&path, None).unwrap().read_all().unwrap();
            assert_eq!((&whole.t, &whole.x), (t, &x));
            let mut r = Reader::open(&path, None).unwrap();
            assert_eq!(crate::io::chunks::read_in_pieces(&mut r, n + 1), whole);
            assert_eq!(r.counts().wraps, u64::from(t[0] > 0));
            assert_eq!(r.counts().skipped, u64::from(extra.is_some()));
        }
        // a step back at the start of the second range is an error naming its byte
        let mut bytes = header_text(&chip).into_bytes();
        let off = bytes.len() as u64;
        let back = range_records(n, read_threads().max(2)).min(n - 1); // where range 2 starts
        for i in 0..n {
            let ts = if i == back { 5 } else { 1000 + i as u32 };
            bytes.extend(record(chip.encode(1, 1, true), ts));
        }
        let (_d, path) = file_with(&bytes);
        let mut r = Reader::open(&path, None).unwrap();
        let mut buf = OwnedEvents::default();
        buf.resize(n);
        let out = ColumnsOut { x: &mut buf.x, y: &mut buf.y, t: &mut buf.t, p: &mut buf.p };
        let err = r.read_into(out).unwrap_err().to_string();
        assert!(err.contains(&format!("at byte {}", off + back as u64 * 8 + 4)), "{err}");
    }

    #[test]
    fn bad_files_name_the_offset() {
        let chip = Chip::davis240c();
        let mut bytes = header_text(&chip).into_bytes();
        let off = bytes.len() as u64;
        bytes.extend(record(chip.encode(1, 1, true), 100));
        bytes.extend(record(chip.encode(1, 1, true), 50));
        let (_d, path) = file_with(&bytes);
        let err = Reader::open(&path, None).unwrap().read_all().unwrap_err();
        assert!(matches!(err, Error::BadFile { offset, .. } if offset == off + 12), "{err}");
        assert!(err.to_string().contains("decreases from 100 to 50"));
        let (_d, path) = file_with(b"#!AER-DAT2.0\r\n#End Of ASCII Header\r\n");
        let err = Reader::open(&path, None).err().unwrap().to_string();
        assert!(err.contains("names no chip"), "{err}");
        assert!(Reader::open(&path, Some(chip)).unwrap().read_all().unwrap().is_empty());
        let missing = Reader::open(Path::new("/nonexistent/x.aedat"), None).err().unwrap();
        assert!(matches!(missing, Error::Io { kind: std::io::ErrorKind::NotFound, .. }));
    }

    #[test]
    fn dvs128_layout_round_trips() {
        let chip = Chip::from_name("DVS128").unwrap();
        for (x, y, on) in [(0u16, 0u16, true), (127, 127, false), (5, 90, true)] {
            match chip.decode(chip.encode(x, y, on)) {
                Address::Polarity { x: a, y: b, on: c } => assert_eq!((a, b, c), (x, y, on)),
                Address::Other => panic!("decoded as other"),
            }
        }
    }
}
