"""The decision model: an online Bayesian filter over {nothing, each tracked object}, per gaze sample.

The paper's GazeEMD decides every sample afresh (1-NN with a null-rejection threshold on the
EMD); on real gaze a steady fixation on one spot of an object gives a narrow radial histogram
that the saliency hypothesis, spread over the whole box, does not match within the threshold,
while the in-box rules collapse once a calibration error pushes the gaze out of the box. This
model combines what each cue is good at and integrates it over time:

State
    ``s ∈ {nothing} ∪ {tracked objects in force}``; the posterior ``p(s)`` is carried from
    sample to sample (a hidden Markov model's forward filter).

Transition (sticky)
    between two usable samples ``dt`` seconds apart, the person keeps looking at the same
    thing with probability ``1 − ε`` and otherwise "re-draws" the state uniformly,
    ``ε = 1 − exp(−switch_rate · dt)``. A switch therefore costs probability, and the cost is
    per second, not per sample, so the filter behaves alike at 77 Hz (Pupil Invisible) and
    200 Hz (Neon, the simulator). An object that appears (a new track id) starts with no mass
    and receives its share ``ε / M`` through the transition; the mass of an object that
    disappears goes to *nothing* (what was looked at is no longer there). Before the first
    objects are seen nothing is known, so the first objects start from a uniform posterior.

Evidence (calibrated on labelled data)
    per object ``j`` a log likelihood ratio "looked at ``j``" vs "not looked at ``j``" from its
    cues (:class:`Cues`):

    * ``angle_now`` — the visual angle (degrees) from the current gaze sample to the nearest
      point of the box (0 inside), through the camera's intrinsics (local degrees per pixel at
      the box, from :meth:`~gazeintent.method.camera.CameraIntrinsics.pixel_to_ray`), less
      ``sample_tolerance_deg`` (0 within it), which narrows to 0 as a learnt offset is trusted;
    * ``angle_smooth`` — the same for an exponentially smoothed gaze (time constant
      ``smooth_s``): the dwell of the gaze near the box, robust to single noisy samples;
    * ``angle_excess`` — ``max(angle_smooth − tolerance_deg, 0)``: the part of the distance a
      calibration error of up to ``tolerance_deg`` cannot explain, so the fitted evidence can
      be nearly flat within the tolerance and fall steeply beyond it;
    * ``emd`` — the paper's EMD between the saliency hypothesis and the gaze window (GazeEMD's
      distances, box diagonals, capped at ``emd_cap``): saliency-shaped evidence that does not
      need the gaze to be inside the box.

    The fit bounds every weight at ≤ 0 (a distance is never evidence *for* an object). The
    shipped evidence uses ``angle_now`` (beyond its 3° tolerance, −3.29 per degree) and
    ``angle_smooth`` (−0.46 per degree); ``angle_excess`` and the EMD weigh 0 — the EMD is still
    computed while steps are recorded (for refitting), and skipped otherwise.

    (A cue of the box's angular area was tried — of two boxes containing the gaze the smaller
    is the likelier — and dropped: with one object per scene in most of the data its weight
    only learnt each data set's object size, and it broke the transfer between clips.)

    :class:`Evidence` is a logistic regression of "the label is this object" on these cues
    (scikit-learn, :func:`fit_evidence`), fitted on labelled samples with injected calibration
    offsets (so the learnt tolerance is the calibration error the data show); its log odds minus
    the training base rate's log odds is the log likelihood ratio (Bayes), and *nothing* has
    ratio 1. Consecutive samples are far from independent (the EMD window alone spans 200 ms),
    so the per-sample ratio is tempered: ``log p(s) += evidence_rate · dt · clip(log LR, ±llr_cap)``
    — ``evidence_rate`` (1/s) is how many independent observations one second of gaze is worth.

    A box the detector has stopped seeing (the tracker holds a lost track where it was last
    seen; :attr:`~gazeintent.method.types.Detection.unseen_s`) is evidence only with probability
    ``q = exp(−unseen_s / unseen_fade_s)``: its likelihood ratio becomes ``q · LR + (1 − q)``,
    so of two boxes that both contain the gaze, the one the detector still sees wins the tie.

Implicit recalibration (optional, ``recalibrate_s > 0``)
    while the posterior is confident (≥ ``recal_confidence``) in one object, the offset
    between the smoothed gaze and the nearest point of that object's box shrunk by
    ``recal_margin`` of its size is folded into a slowly varying calibration offset (time
    constant ``recalibrate_s``, magnitude at most ``recal_max_deg``), which is subtracted from
    every later sample. On by default (0.5 s): see docs/evaluation.md, "Decision model", for what
    it measured.

    The offset it has learnt also narrows the tolerance: ``trust`` grows from 0 towards 1 with
    the time the posterior has been confident (time constant ``calibration_trust_s``), and the
    ``angle_excess`` cue uses ``tolerance_deg · (1 − trust) + calibrated_tolerance_deg · trust``,
    the ``angle_now`` cue ``sample_tolerance_deg · (1 − trust)``.
    Before any confident look the filter must allow for an unknown calibration error; once the
    offset is estimated from a few seconds on one object, a gaze just beyond a box edge is
    evidence of looking beside the object (the close look-aways the paper names as its failure
    case), not of calibration error.

The decision is the state of highest posterior, held against a challenger until the challenger
leads by ``hysteresis_nats`` (:class:`DecisionParams`); ``Decision.distances[j] = 1 − p(j)``. The
defaults of :class:`DecisionParams` and :data:`DEFAULT_EVIDENCE` were fitted by
``benches/fit_decision.py`` (what was fitted on which data is stated there and in
docs/evaluation.md).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gazeintent._extras import needs
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.hypothesis import validate_frame
from gazeintent.method.types import (
    Decision,
    Detection,
    EyeEvent,
    EyeEventKind,
    Frame,
    GazeSample,
)

__all__ = [
    "DecisionModel",
    "DecisionParams",
    "Evidence",
    "DEFAULT_EVIDENCE",
    "CUE_NAMES",
    "Geometry",
    "TraceStep",
    "GazeFilter",
    "box_geometry",
    "fit_evidence",
    "replay",
    "nominal_camera",
]

CUE_NAMES: tuple[str, ...] = ("angle_now", "angle_smooth", "angle_excess", "emd")
_EMD = CUE_NAMES.index("emd")


@dataclass(frozen=True, slots=True)
class DecisionParams:
    """Every parameter of the decision model, with its unit and why it has its default.

    switch_rate:
        1/s. Rate at which the person re-draws what they look at (a switch costs probability
        ``1 − exp(−switch_rate·dt)``). Fitted: grid {0.3, 1, 3} maximising the objective of
        ``benches/fit_decision.py`` (kappa on real clips and simulator, flips penalised); 1/s
        (grid {1, 3}; 0.3 was never chosen in earlier fits).
    evidence_rate:
        1/s. Independent observations one second of gaze is worth (tempers the per-sample
        evidence, whose samples are correlated). Fitted with ``switch_rate`` on {20, 40, 80}: 80/s.
    llr_cap:
        nats. Per-sample log likelihood ratios are clipped to ±this, so that no single
        (outlier) sample decides. 8 nats ≈ a 3000:1 ratio: far gaze is strong, not infinite,
        evidence.
    smooth_s:
        s. Time constant of the exponentially smoothed gaze behind ``angle_smooth`` and the
        recalibration: about one fixation's worth of samples (Pupil's minimum fixation is
        80 ms), short enough to follow a saccade to the next object within ~0.2 s.
    tolerance_deg:
        degrees. The calibration error the ``angle_excess`` cue tolerates (head-mounted
        trackers: 1.5–2.5° common in the field, the evaluation injects up to 5°) before any
        confident look; it narrows to ``calibrated_tolerance_deg`` as the recalibration is
        trusted. Fitted on the grid {2, 3, 4}: 2° (4° before the sample angle had its own
        tolerance). The shipped evidence weighs ``angle_excess`` 0, so with it this tolerance
        (and ``calibrated_tolerance_deg``) changes no decision.
    emd_cap:
        box diagonals. GazeEMD distances above it (and inf: empty window) count as this value;
        beyond ~2 diagonals the EMD only says "far", which the angles already say.
    angle_cap:
        degrees. Angles above it count as this value: beyond the largest calibration error
        considered (5°) plus the tolerance's slack, "far" is all the angle can say, and a linear
        fit over a longer range lets the far samples bend the slope near the box.
    min_confidence:
        gaze samples below it are not evidence (Pupil's advice: 0.6); only time passes.
    max_dt:
        s. Longer gaps between usable samples are treated as this long (a tracking loss must
        not let the transition forget everything at once).
    recalibrate_s:
        s. Time constant of the implicit recalibration; 0 = off. Fitted on {0, 0.5, 2}: every
        fit chose 0.5 s (what it changes: docs/evaluation.md, "Decision model").
    recal_confidence:
        posterior probability above which the believed object teaches the offset.
    recal_margin:
        fraction of the box's half-size by which the box is shrunk for the recalibration target
        (the gaze is pulled into the box's inner part, not to its very edge).
    recal_margin_max_deg:
        degrees. Bound on that margin: on a large object (the Neon clip's phone spans 12° × 24°)
        half its half-size is several degrees, and a person looking at its upper part would teach
        an offset pulling every later gaze that far down — onto the phone while they look at the
        trees above it (the live test on the Neon clip). inf: the margin is ``recal_margin`` alone.
        2°: not fitted. Chosen between 1° and 2° (both stop the live test's drift) with the
        previous evidence on the clips in-sample and on the simulator's evaluation seeds, where
        2° scored higher (docs/evaluation.md); the evidence and the other parameters were then
        refitted with it.
    recal_max_deg:
        degrees. Bound on the estimated offset's magnitude (beyond what calibration error does).
    hysteresis_nats:
        nats. The decision moves from the state it names to another only when that state's log
        posterior exceeds the named one's by more than this (or the named object is gone): a
        posterior that hovers between two neighbouring objects — gaze between two people, a
        calibration error that puts it on the border — then does not flip the decision with
        every sample, at the price of a little latency (a few samples: the tempered evidence
        moves the log ratio by up to ``evidence_rate · dt · llr_cap`` per sample). 0 = the
        plain maximum a posteriori state. Fitted on {0, 1} with the temporal parameters: 0 (only
        the fit on the PI clip chose 1, and it cost κ on the Neon clip); since then out of the
        fit's grid, kept for users who prefer fewer flips to latency.
    calibrated_tolerance_deg:
        degrees. The tolerance once the recalibration is trusted (``trust`` = 1; see the module
        docstring): the calibration error left after the offset has been learnt. Fitted on
        {0, 1}: 0 (the box itself, as the corrected gaze should then be on it). Only used when
        ``recalibrate_s > 0``; values above ``tolerance_deg`` count as ``tolerance_deg``.
    calibration_trust_s:
        s. Confident time after which the learnt offset is trusted to 1 − 1/e: a few fixations
        on one object. Fitted on {1, 3}: 1 s.
    sample_tolerance_deg:
        degrees. The calibration error the ``angle_now`` cue tolerates: the sample's angle to
        the box counts only beyond it, narrowing to 0 as the recalibration is trusted (the same
        ``trust`` as the tolerance). 0: the sample's own angle, as fitted before. Without it a
        box is evidence against itself once the gaze is ≈ 1.5° outside it (the evidence shipped
        before, −1.76 per degree against a 2.68 nats offset), whatever ``tolerance_deg``
        says, which is what an uncorrected 5° offset does to the first look at an object.
        Fitted on {0, 1, 2, 3, 4}: 3° (the folds chose 4° and 2°; docs/evaluation.md).
    unseen_fade_s:
        s. How fast the evidence of a box the detector has stopped seeing fades. The tracker
        holds a lost track's box where it was last seen, for up to 2 s
        (:class:`~gazeintent.method.tracking.TrackerConfig`), while the head — and with it the
        scene camera — moves: the longer the detector has missed an object
        (:attr:`~gazeintent.method.types.Detection.unseen_s`), the likelier its held box is
        no longer where the object is. The box's likelihood ratio ``LR`` becomes the mixture
        ``q · LR + (1 − q)`` with ``q = exp(−unseen_s / unseen_fade_s)``: a held box still
        counts, but a box the detector sees wins a tie against it. Without it, a lost track
        nested in a seen one (the hand holding the phone, in the live test on the Neon clip)
        kept the decision while the gaze lay in both boxes. 1 s: the longest miss of an object
        in view measured on the Neon clip (1.03 s) leaves a third of the evidence. Set by that
        reasoning, not fitted: the offline clips hardly hold lost tracks (the detector runs on
        every frame there), and their scores move by ≤ 0.02 between 0.25 s and no fading
        (docs/evaluation.md). inf: no fading.
    """

    switch_rate: float = 1.0
    evidence_rate: float = 80.0
    llr_cap: float = 8.0
    smooth_s: float = 0.08
    tolerance_deg: float = 2.0
    emd_cap: float = 2.0
    angle_cap: float = 8.0
    min_confidence: float = 0.6
    max_dt: float = 0.1
    recalibrate_s: float = 0.5
    recal_confidence: float = 0.95
    recal_margin: float = 0.5
    recal_max_deg: float = 6.0
    recal_margin_max_deg: float = 2.0
    hysteresis_nats: float = 0.0
    calibrated_tolerance_deg: float = 0.0
    calibration_trust_s: float = 1.0
    sample_tolerance_deg: float = 3.0
    unseen_fade_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("switch_rate", "evidence_rate", "llr_cap", "smooth_s", "emd_cap", "angle_cap", "max_dt",
                     "calibration_trust_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        for name in ("tolerance_deg", "recalibrate_s", "recal_max_deg", "hysteresis_nats", "calibrated_tolerance_deg",
                     "sample_tolerance_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be ≥ 0, got {v!r}")
        if not self.unseen_fade_s > 0.0:  # inf allowed: held boxes never fade
            raise ValueError(f"unseen_fade_s must be > 0 (inf: no fading), got {self.unseen_fade_s!r}")
        if not 0.0 < self.recal_confidence <= 1.0:
            raise ValueError(f"recal_confidence must lie in (0, 1], got {self.recal_confidence!r}")
        if not self.recal_margin_max_deg >= 0.0:  # inf allowed: no bound
            raise ValueError(f"recal_margin_max_deg must be ≥ 0 (inf: no bound), got {self.recal_margin_max_deg!r}")
        if not 0.0 <= self.recal_margin < 1.0:
            raise ValueError(f"recal_margin must lie in [0, 1), got {self.recal_margin!r}")


@dataclass(frozen=True, slots=True)
class Evidence:
    """Calibrated per-object evidence: a logistic regression of "looked at this object" on the
    cues (:data:`CUE_NAMES`, in that order). ``weights`` are per cue unit (1/degree for the
    angles, 1/box diagonal for the EMD), ``bias`` in nats, ``base_rate`` the fraction of positive
    (object, sample) pairs in the data it was fitted on — its log odds are subtracted so that
    the result is a likelihood ratio, not a posterior. ``source`` says what it was fitted on."""

    weights: tuple[float, ...]
    bias: float
    base_rate: float
    source: str = ""

    def __post_init__(self) -> None:
        if len(self.weights) != len(CUE_NAMES):
            raise ValueError(f"need {len(CUE_NAMES)} weights ({', '.join(CUE_NAMES)}), got {len(self.weights)}")
        if not 0.0 < self.base_rate < 1.0:
            raise ValueError(f"base_rate must lie in (0, 1), got {self.base_rate!r}")

    @property
    def offset(self) -> float:
        """Bias minus the base rate's log odds (nats): the log LR of all-zero cues."""
        return self.bias - math.log(self.base_rate / (1.0 - self.base_rate))

    def log_lr(self, cues: np.ndarray) -> np.ndarray:
        """Log likelihood ratios (nats) of cue rows (N, len(CUE_NAMES))."""
        llr: np.ndarray = np.asarray(cues, dtype=np.float64) @ np.asarray(self.weights) + self.offset
        return llr

    def probability(self, cues: np.ndarray) -> np.ndarray:
        """The regression's own P(looked at | cues) at its training base rate (for checking the
        calibration on held-out data)."""
        z = np.asarray(cues, dtype=np.float64) @ np.asarray(self.weights) + self.bias
        prob: np.ndarray = 1.0 / (1.0 + np.exp(-z))
        return prob


# Fitted by benches/fit_decision.py on both real clips (hand and detector boxes of the Neon clip,
# hand boxes of the PI clip — its detector boxes hold the labelled people too rarely to teach
# anything; each under 17 calibration conditions: none, 2.5° and 5° in 8 directions; tracks named
# by evaluation_real.name_box) + the simulator's tuning participants (base seed 101). Held-out
# figures (fit on one clip, scored on the other and on the evaluation seeds) are in
# docs/evaluation.md. Units: weights per degree (angle cues) and per box diagonal (EMD); bias in nats.
# The fit bounds every weight at ≤ 0 (fit_evidence). Refitted 2026-12-22 with the sample angle's
# own tolerance (sample_tolerance_deg), the bounded recalibration margin (recal_margin_max_deg)
# and held boxes fading: the EMD and the smoothed angle's excess weigh 0, so the model skips
# GazeEMD's saliency and EMD (docs/evaluation.md, "The sample angle's tolerance").
DEFAULT_EVIDENCE = Evidence(
    weights=(-3.2863684094194303, -0.46170265713111014, 0.0, 0.0),
    bias=3.0349516230673297,
    base_rate=0.599566937443475,
    source="benches/fit_decision.py: Neon clip (hand + detector boxes) + PI clip (hand boxes), 17 offset "
           "conditions each, + simulator tuning seeds 101 (tracks named by evaluation_real.name_box); "
           "monotone (weights <= 0), two-pass cues with the narrowing tolerance",
)
DEFAULT_PARAMS = DecisionParams()


def nominal_camera(width: int, height: int) -> CameraIntrinsics:
    """A pinhole stand-in when no intrinsics are known: focal length 0.6 × the image width
    (Neon 0.56, Pupil Core 0.65, Pupil Invisible 0.70 of theirs), centred, no distortion."""
    f = 0.6 * float(width)
    return CameraIntrinsics(fx=f, fy=f, cx=width / 2.0, cy=height / 2.0, width=int(width), height=int(height),
                            name=f"nominal pinhole {width}x{height} (focal 0.6 x width)")


@dataclass(frozen=True, slots=True)
class Geometry:
    """The objects in force for the filter: ids, labels, boxes (x0, y0, x1, y1) in pixels, the
    local scale (degrees per pixel, x and y) at each box's centre and each box's
    :attr:`~gazeintent.method.types.Detection.unseen_s` (empty: all 0)."""

    ids: tuple[int, ...]
    labels: tuple[str, ...]
    boxes: tuple[tuple[float, float, float, float], ...]
    scale: tuple[tuple[float, float], ...]
    unseen: tuple[float, ...] = ()


@functools.lru_cache(maxsize=16)
def _scale_grid(camera: CameraIntrinsics) -> tuple[float, float, int, int, np.ndarray, np.ndarray]:
    """Degrees per pixel (x and y) on a grid of 65 × 49 points over the image, from the rays
    through each point and points 4 px right and below it (one vectorised undistortion per
    camera, cached): the local scale varies smoothly with the lens distortion, so bilinear
    interpolation between grid points is within a fraction of a percent of the direct rays."""
    nx, ny, h = 65, 49, 4.0
    xs = np.linspace(0.0, float(camera.width), nx)
    ys = np.linspace(0.0, float(camera.height), ny)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    r0 = camera.pixel_to_ray(gx, gy)
    rx = camera.pixel_to_ray(gx + h, gy)
    ry = camera.pixel_to_ray(gx, gy + h)
    kx = np.degrees(np.arccos(np.clip(np.sum(r0 * rx, axis=1), -1.0, 1.0))) / h
    ky = np.degrees(np.arccos(np.clip(np.sum(r0 * ry, axis=1), -1.0, 1.0))) / h
    return (float(xs[1] - xs[0]), float(ys[1] - ys[0]), nx, ny, kx.reshape(ny, nx), ky.reshape(ny, nx))


def _interp(grid: np.ndarray, fx: float, fy: float) -> float:
    nx, ny = grid.shape[1], grid.shape[0]
    fx = min(max(fx, 0.0), nx - 1.0)
    fy = min(max(fy, 0.0), ny - 1.0)
    i, j = min(int(fx), nx - 2), min(int(fy), ny - 2)
    ax, ay = fx - i, fy - j
    top = grid[j, i] * (1 - ax) + grid[j, i + 1] * ax
    bot = grid[j + 1, i] * (1 - ax) + grid[j + 1, i + 1] * ax
    return float(top * (1 - ay) + bot * ay)


def box_geometry(detections: Sequence[Detection], ids: Sequence[int], camera: CameraIntrinsics) -> Geometry:
    """The :class:`Geometry` of ``detections`` (named by ``ids``) through ``camera``: the local
    degrees per pixel at each box centre (interpolated on the camera's cached grid,
    :func:`_scale_grid`), so that pixel offsets from the box convert to visual angle by one
    multiplication per axis on the per-sample path."""
    if not detections:
        return Geometry((), (), (), ())
    dx, dy, _, _, kx, ky = _scale_grid(camera)
    scale = []
    for d in detections:
        cx, cy = d.center
        scale.append((_interp(kx, cx / dx, cy / dy), _interp(ky, cx / dx, cy / dy)))
    unseen = tuple(d.unseen_s for d in detections)
    return Geometry(tuple(int(i) for i in ids), tuple(d.label for d in detections),
                    tuple((d.x0, d.y0, d.x1, d.y1) for d in detections), tuple(scale),
                    unseen if any(unseen) else ())


@dataclass(frozen=True, slots=True)
class TraceStep:
    """What the filter saw at one gaze sample (recorded for fitting and replay): time, gaze
    pixels (None when the sample was not usable), the geometry in force and the EMD distance
    per object (same order as ``geometry.ids``)."""

    t: float
    gaze: tuple[float, float] | None
    geometry: Geometry
    emd: tuple[float, ...]


class GazeFilter:
    """The filter itself, free of images and detectors: cues → evidence → sticky forward step.

    :meth:`step` takes one :class:`TraceStep`; :class:`DecisionModel` feeds it live and
    :func:`replay` feeds it recorded traces (so temporal parameters can be fitted without
    recomputing saliency). ``posterior`` maps state → probability, state 0 = nothing is *not*
    used as a key: nothing is :data:`None`.
    """

    def __init__(self, params: DecisionParams = DEFAULT_PARAMS, evidence: Evidence = DEFAULT_EVIDENCE) -> None:
        self.params = params
        self.evidence = evidence
        self._w = tuple(float(w) for w in evidence.weights)
        self._off = evidence.offset
        self.reset()

    def reset(self) -> None:
        """Back to "looking at nothing", no offset, no smoothed gaze."""
        self.posterior: dict[int | None, float] = {None: 1.0}
        self.offset_px = (0.0, 0.0)  # current recalibration offset (pixels, subtracted from gaze)
        self.offset_deg = (0.0, 0.0)
        self.trust = 0.0  # how far the learnt offset is trusted (0..1): narrows the tolerance
        self._t: float | None = None
        self._smooth: tuple[float, float] | None = None
        self._geom: Geometry | None = None
        self._started = False
        self.last_cues: dict[int, tuple[float, ...]] = {}
        self.output: int | None = None  # the state the decision names (hysteresis_nats)

    # ---------------------------------------------------------------------- per sample
    def _adopt(self, geom: Geometry) -> None:
        if geom is self._geom:
            return
        self._geom = geom
        if not self._started:
            if geom.ids:
                self._started = True
                u = 1.0 / (len(geom.ids) + 1)
                self.posterior = {None: u, **{k: u for k in geom.ids}}
            return
        post = self.posterior
        if set(geom.ids) != {k for k in post if k is not None}:
            keep: dict[int | None, float] = {None: post.get(None, 0.0)}
            gone = 0.0
            for k, v in post.items():
                if k is None:
                    continue
                if k in geom.ids:
                    keep[k] = v
                else:
                    gone += v
            keep[None] += gone  # what was looked at is gone: "nothing"
            for k in geom.ids:
                keep.setdefault(k, 0.0)
            self.posterior = keep

    @property
    def tolerance(self) -> float:
        """Degrees: the calibration tolerance in force, ``tolerance_deg`` narrowed towards
        ``calibrated_tolerance_deg`` as the learnt offset is trusted."""
        p = self.params
        lo = p.calibrated_tolerance_deg if p.calibrated_tolerance_deg < p.tolerance_deg else p.tolerance_deg
        return p.tolerance_deg + (lo - p.tolerance_deg) * self.trust

    def cues(self, gx: float, gy: float, sx: float, sy: float, geom: Geometry, emd: Sequence[float]) -> list[tuple[float, ...]]:
        """The cue rows (:data:`CUE_NAMES`) of every object for the gaze (gx, gy) and the
        smoothed gaze (sx, sy), both in pixels with the recalibration already applied."""
        p = self.params
        cap, ecap, tol = p.angle_cap, p.emd_cap, self.tolerance
        dead = p.sample_tolerance_deg * (1.0 - self.trust)
        hypot = math.hypot
        rows: list[tuple[float, ...]] = []
        # ``cap if cap < a else a`` is min(a, cap) exactly (NaN included), without the call.
        for (x0, y0, x1, y1), (kx, ky), e in zip(geom.boxes, geom.scale, emd):
            dx = x0 - gx if gx < x0 else (gx - x1 if gx > x1 else 0.0)
            dy = y0 - gy if gy < y0 else (gy - y1 if gy > y1 else 0.0)
            a_now = hypot(dx * kx, dy * ky)
            a_now = cap if cap < a_now else a_now
            if dead > 0.0:
                a_now = a_now - dead if a_now > dead else 0.0
            dx = x0 - sx if sx < x0 else (sx - x1 if sx > x1 else 0.0)
            dy = y0 - sy if sy < y0 else (sy - y1 if sy > y1 else 0.0)
            a_s = hypot(dx * kx, dy * ky)
            a_s = cap if cap < a_s else a_s
            ee = e if e < ecap else ecap  # inf and NaN-free: inf < cap is False
            rows.append((a_now, a_s, a_s - tol if a_s > tol else 0.0, ee))
        return rows

    def step(self, s: TraceStep) -> int | None:
        """One gaze sample: transition over the time since the previous one, then (for a usable
        sample) the evidence of every object. Returns the state the decision names: the state of
        highest posterior, held against a challenger until it leads by ``hysteresis_nats``."""
        p = self.params
        if s.geometry is not self._geom:
            self._adopt(s.geometry)
        post = self.posterior
        # min/max of two floats spelt as the comparisons they make (the same values, no calls).
        if self._t is None:
            dt = 0.0
            self._t = s.t
        else:
            dt = s.t - self._t
            dt = 0.0 if 0.0 > dt else dt
            dt = p.max_dt if p.max_dt < dt else dt
            self._t = s.t if s.t > self._t else self._t
        m = len(post)
        if dt > 0.0:
            eps = -math.expm1(-p.switch_rate * dt)
            share = eps / m
            keep = 1.0 - eps
            for k in post:
                post[k] = keep * post[k] + share
        if s.gaze is not None and s.geometry.ids:
            gx = s.gaze[0] - self.offset_px[0]
            gy = s.gaze[1] - self.offset_px[1]
            if self._smooth is None:
                sx, sy = gx, gy
            else:
                a = -math.expm1(-dt / p.smooth_s) if dt > 0 else 0.0
                sx = self._smooth[0] + a * (gx - self._smooth[0])
                sy = self._smooth[1] + a * (gy - self._smooth[1])
            self._smooth = (sx, sy)
            rows = self.cues(gx, gy, sx, sy, s.geometry, s.emd)
            w0, w1, w2, w3 = self._w
            off = self._off
            weight = p.evidence_rate * (dt if dt > 0 else p.max_dt * 0.05)
            cap = p.llr_cap
            logs: dict[int | None, float] = {None: 0.0}
            for k, r in zip(s.geometry.ids, rows):
                llr = w0 * r[0] + w1 * r[1] + w2 * r[2] + w3 * r[3] + off
                llr = cap if llr > cap else (-cap if llr < -cap else llr)
                logs[k] = llr
            fade = p.unseen_fade_s
            if s.geometry.unseen and fade < math.inf:
                for k, u in zip(s.geometry.ids, s.geometry.unseen):
                    if u > 0.0:
                        q = math.exp(-u / fade)
                        logs[k] = math.log(q * math.exp(logs[k]) + (1.0 - q))
            for k in logs:
                logs[k] *= weight
            self.last_cues = dict(zip(s.geometry.ids, rows))
            top = max(logs.values())
            total = 0.0
            exp = math.exp
            for k in post:
                v = post[k] * exp(logs[k] - top)
                post[k] = v
                total += v
            if total > 0.0:
                for k in post:
                    post[k] /= total
            else:  # pragma: no cover - exp underflow on every state
                for k in post:
                    post[k] = 1.0 / m
            best = max(post, key=post.__getitem__)
            if p.recalibrate_s > 0.0 and dt > 0.0:
                self._recalibrate(sx, sy, dt, best)
            return self._choose(best)
        self.last_cues = {}
        return self._choose(max(post, key=post.__getitem__))

    def _choose(self, best: int | None) -> int | None:
        """The output: ``best`` (the state of highest posterior), unless the current output still
        holds against it, that is unless ``best`` leads it by less than ``hysteresis_nats``."""
        post = self.posterior
        cur = self.output
        h = self.params.hysteresis_nats
        if best != cur and (h <= 0.0 or cur not in post or post[cur] <= 0.0
                            or post[best] > post[cur] * math.exp(h)):
            self.output = best
        return self.output

    def _recalibrate(self, sx: float, sy: float, dt: float, best: int | None) -> None:
        """Fold the offset between the smoothed gaze and ``best`` (the state of highest
        posterior) into the calibration offset, if the posterior is confident in it."""
        p = self.params
        geom = self._geom
        assert geom is not None
        if best is None or self.posterior[best] < p.recal_confidence:
            return
        self.trust += (1.0 - self.trust) * -math.expm1(-dt / p.calibration_trust_s)
        j = geom.ids.index(best)
        x0, y0, x1, y1 = geom.boxes[j]
        kx, ky = geom.scale[j]
        mx, my = p.recal_margin * (x1 - x0) / 2.0, p.recal_margin * (y1 - y0) / 2.0
        mx, my = min(mx, p.recal_margin_max_deg / kx), min(my, p.recal_margin_max_deg / ky)
        tx = min(max(sx, x0 + mx), x1 - mx)
        ty = min(max(sy, y0 + my), y1 - my)
        # The residual is measured on the corrected gaze: add it to the offset, low-passed.
        a = -math.expm1(-dt / p.recalibrate_s)
        ox = self.offset_deg[0] + a * (sx - tx) * kx
        oy = self.offset_deg[1] + a * (sy - ty) * ky
        mag = math.hypot(ox, oy)
        if mag > p.recal_max_deg:
            ox, oy = ox * p.recal_max_deg / mag, oy * p.recal_max_deg / mag
        self.offset_deg = (ox, oy)
        self.offset_px = (ox / kx, oy / ky)


def replay(trace: Iterable[TraceStep], params: DecisionParams = DEFAULT_PARAMS,
           evidence: Evidence = DEFAULT_EVIDENCE) -> list[int | None]:
    """The decisions a fresh filter with ``params`` and ``evidence`` takes on a recorded trace."""
    f = GazeFilter(params, evidence)
    return [f.step(s) for s in trace]


def fit_evidence(cues: np.ndarray, positive: np.ndarray, source: str = "", C: float = 1.0,
                 sample_weight: np.ndarray | None = None, use: Sequence[str] | None = None) -> Evidence:
    """Fit :class:`Evidence` to cue rows (N, len(CUE_NAMES)) and whether each (object, sample)
    pair was the labelled target: a logistic regression, L2 with strength ``1/C`` on
    standardised cues (scikit-learn's ``LogisticRegression`` objective), every cue weight
    constrained to ≤ 0 (scipy's L-BFGS-B with bounds); the weights are mapped back to the cues'
    own units. ``sample_weight`` balances data sets of different sizes; the base rate is the
    weighted one. ``use`` names the cues to fit (the others get weight 0: ablations); default all.

    Why the sign constraint: every cue is a distance (degrees from the box, degrees beyond the
    tolerance, EMD), and a farther gaze is never evidence *for* looking at an object. Without the
    bound, the collinear ``angle_smooth`` / ``angle_excess`` pair took opposite signs on one
    clip's data (a positive slope inside the tolerance, cancelled beyond it), which learnt the
    clip's single object rather than the gaze, and broke the transfer to a scene of five people.
    """
    with needs("fitting the decision model's evidence"):
        from scipy.optimize import minimize
        from scipy.special import expit, log_expit

    X = np.asarray(cues, dtype=np.float64)
    y = np.asarray(positive, dtype=bool)
    if X.ndim != 2 or X.shape[1] != len(CUE_NAMES) or X.shape[0] != y.shape[0]:
        raise ValueError(f"cues must be (N, {len(CUE_NAMES)}) with one label per row, got {X.shape} and {y.shape}")
    if y.all() or not y.any():
        raise ValueError("need both positive and negative (object, sample) pairs")
    cols = [i for i, n in enumerate(CUE_NAMES) if use is None or n in use]
    if not cols:
        raise ValueError(f"use names none of the cues {CUE_NAMES}")
    Xc = X[:, cols]
    mu, sd = Xc.mean(axis=0), Xc.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    Z = (Xc - mu) / sd
    sw = np.ones(len(y)) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
    sign = np.where(y, 1.0, -1.0)

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        w, b = theta[:-1], theta[-1]
        m = sign * (Z @ w + b)
        f = 0.5 * float(w @ w) - C * float(np.sum(sw * log_expit(m)))
        g_m = -C * sw * sign * expit(-m)
        return f, np.concatenate([w + Z.T @ g_m, [np.sum(g_m)]])

    bounds = [(None, 0.0)] * len(cols) + [(None, None)]
    res = minimize(loss, np.zeros(len(cols) + 1), jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": 2000})
    coef, icpt = res.x[:-1], float(res.x[-1])
    w_out = np.zeros(len(CUE_NAMES))
    w_out[cols] = coef / sd
    b_out = float(icpt - np.sum(coef * mu / sd))
    return Evidence(tuple(float(v) for v in w_out), b_out, float(np.sum(sw * y) / np.sum(sw)), source)


class DecisionModel:
    """The decision model as a pipeline :class:`~gazeintent.method.pipeline.Classifier` (see the module
    docstring for the model).

    Parameters
    ----------
    camera:
        intrinsics of the world camera the gaze pixels and boxes refer to (the angles need
        them); None: :func:`nominal_camera` of the first frame's size (or 1280×720 before any
        frame).
    params, evidence:
        the filter's parameters and the calibrated evidence (defaults: the fitted ones).
    emd:
        the GazeEMD whose distances are the EMD cue (default: ``GazeEMD(seed=seed)``, the
        paper's radial EMD with its tuned l, k and bin width; its threshold is not used).
    seed:
        seeds the default GazeEMD's hypothetic-gaze sampling.
    emd_interval_s:
        s. The EMD cue is recomputed at most this often (a new frame or new objects always
        recompute it); samples in between join GazeEMD's window only. 0.01 s: every second
        sample at 200 Hz, every sample at ≤ 100 Hz — the 40-sample window changes by a few
        samples in that time, and the per-sample cost stays within its 50 µs budget.

    ``record``: set to a list to have every sample's :class:`TraceStep` appended (for
    :func:`replay` and fitting).
    """

    method = "model"

    def __init__(self, camera: CameraIntrinsics | None = None, params: DecisionParams | None = None,
                 evidence: Evidence | None = None, emd: Any = None, seed: int = 0,
                 emd_interval_s: float = 0.01) -> None:
        from gazeintent.method.intent import GazeEMD

        self.camera = camera
        self.filter = GazeFilter(params or DEFAULT_PARAMS, evidence or DEFAULT_EVIDENCE)
        self.emd = emd if emd is not None else GazeEMD(seed=seed)
        self.record: list[TraceStep] | None = None
        self._dets: list[Detection] = []
        self._ids: list[int] = []
        self._geom = Geometry((), (), (), ())
        self._labels: dict[int, str] = {}
        self._last_t = -math.inf
        self._blink = False
        if not (math.isfinite(emd_interval_s) and emd_interval_s >= 0):
            raise ValueError(f"emd_interval_s must be ≥ 0, got {emd_interval_s!r}")
        self.emd_interval_s = float(emd_interval_s)
        self._emd_last: tuple[float, ...] | None = None
        self._emd_geom: Geometry | None = None  # the objects _emd_last is for
        if camera is not None:
            _scale_grid(camera)  # built once per camera (~0.1 s), here rather than on the gaze path
        self._emd_t = -math.inf

    @property
    def params(self) -> DecisionParams:
        """The filter's parameters."""
        return self.filter.params

    @property
    def uses_emd(self) -> bool:
        """Whether the EMD cue (and GazeEMD's saliency behind it) is computed: when the evidence
        weighs it, or when steps are recorded (``record``: a refit may weigh it). The shipped
        evidence weighs it 0, so the model then skips the saliency — most of the per-frame cost
        — and feeds GazeEMD's window only (its validation and ``dropped`` counts)."""
        return self.filter.evidence.weights[_EMD] != 0.0 or self.record is not None

    @property
    def dropped(self) -> dict[str, int]:
        """Gaze samples the inner GazeEMD's window dropped so far, by reason (nan,
        low_confidence, blink, out_of_order) — the same samples the filter takes no evidence from."""
        return self.emd.dropped

    @property
    def posterior(self) -> dict[int | None, float]:
        """Current posterior per track id (None = nothing)."""
        return dict(self.filter.posterior)

    def _camera_for(self, frame: Frame | np.ndarray | None) -> CameraIntrinsics:
        if self.camera is None:
            img = frame.image if isinstance(frame, Frame) else frame
            if img is not None:
                self.camera = nominal_camera(img.shape[1], img.shape[0])
            else:
                return nominal_camera(1280, 720)
        return self.camera

    def prepare(self, frame: Frame | np.ndarray, detections: Sequence[Detection]) -> None:
        """The per-frame saliency work of the inner GazeEMD (the pipeline's worker calls it); the
        first call also builds the camera's degrees-per-pixel grid off the gaze path."""
        _scale_grid(self._camera_for(frame))
        if self.uses_emd:
            self.emd.prepare(frame, detections)
        else:
            _validate(frame)

    def update(self, frame: Frame | np.ndarray | None, detections: Sequence[Detection] | None,
               gaze: Iterable[GazeSample], *, eye_events: Iterable[EyeEvent] | None = None) -> Decision:
        """Feed what arrived since the last call (the pipeline's Classifier surface): ``frame``
        the image the boxes refer to or None, ``detections`` the objects in force (None: the
        previous call's), ``gaze`` the new samples oldest first, ``eye_events`` blink onsets and
        offsets (samples inside a blink are no evidence). Returns the decision at the newest
        sample; ``distances`` are 1 − posterior per track id."""
        samples = list(gaze)
        events = list(eye_events) if eye_events is not None else None
        if detections is not None:
            self._dets = list(detections)
            self._ids = [d.track_id if d.track_id is not None else i for i, d in enumerate(self._dets)]
            if len(set(self._ids)) != len(self._ids):
                raise ValueError(f"duplicate track ids in detections: {self._ids}")
            self._geom = box_geometry(self._dets, self._ids, self._camera_for(frame))
            self._labels = dict(zip(self._ids, (d.label for d in self._dets)))
        elif frame is not None:
            self._camera_for(frame)
        if events:
            for ev in events:
                if ev.kind == EyeEventKind.BLINK_ONSET:
                    self._blink = True
                elif ev.kind == EyeEventKind.BLINK_OFFSET:
                    self._blink = False
        # The inner GazeEMD sees every sample (its window drops the unusable ones itself); the
        # objects and frame go to it with the first sample only.
        first = True
        geom = self._geom
        target: int | None = None
        use_emd = self.uses_emd
        if not use_emd:
            # The cue weighs nothing: GazeEMD's window still sees every sample (validation,
            # dropped counts, and a correct window should the evidence or ``record`` change),
            # all at once, and the cue is inf (capped by the cue; its weight is 0).
            if frame is not None:
                _validate(frame)
            if events:
                self.emd.window.add_eye_events(events)
            self.emd.window.push(samples)
            no_emd = (math.inf,) * len(geom.ids)  # inf is what GazeEMD reports for "no distance"
            self._emd_last = None  # should ``uses_emd`` turn true, the next sample computes the EMD
            if not samples:
                w = self.emd.window.last_timestamp
                return self._decision(w if math.isfinite(w) else (self._last_t if math.isfinite(self._last_t) else 0.0))
        elif not samples:
            return self._decision(self.emd.update(frame, detections, [], eye_events=events).timestamp)
        for g in samples:
            changed = first and (frame is not None or detections is not None)
            if not use_emd:
                emd = no_emd
            elif (changed or self._emd_last is None or self._emd_geom is not geom
                    or not (0.0 <= g.timestamp - self._emd_t < self.emd_interval_s)):
                d = self.emd.update(frame if first else None, detections if first else None, [g],
                                    eye_events=events if first else None)
                dd = d.distances
                emd = tuple([dd.get(k, math.inf) for k in geom.ids])
                self._emd_last, self._emd_geom = emd, geom
                if math.isfinite(g.timestamp):
                    self._emd_t = g.timestamp
            else:
                # The 40-sample window moves little in one sample: the sample joins the window
                # and the EMD cue keeps its last value until ``emd_interval_s`` has passed.
                if first and events:
                    self.emd.window.add_eye_events(events)
                self.emd.window.push([g])
                emd = self._emd_last
            first = False
            ok = (math.isfinite(g.x) and math.isfinite(g.y) and g.confidence >= self.filter.params.min_confidence
                  and not self._blink and g.timestamp >= self._last_t)
            if math.isfinite(g.timestamp) and g.timestamp > self._last_t:
                self._last_t = g.timestamp
            step = TraceStep(self._last_t, (g.x, g.y) if ok else None, geom, emd)
            if self.record is not None:
                self.record.append(step)
            target = self.filter.step(step)
        return self._decision(self._last_t, target)

    def _decision(self, t: float, target: int | None = None) -> Decision:
        post = self.filter.posterior
        if target is None:
            out = self.filter.output
            target = out if out is not None and out in self._geom.ids else None
        dist = {k: 1.0 - post.get(k, 0.0) for k in self._geom.ids}
        return Decision(timestamp=t, target=target, distances=dist, method=self.method,
                        label=self._labels.get(target) if target is not None else None)

    def with_params(self, **changes: Any) -> DecisionModel:
        """A fresh model with some parameters changed (same camera, evidence and EMD settings)."""
        from gazeintent.method.intent import GazeEMD

        return DecisionModel(self.camera, replace(self.filter.params, **changes), self.filter.evidence,
                             GazeEMD(config=self.emd.config), emd_interval_s=self.emd_interval_s)


def _validate(frame: Frame | np.ndarray) -> None:
    validate_frame(frame.image if isinstance(frame, Frame) else frame)


def default_classifier(camera: CameraIntrinsics | None = None, seed: int = 0) -> Any:
    """The classifier ``gazeintent run`` and the demo use: the method that measured best on
    both the real clips and the simulator (docs/evaluation.md, "Decision model") — the decision
    model with its fitted defaults. ``camera``: the world camera's intrinsics (None: a nominal
    pinhole of the frame size, :func:`nominal_camera`)."""
    return DecisionModel(camera, seed=seed)
