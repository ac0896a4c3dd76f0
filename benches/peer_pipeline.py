"""The GazeEMD pipeline written the way most users would, with OpenCV in Python: the peer of
``bench_pipeline.py``.

Per object: ``cv2.saliency.StaticSaliencyFineGrained`` on the patch, numpy for the top-l /
Gaussian-rank sampling, radial distances, ``np.histogram`` on shared edges, then ``cv2.EMD``
(Rubner's transportation simplex, float32, L1 ground distance in 1-D) per object, 1-NN with null
rejection. Same parameters and same window semantics as :class:`gazeintent.method.intent.GazeEMD`
(normalised by the box diagonal). Needs opencv-contrib (cv2.saliency).
"""

from __future__ import annotations

import math
from collections import deque

import cv2
import numpy as np

from gazeintent.method.types import Detection, GazeSample


class PeerPipeline:
    """cv2.saliency + cv2.EMD implementation of the GazeEMD update."""

    def __init__(self, l: int = 2000, k: int = 40, bin_width: float = 0.05, threshold: float = 0.3, seed: int = 0) -> None:
        self.l, self.k, self.bw, self.threshold = l, k, bin_width, threshold
        self.vsf = cv2.saliency.StaticSaliencyFineGrained_create()
        self.rng = np.random.default_rng(seed)
        self.window: deque[tuple[float, float]] = deque(maxlen=k)
        self.cache: dict[int, tuple[tuple[float, ...], np.ndarray, tuple[float, float], float]] = {}
        self.dets: list[Detection] = []

    def _hypothesis(self, frame: np.ndarray, d: Detection) -> tuple[np.ndarray, tuple[float, float], float]:
        h, w = frame.shape[:2]
        x0, y0 = max(int(math.floor(d.x0)), 0), max(int(math.floor(d.y0)), 0)
        x1, y1 = min(int(math.ceil(d.x1)), w), min(int(math.ceil(d.y1)), h)
        ok, sal = self.vsf.computeSaliency(frame[y0:y1, x0:x1])
        flat = sal.ravel()
        order = np.argsort(-flat, kind="stable")[: self.l]
        r = np.minimum(np.floor(np.abs(self.rng.standard_normal(self.k)) * len(order) / 3).astype(int), len(order) - 1)
        idx = order[r]
        px, py = idx % sal.shape[1] + x0, idx // sal.shape[1] + y0
        cx, cy = d.center
        diag = math.hypot(d.width, d.height)
        return np.hypot(px - cx, py - cy) / diag, (cx, cy), diag

    def update(
        self, frame: np.ndarray | None, detections: list[Detection] | None, gaze: list[GazeSample]
    ) -> tuple[int | None, dict[int, float]]:
        """Same contract as GazeEMD.update (returns target and distances)."""
        for s in gaze:
            if s.confidence >= 0.6 and math.isfinite(s.x) and math.isfinite(s.y):
                self.window.append((s.x, s.y))
        if detections is not None:
            self.dets = list(detections)
        dist: dict[int, float] = {}
        g = np.array(self.window, dtype=np.float64).reshape(-1, 2)
        for d in self.dets:
            tid = int(d.track_id)  # type: ignore[arg-type]
            box = (d.x0, d.y0, d.x1, d.y1)
            c = self.cache.get(tid)
            if c is None or (frame is not None and c[0] != box):
                radial, centre, diag = self._hypothesis(frame, d)  # type: ignore[arg-type]
                self.cache[tid] = c = (box, radial, centre, diag)
            _, radial, (cx, cy), diag = c
            rg = np.hypot(g[:, 0] - cx, g[:, 1] - cy) / diag
            top = max(radial.max(), rg.max())
            edges = np.arange(0.0, top + 2 * self.bw, self.bw)
            hs, _ = np.histogram(radial, edges)
            hg, _ = np.histogram(rg, edges)
            mid = (edges[:-1] + edges[1:]) / 2
            ms, mg = hs > 0, hg > 0
            sig_s = np.stack([hs[ms] / hs.sum(), mid[ms]], 1).astype(np.float32)
            sig_g = np.stack([hg[mg] / hg.sum(), mid[mg]], 1).astype(np.float32)
            emd, _, _ = cv2.EMD(sig_s, sig_g, cv2.DIST_L1)
            dist[tid] = float(emd)
        if not dist:
            return None, dist
        best = min(dist, key=dist.__getitem__)
        return (best if dist[best] <= self.threshold else None), dist
