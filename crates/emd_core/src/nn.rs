//! 1-nearest-neighbour with null rejection (Shi et al. 2020, Section III): the candidate with the
//! smallest distance to the query wins unless that distance is *above* the rejection threshold, in
//! which case nothing is selected. A distance equal to the threshold is accepted; ties between
//! candidates go to the lowest index.
//!
//! Distances are `measure(query, candidate)`:
//! * [`Measure::Emd`]: for 1-D signatures of equal mass (relative tolerance
//!   [`crate::emd::EQUAL_MASS_RTOL`]) the exact closed form, otherwise the transportation simplex
//!   (partial matching normalised by the total flow). Both give the same value where both apply.
//! * [`Measure::Kl`], [`Measure::Bhattacharyya`]: the weights are read as aligned histograms
//!   (positions ignored, equal lengths required), `cv2.compareHist(query, candidate, ...)`.

use crate::divergence::{bhattacharyya, kl_divergence};
use crate::emd::{check_weights, Exact1d, Ground, Solver, EQUAL_MASS_RTOL};
use crate::error::{CoreError, Result};

/// A borrowed signature: `weights.len()` positions of `dim` coordinates each (row-major).
#[derive(Debug, Clone, Copy)]
pub struct SigRef<'a> {
    /// Positions, row-major.
    pub positions: &'a [f64],
    /// Weights.
    pub weights: &'a [f64],
    /// Coordinates per position.
    pub dim: usize,
}

/// Which distance the classifier uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Earth Mover's Distance (exact 1-D form when it applies, transportation simplex otherwise).
    Emd,
    /// `cv2.compareHist(..., HISTCMP_KL_DIV)` on aligned histograms.
    Kl,
    /// `cv2.compareHist(..., HISTCMP_BHATTACHARYYA)` on aligned histograms.
    Bhattacharyya,
}

impl Measure {
    /// Parse `"emd"`, `"kl"` or `"bhattacharyya"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "emd" => Ok(Measure::Emd),
            "kl" => Ok(Measure::Kl),
            "bhattacharyya" => Ok(Measure::Bhattacharyya),
            _ => Err(CoreError::invalid(
                "measure",
                format!("must be 'emd', 'kl' or 'bhattacharyya', got {s:?}"),
            )),
        }
    }
}

/// Result of [`nearest`].
#[derive(Debug, Clone, PartialEq)]
pub struct Nearest {
    /// Index of the winning candidate, `None` when its distance exceeds the threshold (or there
    /// are no candidates).
    pub index: Option<usize>,
    /// The distance of every candidate, in order.
    pub distances: Vec<f64>,
}

/// Workspace for repeated [`nearest`] calls (reuses the EMD buffers).
#[derive(Debug, Default, Clone)]
pub struct Classifier {
    solver: Solver,
    exact: Exact1d,
}

impl Classifier {
    /// New workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Distance between `query` and `cand` under `measure`.
    pub fn distance(
        &mut self,
        query: SigRef<'_>,
        cand: SigRef<'_>,
        measure: Measure,
    ) -> Result<f64> {
        match measure {
            Measure::Emd => {
                if query.dim != cand.dim {
                    return Err(CoreError::invalid(
                        "cand_pos",
                        format!(
                            "dimension {} differs from the query's {}",
                            cand.dim, query.dim
                        ),
                    ));
                }
                let sa = check_weights("query_w", query.weights)?;
                let sb = check_weights("cand_w", cand.weights)?;
                if query.dim == 1 && (sa - sb).abs() <= EQUAL_MASS_RTOL * sa.max(sb) {
                    self.exact
                        .emd(query.positions, query.weights, cand.positions, cand.weights)
                } else {
                    self.solver.emd(
                        query.weights,
                        cand.weights,
                        Ground::Points {
                            a: query.positions,
                            b: cand.positions,
                            dim: query.dim,
                        },
                    )
                }
            }
            Measure::Kl => kl_divergence(query.weights, cand.weights),
            Measure::Bhattacharyya => bhattacharyya(query.weights, cand.weights),
        }
    }

    /// 1-NN with null rejection; see the module documentation for the semantics.
    pub fn nearest(
        &mut self,
        query: SigRef<'_>,
        candidates: &[SigRef<'_>],
        threshold: f64,
        measure: Measure,
    ) -> Result<Nearest> {
        if threshold.is_nan() {
            return Err(CoreError::invalid("threshold", "is NaN"));
        }
        let mut distances = Vec::with_capacity(candidates.len());
        for (k, c) in candidates.iter().enumerate() {
            let d = self.distance(query, *c, measure).map_err(|e| match e {
                CoreError::InvalidArgument { arg, msg }
                    if arg.starts_with("cand") || arg == "pos_b" || arg == "w_b" || arg == "q" =>
                {
                    CoreError::invalid("candidates", format!("candidate {k}: {arg}: {msg}"))
                }
                CoreError::InvalidArgument { arg, msg }
                    if arg == "pos_a" || arg == "w_a" || arg == "p" =>
                {
                    CoreError::invalid("query", format!("{arg}: {msg}"))
                }
                other => other,
            })?;
            distances.push(d);
        }
        let mut best: Option<usize> = None;
        for (k, &d) in distances.iter().enumerate() {
            if best.is_none_or(|b| d < distances[b]) {
                best = Some(k);
            }
        }
        let index = best.filter(|&b| distances[b] <= threshold);
        Ok(Nearest { index, distances })
    }
}

/// [`Classifier::nearest`] with a fresh workspace.
pub fn nearest(
    query: SigRef<'_>,
    candidates: &[SigRef<'_>],
    threshold: f64,
    measure: Measure,
) -> Result<Nearest> {
    Classifier::new().nearest(query, candidates, threshold, measure)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s<'a>(p: &'a [f64], w: &'a [f64]) -> SigRef<'a> {
        SigRef {
            positions: p,
            weights: w,
            dim: 1,
        }
    }

    #[test]
    fn picks_nearest_and_rejects_above_threshold() {
        let q = s(&[1.0, 2.0], &[1.0, 1.0]);
        let c0 = s(&[5.0, 6.0], &[1.0, 1.0]); // distance 4
        let c1 = s(&[2.0, 3.0], &[1.0, 1.0]); // distance 1
        let c2 = s(&[2.0], &[1.0]); // unequal mass: partial matching, distance 0
        let r = nearest(q, &[c0, c1], 10.0, Measure::Emd).unwrap();
        assert_eq!(r.index, Some(1));
        assert!((r.distances[0] - 4.0).abs() < 1e-12 && (r.distances[1] - 1.0).abs() < 1e-12);
        assert_eq!(
            nearest(q, &[c0, c1], 1.0, Measure::Emd).unwrap().index,
            Some(1),
            "equal to the threshold is accepted"
        );
        assert_eq!(
            nearest(q, &[c0, c1], 0.999, Measure::Emd).unwrap().index,
            None
        );
        let r = nearest(q, &[c0, c2], 0.5, Measure::Emd).unwrap();
        assert_eq!(r.index, Some(1));
        assert!(r.distances[1].abs() < 1e-12);
        assert_eq!(nearest(q, &[], 1.0, Measure::Emd).unwrap().index, None);
    }

    #[test]
    fn ties_go_to_lowest_index_and_errors_name_candidate() {
        let q = s(&[0.0], &[1.0]);
        let c = s(&[1.0], &[1.0]);
        let c_neg = s(&[1.0], &[-1.0]);
        let c_bad = s(&[1.0, 2.0], &[1.0, 1.0]);
        assert_eq!(
            nearest(q, &[c, c], 5.0, Measure::Emd).unwrap().index,
            Some(0)
        );
        let e = nearest(q, &[c, c_neg], 5.0, Measure::Emd)
            .unwrap_err()
            .to_string();
        assert!(e.contains("candidate 1"), "{e}");
        assert!(nearest(q, &[c], f64::NAN, Measure::Emd).is_err());
        let e = nearest(q, &[c_bad], 5.0, Measure::Kl)
            .unwrap_err()
            .to_string();
        assert!(e.contains("candidate 0") && e.contains("aligned"), "{e}");
        assert!(Measure::parse("l2").is_err());
    }
}
