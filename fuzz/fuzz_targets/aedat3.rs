//! Fuzz the AEDAT 3.1 reader: `cargo fuzz run aedat3 corpus/aedat3`.
#![no_main]

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    common::exercise(data, dmt22_core::io::Format::Aedat3);
});
