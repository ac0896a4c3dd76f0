//! The per-gaze-sample work of GazeEMD's radial EMD, for all objects in one call.
//!
//! The paper's signature of a point set is the histogram of its distances to the box centre
//! (bins of width `w` from 0); the EMD between two such signatures with unit mass is the L1
//! distance between their cumulative histograms. Per object `i` and window point `(x, y)`:
//!
//! ```text
//! d   = sqrt(dx·dx + dy·dy) / scale_i      dx = x − cx_i, dy = y − cy_i
//! pos = (floor(d / w) + 0.5) · w           the centre of the point's bin
//! ```
//!
//! and the distance is [`Exact1d::emd`] between the object's hypothetic bin centres (weights
//! `1/k`) and the window's (weights `1/n`). The operations are the same IEEE operations in the
//! same order as the numpy expression in `gazeintent.intent` (no fused multiply-add), so the
//! result is bit-for-bit the one of the per-object reference computation.
//!
//! What makes it cheaper than calling [`Exact1d::emd`] per object is that every position is a
//! bin centre: the points are counted per bin (no sort while the bins are few) and the merge
//! walks runs of equal positions. [`Exact1d::emd`] on the same input performs, for each run,
//! one `area += |diff|·(x_next − x)` with a non-zero step, `area += |diff|·0` (which leaves
//! `area` unchanged) for the run's other elements, and one `diff ± w` per element, in
//! position order with the first signature's elements first on ties; the run walk performs
//! exactly those non-trivial operations in that order, and the masses are the same sequential
//! sums, so the two agree bit for bit (checked against [`Exact1d::emd`] by the tests).
//!
//! [`RadialEmd`] holds the per-object data, which changes only when a box or frame changes;
//! [`RadialEmd::distances`] is the per-sample call.

use crate::emd::{check_positions, EQUAL_MASS_RTOL};
use crate::error::{CoreError, Result};

/// Bins per window point above which the counting gives way to a sort (far gaze with tiny
/// boxes, or unnormalised distances with fine bins, spread over many bins).
const MAX_BINS_PER_POINT: usize = 8;

/// The hypotheses of N objects, ready for per-sample radial EMDs.
#[derive(Debug, Clone)]
pub struct RadialEmd {
    centres: Vec<f64>,
    scales: Vec<f64>,
    /// Runs of equal hypothetic bin centres per object, ascending: (position, count);
    /// object i's runs are `h_runs[h_start[i]..h_start[i + 1]]`.
    h_runs: Vec<(f64, u32)>,
    h_start: Vec<usize>,
    /// 1/k, and its sum over the k points in index order (the mass Exact1d computes).
    w_h: f64,
    mass_h: f64,
    k: usize,
    bin_width: f64,
}

/// Scratch memory of [`RadialEmd::distances`] (kept between calls by the caller).
#[derive(Debug, Default, Clone)]
pub struct RadialWorkspace {
    idx: Vec<f64>,
    counts: Vec<u32>,
    g_runs: Vec<(f64, u32)>,
}

/// `w` added to 0.0 `n` times in sequence (the mass `check_weights` sums).
fn sequential_mass(w: f64, n: usize) -> f64 {
    let mut s = 0.0;
    for _ in 0..n {
        s += w;
    }
    s
}

/// Run-length encoding of ascending positions.
fn runs_of(sorted: impl IntoIterator<Item = f64>, out: &mut Vec<(f64, u32)>) {
    out.clear();
    for p in sorted {
        match out.last_mut() {
            Some((q, c)) if *q == p => *c += 1,
            _ => out.push((p, 1)),
        }
    }
}

/// [`Exact1d::emd`](crate::emd::Exact1d::emd) of two run-length signatures with equal weights
/// per side (`wa` per element of `a`, `wb` of `b`) and masses `sa`, `sb` (see the module
/// documentation for why it is the same computation).
fn emd_runs(a: &[(f64, u32)], wa: f64, sa: f64, b: &[(f64, u32)], wb: f64, sb: f64) -> Result<f64> {
    if (sa - sb).abs() > EQUAL_MASS_RTOL * sa.max(sb) {
        return Err(CoreError::invalid(
            "w_b",
            format!("total masses differ ({sa} vs {sb})"),
        ));
    }
    let (mut i, mut j) = (0, 0);
    let mut diff: f64 = 0.0;
    let mut x = a[0].0.min(b[0].0);
    let mut area: f64 = 0.0;
    while i < a.len() || j < b.len() {
        let xa = if i < a.len() { a[i].0 } else { f64::INFINITY };
        let xb = if j < b.len() { b[j].0 } else { f64::INFINITY };
        if xa <= xb {
            area += diff.abs() * (xa - x);
            x = xa;
            for _ in 0..a[i].1 {
                diff += wa;
            }
            i += 1;
        } else {
            area += diff.abs() * (xb - x);
            x = xb;
            for _ in 0..b[j].1 {
                diff -= wb;
            }
            j += 1;
        }
    }
    Ok(area / sa.min(sb))
}

impl RadialWorkspace {
    /// An empty workspace; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

impl RadialEmd {
    /// `centres` (N×2, row-major x, y), `scales` (N, positive), `h_pos` (N×k hypothetic bin
    /// centres, any order within a row) and the bin width. Errors: N = 0 or k = 0, mismatched
    /// lengths, non-finite values, a scale or bin width that is not positive.
    pub fn new(centres: &[f64], scales: &[f64], h_pos: &[f64], bin_width: f64) -> Result<Self> {
        let n = scales.len();
        if n == 0 {
            return Err(CoreError::invalid("scales", "is empty (no objects)"));
        }
        check_positions("centres", centres, n, 2)?;
        check_positions("scales", scales, n, 1)?;
        if let Some(i) = scales.iter().position(|&s| s <= 0.0) {
            return Err(CoreError::invalid(
                "scales",
                format!("must be positive, got {} at index {i}", scales[i]),
            ));
        }
        if h_pos.is_empty() || !h_pos.len().is_multiple_of(n) {
            return Err(CoreError::invalid(
                "h_pos",
                format!(
                    "has {} values, not a positive multiple of the {n} objects",
                    h_pos.len()
                ),
            ));
        }
        let k = h_pos.len() / n;
        check_positions("h_pos", h_pos, n * k, 1)?;
        if !(bin_width.is_finite() && bin_width > 0.0) {
            return Err(CoreError::invalid(
                "bin_width",
                format!("must be a positive number, got {bin_width}"),
            ));
        }
        // Sorting a row changes nothing in the EMD: all its weights are equal, so the merged
        // (position, weight) sequence Exact1d builds is the same; sorted rows skip its sort.
        let mut row = Vec::with_capacity(k);
        let (mut h_runs, mut h_start, mut runs) = (Vec::new(), vec![0], Vec::new());
        for r in h_pos.chunks_exact(k) {
            row.clear();
            row.extend_from_slice(r);
            row.sort_unstable_by(f64::total_cmp);
            runs_of(row.iter().copied(), &mut runs);
            h_runs.extend_from_slice(&runs);
            h_start.push(h_runs.len());
        }
        let w_h = 1.0 / k as f64;
        Ok(Self {
            centres: centres.to_vec(),
            scales: scales.to_vec(),
            h_runs,
            h_start,
            w_h,
            mass_h: sequential_mass(w_h, k),
            k,
            bin_width,
        })
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.scales.len()
    }

    /// Always false: a `RadialEmd` has at least one object.
    pub fn is_empty(&self) -> bool {
        self.scales.is_empty()
    }

    /// Hypothetic points per object.
    pub fn k(&self) -> usize {
        self.k
    }

    /// The radial EMD of the window `points` (n×2 row-major, n ≥ 1, finite) to every object,
    /// written to `out` (length N). Errors: empty or odd-length or non-finite `points`, wrong
    /// `out` length.
    pub fn distances(
        &self,
        points: &[f64],
        ws: &mut RadialWorkspace,
        out: &mut [f64],
    ) -> Result<()> {
        if points.is_empty() || !points.len().is_multiple_of(2) {
            return Err(CoreError::invalid(
                "points",
                format!("must be n×2 with n ≥ 1, got {} values", points.len()),
            ));
        }
        if out.len() != self.len() {
            return Err(CoreError::invalid(
                "out",
                format!("has {} entries for {} objects", out.len(), self.len()),
            ));
        }
        let n = points.len() / 2;
        check_positions("points", points, n, 2)?;
        let bw = self.bin_width;
        let w_g = 1.0 / n as f64;
        let mass_g = sequential_mass(w_g, n);
        let max_bins = MAX_BINS_PER_POINT * n + 64;
        ws.idx.resize(n, 0.0);
        for (i, o) in out.iter_mut().enumerate() {
            let (cx, cy, s) = (self.centres[2 * i], self.centres[2 * i + 1], self.scales[i]);
            // The bin index floor(d / w) of every point (≥ 0, finite: the inputs are).
            let mut top = 0.0f64;
            for (g, p) in ws.idx.iter_mut().zip(points.chunks_exact(2)) {
                let dx = p[0] - cx;
                let dy = p[1] - cy;
                let d = (dx * dx + dy * dy).sqrt() / s;
                *g = (d / bw).floor();
                top = top.max(*g);
            }
            if !top.is_finite() {
                return Err(CoreError::invalid(
                    "points",
                    format!("a distance to object {i} overflows (points too far)"),
                ));
            }
            // Bin centres in ascending order, as runs: counted per bin when the bins are few
            // (the index is an exact integer below 2^53 there), else sorted.
            if top < max_bins as f64 {
                let nb = top as usize + 1;
                ws.counts.clear();
                ws.counts.resize(nb, 0);
                for &g in &ws.idx {
                    ws.counts[g as usize] += 1;
                }
                ws.g_runs.clear();
                for (b, &c) in ws.counts.iter().enumerate() {
                    if c > 0 {
                        ws.g_runs.push(((b as f64 + 0.5) * bw, c));
                    }
                }
            } else {
                ws.idx.sort_unstable_by(f64::total_cmp);
                runs_of(ws.idx.iter().map(|&g| (g + 0.5) * bw), &mut ws.g_runs);
            }
            let h = &self.h_runs[self.h_start[i]..self.h_start[i + 1]];
            *o = emd_runs(h, self.w_h, self.mass_h, &ws.g_runs, w_g, mass_g)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emd::emd_1d_exact;
    use proptest::prelude::*;

    /// The reference: per object, the bin centres and weights built separately, then the
    /// closed-form EMD on the unsorted rows (what gazeintent.intent did per object).
    fn reference(
        points: &[f64],
        centres: &[f64],
        scales: &[f64],
        h_pos: &[f64],
        bw: f64,
    ) -> Vec<f64> {
        let n_obj = scales.len();
        let k = h_pos.len() / n_obj;
        let n = points.len() / 2;
        (0..n_obj)
            .map(|i| {
                let g: Vec<f64> = points
                    .chunks_exact(2)
                    .map(|p| {
                        let dx = p[0] - centres[2 * i];
                        let dy = p[1] - centres[2 * i + 1];
                        ((((dx * dx + dy * dy).sqrt()) / scales[i] / bw).floor() + 0.5) * bw
                    })
                    .collect();
                emd_1d_exact(
                    &h_pos[i * k..(i + 1) * k],
                    &vec![1.0 / k as f64; k],
                    &g,
                    &vec![1.0 / n as f64; n],
                )
                .unwrap()
            })
            .collect()
    }

    #[test]
    fn one_object_by_hand() {
        // Hypothesis: all mass in bin 0 (centre 0.5); window: half in bin 0, half in bin 2
        // (centre 2.5) → EMD = 0.5 · 2 = 1.
        let r = RadialEmd::new(&[0.0, 0.0], &[1.0], &[0.5, 0.5], 1.0).unwrap();
        let mut out = [0.0];
        r.distances(&[0.2, 0.1, 0.0, 2.7], &mut RadialWorkspace::new(), &mut out)
            .unwrap();
        assert_eq!(out[0], 1.0);
    }

    #[test]
    fn ties_and_far_points_agree_with_the_reference() {
        // Everything in the same few bins on both sides (ties between and within signatures),
        // then points so far that the bins are sorted instead of counted.
        let centres = [100.0, 100.0, 400.0, 50.0];
        let scales = [1.0, 0.001];
        let h_pos = [0.25, 0.25, 0.75, 0.25, 0.25, 0.25, 0.75, 0.75];
        let r = RadialEmd::new(&centres, &scales, &h_pos, 0.5).unwrap();
        let mut ws = RadialWorkspace::new();
        for pts in [
            vec![100.2, 100.0, 100.0, 100.1, 100.6, 100.0],
            vec![1e6, -3e5, 100.0, 100.0, 5e4, 7.0],
        ] {
            let mut out = [0.0; 2];
            r.distances(&pts, &mut ws, &mut out).unwrap();
            let want = reference(&pts, &centres, &scales, &h_pos, 0.5);
            assert_eq!(
                out.map(f64::to_bits),
                [want[0].to_bits(), want[1].to_bits()]
            );
        }
        let mut out = [0.0; 2];
        assert!(r.distances(&[1e200, 0.0], &mut ws, &mut out).is_err());
    }

    #[test]
    fn rejects_bad_input() {
        assert!(RadialEmd::new(&[], &[], &[], 1.0).is_err());
        assert!(RadialEmd::new(&[0.0, 0.0], &[0.0], &[0.5], 1.0).is_err());
        assert!(RadialEmd::new(&[0.0, 0.0], &[1.0], &[0.5], 0.0).is_err());
        assert!(RadialEmd::new(&[0.0, 0.0], &[1.0], &[f64::NAN], 1.0).is_err());
        assert!(RadialEmd::new(&[0.0, 0.0, 1.0, 1.0], &[1.0, 1.0], &[0.5, 0.5, 0.5], 1.0).is_err());
        let r = RadialEmd::new(&[0.0, 0.0], &[1.0], &[0.5], 1.0).unwrap();
        let mut ws = RadialWorkspace::new();
        assert!(r.distances(&[], &mut ws, &mut [0.0]).is_err());
        assert!(r
            .distances(&[1.0, f64::INFINITY], &mut ws, &mut [0.0])
            .is_err());
        assert!(r.distances(&[1.0, 1.0], &mut ws, &mut [0.0, 0.0]).is_err());
    }

    proptest! {
        #[test]
        fn equals_the_per_object_reference_bit_for_bit(
            n_obj in 1usize..7,
            k in 1usize..50,
            n in 1usize..50,
            bw in 0.01f64..0.5,
            seed in any::<u64>(),
        ) {
            let mut rng = crate::sampling::Xoshiro256StarStar::seed_from_u64(seed);
            let mut u = |a: f64, b: f64| a + (b - a) * rng.next_f64();
            let centres: Vec<f64> = (0..2 * n_obj).map(|_| u(0.0, 1280.0)).collect();
            let scales: Vec<f64> = (0..n_obj).map(|_| u(1e-3, 400.0)).collect();
            let h_pos: Vec<f64> = (0..n_obj * k).map(|_| ((u(0.0, 3.0) / bw).floor() + 0.5) * bw).collect();
            let points: Vec<f64> = (0..2 * n).map(|_| u(-50.0, 1330.0)).collect();
            let r = RadialEmd::new(&centres, &scales, &h_pos, bw).unwrap();
            let mut out = vec![0.0; n_obj];
            let mut ws = RadialWorkspace::new();
            r.distances(&points, &mut ws, &mut out).unwrap();
            let want = reference(&points, &centres, &scales, &h_pos, bw);
            for (a, b) in out.iter().zip(&want) {
                prop_assert_eq!(a.to_bits(), b.to_bits());
            }
            // The workspace carries nothing over: a second call with fewer points agrees too.
            let m = (n / 2).max(1);
            r.distances(&points[..2 * m], &mut ws, &mut out).unwrap();
            let want = reference(&points[..2 * m], &centres, &scales, &h_pos, bw);
            for (a, b) in out.iter().zip(&want) {
                prop_assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }
}
