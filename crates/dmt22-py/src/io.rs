//! Bindings of `dmt22_core::io`: a file opened once (`OpenFile`: the binary formats sniffed,
//! readers of it without a second open), AEDAT 2.0 / 3.1 / 4 and EVT reading (whole and
//! streamed), AEDAT 2.0 and AEDAT 4 writing.

use std::path::PathBuf;
use std::sync::Mutex;

use dmt22_core::io::aedat2;
use dmt22_core::io::aedat4::{self, StreamChoice};
use dmt22_core::io::chip::{CHIPS, Chip};
use dmt22_core::io::chunks::{self, ChunkPlan, FIRST_ROOM};
use dmt22_core::io::{EventReader, Format, OpenFile, SizeOverride};
use dmt22_core::limits;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::boundary::{
    NewColumns, PyEvents, call, call_locked, counts_dict, events_out, lock, lock_py, to_py_err,
};

pub(crate) fn chip_of(name: Option<&str>) -> PyResult<Option<Chip>> {
    name.map(|n| {
        Chip::from_name(n).ok_or_else(|| {
            let known: Vec<&str> = CHIPS.iter().map(|c| c.name).collect();
            let reason = format!("unknown chip \"{n}\"; known: {}", known.join(", "));
            to_py_err(dmt22_core::Error::InvalidConfig { name: "chip", reason })
        })
    })
    .transpose()
}

fn describe<'py>(py: Python<'py>, r: &EventReader) -> PyResult<Bound<'py, PyDict>> {
    let i = r.info();
    let c = i.counts;
    let d = counts_dict(py, &c.named())?;
    d.set_item("chip", i.chip)?;
    d.set_item("width", i.width)?;
    d.set_item("height", i.height)?;
    d.set_item("header", i.header)?;
    d.set_item("data_offset", i.data_offset)?;
    Ok(d)
}

/// An AEDAT 4 stream, by id (int) or by `originalOutputName` (str).
#[derive(FromPyObject)]
pub enum StreamArg {
    Id(i32),
    Name(String),
}

fn stream_of(stream: Option<StreamArg>) -> Option<StreamChoice> {
    stream.map(|s| match s {
        StreamArg::Id(id) => StreamChoice::Id(id),
        StreamArg::Name(name) => StreamChoice::Name(name),
    })
}

fn format_of(name: &str) -> PyResult<Format> {
    Format::from_name(name).ok_or_else(|| {
        let reason = format!("unknown binary format \"{name}\"; known: aedat2, aedat3, aedat4, evt, dat, es");
        to_py_err(dmt22_core::Error::InvalidConfig { name: "format", reason })
    })
}

fn closed() -> dmt22_core::Error {
    dmt22_core::Error::InvalidConfig { name: "file", reason: "already closed or detached".into() }
}

/// A regular file opened once (FIFOs, sockets and devices refused before the open): its
/// content sniffed for the binary formats, read at offsets, and read by `EventReader`s made
/// from it through a duplicate descriptor, never opened by name again.
#[pyclass(name = "OpenFile", frozen, module = "dmt22._core")]
pub struct PyOpenFile {
    inner: Mutex<Option<OpenFile>>,
}

impl PyOpenFile {
    /// A reader's own handle on the file (a `dup`), and the name errors show.
    fn duplicate(&self) -> PyResult<OpenFile> {
        lock_py(&self.inner)?.as_ref().ok_or_else(closed).and_then(OpenFile::try_clone).map_err(to_py_err)
    }
}

#[pymethods]
impl PyOpenFile {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let file = call(py, || OpenFile::open(&path))?;
        Ok(Self { inner: Mutex::new(Some(file)) })
    }

    /// The file's length in bytes when it was opened.
    #[getter]
    fn size(&self) -> PyResult<u64> {
        Ok(lock_py(&self.inner)?.as_ref().ok_or_else(closed).map_err(to_py_err)?.len())
    }

    /// Up to `n` bytes (at most 1 MiB) from byte `offset`, fewer at the end of the file.
    fn read_at<'py>(&self, py: Python<'py>, offset: u64, n: usize) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = call_locked(py, &self.inner, |f| f.as_ref().ok_or_else(closed)?.read_at(offset, n))?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// The binary format of the content (`"aedat2"`, `"aedat3"`, `"aedat4"`, `"evt"`), None
    /// for another; BadFileError for an AEDAT version or Prophesee format dmt22 does not read.
    fn sniff(&self, py: Python<'_>) -> PyResult<Option<&'static str>> {
        let format = call_locked(py, &self.inner, |f| f.as_ref().ok_or_else(closed)?.sniff())?;
        Ok(format.map(Format::name))
    }

    /// Hand the file descriptor over to the caller (who closes it): for a format the core
    /// does not read. The object is closed after.
    fn detach(&self) -> PyResult<i32> {
        use std::os::fd::IntoRawFd;
        let file = lock_py(&self.inner)?.take().ok_or_else(closed).map_err(to_py_err)?;
        Ok(file.into_file().into_raw_fd())
    }

    /// Close the file (readers made from it keep their own descriptor).
    fn close(&self) -> PyResult<()> {
        lock_py(&self.inner)?.take();
        Ok(())
    }
}

/// What a reader reads: a path (opened here), or an `OpenFile` (read through a duplicate of
/// its descriptor).
#[derive(FromPyObject)]
pub enum FileArg<'py> {
    Open(PyRef<'py, PyOpenFile>),
    Path(PathBuf),
}

/// What a reader is opened with: the format, the chip override, the size override, the AEDAT 4
/// stream.
struct OpenArgs {
    format: Format,
    chip: Option<Chip>,
    size: SizeOverride,
    stream: Option<StreamChoice>,
}

fn open_args(
    format: &str,
    chip: Option<&str>,
    width: Option<u16>,
    height: Option<u16>,
    stream: Option<StreamArg>,
) -> PyResult<OpenArgs> {
    let format = format_of(format)?;
    Ok(OpenArgs {
        format,
        chip: chip_of(chip)?,
        size: SizeOverride { width, height },
        stream: stream_of(stream),
    })
}

/// Open `file` for reading with `args`, the GIL released; the name errors show.
fn open_reader(py: Python<'_>, file: FileArg<'_>, args: OpenArgs) -> PyResult<(EventReader, String)> {
    let (path, dup) = match file {
        FileArg::Open(f) => (None, Some(f.duplicate()?)),
        FileArg::Path(p) => (Some(p), None),
    };
    call(py, move || {
        let file = match (dup, path) {
            (Some(f), _) => f,
            (None, Some(p)) => OpenFile::open(&p)?,
            (None, None) => unreachable!("one of the two is set"),
        };
        let shown = file.shown().to_string();
        let r = EventReader::open_file(file, args.format, args.chip, args.size, args.stream.as_ref())?;
        Ok((r, shown))
    })
}

/// Every event left in `reader`, decoded straight into numpy columns (`what` names them in an
/// out-of-memory error): room for as many as the format's bound on the bytes on disk allows,
/// doubled when a format without a bound fills it, then shrunk to the events read.
fn read_rest<'py>(py: Python<'py>, reader: &mut EventReader, what: String) -> PyResult<Bound<'py, PyDict>> {
    let room = |events: u64| usize::try_from(events).unwrap_or(usize::MAX);
    let cols = NewColumns::new(py, room(reader.events_room()), what)?;
    let mut n = 0;
    loop {
        let filled = cols.fill(py, n, |out| reader.read_into(out))?;
        n += filled.events;
        if filled.done {
            break;
        }
        cols.resize(py, cols.len().saturating_mul(2).max(n + room(FIRST_ROOM)))?;
    }
    let c = reader.chip();
    cols.into_events(py, n, (c.width, c.height))
}

/// A streaming reader of AEDAT 2.0, 3.1, 4 or EVT, cut into chunks by one [`ChunkPlan`].
#[pyclass(name = "EventReader", frozen, module = "dmt22._core")]
pub struct PyEventReader {
    inner: Mutex<(EventReader, ChunkPlan)>,
    /// The name errors show.
    shown: String,
}

#[pymethods]
impl PyEventReader {
    #[new]
    #[pyo3(signature = (file, *, format, chip = None, width = None, height = None, stream = None, step_us = None, max_events = 1_048_576))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        file: FileArg<'_>,
        format: &str,
        chip: Option<&str>,
        width: Option<u16>,
        height: Option<u16>,
        stream: Option<StreamArg>,
        step_us: Option<i64>,
        max_events: usize,
    ) -> PyResult<Self> {
        let args = open_args(format, chip, width, height, stream)?;
        let plan = ChunkPlan::new(step_us, max_events).map_err(to_py_err)?;
        let (r, shown) = open_reader(py, file, args)?;
        Ok(Self { inner: Mutex::new((r, plan)), shown })
    }

    /// Cut the chunks still to come by `step_us` and `max_events` from here on (a new plan:
    /// its first step starts at the next event).
    #[pyo3(signature = (*, step_us = None, max_events = 1_048_576))]
    fn set_plan(&self, step_us: Option<i64>, max_events: usize) -> PyResult<()> {
        let plan = ChunkPlan::new(step_us, max_events).map_err(to_py_err)?;
        lock_py(&self.inner)?.1 = plan;
        Ok(())
    }

    /// Every event left (the layout of `events_out`), decoded straight into numpy columns.
    fn read_all<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut guard = lock_py(&self.inner)?;
        read_rest(py, &mut guard.0, format!("{}: events", self.shown))
    }

    /// The next chunk (the layout of `events_out`) as `step_us` and `max_events` cut the
    /// stream; None at the end.
    fn next_chunk<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let (chunk, sensor) = call_locked(py, &self.inner, |(r, plan)| {
            Ok((r.next_planned(plan)?, (r.chip().width, r.chip().height)))
        })?;
        chunk.map(|c| events_out(py, c, sensor, None)).transpose()
    }

    /// Chip, header and counts so far.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        describe(py, &lock_py(&self.inner)?.0)
    }
}

/// The end index of each chunk of the timestamps `t` as `step_us` and `max_events` cut them
/// (the rule of `EventReader`), for events in memory.
#[pyfunction]
#[pyo3(signature = (t, *, step_us, max_events))]
pub fn chunk_ends<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, i64>,
    step_us: Option<i64>,
    max_events: usize,
) -> PyResult<Bound<'py, PyArray1<u64>>> {
    let t = t.as_slice()?;
    let ends = call(py, || ChunkPlan::new(step_us, max_events)?.cuts(t, limits::DEFAULT_MAX_BYTES))?;
    Ok(ends.into_iter().map(|e| e as u64).collect::<Vec<u64>>().into_pyarray(py))
}

/// Check the pause before the event at `next_t` (us) when the current time chunk ends at
/// `end_us` (chunks of `step_us`): more empty chunks than the limit is a LimitError. The
/// Python readers that cut chunks by time (HDF5, ROS bags) call it before an empty chunk.
#[pyfunction]
pub fn check_pause(end_us: i64, next_t: i64, step_us: i64) -> PyResult<()> {
    chunks::check_pause(end_us, next_t, step_us).map_err(to_py_err)
}

/// Write events as AEDAT 2.0 for `chip`, atomically.
#[pyfunction]
#[pyo3(signature = (path, events, *, chip = "DAVIS240C"))]
pub fn write_aedat2(py: Python<'_>, path: PathBuf, events: PyEvents<'_>, chip: &str) -> PyResult<()> {
    let chip = chip_of(Some(chip))?.expect("a chip was given");
    let ev = events.slices()?;
    call(py, || aedat2::write(&path, ev.events()?, &chip))
}

/// Decode the libcaer events of consecutive ROS EventPacket messages: `data` their bytes one
/// after the other, `lengths` the bytes of each, `time_bases` their `time_base` (ns), for a
/// `width` x `height` sensor; `what` names the topic in errors. Returns the columns x, y, t
/// (us), p, width, height.
#[pyfunction]
#[pyo3(signature = (data, lengths, time_bases, *, width, height, what))]
pub fn decode_libcaer<'py>(
    py: Python<'py>,
    data: &[u8],
    lengths: Vec<usize>,
    time_bases: Vec<u64>,
    width: u16,
    height: u16,
    what: String,
) -> PyResult<Bound<'py, PyDict>> {
    let total = lengths.iter().try_fold(0usize, |a, &n| a.checked_add(n));
    if lengths.len() != time_bases.len() || total != Some(data.len()) {
        let reason = format!(
            "{} packet lengths summing to {} bytes and {} time bases for {} bytes",
            lengths.len(),
            total.map_or("more than 2^64".into(), |t| t.to_string()),
            time_bases.len(),
            data.len()
        );
        return Err(to_py_err(dmt22_core::Error::InvalidConfig { name: "packets", reason }));
    }
    let ev = call(py, || {
        dmt22_core::limits::check_sensor(u64::from(width), u64::from(height), &what)?;
        let mut out = dmt22_core::events::OwnedEvents::default();
        let mut at = 0;
        for (k, (n, base)) in lengths.iter().zip(&time_bases).enumerate() {
            let name = if lengths.len() == 1 { what.clone() } else { format!("{what}, packet {k}") };
            dmt22_core::io::libcaer::decode_packet(&data[at..at + n], *base, width, height, &name, &mut out)?;
            at += n;
        }
        Ok(out)
    })?;
    events_out(py, ev, (width, height), None)
}

/// Decode the libcaer_cmp words of one ROS EventPacket message (`data`, its `time_base` in
/// ns) for a `width` x `height` sensor, carrying `state` (x, base y, vector polarity) from the
/// message before; `what` names the packet in errors. Returns the columns x, y, t (us), p,
/// width, height and the state after the packet.
#[pyfunction]
#[pyo3(signature = (data, time_base, *, width, height, state, what))]
pub fn decode_libcaer_cmp<'py>(
    py: Python<'py>,
    data: &[u8],
    time_base: u64,
    width: u16,
    height: u16,
    state: (u16, u16, bool),
    what: String,
) -> PyResult<(Bound<'py, PyDict>, (u16, u16, bool))> {
    let mut s = dmt22_core::io::libcaer_cmp::State { x: state.0, base_y: state.1, on: state.2 };
    let ev = call(py, || {
        dmt22_core::limits::check_sensor(u64::from(width), u64::from(height), &what)?;
        let mut out = dmt22_core::events::OwnedEvents::default();
        dmt22_core::io::libcaer_cmp::decode_packet(data, time_base, width, height, &mut s, &what, &mut out)?;
        Ok(out)
    })?;
    Ok((events_out(py, ev, (width, height), None)?, (s.x, s.base_y, s.on)))
}

/// Write events as AEDAT 4 (LZ4) for a sensor named `source`, atomically.
#[pyfunction]
#[pyo3(signature = (path, events, *, source))]
pub fn write_aedat4(py: Python<'_>, path: PathBuf, events: PyEvents<'_>, source: &str) -> PyResult<()> {
    let ev = events.slices()?;
    call(py, || aedat4::write(&path, ev.events()?, source))
}

/// What both streaming writers of the core do.
trait CoreWriter: Send {
    fn append(&mut self, events: dmt22_core::Events<'_>) -> dmt22_core::Result<()>;
    fn finish(self: Box<Self>) -> dmt22_core::Result<()>;
}

impl CoreWriter for aedat2::Writer {
    fn append(&mut self, events: dmt22_core::Events<'_>) -> dmt22_core::Result<()> {
        aedat2::Writer::append(self, events)
    }
    fn finish(self: Box<Self>) -> dmt22_core::Result<()> {
        aedat2::Writer::finish(*self)
    }
}

impl CoreWriter for aedat4::Writer {
    fn append(&mut self, events: dmt22_core::Events<'_>) -> dmt22_core::Result<()> {
        aedat4::Writer::append(self, events)
    }
    fn finish(self: Box<Self>) -> dmt22_core::Result<()> {
        aedat4::Writer::finish(*self)
    }
}

fn finished() -> dmt22_core::Error {
    dmt22_core::Error::InvalidConfig { name: "writer", reason: "already finished or aborted".into() }
}

/// A streaming writer of AEDAT 2.0 (for `chip`) or AEDAT 4 (LZ4, a `width` x `height` sensor
/// named `source`): a temporary file, renamed into place by `finish`.
#[pyclass(name = "EventWriter", frozen, module = "dmt22._core")]
pub struct PyEventWriter {
    inner: Mutex<Option<Box<dyn CoreWriter>>>,
}

#[pymethods]
impl PyEventWriter {
    #[new]
    #[pyo3(signature = (path, *, format, chip = "DAVIS240C", width = 240, height = 180, source = ""))]
    fn new(
        py: Python<'_>,
        path: PathBuf,
        format: &str,
        chip: &str,
        width: u16,
        height: u16,
        source: &str,
    ) -> PyResult<Self> {
        let w: Box<dyn CoreWriter> = match format {
            "aedat2" => {
                let chip = chip_of(Some(chip))?.expect("a chip was given");
                Box::new(call(py, || aedat2::Writer::create(&path, chip))?)
            }
            "aedat4" => Box::new(call(py, || aedat4::Writer::create(&path, width, height, source))?),
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown streaming format {other:?}; known: aedat2, aedat4"
                )));
            }
        };
        Ok(Self { inner: Mutex::new(Some(w)) })
    }

    /// Append events after those already written.
    fn append(&self, py: Python<'_>, events: PyEvents<'_>) -> PyResult<()> {
        let ev = events.slices()?;
        call_locked(py, &self.inner, |w| w.as_mut().ok_or_else(finished)?.append(ev.events()?))
    }

    /// Write what is buffered (and AEDAT 4's data table), sync and rename the file into place.
    fn finish(&self, py: Python<'_>) -> PyResult<()> {
        call(py, || lock(&self.inner)?.take().ok_or_else(finished)?.finish())
    }

    /// Drop the temporary file without renaming it.
    fn abort(&self) -> PyResult<()> {
        lock_py(&self.inner)?.take();
        Ok(())
    }
}
