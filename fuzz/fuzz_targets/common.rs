//! Shared by the fuzz targets: each input becomes a file (readers take paths), read whole and
//! in chunks, with and without a chip override. Errors are fine; panics, hangs and unbounded
//! allocations are the findings.

use std::path::PathBuf;

use dmt22_core::io::chip::Chip;
use dmt22_core::io::{EventReader, Format};

pub fn temp_file(data: &[u8]) -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let path = dir.join(format!("dmt22-fuzz-{}.bin", std::process::id()));
    std::fs::write(&path, data).expect("temp file");
    path
}

pub fn exercise(data: &[u8], format: Format) {
    let path = temp_file(data);
    for chip in [None, Some(Chip::davis240c()), Chip::from_name("DVS128")] {
        let whole = EventReader::open(&path, format, chip.clone()).and_then(|mut r| r.read_all());
        let Ok(mut r) = EventReader::open(&path, format, chip) else { continue };
        let mut n = 0;
        let mut end = r.peek_t().ok().flatten().unwrap_or(0);
        loop {
            end = end.saturating_add(1000);
            match r.next_chunk(97, Some(end)) {
                Ok(Some(c)) => {
                    assert!(c.len() <= 97);
                    assert!(c.t.iter().all(|&t| t < end));
                    n += c.len();
                    if c.is_empty() {
                        // skip an empty stretch of time in one step
                        match r.peek_t() {
                            Ok(Some(t)) => end = t,
                            _ => break,
                        }
                    }
                }
                Ok(None) | Err(_) => break,
            }
            if n > 10_000_000 {
                break;
            }
        }
        if let Ok(all) = whole {
            // a file that reads whole reads the same in chunks
            assert_eq!(all.len(), n);
        }
    }
}
