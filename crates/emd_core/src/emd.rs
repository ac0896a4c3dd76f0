//! Earth Mover's Distance (Rubner, Tomasi & Guibas 2000) by the transportation simplex, in `f64`,
//! plus the exact closed form for 1-D signatures of equal mass.
//!
//! # Problem
//! Supplies `a` (m), demands `b` (n), ground distances `c` (m×n). The EMD is
//! `min Σ c_ij f_ij / Σ f_ij` over flows `f ≥ 0` with row sums ≤ `a_i`, column sums ≤ `b_j` and a
//! total flow of `min(Σa, Σb)`. Unequal masses are balanced by a dummy sink (or source) that takes
//! the excess at zero cost, so the result is divided by the *total flow* `min(Σa, Σb)` as in Rubner's
//! paper (cv2.EMD divides by `max`, which is not the paper's definition).
//!
//! # Method
//! Zero weights are dropped first. The initial basic feasible solution is the north-west-corner rule
//! for 1-D signatures of equal mass sorted by position (the cost `|x − y|` is then a Monge matrix, so
//! that basis is already optimal — Hoffman 1963 — and the first optimality test ends the solve; its
//! potentials follow along the staircase without building the tree; release builds skip even the
//! cost matrix and the optimality test there, [`Solver::verify_optimality`] forces both), and
//! otherwise the modified row-minimum rule (rows round-robin, one allocation per visit) for equal
//! masses, the plain row-minimum rule when a dummy line takes the excess (Vogel's approximation
//! was measured too: it saves pivots but costs more than it saves on the signatures measured, so
//! it is not offered; see docs/benchmarks.md). Each basis is a spanning
//! tree on the m+n row/column nodes with exactly m+n−1 basic cells (degenerate zero-flow cells are
//! kept), stored network-simplex style: parent and parent cell, a cyclic preorder thread, subtree
//! sizes and the last node of each subtree. The cycle of an entering cell is found by climbing
//! from its two ends (always from the smaller subtree) to their join; a pivot re-roots only the
//! cut-off subtree's stem, re-links its preorder segment after the new parent, and shifts the
//! dual potentials (`u_i + v_j = c_ij`) of the smaller side of the cut by one constant (walking
//! that preorder run from both ends at once). Pricing is a block search over the reduced costs
//! `c_ij − u_i − v_j` (a few rows at a time, resuming where the last search stopped, the most
//! negative cell of the first block that has one enters). The leaving cell is the blocking cell
//! of the cycle closed by the entering cell. The pivot's data-dependent choices (climbing side,
//! leaving cell, which ancestors change) are selects rather than branches, since they mispredict.
//! The cost matrix, the row-minimum basis and the pricing run on the widest vector unit the CPU
//! has (AVX-512, AVX2, or portable code; detected once per process; all compute the same costs
//! bit for bit, and the AVX-512 kernel searches blocks four times larger).
//! After a run of degenerate pivots (zero step) the solver switches to Bland's rule (lowest-index
//! entering and leaving cells), which cannot cycle, until a pivot makes progress again. The solver
//! stops only when no reduced cost is below `−tol` (`tol` relative to the largest |cost|); if the
//! iteration cap is ever hit it returns [`CoreError::NotOptimal`], never a suboptimal value.
//!
//! All buffers live in a [`Solver`] that can be reused across pairs (no allocation once warm).

use crate::error::{CoreError, Result};

const NONE: usize = usize::MAX;

/// Largest accepted ratio of the two total masses. Flows are exact only to ~ε·max(Σa, Σb), while
/// the EMD divides by min(Σa, Σb); beyond this ratio the smaller signature is no longer resolved
/// reliably in double precision, so the solver refuses instead of returning a wrong value.
pub const MAX_MASS_RATIO: f64 = 1e6;

/// Largest `m × n` the solver accepts (16 M cells: a 128 MB dense cost matrix, e.g. 4096 × 4096).
pub const MAX_CELLS: usize = 1 << 24;

/// How the ground distance is given.
#[derive(Debug, Clone, Copy)]
pub enum Ground<'a> {
    /// Positions, `dim` coordinates per entry (row-major); Euclidean ground distance.
    Points {
        a: &'a [f64],
        b: &'a [f64],
        dim: usize,
    },
    /// A caller-given cost matrix, row-major `m × n` (m = len of weights a, n = len of weights b).
    Cost(&'a [f64]),
}

/// Validate a weight vector: finite, non-negative, not all zero. Returns its sum.
pub fn check_weights(arg: &'static str, w: &[f64]) -> Result<f64> {
    if w.is_empty() {
        return Err(CoreError::invalid(arg, "is empty"));
    }
    let mut s = 0.0;
    for (k, &x) in w.iter().enumerate() {
        if !x.is_finite() {
            return Err(CoreError::invalid(
                arg,
                format!("contains a non-finite weight ({x}) at index {k}"),
            ));
        }
        if x < 0.0 {
            return Err(CoreError::invalid(
                arg,
                format!("contains a negative weight ({x}) at index {k}"),
            ));
        }
        s += x;
    }
    if s <= 0.0 {
        return Err(CoreError::invalid(
            arg,
            "all weights are zero (empty signature)",
        ));
    }
    if !s.is_finite() {
        return Err(CoreError::invalid(arg, "the sum of the weights overflows"));
    }
    Ok(s)
}

/// Validate positions: `n·dim` finite values.
pub fn check_positions(arg: &'static str, p: &[f64], n: usize, dim: usize) -> Result<()> {
    if dim == 0 {
        return Err(CoreError::invalid(arg, "point dimension must be >= 1"));
    }
    if p.len() != n * dim {
        return Err(CoreError::invalid(
            arg,
            format!(
                "has {} values, expected {} (= {n} weights × dimension {dim})",
                p.len(),
                n * dim
            ),
        ));
    }
    if let Some(k) = p.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::invalid(
            arg,
            format!("contains a non-finite value ({}) at flat index {k}", p[k]),
        ));
    }
    Ok(())
}

/// Rule for the initial basic feasible solution of the non-1-D (or unequal-mass) case.
///
/// Measured on random 2-D signatures (see docs/benchmarks.md): Vogel's approximation needs the
/// fewest pivots but costs far more than it saves (so it is not one of the rules); the modified row minimum needs ~10 % fewer
/// pivots than the plain row rule for the same setup work (64 points: 193 vs 215 pivots, −11 %
/// wall time), so `Auto` uses it wherever no dummy line balances the masses.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub enum InitialBasis {
    /// North-west corner for sorted 1-D equal-mass signatures (optimal there); else the modified
    /// row minimum for equal masses, the row minimum when a dummy line takes the excess.
    #[default]
    Auto,
    /// Each row in turn is served from its cheapest active columns until it is exhausted.
    RowMinimum,
    /// Rows visited round-robin, each visit serving one allocation at the row's cheapest active
    /// column (the row minimum for unequal masses, whose dummy line must be served last).
    ModifiedRowMinimum,
}

/// Reusable workspace of the transportation simplex.
#[derive(Debug, Default, Clone)]
pub struct Solver {
    initial_basis: InitialBasis,
    bland_only: bool,
    // Run the optimality test even where the basis is provably optimal (north-west corner on
    // sorted 1-D equal masses); on in debug builds and when asked (tests).
    verify: Option<bool>,
    bland_pivots: usize,
    // Problem size after filtering zero weights, including a dummy line if any.
    m: usize,
    n: usize,
    m_orig: usize,
    n_orig: usize,
    dummy_row: bool,
    dummy_col: bool,
    row_orig: Vec<usize>,
    col_orig: Vec<usize>,
    sup: Vec<f64>,
    dem: Vec<f64>,
    cost: Vec<f64>,
    // Column positions, coordinate-major, for building the cost matrix.
    col_pos_t: Vec<f64>,
    // Basis: m+n−1 cells.
    e_row: Vec<usize>,
    e_col: Vec<usize>,
    e_flow: Vec<f64>,
    e_cost: Vec<f64>,
    // Basis tree (nodes 0..m rows, m..m+n columns), rooted at node 0.
    parent: Vec<usize>,
    pedge: Vec<usize>,
    thread: Vec<usize>,
    rev_thread: Vec<usize>,
    succ: Vec<usize>,
    last: Vec<usize>,
    pot: Vec<f64>,
    // Sign bit of the potential shift per node: 0 for rows, 1 << 63 for columns.
    sign_bit: Vec<u64>,
    adj_start: Vec<usize>,
    adj: Vec<usize>,
    stack: Vec<usize>,
    path_a: Vec<usize>,
    path_b: Vec<usize>,
    // Row-minimum bookkeeping: the rows still to serve, and 0 / −∞ per active / retired column.
    row_on: Vec<bool>,
    col_mask: Vec<f64>,
    price_row: usize,
    // Pricing kernel of the current solve, and a test-only override of the detected one.
    isa: Isa,
    isa_override: Option<Isa>,
    // Rows per pricing block: about sqrt(m·n) cells (set once per solve).
    rows_per_block: usize,
    staircase: bool,
    lean: bool,
    total_flow: f64,
    iterations: usize,
}

/// Unchecked read of `s[i]` for the pivot's hot loops. Every index there is a node (< m+n) or a
/// basic cell (< m+n−1) taken from the basis tree, whose invariants `build_tree` establishes,
/// `rehang` keeps, and debug builds and verifying solves check after every pivot
/// (`tree_is_consistent`); the bound itself is asserted in debug builds.
#[inline(always)]
fn at<T: Copy>(s: &[T], i: usize) -> T {
    debug_assert!(i < s.len(), "index {i} out of bounds ({})", s.len());
    // SAFETY: see above; i < s.len() by the basis-tree invariants.
    unsafe { *s.get_unchecked(i) }
}

/// Unchecked `&mut s[i]` (see [`at`]).
#[inline(always)]
fn at_mut<T>(s: &mut [T], i: usize) -> &mut T {
    debug_assert!(i < s.len(), "index {i} out of bounds ({})", s.len());
    // SAFETY: as for `at`.
    unsafe { s.get_unchecked_mut(i) }
}

/// `min_j row[j] − vs[j]` with `L` independent lanes (one vector register of the target ISA;
/// the running minimum is the first operand so the select maps onto MINPD in place), plain
/// comparisons (the values are finite).
#[inline(always)]
fn row_min_minus<const L: usize>(row: &[f64], vs: &[f64]) -> f64 {
    let mut lanes = [f64::INFINITY; L];
    let (rc, rv) = (row.chunks_exact(L), vs.chunks_exact(L));
    let (tc, tv) = (rc.remainder(), rv.remainder());
    for (cl, vl) in rc.zip(rv) {
        for l in 0..L {
            let d = cl[l] - vl[l];
            lanes[l] = if lanes[l] < d { lanes[l] } else { d };
        }
    }
    let mut cmin = lanes_min(&lanes);
    for (&c, &v) in tc.iter().zip(tv) {
        let d = c - v;
        cmin = if d < cmin { d } else { cmin };
    }
    cmin
}

/// First `j` with `row[j] − sub[j] == target` (the caller knows one exists; `fallback` if not):
/// `L` comparisons per chunk gathered into a bit mask, one branch per chunk.
#[inline(always)]
fn first_equal<const L: usize>(row: &[f64], sub: &[f64], target: f64, fallback: usize) -> usize {
    let (rc, rs) = (row.chunks_exact(L), sub.chunks_exact(L));
    let (tc, ts) = (rc.remainder(), rs.remainder());
    for (k, (cl, sl)) in rc.zip(rs).enumerate() {
        let mut bits = 0u32;
        for l in 0..L {
            bits |= ((cl[l] - sl[l] == target) as u32) << l;
        }
        if bits != 0 {
            return k * L + bits.trailing_zeros() as usize;
        }
    }
    let body = row.len() - tc.len();
    tc.iter()
        .zip(ts)
        .position(|(&c, &s)| c - s == target)
        .map_or(fallback, |t| body + t)
}

/// [`first_equal`] through the AVX-512 version in the 8-lane kernels.
#[inline(always)]
fn locate_equal<const L: usize>(row: &[f64], sub: &[f64], target: f64, fallback: usize) -> usize {
    #[cfg(target_arch = "x86_64")]
    if L == 8 {
        // SAFETY: the 8-lane instantiations run only inside the AVX-512 kernels, which
        // `Isa::detect` selects only on CPUs with AVX-512F.
        return unsafe { first_equal_avx512(row, sub, target, fallback) };
    }
    first_equal::<L>(row, sub, target, fallback)
}

/// [`first_equal`] for AVX-512: the comparison masks of eight chunks (64 columns) are gathered
/// into one word, so a row of up to 64 columns is searched without a data-dependent branch.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f")]
unsafe fn first_equal_avx512(row: &[f64], sub: &[f64], target: f64, fallback: usize) -> usize {
    use std::arch::x86_64::*;
    let n = row.len().min(sub.len());
    let t = _mm512_set1_pd(target);
    let mut k = 0;
    while k + 64 <= n {
        let mut bits = 0u64;
        for c in 0..8 {
            // SAFETY: k + 8c + 8 ≤ n for c < 8, within both slices.
            let (x, y) = unsafe {
                (
                    _mm512_loadu_pd(row.as_ptr().add(k + 8 * c)),
                    _mm512_loadu_pd(sub.as_ptr().add(k + 8 * c)),
                )
            };
            bits |= (_mm512_cmp_pd_mask::<_CMP_EQ_OQ>(_mm512_sub_pd(x, y), t) as u64) << (8 * c);
        }
        if bits != 0 {
            return k + bits.trailing_zeros() as usize;
        }
        k += 64;
    }
    k + first_equal::<8>(&row[k..n], &sub[k..n], target, fallback.wrapping_sub(k))
}

/// Pairwise minimum of the lanes (plain comparisons: the values are finite).
#[inline(always)]
fn lanes_min<const L: usize>(lanes: &[f64; L]) -> f64 {
    let mut w = *lanes;
    let mut k = L;
    while k > 1 {
        k /= 2;
        for l in 0..k {
            w[l] = if w[l + k] < w[l] { w[l + k] } else { w[l] };
        }
    }
    w[0]
}

/// Vector instruction set of the pricing kernel, detected once per process.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
enum Isa {
    #[default]
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Isa {
    /// Eight f64 lanes per vector (AVX-512).
    fn is_wide(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            self == Isa::Avx512
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }

    fn detect() -> Isa {
        static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *ISA.get_or_init(|| {
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx512f") {
                    return Isa::Avx512;
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    return Isa::Avx2;
                }
            }
            Isa::Portable
        })
    }

    /// Every kernel this CPU can run (for tests comparing them).
    #[cfg(test)]
    fn runnable() -> Vec<Isa> {
        let mut v = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                v.push(Isa::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                v.push(Isa::Avx512);
            }
        }
        v
    }
}

/// Outcome of the balance of the filtered masses.
fn balanced(sa: f64, sb: f64) -> bool {
    (sa - sb).abs() <= 1e-12 * sa.max(sb)
}

impl Solver {
    /// A new, empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Use Bland's rule for every pivot (slow; exercises the anti-cycling path in tests).
    pub fn bland_only(mut self, on: bool) -> Self {
        self.bland_only = on;
        self
    }

    /// Always build the full cost matrix and run the optimality test, also for sorted 1-D
    /// equal-mass signatures, where the north-west-corner basis is optimal by the Monge property
    /// (Hoffman 1963) and release builds skip the test. Default: on in debug builds only.
    pub fn verify_optimality(mut self, on: bool) -> Self {
        self.verify = Some(on);
        self
    }

    fn verifying(&self) -> bool {
        self.verify.unwrap_or(cfg!(debug_assertions))
    }

    /// Number of pivots of the last solve that used Bland's rule.
    pub fn bland_pivots(&self) -> usize {
        self.bland_pivots
    }

    /// A workspace using the given initial-basis rule for the general case (the sorted 1-D
    /// equal-mass case always starts from the north-west corner).
    pub fn with_initial_basis(initial_basis: InitialBasis) -> Self {
        Self {
            initial_basis,
            ..Self::default()
        }
    }

    /// Number of simplex pivots of the last solve (0 when the initial basis was optimal).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// EMD between weights `wa` and `wb` with the given ground distance.
    ///
    /// Positions/costs and weights are validated; errors name the offending argument.
    pub fn emd(&mut self, wa: &[f64], wb: &[f64], ground: Ground<'_>) -> Result<f64> {
        let sa = check_weights("w_a", wa)?;
        let sb = check_weights("w_b", wb)?;
        let (m0, n0) = (wa.len(), wb.len());
        if sa.max(sb) > MAX_MASS_RATIO * sa.min(sb) {
            return Err(CoreError::invalid(
                "w_b",
                format!("total masses {sa:e} and {sb:e} differ by more than a factor {MAX_MASS_RATIO:e}; rescale the signatures (the partial EMD is not resolvable in float64)"),
            ));
        }
        // The dense cost matrix must fit in memory: refuse instead of aborting on allocation.
        if m0.checked_mul(n0).is_none_or(|c| c > MAX_CELLS) {
            return Err(CoreError::invalid(
                "w_b",
                format!(
                    "{m0} × {n0} signatures exceed the {MAX_CELLS}-cell limit of the dense solver"
                ),
            ));
        }
        match ground {
            Ground::Points { a, b, dim } => {
                check_positions("pos_a", a, m0, dim)?;
                check_positions("pos_b", b, n0, dim)?;
            }
            Ground::Cost(c) => {
                if c.len() != m0 * n0 {
                    return Err(CoreError::invalid(
                        "cost",
                        format!("has {} entries, expected {m0}×{n0} = {}", c.len(), m0 * n0),
                    ));
                }
                if let Some(k) = c.iter().position(|v| !v.is_finite()) {
                    return Err(CoreError::invalid(
                        "cost",
                        format!(
                            "contains a non-finite value ({}) at ({}, {})",
                            c[k],
                            k / n0,
                            k % n0
                        ),
                    ));
                }
            }
        }
        let arg = if matches!(ground, Ground::Cost(_)) {
            "cost"
        } else {
            "pos_a"
        };
        self.setup(wa, wb, sa, sb, ground);
        let d = self.solve()?;
        // Finite inputs can still overflow float64 on the way (ground distances or dual
        // potentials of magnitude near 1e308): refuse rather than return ±inf or NaN.
        if !d.is_finite() {
            return Err(CoreError::invalid(
                arg,
                format!("the ground distances are too large for float64: the transport cost came out {d}; rescale them"),
            ));
        }
        Ok(d)
    }

    /// The optimal flow of the last successful solve, `m_orig × n_orig` row-major in the caller's
    /// original indexing (zero-weight entries get zero rows/columns; the dummy is dropped).
    pub fn flow_into(&self, out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.m_orig * self.n_orig, 0.0);
        let mr = if self.dummy_row { self.m - 1 } else { self.m };
        let nr = if self.dummy_col { self.n - 1 } else { self.n };
        for k in 0..self.e_row.len() {
            let (i, j) = (self.e_row[k], self.e_col[k]);
            if i < mr && j < nr && self.e_flow[k] > 0.0 {
                out[self.row_orig[i] * self.n_orig + self.col_orig[j]] += self.e_flow[k];
            }
        }
    }

    fn setup(&mut self, wa: &[f64], wb: &[f64], sa: f64, sb: f64, ground: Ground<'_>) {
        self.m_orig = wa.len();
        self.n_orig = wb.len();
        self.row_orig.clear();
        self.row_orig.extend((0..wa.len()).filter(|&i| wa[i] > 0.0));
        self.col_orig.clear();
        self.col_orig.extend((0..wb.len()).filter(|&j| wb[j] > 0.0));
        let is_bal = balanced(sa, sb);
        let one_d = matches!(ground, Ground::Points { dim: 1, .. });
        // Sorted 1-D with equal masses: north-west corner is optimal, so sort by position.
        let use_nw = one_d && is_bal;
        if use_nw {
            if let Ground::Points { a, b, .. } = ground {
                if !self.row_orig.windows(2).all(|w| a[w[0]] <= a[w[1]]) {
                    self.row_orig.sort_by(|&x, &y| a[x].total_cmp(&a[y]));
                }
                if !self.col_orig.windows(2).all(|w| b[w[0]] <= b[w[1]]) {
                    self.col_orig.sort_by(|&x, &y| b[x].total_cmp(&b[y]));
                }
            }
        }
        let (mr, nr) = (self.row_orig.len(), self.col_orig.len());
        self.dummy_row = !is_bal && sb > sa;
        self.dummy_col = !is_bal && sa > sb;
        self.m = mr + self.dummy_row as usize;
        self.n = nr + self.dummy_col as usize;
        self.total_flow = sa.min(sb);
        let (m, n) = (self.m, self.n);

        self.sup.clear();
        self.sup.extend(self.row_orig.iter().map(|&i| wa[i]));
        if self.dummy_row {
            self.sup.push(sb - sa);
        }
        self.dem.clear();
        self.dem.extend(self.col_orig.iter().map(|&j| wb[j]));
        if self.dummy_col {
            self.dem.push(sa - sb);
        }

        self.staircase = use_nw;
        self.lean = use_nw && !self.verifying();
        if self.lean {
            // Sorted 1-D equal masses: the north-west corner is optimal (Monge), so neither the
            // cost matrix nor an optimality test is needed; the cells' costs come from positions.
            if let Ground::Points { a, b, .. } = ground {
                self.init_northwest_points(a, b);
            }
            return;
        }
        // Kernel set of this solve (the lean path above needs none).
        self.isa = self.isa_override.unwrap_or_else(Isa::detect);
        // Cost matrix, m × n, dummy line at zero cost.
        // Every real cell is written below; only the dummy line needs zeros, so the buffer is
        // not cleared (saves a memset of the whole matrix per solve).
        if self.cost.len() < m * n {
            self.cost.resize(m * n, 0.0);
        }
        if self.dummy_col {
            for i in 0..m {
                self.cost[i * n + n - 1] = 0.0;
            }
        }
        if self.dummy_row {
            self.cost[(m - 1) * n..m * n].fill(0.0);
        }
        match ground {
            Ground::Points { a, b, dim } => self.cost_from_points(a, b, dim),
            Ground::Cost(c) => {
                let n0 = self.n_orig;
                for (ii, &i) in self.row_orig.iter().enumerate() {
                    for (jj, &j) in self.col_orig.iter().enumerate() {
                        self.cost[ii * n + jj] = c[i * n0 + j];
                    }
                }
            }
        }
        if use_nw {
            self.init_northwest();
        } else {
            match self.initial_basis {
                InitialBasis::RowMinimum => self.init_row_minimum(false),
                InitialBasis::Auto | InitialBasis::ModifiedRowMinimum => {
                    self.init_row_minimum(!self.dummy_row && !self.dummy_col)
                }
            }
        }
    }

    /// Euclidean cost matrix of the real rows and columns (the widest vector kernel the CPU
    /// has; all of them compute the same bits).
    fn cost_from_points(&mut self, a: &[f64], b: &[f64], dim: usize) {
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::detect` chose this kernel only if the CPU has AVX-512F.
            Isa::Avx512 => unsafe { self.cost_from_points_avx512(a, b, dim) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::detect` chose this kernel only if the CPU has AVX2.
            Isa::Avx2 => unsafe { self.cost_from_points_avx2(a, b, dim) },
            _ => self.cost_from_points_impl(a, b, dim),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn cost_from_points_avx2(&mut self, a: &[f64], b: &[f64], dim: usize) {
        self.cost_from_points_impl(a, b, dim)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f")]
    unsafe fn cost_from_points_avx512(&mut self, a: &[f64], b: &[f64], dim: usize) {
        self.cost_from_points_impl(a, b, dim)
    }

    #[inline(always)]
    fn cost_from_points_impl(&mut self, a: &[f64], b: &[f64], dim: usize) {
        let (n, nr) = (self.n, self.col_orig.len());
        // Column coordinates gathered coordinate-major (`dim` contiguous runs of `nr`),
        // so each row is a straight, vectorisable pass per coordinate. The squares are
        // summed in coordinate order as before, so the costs are bit-identical.
        let cp = &mut self.col_pos_t;
        cp.clear();
        for t in 0..dim {
            cp.extend(self.col_orig.iter().map(|&j| b[j * dim + t]));
        }
        for (ii, &i) in self.row_orig.iter().enumerate() {
            let pa = &a[i * dim..(i + 1) * dim];
            let row = &mut self.cost[ii * n..ii * n + nr];
            if dim == 1 {
                let x = pa[0];
                for (c, &y) in row.iter_mut().zip(&cp[..nr]) {
                    *c = (x - y).abs();
                }
            } else {
                let x = pa[0];
                for (c, &y) in row.iter_mut().zip(&cp[..nr]) {
                    let d = x - y;
                    *c = d * d;
                }
                for t in 1..dim {
                    let x = pa[t];
                    for (c, &y) in row.iter_mut().zip(&cp[t * nr..(t + 1) * nr]) {
                        let d = x - y;
                        *c += d * d;
                    }
                }
                for c in row.iter_mut() {
                    *c = c.sqrt();
                }
            }
        }
    }

    /// Allocate as much as possible to cell (i, j) and retire exactly one line (both on the last
    /// cell), so the basis keeps m+n−1 cells even when a step exhausts a row and a column at once.
    /// `rows_left`/`cols_left` count active lines. Returns true when row `i` was retired.
    fn allocate(&mut self, i: usize, j: usize, rows_left: usize, cols_left: usize) -> bool {
        let c = self.cost[i * self.n + j];
        self.allocate_at(i, j, c, rows_left, cols_left)
    }

    /// [`Self::allocate`] with the cell's cost given (the lean 1-D path has no cost matrix).
    #[inline]
    fn allocate_at(
        &mut self,
        i: usize,
        j: usize,
        c: f64,
        rows_left: usize,
        cols_left: usize,
    ) -> bool {
        let (s, d) = (self.sup[i], self.dem[j]);
        let retire_row = if cols_left == 1 {
            true
        } else if rows_left == 1 {
            false
        } else {
            s <= d
        };
        // Never more than either side holds: rounding residue of the masses stays unshipped
        // (and so never inflates a real cell beyond its weight).
        let amount = s.min(d);
        self.e_row.push(i);
        self.e_col.push(j);
        self.e_flow.push(amount.max(0.0));
        self.e_cost.push(c);
        self.sup[i] = (s - amount).max(0.0);
        self.dem[j] = (d - amount).max(0.0);
        retire_row
    }

    fn clear_basis(&mut self) {
        let k = self.m + self.n - 1;
        self.e_row.clear();
        self.e_col.clear();
        self.e_flow.clear();
        self.e_cost.clear();
        self.e_cost.reserve(k);
        self.e_row.reserve(k);
        self.e_col.reserve(k);
        self.e_flow.reserve(k);
    }

    fn init_northwest(&mut self) {
        self.clear_basis();
        let (m, n) = (self.m, self.n);
        let (mut i, mut j) = (0, 0);
        while i < m && j < n {
            if self.allocate(i, j, m - i, n - j) {
                i += 1;
            } else {
                j += 1;
            }
        }
    }

    /// North-west corner on sorted 1-D positions, costs `|x − y|` computed per basic cell.
    fn init_northwest_points(&mut self, a: &[f64], b: &[f64]) {
        self.clear_basis();
        let (m, n) = (self.m, self.n);
        let (mut i, mut j) = (0, 0);
        while i < m && j < n {
            let c = (a[self.row_orig[i]] - b[self.col_orig[j]]).abs();
            if self.allocate_at(i, j, c, m - i, n - j) {
                i += 1;
            } else {
                j += 1;
            }
        }
    }

    /// Dual potentials of a north-west-corner basis: consecutive cells share a row or a column,
    /// so each cell fixes the potential of the one new line it adds (u_0 = 0).
    fn staircase_potentials(&mut self) {
        let (m, n) = (self.m, self.n);
        self.pot.clear();
        self.pot.resize(m + n, 0.0);
        let mut prev = (NONE, NONE);
        for k in 0..self.e_row.len() {
            let (i, j) = (self.e_row[k], self.e_col[k]);
            let c = self.cost[i * n + j];
            if k == 0 {
                self.pot[m + j] = c;
            } else if i == prev.0 {
                self.pot[m + j] = c - self.pot[i];
            } else {
                debug_assert_eq!(j, prev.1, "north-west corner moves right or down");
                self.pot[i] = c - self.pot[m + j];
            }
            prev = (i, j);
        }
    }

    /// Row-minimum rule: rows in order, each served from its cheapest active columns.
    ///
    /// A dummy sink column is served last, so that the real columns are filled exactly and the
    /// rounding residue of `Σa − Σb` lands on the dummy (matters for extreme mass ratios).
    fn init_row_minimum(&mut self, modified: bool) {
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::detect` chose this kernel only if the CPU has AVX-512F.
            Isa::Avx512 => unsafe { self.init_row_minimum_avx512(modified) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::detect` chose this kernel only if the CPU has AVX2.
            Isa::Avx2 => unsafe { self.init_row_minimum_avx2(modified) },
            _ => self.init_row_minimum_lanes::<4>(modified),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn init_row_minimum_avx2(&mut self, modified: bool) {
        self.init_row_minimum_lanes::<4>(modified)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f")]
    unsafe fn init_row_minimum_avx512(&mut self, modified: bool) {
        self.init_row_minimum_lanes::<8>(modified)
    }

    #[inline(always)]
    fn init_row_minimum_lanes<const L: usize>(&mut self, modified: bool) {
        if modified {
            return self.init_modified_row_minimum_lanes::<L>();
        }
        self.clear_basis();
        let (m, n) = (self.m, self.n);
        let n_real = n - self.dummy_col as usize;
        // Retired columns cost +∞ through a subtracted mask (0 or −∞), so the row scan is the
        // pricing's branch-free minimum of `c_ij − mask_j`; the first active column attaining it
        // is then located.
        self.col_mask.clear();
        self.col_mask.resize(n, 0.0);
        let mut cols_left = n;
        for i in 0..m {
            loop {
                let row = &self.cost[i * n..i * n + n_real];
                let mask = &self.col_mask[..n_real];
                let bc = row_min_minus::<L>(row, mask);
                // c − mask == bc (finite) exactly when the column is active and c == bc.
                let bj = if bc == f64::INFINITY {
                    n - 1 // only the dummy is left
                } else {
                    locate_equal::<L>(row, mask, bc, n - 1)
                };
                if self.allocate(i, bj, m - i, cols_left) {
                    if m - i == 1 && cols_left == 1 {
                        return;
                    }
                    break;
                }
                self.col_mask[bj] = f64::NEG_INFINITY;
                cols_left -= 1;
            }
        }
    }

    /// Modified row-minimum rule (no dummy line): the active rows in turn, round-robin, each
    /// visit allocating at the row's cheapest active column and retiring the row or the column.
    /// Every step retires one line (both on the last cell), so the basis is a spanning tree of
    /// m+n−1 cells as with the plain rule.
    #[inline(always)]
    fn init_modified_row_minimum_lanes<const L: usize>(&mut self) {
        debug_assert!(!self.dummy_row && !self.dummy_col);
        self.clear_basis();
        let (m, n) = (self.m, self.n);
        self.col_mask.clear();
        self.col_mask.resize(n, 0.0);
        self.row_on.clear();
        self.row_on.resize(m, true);
        let (mut rows_left, mut cols_left) = (m, n);
        loop {
            for i in 0..m {
                if !self.row_on[i] {
                    continue;
                }
                let row = &self.cost[i * n..(i + 1) * n];
                let mask = &self.col_mask[..n];
                let bc = row_min_minus::<L>(row, mask);
                let bj = locate_equal::<L>(row, mask, bc, n - 1);
                let last = rows_left == 1 && cols_left == 1;
                if self.allocate(i, bj, rows_left, cols_left) {
                    self.row_on[i] = false;
                    rows_left -= 1;
                } else {
                    self.col_mask[bj] = f64::NEG_INFINITY;
                    cols_left -= 1;
                }
                if last {
                    return;
                }
            }
        }
    }

    /// Build the basis tree from scratch (once per solve): parent pointers and parent edges,
    /// the preorder thread (`thread[v]` = next node in preorder, cyclic through the root, and its
    /// inverse), subtree sizes, the last node of each subtree in preorder, and the dual potentials.
    /// Returns false if the basis does not span all nodes (cannot happen with exact bookkeeping;
    /// guarded anyway).
    fn build_tree(&mut self) -> bool {
        let m = self.m;
        let nodes = m + self.n;
        // Adjacency of the basis cells per node, compressed (counting sort by node; each node's
        // cells in increasing index order).
        let cells = self.e_row.len();
        let (start, adj) = (&mut self.adj_start, &mut self.adj);
        start.clear();
        start.resize(nodes + 1, 0);
        for k in 0..cells {
            start[self.e_row[k] + 1] += 1;
            start[m + self.e_col[k] + 1] += 1;
        }
        for v in 0..nodes {
            start[v + 1] += start[v];
        }
        adj.clear();
        adj.resize(2 * cells, 0);
        // `fill[v]` = next free slot of node v (kept in the DFS stack buffer, unused until then).
        let fill = &mut self.stack;
        fill.clear();
        fill.extend_from_slice(&start[..nodes]);
        for k in 0..cells {
            let (r, c) = (self.e_row[k], m + self.e_col[k]);
            adj[fill[r]] = k;
            fill[r] += 1;
            adj[fill[c]] = k;
            fill[c] += 1;
        }
        for v in [
            &mut self.parent,
            &mut self.pedge,
            &mut self.thread,
            &mut self.rev_thread,
            &mut self.last,
            &mut self.succ,
        ] {
            v.clear();
            v.resize(nodes, NONE);
        }
        self.pot.clear();
        self.pot.resize(nodes, 0.0);
        self.parent[0] = 0;
        // Depth-first from the root; the pop order of the stack is a preorder.
        let (adj_start, adj, e_row, e_col, e_cost) = (
            &self.adj_start[..],
            &self.adj[..],
            &self.e_row[..],
            &self.e_col[..],
            &self.e_cost[..],
        );
        let (parent, pedge, pot) = (&mut self.parent[..], &mut self.pedge[..], &mut self.pot[..]);
        let order = &mut self.path_a;
        order.clear();
        let stack = &mut self.stack;
        stack.clear();
        stack.push(0);
        while let Some(v) = stack.pop() {
            order.push(v);
            let (pe, pv) = (pedge[v], pot[v]);
            for &k in &adj[adj_start[v]..adj_start[v + 1]] {
                if k == pe {
                    continue;
                }
                let (r, c) = (e_row[k], e_col[k]);
                let w = if v == r { m + c } else { r };
                if parent[w] != NONE {
                    return false; // a cycle: not a tree
                }
                parent[w] = v;
                pedge[w] = k;
                pot[w] = e_cost[k] - pv; // u_r + v_c = cost(r, c)
                stack.push(w);
            }
        }
        if order.len() != nodes {
            return false;
        }
        for t in 0..nodes {
            let (v, w) = (order[t], order[(t + 1) % nodes]);
            self.thread[v] = w;
            self.rev_thread[w] = v;
            self.succ[v] = 1;
        }
        for t in (1..nodes).rev() {
            let v = order[t];
            self.succ[self.parent[v]] += self.succ[v];
        }
        for t in 0..nodes {
            let v = order[t];
            self.last[v] = order[t + self.succ[v] - 1];
        }
        // The pivot's path and stem buffers: written by index, never longer than the node count.
        for v in [&mut self.path_a, &mut self.path_b, &mut self.stack] {
            v.resize(nodes, 0);
        }
        // One scratch slot past the nodes for the re-hang's branch-free links.
        self.thread.push(NONE);
        self.rev_thread.push(NONE);
        self.sign_bit.clear();
        self.sign_bit.resize(m, 0);
        self.sign_bit.resize(nodes, 1 << 63);
        true
    }

    /// Internal consistency of the basis tree (tests and debug builds): the thread is one cycle
    /// through all nodes in a preorder agreeing with parents, sizes and subtree ends, and every
    /// basic cell satisfies `u_i + v_j = c_ij` to rounding.
    fn tree_is_consistent(&self) -> bool {
        let (m, nodes) = (self.m, self.m + self.n);
        let mut order = Vec::with_capacity(nodes);
        let mut v = 0;
        for _ in 0..nodes {
            order.push(v);
            v = self.thread[v];
            if v >= nodes || self.rev_thread[v] != *order.last().unwrap() {
                return false;
            }
        }
        if v != 0 {
            return false;
        }
        let mut pos = vec![NONE; nodes];
        for (t, &v) in order.iter().enumerate() {
            if pos[v] != NONE {
                return false;
            }
            pos[v] = t;
        }
        for (t, &v) in order.iter().enumerate() {
            let s = self.succ[v];
            if t + s > nodes || self.last[v] != order[t + s - 1] {
                return false;
            }
            if v != 0 {
                let p = self.parent[v];
                // v lies inside its parent's preorder segment.
                if !(pos[p] < t && t + s <= pos[p] + self.succ[p]) {
                    return false;
                }
                let k = self.pedge[v];
                let (r, c) = (self.e_row[k], m + self.e_col[k]);
                if !((r == v && c == p) || (r == p && c == v)) {
                    return false;
                }
            }
        }
        let scale = self.e_cost.iter().fold(1.0f64, |s, &c| s.max(c.abs()));
        (0..self.e_row.len()).all(|k| {
            (self.pot[self.e_row[k]] + self.pot[m + self.e_col[k]] - self.e_cost[k]).abs()
                <= 1e-9 * scale
        })
    }

    /// Pivot cell (i, j) into the basis. Returns the step size θ.
    ///
    /// The cycle closed by (i, j) is found by climbing from both ends towards their join, always
    /// from the end with the smaller subtree (an ancestor's subtree is strictly larger). The
    /// subtree cut off by the leaving cell is re-rooted at the entering cell's end on that side and
    /// hung from the other end: only the parents, sizes and thread links along the re-rooted stem
    /// change, and the potentials of the subtree shift by one constant (rows +δ, columns −δ),
    /// applied by walking its preorder segment.
    fn pivot(&mut self, i: usize, j: usize, bland: bool) -> f64 {
        let (m, n) = (self.m, self.n);
        let (mut a, mut b) = (i, m + j);
        // The paths live in buffers of `nodes` entries (sized by `build_tree`; a path never
        // repeats a node), written by index: no capacity checks in the climb.
        let (pa, pb) = (&mut self.path_a[..], &mut self.path_b[..]);
        let (mut la, mut lb) = (0, 0);
        while a != b {
            // A node's ancestors have strictly larger subtrees, so the smaller one is not the join.
            // Branch-free step (the side is data-dependent and mispredicts as a branch): both
            // ends are written, only the climbing side's length and node advance.
            let up_a = at(&self.succ, a) < at(&self.succ, b);
            *at_mut(pa, la) = a;
            *at_mut(pb, lb) = b;
            let (pa_a, pa_b) = (at(&self.parent, a), at(&self.parent, b));
            la += up_a as usize;
            lb += !up_a as usize;
            a = std::hint::select_unpredictable(up_a, pa_a, a);
            b = std::hint::select_unpredictable(up_a, b, pa_b);
        }
        // Cells at even positions from either end lose flow; the minimum of them blocks.
        let mut theta = f64::INFINITY;
        let mut u_out = NONE;
        let mut leave_on_a = false;
        if bland {
            // Ties broken by the lowest cell index (Bland's rule).
            let mut leave_key = NONE;
            for (side, path) in [&pa[..la], &pb[..lb]].into_iter().enumerate() {
                for &v in path.iter().step_by(2) {
                    let k = at(&self.pedge, v);
                    let f = at(&self.e_flow, k);
                    let key = at(&self.e_row, k) * n + at(&self.e_col, k);
                    if f < theta || (f == theta && key < leave_key) {
                        theta = f;
                        u_out = v;
                        leave_key = key;
                        leave_on_a = side == 0;
                    }
                }
            }
        } else {
            // First strict minimum, path a before path b, by selects (the comparisons are
            // data-dependent and mispredict as branches).
            let mut t = 0;
            while t < la {
                let v = at(pa, t);
                let f = at(&self.e_flow, at(&self.pedge, v));
                let better = f < theta;
                theta = std::hint::select_unpredictable(better, f, theta);
                u_out = std::hint::select_unpredictable(better, v, u_out);
                t += 2;
            }
            leave_on_a = u_out != NONE;
            let mut t = 0;
            while t < lb {
                let v = at(pb, t);
                let f = at(&self.e_flow, at(&self.pedge, v));
                let better = f < theta;
                theta = std::hint::select_unpredictable(better, f, theta);
                u_out = std::hint::select_unpredictable(better, v, u_out);
                leave_on_a &= !better;
                t += 2;
            }
        }
        if theta > 0.0 {
            for path in [&pa[..la], &pb[..lb]] {
                for (t, &v) in path.iter().enumerate() {
                    let k = at(&self.pedge, v);
                    let f = at_mut(&mut self.e_flow, k);
                    if t % 2 == 0 {
                        *f = (*f - theta).max(0.0);
                    } else {
                        *f += theta;
                    }
                }
            }
        }
        // A real check (once per pivot): every later index derives from the leaving node.
        assert!(
            u_out != NONE,
            "no blocking cell on the cycle (non-finite flow?)"
        );
        let leave = at(&self.pedge, u_out);
        let c_in = at(&self.cost, i * n + j);
        *at_mut(&mut self.e_row, leave) = i;
        *at_mut(&mut self.e_col, leave) = j;
        *at_mut(&mut self.e_flow, leave) = theta;
        *at_mut(&mut self.e_cost, leave) = c_in;
        // q: the entering cell's end inside the cut-off subtree S (rooted at u_out); p: the other.
        let (q, p) = if leave_on_a { (i, m + j) } else { (m + j, i) };
        self.rehang(u_out, q, p, leave, a);
        // Potentials of S: q's new value fixes the shift for all of S.
        let delta = c_in - at(&self.pot, p) - at(&self.pot, q);
        // Rows of S shift by +δ when q is a row, by −δ when q is a column (sign bit from the
        // node table: a branch here mispredicts).
        let d_row = f64::from_bits(delta.to_bits() ^ at(&self.sign_bit, q));
        // Potentials are fixed only up to that shift, so shift whichever side is smaller: S
        // (its preorder segment q..last[q]) or the rest of the tree by −δ (the remaining arc of
        // the cyclic thread); reduced costs are the same either way.
        let (thread, rev_thread, pot, sign_bit) = (
            &self.thread[..],
            &self.rev_thread[..],
            &mut self.pot[..],
            &self.sign_bit[..],
        );
        let nodes = m + n;
        let s_size = at(&self.succ, q);
        let (first, last, count, d_row) = if 2 * s_size <= nodes {
            (q, at(&self.last, q), s_size, d_row)
        } else {
            (
                at(thread, at(&self.last, q)),
                at(&self.rev_thread, q),
                nodes - s_size,
                -d_row,
            )
        };
        // The side is a run of `count` consecutive preorder nodes from `first` to `last`; it is
        // walked from both ends at once (thread forwards, reverse thread backwards): two
        // independent chains of dependent loads instead of one twice as long. The count comes
        // from the subtree sizes, so the walk is bounded by the node count even if the thread
        // were broken (never observed; the verifying solve would report it).
        debug_assert!(count >= 1 && count <= nodes);
        debug_assert!(
            thread.len() >= nodes
                && rev_thread.len() >= nodes
                && pot.len() >= nodes
                && sign_bit.len() >= nodes
        );
        let (mut f, mut b) = (first, last);
        // Sign flip for column nodes by XOR with the node's sign bit from a table (a row/column
        // test here compiles to a branch that mispredicts).
        let shift = |pot: &mut [f64], v: usize| {
            debug_assert!(v < nodes);
            // SAFETY: v is a node (< nodes): the thread is a permutation of 0..nodes (built by
            // `build_tree`, kept by `rehang`; checked after every pivot when verifying), and
            // all slices hold ≥ nodes.
            unsafe {
                let flip = *sign_bit.get_unchecked(v);
                *pot.get_unchecked_mut(v) += f64::from_bits(d_row.to_bits() ^ flip);
            }
        };
        for _ in 0..count / 2 {
            shift(pot, f);
            shift(pot, b);
            f = at(thread, f);
            b = at(rev_thread, b);
        }
        // The middle node of an odd run, reached by both walks; for an even run `f` is the node
        // after the run and gets +0.0 (a no-op), which avoids a mispredicted branch.
        let odd = count % 2 == 1;
        // SAFETY: f is a node (< nodes), as above.
        unsafe {
            let flip = *sign_bit.get_unchecked(f);
            let d = std::hint::select_unpredictable(odd, d_row, 0.0);
            *pot.get_unchecked_mut(f) += f64::from_bits(d.to_bits() ^ flip);
        }
        theta
    }

    /// Cut the subtree rooted at `u_out` from its parent, re-root it at `q` (inside it) and hang it
    /// from `p` through edge `edge`. Keeps parent, parent edge, thread, sizes and subtree ends.
    /// `join` is the common ancestor where the cycle closed: S stays inside its subtree, so sizes
    /// change only below it, and subtree ends only along the chains that ended with S / with `p`.
    fn rehang(&mut self, u_out: usize, q: usize, p: usize, edge: usize, join: usize) {
        let size_s = at(&self.succ, u_out);
        // 1. Unlink S's preorder segment; its old ancestors shrink.
        let (first_old, last_old) = (u_out, at(&self.last, u_out));
        let (before, after) = (at(&self.rev_thread, first_old), at(&self.thread, last_old));
        *at_mut(&mut self.thread, before) = after;
        *at_mut(&mut self.rev_thread, after) = before;
        let mut a = at(&self.parent, u_out);
        let mut below_join = true;
        // The updates are unconditional writes of selected values: which ancestors change is
        // data-dependent and mispredicts as branches.
        loop {
            below_join &= a != join;
            *at_mut(&mut self.succ, a) -= size_s & (below_join as usize).wrapping_neg();
            let last_a = at(&self.last, a);
            let ends_with_s = last_a == last_old;
            *at_mut(&mut self.last, a) =
                std::hint::select_unpredictable(ends_with_s, before, last_a);
            // Above the join only the chain of segments that ended with S can change.
            if (!below_join && !ends_with_s) || a == 0 {
                break;
            }
            a = at(&self.parent, a);
        }
        // 2. Re-root S at q. Stem x0 = q, x1 = parent(x0), ..., xk = u_out. New preorder of S:
        //    seg(x0), then for each i ≥ 1 the part of seg(x_i) before seg(x_{i−1}) and the part
        //    after it. Read everything first (the relinking overwrites thread entries).
        // Buffers of `nodes` entries (sized by `build_tree`; the stem is a path), written by index.
        let stem = &mut self.stack[..];
        let mut len = 0;
        let mut x = q;
        loop {
            *at_mut(stem, len) = x;
            len += 1;
            if x == u_out {
                break;
            }
            x = at(&self.parent, x);
        }
        let k = len - 1;
        let (a_ends, b_starts) = (&mut self.path_a[..], &mut self.path_b[..]);
        for t in 1..=k {
            let prev = at(stem, t - 1);
            *at_mut(a_ends, t - 1) = at(&self.rev_thread, prev);
            *at_mut(b_starts, t - 1) = at(&self.thread, at(&self.last, prev));
        }
        let mut tail = at(&self.last, q); // end of the new sequence so far
        let scratch = self.m + self.n;
        for t in 1..=k {
            let (xi, prev) = (at(stem, t), at(stem, t - 1));
            let (a_end, b_start) = (at(a_ends, t - 1), at(b_starts, t - 1));
            let (prev_last, xi_last) = (at(&self.last, prev), at(&self.last, xi));
            // Piece A: xi .. a_end (starts at xi itself).
            *at_mut(&mut self.thread, tail) = xi;
            *at_mut(&mut self.rev_thread, xi) = tail;
            tail = a_end;
            // Piece B: b_start .. xi_last, empty when prev's segment ends xi's. Linked without a
            // branch: an empty piece writes its links into the scratch slot at index `nodes`.
            let has_b = prev_last != xi_last;
            let (from, to) = (
                std::hint::select_unpredictable(has_b, tail, scratch),
                std::hint::select_unpredictable(has_b, b_start, scratch),
            );
            *at_mut(&mut self.thread, from) = b_start;
            *at_mut(&mut self.rev_thread, to) = tail;
            tail = std::hint::select_unpredictable(has_b, xi_last, tail);
        }
        // Sizes, subtree ends, parents and parent edges along the stem (old values read first).
        let mut prev_succ_old = 0;
        let mut prev_pedge_old = edge;
        let mut prev_node = p;
        for t in 0..=k {
            let x = at(stem, t);
            let (s_old, pe_old) = (at(&self.succ, x), at(&self.pedge, x));
            *at_mut(&mut self.succ, x) = size_s - prev_succ_old;
            *at_mut(&mut self.last, x) = tail;
            *at_mut(&mut self.parent, x) = prev_node;
            *at_mut(&mut self.pedge, x) = prev_pedge_old;
            prev_succ_old = s_old;
            prev_pedge_old = pe_old;
            prev_node = x;
        }
        // 3. Link S right after p in the thread; p and its ancestors grow.
        let nxt = at(&self.thread, p);
        *at_mut(&mut self.thread, p) = q;
        *at_mut(&mut self.rev_thread, q) = p;
        *at_mut(&mut self.thread, tail) = nxt;
        *at_mut(&mut self.rev_thread, nxt) = tail;
        let mut a = p;
        let mut below_join = true;
        loop {
            below_join &= a != join;
            *at_mut(&mut self.succ, a) += size_s & (below_join as usize).wrapping_neg();
            let last_a = at(&self.last, a);
            let ends_with_p = last_a == p;
            *at_mut(&mut self.last, a) = std::hint::select_unpredictable(ends_with_p, tail, last_a);
            if (!below_join && !ends_with_p) || a == 0 {
                break;
            }
            a = at(&self.parent, a);
        }
    }

    /// Rows per pricing block: about sqrt(m·n) cells, four times that for the AVX-512 kernel,
    /// which prices a cell for about half the instructions of the others: fewer pivots (205
    /// instead of 274 on random 2-D 64-point pairs) for the same pricing time.
    fn rows_per_block_for(isa: Isa, m: usize, n: usize) -> usize {
        let block_cells = ((m * n) as f64).sqrt().max(16.0) as usize;
        let factor = if isa.is_wide() { 4 } else { 1 };
        (factor * block_cells / n).max(1)
    }

    /// Block search for an entering cell: the most negative reduced cost within the first group
    /// of rows (resuming after the last group searched) that contains one below `-tol`.
    /// Runs the widest vector kernel the CPU has (all of them find the same cell).
    fn price_block(&mut self, tol: f64) -> Option<(usize, usize)> {
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::detect` chose this kernel only if the CPU has AVX-512F.
            Isa::Avx512 => unsafe { self.price_block_avx512(tol) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::detect` chose this kernel only if the CPU has AVX2.
            Isa::Avx2 => unsafe { self.price_block_avx2(tol) },
            _ => self.price_block_lanes::<4>(tol),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn price_block_avx2(&mut self, tol: f64) -> Option<(usize, usize)> {
        self.price_block_lanes::<4>(tol)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f")]
    unsafe fn price_block_avx512(&mut self, tol: f64) -> Option<(usize, usize)> {
        self.price_block_lanes::<8>(tol)
    }

    /// [`Self::price_block`] with `L` independent minimum lanes (one vector register of the
    /// target ISA), inlined into each ISA's kernel.
    #[inline(always)]
    fn price_block_lanes<const L: usize>(&mut self, tol: f64) -> Option<(usize, usize)> {
        let (m, n) = (self.m, self.n);
        let rows_per_block = self.rows_per_block;
        let (us, vs) = self.pot.split_at(m);
        let vs = &vs[..n];
        let cost = &self.cost[..m * n];
        // Per row only its minimum of c_ij − v_j is computed (branch-free and independent of
        // the other rows, so consecutive rows overlap in the pipeline); the best row of the
        // block is kept by selects, and its column is located once, after the block.
        let mut best = -tol;
        let mut best_row = NONE;
        let mut best_cmin = 0.0;
        // `price_row` < m: reset to 0 per solve, then always a wrapped row index.
        let mut i = self.price_row;
        debug_assert!(i < m);
        let mut in_block = 0;
        for _ in 0..m {
            let row = &cost[i * n..(i + 1) * n];
            let cmin = row_min_minus::<L>(row, vs);
            let rmin = cmin - us[i];
            let better = rmin < best;
            best = std::hint::select_unpredictable(better, rmin, best);
            best_row = std::hint::select_unpredictable(better, i, best_row);
            best_cmin = std::hint::select_unpredictable(better, cmin, best_cmin);
            i += 1;
            if i == m {
                i = 0;
            }
            in_block += 1;
            if in_block == rows_per_block {
                if best_row != NONE {
                    break;
                }
                in_block = 0;
            }
        }
        self.price_row = i;
        if best_row == NONE {
            return None;
        }
        // The first column attaining the row minimum (as a plain scan would choose).
        let row = &cost[best_row * n..(best_row + 1) * n];
        let j = locate_equal::<L>(row, vs, best_cmin, 0);
        Some((best_row, j))
    }

    /// Bland's rule: the lowest-index cell with a negative reduced cost.
    fn price_bland(&self, tol: f64) -> Option<(usize, usize)> {
        let (m, n) = (self.m, self.n);
        for i in 0..m {
            let u = self.pot[i];
            for j in 0..n {
                if self.cost[i * n + j] - u - self.pot[m + j] < -tol {
                    return Some((i, j));
                }
            }
        }
        None
    }

    fn solve(&mut self) -> Result<f64> {
        let (m, n) = (self.m, self.n);
        if self.lean {
            self.iterations = 0;
            self.bland_pivots = 0;
            let (mut work, mut shipped) = (0.0, 0.0);
            for (&f, &c) in self.e_flow.iter().zip(&self.e_cost) {
                work += f * c;
                shipped += f;
            }
            if shipped <= 0.0 {
                return Err(CoreError::NotOptimal {
                    iterations: 0,
                    msg: "no flow between real entries".into(),
                });
            }
            return Ok(work / shipped);
        }
        // Plain comparisons over four lanes (the costs are finite): vectorises, unlike f64::max.
        let mut lanes = [0.0f64; 4];
        let chunks = self.cost[..m * n].chunks_exact(4);
        let rest = chunks.remainder();
        for c4 in chunks {
            for l in 0..4 {
                let a = c4[l].abs();
                lanes[l] = if lanes[l] > a { lanes[l] } else { a };
            }
        }
        let scale = rest
            .iter()
            .chain(&lanes)
            .fold(0.0f64, |s, &c| s.max(c.abs()));
        // Reduced costs carry rounding from summing potentials along tree paths (depth ≤ m+n).
        let tol = scale * 1e-13 * (m + n).max(8) as f64;
        let mass_tol = self.total_flow * 1e-14;
        let max_iter = 50_000 + 200 * (m + n) * (m + n);
        let degenerate_limit = m + n;
        let mut degenerate_run = 0;
        self.iterations = 0;
        self.bland_pivots = 0;
        self.price_row = 0;
        self.rows_per_block = Self::rows_per_block_for(self.isa, m, n);
        // A north-west-corner basis is a staircase: potentials follow in one pass without building
        // the tree, which is only built if the optimality test finds an entering cell.
        let mut tree_ready = false;
        if self.staircase {
            self.staircase_potentials();
        } else {
            if !self.build_tree() {
                return Err(CoreError::NotOptimal {
                    iterations: 0,
                    msg: "initial basis is not a spanning tree (internal error)".into(),
                });
            }
            tree_ready = true;
        }
        loop {
            let bland = self.bland_only || degenerate_run > degenerate_limit;
            let enter = if bland {
                self.price_bland(tol)
            } else {
                self.price_block(tol)
            };
            let Some((i, j)) = enter else { break };
            if !tree_ready {
                if !self.build_tree() {
                    return Err(CoreError::NotOptimal {
                        iterations: 0,
                        msg: "initial basis is not a spanning tree (internal error)".into(),
                    });
                }
                tree_ready = true;
            }
            if self.iterations >= max_iter {
                return Err(CoreError::NotOptimal {
                    iterations: self.iterations,
                    msg: "iteration cap reached with negative reduced costs left".into(),
                });
            }
            let theta = self.pivot(i, j, bland);
            if self.verifying() && !self.tree_is_consistent() {
                return Err(CoreError::NotOptimal {
                    iterations: self.iterations,
                    msg: "basis tree inconsistent after a pivot (internal error)".into(),
                });
            }
            self.iterations += 1;
            self.bland_pivots += bland as usize;
            if theta <= mass_tol {
                degenerate_run += 1;
            } else {
                degenerate_run = 0;
            }
        }
        // Normalise by the flow actually shipped between real entries: min(Σa, Σb) up to the
        // rounding of the mass sums, and exactly the sum of the returned flow matrix.
        let (mr, nr) = (m - self.dummy_row as usize, n - self.dummy_col as usize);
        let (mut work, mut shipped) = (0.0, 0.0);
        for k in 0..self.e_row.len() {
            let (i, j) = (self.e_row[k], self.e_col[k]);
            if i < mr && j < nr {
                work += self.e_flow[k] * self.e_cost[k];
                shipped += self.e_flow[k];
            }
        }
        if shipped <= 0.0 {
            return Err(CoreError::NotOptimal {
                iterations: self.iterations,
                msg: "no flow between real entries (mass ratio beyond floating-point range?)"
                    .into(),
            });
        }
        Ok(work / shipped)
    }
}

/// EMD with a fresh workspace (see [`Solver::emd`]).
pub fn emd(wa: &[f64], wb: &[f64], ground: Ground<'_>) -> Result<f64> {
    Solver::new().emd(wa, wb, ground)
}

/// EMD and the optimal flow (`wa.len() × wb.len()`, row-major).
pub fn emd_with_flow(wa: &[f64], wb: &[f64], ground: Ground<'_>) -> Result<(f64, Vec<f64>)> {
    let mut s = Solver::new();
    let d = s.emd(wa, wb, ground)?;
    let mut f = Vec::new();
    s.flow_into(&mut f);
    Ok((d, f))
}

/// Relative tolerance on the equality of masses accepted by [`emd_1d_exact`].
pub const EQUAL_MASS_RTOL: f64 = 1e-9;

/// Scratch space for [`Exact1d::emd`] (reused across pairs in a batch).
#[derive(Debug, Default, Clone)]
pub struct Exact1d {
    a: Vec<(f64, f64)>,
    b: Vec<(f64, f64)>,
}

impl Exact1d {
    /// New empty scratch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Exact 1-D EMD of equal-mass signatures: `∫ |F_a − F_b| dx / mass`, the L1 distance between
    /// the cumulative weight functions, by merging the position lists sorted by position.
    /// Masses must agree to [`EQUAL_MASS_RTOL`]; the divisor is the smaller of the two.
    pub fn emd(&mut self, pa: &[f64], wa: &[f64], pb: &[f64], wb: &[f64]) -> Result<f64> {
        let sa = check_weights("w_a", wa)?;
        let sb = check_weights("w_b", wb)?;
        check_positions("pos_a", pa, wa.len(), 1)?;
        check_positions("pos_b", pb, wb.len(), 1)?;
        if (sa - sb).abs() > EQUAL_MASS_RTOL * sa.max(sb) {
            return Err(CoreError::invalid(
                "w_b",
                format!("total masses differ ({sa} vs {sb}); the closed-form 1-D EMD needs equal masses, use emd() for partial matching"),
            ));
        }
        fn load(dst: &mut Vec<(f64, f64)>, p: &[f64], w: &[f64]) {
            dst.clear();
            dst.extend(
                p.iter()
                    .zip(w)
                    .filter(|(_, &w)| w > 0.0)
                    .map(|(&p, &w)| (p, w)),
            );
            if !dst.windows(2).all(|x| x[0].0 <= x[1].0) {
                dst.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
            }
        }
        load(&mut self.a, pa, wa);
        load(&mut self.b, pb, wb);
        let (a, b) = (&self.a, &self.b);
        let (mut i, mut j) = (0, 0);
        let mut diff: f64 = 0.0; // F_a − F_b just right of `x`
        let mut x = a[0].0.min(b[0].0);
        let mut area: f64 = 0.0;
        while i < a.len() || j < b.len() {
            let xa = if i < a.len() { a[i].0 } else { f64::INFINITY };
            let xb = if j < b.len() { b[j].0 } else { f64::INFINITY };
            let nx = xa.min(xb);
            area += diff.abs() * (nx - x);
            x = nx;
            if xa <= xb {
                diff += a[i].1;
                i += 1;
            } else {
                diff -= b[j].1;
                j += 1;
            }
        }
        let d = area / sa.min(sb);
        // Finite positions can still be too far apart for float64 (a gap near 1e308 overflows
        // to inf, and 0 · inf is NaN): refuse, as `emd` does, rather than return inf or NaN.
        if !d.is_finite() {
            return Err(CoreError::invalid(
                "pos_a",
                format!("the positions are too far apart for float64: the distance came out {d}; rescale them"),
            ));
        }
        Ok(d)
    }
}

/// Exact 1-D EMD with fresh scratch (see [`Exact1d::emd`]).
pub fn emd_1d_exact(pa: &[f64], wa: &[f64], pb: &[f64], wb: &[f64]) -> Result<f64> {
    Exact1d::new().emd(pa, wa, pb, wb)
}

#[cfg(test)]
mod tests;
