//! Binding of `dmt22_core::pipeline`: a classifier's preprocessing (denoiser, features, crop)
//! as one streaming object. Conversion and error mapping only.

use std::sync::Mutex;

use dmt22_core::features::RoiConfig;
use dmt22_core::limits::DEFAULT_MAX_BYTES;
use dmt22_core::pipeline::{Denoiser, FeatureConfig, PipelineStream, StepFeatures, Steps};
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

use crate::PyFilterChain;
use crate::boundary::{PyEvents, call_locked, lock, lock_py};
use crate::denoise::PyBaseline;

type StepsPy<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyAny>);

/// Start times and flat features (float32 ROI features or uint8 frames), moved into numpy.
fn steps_out(py: Python<'_>, steps: Steps) -> StepsPy<'_> {
    let features = match steps.features {
        StepFeatures::Roi(f) => f.into_pyarray(py).into_any(),
        StepFeatures::Tbr(f) => f.into_pyarray(py).into_any(),
    };
    (steps.start_us.into_pyarray(py), features)
}

/// A copy of a `FilterChain` or `Baseline` (its configuration and state).
fn denoiser(filters: &Bound<'_, PyAny>) -> PyResult<Denoiser> {
    let copy = |r: dmt22_core::Result<Denoiser>| r.map_err(crate::boundary::to_py_err);
    if let Ok(chain) = filters.cast::<PyFilterChain>() {
        return copy(lock(&chain.get().inner).and_then(|c| c.try_clone().map(Denoiser::Chain)));
    }
    if let Ok(baseline) = filters.cast::<PyBaseline>() {
        return copy(lock(&baseline.get().inner).and_then(|b| b.try_clone().map(Denoiser::Baseline)));
    }
    Err(PyTypeError::new_err(format!(
        "filters must be a _core.FilterChain or _core.Baseline, got {}",
        filters.get_type().name()?
    )))
}

/// The preprocessing of a classifier as one stream: raw packets in, completed steps out.
#[pyclass(name = "PipelineStream", frozen, module = "dmt22._core")]
pub struct PyPipelineStream {
    inner: Mutex<PipelineStream>,
}

#[pymethods]
impl PyPipelineStream {
    #[new]
    #[pyo3(signature = (
        width, height, *, kind, filters = None, step_us = 30_000, roi_edge = 2,
        roi_min_events = 50, tbr_bits = 8, tbr_crop = None, max_bytes = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        width: u16,
        height: u16,
        kind: &str,
        filters: Option<&Bound<'_, PyAny>>,
        step_us: i64,
        roi_edge: usize,
        roi_min_events: u32,
        tbr_bits: u32,
        tbr_crop: Option<(u16, u16)>,
        max_bytes: Option<u64>,
    ) -> PyResult<Self> {
        let to_py_err = crate::boundary::to_py_err;
        let features = match kind {
            "roi" => FeatureConfig::Roi(RoiConfig {
                step_us,
                t0_us: None,
                edge: roi_edge,
                min_events: roi_min_events,
            }),
            "tbr" => FeatureConfig::tbr(step_us, tbr_bits, tbr_crop).map_err(to_py_err)?,
            other => {
                let reason = format!("{other:?} is not a feature kind (roi or tbr)");
                return Err(to_py_err(dmt22_core::Error::InvalidConfig { name: "kind", reason }));
            }
        };
        let denoiser = filters.map(denoiser).transpose()?;
        let stream = PipelineStream::new(width, height, denoiser, features).map_err(to_py_err)?;
        let stream = stream.with_max_bytes(max_bytes.unwrap_or(DEFAULT_MAX_BYTES));
        Ok(Self { inner: Mutex::new(stream) })
    }

    /// Add the next raw packet; returns (start_us, flat features) of the steps it completed.
    /// `threads`: 0 = all cores.
    #[pyo3(signature = (events, *, threads = 0))]
    fn push<'py>(&self, py: Python<'py>, events: PyEvents<'py>, threads: usize) -> PyResult<StepsPy<'py>> {
        let ev = events.slices()?;
        Ok(steps_out(py, call_locked(py, &self.inner, |s| s.push(ev.columns(), threads))?))
    }

    /// The stream reached `t_us` with no events: the steps ending at or before it.
    fn advance<'py>(&self, py: Python<'py>, t_us: i64) -> PyResult<StepsPy<'py>> {
        Ok(steps_out(py, call_locked(py, &self.inner, |s| s.advance(t_us))?))
    }

    /// End of the recording: the steps up to the one holding the last event.
    fn finish<'py>(&self, py: Python<'py>) -> PyResult<StepsPy<'py>> {
        Ok(steps_out(py, call_locked(py, &self.inner, |s| s.finish())?))
    }

    /// Hidden test knob: let calls split across threads from `n` events per piece.
    fn _set_min_events_per_thread(&self, n: usize) -> PyResult<()> {
        lock_py(&self.inner)?.set_min_events_per_thread(n);
        Ok(())
    }

    /// Start of the first step (us): the first raw event, once a packet came.
    #[getter]
    fn t0_us(&self) -> PyResult<Option<i64>> {
        Ok(lock_py(&self.inner)?.t0_us())
    }

    /// Raw events pushed so far.
    #[getter]
    fn events_in(&self) -> PyResult<u64> {
        Ok(lock_py(&self.inner)?.events_in())
    }

    /// Events the filters kept so far (all of them without filters).
    #[getter]
    fn events_kept(&self) -> PyResult<u64> {
        Ok(lock_py(&self.inner)?.events_kept())
    }
}
