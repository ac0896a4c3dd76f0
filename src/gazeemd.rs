//! Python binding of GazeEMD's fast paths: the fused per-sample radial EMD
//! (`emd_core::radial`), the batched hypothetic gaze of one frame's boxes
//! (`emd_core::hypotheses`) and numpy's SeedSequence words (`emd_core::seed_sequence`).
//!
//! The per-sample call is a few microseconds of work: it keeps the GIL (releasing it costs
//! ~0.2 µs and, in a live loop with other Python threads, possibly a wait for it to come back)
//! unless the window and the objects are large.

use emd_core::hypotheses::{
    hypothetic_gaze_batch as batch_core, Crop, HypothesisWorkspace, PatchResult, RawImage,
};
use emd_core::radial::{RadialEmd as Core, RadialWorkspace};
use numpy::prelude::*;
use numpy::PyArray3;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::arrays::{self, Layout};
use crate::errors::{no_panic, to_py};

/// Point-object pairs above which `RadialEmd.distances` releases the GIL (~0.1 ms of work).
const DETACH_PAIRS: usize = 1 << 14;

thread_local! {
    static RADIAL_WS: std::cell::RefCell<RadialWorkspace> = std::cell::RefCell::new(RadialWorkspace::new());
    static HYP_WS: std::cell::RefCell<HypothesisWorkspace> = std::cell::RefCell::new(HypothesisWorkspace::new());
}

/// The hypotheses of N objects for GazeEMD's radial EMD, ready for per-sample distances.
/// centres (N, 2) box centres (x, y); scales (N,) positive divisors of the distances (box
/// diagonals, or 1 for pixels); h_pos (N, k) each object's hypothetic bin centres
/// ``(floor(r / scale / bin_width) + 0.5) · bin_width``; all float64. ValueError for mismatched
/// shapes, non-finite values, a scale or bin width that is not positive.
#[pyclass(frozen, module = "gazeintent._core")]
pub struct RadialEmd {
    inner: Core,
}

#[pymethods]
impl RadialEmd {
    #[new]
    #[pyo3(signature = (centres, scales, h_pos, bin_width))]
    fn new(
        centres: &Bound<'_, PyAny>,
        scales: &Bound<'_, PyAny>,
        h_pos: &Bound<'_, PyAny>,
        bin_width: f64,
    ) -> PyResult<Self> {
        let centres = arrays::array::<f64>(centres, "centres", Layout::Packed, "")?;
        let scales = arrays::array::<f64>(scales, "scales", Layout::Packed, "")?;
        let h_pos = arrays::array::<f64>(h_pos, "h_pos", Layout::Packed, "")?;
        if scales.ndim() != 1 {
            return Err(PyValueError::new_err(format!(
                "scales: shape {:?}, expected (N,)",
                scales.shape
            )));
        }
        let n = scales.shape[0];
        if centres.shape != [n, 2] {
            return Err(PyValueError::new_err(format!(
                "centres: shape {:?}, expected ({n}, 2)",
                centres.shape
            )));
        }
        if h_pos.ndim() != 2 || h_pos.shape[0] != n {
            return Err(PyValueError::new_err(format!(
                "h_pos: shape {:?}, expected ({n}, k)",
                h_pos.shape
            )));
        }
        let inner =
            Core::new(centres.data(), scales.data(), h_pos.data(), bin_width).map_err(to_py)?;
        Ok(Self { inner })
    }

    /// Number of objects.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// The radial EMD of the gaze window ``points`` (n, 2) float64, n ≥ 1, to every object, as
    /// a list of N floats, bit-for-bit the per-object computation of ``gazeintent.method.intent``.
    #[pyo3(signature = (points))]
    fn distances(&self, py: Python<'_>, points: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        let points = arrays::array::<f64>(points, "points", Layout::Packed, "")?;
        if points.ndim() != 2 || points.shape[1] != 2 {
            return Err(PyValueError::new_err(format!(
                "points: shape {:?}, expected (n, 2)",
                points.shape
            )));
        }
        let p: &[f64] = points.data();
        let mut out = vec![0.0; self.inner.len()];
        let work = |out: &mut [f64]| {
            RADIAL_WS.with(|ws| match ws.try_borrow_mut() {
                Ok(mut ws) => self.inner.distances(p, &mut ws, out),
                Err(_) => self.inner.distances(p, &mut RadialWorkspace::new(), out),
            })
        };
        if (p.len() / 2) * self.inner.len() > DETACH_PAIRS {
            py.detach(|| no_panic("RadialEmd.distances", || work(&mut out)))?
                .map_err(to_py)?;
        } else {
            no_panic("RadialEmd.distances", || work(&mut out))?.map_err(to_py)?;
        }
        Ok(out)
    }
}

/// The hypothetic gaze of several boxes of one frame:
/// ``sample_hypothetic_gaze(saliency_vsf(frame[y0:y1, x0:x1]), min(l, pixels), k, seed)`` for
/// every crop ``(x0, y0, x1, y1)`` of ``crops`` with its ``seeds[i]``, in one call with the GIL
/// released once. frame: H×W or H×W×3 uint8 (rows read in place when pixels are packed).
/// Returns ``(points, drawn)``: points (N, k, 2) float64 (x, y) within each patch, and per crop
/// whether points were drawn — False for a flat patch (no salient part: all saliency values
/// equal), whose rows are zeros. ValueError for a crop that is empty or leaves the frame, and
/// the two kernels' errors (e.g. k larger than a patch's pixel count).
#[pyfunction]
#[pyo3(signature = (frame, crops, l, k, seeds))]
fn hypothetic_gaze_batch<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyAny>,
    crops: Vec<(usize, usize, usize, usize)>,
    l: usize,
    k: usize,
    seeds: Vec<u64>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, Vec<bool>)> {
    // A frame is read in place when its rows are packed (a crop view too), as saliency_vsf does.
    let frame = arrays::array::<u8>(frame, "frame", Layout::Rows, "")?;
    let shape = frame.shape.clone();
    let ch = match shape.len() {
        2 => 1,
        3 if shape[2] == 3 => 3,
        _ => {
            return Err(PyValueError::new_err(format!(
                "frame: must be H×W or H×W×3, got shape {shape:?}"
            )))
        }
    };
    let (h, w) = (shape[0], shape[1]);
    if h == 0 || w == 0 || k == 0 || l == 0 {
        return Err(PyValueError::new_err(format!(
            "frame {shape:?}, l = {l}, k = {k}: all must be non-empty / ≥ 1"
        )));
    }
    let (data, row_stride) = (frame.data(), frame.row_stride());
    let img = RawImage {
        data,
        height: h,
        width: w,
        channels: ch,
        row_stride,
    };
    let crops: Vec<Crop> = crops
        .into_iter()
        .map(|(x0, y0, x1, y1)| Crop { x0, y0, x1, y1 })
        .collect();
    let mut points = vec![0.0f64; crops.len() * k * 2];
    let res = py
        .detach(|| {
            no_panic("hypothetic_gaze_batch", || {
                HYP_WS.with(|ws| match ws.try_borrow_mut() {
                    Ok(mut ws) => batch_core(&img, &crops, l, k, &seeds, &mut points, &mut ws),
                    Err(_) => batch_core(
                        &img,
                        &crops,
                        l,
                        k,
                        &seeds,
                        &mut points,
                        &mut HypothesisWorkspace::new(),
                    ),
                })
            })
        })?
        .map_err(to_py)?;
    let n = crops.len();
    let arr = numpy::ndarray::Array3::from_shape_vec((n, k, 2), points).map_err(|e| {
        PyValueError::new_err(format!("internal error in hypothetic_gaze_batch: {e}"))
    })?;
    Ok((
        arr.into_pyarray(py),
        res.into_iter().map(|r| r == PatchResult::Drawn).collect(),
    ))
}

/// The words of numpy's seed sequence:
/// ``numpy.random.SeedSequence(entropy).generate_state(n_words).tolist()`` (32-bit words) for
/// a sequence of non-negative integers below 2**128 (OverflowError beyond: use numpy).
#[pyfunction]
#[pyo3(signature = (entropy, n_words = 1))]
fn seed_sequence_state(entropy: Vec<u128>, n_words: usize) -> Vec<u32> {
    emd_core::seed_sequence::seed_sequence_state(
        &emd_core::seed_sequence::entropy_words(&entropy),
        n_words,
    )
}

/// Add `RadialEmd`, `hypothetic_gaze_batch` and `seed_sequence_state` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RadialEmd>()?;
    m.add_function(wrap_pyfunction!(hypothetic_gaze_batch, m)?)?;
    m.add_function(wrap_pyfunction!(seed_sequence_state, m)?)?;
    Ok(())
}
