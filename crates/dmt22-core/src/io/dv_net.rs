//! The DV software's network event stream (its TCP server output, and dv-processing's
//! `io.NetworkWriter`): AEDAT 4 without the file's version line. Each connection starts with a
//! u32 size and an `IOHeader` flatbuffer (compression and the XML description with the sensor
//! size), then packets: i32 stream id, u32 size, the packet's flatbuffer (an LZ4 or zstd frame
//! when compressed). Everything little-endian.
//!
//! [`DvStreamDecoder`] takes the bytes as they arrive, in any pieces, and returns the events of
//! the complete packets of the first event stream. One `feed` decodes at most `max_events`
//! events ([`DvStreamDecoder::with_max_events`]): a packet that would pass it is not decoded
//! but dropped and counted (`dropped`), so a few KB of packets that each inflate to 256 MiB
//! cannot turn one call into tens of millions of events (and seconds of work) before a
//! caller's queue bound applies. TCP does not lose or reorder data, so bad
//! content is an error naming the stream offset, and the connection is not to be trusted after:
//! so is a packet of a stream the header does not declare, such as a second `IOHeader` (a
//! server that restarted its stream). Every byte received is counted: the header, the packets
//! (decoded, `skipped` or `dropped`), and the bytes not yet a whole packet (`pending`).

use super::aedat4::{self, Compression, StreamInfo};
use super::chip::Chip;
use crate::error::{Error, Result};
use crate::events::OwnedEvents;

const MAX_HEADER: usize = 16 << 20;
const MAX_PACKET: usize = 256 << 20;

/// The stream's header, once received.
#[derive(Clone, Debug)]
pub struct StreamHeader {
    pub compression: Compression,
    pub streams: Vec<StreamInfo>,
    pub events: StreamInfo,
    pub chip: Chip,
    pub description: String,
}

/// What a decoder has seen so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DvCounts {
    pub bytes: u64,
    pub packets: u64,
    pub events: u64,
    /// Packets of other streams (frames, IMU, triggers), skipped.
    pub skipped: u64,
    /// Event packets not decoded: they would pass the events one `feed` may return.
    pub dropped: u64,
    /// Bytes received that are not yet a whole packet (at the end of a stream: its cut-off
    /// tail). With the header and the packets counted above, every byte received is counted.
    pub pending: u64,
}

super::reader::named_counts!(DvCounts { bytes, packets, events, skipped, dropped, pending });

/// Default bound on the events one `feed` returns: 4 Mi, about 52 MB of columns (a live
/// source's queue holds as many).
pub const DEFAULT_FEED_EVENTS: usize = 4 << 20;

/// Bytes of one event in an inflated event packet (the flatbuffer's `Event` struct).
const PACKET_EVENT_BYTES: usize = 16;

/// The fewest bytes of an event packet's flatbuffer besides its events (root offset, vtable,
/// table, vector length): an inflated packet of `len` bytes holds at most
/// `(len - PACKET_OVERHEAD) / 16` events.
const PACKET_OVERHEAD: usize = 20;

/// Decodes a DV network event stream from its bytes.
#[derive(Clone, Debug)]
pub struct DvStreamDecoder {
    name: String,
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    offset: u64,
    header: Option<StreamHeader>,
    inflated: Vec<u8>,
    last_t: Option<i64>,
    counts: DvCounts,
    /// Most events one `feed` returns.
    max_events: usize,
    /// The error that ended the stream, returned by every later `feed`.
    failed: Option<Error>,
}

fn u32_le(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

impl DvStreamDecoder {
    /// A decoder for one connection; `name` (e.g. `dv://host:port`) is used in errors.
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            buf: Vec::new(),
            offset: 0,
            header: None,
            inflated: Vec::new(),
            last_t: None,
            counts: DvCounts::default(),
            max_events: DEFAULT_FEED_EVENTS,
            failed: None,
        }
    }

    /// Bound the events one `feed` returns (at least 1): an event packet that would pass it
    /// is dropped and counted (`dropped`) without being decoded.
    pub fn with_max_events(mut self, max_events: usize) -> Self {
        self.max_events = max_events.max(1);
        self
    }

    pub fn header(&self) -> Option<&StreamHeader> {
        self.header.as_ref()
    }

    pub fn counts(&self) -> DvCounts {
        self.counts
    }

    fn bad(&self, at: u64, reason: String) -> Error {
        Error::BadFile { path: self.name.clone(), offset: at, reason }
    }

    /// The error for a packet whose stream id the header does not declare, at stream offset
    /// `at` (`rest`: the bytes from there): a second IOHeader (a server that restarted its
    /// stream on the same connection) when they parse as one, else a stray packet. Either way
    /// what follows cannot be trusted to be the declared streams, so the stream ends here.
    fn undeclared(&self, at: u64, rest: &[u8], header: &StreamHeader) -> Error {
        let size = u32_le(rest) as usize;
        let again = size <= MAX_HEADER
            && rest.len() >= 4 + size
            && aedat4::parse_io_header(&rest[4..4 + size]).is_ok();
        if again {
            let why = "a second stream header (IOHeader) inside the stream: the server restarted";
            return self.bad(at, format!("{why} its stream; reconnect"));
        }
        let ids: Vec<String> = header.streams.iter().map(|s| s.id.to_string()).collect();
        let stream = size as i32;
        self.bad(
            at,
            format!(
                "a packet of stream {stream}, which the stream header does not declare (it declares {})",
                ids.join(", ")
            ),
        )
    }

    /// Add received bytes; append the events of every packet they complete to `out`.
    ///
    /// A stream that went bad stays bad: the call that meets bad bytes still appends the events
    /// of the packets before them and returns the error only when it appended none; every
    /// later call (`data` may be empty) returns it.
    pub fn feed(&mut self, data: &[u8], out: &mut OwnedEvents) -> Result<()> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        self.buf.extend_from_slice(data);
        self.counts.bytes += data.len() as u64;
        let (mut pos, before) = (0, out.len());
        let result = self.parse(&mut pos, out);
        self.counts.events += (out.len() - before) as u64;
        self.buf.drain(..pos);
        self.offset += pos as u64;
        self.counts.pending = self.buf.len() as u64;
        if let Err(e) = result {
            self.failed = Some(e.clone());
            if out.len() == before {
                return Err(e);
            }
        }
        Ok(())
    }

    fn parse(&mut self, pos: &mut usize, out: &mut OwnedEvents) -> Result<()> {
        if self.header.is_none() {
            if self.buf.len() < 4 {
                return Ok(());
            }
            let size = u32_le(&self.buf) as usize;
            if size > MAX_HEADER {
                return Err(self.bad(self.offset, format!("a header of {size} bytes is not a DV stream's")));
            }
            if self.buf.len() < 4 + size {
                return Ok(());
            }
            let (compression, _, description) = aedat4::parse_io_header(&self.buf[4..4 + size])
                .map_err(|why| self.bad(self.offset + 4, format!("bad IOHeader: {why}")))?;
            let streams = aedat4::streams_of(&description).map_err(|why| self.bad(self.offset + 4, why))?;
            let (events, chip) =
                aedat4::event_stream(&streams, None).map_err(|why| self.bad(self.offset + 4, why))?;
            crate::limits::check_sensor(u64::from(chip.width), u64::from(chip.height), &self.name)?;
            self.header = Some(StreamHeader { compression, streams, events, chip, description });
            *pos = 4 + size;
        }
        let Some(header) = self.header.clone() else { return Ok(()) };
        let sensor = (header.chip.width, header.chip.height);
        let budget = out.len().saturating_add(self.max_events);
        // what this call may inflate: as many events' bytes (a packet of junk counts too)
        let mut inflate_left = self.max_events.saturating_mul(PACKET_EVENT_BYTES);
        loop {
            let rest = &self.buf[*pos..];
            if rest.len() < 8 {
                return Ok(());
            }
            let at = self.offset + *pos as u64;
            let stream = u32_le(rest) as i32;
            let size = u32_le(&rest[4..]) as usize;
            if !header.streams.iter().any(|s| s.id == stream) {
                // a second header is judged whole: wait for it (its bytes count as pending)
                let header_size = u32_le(rest) as usize;
                if header_size <= MAX_HEADER && rest.len() < 4 + header_size {
                    return Ok(());
                }
                return Err(self.undeclared(at, rest, &header));
            }
            if size > MAX_PACKET {
                return Err(self.bad(at, format!("a packet of {size} bytes is larger than 256 MiB")));
            }
            if rest.len() < 8 + size {
                return Ok(());
            }
            let packet = &self.buf[*pos + 8..*pos + 8 + size];
            if stream == header.events.id && (out.len() >= budget || inflate_left == 0) {
                // past the bound: not even inflated
                self.counts.dropped += 1;
            } else if stream == header.events.id {
                let bad = |why| Error::BadFile { path: self.name.clone(), offset: at, reason: why };
                let len = aedat4::inflate(header.compression, packet, &mut self.inflated).map_err(bad)?;
                inflate_left = inflate_left.saturating_sub(len);
                let events = len.saturating_sub(PACKET_OVERHEAD) / PACKET_EVENT_BYTES;
                if out.len().saturating_add(events) > budget {
                    self.counts.dropped += 1;
                } else {
                    aedat4::decode_packet(&self.inflated[..len], sensor, &mut self.last_t, out)
                        .map_err(bad)?;
                    self.counts.packets += 1;
                }
                if self.inflated.capacity() > 1 << 24 {
                    // a bomb's 256 MiB is not kept between calls
                    self.inflated = Vec::new();
                }
            } else {
                self.counts.skipped += 1;
            }
            *pos += 8 + size;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal stream: header (no compression, one 240 x 180 event stream, a frame stream 3) +
    /// packets.
    fn header_bytes() -> Vec<u8> {
        header_with(0)
    }

    /// [`header_bytes`] with DV's compression code `compression` (3: zstd).
    fn header_with(compression: i32) -> Vec<u8> {
        let xml = r#"<dv version="2.0"><node name="outInfo" path="/outInfo/"><node name="0" path="/outInfo/0/"><attr key="typeIdentifier" type="string">EVTS</attr><node name="info" path="/outInfo/0/info/"><attr key="sizeX" type="int">240</attr><attr key="sizeY" type="int">180</attr></node></node><node name="3" path="/outInfo/3/"><attr key="typeIdentifier" type="string">FRME</attr></node></node></dv>"#;
        // flatbuffer: root offset, vtable (3 fields), table: soffset, compression, string offset, i64
        let mut fb = Vec::new();
        fb.extend_from_slice(&16u32.to_le_bytes()); // root table at 16
        fb.extend_from_slice(&[10, 0, 24, 0, 4, 0, 16, 0, 8, 0, 0, 0]); // vtable at 4 (+pad)
        // table at 16: soffset 12 -> vtable at 4
        fb.extend_from_slice(&12i32.to_le_bytes());
        fb.extend_from_slice(&compression.to_le_bytes()); // +4: compression
        fb.extend_from_slice(&16u32.to_le_bytes()); // +8: string at 24 + 16 = 40
        fb.extend_from_slice(&0u32.to_le_bytes()); // +12: pad
        fb.extend_from_slice(&(-1i64).to_le_bytes()); // +16: data table
        assert_eq!(fb.len(), 40);
        fb.extend_from_slice(&(xml.len() as u32).to_le_bytes());
        fb.extend_from_slice(xml.as_bytes());
        fb.push(0);
        let mut out = (fb.len() as u32).to_le_bytes().to_vec();
        out.extend(fb);
        out
    }

    fn packet(stream: i32, events: &[(i64, i16, i16, bool)]) -> Vec<u8> {
        let mut fb = Vec::new();
        fb.extend_from_slice(&12u32.to_le_bytes()); // root table at 12
        fb.extend_from_slice(&[6, 0, 8, 0, 4, 0, 0, 0]); // vtable at 4
        fb.extend_from_slice(&8i32.to_le_bytes()); // table at 12 -> vtable at 4
        fb.extend_from_slice(&4u32.to_le_bytes()); // vector at 16 + 4 = 20
        fb.extend_from_slice(&(events.len() as u32).to_le_bytes());
        for &(t, x, y, p) in events {
            fb.extend_from_slice(&t.to_le_bytes());
            fb.extend_from_slice(&x.to_le_bytes());
            fb.extend_from_slice(&y.to_le_bytes());
            fb.extend_from_slice(&[u8::from(p), 0, 0, 0]);
        }
        let mut payload = (fb.len() as u32).to_le_bytes().to_vec();
        payload.extend(fb);
        let mut out = stream.to_le_bytes().to_vec();
        out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        out.extend(payload);
        out
    }

    #[test]
    fn any_split_of_the_bytes_gives_the_same_events() {
        let mut bytes = header_bytes();
        bytes.extend(packet(0, &[(1000, 1, 2, true), (1001, 239, 179, false)]));
        bytes.extend(packet(3, &[(5, 5, 5, true)])); // another stream: skipped
        bytes.extend(packet(0, &[(2000, 10, 20, false)]));
        for cut in [1, 3, 7, 50, bytes.len()] {
            let mut d = DvStreamDecoder::new("dv://test");
            let mut out = OwnedEvents::with_capacity(0);
            for piece in bytes.chunks(cut) {
                d.feed(piece, &mut out).unwrap();
            }
            assert_eq!(out.t, vec![1000, 1001, 2000]);
            assert_eq!(out.x, vec![1, 239, 10]);
            assert_eq!(out.p, vec![true, false, false]);
            let h = d.header().unwrap();
            assert_eq!((h.chip.width, h.chip.height), (240, 180));
            assert_eq!(d.counts().skipped, 1);
            assert_eq!(d.counts().events, 3);
        }
    }

    #[test]
    fn bad_content_is_an_error_with_the_offset() {
        let mut bytes = header_bytes();
        let at = bytes.len();
        bytes.extend(packet(0, &[(1000, 400, 2, true)]));
        let mut d = DvStreamDecoder::new("dv://test");
        let err = d.feed(&bytes, &mut OwnedEvents::with_capacity(0)).unwrap_err().to_string();
        assert!(
            err.contains("dv://test") && err.contains(&at.to_string()) && err.contains("outside"),
            "{err}"
        );
        let mut d = DvStreamDecoder::new("dv://test");
        let err = d.feed(&[255, 255, 255, 255], &mut OwnedEvents::with_capacity(0)).unwrap_err();
        assert!(err.to_string().contains("header"), "{err}");
    }

    /// A server that sends its header and packets twice: the second header is an error naming
    /// its offset (in any split of the bytes), after the first copy's events; a stray stream id
    /// is one too; a cut-off tail is counted as pending.
    #[test]
    fn a_second_header_or_an_undeclared_stream_ends_the_stream() {
        let mut copy = header_bytes();
        copy.extend(packet(0, &[(1000, 1, 2, true)]));
        let mut bytes = copy.clone();
        let at = bytes.len();
        bytes.extend(&copy);
        for cut in [1, 5, 64, bytes.len()] {
            let mut d = DvStreamDecoder::new("dv://test");
            let mut out = OwnedEvents::with_capacity(0);
            let mut fed = bytes.chunks(cut).map(|p| d.feed(p, &mut out));
            let err = fed.find_map(|r| r.err()).or_else(|| d.feed(&[], &mut out).err());
            let err = err.unwrap().to_string();
            assert!(err.contains("second stream header") && err.contains(&at.to_string()), "{err}");
            assert_eq!(out.t, vec![1000]);
        }
        let mut bytes = header_bytes();
        bytes.extend(packet(7, &[(1000, 1, 2, true)]));
        let err = DvStreamDecoder::new("dv://test").feed(&bytes, &mut OwnedEvents::with_capacity(0));
        let err = err.unwrap_err().to_string();
        assert!(err.contains("stream 7") && err.contains("declares 0, 3"), "{err}");
        let mut d = DvStreamDecoder::new("dv://test");
        let mut bytes = header_bytes();
        let whole = bytes.len() as u64;
        let p = packet(0, &[(1000, 1, 2, true)]);
        bytes.extend(&p[..p.len() - 3]);
        d.feed(&bytes, &mut OwnedEvents::with_capacity(0)).unwrap();
        assert_eq!((d.counts().bytes, d.counts().pending), (bytes.len() as u64, bytes.len() as u64 - whole));
    }

    /// A zstd frame of `blocks` RLE blocks of 128 KiB of byte `fill` (4 bytes each on the
    /// wire), as the payload of an event packet.
    fn rle_packet(blocks: usize, fill: u8) -> Vec<u8> {
        let mut f = 0xFD2F_B528u32.to_le_bytes().to_vec();
        f.extend_from_slice(&[0, 0x58]); // no content size, window 2^(10 + 11) bytes
        for k in 0..blocks {
            let h = u32::from(k + 1 == blocks) | 1 << 1 | (1 << 17) << 3;
            f.extend_from_slice(&h.to_le_bytes()[..3]);
            f.push(fill);
        }
        let mut out = 0i32.to_le_bytes().to_vec();
        out.extend_from_slice(&(f.len() as u32).to_le_bytes());
        out.extend(f);
        out
    }

    /// 40 KB of zstd RLE packets inflate to hundreds of MiB; one feed decodes no more than its
    /// bound, and the packets past it are not even inflated.
    #[test]
    fn one_feed_is_bounded_in_events() {
        let mut bytes = header_with(3);
        // each packet: 1000 blocks, 4 KB on the wire, 125 MiB inflated (not a valid event table)
        for _ in 0..10 {
            bytes.extend(rle_packet(1000, 0));
        }
        assert!(bytes.len() < 41_000);
        let mut d = DvStreamDecoder::new("dv://test").with_max_events(1000);
        let mut out = OwnedEvents::with_capacity(0);
        let t = std::time::Instant::now();
        d.feed(&bytes, &mut out).unwrap();
        let c = d.counts();
        assert_eq!((c.packets, c.dropped, out.len()), (0, 10, 0));
        // the first packet is inflated to learn its size, the rest are not
        assert!(t.elapsed() < std::time::Duration::from_secs(30), "{:?}", t.elapsed());
        // a small packet still passes
        let mut d = DvStreamDecoder::new("dv://test").with_max_events(2);
        let mut bytes = header_bytes();
        bytes.extend(packet(0, &[(1000, 1, 2, true), (1001, 239, 179, false)]));
        bytes.extend(packet(0, &[(1002, 1, 2, true)]));
        d.feed(&bytes, &mut out).unwrap();
        assert_eq!((out.t.clone(), d.counts().dropped), (vec![1000, 1001], 1));
        d.feed(&packet(0, &[(1003, 1, 2, true)]), &mut out).unwrap();
        assert_eq!(out.t, vec![1000, 1001, 1003]);
    }
}
