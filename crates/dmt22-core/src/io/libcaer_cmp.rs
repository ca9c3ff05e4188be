//! libcaer_driver's compressed `libcaer_cmp` encoding of ROS `event_camera_msgs/EventPacket`
//! messages: each packet's bytes are little-endian 16-bit words, a code in bits 15-12 and 12
//! bits of payload:
//!
//! | code | word | payload |
//! |---|---|---|
//! | 0 | TIME_HIGH | bits 11-0: bits 23-12 of the time offset (us) |
//! | 1 | TIME_LOW | bits 11-0: bits 11-0 of the time offset (us) |
//! | 2 | ADDR_X | bits 10-0: x of the events that follow |
//! | 3 | ADDR_Y | bits 10-0: y, bit 11: polarity; one event at x, y |
//! | 4 | VECT_BASE_Y | bits 10-0: base y, bit 11: polarity of the next vectors |
//! | 5 | VECT_8 | bits 7-0: one event at x, base y + i for each bit i set; base y += 8 |
//!
//! An event's time is `time_base` (ns, the sensor time of the packet's first event) plus the
//! offset (us) that the last TIME_HIGH and TIME_LOW words give; the offset starts at 0 in each
//! packet, while x, the base y and the vector polarity carry from packet to packet (the
//! ros-event-camera codecs' decoder state). Times are given in us:
//! `(time_base + offset * 1000) / 1000`, rounded down. Other codes (6, VECT_12, is not written
//! by libcaer_driver) are errors naming their byte, as are events outside the sensor and times
//! that go back.

use crate::error::{Error, Result};
use crate::events::OwnedEvents;

/// The codes of the words.
const TIME_HIGH: u16 = 0;
const TIME_LOW: u16 = 1;
const ADDR_X: u16 = 2;
const ADDR_Y: u16 = 3;
const VECT_BASE_Y: u16 = 4;
const VECT_8: u16 = 5;

/// What carries from one packet to the next: x, the base y and the polarity of vectors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct State {
    pub x: u16,
    pub base_y: u16,
    pub on: bool,
}

/// Decode one packet (`data`, whose `time_base` is in ns) onto `out`, for a `width` x
/// `height` sensor, carrying `state` from the packet before. `what` names the packet in errors.
pub fn decode_packet(
    data: &[u8],
    time_base_ns: u64,
    width: u16,
    height: u16,
    state: &mut State,
    what: &str,
    out: &mut OwnedEvents,
) -> Result<()> {
    let bad =
        |offset: usize, reason: String| Error::BadFile { path: what.into(), offset: offset as u64, reason };
    if !data.len().is_multiple_of(2) {
        return Err(bad(
            data.len() - 1,
            format!("{} bytes are not whole 16-bit libcaer_cmp words", data.len()),
        ));
    }
    // at most 8 events per word
    out.try_reserve(data.len() / 2 * 8, || format!("{what}: events"))?;
    let base = u128::from(time_base_ns);
    let (mut high, mut low) = (0u32, 0u32);
    let mut t = i64::try_from(base / 1000).map_err(|_| bad(0, "time past 2^63 us".into()))?;
    let mut last_t = out.t.last().copied().unwrap_or(i64::MIN);
    let mut s = *state;
    for (i, w) in data.chunks_exact(2).enumerate() {
        let at = i * 2;
        let word = u16::from_le_bytes([w[0], w[1]]);
        let payload = word & 0x0FFF;
        let mut emit = |x: u16, y: u16, on: bool, t: i64, out: &mut OwnedEvents| -> Result<()> {
            if x >= width || y >= height {
                return Err(bad(at, format!("event at ({x}, {y}) is outside the {width} x {height} sensor")));
            }
            if t < last_t {
                return Err(bad(at, format!("timestamp decreases from {last_t} to {t} us")));
            }
            last_t = t;
            out.push(x, y, t, on);
            Ok(())
        };
        match word >> 12 {
            TIME_HIGH | TIME_LOW => {
                if word >> 12 == TIME_HIGH {
                    high = u32::from(payload) << 12;
                } else {
                    low = u32::from(payload);
                }
                let ns = base + u128::from(high | low) * 1000;
                t = i64::try_from(ns / 1000).map_err(|_| bad(at, "time past 2^63 us".into()))?;
            }
            ADDR_X => s.x = payload & 0x07FF,
            ADDR_Y => emit(s.x, payload & 0x07FF, payload & 0x0800 != 0, t, out)?,
            VECT_BASE_Y => {
                s.base_y = payload & 0x07FF;
                s.on = payload & 0x0800 != 0;
            }
            VECT_8 => {
                for bit in 0..8u16 {
                    if payload & (1 << bit) != 0 {
                        emit(s.x, s.base_y.saturating_add(bit), s.on, t, out)?;
                    }
                }
                s.base_y = s.base_y.saturating_add(8);
            }
            code => {
                return Err(bad(
                    at,
                    format!(
                        "libcaer_cmp word 0x{word:04X} has code {code}, which libcaer_driver does not write"
                    ),
                ));
            }
        }
    }
    *state = s;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(w: &[u16]) -> Vec<u8> {
        w.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    #[test]
    fn decodes_single_events_vectors_and_time_words_with_state_across_packets() {
        let mut out = OwnedEvents::default();
        let mut s = State::default();
        // x 7; y 3 ON at offset 0; time 0x001_002 us; a vector at y 8.. OFF with bits 0, 2
        let p = words(&[0x2007, 0x3803, 0x0001, 0x1002, 0x4008, 0x5005]);
        decode_packet(&p, 5_000_999, 346, 260, &mut s, "p", &mut out).unwrap();
        assert_eq!(out.x, [7, 7, 7]);
        assert_eq!(out.y, [3, 8, 10]);
        assert_eq!(out.p, [true, false, false]);
        assert_eq!(out.t, [5_000, 5_000 + 4096 + 2, 5_000 + 4096 + 2]);
        assert_eq!(s, State { x: 7, base_y: 16, on: false });
        // the next packet: its time offset starts at 0, x and the vector state carry over
        let p = words(&[0x1001, 0x5001]);
        decode_packet(&p, 6_000_000_000, 346, 260, &mut s, "p", &mut out).unwrap();
        assert_eq!((out.x[3], out.y[3], out.t[3], out.p[3]), (7, 16, 6_000_001, false));
    }

    #[test]
    fn refuses_bad_packets_naming_the_byte() {
        let mut s = State::default();
        let mut out = OwnedEvents::default();
        let mut err = |data: &[u8], base: u64| {
            decode_packet(data, base, 4, 4, &mut s, "p", &mut out).unwrap_err().to_string()
        };
        assert!(err(&[0; 3], 0).contains("at byte 2: 3 bytes are not whole 16-bit libcaer_cmp words"));
        let e = err(&words(&[0x2004, 0x3000]), 0);
        assert!(e.contains("at byte 2: event at (4, 0) is outside the 4 x 4 sensor"), "{e}");
        let e = err(&words(&[0x2000, 0x6123]), 0);
        assert!(e.contains("at byte 2: libcaer_cmp word 0x6123 has code 6"), "{e}");
        let e = err(&words(&[0x2000, 0x4002, 0x5004]), 0); // base y 2, bit 2
        assert!(e.contains("at byte 4: event at (0, 4)"), "{e}");
        let mut out = OwnedEvents::default();
        decode_packet(&words(&[0x2000, 0x3000]), 9_000, 4, 4, &mut s, "p", &mut out).unwrap();
        let e = decode_packet(&words(&[0x3000]), 1_000, 4, 4, &mut s, "p", &mut out).unwrap_err().to_string();
        assert!(e.contains("timestamp decreases from 9 to 1 us"), "{e}");
    }
}
