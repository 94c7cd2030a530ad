//! Export of engine snapshots through the Arrow C data interface
//! (<https://arrow.apache.org/docs/format/CDataInterface.html>) and the
//! Arrow PyCapsule protocol (`__arrow_c_array__`), without arrow-rs.
//!
//! A [`Batch`] is a set of equal-length columns, each an `Arc<Vec<T>>`
//! shared with the engine ([`ifprs_core::Column::share`]). Exporting hands
//! Arrow the very same buffers: the exported array keeps the `Arc` alive
//! until the consumer (pyarrow) calls its release callback, so no element is
//! copied and no engine memory is freed under a reader. Field units travel
//! as Arrow field metadata (`unit`), run information as schema metadata.
//!
//! This module owns only the FFI structs and their lifetimes; it knows
//! nothing of particles or grids.

use std::any::Any;
use std::ffi::{c_char, c_void, CString};
use std::sync::Arc;

/// `struct ArrowSchema` of the C data interface.
#[repr(C)]
pub struct FfiSchema {
    format: *const c_char,
    name: *const c_char,
    metadata: *const c_char,
    flags: i64,
    n_children: i64,
    children: *mut *mut FfiSchema,
    dictionary: *mut FfiSchema,
    release: Option<unsafe extern "C" fn(*mut FfiSchema)>,
    private_data: *mut c_void,
}

/// `struct ArrowArray` of the C data interface.
#[repr(C)]
pub struct FfiArray {
    length: i64,
    null_count: i64,
    offset: i64,
    n_buffers: i64,
    n_children: i64,
    buffers: *mut *const c_void,
    children: *mut *mut FfiArray,
    dictionary: *mut FfiArray,
    release: Option<unsafe extern "C" fn(*mut FfiArray)>,
    private_data: *mut c_void,
}

// The structs are plain data handed to another library; ownership is
// tracked through `release`, so moving them between threads is sound.
unsafe impl Send for FfiSchema {}
unsafe impl Send for FfiArray {}

/// Data of one column, shared with the engine.
#[derive(Clone)]
pub enum ColumnData {
    /// float64
    F64(Arc<Vec<f64>>),
    /// uint64
    U64(Arc<Vec<u64>>),
    /// uint32
    U32(Arc<Vec<u32>>),
    /// int32
    I32(Arc<Vec<i32>>),
    /// uint8 (used for masks; 0 or 1)
    U8(Arc<Vec<u8>>),
}

impl ColumnData {
    fn len(&self) -> usize {
        match self {
            ColumnData::F64(v) => v.len(),
            ColumnData::U64(v) => v.len(),
            ColumnData::U32(v) => v.len(),
            ColumnData::I32(v) => v.len(),
            ColumnData::U8(v) => v.len(),
        }
    }
    fn format(&self) -> &'static str {
        match self {
            ColumnData::F64(_) => "g",
            ColumnData::U64(_) => "L",
            ColumnData::U32(_) => "I",
            ColumnData::I32(_) => "i",
            ColumnData::U8(_) => "C",
        }
    }
    fn ptr(&self) -> *const c_void {
        match self {
            ColumnData::F64(v) => v.as_ptr().cast(),
            ColumnData::U64(v) => v.as_ptr().cast(),
            ColumnData::U32(v) => v.as_ptr().cast(),
            ColumnData::I32(v) => v.as_ptr().cast(),
            ColumnData::U8(v) => v.as_ptr().cast(),
        }
    }
    fn owner(&self) -> Box<dyn Any + Send + Sync> {
        match self {
            ColumnData::F64(v) => Box::new(Arc::clone(v)),
            ColumnData::U64(v) => Box::new(Arc::clone(v)),
            ColumnData::U32(v) => Box::new(Arc::clone(v)),
            ColumnData::I32(v) => Box::new(Arc::clone(v)),
            ColumnData::U8(v) => Box::new(Arc::clone(v)),
        }
    }
    /// Address of the first element (for zero-copy tests).
    pub fn address(&self) -> usize {
        self.ptr() as usize
    }
}

/// One named column with its metadata (e.g. `unit`).
#[derive(Clone)]
pub struct Field {
    pub name: String,
    pub data: ColumnData,
    pub metadata: Vec<(String, String)>,
}

impl Field {
    /// A float64 column with a unit.
    pub fn f64(name: &str, unit: &str, data: Arc<Vec<f64>>) -> Self {
        Field {
            name: name.into(),
            data: ColumnData::F64(data),
            metadata: vec![("unit".into(), unit.into())],
        }
    }
}

/// A record batch: equal-length columns plus schema metadata.
#[derive(Clone, Default)]
pub struct Batch {
    pub fields: Vec<Field>,
    pub metadata: Vec<(String, String)>,
}

/// Why a batch cannot be exported.
#[derive(Debug)]
pub struct BatchError(pub String);

impl Batch {
    /// Number of rows, checking that all columns agree.
    pub fn num_rows(&self) -> Result<usize, BatchError> {
        let n = self.fields.first().map(|f| f.data.len()).unwrap_or(0);
        for f in &self.fields {
            if f.data.len() != n {
                return Err(BatchError(format!(
                    "column '{}' has {} rows, expected {}",
                    f.name,
                    f.data.len(),
                    n
                )));
            }
        }
        Ok(n)
    }

    /// Exports the batch as a struct array (`+s`) and its schema.
    pub fn export(&self) -> Result<(FfiSchema, FfiArray), BatchError> {
        let n = self.num_rows()?;
        let mut child_schemas = Vec::with_capacity(self.fields.len());
        let mut child_arrays = Vec::with_capacity(self.fields.len());
        for f in &self.fields {
            child_schemas.push(Box::into_raw(Box::new(make_schema(
                f.data.format(),
                &f.name,
                &f.metadata,
                Vec::new(),
            )?)));
            child_arrays.push(Box::into_raw(Box::new(make_array(
                n,
                vec![std::ptr::null(), f.data.ptr()],
                Vec::new(),
                Some(f.data.owner()),
            ))));
        }
        let schema = make_schema("+s", "", &self.metadata, child_schemas)?;
        let array = make_array(n, vec![std::ptr::null()], child_arrays, None);
        Ok((schema, array))
    }
}

/// Encodes key/value metadata in the C data interface's binary layout.
fn encode_metadata(kv: &[(String, String)]) -> Option<Vec<u8>> {
    if kv.is_empty() {
        return None;
    }
    let mut out = Vec::new();
    out.extend_from_slice(&(kv.len() as i32).to_ne_bytes());
    for (k, v) in kv {
        out.extend_from_slice(&(k.len() as i32).to_ne_bytes());
        out.extend_from_slice(k.as_bytes());
        out.extend_from_slice(&(v.len() as i32).to_ne_bytes());
        out.extend_from_slice(v.as_bytes());
    }
    Some(out)
}

struct SchemaPrivate {
    _format: CString,
    _name: CString,
    _metadata: Option<Vec<u8>>,
    children: Vec<*mut FfiSchema>,
}

fn make_schema(
    format: &str,
    name: &str,
    metadata: &[(String, String)],
    children: Vec<*mut FfiSchema>,
) -> Result<FfiSchema, BatchError> {
    let cformat = CString::new(format).map_err(|e| BatchError(e.to_string()))?;
    let cname = CString::new(name).map_err(|e| BatchError(format!("column name {name:?}: {e}")))?;
    let md = encode_metadata(metadata);
    let mut private = Box::new(SchemaPrivate {
        _format: cformat,
        _name: cname,
        _metadata: md,
        children,
    });
    let format_ptr = private._format.as_ptr();
    let name_ptr = private._name.as_ptr();
    let md_ptr = private
        ._metadata
        .as_ref()
        .map_or(std::ptr::null(), |m| m.as_ptr().cast());
    let n_children = private.children.len() as i64;
    let children_ptr = if private.children.is_empty() {
        std::ptr::null_mut()
    } else {
        private.children.as_mut_ptr()
    };
    Ok(FfiSchema {
        format: format_ptr,
        name: name_ptr,
        metadata: md_ptr,
        flags: 2, // ARROW_FLAG_NULLABLE (no nulls are ever present)
        n_children,
        children: children_ptr,
        dictionary: std::ptr::null_mut(),
        release: Some(release_schema),
        private_data: Box::into_raw(private).cast(),
    })
}

unsafe extern "C" fn release_schema(schema: *mut FfiSchema) {
    if schema.is_null() {
        return;
    }
    let s = &mut *schema;
    if s.release.is_none() {
        return;
    }
    let private = Box::from_raw(s.private_data as *mut SchemaPrivate);
    for &child in &private.children {
        if let Some(rel) = (*child).release {
            rel(child);
        }
        drop(Box::from_raw(child));
    }
    drop(private);
    s.release = None;
}

struct ArrayPrivate {
    buffers: Vec<*const c_void>,
    children: Vec<*mut FfiArray>,
    _owner: Option<Box<dyn Any + Send + Sync>>,
}

fn make_array(
    length: usize,
    buffers: Vec<*const c_void>,
    children: Vec<*mut FfiArray>,
    owner: Option<Box<dyn Any + Send + Sync>>,
) -> FfiArray {
    let mut private = Box::new(ArrayPrivate {
        buffers,
        children,
        _owner: owner,
    });
    let n_buffers = private.buffers.len() as i64;
    let n_children = private.children.len() as i64;
    let buffers_ptr = private.buffers.as_mut_ptr();
    let children_ptr = if private.children.is_empty() {
        std::ptr::null_mut()
    } else {
        private.children.as_mut_ptr()
    };
    FfiArray {
        length: length as i64,
        null_count: 0,
        offset: 0,
        n_buffers,
        n_children,
        buffers: buffers_ptr,
        children: children_ptr,
        dictionary: std::ptr::null_mut(),
        release: Some(release_array),
        private_data: Box::into_raw(private).cast(),
    }
}

unsafe extern "C" fn release_array(array: *mut FfiArray) {
    if array.is_null() {
        return;
    }
    let a = &mut *array;
    if a.release.is_none() {
        return;
    }
    let private = Box::from_raw(a.private_data as *mut ArrayPrivate);
    for &child in &private.children {
        if let Some(rel) = (*child).release {
            rel(child);
        }
        drop(Box::from_raw(child));
    }
    drop(private);
    a.release = None;
}

/// Releases an exported schema that was never handed to a consumer.
pub fn drop_schema(mut s: FfiSchema) {
    if let Some(rel) = s.release {
        unsafe { rel(&mut s) }
    }
}

/// Releases an exported array that was never handed to a consumer.
pub fn drop_array(mut a: FfiArray) {
    if let Some(rel) = a.release {
        unsafe { rel(&mut a) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn export_points_at_the_engine_buffer_and_release_frees_it() {
        let data = Arc::new(vec![1.0, 2.0, 3.0]);
        let batch = Batch {
            fields: vec![Field::f64("x", "m", Arc::clone(&data))],
            metadata: vec![],
        };
        let (schema, array) = batch.export().unwrap();
        assert_eq!(Arc::strong_count(&data), 3); // ours, the batch's, the export's
        unsafe {
            let child = &**array.children;
            let buf = *child.buffers.add(1);
            assert_eq!(buf as usize, data.as_ptr() as usize);
        }
        drop(batch);
        drop_array(array);
        drop_schema(schema);
        assert_eq!(Arc::strong_count(&data), 1);
    }

    #[test]
    fn mismatched_column_lengths_are_rejected() {
        let batch = Batch {
            fields: vec![
                Field::f64("a", "m", Arc::new(vec![1.0])),
                Field::f64("b", "m", Arc::new(vec![1.0, 2.0])),
            ],
            metadata: vec![],
        };
        assert!(batch.export().is_err());
    }
}
