//! `dmt22._core`: the PyO3 face of dmt22-core. No algorithm lives in this crate: it borrows
//! numpy columns as slices, releases the GIL around the core's work, moves results into numpy
//! without copying, and maps core errors to Python exceptions (all through `boundary`).
#![deny(unsafe_code)]

use std::sync::Mutex;

use dmt22_core::filters::{self, FILTERS, FilterConfig, FilterStats, HotPixelRule};
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadwriteArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use boundary::{PyEvents, call, call_locked, columns_out, empty, lock_py, to_py_err};

mod boundary;
mod constants;
mod denoise;
mod features;
mod io;
mod net;
mod pipeline;
mod synth;

/// Check events against their sensor; raises BadEventsError naming the column and first bad index.
#[pyfunction]
fn validate_events(py: Python<'_>, events: PyEvents<'_>) -> PyResult<()> {
    let ev = events.slices()?;
    call(py, || ev.events().map(drop))
}

/// Check a sensor size against the documented maximum (`MAX_SENSOR_SIDE`); `source` names
/// where it came from (a file, the model metadata). Raises LimitError past the maximum.
#[pyfunction]
#[pyo3(signature = (width, height, source = ""))]
fn check_sensor(width: u64, height: u64, source: &str) -> PyResult<(u16, u16)> {
    dmt22_core::limits::check_sensor(width, height, source).map_err(to_py_err)
}

/// The lean filter loop a chain made now runs (`apply`, `keep_mask`): "AVX-512", "AVX2" or
/// "portable", by the CPU and DMT22_KERNEL (`portable`, `avx2` or `avx512` forces one; a
/// forced loop the CPU lacks falls back to the next one down).
#[pyfunction]
fn filter_kernel() -> &'static str {
    filters::filter_kernel()
}

/// The lean filter loops this CPU runs, the slowest first: "portable", then "AVX2" and
/// "AVX-512" where the CPU has them.
#[pyfunction]
fn filter_kernels() -> Vec<&'static str> {
    filters::filter_kernels()
}

/// Why `filter_kernel()` is not the loop DMT22_KERNEL asks for (the CPU lacks it, or the value
/// names no loop); None when it is, or when nothing is asked.
#[pyfunction]
fn filter_kernel_note() -> Option<String> {
    filters::filter_kernel_note()
}

/// Shrink a fresh, unshared 1-D array to its first `n` elements in place (numpy's `resize`:
/// a `realloc`, which gives the tail of a large buffer back without copying).
fn shrink(py: Python<'_>, array: &Bound<'_, PyAny>, n: usize) -> PyResult<()> {
    let kwargs = PyDict::new(py);
    kwargs.set_item("refcheck", false)?;
    array.call_method("resize", (n,), Some(&kwargs))?;
    Ok(())
}

/// The chain's defaults, written once (the core's [`FilterConfig::DEFAULT`]).
const D: FilterConfig = FilterConfig::DEFAULT;

/// The filter chain of dmt22-core with its streaming state. Thread-safe: calls are serialised.
#[pyclass(name = "FilterChain", frozen, module = "dmt22._core")]
pub(crate) struct PyFilterChain {
    pub(crate) inner: Mutex<filters::FilterChain>,
}

#[pymethods]
impl PyFilterChain {
    #[new]
    #[pyo3(signature = (
        width = 240, height = 180, *, subsample = D.subsample, dt_ba_us = D.dt_ba_us,
        dt_refr_us = D.dt_refr_us, dt_pol_us = D.dt_pol_us, first_event = D.first_event,
        background_activity = D.background_activity, hot_pixel = D.hot_pixel,
        refractory = D.refractory, polarity = D.polarity, hot_pixel_rule = D.hot_pixel_rule.name(),
        step_us = D.step_us, stats = true
    ), text_signature = "(width=240, height=180, *, subsample=4, dt_ba_us=1500, dt_refr_us=10, dt_pol_us=5000, first_event=True, background_activity=True, hot_pixel=True, refractory=True, polarity=False, hot_pixel_rule='same-pixel', step_us=30000, stats=True)")]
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
        step_us: Option<i64>,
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
            step_us,
        };
        let chain = filters::FilterChain::new(width, height, config).map_err(to_py_err)?;
        let chain = if stats { chain } else { chain.without_stats() };
        Ok(Self { inner: Mutex::new(chain) })
    }

    /// Filter one packet of events; returns the kept events (the layout of `events_out`).
    #[pyo3(signature = (events, *, threads = 0))]
    fn push<'py>(
        &self,
        py: Python<'py>,
        events: PyEvents<'py>,
        threads: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        // The output is allocated by numpy (`numpy.empty`: no zeroing pass), which asks the
        // kernel for huge pages on large arrays (a Vec gets 4 KiB pages, and faulting them in
        // was a quarter of the call), written in place and shrunk to the kept events (a
        // remap, not a copy). Slots past the kept events are never read.
        let ev = events.slices()?;
        let n = ev.len();
        let what = "filtered events";
        let (ox, oy, ot, op) = (
            empty::<u16>(py, n, what)?,
            empty::<u16>(py, n, what)?,
            empty::<i64>(py, n, what)?,
            empty::<bool>(py, n, what)?,
        );
        let kept = {
            let (mut wx, mut wy, mut wt, mut wp) =
                (ox.readwrite(), oy.readwrite(), ot.readwrite(), op.readwrite());
            let out = filters::ColumnsOut {
                x: wx.as_slice_mut()?,
                y: wy.as_slice_mut()?,
                t: wt.as_slice_mut()?,
                p: wp.as_slice_mut()?,
            };
            call_locked(py, &self.inner, |chain| chain.push_into(ev.columns(), threads, out))?
        };
        let cols = [ox.into_any(), oy.into_any(), ot.into_any(), op.into_any()];
        for c in &cols {
            shrink(py, c, kept)?;
        }
        let chain = lock_py(&self.inner)?;
        columns_out(py, cols, (chain.width(), chain.height()))
    }

    /// Filter one packet into caller arrays (each at least as long); returns the number kept.
    #[pyo3(signature = (events, out_x, out_y, out_t, out_p, *, threads = 0))]
    #[allow(clippy::too_many_arguments)]
    fn push_into<'py>(
        &self,
        py: Python<'py>,
        events: PyEvents<'py>,
        mut out_x: PyReadwriteArray1<'py, u16>,
        mut out_y: PyReadwriteArray1<'py, u16>,
        mut out_t: PyReadwriteArray1<'py, i64>,
        mut out_p: PyReadwriteArray1<'py, bool>,
        threads: usize,
    ) -> PyResult<usize> {
        let ev = events.slices()?;
        let out = filters::ColumnsOut {
            x: out_x.as_slice_mut()?,
            y: out_y.as_slice_mut()?,
            t: out_t.as_slice_mut()?,
            p: out_p.as_slice_mut()?,
        };
        call_locked(py, &self.inner, |chain| chain.push_into(ev.columns(), threads, out))
    }

    /// Filter one packet; returns one bool per event (True = kept).
    #[pyo3(signature = (events, *, threads = 0))]
    fn push_mask<'py>(
        &self,
        py: Python<'py>,
        events: PyEvents<'py>,
        threads: usize,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        // Allocated by numpy (huge pages on large arrays, no zeroing pass); the chain writes
        // every flag.
        let ev = events.slices()?;
        let mask = empty::<bool>(py, ev.len(), "keep mask")?;
        {
            let mut m = mask.readwrite();
            let out = m.as_slice_mut()?;
            call_locked(py, &self.inner, |chain| chain.push_mask_into(ev.columns(), threads, out))?;
        }
        Ok(mask)
    }

    /// Statistics so far as a dict of plain values and numpy arrays (see `dmt22.filters`).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let stats = lock_py(&self.inner)?.stats();
        stats_dict(py, &stats)
    }

    /// Forget all state and statistics.
    fn reset(&self) -> PyResult<()> {
        lock_py(&self.inner)?.reset();
        Ok(())
    }

    /// Sensor width (pixels).
    #[getter]
    fn width(&self) -> PyResult<u16> {
        Ok(lock_py(&self.inner)?.width())
    }

    /// Sensor height (pixels).
    #[getter]
    fn height(&self) -> PyResult<u16> {
        Ok(lock_py(&self.inner)?.height())
    }

    /// Number of cells of the state.
    #[getter]
    fn cells(&self) -> PyResult<usize> {
        Ok(lock_py(&self.inner)?.cells())
    }

    /// Hidden test knob: let calls split across threads from `n` events per piece.
    fn _set_min_events_per_thread(&self, n: usize) -> PyResult<()> {
        lock_py(&self.inner)?.set_min_events_per_thread(n);
        Ok(())
    }

    /// Threads a call on `n` events would use when `threads` are allowed (0 = all cores).
    #[pyo3(signature = (n, threads = 0))]
    fn threads_for(&self, n: usize, threads: usize) -> PyResult<usize> {
        Ok(lock_py(&self.inner)?.threads_for(n, threads))
    }

    /// The configuration as keyword arguments of the constructor.
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        constants::filter_config(py, lock_py(&self.inner)?.config())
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
    use super::features::{PyRoiAccumulator, PyTbrAccumulator, grey_histogram, normalise_frames};
    #[pymodule_export]
    use super::io::{
        PyEventReader, PyEventWriter, PyOpenFile, check_pause, chunk_ends, decode_libcaer,
        decode_libcaer_cmp, write_aedat2, write_aedat4,
    };
    #[pymodule_export]
    use super::net::{PyDvStreamDecoder, PyJaerUdpDecoder, jaer_udp_encode};
    #[pymodule_export]
    use super::pipeline::PyPipelineStream;
    #[pymodule_export]
    use super::synth::{synth_noise, synth_render};
    #[pymodule_export]
    use super::{check_sensor, filter_kernel, filter_kernel_note, filter_kernels, validate_events};

    #[pymodule_init]
    fn init(m: &pyo3::Bound<'_, pyo3::types::PyModule>) -> pyo3::PyResult<()> {
        use pyo3::types::PyModuleMethods;
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add("MIN_EVENTS_PER_THREAD", dmt22_core::threads::MIN_EVENTS_PER_THREAD)?;
        m.add("MAX_SENSOR_SIDE", dmt22_core::limits::MAX_SENSOR_SIDE)?;
        m.add("DEFAULT_MAX_BYTES", dmt22_core::limits::DEFAULT_MAX_BYTES)?;
        super::constants::add(m)
    }
}
