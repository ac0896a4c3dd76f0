//! `emd_core`: the numeric kernels of gazeintent, in plain Rust (no Python).
//!
//! Plain slices in, results or typed [`CoreError`]s out. Each module is unit- and
//! property-tested with `cargo test`.

pub mod divergence;
pub mod emd;
pub mod error;
pub mod hypotheses;
pub mod radial;
pub mod saliency;
pub mod sampling;
pub mod seed_sequence;
pub mod signature;

pub use error::{CoreError, Result};
