//! Python binding of signatures, EMD and the histogram divergences.
//!
//! Inputs are float64, converted by the rule of [`crate::arrays`]: aligned C-contiguous float64
//! arrays are read in place, other layouts copied once, Python sequences and the dtypes numpy
//! casts safely to float64 (integers, float16/float32) converted; bool, complex, object and string
//! dtypes are a `TypeError`.
//! All numeric work runs with the GIL released; a Rust panic (a bug) is turned into
//! `KernelPanicError` instead of reaching Python.

use emd_core::divergence;
use emd_core::emd::{Exact1d, Ground, Solver};
use emd_core::signature as sig;
use numpy::prelude::*;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::arrays::{self, Input, Layout};
use crate::errors::{no_panic, to_py};

thread_local! {
    /// Per-thread workspace of `emd` (buffers stay allocated between calls).
    static SOLVER: std::cell::RefCell<Solver> = std::cell::RefCell::new(Solver::new());
}

/// A float64 input (see [`crate::arrays`] for the rule).
type Arr<'py> = Input<'py, f64>;

/// `obj` as a float64 input, read in place when it is an aligned C-contiguous float64 array.
fn to_f64<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arr<'py>> {
    arrays::array(
        obj,
        name,
        Layout::Packed,
        " (float64; integer and float16/float32 arrays are converted)",
    )
}

/// Run `f` without the GIL, mapping core errors to Python and a panic to `KernelPanicError`.
fn run<T: Send, F: Send + FnOnce() -> emd_core::Result<T>>(py: Python<'_>, f: F) -> PyResult<T> {
    py.detach(|| no_panic("the EMD kernel", f))?.map_err(to_py)
}

fn need_ndim(a: &Arr<'_>, name: &str, allowed: &[usize]) -> PyResult<()> {
    if allowed.contains(&a.ndim()) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name}: expected ndim in {allowed:?}, got shape {:?}",
            a.shape
        )))
    }
}

/// Positions `(n,)` or `(n, d)` matching `n` weights; returns the dimension d.
fn pos_dim(pos: &Arr<'_>, pname: &str, n: usize, wname: &str) -> PyResult<usize> {
    need_ndim(pos, pname, &[1, 2])?;
    if pos.shape[0] != n {
        return Err(PyValueError::new_err(format!(
            "{pname}: has {} entries but {wname} has {n} (shape mismatch)",
            pos.shape[0]
        )));
    }
    Ok(if pos.ndim() == 1 { 1 } else { pos.shape[1] })
}

/// Signature (non-empty bins as (position, weight)) of 1-D values or 2-D points.
///
/// values: shape (n,) → histogram with bins ``[origin + i·w, origin + (i+1)·w)``; returns
/// ``(centres (k,), weights (k,))`` of the k non-empty bins in increasing order.
/// values: shape (n, 2) → square grid cells of size ``bin_width`` with origin (origin, origin);
/// returns ``(cell centres (k, 2), weights (k,))`` in row-major (x-cell, y-cell) order.
/// ``bin_width=None`` keeps the raw points (any (n,) or (n, d)) with unit weights.
/// Weights are counts, or fractions summing to 1 when ``normalize=True``.
/// Raises ValueError for empty input, NaN/inf values, or bin_width <= 0.
#[pyfunction]
#[pyo3(signature = (values, bin_width, origin = 0.0, *, normalize = false))]
fn signature<'py>(
    py: Python<'py>,
    values: &Bound<'py, PyAny>,
    bin_width: Option<f64>,
    origin: f64,
    normalize: bool,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyArray1<f64>>)> {
    let v = to_f64(values, "values")?;
    need_ndim(&v, "values", &[1, 2])?;
    let dim = if v.ndim() == 1 { 1 } else { v.shape[1] };
    if v.data().is_empty() {
        return Err(PyValueError::new_err(format!(
            "values: is empty (shape {:?})",
            v.shape
        )));
    }
    let data = v.data();
    let out = match bin_width {
        None => run(py, || sig::signature_points(data, dim, normalize))?,
        Some(w) if dim == 1 => run(py, || sig::signature_1d(data, w, origin, normalize))?,
        Some(w) if dim == 2 => run(py, || sig::signature_2d(data, w, origin, normalize))?,
        Some(_) => {
            return Err(PyValueError::new_err(format!("values: binning supports shape (n,) or (n, 2), got {:?} (use bin_width=None for raw points)", v.shape)))
        }
    };
    let k = out.weights.len();
    let pos: Bound<'py, PyAny> = if v.ndim() == 1 {
        PyArray1::from_vec(py, out.positions).into_any()
    } else {
        PyArray1::from_vec(py, out.positions)
            .reshape([k, dim])?
            .into_any()
    };
    Ok((pos, PyArray1::from_vec(py, out.weights)))
}

/// Earth Mover's Distance by the transportation simplex (exact LP optimum, float64).
///
/// pos_a (m,) or (m, d), w_a (m,); pos_b (n,) or (n, d), w_b (n,). The ground distance is
/// |x − y| in 1-D and Euclidean in d dimensions; or pass ``cost`` (m, n) (then pos_a/pos_b
/// may be None and are ignored). Unequal total masses: partial matching of the total flow
/// min(Σw_a, Σw_b) (Rubner et al. 2000), the work divided by that total flow. Zero weights are
/// ignored. With ``return_flow=True`` returns ``(distance, flow)`` where flow is (m, n) in the
/// original indexing. Raises ValueError for bad shapes, NaN/inf, negative weights, all-zero
/// signatures or total masses differing by more than a factor 1e6 (not resolvable in float64),
/// TypeError for unsupported dtypes, NotOptimalError (a RuntimeError) if optimality could not
/// be proven.
#[pyfunction]
#[pyo3(signature = (pos_a, w_a, pos_b, w_b, *, cost = None, return_flow = false))]
fn emd<'py>(
    py: Python<'py>,
    pos_a: &Bound<'py, PyAny>,
    w_a: &Bound<'py, PyAny>,
    pos_b: &Bound<'py, PyAny>,
    w_b: &Bound<'py, PyAny>,
    cost: Option<&Bound<'py, PyAny>>,
    return_flow: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let wa = to_f64(w_a, "w_a")?;
    let wb = to_f64(w_b, "w_b")?;
    need_ndim(&wa, "w_a", &[1])?;
    need_ndim(&wb, "w_b", &[1])?;
    let (m, n) = (wa.shape[0], wb.shape[0]);
    // Convert and check every argument first (this may run Python code), then solve in this
    // thread's reused workspace: a fresh Solver per call would allocate and zero its buffers.
    let ca = match cost {
        Some(c) => {
            let c = to_f64(c, "cost")?;
            need_ndim(&c, "cost", &[2])?;
            if c.shape != [m, n] {
                return Err(PyValueError::new_err(format!(
                    "cost: shape {:?} does not match (len(w_a), len(w_b)) = ({m}, {n})",
                    c.shape
                )));
            }
            Some(c)
        }
        None => None,
    };
    let pts = if ca.is_none() {
        let pa = to_f64(pos_a, "pos_a")?;
        let pb = to_f64(pos_b, "pos_b")?;
        let da = pos_dim(&pa, "pos_a", m, "w_a")?;
        let db = pos_dim(&pb, "pos_b", n, "w_b")?;
        if da != db {
            return Err(PyValueError::new_err(format!(
                "pos_b: dimension {db} differs from pos_a's {da}"
            )));
        }
        Some((pa, pb, da))
    } else {
        None
    };
    let (wad, wbd) = (wa.data(), wb.data());
    let solve = |solver: &mut Solver| -> PyResult<(f64, Option<Vec<f64>>)> {
        let d = match (&ca, &pts) {
            (Some(c), _) => {
                let cd = c.data();
                run(py, || solver.emd(wad, wbd, Ground::Cost(cd)))?
            }
            (None, Some((pa, pb, da))) => {
                let (pad, pbd, da) = (pa.data(), pb.data(), *da);
                run(py, || {
                    solver.emd(
                        wad,
                        wbd,
                        Ground::Points {
                            a: pad,
                            b: pbd,
                            dim: da,
                        },
                    )
                })?
            }
            (None, None) => unreachable!("either a cost matrix or positions were converted"),
        };
        let flow = return_flow.then(|| {
            let mut f = Vec::new();
            solver.flow_into(&mut f);
            f
        });
        Ok((d, flow))
    };
    let (d, flow) = SOLVER.with(|cell| match cell.try_borrow_mut() {
        Ok(mut solver) => solve(&mut solver),
        Err(_) => solve(&mut Solver::new()), // re-entered (cannot happen: no Python runs inside)
    })?;
    if let Some(f) = flow {
        let flow = PyArray1::from_vec(py, f).reshape([m, n])?;
        Ok(PyTuple::new(py, [d.into_pyobject(py)?.into_any(), flow.into_any()])?.into_any())
    } else {
        Ok(d.into_pyobject(py)?.into_any())
    }
}

/// Exact 1-D EMD of equal-mass signatures: ∫|F_a − F_b| dx / mass (L1 distance between the
/// cumulative weights), O((m+n) log(m+n)). pos_a (m,), w_a (m,), pos_b (n,), w_b (n,); positions
/// need not be sorted. Masses must agree to a relative 1e-9, else ValueError (use ``emd`` for
/// partial matching). Equals ``emd`` on the same input.
#[pyfunction]
#[pyo3(signature = (pos_a, w_a, pos_b, w_b))]
fn emd_1d<'py>(
    py: Python<'py>,
    pos_a: &Bound<'py, PyAny>,
    w_a: &Bound<'py, PyAny>,
    pos_b: &Bound<'py, PyAny>,
    w_b: &Bound<'py, PyAny>,
) -> PyResult<f64> {
    let (pa, wa, pb, wb) = (
        to_f64(pos_a, "pos_a")?,
        to_f64(w_a, "w_a")?,
        to_f64(pos_b, "pos_b")?,
        to_f64(w_b, "w_b")?,
    );
    for (a, name) in [(&pa, "pos_a"), (&wa, "w_a"), (&pb, "pos_b"), (&wb, "w_b")] {
        need_ndim(a, name, &[1])?;
    }
    if pa.shape != wa.shape {
        return Err(PyValueError::new_err(format!(
            "pos_a: shape {:?} does not match w_a's {:?}",
            pa.shape, wa.shape
        )));
    }
    if pb.shape != wb.shape {
        return Err(PyValueError::new_err(format!(
            "pos_b: shape {:?} does not match w_b's {:?}",
            pb.shape, wb.shape
        )));
    }
    let (a, b, c, d) = (pa.data(), wa.data(), pb.data(), wb.data());
    run(py, || Exact1d::new().emd(a, b, c, d))
}

/// Shapes of a batch: (N, m) weights with (N, m) or (N, m, d) positions. Returns (N, m, d).
fn batch_dims(
    pos: &Arr<'_>,
    w: &Arr<'_>,
    pname: &str,
    wname: &str,
) -> PyResult<(usize, usize, usize)> {
    need_ndim(w, wname, &[2])?;
    need_ndim(pos, pname, &[2, 3])?;
    if pos.shape[..2] != w.shape[..] {
        return Err(PyValueError::new_err(format!(
            "{pname}: shape {:?} does not match {wname}'s {:?}",
            pos.shape, w.shape
        )));
    }
    Ok((
        w.shape[0],
        w.shape[1],
        if pos.ndim() == 2 { 1 } else { pos.shape[2] },
    ))
}

/// The four arrays of a batch call, converted and checked against each other.
struct Batch<'py> {
    pa: Arr<'py>,
    wa: Arr<'py>,
    pb: Arr<'py>,
    wb: Arr<'py>,
    /// Pairs N (the same on both sides).
    pairs: usize,
    /// Entries per signature on side a (m) and b (n).
    m: usize,
    n: usize,
    /// Coordinates per position on side a and b.
    da: usize,
    db: usize,
}

fn batch_args<'py>(
    pos_a: &Bound<'py, PyAny>,
    w_a: &Bound<'py, PyAny>,
    pos_b: &Bound<'py, PyAny>,
    w_b: &Bound<'py, PyAny>,
) -> PyResult<Batch<'py>> {
    let (pa, wa, pb, wb) = (
        to_f64(pos_a, "pos_a")?,
        to_f64(w_a, "w_a")?,
        to_f64(pos_b, "pos_b")?,
        to_f64(w_b, "w_b")?,
    );
    let (na, m, da) = batch_dims(&pa, &wa, "pos_a", "w_a")?;
    let (nb, n, db) = batch_dims(&pb, &wb, "pos_b", "w_b")?;
    if na != nb {
        return Err(PyValueError::new_err(format!(
            "w_b: {nb} pairs but w_a has {na}"
        )));
    }
    Ok(Batch {
        pa,
        wa,
        pb,
        wb,
        pairs: na,
        m,
        n,
        da,
        db,
    })
}

fn pair_error(k: usize) -> impl Fn(emd_core::CoreError) -> emd_core::CoreError {
    move |e| match e {
        emd_core::CoreError::InvalidArgument { arg, msg } => {
            emd_core::CoreError::invalid(arg, format!("pair {k}: {msg}"))
        }
        other => other,
    }
}

/// Transportation-simplex EMD of N pairs in one call (one reused workspace, GIL released).
///
/// pos_a (N, m) or (N, m, d), w_a (N, m); pos_b (N, n) or (N, n, d), w_b (N, n). Zero weights pad
/// unused slots. Same semantics as ``emd`` per pair (always the simplex, also for 1-D equal masses;
/// see ``emd_1d_batch`` for the closed form). Returns (N,) float64.
#[pyfunction]
#[pyo3(signature = (pos_a, w_a, pos_b, w_b))]
fn emd_batch<'py>(
    py: Python<'py>,
    pos_a: &Bound<'py, PyAny>,
    w_a: &Bound<'py, PyAny>,
    pos_b: &Bound<'py, PyAny>,
    w_b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let b = batch_args(pos_a, w_a, pos_b, w_b)?;
    let (na, m, n, da, db) = (b.pairs, b.m, b.n, b.da, b.db);
    if da != db {
        return Err(PyValueError::new_err(format!(
            "pos_b: dimension {db} differs from pos_a's {da}"
        )));
    }
    let (pad, wad, pbd, wbd) = (b.pa.data(), b.wa.data(), b.pb.data(), b.wb.data());
    let out = run(py, || {
        let mut s = Solver::new();
        (0..na)
            .map(|k| {
                s.emd(
                    &wad[k * m..(k + 1) * m],
                    &wbd[k * n..(k + 1) * n],
                    Ground::Points {
                        a: &pad[k * m * da..(k + 1) * m * da],
                        b: &pbd[k * n * db..(k + 1) * n * db],
                        dim: da,
                    },
                )
                .map_err(pair_error(k))
            })
            .collect::<emd_core::Result<Vec<f64>>>()
    })?;
    Ok(PyArray1::from_vec(py, out))
}

/// Exact 1-D EMD (closed form, see ``emd_1d``) of N equal-mass pairs in one call.
/// pos_a, w_a (N, m); pos_b, w_b (N, n); zero weights pad. Returns (N,) float64.
#[pyfunction]
#[pyo3(signature = (pos_a, w_a, pos_b, w_b))]
fn emd_1d_batch<'py>(
    py: Python<'py>,
    pos_a: &Bound<'py, PyAny>,
    w_a: &Bound<'py, PyAny>,
    pos_b: &Bound<'py, PyAny>,
    w_b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let b = batch_args(pos_a, w_a, pos_b, w_b)?;
    let (na, m, n) = (b.pairs, b.m, b.n);
    if b.da != 1 || b.db != 1 {
        return Err(PyValueError::new_err(
            "pos_a/pos_b: emd_1d_batch needs 1-D positions of shape (N, m) and (N, n)",
        ));
    }
    let (pad, wad, pbd, wbd) = (b.pa.data(), b.wa.data(), b.pb.data(), b.wb.data());
    let out = run(py, || {
        let mut x = Exact1d::new();
        (0..na)
            .map(|k| {
                x.emd(
                    &pad[k * m..(k + 1) * m],
                    &wad[k * m..(k + 1) * m],
                    &pbd[k * n..(k + 1) * n],
                    &wbd[k * n..(k + 1) * n],
                )
                .map_err(pair_error(k))
            })
            .collect::<emd_core::Result<Vec<f64>>>()
    })?;
    Ok(PyArray1::from_vec(py, out))
}

fn hist_pair<'py>(p: &Bound<'py, PyAny>, q: &Bound<'py, PyAny>) -> PyResult<(Arr<'py>, Arr<'py>)> {
    let (a, b) = (to_f64(p, "p")?, to_f64(q, "q")?);
    if a.shape != b.shape {
        return Err(PyValueError::new_err(format!(
            "q: shape {:?} does not match p's {:?}",
            b.shape, a.shape
        )));
    }
    Ok((a, b))
}

/// KL(p ‖ q) of two aligned histograms (any equal shape, flattened), exactly as
/// ``cv2.compareHist(p, q, cv2.HISTCMP_KL_DIV)``: Σ p·ln(p/q), bins with p ≈ 0 (≤ DBL_EPSILON)
/// skipped, q ≈ 0 replaced by 1e-10. Computed in float64. Bins must be finite and >= 0.
#[pyfunction]
#[pyo3(signature = (p, q))]
fn kl_divergence<'py>(
    py: Python<'py>,
    p: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
) -> PyResult<f64> {
    let (a, b) = hist_pair(p, q)?;
    let (x, y) = (a.data(), b.data());
    run(py, || divergence::kl_divergence(x, y))
}

/// Bhattacharyya (Hellinger) distance of two aligned histograms, exactly as
/// ``cv2.compareHist(p, q, cv2.HISTCMP_BHATTACHARYYA)``: sqrt(max(1 − Σ√(pq)/√(ΣpΣq), 0)),
/// in float64. Bins must be finite and >= 0.
#[pyfunction]
#[pyo3(signature = (p, q))]
fn bhattacharyya<'py>(
    py: Python<'py>,
    p: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
) -> PyResult<f64> {
    let (a, b) = hist_pair(p, q)?;
    let (x, y) = (a.data(), b.data());
    run(py, || divergence::bhattacharyya(x, y))
}

/// Add the EMD functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(signature, m)?)?;
    m.add_function(wrap_pyfunction!(emd, m)?)?;
    m.add_function(wrap_pyfunction!(emd_1d, m)?)?;
    m.add_function(wrap_pyfunction!(emd_batch, m)?)?;
    m.add_function(wrap_pyfunction!(emd_1d_batch, m)?)?;
    m.add_function(wrap_pyfunction!(kl_divergence, m)?)?;
    m.add_function(wrap_pyfunction!(bhattacharyya, m)?)?;
    Ok(())
}
