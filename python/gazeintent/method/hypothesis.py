"""Object saliency → hypothetic gaze points, cached per tracked object.

The saliency and sampling kernels are imported by name from the Rust extension
(``gazeintent._core``; its stub ``_core.pyi`` is checked against the build by stubtest). For each
detected object
the patch ``frame[y0:y1, x0:x1]`` (a view, clipped to the frame) goes through the VSF saliency
kernel; ``k`` hypothetic gaze points are drawn from its ``l`` most salient pixels (paper, Section
III-B) and stored as offsets from the box centre p(x, y), so that the per-gaze-sample work later
is only arithmetic on small arrays.

Caching: the hypothesis of a track is reused until its box changes by more than
``box_tolerance`` pixels on any edge (default 0.5 px: detector boxes are floats, and sub-pixel
wobble does not change the integer crop). Degenerate boxes (zero area after clipping, or entirely
outside the frame) have no hypothesis: :meth:`HypothesisCache.get` returns None, logs a warning
once per track, and the classifier gives that object distance ``inf``.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gazeintent._core import hypothetic_gaze_batch, saliency_vsf, sample_hypothetic_gaze, seed_sequence_state
from gazeintent.method.types import Detection

__all__ = [
    "Hypothesis",
    "HypothesisCache",
    "crop_box",
    "compute_hypothesis",
    "compute_hypotheses",
    "validate_frame",
]

# The fast kernels (the saliency and sampling of all changed boxes of a frame in one call,
# GazeEMD's per-sample radial EMD of all objects in one call, the seed words in Rust) and the
# per-box / per-object / numpy reference paths give bit-identical results
# (tests/test_intent_fused.py). False selects the references, which the tests compare against.
FUSED = True

log = logging.getLogger(__name__)

# Boxes smaller than this (after clipping) on either side are skipped: the VSF surround needs
# a few pixels and a 1-pixel patch has no "salient part".
MIN_PATCH_SIDE = 2


def validate_frame(frame: np.ndarray) -> None:
    """Raise ``ValueError`` unless ``frame`` is a uint8 H×W or H×W×3 (BGR) image."""
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"frame must be a numpy array, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise ValueError(f"frame must have dtype uint8, got {frame.dtype}")
    if not (frame.ndim == 2 or (frame.ndim == 3 and frame.shape[2] == 3)):
        raise ValueError(f"frame must be H×W or H×W×3 (BGR), got shape {frame.shape}")
    if frame.shape[0] == 0 or frame.shape[1] == 0:
        raise ValueError(f"frame is empty (shape {frame.shape})")


def crop_box(frame_shape: tuple[int, ...], det: Detection) -> tuple[int, int, int, int] | None:
    """Integer crop (x0, y0, x1, y1) of ``det`` clipped to a frame of ``frame_shape``, or None
    when the clipped box is thinner than ``MIN_PATCH_SIDE`` pixels (empty or out of frame)."""
    h, w = int(frame_shape[0]), int(frame_shape[1])
    x0 = max(int(math.floor(det.x0)), 0)
    y0 = max(int(math.floor(det.y0)), 0)
    x1 = min(int(math.ceil(det.x1)), w)
    y1 = min(int(math.ceil(det.y1)), h)
    if x1 - x0 < MIN_PATCH_SIDE or y1 - y0 < MIN_PATCH_SIDE:
        return None
    return x0, y0, x1, y1


@dataclass(frozen=True, slots=True)
class Hypothesis:
    """The hypothetic gaze of one object for one box.

    ``offsets`` are the k hypothetic points relative to the box centre (x, y) in pixels;
    ``radial`` their Euclidean distances to the centre (the paper's π_s); ``diagonal`` the box
    diagonal (used when distances are normalised by object size).
    """

    box: tuple[float, float, float, float]
    center: tuple[float, float]
    offsets: npt.NDArray[np.float64]
    radial: npt.NDArray[np.float64]
    diagonal: float


def compute_hypothesis(frame: np.ndarray, det: Detection, l: int, k: int, seed: int) -> Hypothesis | None:
    """Saliency of the object's patch → k hypothetic gaze points (None for a degenerate box)."""
    crop = crop_box(frame.shape, det)
    if crop is None:
        return None
    x0, y0, x1, y1 = crop
    patch = frame[y0:y1, x0:x1]  # a strided view: the kernel accepts it without a copy
    sal = np.asarray(saliency_vsf(patch))
    if not np.all(np.isfinite(sal)) or float(sal.max() - sal.min()) <= 0.0:
        # A flat patch has no salient part (VSF is 0/0 there): every pixel is equally likely.
        sal = np.zeros_like(sal)  # float32, the kernel map's shape
        rng = np.random.default_rng(seed)
        pts = np.stack([rng.uniform(0, sal.shape[1], k), rng.uniform(0, sal.shape[0], k)], axis=1)
    else:
        # l is capped at the patch's pixel count (a small box has fewer than l pixels).
        l_eff = min(int(l), int(sal.size))
        pts = np.asarray(sample_hypothetic_gaze(sal, l_eff, int(k), int(seed)), dtype=np.float64)
    cx, cy = det.center
    offsets = pts + np.array([x0 - cx, y0 - cy])
    radial = np.hypot(offsets[:, 0], offsets[:, 1])
    return Hypothesis(
        box=(det.x0, det.y0, det.x1, det.y1),
        center=(cx, cy),
        offsets=offsets,
        radial=radial,
        diagonal=max(math.hypot(det.width, det.height), 1e-9),
    )


def compute_hypotheses(frame: np.ndarray, dets: Sequence[Detection], l: int, k: int,
                       seeds: Sequence[int]) -> list[Hypothesis | None]:
    """:func:`compute_hypothesis` of several boxes of one frame (``seeds[i]`` for ``dets[i]``):
    the same hypotheses, with the saliency and the sampling of all boxes in one kernel call
    (``hypothetic_gaze_batch``, the GIL released once) instead of two calls and a numpy pass
    per box. With :data:`FUSED` False it makes the box-by-box calls (the reference)."""
    if not FUSED:
        return [compute_hypothesis(frame, d, l, k, s) for d, s in zip(dets, seeds)]
    out: list[Hypothesis | None] = [None] * len(dets)
    crops = [crop_box(frame.shape, d) for d in dets]
    todo = [i for i, c in enumerate(crops) if c is not None]
    if not todo:
        return out
    k = int(k)
    valid = [c for c in crops if c is not None]  # the crops of ``todo``, in its order
    pts, drawn = hypothetic_gaze_batch(frame, valid, int(l), k, [int(seeds[i]) for i in todo])
    shift = np.empty((len(todo), 1, 2))
    centres = []
    for j, i in enumerate(todo):
        x0, y0, x1, y1 = crops[i]  # type: ignore[misc]
        if not drawn[j]:
            # Flat patch: every pixel equally likely (as compute_hypothesis does).
            rng = np.random.default_rng(seeds[i])
            pts[j] = np.stack([rng.uniform(0, x1 - x0, k), rng.uniform(0, y1 - y0, k)], axis=1)
        cx, cy = dets[i].center
        centres.append((cx, cy))
        shift[j, 0, 0] = x0 - cx
        shift[j, 0, 1] = y0 - cy
    # The same element-wise operations as compute_hypothesis, on all boxes at once.
    offsets = pts + shift
    radial = np.hypot(offsets[..., 0], offsets[..., 1])
    for j, i in enumerate(todo):
        det = dets[i]
        out[i] = Hypothesis(
            box=(det.x0, det.y0, det.x1, det.y1),
            center=centres[j],
            offsets=offsets[j],
            radial=radial[j],
            diagonal=max(math.hypot(det.width, det.height), 1e-9),
        )
    return out


def _box_close(a: tuple[float, float, float, float], det: Detection, tol: float) -> bool:
    return (
        abs(a[0] - det.x0) <= tol
        and abs(a[1] - det.y0) <= tol
        and abs(a[2] - det.x1) <= tol
        and abs(a[3] - det.y1) <= tol
    )


class HypothesisCache:
    """Per-track hypotheses, recomputed only when the track's box changes.

    ``saliency_calls`` counts saliency computations (tests and benchmarks read it). Several
    classifiers may share one cache (e.g. EMD, KL and Bhattacharyya in the evaluation) as long
    as they use the same ``l``, ``k`` and ``seed``.
    """

    def __init__(self, l: int, k: int, seed: int = 0, box_tolerance: float = 0.5) -> None:
        if l < 1 or k < 1:
            raise ValueError(f"l and k must be ≥ 1, got l={l}, k={k}")
        self.l = int(l)
        self.k = int(k)
        self.seed = int(seed)
        self.box_tolerance = float(box_tolerance)
        self.saliency_calls = 0
        self._entries: dict[int, Hypothesis | None] = {}
        self._boxes: dict[int, tuple[float, float, float, float]] = {}
        self._recomputes: dict[int, int] = {}
        self._warned: set[int] = set()
        self._stale: set[int] = set()
        self.version = 0  # bumped whenever any entry changes (lets callers cache stacked arrays)
        # A worker thread may fill the cache (Pipeline.track) while the gaze thread reads it.
        self._lock = threading.RLock()

    def get(self, track_id: int, det: Detection, frame: np.ndarray | None) -> Hypothesis | None:
        """The hypothesis of ``track_id`` for box ``det`` (see :meth:`_get`); thread-safe."""
        with self._lock:
            return self._get(track_id, det, frame)

    def get_many(self, track_ids: Sequence[int], dets: Sequence[Detection],
                 frame: np.ndarray | None) -> list[Hypothesis | None]:
        """:meth:`get` of every ``(track_ids[i], dets[i])``, with the boxes that need a new
        hypothesis computed in one batch (:func:`compute_hypotheses`). Same results, counters
        and warnings as calling :meth:`get` in order; thread-safe."""
        with self._lock:
            if frame is None or len(set(track_ids)) != len(track_ids):
                return [self._get(t, d, frame) for t, d in zip(track_ids, dets)]
            out: list[Hypothesis | None] = []
            todo: list[int] = []
            for j, (tid, det) in enumerate(zip(track_ids, dets)):
                box = self._boxes.get(tid)
                if box is not None and _box_close(box, det, self.box_tolerance) and tid not in self._stale:
                    out.append(self._entries[tid])
                else:
                    out.append(None)
                    todo.append(j)
            if not todo:
                return out
            seeds = []
            for j in todo:
                tid = track_ids[j]
                self._stale.discard(tid)
                n = self._recomputes.get(tid, 0)
                self._recomputes[tid] = n + 1
                seeds.append(self._seed(tid, n))
            self.saliency_calls += len(todo)
            hyps = compute_hypotheses(frame, [dets[j] for j in todo], self.l, self.k, seeds)
            for j, hyp in zip(todo, hyps):
                tid, det = track_ids[j], dets[j]
                if hyp is None:
                    self._warn(tid, f"box ({det.x0:.1f},{det.y0:.1f},{det.x1:.1f},{det.y1:.1f}) is empty "
                               f"or outside the {frame.shape[1]}x{frame.shape[0]} frame; distance inf")
                self._entries[tid] = hyp
                self._boxes[tid] = (det.x0, det.y0, det.x1, det.y1)
                self.version += 1
                out[j] = hyp
            return out

    def _seed(self, track_id: int, n: int) -> int:
        """A distinct, reproducible stream per (seed, track, recomputation): the first word of
        ``numpy.random.SeedSequence([seed, track_id & 0xFFFFFFFF, n])``, from the kernel
        ``seed_sequence_state`` (the same words, without numpy's per-call object) unless
        :data:`FUSED` is False."""
        entropy = [self.seed, track_id & 0xFFFFFFFF, n]
        if FUSED and self.seed >= 0:
            try:
                return int(seed_sequence_state(entropy)[0])
            except OverflowError:  # a seed of 2**128 or more: numpy takes any size
                pass
        return int(np.random.SeedSequence(entropy).generate_state(1)[0])

    def _get(self, track_id: int, det: Detection, frame: np.ndarray | None) -> Hypothesis | None:
        """The hypothesis of ``track_id`` for box ``det``.

        Recomputed when the box moved by more than ``box_tolerance`` and a frame is given. With
        ``frame=None`` (the caller says the image did not change) a moved box keeps its cached
        points, re-centred on the new box, until the next frame arrives.
        """
        box = self._boxes.get(track_id)
        if box is not None and _box_close(box, det, self.box_tolerance):
            if track_id not in self._stale or frame is None:
                return self._entries[track_id]
        if frame is None:
            old = self._entries.get(track_id)
            if old is None:
                if track_id not in self._entries:
                    self._warn(track_id, "no frame has been given yet for this object; distance inf")
                return None
            hyp: Hypothesis | None = Hypothesis(
                box=(det.x0, det.y0, det.x1, det.y1),
                center=det.center,
                offsets=old.offsets,
                radial=old.radial,
                diagonal=max(math.hypot(det.width, det.height), 1e-9),
            )
            self._stale.add(track_id)  # recompute from the next frame
        else:
            self._stale.discard(track_id)
            n = self._recomputes.get(track_id, 0)
            self._recomputes[track_id] = n + 1
            seed = self._seed(track_id, n)
            self.saliency_calls += 1
            hyp = compute_hypothesis(frame, det, self.l, self.k, seed)
            if hyp is None:
                self._warn(track_id, f"box ({det.x0:.1f},{det.y0:.1f},{det.x1:.1f},{det.y1:.1f}) is empty "
                           f"or outside the {frame.shape[1]}x{frame.shape[0]} frame; distance inf")
        self._entries[track_id] = hyp
        self._boxes[track_id] = (det.x0, det.y0, det.x1, det.y1)
        self.version += 1
        return hyp

    def _warn(self, track_id: int, msg: str) -> None:
        if track_id not in self._warned:
            self._warned.add(track_id)
            log.warning("track %d: %s", track_id, msg)

    def prune(self, keep: set[int]) -> None:
        """Forget tracks not in ``keep`` (tracks that ended)."""
        with self._lock:
            self._prune(keep)

    def _prune(self, keep: set[int]) -> None:
        for tid in [t for t in self._entries if t not in keep]:
            self._entries.pop(tid, None)
            self._boxes.pop(tid, None)
            self._recomputes.pop(tid, None)
            self._warned.discard(tid)
            self._stale.discard(tid)
            self.version += 1

