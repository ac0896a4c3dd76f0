//! Python binding of the saliency kernels: `saliency_vsf` and `sample_hypothetic_gaze`.
//!
//! Only conversion lives here: the arrays are converted by the rule of [`crate::arrays`] (the
//! image: uint8, read in place when C-contiguous or a crop of such an array; the map: float32,
//! or a dtype numpy casts to it safely), then ndim and shape are checked, the GIL is released
//! around the kernel, and errors become `TypeError`/`ValueError` naming the argument.

use emd_core::saliency::{saliency_vsf_into, ImageView, VsfOptions};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyOverflowError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBool;

use crate::arrays::{self, Layout};
use crate::errors::{no_panic, to_py};

/// Registers `saliency_vsf` and `sample_hypothetic_gaze` on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(saliency_vsf, m)?)?;
    m.add_function(wrap_pyfunction!(sample_hypothetic_gaze, m)?)?;
    Ok(())
}

/// A Python integer argument (anything with `__index__`, e.g. numpy integers) as i128:
/// `TypeError` if it is not an integer (bools and floats are refused), `ValueError` if it does
/// not fit.
fn int_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<i128> {
    let type_error = || {
        let ty = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        PyTypeError::new_err(format!("{name}: expected an int, got {ty}"))
    };
    if obj.is_instance_of::<PyBool>() {
        return Err(type_error());
    }
    match obj.extract::<i128>() {
        Ok(v) => Ok(v),
        Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => Err(PyValueError::new_err(
            format!("{name}: integer out of range"),
        )),
        Err(_) => Err(type_error()),
    }
}

/// A positive count argument (`l`, `k`, `threads`).
fn count_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<usize> {
    let v = int_arg(obj, name)?;
    if v < 1 {
        return Err(PyValueError::new_err(format!(
            "{name}: must be at least 1, got {v}"
        )));
    }
    usize::try_from(v).map_err(|_| PyValueError::new_err(format!("{name}: {v} is too large")))
}

/// VSF saliency map of an 8-bit image, bit-identical to OpenCV.
///
/// Montabone & Soto's fine-grained (VSF) centre-surround saliency on an integral image, equal
/// pixel for pixel to ``cv2.saliency.StaticSaliencyFineGrained_create().computeSaliency(image)``
/// (opencv-contrib 5.1): BGR→gray, two 3×3 Gaussian blurs, on/off centre-surround differences
/// at six surround sizes (12, 24, 48, 28, 56, 112 pixels half-width), each normalised, summed.
///
/// Args:
///     image: ``H×W`` uint8 (gray) or ``H×W×3`` uint8 (BGR, OpenCV's channel order). A
///         C-contiguous array or a crop view of one (``frame[y0:y1, x0:x1]``) is read in place;
///         other layouts (negative or non-unit pixel strides) are copied first.
///     threads: at most this many worker threads (≥ 1, default 1); each gets at least 64 Ki
///         pixels, so small images run on one. The result does not depend on it.
///
/// Returns:
///     ``H×W`` float32 in [0, 1], in steps of 1/255. A flat image (no contrast anywhere, where
///     OpenCV divides 0 by 0) gives all zeros, as OpenCV's x86 build does.
///
/// Raises:
///     TypeError: ``image`` is not uint8 (lists go through ``numpy.asarray`` first);
///         ``threads`` is not an int.
///     ValueError: wrong ndim, a third axis that is not 3, an empty image, ``threads < 1``.
///
/// The GIL is released while the map is computed.
#[pyfunction]
// `threads` is taken as any object so that bools, floats and out-of-range ints get the same
// TypeError/ValueError as the other integer arguments; its Python default is 1, which the
// text signature states (pyo3 would show the Rust-side None).
#[pyo3(signature = (image, threads = None), text_signature = "(image, threads=1)")]
fn saliency_vsf<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    threads: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let threads = match threads {
        Some(t) => count_arg(t, "threads")?,
        None => 1,
    };
    // A crop view (packed pixels, rows at a larger stride) is read in place: the kernel takes
    // a row stride.
    let arr = arrays::array::<u8>(image, "image", Layout::Rows, "")?;
    let shape = arr.shape.clone();
    let channels = match shape.len() {
        2 => 1,
        3 if shape[2] == 3 => 3,
        3 => {
            return Err(PyValueError::new_err(format!(
                "image: a 3-D image must be H×W×3 (BGR), got shape {shape:?}"
            )))
        }
        n => {
            return Err(PyValueError::new_err(format!(
                "image: must be 2-D (H×W gray) or 3-D (H×W×3 BGR), got {n}-D shape {shape:?}"
            )))
        }
    };
    let (h, w) = (shape[0], shape[1]);
    if h == 0 || w == 0 {
        return Err(PyValueError::new_err(format!(
            "image: is empty (shape {shape:?}); it needs at least one pixel"
        )));
    }
    let (data, row_stride) = (arr.data(), arr.row_stride());
    let img = ImageView::new(data, h, w, channels, row_stride).map_err(to_py)?;
    // The kernel writes straight into the numpy array: no zero-filled buffer first (a 640×480
    // map is 1.2 MB, whose zeroing costs ~20 µs) and no copy afterwards.
    // SAFETY: a new C-contiguous H×W array; its elements are uninitialised until the kernel
    // has written all of them (stage 3 writes every pixel before stage 4 reads it), and it is
    // returned to Python only if the kernel succeeded.
    let out = unsafe { PyArray2::<f32>::new(py, [h, w], false) };
    {
        // SAFETY: the array was created above and no other reference to its data exists.
        let buf: &mut [f32] = unsafe { out.as_slice_mut() }
            .map_err(|e| PyRuntimeError::new_err(format!("internal error in saliency_vsf: {e}")))?;
        let opts = VsfOptions {
            threads,
            ..VsfOptions::default()
        };
        py.detach(|| no_panic("saliency_vsf", || saliency_vsf_into(&img, opts, buf)))?
            .map_err(to_py)?;
    }
    Ok(out)
}

/// Hypothetic gaze points drawn from a saliency map.
///
/// The pixels are ranked by saliency, most salient first (ties broken by raster order, so the
/// result is deterministic); the top ``l`` are kept; each of the ``k`` draws picks rank
/// ``min(floor(|z|·l/3), l−1)`` with ``z ~ N(0, 1)``, so the most salient pixels are the likeliest.
/// The random numbers come from xoshiro256** seeded by SplitMix64 with Marsaglia's polar
/// method: the same ``seed`` gives the same points on every platform.
///
/// Args:
///     saliency: ``H×W`` float32 map (e.g. from :func:`saliency_vsf`), all values finite.
///     l: how many of the most salient pixels to draw from, ``1 ≤ l ≤ H·W``.
///     k: how many points to draw, ``k ≥ 1`` (drawn with replacement, so ``k`` may exceed ``l``).
///     seed: any integer in ``[0, 2**64)``.
///
/// Returns:
///     ``(k, 2)`` float64 array of ``(x, y)`` = (column, row) pixel coordinates (pixel centres
///     at integers).
///
/// Raises:
///     TypeError: ``saliency`` is neither float32 nor a dtype numpy casts to it safely
///         (float16, (u)int8, (u)int16); ``l``/``k``/``seed`` not ints.
///     ValueError: not 2-D, empty, a NaN/inf value, ``k < 1``, ``l < 1``, ``l > H·W``,
///         seed out of range.
///
/// The GIL is released while the points are drawn.
#[pyfunction]
#[pyo3(signature = (saliency, l, k, seed))]
fn sample_hypothetic_gaze<'py>(
    py: Python<'py>,
    saliency: &Bound<'py, PyAny>,
    l: &Bound<'py, PyAny>,
    k: &Bound<'py, PyAny>,
    seed: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let arr = arrays::array::<f32>(
        saliency,
        "saliency",
        Layout::Packed,
        " (convert with .astype(numpy.float32))",
    )?;
    let shape = arr.shape.clone();
    if shape.len() != 2 {
        return Err(PyValueError::new_err(format!(
            "saliency: must be 2-D (H×W), got {}-D shape {shape:?}",
            shape.len()
        )));
    }
    let (h, w) = (shape[0], shape[1]);
    if h == 0 || w == 0 {
        return Err(PyValueError::new_err(format!(
            "saliency: is empty (shape {shape:?})"
        )));
    }
    let l = count_arg(l, "l")?;
    let k = count_arg(k, "k")?;
    let seed_v = int_arg(seed, "seed")?;
    let seed = u64::try_from(seed_v)
        .map_err(|_| PyValueError::new_err(format!("seed: must be in [0, 2**64), got {seed_v}")))?;
    let values = arr.data();
    let pts = py
        .detach(|| {
            no_panic("sample_hypothetic_gaze", || {
                emd_core::sampling::sample_hypothetic_gaze(values, h, w, l, k, seed)
            })
        })?
        .map_err(to_py)?;
    let flat: Vec<f64> = pts.iter().flat_map(|p| [p[0], p[1]]).collect();
    let out = Array2::from_shape_vec((pts.len(), 2), flat).map_err(|e| {
        PyRuntimeError::new_err(format!("internal error in sample_hypothetic_gaze: {e}"))
    })?;
    Ok(out.into_pyarray(py))
}
