//! The Python face of an engine snapshot: an object implementing the Arrow
//! PyCapsule protocol (`__arrow_c_array__`), which `pyarrow.record_batch`
//! imports without copying.

use std::ffi::CString;

use ifprs_engine::arrow::{drop_array, drop_schema, Batch, FfiArray, FfiSchema};
use pyo3::prelude::*;
use pyo3::types::{PyCapsule, PyTuple};

use crate::errors::{error, Kind};

/// A snapshot of engine columns, exported to Arrow without copying.
#[pyclass(module = "ifprs._core", name = "ArrowBatch", frozen)]
pub struct PyArrowBatch {
    pub batch: Batch,
}

#[pymethods]
impl PyArrowBatch {
    /// Arrow PyCapsule protocol: returns `(schema_capsule, array_capsule)`.
    #[pyo3(signature = (requested_schema=None))]
    fn __arrow_c_array__<'py>(
        &self,
        py: Python<'py>,
        requested_schema: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let _ = requested_schema; // the engine's schema is fixed; consumers cast if they must
        let (schema, array) = self.batch.export().map_err(|e| error(Kind::Output, e.0))?;
        let schema_capsule = PyCapsule::new_with_destructor(
            py,
            schema,
            Some(CString::new("arrow_schema").unwrap()),
            |s: FfiSchema, _| drop_schema(s),
        )?;
        let array_capsule = PyCapsule::new_with_destructor(
            py,
            array,
            Some(CString::new("arrow_array").unwrap()),
            |a: FfiArray, _| drop_array(a),
        )?;
        PyTuple::new(py, [schema_capsule.into_any(), array_capsule.into_any()])
    }

    /// Number of rows.
    #[getter]
    fn num_rows(&self) -> PyResult<usize> {
        self.batch.num_rows().map_err(|e| error(Kind::Output, e.0))
    }

    /// Column names in order.
    #[getter]
    fn column_names(&self) -> Vec<String> {
        self.batch.fields.iter().map(|f| f.name.clone()).collect()
    }

    /// Address of the first element of column `name` (proves zero-copy export in tests).
    fn buffer_address(&self, name: &str) -> PyResult<usize> {
        self.batch
            .fields
            .iter()
            .find(|f| f.name == name)
            .map(|f| f.data.address())
            .ok_or_else(|| error(Kind::Scene, format!("no column named '{name}'")))
    }
}
