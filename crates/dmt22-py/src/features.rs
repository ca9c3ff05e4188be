//! Bindings of `dmt22_core::features`: TBR frames and ROI features, batch and streaming.

use std::sync::Mutex;

use dmt22_core::features::{RoiAccumulator, RoiConfig, RoiStep, TbrAccumulator, TbrConfig, tbr::Frames};
use dmt22_core::limits::DEFAULT_MAX_BYTES;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;

use crate::boundary::{PyEvents, call_locked, lock_py, to_py_err};

type Steps<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f32>>);

fn steps_out<'py>(py: Python<'py>, steps: Vec<RoiStep>) -> PyResult<Steps<'py>> {
    let times: Vec<i64> = steps.iter().map(|s| s.start_us).collect();
    let feats: Vec<f32> = steps.iter().flat_map(|s| s.features).collect();
    Ok((times.into_pyarray(py), feats.into_pyarray(py)))
}

type FramesOut<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<u8>>);

fn frames_out<'py>(py: Python<'py>, f: Frames) -> FramesOut<'py> {
    (f.start_us.into_pyarray(py), f.frames.into_pyarray(py))
}

/// Streaming TBR frames: `push` returns (start_us, flat uint8 frames) completed by a packet.
#[pyclass(name = "TbrAccumulator", frozen, module = "dmt22._core")]
pub struct PyTbrAccumulator {
    inner: Mutex<TbrAccumulator>,
}

#[pymethods]
impl PyTbrAccumulator {
    #[new]
    #[pyo3(signature = (width, height, *, dt_bin_us = 3750, bits = 8, t0_us = None, max_bytes = None))]
    fn new(
        width: u16,
        height: u16,
        dt_bin_us: i64,
        bits: u32,
        t0_us: Option<i64>,
        max_bytes: Option<u64>,
    ) -> PyResult<Self> {
        let acc =
            TbrAccumulator::new(width, height, TbrConfig { dt_bin_us, bits, t0_us }).map_err(to_py_err)?;
        let acc = acc.with_max_bytes(max_bytes.unwrap_or(DEFAULT_MAX_BYTES));
        Ok(Self { inner: Mutex::new(acc) })
    }

    /// Add a packet of events (after those pushed before); returns the frames it completed.
    fn push<'py>(&self, py: Python<'py>, events: PyEvents<'py>) -> PyResult<FramesOut<'py>> {
        let ev = events.slices()?;
        Ok(frames_out(py, call_locked(py, &self.inner, |a| a.push_columns(ev.columns()))?))
    }

    /// Complete the frames that end at or before `t_us` (no event came in them).
    fn advance<'py>(&self, py: Python<'py>, t_us: i64) -> PyResult<FramesOut<'py>> {
        Ok(frames_out(py, call_locked(py, &self.inner, |a| a.advance(t_us))?))
    }

    /// End the stream: the frame still open, if any.
    fn finish<'py>(&self, py: Python<'py>) -> PyResult<FramesOut<'py>> {
        Ok(frames_out(py, lock_py(&self.inner)?.finish()))
    }
}

/// Streaming ROI features: `push` returns (start_us, flat float32 features) completed by a packet.
#[pyclass(name = "RoiAccumulator", frozen, module = "dmt22._core")]
pub struct PyRoiAccumulator {
    inner: Mutex<RoiAccumulator>,
}

#[pymethods]
impl PyRoiAccumulator {
    #[new]
    #[pyo3(signature = (width, height, *, step_us = 30_000, t0_us = None, edge = 2, min_events = 50, max_bytes = None))]
    fn new(
        width: u16,
        height: u16,
        step_us: i64,
        t0_us: Option<i64>,
        edge: usize,
        min_events: u32,
        max_bytes: Option<u64>,
    ) -> PyResult<Self> {
        let config = RoiConfig { step_us, t0_us, edge, min_events };
        let acc = RoiAccumulator::new(width, height, config).map_err(to_py_err)?;
        let acc = acc.with_max_bytes(max_bytes.unwrap_or(DEFAULT_MAX_BYTES));
        Ok(Self { inner: Mutex::new(acc) })
    }

    /// Add a packet of events (after those pushed before); returns the steps it completed.
    fn push<'py>(&self, py: Python<'py>, events: PyEvents<'py>) -> PyResult<Steps<'py>> {
        let ev = events.slices()?;
        steps_out(py, call_locked(py, &self.inner, |a| a.push_columns(ev.columns()))?)
    }

    /// Complete the steps that end at or before `t_us` (no event came in them).
    fn advance<'py>(&self, py: Python<'py>, t_us: i64) -> PyResult<Steps<'py>> {
        steps_out(py, call_locked(py, &self.inner, |a| a.advance(t_us))?)
    }

    /// End the stream: the step still open, if any.
    fn finish<'py>(&self, py: Python<'py>) -> PyResult<Steps<'py>> {
        steps_out(py, lock_py(&self.inner)?.finish())
    }
}
