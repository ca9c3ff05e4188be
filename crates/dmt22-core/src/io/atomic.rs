//! Atomic file output: writers write to a temporary name in the target's folder, then rename.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A fresh temporary name in `path`'s folder: `.NAME.PID.N.part`.
pub(crate) fn temp_name(path: &Path) -> std::path::PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    dir.join(format!(".{name}.{}.{}.part", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed)))
}

/// Write all of `bytes`, mapping errors to the target's name.
pub(crate) fn put(w: &mut impl Write, bytes: &[u8], path: &str) -> Result<()> {
    w.write_all(bytes).map_err(|e| Error::io(path, e))
}
