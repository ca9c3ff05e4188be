//! One reader for every binary format. Each format brings a block decoder ([`Decode`]: its
//! header, chip and counts, and [`DecodeBlocks`]); [`Chunked`] cuts any decoder's blocks into
//! chunks, and [`EventReader`] is the one dispatch: a chunked boxed decoder of the format a
//! file was opened as. The counts ([`ReadCounts`]) and the description ([`FileInfo`]) are the
//! same type for every format.

use std::path::Path;

use super::chip::Chip;
use super::chunks::{Block, Chunked, DecodeBlocks};
use super::{OpenFile, aedat2, aedat3, aedat4, dat, es, evt};
use crate::error::{Error, Result};
use crate::events::OwnedEvents;
use crate::filters::ColumnsOut;

/// The binary formats the core reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Aedat2,
    Aedat3,
    Aedat4,
    /// Prophesee RAW, EVT 2.0 / 2.1 / 3.0 (the version comes from the header).
    Evt,
    /// Prophesee DAT (CD events, versions 1 and 2).
    Dat,
    /// Event Stream 2.x (DVS and ATIS).
    Es,
}

impl Format {
    /// The format named `name` (`"aedat2"`, `"aedat3"`, `"aedat4"`, `"evt"`).
    pub fn from_name(name: &str) -> Option<Format> {
        match name {
            "aedat2" => Some(Format::Aedat2),
            "aedat3" => Some(Format::Aedat3),
            "aedat4" => Some(Format::Aedat4),
            "evt" => Some(Format::Evt),
            "dat" => Some(Format::Dat),
            "es" => Some(Format::Es),
            _ => None,
        }
    }

    /// The format's name, as [`Format::from_name`] takes it.
    pub fn name(self) -> &'static str {
        match self {
            Format::Aedat2 => "aedat2",
            Format::Aedat3 => "aedat3",
            Format::Aedat4 => "aedat4",
            Format::Evt => "evt",
            Format::Dat => "dat",
            Format::Es => "es",
        }
    }
}

/// A sensor size the caller gives, in place of the file's: each side given replaces the one
/// the file (or the chip given) has. EVT files take both or neither, and need both when their
/// header gives no size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SizeOverride {
    pub width: Option<u16>,
    pub height: Option<u16>,
}

impl SizeOverride {
    /// True when neither side is given.
    pub fn is_none(&self) -> bool {
        self.width.is_none() && self.height.is_none()
    }

    /// Both sides, when both are given; an error when only one is.
    fn both(&self) -> Result<Option<(u16, u16)>> {
        match (self.width, self.height) {
            (Some(w), Some(h)) => Ok(Some((w, h))),
            (None, None) => Ok(None),
            (w, h) => {
                let given = match (w, h) {
                    (Some(w), _) => format!("width {w} without a height"),
                    (_, Some(h)) => format!("height {h} without a width"),
                    _ => unreachable!("matched above"),
                };
                Err(Error::InvalidConfig {
                    name: "sensor",
                    reason: format!("give both width and height (got {given})"),
                })
            }
        }
    }

    /// `chip` with the sides given in place of its own.
    fn apply(&self, chip: &mut Chip) {
        chip.width = self.width.unwrap_or(chip.width);
        chip.height = self.height.unwrap_or(chip.height);
    }
}

/// What a reader has counted so far; a format leaves at 0 what it cannot have.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadCounts {
    /// Polarity events handed out.
    pub events: u64,
    /// Records, words or packets that are not polarity events (APS, IMU, external input,
    /// triggers, packets of other streams), skipped.
    pub skipped: u64,
    /// Timestamp wraps unwrapped (AEDAT 2.0, EVT).
    pub wraps: u64,
    /// Polarity events marked invalid, skipped (AEDAT 3.1).
    pub invalid: u64,
    /// Bytes after the last complete record, word or packet (a truncated tail), ignored.
    pub truncated_bytes: u64,
}

/// `named()` for a counts struct of u64 fields: each field by its name (the name Python sees it
/// under), in order. One line per type instead of the list written out by hand in the bindings.
macro_rules! named_counts {
    ($ty:ty { $($field:ident),* $(,)? }) => {
        impl $ty {
            /// The counts by name, in order.
            pub fn named(&self) -> [(&'static str, u64); { [$(stringify!($field)),*].len() }] {
                [$((stringify!($field), self.$field)),*]
            }
        }
    };
}
pub(crate) use named_counts;

named_counts!(ReadCounts { events, skipped, wraps, invalid, truncated_bytes });

/// What a reader knows about its file: the sensor, the header, and counts so far.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileInfo {
    /// The chip the file names (jAER class, AEDAT 3.1 `#Source`, AEDAT 4 `source`, EVT
    /// sensor), or the one given.
    pub chip: String,
    pub width: u16,
    pub height: u16,
    /// Header lines (AEDAT 4: the lines of its XML description).
    pub header: Vec<String>,
    /// Byte offset of the first record or packet.
    pub data_offset: u64,
    pub counts: ReadCounts,
}

/// A format's block decoder as the one reader sees it.
pub trait Decode: DecodeBlocks + Send {
    /// The sensor the events are for.
    fn chip(&self) -> &Chip;
    /// The sensor, to give it another size before reading ([`SizeOverride`]).
    fn chip_mut(&mut self) -> &mut Chip;
    /// The header lines (AEDAT 4: its XML description, line by line).
    fn header_lines(&self) -> Vec<String>;
    /// Byte offset of the first record or packet.
    fn data_offset(&self) -> u64;
    /// Counts so far, but for `events`, which [`Chunked`] counts as it hands them out.
    fn counts(&self) -> ReadCounts;
}

/// [`Decode`] for a format's decoder whose fields `chip`, `header` (a `$header`, with its
/// `data_offset`) and `counts` say it all, and the format reader's `header()`; `|h| lines` makes
/// the header lines from `&header`. `Decoder.src` reads `chip` and `header` from the decoder's
/// field `src` instead (the `#`-header formats keep them in their opened file). One line per
/// format instead of the same five accessors written out in each.
macro_rules! decode_from_fields {
    ($decoder:ident $(.$src:ident)?, $header:ty, |$h:ident| $lines:expr) => {
        impl $crate::io::chunks::Chunked<$decoder> {
            /// The header parsed when the file was opened.
            pub fn header(&self) -> &$header {
                &self.decoder$(.$src)?.header
            }
        }

        impl $crate::io::Decode for $decoder {
            fn chip(&self) -> &$crate::io::chip::Chip {
                &self$(.$src)?.chip
            }
            fn chip_mut(&mut self) -> &mut $crate::io::chip::Chip {
                &mut self$(.$src)?.chip
            }
            fn header_lines(&self) -> Vec<String> {
                let $h = &self$(.$src)?.header;
                $lines
            }
            fn data_offset(&self) -> u64 {
                self$(.$src)?.header.data_offset
            }
            fn counts(&self) -> $crate::io::ReadCounts {
                self.counts
            }
        }
    };
}
pub(crate) use decode_from_fields;

impl<D: Decode> Chunked<D> {
    /// The sensor the events are for.
    pub fn chip(&self) -> &Chip {
        self.decoder.chip()
    }

    /// Counts so far (a truncated tail may be known from the start).
    pub fn counts(&self) -> ReadCounts {
        ReadCounts { events: self.served, ..self.decoder.counts() }
    }

    /// The chip, header and counts so far.
    pub fn info(&self) -> FileInfo {
        let chip = self.chip();
        FileInfo {
            chip: chip.class.clone(),
            width: chip.width,
            height: chip.height,
            header: self.decoder.header_lines(),
            data_offset: self.decoder.data_offset(),
            counts: self.counts(),
        }
    }
}

impl<D: Decode + ?Sized> DecodeBlocks for Box<D> {
    fn decode_block(&mut self, out: &mut OwnedEvents) -> Result<bool> {
        (**self).decode_block(out)
    }
    fn decode_block_into(&mut self, out: ColumnsOut<'_>, spill: &mut OwnedEvents) -> Result<Block> {
        (**self).decode_block_into(out, spill)
    }
    fn events_room(&self) -> u64 {
        (**self).events_room()
    }
}

impl<D: Decode + ?Sized> Decode for Box<D> {
    fn chip(&self) -> &Chip {
        (**self).chip()
    }
    fn chip_mut(&mut self) -> &mut Chip {
        (**self).chip_mut()
    }
    fn header_lines(&self) -> Vec<String> {
        (**self).header_lines()
    }
    fn data_offset(&self) -> u64 {
        (**self).data_offset()
    }
    fn counts(&self) -> ReadCounts {
        (**self).counts()
    }
}

/// A reader of any binary format, streaming in chunks ([`Chunked::next_chunk`],
/// [`Chunked::read_all`], [`Chunked::peek_t`], [`Chunked::info`]).
pub type EventReader = Chunked<Box<dyn Decode>>;

impl Chunked<Box<dyn Decode>> {
    /// Open `path` as `format`; `chip` overrides the sensor the header names (for EVT only
    /// its size counts). The sensor is checked against [`crate::limits::MAX_SENSOR_SIDE`] for
    /// every format.
    pub fn open(path: &Path, format: Format, chip: Option<Chip>) -> Result<EventReader> {
        let decoder: Box<dyn Decode> = match format {
            Format::Aedat2 => Box::new(aedat2::Reader::open(path, chip)?.into_decoder()),
            Format::Aedat3 => Box::new(aedat3::Reader::open(path, chip)?.into_decoder()),
            Format::Aedat4 => Box::new(aedat4::Reader::open(path, chip)?.into_decoder()),
            Format::Evt => {
                Box::new(evt::Reader::open(path, chip.map(|c| (c.width, c.height)))?.into_decoder())
            }
            Format::Dat => {
                Box::new(dat::Reader::open(path, chip.map(|c| (c.width, c.height)))?.into_decoder())
            }
            Format::Es => Box::new(es::Reader::open(path, chip.map(|c| (c.width, c.height)))?.into_decoder()),
        };
        Self::checked(path, decoder)
    }

    /// Open `path` as `format`, events from the stream `stream` names (AEDAT 4 only; `None`:
    /// the first event stream).
    pub fn open_stream(
        path: &Path,
        format: Format,
        chip: Option<Chip>,
        stream: Option<&aedat4::StreamChoice>,
    ) -> Result<EventReader> {
        match (format, stream) {
            (_, None) => EventReader::open(path, format, chip),
            (Format::Aedat4, Some(s)) => {
                let decoder = aedat4::Reader::open_stream(path, chip, Some(s))?.into_decoder();
                Self::checked(path, Box::new(decoder))
            }
            (_, Some(_)) => Err(Error::InvalidConfig {
                name: "stream",
                reason: "only AEDAT 4 files have streams to choose from".into(),
            }),
        }
    }

    /// Open the file `file` (already open: no second `open` by name) as `format`: `chip`
    /// overrides the sensor the header names (for EVT only its size counts), `size` its width
    /// and height (applied here, before any event is read: the events are checked against
    /// it), `stream` picks an AEDAT 4 stream (see [`Chunked::open_stream`]). The sensor is
    /// checked against [`crate::limits::MAX_SENSOR_SIDE`].
    pub fn open_file(
        file: OpenFile,
        format: Format,
        chip: Option<Chip>,
        size: SizeOverride,
        stream: Option<&aedat4::StreamChoice>,
    ) -> Result<EventReader> {
        if stream.is_some() && format != Format::Aedat4 {
            return Err(Error::InvalidConfig {
                name: "stream",
                reason: "only AEDAT 4 files have streams to choose from".into(),
            });
        }
        let shown = file.shown().to_string();
        let mut decoder: Box<dyn Decode> = match format {
            Format::Aedat2 => Box::new(aedat2::Reader::open_file(file, chip)?.into_decoder()),
            Format::Aedat3 => Box::new(aedat3::Reader::open_file(file, chip)?.into_decoder()),
            Format::Aedat4 => Box::new(aedat4::Reader::open_file(file, chip, stream)?.into_decoder()),
            Format::Evt => {
                let sensor = size.both()?.or(chip.map(|c| (c.width, c.height)));
                Box::new(evt::Reader::open_file(file, sensor)?.into_decoder())
            }
            Format::Dat => {
                let sensor = size.both()?.or(chip.map(|c| (c.width, c.height)));
                Box::new(dat::Reader::open_file(file, sensor)?.into_decoder())
            }
            Format::Es => {
                let sensor = size.both()?.or(chip.map(|c| (c.width, c.height)));
                Box::new(es::Reader::open_file(file, sensor)?.into_decoder())
            }
        };
        size.apply(decoder.chip_mut());
        Self::checked_shown(&shown, decoder)
    }

    fn checked(path: &Path, decoder: Box<dyn Decode>) -> Result<EventReader> {
        Self::checked_shown(&path.display().to_string(), decoder)
    }

    fn checked_shown(shown: &str, decoder: Box<dyn Decode>) -> Result<EventReader> {
        let c = decoder.chip();
        crate::limits::check_sensor(u64::from(c.width), u64::from(c.height), shown)?;
        Ok(Chunked::new(decoder))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Events;

    #[test]
    fn a_size_override_is_the_readers_sensor_and_checks_the_events() {
        let dir = std::env::temp_dir().join(format!("dmt22-reader-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.aedat");
        let chip = Chip::from_name("DAVIS240C").unwrap();
        let ev = Events::new(&[10, 150], &[5, 6], &[1, 2], &[true, false], 240, 180).unwrap();
        super::aedat2::write(&path, ev, &chip).unwrap();
        let open = |size| {
            let file = OpenFile::open(&path).unwrap();
            assert_eq!(file.sniff().unwrap(), Some(Format::Aedat2));
            EventReader::open_file(file, Format::Aedat2, None, size, None)
        };
        let none = SizeOverride::default();
        assert!(none.is_none());
        assert_eq!(open(none).unwrap().read_all().unwrap().len(), 2);
        // one side replaced, the other the file's
        let wider = SizeOverride { width: Some(400), height: None };
        let r = open(wider).unwrap();
        assert_eq!((r.chip().width, r.chip().height), (400, 180));
        assert_eq!(r.info().chip, chip.class);
        // the events are checked against the size given: x = 150 is outside 100 pixels
        let narrow = SizeOverride { width: Some(100), height: Some(100) };
        let err = open(narrow).unwrap().read_all().unwrap_err();
        assert!(matches!(err, Error::BadFile { .. }), "{err}");
        // past the limit of a sensor side
        let huge = SizeOverride { width: Some(60_000), height: None };
        assert!(matches!(open(huge).err().unwrap(), Error::Limit { .. }));
        // a stream is for AEDAT 4 only
        let file = OpenFile::open(&path).unwrap();
        let stream = aedat4::StreamChoice::Id(0);
        assert!(EventReader::open_file(file, Format::Aedat2, None, none, Some(&stream)).is_err());
        // EVT takes both sides or neither
        let raw = dir.join("f.raw");
        std::fs::write(&raw, b"% evt 2.0\n% geometry 640x480\n").unwrap();
        let evt = |size| EventReader::open_file(OpenFile::open(&raw).unwrap(), Format::Evt, None, size, None);
        let err = evt(SizeOverride { width: Some(304), height: None }).err().unwrap().to_string();
        assert!(err.contains("give both width and height (got width 304 without a height)"), "{err}");
        let r = evt(SizeOverride { width: Some(304), height: Some(240) }).unwrap();
        assert_eq!((r.chip().width, r.chip().height), (304, 240));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
