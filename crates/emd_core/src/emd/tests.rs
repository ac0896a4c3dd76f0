//! Unit and property tests of the transportation simplex and the exact 1-D form.

use super::*;
use proptest::prelude::*;

fn pts<'a>(a: &'a [f64], b: &'a [f64], dim: usize) -> Ground<'a> {
    Ground::Points { a, b, dim }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

/// Row/column sums of a flow respect the masses and the total equals min(Σa, Σb).
fn check_flow(f: &[f64], wa: &[f64], wb: &[f64]) {
    let (m, n) = (wa.len(), wb.len());
    let total: f64 = wa.iter().sum::<f64>().min(wb.iter().sum());
    let scale = total.max(1e-300);
    assert!(f.iter().all(|&x| x >= 0.0));
    for i in 0..m {
        let s: f64 = f[i * n..(i + 1) * n].iter().sum();
        assert!(s <= wa[i] + 1e-9 * scale, "row {i}: {s} > {}", wa[i]);
    }
    for j in 0..n {
        let s: f64 = (0..m).map(|i| f[i * n + j]).sum();
        assert!(s <= wb[j] + 1e-9 * scale, "col {j}: {s} > {}", wb[j]);
    }
    let s: f64 = f.iter().sum();
    assert!(
        (s - total).abs() <= 1e-9 * scale,
        "total flow {s} != {total}"
    );
}

#[test]
fn identical_is_zero() {
    let p = [0.0, 1.0, 2.5];
    let w = [1.0, 2.0, 3.0];
    assert_eq!(emd(&w, &w, pts(&p, &p, 1)).unwrap(), 0.0);
}

#[test]
fn single_bins() {
    let d = emd(&[2.0], &[2.0], pts(&[1.0], &[4.0], 1)).unwrap();
    assert!((d - 3.0).abs() < 1e-15);
    // Unequal masses: all of the smaller mass moves, divided by that mass.
    let d = emd(&[5.0], &[2.0], pts(&[1.0], &[4.0], 1)).unwrap();
    assert!((d - 3.0).abs() < 1e-15);
}

#[test]
fn known_2d_value() {
    // Two unit masses at (0,0),(1,0) vs (0,1),(1,1): each moves 1.
    let a = [0.0, 0.0, 1.0, 0.0];
    let b = [1.0, 1.0, 0.0, 1.0];
    let d = emd(&[1.0, 1.0], &[1.0, 1.0], pts(&a, &b, 2)).unwrap();
    assert!((d - 1.0).abs() < 1e-14);
}

#[test]
fn partial_matching_takes_the_nearest_mass() {
    // a has 1 unit at 0; b has 1 unit at 0.5 and 1 unit at 10: only the near one is used.
    let d = emd(&[1.0], &[1.0, 1.0], pts(&[0.0], &[0.5, 10.0], 1)).unwrap();
    assert!((d - 0.5).abs() < 1e-15);
    let (d2, f) = emd_with_flow(&[1.0, 1.0], &[1.0], pts(&[0.5, 10.0], &[0.0], 1)).unwrap();
    assert!((d2 - 0.5).abs() < 1e-15);
    assert_eq!(f, vec![1.0, 0.0]);
}

#[test]
fn zero_weights_are_ignored_and_flow_is_in_original_indexing() {
    let pa = [0.0, 100.0, 1.0];
    let wa = [1.0, 0.0, 1.0];
    let pb = [5.0, 0.0, 1.0, -50.0];
    let wb = [0.0, 1.0, 1.0, 0.0];
    let (d, f) = emd_with_flow(&wa, &wb, pts(&pa, &pb, 1)).unwrap();
    assert!(d.abs() < 1e-15);
    assert_eq!(f.len(), 12);
    assert_eq!(f[1], 1.0); // a0 -> b1
    assert_eq!(f[2 * 4 + 2], 1.0); // a2 -> b2
    check_flow(&f, &wa, &wb);
}

#[test]
fn cost_matrix_input() {
    let c = [0.0, 2.0, 3.0, 1.0, 0.0, 4.0];
    let (d, f) = emd_with_flow(&[1.0, 1.0], &[1.0, 0.5, 0.5], Ground::Cost(&c)).unwrap();
    // Optimum: row0 -> col0 (0), row1 -> col1 0.5 (0), row1 -> col2 0.5 (4) = 2 → /2 = 1.
    assert!((d - 1.0).abs() < 1e-15, "{d}");
    check_flow(&f, &[1.0, 1.0], &[1.0, 0.5, 0.5]);
}

#[test]
fn errors_name_the_argument() {
    let e = emd(&[1.0, -1.0], &[1.0], pts(&[0.0, 1.0], &[0.0], 1)).unwrap_err();
    assert!(e.to_string().starts_with("w_a"), "{e}");
    let e = emd(&[0.0], &[1.0], pts(&[0.0], &[0.0], 1)).unwrap_err();
    assert!(e.to_string().contains("all weights are zero"), "{e}");
    let e = emd(&[1.0], &[1.0], pts(&[f64::NAN], &[0.0], 1)).unwrap_err();
    assert!(e.to_string().starts_with("pos_a"), "{e}");
    let e = emd(&[1.0], &[1.0], pts(&[0.0], &[0.0, 1.0], 1)).unwrap_err();
    assert!(e.to_string().starts_with("pos_b"), "{e}");
    let e = emd(&[1.0], &[1.0], Ground::Cost(&[1.0, 2.0])).unwrap_err();
    assert!(e.to_string().starts_with("cost"), "{e}");
    let e = emd_1d_exact(&[0.0], &[1.0], &[0.0], &[2.0]).unwrap_err();
    assert!(e.to_string().contains("use emd()"), "{e}");
}

#[test]
fn closed_form_1d_refuses_positions_too_far_apart_for_float64() {
    // Finite, but the gap between them overflows; and a zero mass difference across an
    // infinite gap would be 0 · inf = NaN: neither may come back as a distance.
    let e = emd_1d_exact(&[-1e308, 1e308], &[1.0, 1.0], &[-1e308, 1e308], &[1.0, 1.0]).unwrap_err();
    assert!(e.to_string().contains("too far apart"), "{e}");
    let e = emd_1d_exact(&[-1e308], &[1.0], &[1e308], &[1.0]).unwrap_err();
    assert!(e.to_string().starts_with("pos_a"), "{e}");
    // Large but representable spans still work.
    assert_eq!(
        emd_1d_exact(&[-1e300], &[1.0], &[1e300], &[1.0]).unwrap(),
        2e300
    );
}

#[test]
fn equal_positions_and_ties() {
    let pa = [1.0, 1.0, 1.0, 2.0];
    let wa = [1.0, 1.0, 1.0, 1.0];
    let pb = [2.0, 2.0, 1.0, 1.0];
    let d = emd(&wa, &wa, pts(&pa, &pb, 1)).unwrap();
    assert!((d - 0.25).abs() < 1e-15, "{d}");
    assert!((emd_1d_exact(&pa, &wa, &pb, &wa).unwrap() - 0.25).abs() < 1e-15);
}

#[test]
fn highly_degenerate_2d_grid() {
    // Integer grid points with unit weights: massive ties in costs and in flows.
    let mut a = Vec::new();
    let mut b = Vec::new();
    for x in 0..8 {
        for y in 0..8 {
            a.extend([x as f64, y as f64]);
            b.extend([(7 - y) as f64, x as f64]);
        }
    }
    let w = vec![1.0; 64];
    let d = emd(&w, &w, pts(&a, &b, 2)).unwrap();
    assert!(d.abs() < 1e-12, "same point sets permuted: {d}");
    let shifted: Vec<f64> = a
        .iter()
        .enumerate()
        .map(|(k, &v)| if k % 2 == 0 { v + 3.0 } else { v })
        .collect();
    let d = emd(&w, &w, pts(&a, &shifted, 2)).unwrap();
    // Moving a grid by 3 along x: no plan beats moving every point by 3 (the means differ by 3).
    assert!((d - 3.0).abs() < 1e-12, "{d}");
}

#[test]
fn solver_reuse_matches_fresh() {
    let mut s = Solver::new();
    let a = [0.0, 1.0, 2.0, 3.0, 4.0];
    let b = [0.5, 3.5];
    let d1 = s
        .emd(&[1.0, 2.0, 3.0, 4.0, 5.0], &[7.0, 8.0], pts(&a, &b, 1))
        .unwrap();
    let _ = s
        .emd(
            &[1.0; 4],
            &[1.0; 4],
            pts(&[0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0], &[1.0; 8], 2),
        )
        .unwrap();
    let d2 = s
        .emd(&[1.0, 2.0, 3.0, 4.0, 5.0], &[7.0, 8.0], pts(&a, &b, 1))
        .unwrap();
    assert_eq!(d1, d2);
    assert_eq!(
        d1,
        emd(&[1.0, 2.0, 3.0, 4.0, 5.0], &[7.0, 8.0], pts(&a, &b, 1)).unwrap()
    );
}

#[test]
fn sorted_1d_equal_mass_needs_no_pivot() {
    // With the optimality test forced on (release builds skip it on this provably optimal basis).
    let mut s = Solver::new().verify_optimality(true);
    let pa: Vec<f64> = (0..64).map(|i| i as f64 * 0.7).collect();
    let pb: Vec<f64> = (0..64)
        .map(|i| (i as f64 * 1.3).sin() * 20.0 + 20.0)
        .collect();
    let wa: Vec<f64> = (0..64).map(|i| ((i * 7) % 5) as f64 + 1.0).collect();
    let total: f64 = wa.iter().sum();
    let wb: Vec<f64> = vec![total / 64.0; 64];
    let d = s.emd(&wa, &wb, pts(&pa, &pb, 1)).unwrap();
    assert_eq!(
        s.iterations(),
        0,
        "north-west corner on sorted positions is optimal (Monge)"
    );
    assert!(rel(d, emd_1d_exact(&pa, &wa, &pb, &wb).unwrap()) < 1e-12);
}

fn sig1d(max_len: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    prop::collection::vec((-50i32..50, 0u32..6), 1..max_len).prop_filter_map("non-zero mass", |v| {
        if v.iter().all(|&(_, w)| w == 0) {
            return None;
        }
        Some((
            v.iter().map(|&(p, _)| p as f64 * 0.25).collect(),
            v.iter().map(|&(_, w)| w as f64).collect(),
        ))
    })
}

fn sig2d(max_len: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    prop::collection::vec((-20.0f64..20.0, -20.0f64..20.0, 0.0f64..3.0), 1..max_len).prop_map(|v| {
        let mut w: Vec<f64> = v
            .iter()
            .map(|t| if t.2 < 0.5 { 0.0 } else { t.2 })
            .collect();
        if w.iter().all(|&x| x == 0.0) {
            w[0] = 1.0;
        }
        (v.iter().flat_map(|t| [t.0, t.1]).collect(), w)
    })
}

/// Rescale weights of `w` so that they sum to `target`.
fn rescale(w: &[f64], target: f64) -> Vec<f64> {
    let s: f64 = w.iter().sum();
    w.iter().map(|&x| x * target / s).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn simplex_equals_closed_form_1d((pa, wa) in sig1d(40), (pb, wb) in sig1d(40)) {
        let wb = rescale(&wb, wa.iter().sum());
        let (d, f) = emd_with_flow(&wa, &wb, pts(&pa, &pb, 1)).unwrap();
        let exact = emd_1d_exact(&pa, &wa, &pb, &wb).unwrap();
        prop_assert!((d - exact).abs() <= 1e-9 * exact.max(1e-3), "simplex {} exact {}", d, exact);
        check_flow(&f, &wa, &wb);
    }

    #[test]
    fn north_west_corner_is_verified_optimal_1d((pa, wa) in sig1d(40), (pb, wb) in sig1d(40)) {
        // The lean path (no cost matrix, no optimality test) must agree exactly with the path that
        // builds the cost matrix and prices every cell, and the latter must find nothing to pivot.
        let wb = rescale(&wb, wa.iter().sum());
        let mut checked = Solver::new().verify_optimality(true);
        let d_checked = checked.emd(&wa, &wb, pts(&pa, &pb, 1)).unwrap();
        prop_assert_eq!(checked.iterations(), 0);
        let d_lean = Solver::new().verify_optimality(false).emd(&wa, &wb, pts(&pa, &pb, 1)).unwrap();
        prop_assert_eq!(d_lean, d_checked);
    }

    #[test]
    fn simplex_equals_closed_form_1d_via_cost_matrix((pa, wa) in sig1d(30), (pb, wb) in sig1d(30)) {
        // A cost matrix hides the 1-D structure: the solver starts from the modified row-minimum
        // basis and pivots.
        let wb = rescale(&wb, wa.iter().sum());
        let c: Vec<f64> = pa.iter().flat_map(|&x| pb.iter().map(move |&y| (x - y).abs())).collect();
        let d = emd(&wa, &wb, Ground::Cost(&c)).unwrap();
        let exact = emd_1d_exact(&pa, &wa, &pb, &wb).unwrap();
        prop_assert!((d - exact).abs() <= 1e-9 * exact.max(1e-3), "simplex {} exact {}", d, exact);
    }

    #[test]
    fn metric_properties_2d((pa, wa) in sig2d(30), (pb, wb) in sig2d(30), (pc, wc) in sig2d(30)) {
        let wb = rescale(&wb, wa.iter().sum());
        let wc = rescale(&wc, wa.iter().sum());
        let mut s = Solver::new();
        let ab = s.emd(&wa, &wb, pts(&pa, &pb, 2)).unwrap();
        let ba = s.emd(&wb, &wa, pts(&pb, &pa, 2)).unwrap();
        let bc = s.emd(&wb, &wc, pts(&pb, &pc, 2)).unwrap();
        let ac = s.emd(&wa, &wc, pts(&pa, &pc, 2)).unwrap();
        let aa = s.emd(&wa, &wa, pts(&pa, &pa, 2)).unwrap();
        prop_assert!(ab >= 0.0);
        prop_assert!((ab - ba).abs() <= 1e-9 * ab.max(1e-3), "asymmetric {} {}", ab, ba);
        prop_assert!(aa.abs() <= 1e-12, "self distance {}", aa);
        prop_assert!(ac <= ab + bc + 1e-9 * (ab + bc), "triangle {} > {} + {}", ac, ab, bc);
    }

    #[test]
    fn unequal_masses_flow_is_feasible((pa, wa) in sig2d(40), (pb, wb) in sig2d(40)) {
        let (d, f) = emd_with_flow(&wa, &wb, pts(&pa, &pb, 2)).unwrap();
        prop_assert!(d >= 0.0);
        check_flow(&f, &wa, &wb);
        // The value is the flow's cost over the total flow.
        let n = wb.len();
        let mut work = 0.0;
        for i in 0..wa.len() {
            for j in 0..n {
                let dx = pa[2 * i] - pb[2 * j];
                let dy = pa[2 * i + 1] - pb[2 * j + 1];
                work += f[i * n + j] * (dx * dx + dy * dy).sqrt();
            }
        }
        let total = wa.iter().sum::<f64>().min(wb.iter().sum());
        prop_assert!((work / total - d).abs() <= 1e-9 * d.max(1e-3));
        // Symmetric also with unequal masses (the dummy swaps sides).
        let d2 = emd(&wb, &wa, pts(&pb, &pa, 2)).unwrap();
        prop_assert!((d - d2).abs() <= 1e-9 * d.max(1e-3));
    }

    #[test]
    fn unequal_masses_1d_scale_invariance((pa, wa) in sig1d(30), (pb, wb) in sig1d(30), k in 1.5f64..4.0) {
        // Scaling both signatures by the same factor leaves the EMD unchanged.
        let d = emd(&wa, &wb, pts(&pa, &pb, 1)).unwrap();
        let d2 = emd(&rescale(&wa, k * wa.iter().sum::<f64>()), &rescale(&wb, k * wb.iter().sum::<f64>()), pts(&pa, &pb, 1)).unwrap();
        prop_assert!((d - d2).abs() <= 1e-9 * d.max(1e-3));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn initial_basis_rules_agree((pa, wa) in sig2d(40), (pb, wb) in sig2d(40)) {
        let g = pts(&pa, &pb, 2);
        // The modified row minimum, with the tree checked after every pivot, balanced and not
        // (unequal masses fall back to the plain rule).
        for k in [1.0, 1.7] {
            let wb = rescale(&wb, wa.iter().sum::<f64>() * k);
            let d_plain = Solver::with_initial_basis(InitialBasis::RowMinimum).emd(&wa, &wb, g).unwrap();
            let mut s = Solver::with_initial_basis(InitialBasis::ModifiedRowMinimum).verify_optimality(true);
            let d_mod = s.emd(&wa, &wb, g).unwrap();
            prop_assert!(rel(d_mod, d_plain) < 1e-9, "k={}: {} vs {}", k, d_mod, d_plain);
            let mut f = Vec::new();
            s.flow_into(&mut f);
            check_flow(&f, &wa, &wb);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn bland_rule_reaches_the_same_optimum((pa, wa) in sig2d(25), (pb, wb) in sig2d(25)) {
        // Integer-rounded coordinates: many ties, i.e. degenerate pivots for Bland's rule to handle.
        let pa: Vec<f64> = pa.iter().map(|v| (v / 8.0).round()).collect();
        let pb: Vec<f64> = pb.iter().map(|v| (v / 8.0).round()).collect();
        let g = pts(&pa, &pb, 2);
        let d = Solver::new().emd(&wa, &wb, g).unwrap();
        let mut s = Solver::new().bland_only(true);
        let (db, f) = (s.emd(&wa, &wb, g).unwrap(), { let mut f = Vec::new(); s.flow_into(&mut f); f });
        prop_assert!(s.bland_pivots() == s.iterations());
        prop_assert!((d - db).abs() <= 1e-9 * d.max(1e-3), "{} vs {}", d, db);
        check_flow(&f, &wa, &wb);
    }
}

#[test]
fn degenerate_runs_switch_to_bland_and_finish() {
    // Unit masses on a small lattice vs the same lattice shifted: ties everywhere; the
    // degenerate-run fallback must keep the solver finite and optimal.
    let mut a = Vec::new();
    let mut b = Vec::new();
    for x in 0..12 {
        for y in 0..12 {
            a.extend([x as f64, y as f64]);
            b.extend([((x + 5) % 12) as f64, ((y * 7) % 12) as f64]);
        }
    }
    let w = vec![1.0; 144];
    let mut s = Solver::new();
    let d = s.emd(&w, &w, pts(&a, &b, 2)).unwrap();
    let d_bland = Solver::new()
        .bland_only(true)
        .emd(&w, &w, pts(&a, &b, 2))
        .unwrap();
    assert!((d - d_bland).abs() <= 1e-9 * d);
}

#[test]
fn oversized_problem_is_refused_not_aborted() {
    let w = vec![1.0; 1 << 14];
    let p = vec![0.0; 1 << 14];
    let e = emd(&w, &w, pts(&p, &p, 1)).unwrap_err();
    assert!(e.to_string().contains("cell limit"), "{e}");
}

#[test]
fn extreme_mass_ratio_keeps_the_tiny_side_fully_matched() {
    // The tiny mass must travel in full (distance 1); the hypothesis fuzzer found inf when the
    // rounding residue of Σa − Σb landed on the real column. Ratios beyond MAX_MASS_RATIO are
    // refused.
    for wb in [1e-3, 5e-3, 1e-2] {
        let (d, f) = emd_with_flow(
            &[1.4248115925778961, 510.724784267641],
            &[wb],
            pts(&[1.0, 1.0], &[0.0], 1),
        )
        .unwrap();
        assert_eq!(d, 1.0, "wb = {wb}");
        assert!(f.iter().sum::<f64>() <= wb);
        let d2 = emd(
            &[wb],
            &[1.4248115925778961, 510.724784267641],
            pts(&[0.0], &[1.0, 1.0], 1),
        )
        .unwrap();
        assert_eq!(d2, 1.0, "swapped, wb = {wb}");
    }
    for wb in [5e-324, 1e-300, 1e-20] {
        let e = emd(
            &[1.4248115925778961, 510.724784267641],
            &[wb],
            pts(&[1.0, 1.0], &[0.0], 1),
        )
        .unwrap_err();
        assert!(e.to_string().contains("differ by more than"), "{e}");
    }
    // Large entries on the big side with a moderate ratio of the sums stay exact.
    let d = emd(&[1.0], &[1e5, 1.0], pts(&[0.0], &[1.0, 0.0], 1)).unwrap();
    assert_eq!(d, 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// One workspace solving a sequence of problems of changing shape (larger first, unequal
    /// masses with dummy rows/columns, cost matrices) returns exactly what fresh workspaces do:
    /// nothing stale (cost buffer, tree, potentials) leaks between solves.
    #[test]
    fn reused_workspace_equals_fresh(
        probs in prop::collection::vec((sig2d(30), sig2d(30), 0.3f64..3.0, any::<bool>()), 1..6)
    ) {
        let mut s = Solver::new();
        for ((pa, wa), (pb, wb), k, as_cost) in &probs {
            let wb = rescale(wb, wa.iter().sum::<f64>() * k);
            let (m, n) = (wa.len(), wb.len());
            let c: Vec<f64> = (0..m * n).map(|t| {
                let (i, j) = (t / n, t % n);
                ((pa[2 * i] - pb[2 * j]).powi(2) + (pa[2 * i + 1] - pb[2 * j + 1]).powi(2)).sqrt()
            }).collect();
            let g = if *as_cost { Ground::Cost(&c) } else { pts(pa, pb, 2) };
            let reused = s.emd(wa, &wb, g).unwrap();
            let fresh = Solver::new().emd(wa, &wb, g).unwrap();
            prop_assert_eq!(reused, fresh);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Every kernel set this CPU runs (portable, AVX2, AVX-512: cost matrix, row-minimum basis,
    /// pricing; lengths up to 70 leave remainders for 4 and 8 lanes) computes the same costs
    /// bit for bit and reaches the same optimum with the tree checked after every pivot; kernels
    /// with the same block size choose the same entering cells (same pivot count).
    #[test]
    fn pricing_kernels_agree(
        (pa, wa) in prop_oneof![sig2d(70), lattice2d(9)],
        (pb, wb) in prop_oneof![sig2d(70), lattice2d(9)],
        k in prop_oneof![Just(1.0f64), 0.5f64..2.0],
    ) {
        let wb = rescale(&wb, wa.iter().sum::<f64>() * k);
        let g = pts(&pa, &pb, 2);
        let mut s = Solver::new().verify_optimality(true);
        s.isa_override = Some(Isa::Portable);
        let (d0, it0) = (s.emd(&wa, &wb, g).unwrap(), s.iterations());
        let cost0 = s.cost[..s.m * s.n].to_vec();
        for isa in Isa::runnable() {
            s.isa_override = Some(isa);
            let d = s.emd(&wa, &wb, g).unwrap();
            // The vector cost kernels compute the same bits as the portable one.
            prop_assert!(s.cost[..s.m * s.n].iter().zip(&cost0).all(|(x, y)| x.to_bits() == y.to_bits()), "{:?}", isa);
            prop_assert!(rel(d, d0) < 1e-12, "{:?}: {} vs portable {}", isa, d, d0);
            if s.rows_per_block == Solver::rows_per_block_for(Isa::Portable, s.m, s.n) {
                prop_assert_eq!(s.iterations(), it0, "{:?}", isa);
            }
        }
    }
}

fn lattice2d(max_side: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    // Integer lattice points with small integer weights: many equal costs and degenerate pivots.
    (
        1..=max_side,
        1..=max_side,
        prop::collection::vec(0u32..3, 1..64),
    )
        .prop_map(|(w, h, ws)| {
            let k = ws.len().min(w * h);
            let mut wt: Vec<f64> = ws[..k].iter().map(|&x| x as f64).collect();
            if wt.iter().all(|&x| x == 0.0) {
                wt[0] = 1.0;
            }
            (
                (0..k)
                    .flat_map(|t| [(t % w) as f64, (t / w) as f64])
                    .collect(),
                wt,
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// With verification on, the thread/size/potential invariants of the basis tree are checked
    /// after every pivot (an inconsistency is returned as NotOptimal, failing the unwrap), on
    /// random and on degenerate lattice problems, balanced and unbalanced; the value matches the
    /// unverified solve exactly and a Bland-only solve to rounding.
    #[test]
    fn basis_tree_stays_consistent(
        (pa, wa) in prop_oneof![sig2d(40), lattice2d(8)],
        (pb, wb) in prop_oneof![sig2d(40), lattice2d(8)],
        k in prop_oneof![Just(1.0f64), 0.5f64..2.0],
    ) {
        let wb = rescale(&wb, wa.iter().sum::<f64>() * k);
        let mut s = Solver::new().verify_optimality(true);
        let d = s.emd(&wa, &wb, pts(&pa, &pb, 2)).unwrap();
        prop_assert_eq!(d, Solver::new().verify_optimality(false).emd(&wa, &wb, pts(&pa, &pb, 2)).unwrap());
        let d_bland = Solver::new().bland_only(true).emd(&wa, &wb, pts(&pa, &pb, 2)).unwrap();
        prop_assert!(rel(d, d_bland) < 1e-9, "{} vs Bland {}", d, d_bland);
    }
}

/// The column locators (portable with 4 and 8 lanes, AVX-512 bit masks when the CPU has it) find
/// the first column attaining a value, across chunk and 64-column boundaries, and return the
/// fallback when no column does.
#[test]
fn column_locators_agree() {
    for n in [1usize, 3, 7, 8, 9, 63, 64, 65, 72, 127, 128, 130] {
        let row: Vec<f64> = (0..n).map(|j| ((j * 37) % 11) as f64).collect();
        let sub: Vec<f64> = (0..n).map(|j| ((j * 5) % 3) as f64 * 0.5).collect();
        for t in 0..n {
            let target = row[t] - sub[t];
            let want = (0..n).position(|j| row[j] - sub[j] == target).unwrap();
            assert_eq!(
                first_equal::<4>(&row, &sub, target, NONE),
                want,
                "n={n} t={t}"
            );
            assert_eq!(
                first_equal::<8>(&row, &sub, target, NONE),
                want,
                "n={n} t={t}"
            );
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F (checked above).
                assert_eq!(
                    unsafe { first_equal_avx512(&row, &sub, target, NONE) },
                    want,
                    "n={n} t={t}"
                );
            }
        }
        assert_eq!(first_equal::<4>(&row, &sub, -1e9, 77), 77);
        assert_eq!(first_equal::<8>(&row, &sub, -1e9, 77), 77);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: as above.
            assert_eq!(unsafe { first_equal_avx512(&row, &sub, -1e9, 77) }, 77);
        }
    }
}

#[test]
fn overflowing_costs_are_refused_not_returned_as_inf() {
    // Every entry finite, but the transport cost (and the duals) overflow float64.
    let c = [1e308, -1e308, -1e308, 1e308];
    let e = emd(&[1.0, 1.0], &[1.0, 1.0], Ground::Cost(&c)).unwrap_err();
    assert!(e.to_string().starts_with("cost"), "{e}");
    // Positions whose distances overflow.
    let e = emd(&[1.0], &[1.0], pts(&[-1e308], &[1e308], 1)).unwrap_err();
    assert!(e.to_string().starts_with("pos_a"), "{e}");
    // Large but representable costs still solve.
    let c = [1e300, 0.0, 0.0, 1e300];
    assert_eq!(
        emd(&[1.0, 1.0], &[1.0, 1.0], Ground::Cost(&c)).unwrap(),
        0.0
    );
}
