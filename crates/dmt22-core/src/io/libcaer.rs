//! libcaer_driver's `libcaer` encoding of ROS `event_camera_msgs/EventPacket` messages: each
//! packet's bytes are libcaer polarity events of 8 bytes, a little-endian u32 address (bit 1
//! polarity, bits 2-16 y, bits 17-31 x) and an i32 timestamp, the low 31 bits of the sensor
//! time in us. The message's `time_base` (ns) is the sensor time of the packet's start with
//! those high bits; a timestamp below the one before it within a packet adds 2^31 us (the
//! ros-event-camera codecs' documented rule). Times are given in us: `(time_base + ts * 1000) /
//! 1000`, rounded down.

use crate::error::{Error, Result};
use crate::events::OwnedEvents;

/// Bytes of one libcaer polarity event.
pub const EVENT_BYTES: usize = 8;

/// Decode the libcaer events of one packet (`data`, whose `time_base` is in ns) onto `out`,
/// for a `width` x `height` sensor. `what` names the packet in errors.
pub fn decode_packet(
    data: &[u8],
    time_base_ns: u64,
    width: u16,
    height: u16,
    what: &str,
    out: &mut OwnedEvents,
) -> Result<()> {
    let bad =
        |offset: usize, reason: String| Error::BadFile { path: what.into(), offset: offset as u64, reason };
    if !data.len().is_multiple_of(EVENT_BYTES) {
        return Err(bad(
            data.len() / EVENT_BYTES * EVENT_BYTES,
            format!("{} bytes are not whole 8-byte libcaer events", data.len()),
        ));
    }
    out.try_reserve(data.len() / EVENT_BYTES, || format!("{what}: events"))?;
    let base = i128::from(time_base_ns);
    let mut high: i128 = 0;
    let mut last_low: i64 = 0;
    let mut last_t = out.t.last().copied().unwrap_or(i64::MIN);
    for (i, e) in data.chunks_exact(EVENT_BYTES).enumerate() {
        let a = u32::from_le_bytes([e[0], e[1], e[2], e[3]]);
        let low = i64::from(i32::from_le_bytes([e[4], e[5], e[6], e[7]]));
        if low < 0 {
            return Err(bad(i * EVENT_BYTES + 4, format!("negative libcaer timestamp {low} us")));
        }
        if low < last_low {
            high += (1i128 << 31) * 1000;
        }
        last_low = low;
        let t_ns = base + high + i128::from(low) * 1000;
        let t = i64::try_from(t_ns / 1000).map_err(|_| bad(i * EVENT_BYTES, "time past 2^63 us".into()))?;
        let (x, y, on) = ((a >> 17) & 0x7FFF, (a >> 2) & 0x7FFF, (a >> 1) & 1 == 1);
        if x >= u32::from(width) || y >= u32::from(height) {
            return Err(bad(
                i * EVENT_BYTES,
                format!("event at ({x}, {y}) is outside the {width} x {height} sensor"),
            ));
        }
        if t < last_t {
            return Err(bad(i * EVENT_BYTES, format!("timestamp decreases from {last_t} to {t} us")));
        }
        last_t = t;
        out.push(x as u16, y as u16, t, on);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(x: u32, y: u32, on: bool, ts: i32) -> Vec<u8> {
        let a = (x << 17) | (y << 2) | (u32::from(on) << 1) | 1;
        [a.to_le_bytes(), ts.to_le_bytes()].concat()
    }

    #[test]
    fn decodes_with_the_time_base_and_a_rollover_inside_the_packet() {
        let mut out = OwnedEvents::default();
        let data = [ev(345, 259, true, 10), ev(0, 0, false, i32::MAX), ev(1, 2, true, 3)].concat();
        decode_packet(&data, 5_000_500, 346, 260, "p", &mut out).unwrap();
        assert_eq!(out.x, [345, 0, 1]);
        assert_eq!(out.y, [259, 0, 2]);
        assert_eq!(out.p, [true, false, true]);
        assert_eq!(out.t, [5_010, 5_000 + i64::from(i32::MAX), 5_000 + (1 << 31) + 3]);
        // the next packet carries on from its own time base
        decode_packet(&ev(2, 2, false, 4), 5_000_000 + (1 << 31) * 1000, 346, 260, "p", &mut out).unwrap();
        assert_eq!(out.t[3], 5_000 + (1 << 31) + 4);
    }

    #[test]
    fn refuses_bad_packets_naming_the_byte() {
        let mut out = OwnedEvents::default();
        let e = decode_packet(&[0; 7], 0, 4, 4, "p", &mut out).unwrap_err().to_string();
        assert!(e.contains("at byte 0: 7 bytes are not whole 8-byte libcaer events"), "{e}");
        let e = decode_packet(&ev(4, 0, true, 1), 0, 4, 4, "p", &mut out).unwrap_err().to_string();
        assert!(e.contains("at byte 0: event at (4, 0) is outside the 4 x 4 sensor"), "{e}");
        let e = decode_packet(&ev(1, 1, true, -5), 0, 4, 4, "p", &mut out).unwrap_err().to_string();
        assert!(e.contains("at byte 4: negative libcaer timestamp"), "{e}");
        decode_packet(&ev(1, 1, true, 9), 1_000_000, 4, 4, "p", &mut out).unwrap();
        let e = decode_packet(&ev(1, 1, true, 1), 0, 4, 4, "p", &mut out).unwrap_err().to_string();
        assert!(e.contains("timestamp decreases from 1009 to 1 us"), "{e}");
    }
}
