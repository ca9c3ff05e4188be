//! LZ4 frames (the LZ4 frame format, version 01) as AEDAT 4 packets hold them, decompressed
//! block by block straight into one buffer that is reused from packet to packet.
//!
//! `lz4_flex::frame::FrameDecoder` allocates its two block buffers anew for every frame (a
//! 192 KiB allocation per packet, page faults each time) and copies each block out of them;
//! here each block is decompressed by `lz4_flex::block` in place at its end of the output, a
//! linked block reaching back into the 64 KiB before it. The frame's header checksum and any
//! block or content checksum are verified (xxHash32, as the format says), so a corrupt frame is
//! refused as `FrameDecoder` refuses it. Legacy frames go to `FrameDecoder`.

use std::io::Read;

use twox_hash::XxHash32;

const MAGIC: u32 = 0x184D_2204;
const LEGACY_MAGIC: u32 = 0x184C_2102;
/// How far back an LZ4 match may reach.
const WINDOW: usize = 64 << 10;

/// Why a frame could not be decompressed (a short reason for the caller's error).
type Invalid = String;

/// Decompress the LZ4 frames of `input` (one or more, back to back) into `buf` from its start;
/// returns the length of the content. `buf` keeps its length (at least the content's) from
/// call to call, so a reused buffer is never zeroed again. More than `limit` bytes of content
/// is an error.
pub(crate) fn decompress(input: &[u8], buf: &mut Vec<u8>, limit: usize) -> Result<usize, Invalid> {
    let mut at = 0;
    let mut len = 0;
    while at < input.len() {
        let magic = u32_at(input, at)?;
        if magic == LEGACY_MAGIC {
            return legacy(input, buf, limit);
        }
        if magic & 0xFFFF_FFF0 == 0x184D_2A50 {
            // a skippable frame: its size, then that many bytes
            let size = u32_at(input, at + 4)? as usize;
            at = (at + 8)
                .checked_add(size)
                .filter(|&e| e <= input.len())
                .ok_or("skippable frame runs past the packet")?;
            continue;
        }
        if magic != MAGIC {
            return Err(format!("not an LZ4 frame (magic {magic:#010x})"));
        }
        (at, len) = frame(input, at + 4, buf, len, limit)?;
    }
    Ok(len)
}

/// The frame whose descriptor starts at `at`, its content appended to `buf[..len]`; returns
/// the offset after the frame and the new content length.
fn frame(
    input: &[u8],
    at: usize,
    buf: &mut Vec<u8>,
    start: usize,
    limit: usize,
) -> Result<(usize, usize), Invalid> {
    let (flg, bd) = (byte(input, at)?, byte(input, at + 1)?);
    if flg >> 6 != 0b01 || flg & 0b10 != 0 || bd & 0b1000_1111 != 0 {
        return Err(format!("unsupported LZ4 frame descriptor (FLG {flg:#04x}, BD {bd:#04x})"));
    }
    let (independent, block_sums, has_size, content_sum) =
        (flg & 0x20 != 0, flg & 0x10 != 0, flg & 0x08 != 0, flg & 0x04 != 0);
    if flg & 0x01 != 0 {
        return Err("LZ4 frames with a dictionary are not supported".into());
    }
    let max_block = match bd >> 4 {
        4 => 64 << 10,
        5 => 256 << 10,
        6 => 1 << 20,
        7 => 4 << 20,
        other => return Err(format!("unknown LZ4 block size code {other}")),
    };
    let descriptor_end = at + 2 + if has_size { 8 } else { 0 };
    let descriptor = input.get(at..descriptor_end).ok_or("LZ4 frame descriptor runs past the packet")?;
    let content_size = if has_size { Some(u64_at(input, at + 2)?) } else { None };
    if byte(input, descriptor_end)? != ((xxh32(descriptor) >> 8) & 0xFF) as u8 {
        return Err("LZ4 frame header checksum mismatch".into());
    }
    let mut pos = descriptor_end + 1;
    let mut len = start;
    loop {
        let word = u32_at(input, pos)?;
        pos += 4;
        if word == 0 {
            break;
        }
        let (raw, size) = (word & 0x8000_0000 != 0, (word & 0x7FFF_FFFF) as usize);
        if size > max_block {
            return Err(format!("LZ4 block of {size} bytes is larger than the frame's {max_block}"));
        }
        let data = input.get(pos..pos + size).ok_or("LZ4 block runs past the packet")?;
        pos += size;
        if block_sums {
            if u32_at(input, pos)? != xxh32(data) {
                return Err("LZ4 block checksum mismatch".into());
            }
            pos += 4;
        }
        // len <= limit here: the buffer stays under limit + one block
        if buf.len() < len + max_block {
            buf.resize(len + max_block, 0);
        }
        let (done, rest) = buf.split_at_mut(len);
        let out = &mut rest[..max_block];
        let n = if raw {
            out[..size].copy_from_slice(data);
            size
        } else {
            let decoded = if independent || len == start {
                lz4_flex::block::decompress_into(data, out)
            } else {
                let dict = &done[start.max(len.saturating_sub(WINDOW))..];
                lz4_flex::block::decompress_into_with_dict(data, out, dict)
            };
            decoded.map_err(|e| format!("LZ4 block: {e}"))?
        };
        len += n;
        if len > limit {
            return Err(format!("the packet expands past {limit} bytes"));
        }
    }
    if content_sum {
        if u32_at(input, pos)? != xxh32(&buf[start..len]) {
            return Err("LZ4 content checksum mismatch".into());
        }
        pos += 4;
    }
    if let Some(size) = content_size
        && size != (len - start) as u64
    {
        return Err(format!("LZ4 frame content is {} bytes, its header says {size}", len - start));
    }
    Ok((pos, len))
}

/// A legacy frame, through `lz4_flex`'s frame decoder (no camera writes them).
fn legacy(input: &[u8], buf: &mut Vec<u8>, limit: usize) -> Result<usize, Invalid> {
    let mut out = Vec::new();
    lz4_flex::frame::FrameDecoder::new(input)
        .take(limit as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| e.to_string())?;
    if out.len() > limit {
        return Err(format!("the packet expands past {limit} bytes"));
    }
    if buf.len() < out.len() {
        buf.resize(out.len(), 0);
    }
    buf[..out.len()].copy_from_slice(&out);
    Ok(out.len())
}

fn xxh32(data: &[u8]) -> u32 {
    XxHash32::oneshot(0, data)
}

fn byte(b: &[u8], at: usize) -> Result<u8, Invalid> {
    b.get(at).copied().ok_or_else(|| "LZ4 frame runs past the packet".into())
}

fn u32_at(b: &[u8], at: usize) -> Result<u32, Invalid> {
    b.get(at..at + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
        .ok_or_else(|| "LZ4 frame runs past the packet".into())
}

fn u64_at(b: &[u8], at: usize) -> Result<u64, Invalid> {
    b.get(at..at + 8)
        .map(|s| u64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]))
        .ok_or_else(|| "LZ4 frame runs past the packet".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// `content` as frames of lz4_flex's writer (an independent implementation of the format),
    /// in its block modes and sizes, with and without checksums.
    fn frames(content: &[u8]) -> Vec<Vec<u8>> {
        use lz4_flex::frame::{BlockMode, BlockSize, FrameEncoder, FrameInfo};
        let mut out = Vec::new();
        for mode in [BlockMode::Linked, BlockMode::Independent] {
            for size in [BlockSize::Max64KB, BlockSize::Max256KB] {
                for sums in [false, true] {
                    let info = FrameInfo::new()
                        .block_mode(mode)
                        .block_size(size)
                        .block_checksums(sums)
                        .content_checksum(sums)
                        .content_size(sums.then_some(content.len() as u64));
                    let mut enc = FrameEncoder::with_frame_info(info, Vec::new());
                    enc.write_all(content).unwrap();
                    out.push(enc.finish().unwrap());
                }
            }
        }
        out
    }

    fn content(n: usize) -> Vec<u8> {
        // repetitive enough for long matches across blocks, varied enough for literals
        (0..n).map(|i| ((i / 7) % 251) as u8 ^ ((i >> 13) as u8)).collect()
    }

    #[test]
    fn frames_of_every_mode_decompress_to_their_content() {
        let mut buf = Vec::new();
        for n in [0, 1, 1000, 300_000] {
            let c = content(n);
            for f in frames(&c) {
                let len = decompress(&f, &mut buf, 1 << 20).unwrap();
                assert_eq!(&buf[..len], &c[..]);
                // two frames back to back: one content after the other
                let two = [f.clone(), f].concat();
                let len = decompress(&two, &mut buf, 1 << 20).unwrap();
                assert_eq!(&buf[..len], &[c.clone(), c.clone()].concat()[..]);
            }
        }
    }

    #[test]
    fn corrupt_frames_are_errors() {
        let c = content(200_000);
        let mut buf = Vec::new();
        for f in frames(&c) {
            for cut in [3, 6, f.len() / 2, f.len() - 1] {
                assert!(decompress(&f[..cut], &mut buf, 1 << 20).is_err(), "cut at {cut}");
            }
            let mut bad = f.clone();
            bad[6] ^= 0x40; // the header checksum (or a descriptor byte) no longer matches
            assert!(decompress(&bad, &mut buf, 1 << 20).is_err());
            assert!(decompress(&f, &mut buf, 100_000).unwrap_err().contains("expands past"));
        }
        assert!(decompress(b"\x00\x01\x02\x03\x04", &mut buf, 10).unwrap_err().contains("not an LZ4 frame"));
        // a legacy frame goes through lz4_flex's frame decoder
        let info = lz4_flex::frame::FrameInfo::new().legacy_frame(true);
        let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
        enc.write_all(&c).unwrap();
        let len = decompress(&enc.finish().unwrap(), &mut buf, 1 << 20).unwrap();
        assert_eq!(&buf[..len], &c[..]);
    }
}
