//! The live-input check, shared by the `live` fuzz target and the corpus replay test
//! (`crates/dmt22-core/tests/fuzz_corpus.rs`): untrusted network bytes through the decoders.
//!
//! The first byte picks the mode. Even: jAER UDP datagrams (the rest split at every 0xFF byte;
//! bit 1 clear = sequence numbers, bit 2 set = little-endian). Odd: a DV TCP stream fed in
//! pieces of `mode / 2` bytes. Neither may panic; time never goes back; the counts add up (every
//! datagram is decoded, malformed, reordered, unsynced, unconfirmed or still held; every record of a decoded datagram is an event,
//! skipped or out of range); a DV error leaves the decoder usable for inspection (its header and
//! counts readable, the counted events the ones handed out, more bytes refused or taken, never
//! a panic).

use dmt22_core::OwnedEvents;
use dmt22_core::io::chip::Chip;
use dmt22_core::io::dv_net::DvStreamDecoder;
use dmt22_core::io::jaer_udp::UdpDecoder;

pub fn check(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else { return };
    let mut out = OwnedEvents::with_capacity(0);
    if mode % 2 == 0 {
        let sequence_numbers = mode & 2 == 0;
        let mut d = UdpDecoder::new(Chip::davis240c(), sequence_numbers, mode & 4 != 0);
        let (mut grams, mut records_decoded) = (0u64, 0u64);
        // records of the datagrams held (they jump the clock), decoded or dropped later
        let mut held: Vec<u64> = Vec::new();
        let header = if sequence_numbers { 4 } else { 0 };
        for gram in rest.split(|&b| b == 0xFF) {
            let before = d.counts();
            d.decode(gram, &mut out);
            grams += 1;
            let c = d.counts();
            let dropped = (c.unconfirmed - before.unconfirmed) as usize;
            assert!(dropped <= held.len(), "dropped more than held: {c:?}");
            held.drain(..dropped);
            if d.held() > held.len() {
                held.push(((gram.len() - header) / 8) as u64);
            }
            let decoded = (c.datagrams - before.datagrams) as usize;
            if decoded > 0 {
                records_decoded += ((gram.len() - header) / 8) as u64;
            }
            if decoded > 1 {
                // the held ones confirmed, decoded with this one
                assert_eq!((decoded, d.held()), (held.len() + 1, 0), "released: {c:?}");
                records_decoded += held.drain(..).sum::<u64>();
            }
            assert_eq!(d.held(), held.len(), "held: {c:?}");
        }
        let c = d.counts();
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]), "time goes back");
        assert_eq!(c.events as usize, out.t.len());
        let ended = c.datagrams + c.malformed + c.reordered + c.unsynced + c.unconfirmed;
        assert_eq!(ended + d.held() as u64, grams, "datagrams: {c:?}");
        assert_eq!(c.events + c.skipped + c.out_of_range, records_decoded, "records: {c:?}");
    } else {
        let mut d = DvStreamDecoder::new("fuzz");
        let piece = usize::from(mode / 2).max(1);
        let mut failed = false;
        for chunk in rest.chunks(piece) {
            if d.feed(chunk, &mut out).is_err() {
                failed = true;
                break;
            }
        }
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]), "time goes back");
        // usable for inspection, error or not
        let c = d.counts();
        assert_eq!(c.events as usize, out.t.len(), "{c:?}");
        assert!(c.bytes <= rest.len() as u64);
        let _ = d.header().cloned();
        if failed {
            // more bytes after an error: an error or events, never a panic
            let _ = d.feed(&[0u8; 64], &mut out);
            assert_eq!(d.counts().events as usize, out.t.len());
        }
    }
}
