"""Peer comparison of the EMD kernels, one process, same inputs.

(a) 1-D 16-bin signatures: ``emd_batch`` (transportation simplex) per pair vs ``cv2.EMD`` per pair.
(b) 2-D 64-point signatures: ``emd`` per call and ``emd_batch`` vs POT ``ot.emd2`` (cost matrix
    included: ours computes it internally); plus cv2.EMD's relative error against POT there.
(c) exact 1-D: ``emd_1d_batch`` per pair vs ``scipy.stats.wasserstein_distance`` per pair.

Times are medians over repeats, per pair, in microseconds; (b) also reports the fastest repeat of
each (``min_us``, ``peer_min_us``, ``speedup_min``), steadier on a shared machine. Run: ``python benches/compare_emd.py``
(``--quick`` for a smoke run). ``run(quick)`` returns the rows for benches/compare.py.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import cv2
import numpy as np
import ot
from scipy.stats import wasserstein_distance

import gazeintent as gi

_MINIMA: list[float] = []


def _median_times(fns: list[Callable[[], object]], repeats: int) -> list[float]:
    """Median wall time of each ``fn()`` in seconds. The calls are interleaved (a, b, a, b, ...)
    so that all of them see the same machine load; one warm-up call each first. The minima of
    the same repeats are left in ``_MINIMA`` (on a shared, loaded machine the fastest repeat is
    the steadier figure; both are reported)."""
    for fn in fns:
        fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    _MINIMA[:] = [min(t) for t in times]
    return [statistics.median(t) for t in times]


def _hist_1d(rng: np.random.Generator, n_pairs: int, bins: int) -> tuple[np.ndarray, np.ndarray]:
    pos = np.tile(np.arange(bins) + 0.5, (n_pairs, 1))
    w = rng.uniform(0.05, 1.0, (n_pairs, bins))
    return pos, w / w.sum(1, keepdims=True)


def _cv2_sig(w: np.ndarray, pos: np.ndarray) -> np.ndarray:
    return np.column_stack([w, pos.reshape(len(w), -1)]).astype(np.float32)


def _row(name: str, ours_s: float, peer: str, peer_s: float, target: float, **extra: object) -> dict:
    ratio = peer_s / ours_s
    return {"bench": name, "ours_us": ours_s * 1e6, "peer": peer, "peer_us": peer_s * 1e6,
            "speedup": ratio, "target": target, "meets_target": ratio >= target, **extra}


def run(quick: bool = False) -> list[dict]:
    """Run the three comparisons; returns one dict per measurement."""
    rng = np.random.default_rng(2026)
    reps = 3 if quick else 11
    rows: list[dict] = []

    # (a) 1-D 16 bins: emd_batch vs cv2.EMD.
    n_a = 200 if quick else 2000
    pa, wa = _hist_1d(rng, n_a, 16)
    pb, wb = _hist_1d(rng, n_a, 16)
    sa = [_cv2_sig(wa[k], pa[k]) for k in range(n_a)]
    sb = [_cv2_sig(wb[k], pb[k]) for k in range(n_a)]
    t_ours, t_cv, t_call = (t / n_a for t in _median_times([
        lambda: gi.emd_batch(pa, wa, pb, wb),
        lambda: [cv2.EMD(sa[k], sb[k], cv2.DIST_L1) for k in range(n_a)],
        lambda: [gi.emd(pa[k], wa[k], pb[k], wb[k]) for k in range(n_a)],
    ], reps))
    rows.append(_row("1-D 16 bins, emd_batch", t_ours, "cv2.EMD", t_cv, 10.0, ours_per_call_us=t_call * 1e6))

    # (b) 2-D 64 points: emd / emd_batch vs ot.emd2.
    n_b = 20 if quick else 200
    qa = rng.uniform(0, 100, (n_b, 64, 2))
    qb = rng.uniform(0, 100, (n_b, 64, 2))
    va = rng.uniform(0.05, 1.0, (n_b, 64))
    vb = rng.uniform(0.05, 1.0, (n_b, 64))
    va /= va.sum(1, keepdims=True)
    vb /= vb.sum(1, keepdims=True)
    t_call, t_batch, t_pot = (t / n_b for t in _median_times([
        lambda: [gi.emd(qa[k], va[k], qb[k], vb[k]) for k in range(n_b)],
        lambda: gi.emd_batch(qa, va, qb, vb),
        lambda: [ot.emd2(va[k], vb[k], ot.dist(qa[k], qb[k], metric="euclidean")) for k in range(n_b)],
    ], reps))
    m_call, m_batch, m_pot = (t / n_b for t in _MINIMA)
    ours = gi.emd_batch(qa, va, qb, vb)
    pot = np.array([ot.emd2(va[k], vb[k], ot.dist(qa[k], qb[k], metric="euclidean"), numItermax=10**7)
                    for k in range(n_b)])
    cvv = np.array([cv2.EMD(_cv2_sig(va[k], qa[k]), _cv2_sig(vb[k], qb[k]), cv2.DIST_L2)[0] for k in range(n_b)])
    ours_err = float(np.max(np.abs(ours - pot) / pot))
    cv_err = np.abs(cvv - pot) / pot
    rows.append(_row("2-D 64 points, emd per call", t_call, "ot.emd2", t_pot, 5.0, max_rel_err_vs_pot=ours_err,
                     min_us=m_call * 1e6, peer_min_us=m_pot * 1e6, speedup_min=m_pot / m_call))
    rows.append(_row("2-D 64 points, emd_batch", t_batch, "ot.emd2", t_pot, 5.0, max_rel_err_vs_pot=ours_err,
                     min_us=m_batch * 1e6, peer_min_us=m_pot * 1e6, speedup_min=m_pot / m_batch,
                     cv2_rel_err_median=float(np.median(cv_err)), cv2_rel_err_max=float(np.max(cv_err))))

    # (c) exact 1-D: emd_1d_batch vs scipy.
    n_c = 500 if quick else 5000
    xa, ya = _hist_1d(rng, n_c, 16)
    xb, yb = _hist_1d(rng, n_c, 16)
    n_sc = min(n_c, 1000)
    t_ours, t_sc = _median_times([
        lambda: gi.emd_1d_batch(xa, ya, xb, yb),
        lambda: [wasserstein_distance(xa[k], xb[k], ya[k], yb[k]) for k in range(n_sc)],
    ], reps)
    t_ours, t_sc = t_ours / n_c, t_sc / n_sc
    rows.append(_row("1-D 16 bins exact, emd_1d_batch", t_ours, "scipy.stats.wasserstein_distance", t_sc, 50.0))
    return rows


def main() -> None:
    """Print the comparison table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer pairs and repeats (smoke run)")
    args = ap.parse_args()
    for r in run(args.quick):
        shown = {"bench", "ours_us", "peer", "peer_us", "speedup", "target", "meets_target"}
        extra = {k: v for k, v in r.items() if k not in shown}
        print(f"{r['bench']:<34} ours {r['ours_us']:9.2f} us | {r['peer']} {r['peer_us']:9.2f} us | "
              f"x{r['speedup']:.1f} (target x{r['target']:.0f}: {'met' if r['meets_target'] else 'NOT met'}) "
              + " ".join(f"{k}={v:.3g}" for k, v in extra.items()))


if __name__ == "__main__":
    main()
