//! The pieces shared by the `#`-line ASCII headers of AEDAT 2.0 and 3.1: the magic check and
//! the line splitter (what each format makes of the lines stays in its own parser).

use crate::error::{Error, Result};

/// Fail with [`Error::BadFile`] (offset 0) unless `head` starts with `magic`; `format` names
/// the format in the message, e.g. "AEDAT 2.0".
pub(crate) fn check_magic(head: &[u8], magic: &[u8], format: &str, path: &str) -> Result<()> {
    if head.starts_with(magic) {
        return Ok(());
    }
    let shown = String::from_utf8_lossy(&head[..head.len().min(16)]);
    let magic = String::from_utf8_lossy(magic);
    Err(Error::BadFile {
        path: path.into(),
        offset: 0,
        reason: format!("not an {format} file: it starts with {shown:?}, not {magic:?}"),
    })
}

/// The line starting at `pos` without its line end (`\n` or `\r\n`), and the offset after that
/// line end; `None` when no `\n` follows `pos`.
pub(crate) fn next_line(head: &[u8], pos: usize) -> Option<(&[u8], usize)> {
    let len = head[pos..].iter().position(|&b| b == b'\n')?;
    let line = &head[pos..pos + len];
    Some((line.strip_suffix(b"\r").unwrap_or(line), pos + len + 1))
}
