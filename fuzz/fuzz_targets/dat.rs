//! Fuzz the Prophesee DAT reader: `cargo fuzz run dat corpus/dat`. A first byte below 2 puts a
//! fixed header before the rest (so the mutations go to the records); any other input is taken
//! as a whole file (so the `%` header parser is fuzzed too).
#![no_main]

#[path = "common.rs"]
mod common;

const HEADERS: [&[u8]; 2] = [
    b"% Data file containing CD events.\n% Version 2\n% Height 180\n% Width 240\n\x0c\x08",
    b"% Version 1\n% Width 240\n% Height 180\n% T0 1000\n\x00\x08",
];

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    match data.split_first() {
        Some((&k, rest)) if (k as usize) < HEADERS.len() => {
            common::exercise(&[HEADERS[k as usize], rest].concat(), dmt22_core::io::Format::Dat);
        }
        _ => common::exercise(data, dmt22_core::io::Format::Dat),
    }
});
