//! `dmt22._core`: the PyO3 face of dmt22-core. No algorithm lives in this crate: it borrows
//! numpy columns as slices, releases the GIL around the core's work, moves results into numpy
//! without copying, and maps core errors to Python exceptions.

use std::sync::Mutex;

use dmt22_core::filters::{self, FILTERS, FilterConfig, FilterStats, HotPixelRule};
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadwriteArray1};
use pyo3::exceptions::{
    PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyPermissionError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

mod denoise;
mod features;
mod io;
mod net;
mod synth;

/// This is a fn and not `impl From<Error> for PyErr`: both types are foreign here (orphan rule).
/// I/O errors become the matching OSError subclass; every other error is about a value the
/// caller passed and becomes one of the named exceptions of `dmt22.errors` (each a ValueError):
/// `BadFileError(path, offset)`, `BadEventsError(column, index)`, `LimitError(what, size,
/// limit)`, or their base `Dmt22Error`.
fn to_py_err(err: dmt22_core::Error) -> PyErr {
    use dmt22_core::Error as E;
    use std::io::ErrorKind;
    let msg = err.to_string();
    if let E::Io { kind, .. } = &err {
        return match kind {
            ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
            ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
            ErrorKind::IsADirectory => PyIsADirectoryError::new_err(msg),
            _ => PyOSError::new_err(msg),
        };
    }
    Python::attach(|py| {
        let named = |class: &str, args: Bound<'_, PyTuple>| -> PyResult<PyErr> {
            let class = py.import("dmt22.errors")?.getattr(class)?;
            Ok(PyErr::from_value(class.call1(args)?))
        };
        let none = py.None();
        match &err {
            E::BadFile { path, offset, .. } => named("BadFileError", (&msg, path, offset).into_pyobject(py)?),
            E::OutOfBounds { column, index, .. } => {
                named("BadEventsError", (&msg, column, index).into_pyobject(py)?)
            }
            E::Unsorted { index, .. } => named("BadEventsError", (&msg, "t", index).into_pyobject(py)?),
            E::UnsortedAcrossCalls { .. } => named("BadEventsError", (&msg, "t", 0).into_pyobject(py)?),
            E::LengthMismatch { .. } => named("BadEventsError", (&msg, &none, &none).into_pyobject(py)?),
            E::Limit { what, size, limit, .. } => {
                named("LimitError", (&msg, what, size, limit).into_pyobject(py)?)
            }
            E::OutOfMemory { what, size } => {
                named("LimitError", (&msg, what, size, &none).into_pyobject(py)?)
            }
            _ => named("Dmt22Error", (&msg,).into_pyobject(py)?),
        }
    })
    // the named class could not be made (dmt22.errors missing): still a ValueError
    .unwrap_or_else(|_: PyErr| PyValueError::new_err(msg.clone()))
}

/// Lock an object shared between Python threads. A poisoned lock (a previous call panicked,
/// which the core never should) is reported, not propagated as a panic.
pub(crate) fn lock<T>(m: &Mutex<T>) -> dmt22_core::Result<std::sync::MutexGuard<'_, T>> {
    m.lock().map_err(|_| dmt22_core::Error::InvalidConfig {
        name: "object",
        reason: "a previous call on it panicked; make a new one".into(),
    })
}

/// Four borrowed numpy columns. `as_slice` fails (TypeError) on non-contiguous arrays; the
/// Python wrapper makes them contiguous first, copying only when it must.
struct Columns<'py> {
    x: PyReadonlyArray1<'py, u16>,
    y: PyReadonlyArray1<'py, u16>,
    t: PyReadonlyArray1<'py, i64>,
    p: PyReadonlyArray1<'py, bool>,
}

impl Columns<'_> {
    fn with_events<R: Send>(
        &self,
        py: Python<'_>,
        width: u32,
        height: u32,
        work: impl FnOnce(dmt22_core::Events<'_>) -> dmt22_core::Result<R> + Send,
    ) -> PyResult<R> {
        let (x, y, t, p) = (self.x.as_slice()?, self.y.as_slice()?, self.t.as_slice()?, self.p.as_slice()?);
        // The borrows outlive the detach; only Send slices enter the closure.
        py.detach(|| work(dmt22_core::Events::new(x, y, t, p, width, height)?)).map_err(to_py_err)
    }
}

type KeptArrays<'py> = (
    Bound<'py, PyArray1<u16>>,
    Bound<'py, PyArray1<u16>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<bool>>,
);

/// Check event columns against a sensor; raises ValueError naming the column and first bad index.
#[pyfunction]
#[pyo3(signature = (x, y, t, p, *, width, height))]
fn validate_events<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, u16>,
    y: PyReadonlyArray1<'py, u16>,
    t: PyReadonlyArray1<'py, i64>,
    p: PyReadonlyArray1<'py, bool>,
    width: u32,
    height: u32,
) -> PyResult<()> {
    Columns { x, y, t, p }.with_events(py, width, height, |_| Ok(()))
}

/// Check a sensor size against the documented maximum (`MAX_SENSOR_SIDE`); `source` names
/// where it came from (a file, the model metadata). Raises LimitError past the maximum.
#[pyfunction]
#[pyo3(signature = (width, height, source = ""))]
fn check_sensor(width: u64, height: u64, source: &str) -> PyResult<(u16, u16)> {
    dmt22_core::limits::check_sensor(width, height, source).map_err(to_py_err)
}

/// Shrink a fresh, unshared 1-D array to its first `n` elements in place (numpy's `resize`:
/// a `realloc`, which gives the tail of a large buffer back without copying).
fn shrink(py: Python<'_>, array: &Bound<'_, PyAny>, n: usize) -> PyResult<()> {
    let kwargs = PyDict::new(py);
    kwargs.set_item("refcheck", false)?;
    array.call_method("resize", (n,), Some(&kwargs))?;
    Ok(())
}

/// The filter chain of dmt22-core with its streaming state. Thread-safe: calls are serialised.
#[pyclass(name = "FilterChain", frozen, module = "dmt22._core")]
struct PyFilterChain {
    inner: Mutex<filters::FilterChain>,
}

impl PyFilterChain {
    /// Run `work` on the chain with the GIL released; the core validates the columns.
    fn run<'py, R: Send>(
        &self,
        py: Python<'py>,
        columns: Columns<'py>,
        work: impl FnOnce(&mut filters::FilterChain, filters::Columns<'_>) -> dmt22_core::Result<R> + Send,
    ) -> PyResult<R> {
        let (x, y, t, p) =
            (columns.x.as_slice()?, columns.y.as_slice()?, columns.t.as_slice()?, columns.p.as_slice()?);
        // Lock only once detached: a thread waiting here must not hold the GIL that the holder
        // needs to finish (and the guard is dropped before the GIL is taken back).
        py.detach(|| {
            let mut chain = lock(&self.inner)?;
            work(&mut chain, filters::Columns::new(x, y, t, p))
        })
        .map_err(to_py_err)
    }

    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, filters::FilterChain>> {
        lock(&self.inner).map_err(to_py_err)
    }
}

#[pymethods]
impl PyFilterChain {
    #[new]
    #[pyo3(signature = (
        width = 240, height = 180, *, subsample = 4, dt_ba_us = 1500, dt_refr_us = 10,
        dt_pol_us = 5000, first_event = true, background_activity = true, hot_pixel = true,
        refractory = true, polarity = false, hot_pixel_rule = "same-pixel",
        packet_us = Some(30_000), stats = true
    ), text_signature = "(width=240, height=180, *, subsample=4, dt_ba_us=1500, dt_refr_us=10, dt_pol_us=5000, first_event=True, background_activity=True, hot_pixel=True, refractory=True, polarity=False, hot_pixel_rule='same-pixel', packet_us=30000, stats=True)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        width: u32,
        height: u32,
        subsample: u32,
        dt_ba_us: i64,
        dt_refr_us: i64,
        dt_pol_us: i64,
        first_event: bool,
        background_activity: bool,
        hot_pixel: bool,
        refractory: bool,
        polarity: bool,
        hot_pixel_rule: &str,
        packet_us: Option<i64>,
        stats: bool,
    ) -> PyResult<Self> {
        let config = FilterConfig {
            subsample,
            dt_ba_us,
            dt_refr_us,
            dt_pol_us,
            first_event,
            background_activity,
            hot_pixel,
            refractory,
            polarity,
            hot_pixel_rule: hot_pixel_rule.parse::<HotPixelRule>().map_err(to_py_err)?,
            packet_us,
        };
        let chain = filters::FilterChain::new(width, height, config).map_err(to_py_err)?;
        let chain = if stats { chain } else { chain.without_stats() };
        Ok(Self { inner: Mutex::new(chain) })
    }

    /// Filter one packet; returns the kept columns (x, y, t, p).
    #[pyo3(signature = (x, y, t, p, *, threads = 0))]
    fn process<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, u16>,
        y: PyReadonlyArray1<'py, u16>,
        t: PyReadonlyArray1<'py, i64>,
        p: PyReadonlyArray1<'py, bool>,
        threads: usize,
    ) -> PyResult<KeptArrays<'py>> {
        // The output is allocated by numpy, which asks the kernel for huge pages on large arrays
        // (a Vec gets 4 KiB pages, and faulting them in was a quarter of the call), written in
        // place and shrunk to the kept events (a remap, not a copy).
        let n = x.as_slice()?.len();
        let out = (
            PyArray1::<u16>::zeros(py, n, false),
            PyArray1::<u16>::zeros(py, n, false),
            PyArray1::<i64>::zeros(py, n, false),
            PyArray1::<bool>::zeros(py, n, false),
        );
        let kept = {
            let (mut ox, mut oy, mut ot, mut op) =
                (out.0.readwrite(), out.1.readwrite(), out.2.readwrite(), out.3.readwrite());
            let cols = filters::ColumnsOut {
                x: ox.as_slice_mut()?,
                y: oy.as_slice_mut()?,
                t: ot.as_slice_mut()?,
                p: op.as_slice_mut()?,
            };
            self.run(py, Columns { x, y, t, p }, |chain, ev| chain.process_into(ev, threads, cols))?
        };
        shrink(py, out.0.as_any(), kept)?;
        shrink(py, out.1.as_any(), kept)?;
        shrink(py, out.2.as_any(), kept)?;
        shrink(py, out.3.as_any(), kept)?;
        Ok(out)
    }

    /// Filter one packet into caller arrays (each at least as long); returns the number kept.
    #[pyo3(signature = (x, y, t, p, out_x, out_y, out_t, out_p, *, threads = 0))]
    #[allow(clippy::too_many_arguments)]
    fn process_into<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, u16>,
        y: PyReadonlyArray1<'py, u16>,
        t: PyReadonlyArray1<'py, i64>,
        p: PyReadonlyArray1<'py, bool>,
        mut out_x: PyReadwriteArray1<'py, u16>,
        mut out_y: PyReadwriteArray1<'py, u16>,
        mut out_t: PyReadwriteArray1<'py, i64>,
        mut out_p: PyReadwriteArray1<'py, bool>,
        threads: usize,
    ) -> PyResult<usize> {
        let out = filters::ColumnsOut {
            x: out_x.as_slice_mut()?,
            y: out_y.as_slice_mut()?,
            t: out_t.as_slice_mut()?,
            p: out_p.as_slice_mut()?,
        };
        self.run(py, Columns { x, y, t, p }, |chain, ev| chain.process_into(ev, threads, out))
    }

    /// Filter one packet; returns one bool per event (True = kept).
    #[pyo3(signature = (x, y, t, p, *, threads = 0))]
    fn process_mask<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, u16>,
        y: PyReadonlyArray1<'py, u16>,
        t: PyReadonlyArray1<'py, i64>,
        p: PyReadonlyArray1<'py, bool>,
        threads: usize,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        // Allocated by numpy (huge pages on large arrays), written in place.
        let mask = PyArray1::<bool>::zeros(py, x.as_slice()?.len(), false);
        {
            let mut m = mask.readwrite();
            let out = m.as_slice_mut()?;
            self.run(py, Columns { x, y, t, p }, |chain, ev| chain.process_mask_into(ev, threads, out))?;
        }
        Ok(mask)
    }

    /// Statistics so far as a dict of plain values and numpy arrays (see `dmt22.filters`).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let stats = self.lock()?.stats();
        stats_dict(py, &stats)
    }

    /// Forget all state and statistics.
    fn reset(&self) -> PyResult<()> {
        self.lock()?.reset();
        Ok(())
    }

    /// Sensor width (pixels).
    #[getter]
    fn width(&self) -> PyResult<u16> {
        Ok(self.lock()?.width())
    }

    /// Sensor height (pixels).
    #[getter]
    fn height(&self) -> PyResult<u16> {
        Ok(self.lock()?.height())
    }

    /// Number of cells of the state.
    #[getter]
    fn cells(&self) -> PyResult<usize> {
        Ok(self.lock()?.cells())
    }

    /// Hidden test knob: let calls split across threads from `n` events per piece.
    fn _set_min_events_per_thread(&self, n: usize) -> PyResult<()> {
        self.lock()?.set_min_events_per_thread(n);
        Ok(())
    }

    /// Threads a call on `n` events would use when `threads` are allowed (0 = all cores).
    #[pyo3(signature = (n, threads = 0))]
    fn threads_for(&self, n: usize, threads: usize) -> PyResult<usize> {
        Ok(self.lock()?.threads_for(n, threads))
    }

    /// The configuration as keyword arguments of the constructor.
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let chain = self.lock()?;
        let c = chain.config();
        let d = PyDict::new(py);
        d.set_item("subsample", c.subsample)?;
        d.set_item("dt_ba_us", c.dt_ba_us)?;
        d.set_item("dt_refr_us", c.dt_refr_us)?;
        d.set_item("dt_pol_us", c.dt_pol_us)?;
        for f in FILTERS {
            d.set_item(f.name(), c.is_enabled(f))?;
        }
        d.set_item("hot_pixel_rule", c.hot_pixel_rule.name())?;
        d.set_item("packet_us", c.packet_us)?;
        Ok(d)
    }
}

fn stats_dict<'py>(py: Python<'py>, stats: &FilterStats) -> PyResult<Bound<'py, PyDict>> {
    let total = PyDict::new(py);
    total.set_item("events_in", stats.total.events_in)?;
    total.set_item("events_kept", stats.total.events_kept)?;
    total.set_item("first_removed", stats.total.first_removed.to_vec())?;
    total.set_item("alone_removed", stats.total.alone_removed.to_vec())?;
    let n = stats.packets.len();
    let col = |f: &dyn Fn(&filters::PacketStats) -> u64| stats.packets.iter().map(f).collect::<Vec<u64>>();
    let flat = |f: &dyn Fn(&filters::PacketStats) -> [u64; 5]| {
        stats.packets.iter().flat_map(f).collect::<Vec<u64>>().into_pyarray(py).reshape([n, 5])
    };
    let packets = PyDict::new(py);
    packets.set_item(
        "start_us",
        stats.packets.iter().map(|q| q.start_us).collect::<Vec<i64>>().into_pyarray(py),
    )?;
    packets.set_item("events_in", col(&|q| q.counts.events_in).into_pyarray(py))?;
    packets.set_item("events_kept", col(&|q| q.counts.events_kept).into_pyarray(py))?;
    packets.set_item("first_removed", flat(&|q| q.counts.first_removed)?)?;
    packets.set_item("alone_removed", flat(&|q| q.counts.alone_removed)?)?;
    let d = PyDict::new(py);
    d.set_item("filters", FILTERS.iter().map(|f| f.name()).collect::<Vec<_>>())?;
    d.set_item("total", total)?;
    d.set_item("packets", packets)?;
    Ok(d)
}

#[pymodule]
mod _core {
    #[pymodule_export]
    use super::PyFilterChain;
    #[pymodule_export]
    use super::denoise::{PyBaseline, esr, esr_packets};
    #[pymodule_export]
    use super::features::{PyRoiAccumulator, PyTbrAccumulator};
    #[pymodule_export]
    use super::io::{PyAedat2Writer, PyAedat4Writer, PyEventReader, read_events, write_aedat2, write_aedat4};
    #[pymodule_export]
    use super::net::{PyDvStreamDecoder, PyJaerUdpDecoder, jaer_udp_encode};
    #[pymodule_export]
    use super::synth::{synth_noise, synth_render};
    #[pymodule_export]
    use super::{check_sensor, validate_events};

    #[pymodule_init]
    fn init(m: &pyo3::Bound<'_, pyo3::types::PyModule>) -> pyo3::PyResult<()> {
        use pyo3::types::PyModuleMethods;
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add("MIN_EVENTS_PER_THREAD", dmt22_core::filters::chain::MIN_EVENTS_PER_THREAD)?;
        m.add("MAX_SENSOR_SIDE", dmt22_core::limits::MAX_SENSOR_SIDE)?;
        m.add("DEFAULT_MAX_BYTES", dmt22_core::limits::DEFAULT_MAX_BYTES)?;
        Ok(())
    }
}
