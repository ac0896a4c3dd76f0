//! Histogram divergences with exactly the definitions of OpenCV's `cv::compareHist` (dense case):
//!
//! * `HISTCMP_KL_DIV`: `Σ p·ln(p/q)` over the bins, where bins with `|p| ≤ DBL_EPSILON` are skipped
//!   and `q` with `|q| ≤ DBL_EPSILON` is replaced by `1e-10` (so the value stays finite).
//! * `HISTCMP_BHATTACHARYYA`: `sqrt(max(1 − Σ√(p·q) / √(Σp·Σq), 0))`; when `|Σp·Σq| ≤ FLT_EPSILON`
//!   the normalising factor is 1. (This is really the Hellinger distance; OpenCV calls it
//!   Bhattacharyya.)
//!
//! Inputs are two aligned histograms of equal length with finite, non-negative bins. Unlike OpenCV
//! the sums are in `f64` throughout (cv2 takes `float32` histograms).

use crate::error::{CoreError, Result};

fn check_pair(p: &[f64], q: &[f64]) -> Result<()> {
    for (name, h) in [("p", p), ("q", q)] {
        if h.is_empty() {
            return Err(CoreError::invalid(name, "is empty"));
        }
        if let Some(k) = h.iter().position(|v| !v.is_finite()) {
            return Err(CoreError::invalid(
                name,
                format!("contains a non-finite value ({}) at index {k}", h[k]),
            ));
        }
        if let Some(k) = h.iter().position(|&v| v < 0.0) {
            return Err(CoreError::invalid(
                name,
                format!("contains a negative bin ({}) at index {k}", h[k]),
            ));
        }
    }
    if p.len() != q.len() {
        return Err(CoreError::invalid(
            "q",
            format!(
                "has {} bins but p has {}; histograms must be aligned",
                q.len(),
                p.len()
            ),
        ));
    }
    Ok(())
}

/// Kullback–Leibler divergence `KL(p ‖ q)` as `cv2.compareHist(p, q, HISTCMP_KL_DIV)`.
pub fn kl_divergence(p: &[f64], q: &[f64]) -> Result<f64> {
    check_pair(p, q)?;
    let mut r = 0.0;
    for (&a, &b) in p.iter().zip(q) {
        if a.abs() <= f64::EPSILON {
            continue;
        }
        let b = if b.abs() <= f64::EPSILON { 1e-10 } else { b };
        r += a * (a / b).ln();
    }
    Ok(r)
}

/// Bhattacharyya (Hellinger) distance as `cv2.compareHist(p, q, HISTCMP_BHATTACHARYYA)`.
pub fn bhattacharyya(p: &[f64], q: &[f64]) -> Result<f64> {
    check_pair(p, q)?;
    let (mut r, mut s1, mut s2) = (0.0, 0.0, 0.0);
    for (&a, &b) in p.iter().zip(q) {
        r += (a * b).sqrt();
        s1 += a;
        s2 += b;
    }
    let s = s1 * s2;
    let scale = if s.abs() > f32::EPSILON as f64 {
        1.0 / s.sqrt()
    } else {
        1.0
    };
    Ok((1.0 - r * scale).max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kl_values() {
        assert_eq!(kl_divergence(&[1.0, 2.0], &[1.0, 2.0]).unwrap(), 0.0);
        let v = kl_divergence(&[0.5, 0.5], &[0.25, 0.75]).unwrap();
        assert!((v - (0.5 * 2f64.ln() + 0.5 * (0.5f64 / 0.75).ln())).abs() < 1e-15);
        // q = 0 where p > 0: q is replaced by 1e-10; p = 0 bins contribute nothing.
        let v = kl_divergence(&[1.0, 0.0], &[0.0, 1.0]).unwrap();
        assert!((v - (1.0f64 / 1e-10).ln()).abs() < 1e-12);
    }

    #[test]
    fn bhattacharyya_values() {
        assert!(
            bhattacharyya(&[1.0, 3.0], &[2.0, 6.0]).unwrap() < 1e-7,
            "scale invariant, identical shapes"
        );
        assert!((bhattacharyya(&[1.0, 0.0], &[0.0, 1.0]).unwrap() - 1.0).abs() < 1e-15);
        // Both empty: the normaliser falls back to 1 and the value is sqrt(1 - 0) = 1.
        assert_eq!(bhattacharyya(&[0.0, 0.0], &[0.0, 0.0]).unwrap(), 1.0);
    }

    #[test]
    fn errors() {
        assert!(kl_divergence(&[], &[]).is_err());
        assert!(kl_divergence(&[1.0], &[1.0, 2.0])
            .unwrap_err()
            .to_string()
            .contains("aligned"));
        assert!(bhattacharyya(&[f64::NAN], &[1.0])
            .unwrap_err()
            .to_string()
            .starts_with("p"));
        assert!(bhattacharyya(&[1.0], &[-1.0])
            .unwrap_err()
            .to_string()
            .starts_with("q"));
    }
}
