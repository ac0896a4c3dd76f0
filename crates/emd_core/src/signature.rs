//! Signatures (Rubner et al. 2000): the non-empty bins of a histogram as (position, weight) pairs.
//!
//! A 1-D histogram with bin width `w` and origin `o` puts value `x` into bin
//! `i = floor((x - o) / w)`, i.e. bin `i` covers `[o + i·w, o + (i+1)·w)`. Its signature lists the
//! centres `o + (i + ½)·w` of the bins that received at least one value, in increasing order, with
//! the counts as weights (or the counts divided by the number of values when `normalize` is set, so
//! the weights sum to 1). 2-D point sets are binned the same way on a square grid of cell size `w`
//! with the origin `(o, o)`; cells are listed in row-major order of (x-cell, y-cell).

use crate::error::{CoreError, Result};

/// A signature: `dim`-dimensional positions (row-major, `weights.len() × dim`) and their weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Signature {
    /// Positions, `weights.len() * dim` values, row-major.
    pub positions: Vec<f64>,
    /// One non-negative weight per position.
    pub weights: Vec<f64>,
    /// Dimension of a position (1 for radial distances, 2 for image points).
    pub dim: usize,
}

impl Signature {
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// True when there are no entries.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Sum of the weights.
    pub fn total_weight(&self) -> f64 {
        self.weights.iter().sum()
    }
}

fn check_bins(bin_width: f64, origin: f64) -> Result<()> {
    if !bin_width.is_finite() || bin_width <= 0.0 {
        return Err(CoreError::invalid(
            "bin_width",
            format!("must be finite and > 0, got {bin_width}"),
        ));
    }
    if !origin.is_finite() {
        return Err(CoreError::invalid(
            "origin",
            format!("must be finite, got {origin}"),
        ));
    }
    Ok(())
}

fn check_values(values: &[f64]) -> Result<()> {
    if values.is_empty() {
        return Err(CoreError::invalid("values", "is empty"));
    }
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::invalid(
            "values",
            format!(
                "contains a non-finite value ({}) at flat index {k}",
                values[k]
            ),
        ));
    }
    Ok(())
}

/// Bin index of `x`; errors when it does not fit an `i64` (absurd width/origin combinations).
fn bin_index(x: f64, bin_width: f64, origin: f64) -> Result<i64> {
    let t = ((x - origin) / bin_width).floor();
    if !t.is_finite() || t.abs() > 9.0e15 {
        return Err(CoreError::invalid(
            "bin_width",
            format!("value {x} falls into bin {t}, out of range (bin width too small?)"),
        ));
    }
    Ok(t as i64)
}

/// Run-length encode sorted keys into (key, count).
fn run_lengths<K: PartialEq + Copy>(sorted: &[K]) -> Vec<(K, usize)> {
    let mut out: Vec<(K, usize)> = Vec::new();
    for &k in sorted {
        match out.last_mut() {
            Some((last, c)) if *last == k => *c += 1,
            _ => out.push((k, 1)),
        }
    }
    out
}

/// 1-D signature of `values` (histogram with bin width `bin_width` and origin `origin`).
///
/// Weights are counts, or fractions of `values.len()` when `normalize` is true.
pub fn signature_1d(
    values: &[f64],
    bin_width: f64,
    origin: f64,
    normalize: bool,
) -> Result<Signature> {
    check_bins(bin_width, origin)?;
    check_values(values)?;
    let mut idx = values
        .iter()
        .map(|&x| bin_index(x, bin_width, origin))
        .collect::<Result<Vec<i64>>>()?;
    idx.sort_unstable();
    let scale = if normalize {
        1.0 / values.len() as f64
    } else {
        1.0
    };
    let runs = run_lengths(&idx);
    Ok(Signature {
        positions: runs
            .iter()
            .map(|&(i, _)| origin + (i as f64 + 0.5) * bin_width)
            .collect(),
        weights: runs.iter().map(|&(_, c)| c as f64 * scale).collect(),
        dim: 1,
    })
}

/// 2-D signature of the points `xy` (flat `[x0, y0, x1, y1, ...]`) on a square grid of cell size
/// `cell`, origin `(origin, origin)`. Weights are counts (or fractions when `normalize`).
pub fn signature_2d(xy: &[f64], cell: f64, origin: f64, normalize: bool) -> Result<Signature> {
    check_bins(cell, origin)?;
    check_values(xy)?;
    if !xy.len().is_multiple_of(2) {
        return Err(CoreError::invalid(
            "values",
            format!(
                "2-D points need an even number of coordinates, got {}",
                xy.len()
            ),
        ));
    }
    let mut idx = xy
        .chunks_exact(2)
        .map(|p| {
            Ok((
                bin_index(p[0], cell, origin)?,
                bin_index(p[1], cell, origin)?,
            ))
        })
        .collect::<Result<Vec<(i64, i64)>>>()?;
    idx.sort_unstable();
    let n = xy.len() / 2;
    let scale = if normalize { 1.0 / n as f64 } else { 1.0 };
    let runs = run_lengths(&idx);
    let mut positions = Vec::with_capacity(runs.len() * 2);
    for &((ix, iy), _) in &runs {
        positions.push(origin + (ix as f64 + 0.5) * cell);
        positions.push(origin + (iy as f64 + 0.5) * cell);
    }
    Ok(Signature {
        positions,
        weights: runs.iter().map(|&(_, c)| c as f64 * scale).collect(),
        dim: 2,
    })
}

/// Raw points (`values.len() / dim` of them) with unit weights (or `1/n` when `normalize`).
pub fn signature_points(values: &[f64], dim: usize, normalize: bool) -> Result<Signature> {
    if dim == 0 {
        return Err(CoreError::invalid("values", "point dimension must be >= 1"));
    }
    check_values(values)?;
    if !values.len().is_multiple_of(dim) {
        return Err(CoreError::invalid(
            "values",
            format!(
                "length {} is not a multiple of the dimension {dim}",
                values.len()
            ),
        ));
    }
    let n = values.len() / dim;
    let w = if normalize { 1.0 / n as f64 } else { 1.0 };
    Ok(Signature {
        positions: values.to_vec(),
        weights: vec![w; n],
        dim,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_d_bins_and_centres() {
        let s = signature_1d(&[0.1, 0.2, 1.5, 3.99, -0.5], 1.0, 0.0, false).unwrap();
        assert_eq!(s.positions, vec![-0.5, 0.5, 1.5, 3.5]);
        assert_eq!(s.weights, vec![1.0, 2.0, 1.0, 1.0]);
        let n = signature_1d(&[0.1, 0.2, 1.5, 3.99], 1.0, 0.0, true).unwrap();
        assert!((n.total_weight() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn bin_edges_are_half_open() {
        // 2.0 lies on the edge between [1,2) and [2,3): it belongs to the upper bin.
        let s = signature_1d(&[2.0], 1.0, 0.0, false).unwrap();
        assert_eq!(s.positions, vec![2.5]);
        let s = signature_1d(&[2.0], 0.5, 0.25, false).unwrap();
        assert_eq!(s.positions, vec![2.0]);
    }

    #[test]
    fn two_d_cells() {
        let s = signature_2d(&[0.5, 0.5, 0.7, 0.2, 2.1, 0.3, 0.1, 3.0], 1.0, 0.0, false).unwrap();
        assert_eq!(s.weights, vec![2.0, 1.0, 1.0]);
        assert_eq!(s.positions, vec![0.5, 0.5, 0.5, 3.5, 2.5, 0.5]);
    }

    #[test]
    fn errors() {
        assert!(signature_1d(&[], 1.0, 0.0, false).is_err());
        assert!(signature_1d(&[1.0, f64::NAN], 1.0, 0.0, false).is_err());
        assert!(signature_1d(&[1.0], 0.0, 0.0, false).is_err());
        assert!(signature_1d(&[1.0], -1.0, 0.0, false).is_err());
        assert!(signature_1d(&[1.0], f64::INFINITY, 0.0, false).is_err());
        assert!(signature_1d(&[1e300], 1e-300, 0.0, false).is_err());
        assert!(signature_2d(&[1.0, 2.0, 3.0], 1.0, 0.0, false).is_err());
        assert!(signature_points(&[1.0, 2.0, 3.0], 2, false).is_err());
    }
}
