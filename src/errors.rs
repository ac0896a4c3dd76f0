//! Mapping of core errors to Python exceptions, and the one panic guard.
//!
//! `InvalidArgument` → `ValueError` (the message names the argument); `NotOptimal` →
//! [`NotOptimalError`]; a caught Rust panic → [`KernelPanicError`]. Both classes subclass
//! `RuntimeError`, so callers that catch `RuntimeError` keep working, while a caller can tell a
//! solver that could not prove optimality (the input is legal, the answer is unknown) from a bug
//! in the extension.

use std::panic::{catch_unwind, AssertUnwindSafe};

use emd_core::CoreError;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::{create_exception, PyErr, PyResult};

create_exception!(
    gazeintent._core,
    NotOptimalError,
    PyRuntimeError,
    "The EMD solver could not prove that its flow is optimal (its iteration cap was reached or \
     its basis became inconsistent); no distance is returned rather than a possibly wrong one."
);

create_exception!(
    gazeintent._core,
    KernelPanicError,
    PyRuntimeError,
    "A Rust kernel panicked: a bug in gazeintent's extension, not a problem with the input. The \
     message names the kernel and the panic's text; please report it."
);

/// Adds the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("NotOptimalError", py.get_type::<NotOptimalError>())?;
    m.add("KernelPanicError", py.get_type::<KernelPanicError>())?;
    Ok(())
}

/// The Python exception for a core error (see the module documentation).
pub fn to_py(err: CoreError) -> PyErr {
    match err {
        CoreError::InvalidArgument { .. } => PyValueError::new_err(err.to_string()),
        CoreError::NotOptimal { .. } => NotOptimalError::new_err(err.to_string()),
    }
}

/// Run `f`, turning a panic into `KernelPanicError("internal error in {what}: …")`, so that no
/// Rust panic ever unwinds into Python (call it inside `py.detach` for GIL-free work).
pub fn no_panic<T>(what: &str, f: impl FnOnce() -> T) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
        let msg = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        KernelPanicError::new_err(format!("internal error in {what}: {msg}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    // Neither error can be provoked through the Python API (the iteration cap is 50 000 +
    // 200·(m+n)² pivots and a panic is a bug), so the mapping is checked here, on an embedded
    // interpreter, and the class hierarchy from Python (tests/test_errors.py).

    #[test]
    fn not_optimal_becomes_not_optimal_error_a_runtime_error() {
        Python::initialize();
        Python::attach(|py| {
            let err = to_py(CoreError::NotOptimal {
                iterations: 7,
                msg: "cap reached".into(),
            });
            assert!(err.is_instance_of::<NotOptimalError>(py));
            assert!(err.is_instance_of::<PyRuntimeError>(py));
            assert!(!err.is_instance_of::<KernelPanicError>(py));
            let text = err.value(py).to_string();
            assert!(
                text.contains("after 7 iterations") && text.contains("cap reached"),
                "{text}"
            );
        });
    }

    #[test]
    fn invalid_argument_stays_a_value_error() {
        Python::initialize();
        Python::attach(|py| {
            let err = to_py(CoreError::invalid("w_a", "is empty"));
            assert!(err.is_instance_of::<PyValueError>(py));
            assert!(!err.is_instance_of::<PyRuntimeError>(py));
            assert_eq!(err.value(py).to_string(), "w_a: is empty");
        });
    }

    #[test]
    fn a_panic_becomes_kernel_panic_error_naming_the_kernel() {
        Python::initialize();
        let caught = no_panic("the test kernel", || -> usize {
            panic!("index {} out of range", 3)
        });
        Python::attach(|py| {
            let err = caught.expect_err("the panic must become an error");
            assert!(err.is_instance_of::<KernelPanicError>(py));
            assert!(err.is_instance_of::<PyRuntimeError>(py));
            assert!(!err.is_instance_of::<NotOptimalError>(py));
            assert_eq!(
                err.value(py).to_string(),
                "internal error in the test kernel: index 3 out of range"
            );
        });
        assert_eq!(no_panic("k", || 5).ok(), Some(5));
    }
}
