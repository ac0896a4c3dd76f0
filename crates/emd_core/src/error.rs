//! Typed errors of the core. The binding layer maps `InvalidArgument` to `ValueError`
//! and `NotOptimal` to its own `NotOptimalError` (a `RuntimeError`); nothing here knows about
//! Python.

use std::fmt;

/// Every way a kernel can refuse its input or fail to finish.
#[derive(Debug, Clone, PartialEq)]
pub enum CoreError {
    /// An argument is malformed: `arg` names it, `msg` says what is wrong with it.
    InvalidArgument { arg: &'static str, msg: String },
    /// The solver could not prove optimality (never returned as a silently wrong value).
    NotOptimal { iterations: usize, msg: String },
}

impl CoreError {
    /// Shorthand for [`CoreError::InvalidArgument`].
    pub fn invalid(arg: &'static str, msg: impl Into<String>) -> Self {
        CoreError::InvalidArgument {
            arg,
            msg: msg.into(),
        }
    }
}

impl fmt::Display for CoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CoreError::InvalidArgument { arg, msg } => write!(f, "{arg}: {msg}"),
            CoreError::NotOptimal { iterations, msg } => {
                write!(
                    f,
                    "EMD solver did not reach optimality after {iterations} iterations: {msg}"
                )
            }
        }
    }
}

impl std::error::Error for CoreError {}

/// Result alias used throughout the core.
pub type Result<T> = std::result::Result<T, CoreError>;
