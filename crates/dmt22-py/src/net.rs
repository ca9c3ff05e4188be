//! Bindings of the live inputs: `dmt22_core::io::jaer_udp` (jAER's UDP datagrams to event
//! columns, and back) and `dmt22_core::io::dv_net` (a DV network event stream's bytes).

use std::sync::Mutex;

use dmt22_core::OwnedEvents;
use dmt22_core::io::aedat4::Compression;
use dmt22_core::io::chip::Chip;
use dmt22_core::io::dv_net::{DEFAULT_FEED_EVENTS, DvStreamDecoder};
use dmt22_core::io::jaer_udp::{self, UdpDecoder};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::boundary::{PyEvents, call, call_locked, counts_dict, events_out, lock_py};
use crate::io::chip_of;

/// Decodes jAER UDP datagrams (sequence number, then address / timestamp pairs).
#[pyclass(name = "JaerUdpDecoder", frozen, module = "dmt22._core")]
pub struct PyJaerUdpDecoder {
    inner: Mutex<UdpDecoder>,
    width: u16,
    height: u16,
}

#[pymethods]
impl PyJaerUdpDecoder {
    #[new]
    #[pyo3(signature = (chip = "DAVIS240C", *, sequence_numbers = true, little_endian = false))]
    fn new(chip: &str, sequence_numbers: bool, little_endian: bool) -> PyResult<Self> {
        let chip = chip_of(Some(chip))?.unwrap_or_else(Chip::davis240c);
        let (width, height) = (chip.width, chip.height);
        Ok(Self { inner: Mutex::new(UdpDecoder::new(chip, sequence_numbers, little_endian)), width, height })
    }

    #[getter]
    fn width(&self) -> u16 {
        self.width
    }

    #[getter]
    fn height(&self) -> u16 {
        self.height
    }

    /// Decode datagrams in order into one packet of events (the layout of `events_out`).
    fn decode<'py>(&self, py: Python<'py>, datagrams: Vec<Vec<u8>>) -> PyResult<Bound<'py, PyDict>> {
        let out = call_locked(py, &self.inner, |d| {
            let n = datagrams.iter().map(|g| g.len() / 8).sum();
            let mut out = OwnedEvents::with_capacity(n);
            for g in &datagrams {
                d.decode(g, &mut out);
            }
            Ok(out)
        })?;
        events_out(py, out, (self.width, self.height), None)
    }

    /// Counts so far: datagrams, events, skipped, lost, reordered, resync, unsynced, malformed, out_of_range,
    /// wraps, resets, jumps, unconfirmed, and held (datagrams waiting for the stream to confirm
    /// their jump): every datagram received is in one of datagrams, reordered, unsynced,
    /// malformed, unconfirmed or held.
    fn counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (c, held) = {
            let guard = lock_py(&self.inner)?;
            (guard.counts(), guard.held())
        };
        let d = counts_dict(py, &c.named())?;
        d.set_item("held", held)?;
        Ok(d)
    }
}

/// Encode events as jAER datagrams of at most `max_events` events each, for `chip`; `last_t`:
/// the last time already sent (us), for a stream sent in parts. Times jAER's 32-bit
/// timestamps would give back as others (negative, a pause of 2^31 us or more across a wrap)
/// raise BadEventsError before any datagram is made.
#[pyfunction]
#[pyo3(signature = (events, *, chip = "DAVIS240C", max_events = 7874, first_seq = 1, last_t = None))]
pub fn jaer_udp_encode<'py>(
    py: Python<'py>,
    events: PyEvents<'py>,
    chip: &str,
    max_events: usize,
    first_seq: u32,
    last_t: Option<i64>,
) -> PyResult<Vec<Bound<'py, PyBytes>>> {
    let chip = chip_of(Some(chip))?.unwrap_or_else(Chip::davis240c);
    let ev = events.slices()?;
    // the events are checked against the chip's sensor, the one the addresses encode
    let grams = call(py, || {
        let ev = ev.on_sensor(chip.width, chip.height).events()?;
        jaer_udp::encode(&chip, ev.x(), ev.y(), ev.t(), ev.p(), max_events, first_seq, last_t)
    })?;
    Ok(grams.iter().map(|g| PyBytes::new(py, g)).collect())
}

/// Decodes a DV network event stream (AEDAT 4 over TCP) from its bytes, in any pieces.
#[pyclass(name = "DvStreamDecoder", frozen, module = "dmt22._core")]
pub struct PyDvStreamDecoder {
    inner: Mutex<DvStreamDecoder>,
}

#[pymethods]
impl PyDvStreamDecoder {
    /// `max_events`: most events one `feed` returns; event packets past it are dropped
    /// without being decoded (counted as `dropped`).
    #[new]
    #[pyo3(signature = (name, *, max_events = DEFAULT_FEED_EVENTS))]
    fn new(name: &str, max_events: usize) -> Self {
        Self { inner: Mutex::new(DvStreamDecoder::new(name).with_max_events(max_events)) }
    }

    /// Add received bytes; return the events of the packets they completed (the layout of
    /// `events_out`; before the header arrives, on a 0 x 0 sensor). Bad bytes after some
    /// events: those events are returned, and every later call raises the error.
    fn feed<'py>(&self, py: Python<'py>, data: &[u8]) -> PyResult<Bound<'py, PyDict>> {
        let (out, sensor) = call_locked(py, &self.inner, |d| {
            let mut out = OwnedEvents::with_capacity(0);
            d.feed(data, &mut out)?;
            Ok((out, d.header().map_or((0, 0), |h| (h.chip.width, h.chip.height))))
        })?;
        events_out(py, out, sensor, None)
    }

    /// The stream's header once received: width, height, compression, source, stream id.
    fn header<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let guard = lock_py(&self.inner)?;
        let Some(h) = guard.header() else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("width", h.chip.width)?;
        d.set_item("height", h.chip.height)?;
        let compression = match h.compression {
            Compression::None => "none",
            Compression::Lz4 => "lz4",
            Compression::Zstd => "zstd",
        };
        d.set_item("compression", compression)?;
        d.set_item("source", h.events.source.clone())?;
        d.set_item("stream_id", h.events.id)?;
        Ok(Some(d))
    }

    /// Counts so far: bytes, packets, events, skipped (packets of other streams or types),
    /// dropped (event packets past one feed's `max_events`), pending (bytes not yet a whole
    /// packet).
    fn counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = lock_py(&self.inner)?.counts();
        counts_dict(py, &c.named())
    }
}
