//! numpy in, numpy out.
//!
//! **In**: an argument must be a `numpy.ndarray` of `float64` (native byte
//! order), C-contiguous and aligned, with the item shape of the Rust type
//! (`(3,)` for a `TaskVector`, `(4, 3)` for a `J_0`, …) or, where the
//! function is vectorised, `(N, *item)`. Anything else raises `TypeError`
//! (not an ndarray, wrong dtype) or `ValueError` (wrong shape, not
//! C-contiguous, misaligned) naming the argument and what was expected.
//! The data is read through a readonly view and copied into Rust values
//! before any work starts, so the GIL can be released safely.
//!
//! **Out**: fresh arrays (copies), shaped like the Rust result, with a
//! leading `N` axis when the input had one.

use core::fmt::Display;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{
    IntoPyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::errors::PmechError;

/// Fixed-size items read from one argument, and whether it was vectorised
/// (had a leading `N` axis).
pub(crate) struct Batch<T> {
    /// One item for a single call, `N` for a vectorised one.
    pub items: Vec<T>,
    /// The argument had shape `(N, *item)`.
    pub batched: bool,
}

/// A numpy-style shape: `(3,)`, `(4, 3)`, `(N, 3)`.
fn shape_text<T: Display>(dims: &[T]) -> String {
    match dims {
        [one] => format!("({one},)"),
        _ => {
            let parts: Vec<String> = dims.iter().map(ToString::to_string).collect();
            format!("({})", parts.join(", "))
        }
    }
}

/// The item shape of an `R × C` nalgebra matrix: `(R,)` for a column vector.
fn item_shape<const R: usize, const C: usize>() -> Vec<usize> {
    if C == 1 { vec![R] } else { vec![R, C] }
}

/// What an argument with item shape `item` must look like, for messages.
fn expected_text(item: &[usize], allow_batch: bool) -> String {
    let single = shape_text(item);
    if allow_batch {
        let mut batch: Vec<String> = vec!["N".to_owned()];
        batch.extend(item.iter().map(ToString::to_string));
        format!("{single} or {}", shape_text(&batch))
    } else {
        single
    }
}

/// Checks `obj` and copies its data out: the flat row-major values and `N`
/// if it had the leading batch axis.
fn read_raw(
    name: &str,
    obj: &Bound<'_, PyAny>,
    item: &[usize],
    allow_batch: bool,
) -> PyResult<(Vec<f64>, Option<usize>)> {
    let py = obj.py();
    let expected = expected_text(item, allow_batch);
    let Ok(array) = obj.cast::<PyUntypedArray>() else {
        let type_name = obj.get_type().qualname()?;
        return Err(PyTypeError::new_err(format!(
            "{name} must be a numpy.ndarray of float64 with shape {expected}, got {type_name} \
             (use numpy.asarray({name}, dtype=numpy.float64))"
        )));
    };
    let dtype = array.dtype();
    if !dtype.is_equiv_to(&numpy::dtype::<f64>(py)) {
        return Err(PyTypeError::new_err(format!(
            "{name} must have dtype float64 (native byte order), got {dtype} \
             (use {name}.astype(numpy.float64))"
        )));
    }
    let shape = array.shape();
    let batch = if shape == item {
        None
    } else if allow_batch && shape.len() == item.len() + 1 && shape.get(1..) == Some(item) {
        shape.first().copied()
    } else {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape {expected}, got {}",
            shape_text(shape)
        )));
    };
    if !array.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{name} must be C-contiguous (use numpy.ascontiguousarray({name}))"
        )));
    }
    if !array.is_aligned() {
        return Err(PyValueError::new_err(format!(
            "{name} must be aligned in memory (use {name}.copy())"
        )));
    }
    let typed = array.cast::<PyArrayDyn<f64>>()?;
    let view = typed
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name} cannot be read: {e}")))?;
    let data = view
        .as_slice()
        .map_err(|e| PyValueError::new_err(format!("{name} cannot be read: {e}")))?
        .to_vec();
    Ok((data, batch))
}

fn to_items<const R: usize, const C: usize>(data: &[f64]) -> Vec<nalgebra::SMatrix<f64, R, C>> {
    data.chunks_exact(R * C)
        .map(nalgebra::SMatrix::<f64, R, C>::from_row_slice)
        .collect()
}

/// Reads an `R × C` item (`(R,)` when `C == 1`) or, vectorised, `(N, R[, C])`.
pub(crate) fn read<const R: usize, const C: usize>(
    name: &str,
    obj: &Bound<'_, PyAny>,
) -> PyResult<Batch<nalgebra::SMatrix<f64, R, C>>> {
    let (data, batch) = read_raw(name, obj, &item_shape::<R, C>(), true)?;
    Ok(Batch {
        items: to_items(&data),
        batched: batch.is_some(),
    })
}

/// Reads exactly one `R × C` item (no batch axis allowed).
pub(crate) fn read_one<const R: usize, const C: usize>(
    name: &str,
    obj: &Bound<'_, PyAny>,
) -> PyResult<nalgebra::SMatrix<f64, R, C>> {
    let (data, _) = read_raw(name, obj, &item_shape::<R, C>(), false)?;
    Ok(nalgebra::SMatrix::<f64, R, C>::from_row_slice(&data))
}

/// Reads a second argument that must have the same batch shape as the
/// first (`like`, named `like_name`): one item if that was single, `N` if
/// it had `N` rows.
pub(crate) fn read_like<const R: usize, const C: usize, T>(
    name: &str,
    obj: &Bound<'_, PyAny>,
    like_name: &str,
    like: &Batch<T>,
) -> PyResult<Batch<nalgebra::SMatrix<f64, R, C>>> {
    let batch = read::<R, C>(name, obj)?;
    if batch.batched != like.batched || batch.items.len() != like.items.len() {
        let item = item_shape::<R, C>();
        let want = if like.batched {
            let mut dims = vec![like.items.len()];
            dims.extend(item);
            shape_text(&dims)
        } else {
            shape_text(&item)
        };
        return Err(PyValueError::new_err(format!(
            "{name} must have shape {want} to match {like_name}"
        )));
    }
    Ok(batch)
}

/// Reads one scalar per item of `like`: a Python float (or a 0-d float64
/// array) for a single call, a float64 array of shape `(N,)` for a
/// vectorised one.
pub(crate) fn read_scalars<T>(
    name: &str,
    obj: &Bound<'_, PyAny>,
    like_name: &str,
    like: &Batch<T>,
) -> PyResult<Vec<f64>> {
    if !like.batched {
        if obj.cast::<PyUntypedArray>().is_ok() {
            let (data, _) = read_raw(name, obj, &[], false)?;
            return Ok(data);
        }
        return obj.extract::<f64>().map(|v| vec![v]).map_err(|_| {
            PyTypeError::new_err(format!(
                "{name} must be a float for a single {like_name}, got {}",
                obj.get_type()
                    .qualname()
                    .map_or_else(|_| "?".to_owned(), |n| n.to_string())
            ))
        });
    }
    let (data, _) = read_raw(name, obj, &[like.items.len()], false)?;
    Ok(data)
}

/// A fresh float64 array of `shape` holding `data` (row-major).
fn new_array<'py>(
    py: Python<'py>,
    shape: Vec<usize>,
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    ArrayD::from_shape_vec(IxDyn(&shape), data)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| PmechError::new_err(format!("internal error in pm-py (a bug): {e}")))
}

/// `items` as an array of shape `(R[, C])`, or `(N, R[, C])` if `batched`.
pub(crate) fn write<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    batched: bool,
    items: &[nalgebra::SMatrix<f64, R, C>],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let mut shape = item_shape::<R, C>();
    if batched {
        shape.insert(0, items.len());
    }
    let mut data = Vec::with_capacity(items.len() * R * C);
    for m in items {
        // nalgebra stores column-major; the transpose's storage is row-major.
        data.extend_from_slice(m.transpose().as_slice());
    }
    new_array(py, shape, data)
}

/// One scalar per item: a Python float for a single call, a `(N,)` array
/// for a vectorised one.
pub(crate) fn write_scalars<'py>(
    py: Python<'py>,
    batched: bool,
    values: Vec<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    match (batched, values.as_slice()) {
        (false, [one]) => Ok(pyo3::types::PyFloat::new(py, *one).into_any()),
        _ => {
            let n = values.len();
            Ok(new_array(py, vec![n], values)?.into_any())
        }
    }
}

/// One integer per item: a Python int for a single call, an int64 `(N,)`
/// array for a vectorised one.
pub(crate) fn write_counts<'py>(
    py: Python<'py>,
    batched: bool,
    values: Vec<i64>,
) -> PyResult<Bound<'py, PyAny>> {
    match (batched, values.as_slice()) {
        (false, [one]) => Ok(one.into_pyobject(py)?.into_any()),
        _ => Ok(numpy::PyArray1::from_vec(py, values).into_any()),
    }
}

/// `Class(field=repr, ...)` for the result classes' `__repr__`.
pub(crate) fn repr_fields(class: &str, fields: &[(&str, &Bound<'_, PyAny>)]) -> PyResult<String> {
    let parts = fields
        .iter()
        .map(|(name, value)| Ok(format!("{name}={}", value.repr()?)))
        .collect::<PyResult<Vec<String>>>()?;
    Ok(format!("{class}({})", parts.join(", ")))
}
