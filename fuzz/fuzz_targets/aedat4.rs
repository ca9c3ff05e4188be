//! Fuzz the AEDAT 4 reader: `cargo fuzz run aedat4 corpus/aedat4`.
#![no_main]

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    common::exercise(data, dmt22_core::io::Format::Aedat4);
});
