//! Bindings of `dmt22_core::features`: TBR frames and ROI features, batch and streaming.

use std::sync::Mutex;

use dmt22_core::features::tbr::{Frames, FramesOut};
use dmt22_core::features::{RoiAccumulator, RoiConfig, RoiStep, TbrAccumulator, TbrConfig};
use dmt22_core::limits::DEFAULT_MAX_BYTES;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::boundary::{PyEvents, call, call_locked, lock_py, to_py_err, zeros};

type Steps<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f32>>);

/// The steps as numpy arrays, allocated fallibly (out of memory is a `LimitError`) and filled
/// in place: no intermediate vectors.
fn steps_out<'py>(py: Python<'py>, steps: Vec<RoiStep>) -> PyResult<Steps<'py>> {
    let n = steps.len();
    let times = zeros::<i64>(py, n, "ROI step starts")?;
    let feats = zeros::<f32>(py, n.saturating_mul(4), "ROI features")?;
    {
        let (mut ts, mut fs) = (times.readwrite(), feats.readwrite());
        let (ts, fs) = (ts.as_slice_mut()?, fs.as_slice_mut()?);
        for ((s, t), f) in steps.iter().zip(ts.iter_mut()).zip(fs.chunks_exact_mut(4)) {
            *t = s.start_us;
            f.copy_from_slice(&s.features);
        }
    }
    Ok((times, feats))
}

type FramesPy<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<u8>>);

fn frames_out<'py>(py: Python<'py>, f: Frames) -> FramesPy<'py> {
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

    /// Add a packet of events (after those pushed before); returns the frames it completed
    /// (with `finish`, the open frame too, ending the stream). `threads`: 0 = all cores.
    #[pyo3(signature = (events, *, finish = false, threads = 1))]
    fn push<'py>(
        &self,
        py: Python<'py>,
        events: PyEvents<'py>,
        finish: bool,
        threads: usize,
    ) -> PyResult<FramesPy<'py>> {
        // The frames are written once, into arrays numpy allocates (huge pages on large
        // arrays); a concurrent push in between makes the sizes disagree, a clear error.
        let ev = events.slices()?;
        let (n, cells) = {
            let acc = lock_py(&self.inner)?;
            (acc.frames_for(ev.columns().t, finish).map_err(to_py_err)?, acc.cells())
        };
        // frames_for bounded n * (cells + 8) by max_bytes (a u64): the product fits
        let bytes = n.saturating_mul(cells);
        let (starts, frames) =
            (zeros::<i64>(py, n, "TBR frame starts")?, zeros::<u8>(py, bytes, "TBR frames")?);
        {
            let (mut ws, mut wf) = (starts.readwrite(), frames.readwrite());
            let out = FramesOut { start_us: ws.as_slice_mut()?, frames: wf.as_slice_mut()?, zeroed: true };
            call_locked(py, &self.inner, |a| a.push_into(ev.columns(), threads, finish, out))?;
        }
        Ok((starts, frames))
    }

    /// Hidden test knob: let pushes split across threads from `n` events per piece.
    fn _set_min_events_per_thread(&self, n: usize) -> PyResult<()> {
        lock_py(&self.inner)?.set_min_events_per_thread(n);
        Ok(())
    }

    /// Complete the frames that end at or before `t_us` (no event came in them).
    fn advance<'py>(&self, py: Python<'py>, t_us: i64) -> PyResult<FramesPy<'py>> {
        Ok(frames_out(py, call_locked(py, &self.inner, |a| a.advance(t_us))?))
    }

    /// End the stream: the frame still open, if any.
    fn finish<'py>(&self, py: Python<'py>) -> PyResult<FramesPy<'py>> {
        let frames = lock_py(&self.inner)?.finish().map_err(to_py_err)?;
        Ok(frames_out(py, frames))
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
    /// `threads`: 0 = all cores.
    #[pyo3(signature = (events, *, threads = 1))]
    fn push<'py>(&self, py: Python<'py>, events: PyEvents<'py>, threads: usize) -> PyResult<Steps<'py>> {
        let ev = events.slices()?;
        steps_out(py, call_locked(py, &self.inner, |a| a.push_columns(ev.columns(), threads))?)
    }

    /// Hidden test knob: let pushes split across threads from `n` events per piece.
    fn _set_min_events_per_thread(&self, n: usize) -> PyResult<()> {
        lock_py(&self.inner)?.set_min_events_per_thread(n);
        Ok(())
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

/// TBR frame bytes (1-D, contiguous uint8) as float32 `(byte - mean) / std`, GIL released.
#[pyfunction]
#[pyo3(signature = (frames, mean, std))]
pub fn normalise_frames<'py>(
    py: Python<'py>,
    frames: PyReadonlyArray1<'py, u8>,
    mean: f32,
    std: f32,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let src = frames.as_slice()?;
    let out = zeros::<f32>(py, src.len(), "normalised TBR frames")?;
    {
        let mut w = out.readwrite();
        let dst = w.as_slice_mut()?;
        call(py, || dmt22_core::features::normalise_frames(src, mean, std, dst))?;
    }
    Ok(out)
}

/// How many bytes of `frames` (1-D, contiguous uint8) hold each value 0-255, GIL released.
#[pyfunction]
pub fn grey_histogram<'py>(
    py: Python<'py>,
    frames: PyReadonlyArray1<'py, u8>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let src = frames.as_slice()?;
    let counts = call(py, || Ok(dmt22_core::features::grey_histogram(src)))?;
    Ok(counts.iter().map(|&c| c as i64).collect::<Vec<_>>().into_pyarray(py))
}
