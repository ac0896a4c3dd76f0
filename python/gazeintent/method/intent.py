"""GazeEMD: which object is the person looking at? (Shi et al., RO-MAN 2020, Section III.)

Per call of :meth:`GazeEMD.update`:

1. new gaze samples slide into the window of the last ``k`` usable samples
   (:class:`~gazeintent.method.window.GazeWindow`: NaN, low-confidence, blink and out-of-order samples
   are dropped and counted);
2. each tracked object's hypothetic gaze (VSF saliency of its patch → k points from the ``l``
   most salient pixels) comes from :class:`~gazeintent.method.hypothesis.HypothesisCache`, recomputed
   only when its box changed;
3. the two point sets are compared per object:

   * ``signature="radial"`` (the paper): distances to the box centre → histograms on shared bin
     edges (origin 0, width ``bin_width``, as many bins as the farthest point needs — far gaze is
     never clipped) → signatures (bin centre, count) → EMD normalised by the total flow
     (Rubner); or KL divergence / Bhattacharyya distance between the two histograms over the
     shared bins (these saturate once the histograms stop overlapping, as the paper shows);
   * ``signature="2d"``: positions relative to the box centre binned into square cells of
     ``bin_width`` → signatures → EMD with Euclidean ground distance (KL / Bhattacharyya over the
     union of cells);

4. 1-nearest-neighbour with null rejection: the closest object wins unless its distance exceeds
   ``threshold`` (then the person looks at nothing).

With ``normalize=True`` (default) all distances are divided by the object's box diagonal before
binning, so ``bin_width`` and ``threshold`` are fractions of the object's size and one threshold
fits big and small boxes alike (measured in docs/evaluation.md); with ``normalize=False`` they
are pixels, as in the paper.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from gazeintent._core import RadialEmd, bhattacharyya, emd, emd_1d_batch, kl_divergence, signature
from gazeintent.method import hypothesis
from gazeintent.method.hypothesis import Hypothesis, HypothesisCache, validate_frame
from gazeintent.method.types import Decision, Detection, EyeEvent, Frame, GazeSample
from gazeintent.method.window import GazeWindow

__all__ = ["GazeEMD", "GazeEMDConfig", "DEFAULTS", "MEASURE_DEFAULTS"]

Measure = Literal["emd", "kl", "bhattacharyya"]
SignatureKind = Literal["radial", "2d"]

# (bin width, threshold) per (measure, signature), each chosen on the simulator's TUNING seeds
# (`gazeintent eval --tune`: 2 tuning participants × 4 objects, base seed 101; tables in
# docs/evaluation.md) at l = 2000, k = 40 for the radial signatures and l = 8000, k = 40 for 2-D.
# Units: bin width in box diagonals; EMD thresholds in box diagonals, KL in nats,
# Bhattacharyya (Hellinger, as cv2.compareHist) in [0, 1].
MEASURE_DEFAULTS: dict[tuple[str, str], tuple[float, float]] = {
    ("emd", "radial"): (0.05, 0.245),
    ("kl", "radial"): (0.1, 3.85),
    ("bhattacharyya", "radial"): (0.1, 0.829),
    ("emd", "2d"): (0.1, 0.459),
}


@dataclass(frozen=True, slots=True)
class GazeEMDConfig:
    """Every parameter of :class:`GazeEMD`, with the tuned defaults of its measure.

    Build it with :meth:`for_measure` so that the bin width and the threshold are the ones tuned
    for that measure and signature (a KL classifier with EMD's threshold never selects anything).
    See :class:`GazeEMD` for what each field means.
    """

    l: int = 2000
    k: int = 40
    bin_width: float = 0.05
    threshold: float = 0.245
    measure: Measure = "emd"
    signature: SignatureKind = "radial"
    min_confidence: float = 0.6
    seed: int = 0
    normalize: bool = True
    box_tolerance: float = 0.5

    def __post_init__(self) -> None:
        _check_kind(self.measure, self.signature)
        if not (self.bin_width > 0 and math.isfinite(self.bin_width)):
            raise ValueError(f"bin_width must be a positive number, got {self.bin_width!r}")
        if math.isnan(self.threshold):
            raise ValueError("threshold must not be NaN")
        # numpy scalars and ints in, plain Python numbers out (the fields are read per sample)
        for name, kind in (("l", int), ("k", int), ("bin_width", float), ("threshold", float), ("normalize", bool)):
            object.__setattr__(self, name, kind(getattr(self, name)))

    @classmethod
    def for_measure(cls, measure: Measure = "emd", signature: SignatureKind = "radial", **overrides: Any) -> GazeEMDConfig:
        """The tuned configuration of ``measure`` × ``signature``, with ``overrides`` applied
        (None values are ignored). Raises ValueError for a combination that was never tuned,
        unless both ``bin_width`` and ``threshold`` are given."""
        _check_kind(measure, signature)
        given = {k: v for k, v in overrides.items() if v is not None}
        unknown = set(given) - set(cls.__dataclass_fields__)
        if unknown:
            raise TypeError(f"unknown GazeEMDConfig fields: {sorted(unknown)}")
        tuned = MEASURE_DEFAULTS.get((measure, signature))
        if tuned is None and not {"bin_width", "threshold"} <= set(given):
            raise ValueError(f"no tuned defaults for measure={measure!r}, signature={signature!r}: "
                             "give bin_width and threshold")
        if given.get("normalize") is False and not {"bin_width", "threshold"} <= set(given):
            raise ValueError("normalize=False measures distances in pixels: give bin_width and threshold "
                             "(the tuned ones are in box diagonals)")
        base: dict[str, Any] = {"measure": measure, "signature": signature}
        if tuned is not None:
            base["bin_width"], base["threshold"] = tuned
        if signature == "2d":
            base["l"] = 8000
        return cls(**{**base, **given})


def _check_kind(measure: str, signature: str) -> None:
    if measure not in ("emd", "kl", "bhattacharyya"):
        raise ValueError(f"measure must be 'emd', 'kl' or 'bhattacharyya', got {measure!r}")
    if signature not in ("radial", "2d"):
        raise ValueError(f"signature must be 'radial' or '2d', got {signature!r}")


def _argmin(values: list[float]) -> int:
    """numpy's argmin of a non-empty list of floats without an array: the first smallest value,
    or the first NaN if there is one (no distance is -inf, so a NaN shows in the sum)."""
    if math.isnan(sum(values)):
        return next(i for i, v in enumerate(values) if math.isnan(v))
    return values.index(min(values))


# The paper's EMD with radial signatures: the defaults of GazeEMD().
DEFAULTS = GazeEMDConfig()


class GazeEMD:
    """The saliency + EMD gaze-intention classifier with 1-NN and null rejection.

    Parameters
    ----------
    l, k:
        number of most salient pixels kept, and number of hypothetic gaze points drawn from them
        (k is also the gaze window length, in samples).
    bin_width:
        histogram bin width (box diagonals if ``normalize`` else pixels).
    threshold:
        null-rejection threshold on the distance (same unit as the measure: EMD in box
        diagonals/pixels; KL in nats; Bhattacharyya in [0, 1]).
    measure:
        ``"emd"`` (the paper's method), ``"kl"`` or ``"bhattacharyya"`` (its comparisons).
    signature:
        ``"radial"`` (paper) or ``"2d"`` (positions relative to the box centre).
    min_confidence:
        gaze samples below it are not used.
    seed:
        seeds the hypothetic-gaze sampling (reproducible per track and recomputation).
    normalize:
        divide distances by the box diagonal (see module docstring).
    box_tolerance:
        a box that moved by at most this many pixels on every edge keeps its cached saliency.
    cache:
        share a :class:`HypothesisCache` between classifiers (must match l, k, seed).
    config:
        a whole :class:`GazeEMDConfig` instead of the keywords above.

    Parameters left out (None) take the values tuned for ``measure`` and ``signature``
    (:data:`MEASURE_DEFAULTS`): ``GazeEMD(measure="kl")`` uses KL's own bin width and threshold.
    """

    def __init__(
        self,
        l: int | None = None,
        k: int | None = None,
        bin_width: float | None = None,
        threshold: float | None = None,
        measure: Measure = "emd",
        signature: SignatureKind = "radial",
        min_confidence: float | None = None,
        seed: int | None = None,
        normalize: bool | None = None,
        box_tolerance: float | None = None,
        cache: HypothesisCache | None = None,
        *,
        config: GazeEMDConfig | None = None,
    ) -> None:
        if config is None:
            config = GazeEMDConfig.for_measure(
                measure, signature, l=l, k=k, bin_width=bin_width, threshold=threshold,
                min_confidence=min_confidence, seed=seed, normalize=normalize, box_tolerance=box_tolerance)
        self.config = config
        if cache is None:
            cache = HypothesisCache(config.l, config.k, seed=config.seed, box_tolerance=config.box_tolerance)
        elif (cache.l, cache.k) != (config.l, config.k):
            raise ValueError(f"shared cache has l={cache.l}, k={cache.k}; classifier wants l={config.l}, k={config.k}")
        self.cache = cache
        self.window = GazeWindow(config.k, config.min_confidence)
        self._detections: list[Detection] = []
        self._ids: list[int] = []
        self._stack_key: tuple[int, tuple[int, ...]] | None = None
        self._stack: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._timestamp = 0.0
        self._hyps: list[Hypothesis | None] | None = None
        self._id_set: set[int] = set()
        self._w_g: dict[tuple[int, int], np.ndarray] = {}
        # The fused per-sample kernel of the paper's radial EMD (None: another measure or
        # signature, or the reference path, hypothesis.FUSED False), and what it was built from.
        self._fused: Callable[..., Any] | None = None
        if config.measure == "emd" and config.signature == "radial":
            self._fused = RadialEmd if hypothesis.FUSED else None
        self._fused_src: list[Hypothesis | None] | None = None
        self._fused_kernel: tuple[Any, list[int] | None] | None = None

    # The parameters, read from the configuration (one source of truth).
    @property
    def l(self) -> int:  # noqa: E743 - the paper's name
        """Number of most salient pixels kept."""
        return self.config.l

    @property
    def k(self) -> int:
        """Hypothetic gaze points drawn, and the gaze window's length in samples."""
        return self.config.k

    @property
    def bin_width(self) -> float:
        """Histogram bin width (box diagonals if normalised, else pixels)."""
        return self.config.bin_width

    @property
    def threshold(self) -> float:
        """The null-rejection threshold on the distance."""
        return self.config.threshold

    @property
    def measure(self) -> Measure:
        """emd, kl or bhattacharyya."""
        return self.config.measure

    @property
    def signature(self) -> SignatureKind:
        """radial or 2d."""
        return self.config.signature

    @property
    def normalize(self) -> bool:
        """Whether distances are divided by the box diagonal."""
        return self.config.normalize

    @property
    def method(self) -> str:
        """The name in decisions: the measure, with "-2d" for 2-D signatures."""
        return self.config.measure if self.config.signature == "radial" else f"{self.config.measure}-2d"

    # ------------------------------------------------------------------ public API
    def update(
        self,
        frame: np.ndarray | Frame | None,
        detections: Sequence[Detection] | None,
        gaze: Iterable[GazeSample],
        *,
        eye_events: Iterable[EyeEvent] | None = None,
        blinking: bool = False,
        timestamp: float | None = None,
    ) -> Decision:
        """Feed what arrived since the last call; return the current decision.

        ``frame``: the BGR (or grey) uint8 world image the boxes refer to (an array or a
        :class:`~gazeintent.method.types.Frame`), or None when the
        image/boxes did not change (cached hypotheses are reused). ``detections``: the current
        objects; ``None`` keeps the previous call's objects. Each object is identified by its
        ``track_id``, or by its index in the list when ``track_id`` is None. ``gaze``: new
        samples, oldest first. ``eye_events``: blink onsets/offsets (samples inside a blink are
        ignored); ``blinking=True``: all of this call's samples are during a blink.
        ``timestamp`` stamps the decision (default: the newest gaze sample's time).

        Raises ``ValueError`` for a frame of the wrong type, dtype or shape. Empty detections
        give ``Decision(target=None, distances={})``; objects with an empty or out-of-frame box
        get distance ``inf``; an empty window gives all distances ``inf`` and target None.
        """
        if isinstance(frame, Frame):
            frame = frame.image
        if frame is not None:
            validate_frame(frame)
        if eye_events is not None:
            self.window.add_eye_events(eye_events)
        self.window.push(gaze, blinking=blinking)
        if detections is not None:
            self._detections = list(detections)
            self._ids = [d.track_id if d.track_id is not None else i for i, d in enumerate(self._detections)]
            if len(set(self._ids)) != len(self._ids):
                raise ValueError(f"duplicate track ids in detections: {self._ids}")
            if set(self._ids) != self._id_set:
                # Tracks that ended are forgotten, so a long live session does not grow the cache.
                self._id_set = set(self._ids)
                self.cache.prune(self._id_set)
        ts = timestamp if timestamp is not None else (
            self.window.last_timestamp if math.isfinite(self.window.last_timestamp) else self._timestamp
        )
        self._timestamp = ts
        method = self.method
        if not self._detections:
            return Decision(timestamp=ts, target=None, distances={}, method=method)
        if frame is None and detections is None and self._hyps is not None:
            hyps = self._hyps  # nothing changed since the last call: the per-sample hot path
        else:
            hyps = self.cache.get_many(self._ids, self._detections, frame)
            self._hyps = hyps
        dist = self._distance_list(hyps)
        i = _argmin(dist)
        best = dist[i]
        target = self._ids[i] if best <= self.config.threshold else None
        return Decision(
            timestamp=ts,
            target=target,
            distances=dict(zip(self._ids, dist)),
            method=method,
            label=self._detections[i].label if target is not None else None,
        )

    def prepare(self, frame: Frame | np.ndarray, detections: Sequence[Detection]) -> None:
        """Compute (or reuse) the hypothetic gaze of every object on ``frame`` ahead of the next
        :meth:`update`, so that a caller can do the saliency work in another thread than the
        gaze (the pipeline's :meth:`~gazeintent.method.pipeline.Pipeline.track`). The cache is
        thread-safe; objects are named by ``track_id`` (or list index) as in :meth:`update`."""
        image = frame.image if isinstance(frame, Frame) else frame
        validate_frame(image)
        self.cache.get_many([d.track_id if d.track_id is not None else i for i, d in enumerate(detections)],
                            list(detections), image)

    def distances(self, hyps: Sequence[Hypothesis | None]) -> np.ndarray:
        """Distances of the current window to the given hypotheses (inf where None)."""
        return np.asarray(self._distance_list(list(hyps)), dtype=np.float64)

    @property
    def dropped(self) -> dict[str, int]:
        """Gaze samples dropped so far, by reason (nan, low_confidence, blink, out_of_order)."""
        return dict(self.window.dropped)

    # ------------------------------------------------------------------ internals
    def _distance_list(self, hyps: list[Hypothesis | None]) -> list[float]:
        """The distances of :meth:`_distances` as a list, by the fused kernel where it applies
        (the paper's radial EMD: one ``RadialEmd.distances`` call for all objects, bit-for-bit
        the per-object numpy computation of :meth:`_radial`)."""
        if self._fused is None or self.window.count == 0:
            out: list[float] = self._distances(hyps).tolist()
            return out
        if hyps is not self._fused_src:
            self._fused_src = hyps
            self._fused_kernel = self._fused_for(hyps)
        fk = self._fused_kernel
        if fk is None:
            return [math.inf] * len(hyps)
        kern, valid = fk
        vals = kern.distances(self.window.points())
        if valid is None:
            return vals  # type: ignore[no-any-return]
        out = [math.inf] * len(hyps)
        for i, v in zip(valid, vals):
            out[i] = v
        return out

    def _fused_for(self, hyps: list[Hypothesis | None]) -> tuple[Any, list[int] | None] | None:
        """The ``RadialEmd`` of the valid hypotheses among ``hyps`` and their indices (None: all
        valid), or None when none is valid. Built from :meth:`_stacked`'s arrays."""
        valid = [i for i, h in enumerate(hyps) if h is not None]
        if not valid:
            return None
        make = self._fused
        assert make is not None  # only called on the fused path
        centres, scales, _, h_pos = self._stacked([hyps[i] for i in valid])  # type: ignore[misc]
        kern = make(centres, scales, h_pos, self.config.bin_width)
        return kern, (None if len(valid) == len(hyps) else valid)

    def _distances(self, hyps: list[Hypothesis | None]) -> np.ndarray:
        n_obj = len(hyps)
        out = np.full(n_obj, math.inf)
        g = self.window.points()
        valid = [i for i, h in enumerate(hyps) if h is not None]
        if g.shape[0] == 0 or not valid:
            return out
        if self.config.signature == "radial":
            vals = self._radial(g, [hyps[i] for i in valid])  # type: ignore[misc]
        else:
            vals = self._planar(g, [hyps[i] for i in valid])  # type: ignore[misc]
        out[valid] = vals
        return out

    def _stacked(self, hyps: list[Hypothesis]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-object arrays reused while no hypothesis changed: centres (N,2), scales (N,),
        hypothetic bin indices (N,k) and hypothetic signature positions (N,k)."""
        key = (self.cache.version, tuple(id(h) for h in hyps))
        if key != self._stack_key or self._stack is None:
            centres = np.array([h.center for h in hyps], dtype=np.float64)
            scales = np.array([h.diagonal if self.normalize else 1.0 for h in hyps])
            radial = np.stack([h.radial for h in hyps]) / scales[:, None]
            idx = np.floor(radial / self.bin_width)
            self._stack = (centres, scales, idx, (idx + 0.5) * self.bin_width)
            self._w_h = np.full(idx.shape, 1.0 / idx.shape[1])
            self._stack_key = key
        return self._stack

    @staticmethod
    def _emd_rows() -> Callable[..., np.ndarray]:
        return emd_1d_batch

    def _radial(self, g: np.ndarray, hyps: list[Hypothesis]) -> np.ndarray:
        centres, scales, h_idx, h_pos = self._stacked(hyps)
        # Distances of every window point to every centre, in one go: (N, n).
        dx = g[None, :, 0] - centres[:, 0:1]
        dy = g[None, :, 1] - centres[:, 1:2]
        d = np.sqrt(dx * dx + dy * dy) / scales[:, None]
        bw, measure = self.config.bin_width, self.config.measure
        g_idx = np.floor(d / bw)
        if measure == "emd":
            # Samples sharing a bin sit at the same bin centre: the EMD between these weighted
            # points equals the EMD between the merged signatures.
            g_pos = (g_idx + 0.5) * bw
            w_g = self._w_g.get(g_pos.shape)
            if w_g is None:
                w_g = self._w_g[g_pos.shape] = np.full(g_pos.shape, 1.0 / g_pos.shape[1])
            # Both sides have unit mass, so the exact closed form (L1 between the CDFs) is the
            # transportation-simplex optimum; emd_batch is the general fallback.
            return np.asarray(self._emd_rows()(h_pos, self._w_h, g_pos, w_g), dtype=np.float64)
        # KL / Bhattacharyya: dense histograms over the shared bins 0 … max index.
        n_bins = int(max(h_idx.max(), g_idx.max())) + 1
        fn = kl_divergence if measure == "kl" else bhattacharyya
        out = np.empty(len(hyps))
        for i in range(len(hyps)):
            hs = np.bincount(h_idx[i].astype(np.int64), minlength=n_bins).astype(np.float64)
            hg = np.bincount(g_idx[i].astype(np.int64), minlength=n_bins).astype(np.float64)
            out[i] = fn(hg / hg.sum(), hs / hs.sum())
        return out

    def _planar(self, g: np.ndarray, hyps: list[Hypothesis]) -> np.ndarray:
        sig = signature
        bw = self.bin_width
        out = np.empty(len(hyps))
        for i, h in enumerate(hyps):
            s = h.diagonal if self.normalize else 1.0
            rel = (g - np.asarray(h.center)) / s
            pa, wa = sig(np.ascontiguousarray(h.offsets / s), bw)
            pb, wb = sig(np.ascontiguousarray(rel), bw)
            pa, wa, pb, wb = (np.asarray(a, dtype=np.float64) for a in (pa, wa, pb, wb))
            if self.measure == "emd":
                out[i] = float(emd(pa, wa / wa.sum(), pb, wb / wb.sum()))
                continue
            cells = np.concatenate([pa, pb])
            uniq, inv = np.unique(np.floor(cells / bw).astype(np.int64), axis=0, return_inverse=True)
            inv = inv.ravel()
            hs = np.bincount(inv[: len(pa)], weights=wa, minlength=len(uniq))
            hg = np.bincount(inv[len(pa) :], weights=wb, minlength=len(uniq))
            fn = kl_divergence if self.measure == "kl" else bhattacharyya
            out[i] = fn(hg / hg.sum(), hs / hs.sum())
        return out
