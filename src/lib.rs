//! `gazeintent._core`: the thin pyo3 binding over `emd_core`.
//!
//! Only conversion lives here: numpy views in, the GIL released around the kernels,
//! `CoreError` mapped to Python exceptions by [`errors::to_py`].

use pyo3::prelude::*;

mod emd;
mod errors;
mod gazeemd;
mod saliency;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    saliency::register(m)?;
    emd::register(m)?;
    gazeemd::register(m)?;
    Ok(())
}
