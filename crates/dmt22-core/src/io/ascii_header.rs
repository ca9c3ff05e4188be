//! The `#`-line ASCII headers of AEDAT 2.0 and 3.1: the one [`Header`] type both parse into,
//! and the [`Lines`] cursor both parsers walk the lines with (the magic check, the line
//! splitter, errors at the current line). What each format makes of the lines stays in its own
//! parser.

use super::chip::{Chip, known_names};
use crate::error::{Error, Result};

/// A parsed `#`-line header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// Header lines without their line ends, the magic line first.
    pub lines: Vec<String>,
    /// The sensor the header names, when it names one: AEDAT 2.0's `#AEChip:` class, AEDAT
    /// 3.1's first `#Source N:` device.
    pub chip: Option<String>,
    /// Byte offset of the first record or packet.
    pub data_offset: u64,
}

impl Header {
    /// The sensor: `given` when there is one, else the chip the header names in its `line`
    /// (`"#AEChip"`, `"#Source"`). Errors name `path` and the known chips.
    pub fn chip_or(&self, given: Option<Chip>, line: &str, path: &str) -> Result<Chip> {
        if let Some(chip) = given {
            return Ok(chip);
        }
        let why = match &self.chip {
            Some(name) => match Chip::from_name(name) {
                Some(chip) => return Ok(chip),
                None => format!("unknown chip {name:?} in the {line} line"),
            },
            None => format!("the header names no chip ({line} line)"),
        };
        let reason = format!("{why}; give the chip ({})", known_names());
        Err(Error::BadFile { path: path.into(), offset: 0, reason })
    }
}

/// A `#`-header file opened for its decoder: the file positioned at the first record, its
/// length, its header, the sensor and the name to show in errors. The AEDAT 2.0 and 3.1
/// decoders keep it whole, as their field `src`.
pub(crate) struct Opened {
    pub file: std::fs::File,
    pub len: u64,
    pub header: Header,
    pub chip: Chip,
    pub shown: String,
}

/// Parse the header of the opened `src` (its first 1 MiB) with `parse` and find its sensor
/// (`chip`, or the one the header names in its `line`, see [`Header::chip_or`]).
pub(crate) fn open(
    src: super::OpenFile,
    chip: Option<Chip>,
    parse: fn(&[u8], &str) -> Result<Header>,
    line: &str,
) -> Result<Opened> {
    use std::io::{Seek, SeekFrom};
    let (mut file, len, head, shown) = src.into_head(MAX_HEADER)?;
    let header = parse(&head, &shown)?;
    let chip = header.chip_or(chip, line, &shown)?;
    file.seek(SeekFrom::Start(header.data_offset)).map_err(|e| Error::io(&shown, e))?;
    Ok(Opened { file, len, header, chip, shown })
}

/// A header longer than this is not a header.
pub(crate) const MAX_HEADER: usize = 1 << 20;

/// A header being parsed: the first bytes of the file, the offset of the current line and
/// what has been collected so far.
pub(crate) struct Lines<'a> {
    pub head: &'a [u8],
    path: &'a str,
    /// Offset of the current line.
    pub pos: usize,
    pub header: Header,
}

impl<'a> Lines<'a> {
    /// Start at the magic line, after checking `head` starts with `magic` (see [`check_magic`]).
    pub fn start(head: &'a [u8], path: &'a str, magic: &[u8], format: &str) -> Result<Self> {
        check_magic(head, magic, format, path)?;
        Ok(Self { head, path, pos: 0, header: Header { lines: Vec::new(), chip: None, data_offset: 0 } })
    }

    /// [`Error::BadFile`] at the current line.
    pub fn bad(&self, reason: String) -> Error {
        Error::BadFile { path: self.path.into(), offset: self.pos as u64, reason }
    }

    /// The current line without its line end, and the offset after it (see [`next_line`]).
    pub fn line(&self) -> Option<(&'a [u8], usize)> {
        next_line(self.head, self.pos)
    }

    /// Keep `text` as a header line; the next line starts at `next`.
    pub fn keep(&mut self, text: String, next: usize) {
        self.header.lines.push(text);
        self.pos = next;
    }

    /// The header, its data starting at the current line.
    pub fn done(mut self) -> Header {
        self.header.data_offset = self.pos as u64;
        self.header
    }
}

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

/// A header line is text in any 8-bit encoding (jAER writes user names, host names and paths in
/// the platform's, UTF-8 or Latin-1): no control bytes but tab and CR. A record's or event
/// word's bytes almost always hold one (0x00 to 0x1F), which is how a header without its end
/// marker ends (AEDAT 2.0's `#`, EVT's `%` lines).
pub(crate) fn is_text(line: &[u8]) -> bool {
    line.iter().all(|&b| b == b'\t' || b == b'\r' || (b >= 0x20 && b != 0x7F))
}

/// The line starting at `pos` without its line end (`\n` or `\r\n`), and the offset after that
/// line end; `None` when no `\n` follows `pos`.
pub(crate) fn next_line(head: &[u8], pos: usize) -> Option<(&[u8], usize)> {
    let len = head[pos..].iter().position(|&b| b == b'\n')?;
    let line = &head[pos..pos + len];
    Some((line.strip_suffix(b"\r").unwrap_or(line), pos + len + 1))
}
