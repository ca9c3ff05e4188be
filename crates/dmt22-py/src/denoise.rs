//! Bindings of the baseline denoisers (`dmt22_core::filters::baselines`) and of the label-free
//! ESR/MESR scores (`dmt22_core::metrics`). Conversion and error mapping only.

use std::sync::Mutex;

use dmt22_core::filters::baselines::{self, BaselineConfig, DwfConfig, StcfConfig};
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::boundary::{PyEvents, call, call_locked, events_out, lock_py, to_py_err};

/// A baseline denoiser (STCF, BAF or DWF) with its streaming state. Calls are serialised.
#[pyclass(name = "Baseline", frozen, module = "dmt22._core")]
pub struct PyBaseline {
    pub(crate) inner: Mutex<baselines::Baseline>,
}

#[pymethods]
impl PyBaseline {
    /// `method` is "stcf" (uses k, dt_us) or "dwf" (uses window_len, dis_thr_px, k,
    /// double_window); BAF is "stcf" with k = 1. All parameters are checked in the core.
    #[new]
    #[pyo3(signature = (width, height, *, method, k, dt_us, window_len, dis_thr_px, double_window))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        width: u32,
        height: u32,
        method: &str,
        k: u32,
        dt_us: i64,
        window_len: usize,
        dis_thr_px: u32,
        double_window: bool,
    ) -> PyResult<Self> {
        let config = match method {
            "stcf" => BaselineConfig::Stcf(StcfConfig { k, dt_us }),
            "dwf" => BaselineConfig::Dwf(DwfConfig { window_len, dis_thr_px, k, double_window }),
            other => {
                return Err(PyValueError::new_err(format!(
                    "invalid method: {other:?} is not a baseline (stcf, dwf)"
                )));
            }
        };
        let b = baselines::Baseline::new(width, height, config).map_err(to_py_err)?;
        Ok(Self { inner: Mutex::new(b) })
    }

    /// Filter one packet of events; returns the kept events (the layout of `events_out`).
    fn push<'py>(&self, py: Python<'py>, events: PyEvents<'py>) -> PyResult<Bound<'py, PyDict>> {
        let ev = events.slices()?;
        let (kept, sensor) =
            call_locked(py, &self.inner, |b| Ok((b.push(ev.columns())?, (b.width(), b.height()))))?;
        events_out(py, kept, sensor, None)
    }

    /// Filter one packet; returns one bool per event (True = kept).
    fn push_mask<'py>(&self, py: Python<'py>, events: PyEvents<'py>) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let ev = events.slices()?;
        Ok(call_locked(py, &self.inner, |b| b.push_mask(ev.columns()))?.into_pyarray(py))
    }

    /// Forget the state.
    fn reset(&self) -> PyResult<()> {
        lock_py(&self.inner)?.reset();
        Ok(())
    }
}

/// E-MLB's Event Structural Ratio of a whole stream (NaN for fewer than 2 events).
#[pyfunction]
pub fn esr(py: Python<'_>, events: PyEvents<'_>) -> PyResult<f64> {
    let ev = events.slices()?;
    call(py, || Ok(dmt22_core::metrics::esr(ev.events()?)))
}

/// ESR of each complete packet of `packet_events` events (the last incomplete one dropped).
#[pyfunction]
#[pyo3(signature = (events, *, packet_events))]
pub fn esr_packets<'py>(
    py: Python<'py>,
    events: PyEvents<'py>,
    packet_events: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let ev = events.slices()?;
    Ok(call(py, || Ok(dmt22_core::metrics::esr_packets(ev.events()?, packet_events)))?.into_pyarray(py))
}
