"""Reference implementations of the gazeintent kernels, written with OpenCV, numpy, POT and scipy.

Used two ways (tests and benchmarks only; the package never imports this module):

* as the test oracle for the Rust kernels (``tests/test_intent.py``),
* as the "same pipeline written with cv2.saliency + cv2.EMD in Python" peer of the benchmark
  (``benches/peer_pipeline.py``).

The signatures follow ``gazeintent._core`` (see ``_core.pyi``).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

KERNEL_NAMES = (
    "saliency_vsf",
    "sample_hypothetic_gaze",
    "signature",
    "emd",
    "emd_1d",
    "emd_batch",
    "emd_1d_batch",
    "kl_divergence",
    "bhattacharyya",
)

__all__ = [*KERNEL_NAMES, "KERNEL_NAMES"]


_VSF = None


def saliency_vsf(image: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
    """VSF saliency by ``cv2.saliency.StaticSaliencyFineGrained`` (needs the contrib build)."""
    global _VSF
    if _VSF is None:
        _VSF = cv2.saliency.StaticSaliencyFineGrained_create()
    ok, sal = _VSF.computeSaliency(np.ascontiguousarray(image))
    if not ok:
        raise RuntimeError("cv2 saliency failed")
    return np.asarray(sal, dtype=np.float32)


def sample_hypothetic_gaze(saliency: np.ndarray, l: int, k: int, seed: int) -> npt.NDArray[np.float64]:
    """Top-``l`` pixels by saliency (descending, ties by raster order); ``k`` ranks
    r = min(⌊|z|·l/3⌋, l−1), z ~ N(0, 1); returns (k, 2) float64 (x, y)."""
    h, w = saliency.shape
    flat = np.asarray(saliency, dtype=np.float64).ravel()
    l_eff = max(1, min(int(l), flat.size))
    order = np.argsort(-flat, kind="stable")[:l_eff]
    rng = np.random.default_rng(seed)
    z = rng.standard_normal(int(k))
    r = np.minimum(np.floor(np.abs(z) * l_eff / 3.0).astype(np.int64), l_eff - 1)
    idx = order[r]
    return np.stack([(idx % w).astype(np.float64), (idx // w).astype(np.float64)], axis=1)


def signature(values: np.ndarray, bin_width: float, origin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Histogram ``values`` ((n,) or (n, 2)) into bins of ``bin_width`` from ``origin``; return
    the centres and counts of the non-empty bins."""
    v = np.asarray(values, dtype=np.float64)
    idx = np.floor((v - origin) / bin_width).astype(np.int64)
    if v.ndim == 1:
        u, c = np.unique(idx, return_counts=True)
        return origin + (u + 0.5) * bin_width, c.astype(np.float64)
    u, c = np.unique(idx, axis=0, return_counts=True)
    return origin + (u + 0.5) * bin_width, c.astype(np.float64)


def _as2d(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    return p[:, None] if p.ndim == 1 else p


def emd(
    pos_a: np.ndarray,
    w_a: np.ndarray,
    pos_b: np.ndarray,
    w_b: np.ndarray,
    *,
    cost: np.ndarray | None = None,
    return_flow: bool = False,
) -> Any:
    """Rubner's EMD: optimal work / total flow, partial matching when masses differ (scipy LP)."""
    from scipy.optimize import linprog

    a = np.asarray(w_a, dtype=np.float64)
    b = np.asarray(w_b, dtype=np.float64)
    if cost is None:
        pa, pb = _as2d(pos_a), _as2d(pos_b)
        cost = np.sqrt(((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1))
    m, n = cost.shape
    total = min(a.sum(), b.sum())
    if abs(a.sum() - b.sum()) <= 1e-12 * max(a.sum(), 1.0):
        import ot

        flow = ot.emd(a, b, cost)
        work = float((flow * cost).sum())
    else:
        a_ub = np.zeros((m + n, m * n))
        for i in range(m):
            a_ub[i, i * n : (i + 1) * n] = 1
        for j in range(n):
            a_ub[m + j, j::n] = 1
        res = linprog(
            cost.ravel(),
            A_ub=a_ub,
            b_ub=np.concatenate([a, b]),
            A_eq=np.ones((1, m * n)),
            b_eq=[total],
            bounds=(0, None),
            method="highs",
        )
        flow = res.x.reshape(m, n)
        work = float(res.fun)
    d = work / total
    return (d, flow) if return_flow else d


def emd_1d(pos_a: np.ndarray, w_a: np.ndarray, pos_b: np.ndarray, w_b: np.ndarray) -> float:
    """Exact 1-D EMD for equal (normalised) masses: ∫|F_a − F_b|."""
    a = np.asarray(w_a, dtype=np.float64) / np.sum(w_a)
    b = np.asarray(w_b, dtype=np.float64) / np.sum(w_b)
    x = np.concatenate([np.asarray(pos_a, float), np.asarray(pos_b, float)])
    wts = np.concatenate([a, -b])
    o = np.argsort(x, kind="stable")
    x, wts = x[o], wts[o]
    cdf = np.cumsum(wts)[:-1]
    return float(np.sum(np.abs(cdf) * np.diff(x)))


def emd_batch(pos_a: np.ndarray, w_a: np.ndarray, pos_b: np.ndarray, w_b: np.ndarray) -> np.ndarray:
    """Row-wise 1-D EMD; zero weights pad."""
    out = np.empty(pos_a.shape[0])
    for i in range(pos_a.shape[0]):
        ma, mb = w_a[i] > 0, w_b[i] > 0
        out[i] = emd_1d(pos_a[i][ma], w_a[i][ma], pos_b[i][mb], w_b[i][mb]) if ma.any() and mb.any() else math.inf
    return out


def emd_1d_batch(pos_a: np.ndarray, w_a: np.ndarray, pos_b: np.ndarray, w_b: np.ndarray) -> np.ndarray:
    """Row-wise closed-form 1-D EMD of equal masses (same as :func:`emd_batch` here)."""
    return emd_batch(pos_a, w_a, pos_b, w_b)


def kl_divergence(p: np.ndarray, q: np.ndarray) -> float:
    """``cv2.compareHist(p, q, HISTCMP_KL_DIV)``."""
    return float(cv2.compareHist(np.asarray(p, np.float32), np.asarray(q, np.float32), cv2.HISTCMP_KL_DIV))


def bhattacharyya(p: np.ndarray, q: np.ndarray) -> float:
    """``cv2.compareHist(p, q, HISTCMP_BHATTACHARYYA)``."""
    return float(
        cv2.compareHist(np.asarray(p, np.float32), np.asarray(q, np.float32), cv2.HISTCMP_BHATTACHARYYA)
    )


