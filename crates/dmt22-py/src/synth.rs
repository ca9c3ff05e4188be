//! Bindings of `dmt22_core::synth`: the scene renderer and the noise generator.

use dmt22_core::synth::{self, Labelled, NoiseConfig, RenderConfig};
use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::to_py_err;

fn labelled<'py>(py: Python<'py>, l: Labelled) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("x", l.events.x.into_pyarray(py))?;
    d.set_item("y", l.events.y.into_pyarray(py))?;
    d.set_item("t", l.events.t.into_pyarray(py))?;
    d.set_item("p", l.events.p.into_pyarray(py))?;
    d.set_item("origin", l.origin.into_pyarray(py))?;
    Ok(d)
}

/// Signal events of a scene: `shapes` is steps x 16 parameters, flattened (float32).
#[pyfunction]
#[pyo3(signature = (shapes, t0_us, *, width, height, step_us, threshold, threshold_sigma,
                    refractory_us, bench, hand, object, seed))]
#[allow(clippy::too_many_arguments)]
pub fn synth_render<'py>(
    py: Python<'py>,
    shapes: PyReadonlyArray1<'py, f32>,
    t0_us: i64,
    width: u16,
    height: u16,
    step_us: i64,
    threshold: f32,
    threshold_sigma: f32,
    refractory_us: i64,
    bench: f32,
    hand: f32,
    object: f32,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let shapes = shapes.as_slice()?;
    let config = RenderConfig {
        width,
        height,
        step_us,
        threshold,
        threshold_sigma,
        refractory_us,
        bench,
        hand,
        object,
        seed,
    };
    let out = py.detach(|| synth::render(shapes, t0_us, &config)).map_err(to_py_err)?;
    labelled(py, out)
}

/// Noise events of one recording, in time order, with their origins.
#[pyfunction]
#[pyo3(signature = (*, width, height, duration_us, leak_hz, leak_sigma, leak_on_fraction, shot_hz, hot_pixels,
                    hot_hz_min, hot_hz_max, burst_events, burst_us, flicker_hz, seed))]
#[allow(clippy::too_many_arguments)]
pub fn synth_noise<'py>(
    py: Python<'py>,
    width: u16,
    height: u16,
    duration_us: i64,
    leak_hz: f64,
    leak_sigma: f64,
    leak_on_fraction: f64,
    shot_hz: f64,
    hot_pixels: usize,
    hot_hz_min: f64,
    hot_hz_max: f64,
    burst_events: u64,
    burst_us: i64,
    flicker_hz: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let config = NoiseConfig {
        width,
        height,
        duration_us,
        leak_hz,
        leak_sigma,
        leak_on_fraction,
        shot_hz,
        hot_pixels,
        hot_hz_min,
        hot_hz_max,
        burst_events,
        burst_us,
        flicker_hz,
        seed,
    };
    let out = py.detach(|| synth::noise(&config)).map_err(to_py_err)?;
    labelled(py, out)
}
