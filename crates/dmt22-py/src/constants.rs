//! The constants Python reads from the core instead of writing them again: the filter chain's
//! and the baselines' defaults, the chip table, the origin and class names.

use dmt22_core::filters::FILTERS;
use dmt22_core::filters::FilterConfig;
use dmt22_core::filters::baselines::{DwfConfig, StcfConfig};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyModule, PyTuple};

/// A chain configuration as the keyword arguments of `FilterChain` (also its `config()`).
pub(crate) fn filter_config<'py>(py: Python<'py>, c: &FilterConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("subsample", c.subsample)?;
    d.set_item("dt_ba_us", c.dt_ba_us)?;
    d.set_item("dt_refr_us", c.dt_refr_us)?;
    d.set_item("dt_pol_us", c.dt_pol_us)?;
    for f in FILTERS {
        d.set_item(f.name(), c.is_enabled(f))?;
    }
    d.set_item("hot_pixel_rule", c.hot_pixel_rule.name())?;
    d.set_item("step_us", c.step_us)?;
    Ok(d)
}

fn stcf<'py>(py: Python<'py>, c: StcfConfig, with_k: bool) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    if with_k {
        d.set_item("k", c.k)?;
    }
    d.set_item("dt_us", c.dt_us)?;
    Ok(d)
}

fn dwf<'py>(py: Python<'py>, c: DwfConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("window_len", c.window_len)?;
    d.set_item("dis_thr_px", c.dis_thr_px)?;
    d.set_item("k", c.k)?;
    d.set_item("double_window", c.double_window)?;
    Ok(d)
}

/// Add the constants to the module `_core`.
pub(crate) fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("FILTER_DEFAULTS", filter_config(py, &FilterConfig::DEFAULT)?)?;
    let baselines = PyDict::new(py);
    baselines.set_item("stcf", stcf(py, StcfConfig::DEFAULT, true)?)?;
    baselines.set_item("baf", stcf(py, StcfConfig::BAF, false)?)?;
    baselines.set_item("dwf", dwf(py, DwfConfig::default())?)?;
    m.add("BASELINE_DEFAULTS", baselines)?;
    let chips = PyDict::new(py);
    for c in dmt22_core::io::chip::CHIPS {
        chips.set_item(c.name, (c.width, c.height))?;
    }
    m.add("CHIPS", chips)?;
    m.add("ORIGINS", PyTuple::new(py, dmt22_core::synth::ORIGIN_NAMES)?)?;
    m.add("CLASSES", PyTuple::new(py, dmt22_core::classes::CLASSES)?)?;
    Ok(())
}
