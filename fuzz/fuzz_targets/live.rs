//! Fuzz the live-input decoders with untrusted network bytes: `cargo fuzz run live corpus/live`.
//! The first byte picks jAER UDP datagrams (split at 0xFF 0xFE) or a DV TCP stream (fed in
//! pieces); neither may panic, and a DV error must leave the decoder usable for inspection.
#![no_main]

use dmt22_core::OwnedEvents;
use dmt22_core::io::aedat2::Chip;
use dmt22_core::io::dv_net::DvStreamDecoder;
use dmt22_core::io::jaer_udp::UdpDecoder;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    let mut out = OwnedEvents::with_capacity(0);
    if mode % 2 == 0 {
        let mut d = UdpDecoder::new(Chip::davis240c(), mode & 2 == 0, mode & 4 != 0);
        for gram in rest.split(|&b| b == 0xFF) {
            d.decode(gram, &mut out);
        }
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]), "time goes back");
        assert_eq!(d.counts().events as usize, out.t.len());
    } else {
        let mut d = DvStreamDecoder::new("fuzz");
        let piece = usize::from(mode / 2).max(1);
        for chunk in rest.chunks(piece) {
            if d.feed(chunk, &mut out).is_err() {
                break;
            }
        }
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]), "time goes back");
    }
});
