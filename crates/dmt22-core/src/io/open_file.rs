//! A file opened once for every use a caller makes of it: [`OpenFile`] (the one `open`, the
//! content sniffing of the binary formats, more readers of it by `dup`, never by name again)
//! and [`sniff`], which tells the binary formats from their first bytes.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::reader::Format;
use crate::error::{Error, Result};

/// The bytes [`sniff`] looks at (enough for the `%` header lines that tell DAT from RAW EVT).
pub const SNIFF_BYTES: usize = 4096;

/// At most this many bytes are read by one [`OpenFile::read_at`].
pub const MAX_PEEK: usize = 1 << 20;

/// A regular file, opened once: its length and the name errors show. Readers of it
/// ([`crate::io::EventReader::open_file`]) read through a duplicate of its descriptor, so the
/// file is opened by name only here; readers made from one `OpenFile` share its file position,
/// so use one at a time.
#[derive(Debug)]
pub struct OpenFile {
    file: File,
    len: u64,
    shown: String,
}

impl OpenFile {
    /// Open `path` when it is a regular file (see [`super::open_regular`]: a FIFO, socket or
    /// device is refused before an `open` that could block).
    pub fn open(path: &Path) -> Result<OpenFile> {
        let (file, len, shown) = super::open_regular(path)?;
        Ok(OpenFile { file, len, shown })
    }

    /// The file's length in bytes when it was opened.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// True for an empty file.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The name errors show.
    pub fn shown(&self) -> &str {
        &self.shown
    }

    /// Up to `n` bytes (at most [`MAX_PEEK`]) from byte `offset`, fewer at the end of the file;
    /// no reader's position moves.
    pub fn read_at(&self, offset: u64, n: usize) -> Result<Vec<u8>> {
        use std::os::unix::fs::FileExt;
        let room = self.len.saturating_sub(offset);
        let n = n.min(MAX_PEEK).min(usize::try_from(room).unwrap_or(usize::MAX));
        let mut buf = vec![0u8; n];
        let mut got = 0;
        while got < n {
            match self.file.read_at(&mut buf[got..], offset + got as u64) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(Error::io(&self.shown, e)),
            }
        }
        buf.truncate(got);
        Ok(buf)
    }

    /// The binary format of the file's content, if it is one (see [`sniff`]).
    pub fn sniff(&self) -> Result<Option<Format>> {
        sniff(&self.read_at(0, SNIFF_BYTES)?, &self.shown)
    }

    /// Another handle on the same open file (a duplicate descriptor, not a second `open`).
    pub fn try_clone(&self) -> Result<OpenFile> {
        let file = self.file.try_clone().map_err(|e| Error::io(&self.shown, e))?;
        Ok(OpenFile { file, len: self.len, shown: self.shown.clone() })
    }

    /// The file (positioned at its start), its length and the name errors show.
    pub(crate) fn into_parts(mut self) -> Result<(File, u64, String)> {
        self.file.seek(SeekFrom::Start(0)).map_err(|e| Error::io(&self.shown, e))?;
        Ok((self.file, self.len, self.shown))
    }

    /// [`OpenFile::into_parts`] and the first `max_head` bytes (the file position left after
    /// them), for a header parser.
    pub(crate) fn into_head(self, max_head: usize) -> Result<(File, u64, Vec<u8>, String)> {
        let (mut file, len, shown) = self.into_parts()?;
        let mut head = Vec::with_capacity(max_head.min(usize::try_from(len).unwrap_or(usize::MAX)));
        (&mut file).take(max_head as u64).read_to_end(&mut head).map_err(|e| Error::io(&shown, e))?;
        Ok((file, len, head, shown))
    }

    /// The file itself, for a caller that reads it another way (a format the core does not
    /// read); its position is left where it is.
    pub fn into_file(self) -> File {
        self.file
    }
}

/// The binary format whose first bytes `head` are (the start of a file; [`SNIFF_BYTES`] are
/// enough): the AEDAT magic lines (`#!AER-DAT2.0`, `#!AER-DAT3.1`, `#!AER-DAT4.0`),
/// Prophesee's `%` text header (RAW EVT or DAT) and Event Stream's `Event Stream` signature. `None` when it is none of them (a text, npz / npy or HDF5
/// file is the caller's). [`Error::BadFile`] (naming `path`) for content that names a format
/// dmt22 does not read: another AEDAT version.
pub fn sniff(head: &[u8], path: &str) -> Result<Option<Format>> {
    let refuse = |reason: String| Err(Error::BadFile { path: path.into(), offset: 0, reason });
    if head.starts_with(b"%") {
        return Ok(Some(percent_format(head)));
    }
    if head.starts_with(super::es::MAGIC) {
        return Ok(Some(Format::Es));
    }
    for (magic, format) in [
        (&b"#!AER-DAT2.0"[..], Format::Aedat2),
        (b"#!AER-DAT3.1", Format::Aedat3),
        (b"#!AER-DAT4.0", Format::Aedat4),
    ] {
        if head.starts_with(magic) {
            return Ok(Some(format));
        }
    }
    if let Some(rest) = head.strip_prefix(b"#!AER-DAT") {
        let version = String::from_utf8_lossy(&rest[..rest.len().min(3)]);
        return refuse(format!("AEDAT {version} is not a version dmt22 reads (2.0, 3.1, 4.0)"));
    }
    Ok(None)
}

/// Which of Prophesee's `%`-header formats `head` starts: RAW EVT when a header line is an
/// `evt` or `format` line, else DAT when one is Metavision's `Data file containing ...` or a
/// `Version` line (faery's short DAT header), else RAW EVT (whose reader then says what its
/// header lacks).
fn percent_format(head: &[u8]) -> Format {
    let mut dat = false;
    for line in head.split(|&b| b == b'\n').take_while(|l| l.starts_with(b"%")) {
        let text = String::from_utf8_lossy(&line[1..]).trim().to_ascii_lowercase();
        let key = text.split_whitespace().next().unwrap_or("");
        match key {
            "evt" | "format" => return Format::Evt,
            "version" => dat = true,
            _ if text.starts_with("data file containing") => dat = true,
            _ => {}
        }
    }
    if dat { Format::Dat } else { Format::Evt }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sniffs_the_binary_formats_and_refuses_their_relatives() {
        let s = |head: &[u8]| sniff(head, "f");
        assert_eq!(s(b"#!AER-DAT2.0\r\n#rest").unwrap(), Some(Format::Aedat2));
        assert_eq!(s(b"#!AER-DAT3.1\r\n").unwrap(), Some(Format::Aedat3));
        assert_eq!(s(b"#!AER-DAT4.0\r\n").unwrap(), Some(Format::Aedat4));
        assert_eq!(s(b"% evt 3.0\n").unwrap(), Some(Format::Evt));
        assert_eq!(s(b"%").unwrap(), Some(Format::Evt));
        for other in [&b""[..], b"t,x,y,p\n", b"PK\x03\x04", b"\x93NUMPY", b"\x89HDF\r\n\x1a\n", b"#!AER"] {
            assert_eq!(s(other).unwrap(), None, "{other:?}");
        }
        let err = s(b"#!AER-DAT5.0\r\n").unwrap_err().to_string();
        assert!(err.contains("AEDAT 5.0 is not a version dmt22 reads"), "{err}");
        assert!(s(b"#!AER-DAT").unwrap_err().to_string().contains("AEDAT  is not"));
        assert_eq!(s(b"% Data file containing CD events\n% Version 2\n\x0c\x08").unwrap(), Some(Format::Dat));
        assert_eq!(s(b"% Version 2\n% Width 640\n% Height 480\n\x0c\x08").unwrap(), Some(Format::Dat));
        assert_eq!(s(b"% Version 2\n% evt 3.0\n").unwrap(), Some(Format::Evt));
        assert_eq!(s(b"Event Stream\x02\x00\x00\x01").unwrap(), Some(Format::Es));
    }

    #[test]
    fn an_open_file_is_read_at_offsets_and_cloned_without_a_second_open() {
        let dir = std::env::temp_dir().join(format!("dmt22-open-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.aedat");
        std::fs::write(&path, b"#!AER-DAT2.0\r\n0123456789").unwrap();
        let f = OpenFile::open(&path).unwrap();
        assert_eq!((f.len(), f.is_empty()), (24, false));
        assert_eq!(f.sniff().unwrap(), Some(Format::Aedat2));
        assert_eq!(f.read_at(14, 4).unwrap(), b"0123");
        assert_eq!(f.read_at(20, 100).unwrap(), b"6789");
        assert!(f.read_at(100, 4).unwrap().is_empty());
        let (_, len, head, _) = f.try_clone().unwrap().into_head(16).unwrap();
        assert_eq!((len, &head[..]), (24, &b"#!AER-DAT2.0\r\n01"[..]));
        assert!(OpenFile::open(&dir).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
