//! Numpy inputs of every kernel, read by one rule.
//!
//! 1. **What is an array**: a `numpy.ndarray` as it is; anything else (a list, a tuple, a
//!    scalar) through `numpy.asarray`, so a kernel accepts what numpy accepts. `None` is refused.
//! 2. **dtype**: the kernel's own dtype (uint8 image, float32 saliency map, float64 for the EMD
//!    family) is read as it is. Another dtype is converted only when numpy casts it to the
//!    kernel's *safely* (`numpy.can_cast(from, to, "safe")`: int32 or float32 → float64, float16
//!    → float32), because a lossy cast would change the result without a word: a float64 map
//!    rounded to float32 reorders near-ties of the ranking, a float or int64 image cast to uint8
//!    wraps. bool is never converted (a mask passed as weights or pixels is a mistake). Any other
//!    dtype is a `TypeError` naming the argument, its dtype and the expected one.
//! 3. **Layout**: an aligned C-contiguous array of the kernel's dtype is read in place, without a
//!    copy (read-only arrays too: the kernels never write their inputs). Every other layout
//!    (Fortran order, strided or reversed views, unaligned fields of a structured array) is copied
//!    once into C order by numpy (`numpy.array(a, dtype, order="C")`), so Rust only ever reads
//!    aligned, packed rows in raster order. (Reading a Fortran-order or unaligned array's memory as if it
//!    were C order is how inputs used to give silently wrong results.) [`Layout::Rows`] reads
//!    one more layout in place: packed rows at any positive row stride, i.e. a crop
//!    `frame[y0:y1, x0:x1]`, for the kernels that take a row stride.
//!
//! All of this runs with the GIL held (it may call numpy); the kernels then run without it on
//! the slices [`Input::data`] returns.

use numpy::prelude::*;
use numpy::{Element, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArray};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Which memory layouts a kernel reads in place (all others are copied into C order first).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Aligned and C-contiguous.
    Packed,
    /// Aligned rows, each C-packed, at any positive stride between rows (a crop of a packed
    /// array); [`Input::row_stride`] gives that stride.
    Rows,
}

/// An input array of element type `T`, borrowed from numpy (the caller's array, or numpy's C-order
/// copy of it), ready to be read as a slice.
pub struct Input<'py, T: Element> {
    // Holds numpy's shared borrow of the memory `data` points into, and keeps the array alive.
    view: PyReadonlyArrayDyn<'py, T>,
    /// The array's shape.
    pub shape: Vec<usize>,
    // Elements from the first element to one past the last (rows × stride, minus the last gap).
    span: usize,
    row_stride: usize,
}

impl<T: Element> Input<'_, T> {
    /// The elements in raster order; with [`Layout::Rows`], row `r` starts at
    /// `r * row_stride()` and the gaps between rows belong to the caller's larger array.
    pub fn data(&self) -> &[T] {
        if self.span == 0 {
            return &[];
        }
        // SAFETY: `array` checked that the memory is aligned for T and that every axis but the
        // first is C-packed with the first at a positive stride, so the `span` elements from the
        // first element's pointer lie inside the array's buffer; `view` is numpy's shared borrow
        // of that buffer, so no Rust code writes it while the slice lives.
        unsafe { std::slice::from_raw_parts(self.view.data(), self.span) }
    }

    /// Number of dimensions.
    pub fn ndim(&self) -> usize {
        self.shape.len()
    }

    /// Elements between the starts of consecutive rows (first axis); the row length itself
    /// unless [`Layout::Rows`] kept a crop in place.
    pub fn row_stride(&self) -> usize {
        self.row_stride
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// For an aligned array whose strides are whole elements, every axis but the first C-packed and
/// the first at a positive stride (or of length ≤ 1): `(span, row_stride)` in elements.
fn rows_layout(arr: &Bound<'_, PyUntypedArray>, itemsize: usize) -> Option<(usize, usize)> {
    if !arr.is_aligned() {
        return None;
    }
    let (shape, strides) = (arr.shape(), arr.strides());
    if shape.is_empty() {
        return Some((1, 1));
    }
    if shape.contains(&0) {
        return Some((0, 0));
    }
    let mut packed = 1usize; // elements per row so far, innermost axis first
    for d in (1..shape.len()).rev() {
        if shape[d] != 1 && strides[d] != (packed * itemsize) as isize {
            return None;
        }
        packed *= shape[d];
    }
    let rows = shape[0];
    if rows == 1 {
        return Some((packed, packed));
    }
    let s0 = usize::try_from(strides[0]).ok()?;
    if s0 % itemsize != 0 || s0 / itemsize < packed {
        return None;
    }
    let stride = s0 / itemsize;
    Some(((rows - 1) * stride + packed, stride))
}

/// numpy's own C-order, aligned copy of `arr` with dtype `dtype` (`numpy.array(arr, dtype,
/// order="C")`: unlike `ascontiguousarray` it keeps 0-d arrays 0-d and always aligns).
fn c_order_copy<'py>(
    arr: &Bound<'py, PyUntypedArray>,
    dtype: &Bound<'py, numpy::PyArrayDescr>,
) -> PyResult<Bound<'py, PyUntypedArray>> {
    let py = arr.py();
    let kw = PyDict::new(py);
    kw.set_item("dtype", dtype)?;
    kw.set_item("order", "C")?;
    Ok(py
        .import("numpy")?
        .getattr("array")?
        .call((arr,), Some(&kw))?
        .cast_into::<PyUntypedArray>()?)
}

/// `obj` as an input of dtype `T` by the module's rule; `hint` is appended to a dtype error
/// (e.g. how to convert).
pub fn array<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    layout: Layout,
    hint: &str,
) -> PyResult<Input<'py, T>> {
    let py = obj.py();
    if obj.is_none() {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected an array, got None"
        )));
    }
    let (arr, converted_from) = match obj.cast::<PyUntypedArray>() {
        Ok(a) => (a.clone(), None),
        Err(_) => {
            let a = py
                .import("numpy")?
                .call_method1("asarray", (obj,))
                .map_err(|e| {
                    PyTypeError::new_err(format!(
                        "{name}: a {} cannot be converted to an array ({e})",
                        type_name(obj)
                    ))
                })?;
            let a = a.cast_into::<PyUntypedArray>().map_err(|_| {
                PyTypeError::new_err(format!("{name}: numpy.asarray did not give an array"))
            })?;
            (a, Some(type_name(obj)))
        }
    };
    let want = numpy::dtype::<T>(py);
    let got = arr.dtype();
    let arr = if got.is_equiv_to(&want) {
        let in_place = match layout {
            Layout::Packed => arr.is_aligned() && arr.is_c_contiguous(),
            Layout::Rows => rows_layout(&arr, want.itemsize()).is_some(),
        };
        if in_place {
            arr
        } else {
            c_order_copy(&arr, &want)?
        }
    } else {
        let safe = got.kind() != b'b'
            && py
                .import("numpy")?
                .call_method1("can_cast", (&got, &want, "safe"))?
                .is_truthy()?;
        if !safe {
            let source = match converted_from {
                Some(ty) => format!("a {ty} that numpy.asarray makes dtype {got}"),
                None => format!("dtype {got}"),
            };
            return Err(PyTypeError::new_err(format!(
                "{name}: expected dtype {want}, got {source}{hint}"
            )));
        }
        c_order_copy(&arr, &want)?
    };
    let (span, row_stride) = rows_layout(&arr, want.itemsize()).ok_or_else(|| {
        // numpy's C-order copy is packed and aligned; say so if that ever fails.
        PyValueError::new_err(format!(
            "{name}: internal error: array of shape {:?} is not packed after conversion",
            arr.shape()
        ))
    })?;
    let shape = arr.shape().to_vec();
    let typed = arr
        .cast_into::<PyArrayDyn<T>>()
        .map_err(|e| PyTypeError::new_err(format!("{name}: {e}")))?;
    let view = typed
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name}: cannot be read ({e})")))?;
    Ok(Input {
        view,
        shape,
        span,
        row_stride,
    })
}
