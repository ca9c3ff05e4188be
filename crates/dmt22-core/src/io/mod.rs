//! Event files: readers and writers that stream in bounded memory, and atomic output.
//!
//! Every error names the file and, for bad content, the byte offset. Writers write to a
//! temporary name beside the target and rename it, so an interrupted write leaves no
//! half-written file under the final name.

pub mod aedat2;
pub mod aedat3;
pub mod aedat4;
mod aedat4_write;
mod aedat4_xml;
mod ascii_header;
mod atomic;
pub mod chip;
pub mod chunks;
pub mod dat;
pub mod dv_net;
pub mod es;
pub mod evt;
mod flatbuf;
pub mod jaer_udp;
pub mod libcaer;
pub mod libcaer_cmp;
mod lz4_frame;
pub mod open_file;
mod reader;
mod wrap32;

pub use open_file::{OpenFile, sniff};
pub use reader::{Decode, EventReader, FileInfo, Format, ReadCounts, SizeOverride};

use std::fs::File;
use std::path::Path;

use crate::error::{Error, Result};
use crate::events::Events;

/// Open `path` for reading when it is a regular file (following symlinks): a FIFO, socket or
/// device is refused at once with [`Error::BadFile`], before an `open` that could block
/// forever. Returns the file, its length and the name to show in errors.
pub(crate) fn open_regular(path: &Path) -> Result<(File, u64, String)> {
    let shown = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| Error::io(&shown, e))?;
    if !meta.is_file() && !meta.is_dir() {
        return Err(Error::BadFile {
            path: shown,
            offset: 0,
            reason: "not a regular file (a FIFO, socket or device); give a file".into(),
        });
    }
    let file = File::open(path).map_err(|e| Error::io(&shown, e))?;
    // checked again on the open file: the name may have been replaced in between
    let meta = file.metadata().map_err(|e| Error::io(&shown, e))?;
    if meta.is_dir() {
        return Err(Error::io(&shown, std::io::Error::from(std::io::ErrorKind::IsADirectory)));
    }
    if !meta.is_file() {
        return Err(Error::BadFile { path: shown, offset: 0, reason: "not a regular file".into() });
    }
    Ok((file, meta.len(), shown))
}

/// Check that `events` fit a writer's `width` x `height` sensor (`name` the writer's setting for
/// it, `of` what that sensor belongs to, for the message) and come after its last time `last_t`.
pub(crate) fn check_append(
    events: &Events<'_>,
    name: &'static str,
    (width, height): (u16, u16),
    of: &str,
    last_t: Option<i64>,
) -> Result<()> {
    if events.width() > width || events.height() > height {
        return Err(Error::InvalidConfig {
            name,
            reason: format!(
                "the events are for a {} x {} sensor, larger than the {width} x {height} of {of}",
                events.width(),
                events.height(),
            ),
        });
    }
    if let (Some(&first), Some(previous)) = (events.t().first(), last_t)
        && first < previous
    {
        return Err(Error::UnsortedAcrossCalls { value: first, previous });
    }
    Ok(())
}
