//! Fuzz the AEDAT 2.0 reader: `cargo fuzz run aedat2 corpus/aedat2`.
#![no_main]

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    common::exercise(data, dmt22_core::io::Format::Aedat2);
});
