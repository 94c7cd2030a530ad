//! The one place where engine errors become Python exceptions. The exception
//! classes are defined in `ifprs.errors` (Python), so that they can inherit
//! from both `IfprsError` and the matching built-in exception.

use ifprs_engine::{DetailValue, EngineError, ErrorDetail, ErrorKind};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyModule};

/// Which Python exception class an engine error maps to.
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// Invalid scene, argument or array -> `SceneError` (a `ValueError`).
    Scene,
    /// Stability limit crossed -> `StabilityError` (an `ArithmeticError`).
    Stability,
    /// Solver did not converge -> `SolverError` (a `RuntimeError`).
    Solver,
    /// Output failure -> `OutputError` (an `OSError`).
    Output,
}

impl Kind {
    fn class_name(self) -> &'static str {
        match self {
            Kind::Scene => "SceneError",
            Kind::Stability => "StabilityError",
            Kind::Solver => "SolverError",
            Kind::Output => "OutputError",
        }
    }
}

/// Builds the Python exception of `kind` with `message`.
pub fn error(kind: Kind, message: impl Into<String>) -> PyErr {
    error_with(kind, message.into(), &ErrorDetail::default())
}

fn detail_value<'py>(py: Python<'py>, v: &Option<DetailValue>) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        None => py.None().into_bound(py),
        Some(DetailValue::Number(x)) => x.into_pyobject(py)?.into_any(),
        Some(DetailValue::Text(t)) => t.into_pyobject(py)?.into_any(),
    })
}

/// Builds the Python exception of `kind` with `message` and the `key`,
/// `value` and `limit` attributes of `detail`.
fn error_with(kind: Kind, message: String, detail: &ErrorDetail) -> PyErr {
    Python::attach(|py| {
        let made = (|| -> PyResult<PyErr> {
            let class = PyModule::import(py, "ifprs.errors")?.getattr(kind.class_name())?;
            let kw = PyDict::new(py);
            kw.set_item("key", detail.key.as_deref())?;
            kw.set_item("value", detail_value(py, &detail.value)?)?;
            kw.set_item("limit", detail_value(py, &detail.limit)?)?;
            Ok(PyErr::from_value(
                class.call((message.clone(),), Some(&kw))?,
            ))
        })();
        // The package is always importable when the extension is; fall back defensively.
        made.unwrap_or_else(|_| pyo3::exceptions::PyValueError::new_err(message))
    })
}

/// Conversion of each crate's error enum into a Python exception.
pub trait IntoPyErr {
    /// The Python exception for this error.
    fn into_pyerr(self) -> PyErr;
}

/// `Result` extension: `.py()?` converts an engine error at the boundary.
pub trait PyResultExt<T> {
    /// Converts the error with [`IntoPyErr`].
    fn py(self) -> PyResult<T>;
}

impl<T, E: IntoPyErr> PyResultExt<T> for Result<T, E> {
    fn py(self) -> PyResult<T> {
        self.map_err(IntoPyErr::into_pyerr)
    }
}

/// Every engine error (scene, placement, stability, checkpoint and those of
/// the DEM, fluid and coupling crates) by its kind: a damaged or foreign
/// checkpoint (`EngineError::Checkpoint`) is an `OutputError`.
impl IntoPyErr for EngineError {
    fn into_pyerr(self) -> PyErr {
        let kind = match self.kind() {
            ErrorKind::Scene => Kind::Scene,
            ErrorKind::Stability => Kind::Stability,
            ErrorKind::Solver => Kind::Solver,
            ErrorKind::Output => Kind::Output,
        };
        error_with(kind, self.to_string(), &self.detail())
    }
}
