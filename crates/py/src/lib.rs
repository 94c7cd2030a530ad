//! # ifprs-py
//!
//! The Python binding (module `ifprs._core`). It holds every `#[pyclass]`,
//! converts engine errors to the Python exception tree in one place
//! ([`errors`]) and exposes snapshots through the Arrow PyCapsule protocol
//! ([`snapshot`]). It contains no physics and no engine logic.

use pyo3::prelude::*;

pub mod engine;
pub mod errors;
pub mod kernels;
pub mod snapshot;

/// Engine version string (the crate version).
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add(
        "GAMMA_RATIO_THRESHOLD",
        ifprs_coupling::step::GAMMA_RATIO_THRESHOLD,
    )?;
    m.add_class::<snapshot::PyArrowBatch>()?;
    m.add_class::<engine::PyEngine>()?;
    m.add_function(wrap_pyfunction!(engine::check_scene, m)?)?;
    m.add_function(wrap_pyfunction!(kernels::kernel_weights, m)?)?;
    m.add_function(wrap_pyfunction!(kernels::spread_volume, m)?)?;
    Ok(())
}
