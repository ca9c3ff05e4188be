//! The checks of the `limits` fuzz target, shared with the corpus replay test
//! (`crates/dmt22-core/tests/fuzz_corpus.rs`). The input picks a sensor size
//! (past the limit, or below 512 so iterations stay fast), a step, a `max_bytes` and sorted
//! arbitrary i64 timestamps (long gaps, huge spans), then builds TBR and ROI accumulators and a
//! filter chain and pushes and advances them. Errors are fine; a panic, an overflow, or a
//! result larger than `max_bytes` is a finding (libFuzzer's malloc limit catches the rest).
use dmt22_core::events::Events;
use dmt22_core::features::{RoiAccumulator, RoiConfig, TbrAccumulator, TbrConfig};
use dmt22_core::filters::{FilterChain, FilterConfig};
use dmt22_core::limits::MAX_SENSOR_SIDE;

fn take<const N: usize>(data: &mut &[u8]) -> [u8; N] {
    let mut out = [0u8; N];
    let n = data.len().min(N);
    out[..n].copy_from_slice(&data[..n]);
    *data = &data[n..];
    out
}

/// Build and drive the accumulators and a chain from `input`; panics on a finding.
pub fn check(input: &[u8]) {
    let mut data = input;
    // sides past the limit stay as they are (refused before any allocation); valid ones are
    // kept small, so an iteration does not spend its time zeroing sensor-sized state
    let side = |v: u16| if u32::from(v) > MAX_SENSOR_SIDE { v } else { v % 512 };
    let width = side(u16::from_le_bytes(take::<2>(&mut data)));
    let height = side(u16::from_le_bytes(take::<2>(&mut data)));
    let dt = i64::from_le_bytes(take::<8>(&mut data));
    let bits = u32::from(take::<1>(&mut data)[0] % 10);
    let max_bytes = u64::from(u32::from_le_bytes(take::<4>(&mut data))) % (1 << 20);
    let advance_to = i64::from_le_bytes(take::<8>(&mut data));
    let mut t: Vec<i64> = data
        .chunks(8)
        .map(|c| {
            let mut b = [0u8; 8];
            b[..c.len()].copy_from_slice(c);
            i64::from_le_bytes(b)
        })
        .collect();
    t.sort_unstable();
    let n = t.len();
    let (w, h) = (width.max(1), height.max(1));
    let x: Vec<u16> = (0..n).map(|i| (i as u16) % w).collect();
    let y: Vec<u16> = (0..n).map(|i| (i as u16 / 3) % h).collect();
    let p: Vec<bool> = (0..n).map(|i| i % 2 == 0).collect();
    let Ok(events) = Events::new(&x, &y, &t, &p, u32::from(width), u32::from(height)) else { return };
    let config = TbrConfig { dt_bin_us: dt, bits, t0_us: None };
    if let Ok(acc) = TbrAccumulator::new(width, height, config) {
        let mut acc = acc.with_max_bytes(max_bytes);
        let frame = u64::from(width) * u64::from(height) + 8;
        if let Ok(f) = acc.push(events) {
            assert!(
                (f.frames.len() + 8 * f.start_us.len()) as u64 <= max_bytes.max(frame),
                "TBR past max_bytes"
            );
        }
        if let Ok(f) = acc.advance(advance_to) {
            assert!(
                (f.frames.len() + 8 * f.start_us.len()) as u64 <= max_bytes.max(frame),
                "TBR past max_bytes"
            );
        }
        let _ = acc.finish();
    }
    let config = RoiConfig { step_us: dt, t0_us: None, edge: 2, min_events: 1 };
    if let Ok(acc) = RoiAccumulator::new(width, height, config) {
        let mut acc = acc.with_max_bytes(max_bytes);
        if let Ok(s) = acc.push(events) {
            assert!(24 * s.len() as u64 <= max_bytes.max(24), "ROI past max_bytes");
        }
        if let Ok(s) = acc.advance(advance_to) {
            assert!(24 * s.len() as u64 <= max_bytes.max(24), "ROI past max_bytes");
        }
        let _ = acc.finish();
    }
    if let Ok(mut chain) = FilterChain::new(u32::from(width), u32::from(height), FilterConfig::default()) {
        let _ = chain.push(events, 1);
    }
}
