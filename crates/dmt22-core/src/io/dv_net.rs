//! The DV software's network event stream (its TCP server output, and dv-processing's
//! `io.NetworkWriter`): AEDAT 4 without the file's version line. Each connection starts with a
//! u32 size and an `IOHeader` flatbuffer (compression and the XML description with the sensor
//! size), then packets: i32 stream id, u32 size, the packet's flatbuffer (an LZ4 or zstd frame
//! when compressed). Everything little-endian.
//!
//! [`DvStreamDecoder`] takes the bytes as they arrive, in any pieces, and returns the events of
//! the complete packets of the first event stream. TCP does not lose or reorder data, so bad
//! content is an error naming the stream offset, and the connection is not to be trusted after.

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
}

super::reader::named_counts!(DvCounts { bytes, packets, events, skipped });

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
        }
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

    /// Add received bytes; append the events of every packet they complete to `out`.
    pub fn feed(&mut self, data: &[u8], out: &mut OwnedEvents) -> Result<()> {
        self.buf.extend_from_slice(data);
        self.counts.bytes += data.len() as u64;
        let (mut pos, before) = (0, out.len());
        let result = self.parse(&mut pos, out);
        self.counts.events += (out.len() - before) as u64;
        self.buf.drain(..pos);
        self.offset += pos as u64;
        result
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
        loop {
            let rest = &self.buf[*pos..];
            if rest.len() < 8 {
                return Ok(());
            }
            let at = self.offset + *pos as u64;
            let stream = u32_le(rest) as i32;
            let size = u32_le(&rest[4..]) as usize;
            if size > MAX_PACKET {
                return Err(self.bad(at, format!("a packet of {size} bytes is larger than 256 MiB")));
            }
            if rest.len() < 8 + size {
                return Ok(());
            }
            let packet = &self.buf[*pos + 8..*pos + 8 + size];
            if stream == header.events.id {
                aedat4::inflate(header.compression, packet, &mut self.inflated)
                    .and_then(|len| {
                        aedat4::decode_packet(&self.inflated[..len], sensor, &mut self.last_t, out)
                    })
                    .map_err(|why| Error::BadFile { path: self.name.clone(), offset: at, reason: why })?;
                self.counts.packets += 1;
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

    /// A minimal stream: header (no compression, one 240 x 180 event stream) + packets.
    fn header_bytes() -> Vec<u8> {
        let xml = r#"<dv version="2.0"><node name="outInfo" path="/outInfo/"><node name="0" path="/outInfo/0/"><attr key="typeIdentifier" type="string">EVTS</attr><node name="info" path="/outInfo/0/info/"><attr key="sizeX" type="int">240</attr><attr key="sizeY" type="int">180</attr></node></node></node></dv>"#;
        // flatbuffer: root offset, vtable (3 fields), table: soffset, compression, string offset, i64
        let mut fb = Vec::new();
        fb.extend_from_slice(&16u32.to_le_bytes()); // root table at 16
        fb.extend_from_slice(&[10, 0, 24, 0, 4, 0, 16, 0, 8, 0, 0, 0]); // vtable at 4 (+pad)
        // table at 16: soffset 12 -> vtable at 4
        fb.extend_from_slice(&12i32.to_le_bytes());
        fb.extend_from_slice(&0i32.to_le_bytes()); // +4: compression NONE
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
}
