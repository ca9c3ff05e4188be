//! Bindings of `dmt22_core::synth`: the scene renderer and the noise generator.

use dmt22_core::synth::{self, Labelled, NoiseConfig, RenderConfig};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::boundary::{call, events_out};

fn labelled<'py>(py: Python<'py>, l: Labelled, sensor: (u16, u16)) -> PyResult<Bound<'py, PyDict>> {
    events_out(py, l.events, sensor, Some(l.origin))
}

/// Signal events of a scene: `shapes` is steps x 16 parameters, flattened (float32).
/// `arm` (the forearm's intensity) defaults to `hand`.
#[pyfunction]
#[pyo3(signature = (shapes, t0_us, *, width, height, step_us, threshold, threshold_sigma,
                    refractory_us, bench, hand, object, seed, bench_texture=0.35,
                    fingers=false, skin_texture=0.0, shading=0.0, arm=None))]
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
    bench_texture: f32,
    fingers: bool,
    skin_texture: f32,
    shading: f32,
    arm: Option<f32>,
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
        bench_texture,
        fingers,
        skin_texture,
        shading,
        arm: arm.unwrap_or(hand),
    };
    labelled(py, call(py, || synth::render(shapes, t0_us, &config))?, (width, height))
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
    labelled(py, call(py, || synth::noise(&config))?, (width, height))
}
