"""EMD (transportation simplex and exact 1-D form) against the real references: POT, SciPy
(wasserstein_distance, linprog/HiGHS) and OpenCV's cv2.EMD."""

from __future__ import annotations

import cv2
import numpy as np
import ot
import pytest
from scipy.optimize import linprog
from scipy.stats import wasserstein_distance

import gazeintent as gi

RTOL = 1e-9


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def _sig(rng: np.random.Generator, n: int, d: int, zeros: bool = False) -> tuple[np.ndarray, np.ndarray]:
    pos = rng.uniform(0, 100, size=(n, d)) if d > 1 else rng.uniform(0, 100, size=n)
    w = rng.uniform(0.05, 1.0, size=n)
    if zeros:
        w[rng.random(n) < 0.3] = 0.0
        w[0] = max(w[0], 0.5)
    return pos, w


def _cost(pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    if pa.ndim == 1:
        return np.abs(pa[:, None] - pb[None, :])
    return np.sqrt(((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1))


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("n", [1, 5, 16, 64])
def test_matches_pot_equal_masses(d: int, n: int) -> None:
    rng = np.random.default_rng(100 * d + n)
    for _ in range(5):
        pa, wa = _sig(rng, n, d, zeros=True)
        pb, wb = _sig(rng, int(rng.integers(1, n + 2)), d)
        wa, wb = wa / wa.sum(), wb / wb.sum()
        ref = ot.emd2(wa, wb, _cost(pa, pb), numItermax=10_000_000)
        assert _rel(gi.emd(pa, wa, pb, wb), ref) <= RTOL


def test_1d_matches_scipy_and_closed_form() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        m, n = rng.integers(1, 40, size=2)
        pa, wa = _sig(rng, int(m), 1, zeros=True)
        pb, wb = _sig(rng, int(n), 1)
        wb = wb * wa.sum() / wb.sum()  # equal masses, not normalised
        ref = wasserstein_distance(pa, pb, wa, wb)
        assert _rel(gi.emd(pa, wa, pb, wb), ref) <= RTOL
        assert _rel(gi.emd_1d(pa, wa, pb, wb), ref) <= RTOL


def _partial_lp(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Rubner's partial-flow LP solved by HiGHS: min Σcf, rows ≤ a, cols ≤ b, total = min mass."""
    m, n = c.shape
    a_ub = np.zeros((m + n, m * n))
    for i in range(m):
        a_ub[i, i * n:(i + 1) * n] = 1.0
    for j in range(n):
        a_ub[m + j, j::n] = 1.0
    total = min(a.sum(), b.sum())
    res = linprog(c.ravel(), A_ub=a_ub, b_ub=np.concatenate([a, b]), A_eq=np.ones((1, m * n)), b_eq=[total],
                  bounds=(0, None), method="highs", options={"primal_feasibility_tolerance": 1e-10,
                                                             "dual_feasibility_tolerance": 1e-10})
    assert res.status == 0
    return float(res.fun) / total


@pytest.mark.parametrize("d", [1, 2])
def test_partial_mass_matches_linprog(d: int) -> None:
    rng = np.random.default_rng(11 + d)
    for _ in range(15):
        m, n = rng.integers(1, 16, size=2)
        pa, wa = _sig(rng, int(m), d, zeros=True)
        pb, wb = _sig(rng, int(n), d)
        wb *= rng.uniform(0.3, 3.0)
        ref = _partial_lp(wa, wb, _cost(pa, pb))
        got = gi.emd(pa, wa, pb, wb)
        # HiGHS solves to ~1e-10 feasibility; our value is the exact vertex optimum.
        assert _rel(got, ref) <= 1e-7
        assert _rel(gi.emd(pb, wb, pa, wa), got) <= RTOL, "partial EMD is symmetric"


def test_cost_matrix_input_and_flow() -> None:
    rng = np.random.default_rng(3)
    for _ in range(10):
        m, n = rng.integers(1, 12, size=2)
        c = rng.uniform(0, 10, size=(m, n))
        wa = rng.uniform(0, 2, size=m)
        wb = rng.uniform(0, 2, size=n)
        wa[0] += 0.1
        wb[0] += 0.1
        d, f = gi.emd(None, wa, None, wb, cost=c, return_flow=True)
        assert f.shape == (m, n)
        total = min(wa.sum(), wb.sum())
        assert np.all(f >= 0)
        assert np.all(f.sum(1) <= wa + 1e-12) and np.all(f.sum(0) <= wb + 1e-12)
        assert f.sum() == pytest.approx(total, rel=1e-12)
        assert (f * c).sum() / total == pytest.approx(d, rel=1e-12)
        assert _rel(d, _partial_lp(wa, wb, c)) <= 1e-7


def test_flow_in_original_indexing_with_zero_weights() -> None:
    pa = np.array([0.0, 50.0, 1.0])
    wa = np.array([1.0, 0.0, 2.0])
    pb = np.array([1.0, -9.0, 0.0])
    wb = np.array([2.0, 0.0, 1.0])
    d, f = gi.emd(pa, wa, pb, wb, return_flow=True)
    assert d == 0.0
    np.testing.assert_array_equal(f, [[0, 0, 1], [0, 0, 0], [2, 0, 0]])


def test_batch_equals_single_calls() -> None:
    rng = np.random.default_rng(5)
    n_pairs, m, n = 20, 12, 9
    pa = rng.uniform(0, 10, size=(n_pairs, m, 2))
    pb = rng.uniform(0, 10, size=(n_pairs, n, 2))
    wa = rng.uniform(0, 1, size=(n_pairs, m))
    wb = rng.uniform(0, 1, size=(n_pairs, n))
    wa[:, 7:] = 0.0  # padding
    out = gi.emd_batch(pa, wa, pb, wb)
    assert out.shape == (n_pairs,)
    for k in range(n_pairs):
        assert out[k] == gi.emd(pa[k], wa[k], pb[k], wb[k])
    p1a, p1b = pa[..., 0], pb[..., 0]
    w1b = wb * (wa.sum(1) / wb.sum(1))[:, None]
    closed = gi.emd_1d_batch(p1a, wa, p1b, w1b)
    simplex = gi.emd_batch(p1a, wa, p1b, w1b)
    np.testing.assert_allclose(closed, simplex, rtol=RTOL)
    for k in range(n_pairs):
        assert _rel(closed[k], wasserstein_distance(p1a[k], p1b[k], wa[k], w1b[k])) <= RTOL


def test_emd_1d_rejects_unequal_masses() -> None:
    with pytest.raises(ValueError, match="use emd"):
        gi.emd_1d(np.array([0.0]), np.array([1.0]), np.array([1.0]), np.array([2.0]))


def test_float32_and_int_inputs_are_converted() -> None:
    pa, pb = np.array([0, 1, 2]), np.array([1.5, 3.0], dtype=np.float32)
    wa, wb = np.array([1, 1, 1]), np.array([1.5, 1.5], dtype=np.float32)
    ref = gi.emd(pa.astype(float), wa.astype(float), pb.astype(float), wb.astype(float))
    assert gi.emd(pa, wa, pb, wb) == ref
    strided = np.arange(12.0)[::2]
    assert gi.emd(strided, np.ones(6), strided[::-1].copy(), np.ones(6)) == 0.0


def _cv2_emd(pa: np.ndarray, wa: np.ndarray, pb: np.ndarray, wb: np.ndarray) -> float:
    sa = np.column_stack([wa, pa]).astype(np.float32)
    sb = np.column_stack([wb, pb]).astype(np.float32)
    return float(cv2.EMD(sa, sb, cv2.DIST_L2)[0])


@pytest.mark.parametrize("n", [256, 384])
def test_cv2_emd_suboptimal_where_ours_matches_pot(n: int) -> None:
    """cv2.EMD stops after a fixed number of iterations; we do not. Informative: cv2's error is
    printed (see -s), only our agreement with POT is asserted."""
    rng = np.random.default_rng(n)
    errs = []
    for _ in range(2):
        # Integer-valued masses and float32-representable coordinates: all three see the same input.
        pa = rng.uniform(0, 100, size=(n, 2)).astype(np.float32).astype(np.float64)
        pb = rng.uniform(0, 100, size=(n, 2)).astype(np.float32).astype(np.float64)
        wa = rng.integers(1, 5, size=n).astype(np.float64)
        wb = rng.permutation(wa)
        ref = ot.emd2(wa / wa.sum(), wb / wb.sum(), _cost(pa, pb), numItermax=10_000_000)
        ours = gi.emd(pa, wa, pb, wb)
        assert _rel(ours, ref) <= RTOL
        errs.append((_cv2_emd(pa, wa, pb, wb) - ref) / ref)
    print(f"cv2.EMD relative error on {n}-point 2-D signatures: {[f'{e:+.2e}' for e in errs]}")


def test_degenerate_lattice_matches_pot() -> None:
    """Integer lattice points with integer masses: many equal costs and degenerate bases."""
    rng = np.random.default_rng(17)
    for _ in range(5):
        pa = rng.integers(0, 6, size=(80, 2)).astype(np.float64)
        pb = rng.integers(0, 6, size=(60, 2)).astype(np.float64)
        wa = rng.integers(0, 4, size=80).astype(np.float64)
        wa[0] += 1
        wb = rng.multinomial(int(wa.sum()), np.ones(60) / 60).astype(np.float64)
        ref = ot.emd2(wa / wa.sum(), wb / wb.sum(), _cost(pa, pb), numItermax=10_000_000)
        assert _rel(gi.emd(pa, wa, pb, wb), ref) <= RTOL
        # Same with a dummy (unequal masses) against the LP.
        ref_p = _partial_lp(wa[:20], wb[:15], _cost(pa[:20], pb[:15])) if wa[:20].sum() and wb[:15].sum() else None
        if ref_p is not None:
            assert _rel(gi.emd(pa[:20], wa[:20], pb[:15], wb[:15]), ref_p) <= 1e-7
