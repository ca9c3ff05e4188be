//! Atomic file output: a writer writes a temporary file beside the target, then renames it.
//!
//! The temporary file is created with `create_new` (O_CREAT | O_EXCL: never through a
//! symlink, never onto an existing file) under a random name, `.NAME.RANDOM.part`, in the
//! target's folder. It is removed on every failure, a failed rename included. The final file
//! keeps the permission bits of the file it replaces; a new file gets 0o666 & ~umask.

use std::fs::{File, OpenOptions};
use std::hash::{BuildHasher, RandomState};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Names tried before giving up (each collision is a file someone else created).
const ATTEMPTS: u32 = 64;

/// An unpredictable 64-bit value: std's `RandomState` is keyed from the OS's random source
/// once per process; the counter and the clock make every call different.
fn random_u64() -> u64 {
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    RandomState::new().hash_one((COUNTER.fetch_add(1, Ordering::Relaxed), nanos, std::process::id()))
}

/// The folder of `path` (`.` for a bare name).
fn folder_of(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Create a fresh temporary file beside `path`; returns its name and the open file. Errors
/// name `path`.
pub(crate) fn create_temp(path: &Path) -> Result<(PathBuf, File)> {
    let shown = path.display().to_string();
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let dir = folder_of(path);
    for _ in 0..ATTEMPTS {
        let tmp = dir.join(format!(".{name}.{:016x}.part", random_u64()));
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(file) => return Ok((tmp, file)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(Error::io(&shown, e)),
        }
    }
    Err(Error::io(&shown, std::io::Error::other("could not create a temporary file beside it")))
}

/// Finish a temporary file from [`create_temp`]: sync it, give it the permission bits of the
/// file it replaces (if any), and rename it to `path`. On any failure the temporary file is
/// removed and `path` is left as it was.
pub(crate) fn commit(tmp: &Path, file: File, path: &Path) -> Result<()> {
    let shown = path.display().to_string();
    let result = (|| {
        file.sync_all()?;
        // symlink_metadata: a link at `path` is replaced by the rename, not followed
        if let Ok(old) = std::fs::symlink_metadata(path)
            && old.is_file()
        {
            file.set_permissions(old.permissions())?;
        }
        drop(file);
        std::fs::rename(tmp, path)
    })();
    result.map_err(|e| {
        discard(tmp);
        Error::io(&shown, e)
    })
}

/// Remove a temporary file after a failure (an error removing it is not worth reporting over
/// the failure itself).
pub(crate) fn discard(tmp: &Path) {
    let _ = std::fs::remove_file(tmp);
}

/// Write all of `bytes`, mapping errors to the target's name.
pub(crate) fn put(w: &mut impl Write, bytes: &[u8], path: &str) -> Result<()> {
    w.write_all(bytes).map_err(|e| Error::io(path, e))
}

/// Write all of `bytes` to a writer's output, `None` once the writer is finished (then an
/// [`Error::InvalidConfig`] naming `path`).
pub(crate) fn put_unfinished(w: Option<&mut impl Write>, bytes: &[u8], path: &str) -> Result<()> {
    let w = w.ok_or_else(|| Error::InvalidConfig {
        name: "writer",
        reason: format!("{path} is already finished"),
    })?;
    put(w, bytes, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "dmt22-atomic-{tag}-{}-{:x}",
            std::process::id(),
            random_u64()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn names_are_random_and_never_reused() {
        let dir = scratch("names");
        let target = dir.join("out.aedat");
        let (a, fa) = create_temp(&target).unwrap();
        let (b, fb) = create_temp(&target).unwrap();
        assert_ne!(a, b);
        let name = a.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(".out.aedat.") && name.ends_with(".part"), "{name}");
        drop((fa, fb));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn keeps_permissions_and_never_writes_through_a_link() {
        use std::os::unix::fs::PermissionsExt;
        let dir = scratch("perm");
        let target = dir.join("out.bin");
        std::fs::write(&target, b"old").unwrap();
        std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o640)).unwrap();
        let (tmp, mut f) = create_temp(&target).unwrap();
        f.write_all(b"new").unwrap();
        commit(&tmp, f, &target).unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        assert_eq!(std::fs::metadata(&target).unwrap().permissions().mode() & 0o777, 0o640);
        // a link planted at the final name is replaced, its target untouched
        let victim = dir.join("victim");
        std::fs::write(&victim, b"keep").unwrap();
        let link = dir.join("link.bin");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        let (tmp, mut f) = create_temp(&link).unwrap();
        f.write_all(b"data").unwrap();
        commit(&tmp, f, &link).unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
        assert!(!std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_rename_leaves_nothing() {
        let dir = scratch("rename");
        // renaming a file onto a non-empty folder fails
        let target = dir.join("sub");
        std::fs::create_dir_all(target.join("inner")).unwrap();
        let (tmp, f) = create_temp(&target).unwrap();
        assert!(commit(&tmp, f, &target).is_err());
        assert!(!tmp.exists());
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1, "{left:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
