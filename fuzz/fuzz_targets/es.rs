//! Fuzz the Event Stream reader: `cargo fuzz run es corpus/es`. A first byte below 2 puts a
//! fixed DVS or ATIS header before the rest (so the mutations go to the byte state machines);
//! any other input is taken as a whole file (so the header parser is fuzzed too).
#![no_main]

#[path = "common.rs"]
mod common;

const HEADERS: [&[u8]; 2] =
    [b"Event Stream\x02\x00\x00\x01\xf0\x00\xb4\x00", b"Event Stream\x02\x00\x00\x02\xf0\x00\xb4\x00"];

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    match data.split_first() {
        Some((&k, rest)) if (k as usize) < HEADERS.len() => {
            common::exercise(&[HEADERS[k as usize], rest].concat(), dmt22_core::io::Format::Es);
        }
        _ => common::exercise(data, dmt22_core::io::Format::Es),
    }
});
