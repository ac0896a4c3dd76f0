"""Pupil Labs' dispersion–duration fixation detector (I-DT), offline and online.

This re-implements the algorithm of Pupil Player's offline fixation detector
(``detect_fixations`` in ``pupil_src/shared_modules/fixation_detector.py`` of pupil-labs/pupil,
v1.x–v3.x), for 2-D gaze in camera pixels:

1. Samples with confidence ``<= min_confidence`` (Pupil: ``min_data_confidence`` = 0.6) are dropped.
2. Grow a window until it spans at least ``min_duration`` (and holds ≥ 2 samples).
3. Dispersion = the largest angle between any two gaze rays of the window (Pupil: ``pdist(...,
   "cosine")`` then ``arccos(1 − max)``). If it exceeds ``max_dispersion``, drop the oldest sample
   and go to 2.
4. Otherwise a fixation starts: take every further sample up to ``start + max_duration``. If that
   whole window is within ``max_dispersion`` it is the fixation; else a binary search finds where
   the fixation ends and the samples after it are put back for the next window.
5. The next window starts empty after the fixation; fixations never overlap.

Two details are kept on purpose so that the output matches Pupil's: the binary search returns one
sample fewer than the longest in-threshold prefix whenever that prefix is longer than the
minimal window (Pupil's ``final_base_data = slicable[:left_idx]``), and a window that reaches
``min_duration`` only with the very last sample of the data is not checked (Pupil's loop ends when
no data remains).

Pupil uses the eye model's 3-D gaze points when they exist ("3d gaze") and unprojected 2-D gaze
otherwise ("2d gaze"); here gaze rays come from :class:`gazeintent.method.camera.CameraIntrinsics` (pixels
→ undistorted unit rays), or are given directly (:func:`detect_fixations_from_rays`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.types import GazeSample

__all__ = [
    "Fixation",
    "FixationParams",
    "detect_fixations",
    "detect_fixations_from_rays",
    "OnlineFixationDetector",
    "fixation_sample_mask",
]


@dataclass(frozen=True, slots=True)
class FixationParams:
    """Thresholds of the detector; the defaults are Pupil Player's (1.5°, 80 ms, 220 ms, 0.6)."""

    max_dispersion_deg: float = 1.5
    min_duration: float = 0.080  # seconds
    max_duration: float = 0.220  # seconds
    min_confidence: float = 0.6  # samples with confidence <= this are ignored (Pupil: "> min")

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_dispersion_deg) and self.max_dispersion_deg > 0):
            raise ValueError(f"max_dispersion_deg must be a positive number, got {self.max_dispersion_deg!r}")
        if not (math.isfinite(self.min_duration) and self.min_duration >= 0):
            raise ValueError(f"min_duration must be ≥ 0 seconds, got {self.min_duration!r}")
        if not (self.max_duration >= self.min_duration):
            raise ValueError(
                f"max_duration ({self.max_duration}) must be ≥ min_duration ({self.min_duration}) seconds"
            )
        if not (0.0 <= self.min_confidence <= 1.0):
            raise ValueError(f"min_confidence must lie in [0, 1], got {self.min_confidence!r}")


@dataclass(frozen=True, slots=True)
class Fixation:
    """One detected fixation.

    ``start``/``end`` are the timestamps of its first and last sample, ``duration = end − start``
    (seconds), ``x``/``y`` the mean gaze position (pixels; Pupil averages norm_pos the same way),
    ``dispersion`` the largest pairwise angle of its samples (degrees), ``first_index``/
    ``last_index`` positions of its first/last sample in the input stream (all samples counted,
    also the dropped low-confidence ones), ``n_samples`` how many samples it holds.
    """

    start: float
    end: float
    duration: float
    x: float
    y: float
    dispersion: float
    first_index: int
    last_index: int
    n_samples: int
    confidence: float

    def contains_time(self, t: float) -> bool:
        """Whether ``t`` lies within [start, end]."""
        return self.start <= t <= self.end


def _dispersion_deg(rays: np.ndarray) -> float:
    """Largest angle (degrees) between any two of the unit rays (Pupil's vector_dispersion)."""
    if rays.shape[0] < 2:
        return 0.0
    g = rays @ rays.T
    return math.degrees(math.acos(min(1.0, max(-1.0, float(g.min())))))


def _make_fixation(
    idx: list[int], t: np.ndarray, x: np.ndarray, y: np.ndarray, conf: np.ndarray, rays: np.ndarray
) -> Fixation:
    sel = np.asarray(idx)
    return Fixation(
        start=float(t[sel[0]]),
        end=float(t[sel[-1]]),
        duration=float(t[sel[-1]] - t[sel[0]]),
        x=float(np.mean(x[sel])),
        y=float(np.mean(y[sel])),
        dispersion=_dispersion_deg(rays[sel]),
        first_index=int(sel[0]),
        last_index=int(sel[-1]),
        n_samples=int(sel.size),
        confidence=float(np.mean(conf[sel])),
    )


def _validate_stream(
    timestamps: np.ndarray, x: np.ndarray, y: np.ndarray, confidence: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(timestamps, dtype=np.float64)
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"timestamps must be 1-D, got shape {t.shape}")
    n = t.shape[0]
    c = np.ones(n) if confidence is None else np.asarray(confidence, dtype=np.float64)
    for name, arr in (("x", xa), ("y", ya), ("confidence", c)):
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},) like timestamps, got {arr.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("timestamps contain NaN or inf")
    if n > 1 and np.any(np.diff(t) < 0):
        i = int(np.argmax(np.diff(t) < 0))
        raise ValueError(f"timestamps go backwards at index {i + 1} ({t[i]} → {t[i + 1]})")
    if np.any(np.isnan(c)):
        raise ValueError("confidence contains NaN")
    return t, xa, ya, c


def detect_fixations_from_rays(
    timestamps: np.ndarray,
    rays: np.ndarray,
    confidence: np.ndarray | None = None,
    params: FixationParams | None = None,
    x: np.ndarray | None = None,
    y: np.ndarray | None = None,
) -> list[Fixation]:
    """Offline detection on unit gaze rays of shape (N, 3) (e.g. Pupil's 3-D gaze directions).

    ``x``/``y`` (optional, same length) are averaged into the fixation centre; without them the
    centre is reported as NaN. Rays of low-confidence samples may be NaN (they are ignored).
    """
    p = params or FixationParams()
    t = np.asarray(timestamps, dtype=np.float64)
    n = t.shape[0] if t.ndim == 1 else -1
    r = np.asarray(rays, dtype=np.float64)
    if r.shape != (n, 3):
        raise ValueError(f"rays must have shape ({n}, 3) to match timestamps, got {r.shape}")
    xa = np.full(n, np.nan) if x is None else x
    ya = np.full(n, np.nan) if y is None else y
    t, xa, ya, c = _validate_stream(t, xa, ya, confidence)
    valid = c > p.min_confidence
    if np.any(~np.isfinite(r[valid])):
        raise ValueError("rays of samples above min_confidence contain NaN or inf")
    norms = np.linalg.norm(np.where(valid[:, None], r, 1.0), axis=1, keepdims=True)
    if np.any(norms[valid] == 0):
        raise ValueError("a gaze ray has zero length")
    r = np.where(valid[:, None], r / norms, 0.0)
    return _pupil_idt(np.flatnonzero(valid).tolist(), t, xa, ya, c, r, p)


def detect_fixations(
    timestamps: np.ndarray,
    x_px: np.ndarray,
    y_px: np.ndarray,
    confidence: np.ndarray | None,
    camera: CameraIntrinsics,
    params: FixationParams | None = None,
) -> list[Fixation]:
    """Offline detection on 2-D gaze in camera pixels (Pupil's "2d gaze" method).

    ``confidence`` None means every sample is valid. Low-confidence samples (≤
    ``params.min_confidence``) are ignored and may carry NaN coordinates; NaN in a valid sample,
    differing lengths or timestamps going backwards raise ValueError.
    """
    p = params or FixationParams()
    t, xa, ya, c = _validate_stream(timestamps, x_px, y_px, confidence)
    valid = c > p.min_confidence
    if not (np.all(np.isfinite(xa[valid])) and np.all(np.isfinite(ya[valid]))):
        raise ValueError("x_px/y_px of samples above min_confidence contain NaN or inf")
    rays = np.zeros((t.shape[0], 3))
    if np.any(valid):
        rays[valid] = camera.pixel_to_ray(xa[valid], ya[valid])
    return _pupil_idt(np.flatnonzero(valid).tolist(), t, xa, ya, c, rays, p)


def _pupil_idt(
    order: list[int],
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    c: np.ndarray,
    rays: np.ndarray,
    p: FixationParams,
) -> list[Fixation]:
    """The offline loop, step for step as Pupil's ``detect_fixations`` (indices into the arrays)."""
    fixations: list[Fixation] = []
    queue: deque[int] = deque()
    remaining: deque[int] = deque(order)
    while remaining:
        if len(queue) < 2 or t[queue[-1]] - t[queue[0]] < p.min_duration:
            queue.append(remaining.popleft())
            continue
        if _dispersion_deg(rays[list(queue)]) > p.max_dispersion_deg:
            queue.popleft()
            continue
        left = len(queue)
        while remaining and t[remaining[0]] <= t[queue[0]] + p.max_duration:
            queue.append(remaining.popleft())
        window = list(queue)
        if _dispersion_deg(rays[window]) <= p.max_dispersion_deg:
            fixations.append(_make_fixation(window, t, x, y, c, rays))
            queue.clear()
            continue
        right = len(window)
        while left < right - 1:
            middle = (left + right) // 2
            if _dispersion_deg(rays[window[: middle + 1]]) <= p.max_dispersion_deg:
                left = middle
            else:
                right = middle
        fixations.append(_make_fixation(window[:left], t, x, y, c, rays))
        queue.clear()
        remaining.extendleft(reversed(window[left:]))
    return fixations


def fixation_sample_mask(n: int, fixations: Iterable[Fixation], valid: np.ndarray | None = None) -> np.ndarray:
    """Per-sample boolean: sample i lies between a fixation's first and last index (and is valid).

    ``valid`` (optional, length n) removes samples the detector ignored (low confidence), which
    Pupil's detector lets a fixation span.
    """
    mask = np.zeros(n, dtype=bool)
    for f in fixations:
        mask[f.first_index : f.last_index + 1] = True
    if valid is not None:
        v = np.asarray(valid, dtype=bool)
        if v.shape != (n,):
            raise ValueError(f"valid must have shape ({n},), got {v.shape}")
        mask &= v
    return mask


@dataclass(slots=True)
class _Item:
    index: int
    t: float
    x: float
    y: float
    c: float
    ray: np.ndarray


class OnlineFixationDetector:
    """The same detector fed one sample at a time; yields the same fixations as the offline one.

    :meth:`update` returns the fixations completed by that sample (usually none). A fixation is
    known to be over as soon as a sample leaves the dispersion threshold or passes
    ``start + max_duration``, so it is reported with at most ``max_duration`` of delay;
    :attr:`current` tells whether the newest samples already form a fixation (≥ ``min_duration``
    within ``max_dispersion``) while it is still growing. :meth:`flush` ends the stream (as the
    end of the data does offline).

    Unlike the offline loop this keeps, while a fixation grows, the running maximum pairwise angle
    instead of re-measuring the whole window, and ends the fixation at the first sample that breaks
    the threshold — the dispersion of a growing set never shrinks, so the result is the same.
    """

    def __init__(self, camera: CameraIntrinsics | None, params: FixationParams | None = None) -> None:
        """``camera`` turns pixels into rays; None means samples come with rays (:meth:`update_ray`)."""
        self.camera = camera
        self.params = params or FixationParams()
        self._queue: list[_Item] = []
        self._remaining: deque[_Item] = deque()
        self._extending = False  # the window passed the min-duration test and is growing
        self._left = 0  # window length when it passed that test (Pupil's left_idx)
        self._min_dot = 1.0  # smallest pairwise dot product in the growing window
        self._broken_at: int | None = None  # window length when the threshold was first exceeded
        self._count = 0
        self._last_t = -math.inf

    # -- input -------------------------------------------------------------------------------
    def update(self, sample: GazeSample) -> list[Fixation]:
        """Feed one gaze sample (pixels); returns the fixations this sample completed."""
        if self.camera is None:
            raise ValueError("this detector was built without a camera: use update_ray()")
        if sample.confidence > self.params.min_confidence:
            if not (math.isfinite(sample.x) and math.isfinite(sample.y)):
                raise ValueError(f"gaze sample at t={sample.timestamp} has NaN/inf coordinates")
            ray = np.array(self.camera.pixel_to_ray_one(sample.x, sample.y))
        else:
            ray = np.zeros(3)
        return self._push(sample.timestamp, sample.x, sample.y, sample.confidence, ray)

    def update_ray(self, timestamp: float, ray: np.ndarray, confidence: float = 1.0,
                   x: float = math.nan, y: float = math.nan) -> list[Fixation]:
        """Feed one sample given as a gaze direction (3 numbers, any length > 0)."""
        r = np.asarray(ray, dtype=np.float64).reshape(-1)
        if r.shape != (3,):
            raise ValueError(f"ray must have 3 components, got shape {r.shape}")
        if confidence > self.params.min_confidence:
            nrm = float(np.linalg.norm(r))
            if not (math.isfinite(nrm) and nrm > 0):
                raise ValueError(f"ray at t={timestamp} is NaN, inf or zero")
            r = r / nrm
        return self._push(timestamp, x, y, confidence, r)

    def flush(self) -> list[Fixation]:
        """End of the stream: report a fixation still growing (as the offline loop does at the end)."""
        out: list[Fixation] = []
        if self._extending:
            out.append(self._finish(len(self._queue) if self._broken_at is None else self._final_len()))
        self._queue.clear()
        self._remaining.clear()
        self._extending = False
        return out

    def reset(self) -> None:
        """Forget everything (e.g. after a gap in the stream)."""
        self.flush()
        self._count = 0
        self._last_t = -math.inf

    # -- state ---------------------------------------------------------------------------------
    @property
    def current(self) -> Fixation | None:
        """The fixation the newest samples form right now, or None (saccade, not enough data yet)."""
        if not self._extending or self._broken_at is not None or not self._queue:
            return None
        return self._fixation_of(self._queue)

    # -- internals -----------------------------------------------------------------------------
    def _push(self, t: float, x: float, y: float, c: float, ray: np.ndarray) -> list[Fixation]:
        if not math.isfinite(t):
            raise ValueError(f"timestamp must be finite, got {t!r}")
        if math.isnan(c):
            raise ValueError(f"confidence at t={t} is NaN")
        if t < self._last_t:
            raise ValueError(f"timestamps go backwards: {t} after {self._last_t}")
        self._last_t = t
        index = self._count
        self._count += 1
        if c <= self.params.min_confidence:
            return []  # ignored, as Pupil drops low-confidence data before detecting
        self._remaining.append(_Item(index, t, x, y, c, ray))
        return self._advance()

    def _advance(self) -> list[Fixation]:
        out: list[Fixation] = []
        p = self.params
        q = self._queue
        while self._remaining:
            if self._extending:
                nxt = self._remaining[0]
                if nxt.t > q[0].t + p.max_duration:
                    # window complete and never broken: the whole window is the fixation
                    out.append(self._finish(len(q)))
                    continue
                self._remaining.popleft()
                q.append(nxt)
                if self._broken_at is None:
                    dots = np.array([nxt.ray @ it.ray for it in q[:-1]])
                    self._min_dot = min(self._min_dot, float(dots.min()))
                    if _angle_of(self._min_dot) > p.max_dispersion_deg:
                        self._broken_at = len(q)
                        out.append(self._finish(self._final_len()))
                continue
            if len(q) < 2 or q[-1].t - q[0].t < p.min_duration:
                q.append(self._remaining.popleft())
                continue
            if _dispersion_deg(np.stack([it.ray for it in q])) > p.max_dispersion_deg:
                q.pop(0)
                continue
            self._extending = True
            self._left = len(q)
            g = np.stack([it.ray for it in q])
            self._min_dot = float((g @ g.T).min())
            self._broken_at = None
        return out

    def _final_len(self) -> int:
        # The longest in-threshold prefix has broken_at − 1 samples; Pupil's binary search keeps
        # one fewer than that unless it is the minimal window itself.
        assert self._broken_at is not None
        longest = self._broken_at - 1
        return self._left if longest <= self._left else longest - 1

    def _finish(self, length: int) -> Fixation:
        q = self._queue
        fix = self._fixation_of(q[:length])
        self._remaining.extendleft(reversed(q[length:]))
        q.clear()
        self._extending = False
        self._broken_at = None
        return fix

    @staticmethod
    def _fixation_of(items: list[_Item]) -> Fixation:
        rays = np.stack([it.ray for it in items])
        return Fixation(
            start=float(items[0].t),
            end=float(items[-1].t),
            duration=float(items[-1].t - items[0].t),
            x=float(np.mean([it.x for it in items])),
            y=float(np.mean([it.y for it in items])),
            dispersion=_dispersion_deg(rays),
            first_index=items[0].index,
            last_index=items[-1].index,
            n_samples=len(items),
            confidence=float(np.mean([it.c for it in items])),
        )


def _angle_of(dot: float) -> float:
    return math.degrees(math.acos(min(1.0, max(-1.0, dot))))
