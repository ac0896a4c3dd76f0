//! `gazeintent._core`: the thin pyo3 binding over `emd_core`.
//!
//! Only conversion lives here: numpy views in, the GIL released around the kernels,
//! `CoreError` mapped to Python exceptions by [`errors::to_py`] (`ValueError`, or the module's
//! own `NotOptimalError`; a caught panic is `KernelPanicError`).
//!
//! Every `#[pyfunction]` states its Python signature in `#[pyo3(signature = ...)]`; pyo3 derives
//! `__text_signature__` from it (so `inspect.signature` and `help` show it), and the doc comment
//! is prose only. `text_signature` overrides it only where the Python default differs from the
//! Rust one (`saliency_vsf`'s `threads`).

use pyo3::prelude::*;

mod arrays;
mod emd;
mod errors;
mod gazeemd;
mod saliency;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    saliency::register(m)?;
    emd::register(m)?;
    gazeemd::register(m)?;
    Ok(())
}
