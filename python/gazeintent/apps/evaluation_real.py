"""The real-data half of ``gazeintent eval``: every method on the two real clips with video.

For each clip of :data:`gazeintent.apps.realdata.CLIPS` (``neon_scene_phone_clip``,
``gazeclassify_pupil_invisible``), every method — each name in
:data:`gazeintent.method.classifiers.METHODS` at the time of the call (so a classifier registered later
with :func:`gazeintent.method.classifiers.register` is evaluated too) plus :data:`OFFLINE_FIXATION`
(Pupil Player's offline I-DT over the whole recording, :class:`OfflineFixationClassifier`) — every
box source and every injected calibration offset, the clip runs through one
:class:`~gazeintent.method.pipeline.Pipeline` per condition and is scored per gaze sample against the
hand-made labels of :mod:`gazeintent.apps.realdata`.

Box sources
    ``hand``: the hand-drawn boxes of ``tests/data/boxes_hand_<clip>.csv`` fed as
    :class:`~gazeintent.method.pipeline.TrackedFrame` (each object keeps one track id all along).
    ``detector``: the default detector (:func:`gazeintent.adapters.detection.models.load_default_detector`,
    YOLOv4-tiny COCO at 416) through the pipeline's duplicate merge and a fresh
    :class:`~gazeintent.method.tracking.ObjectTracker` per condition. The detector runs once
    per clip frame (:class:`CachedDetector`) and every condition reuses its output. Every class
    the detector reports is kept, as in the live loop: a track on the hand holding the phone, or
    on the monitor around the people, is what a method can wrongly decide and the robot would
    then receive. (Until 2026-12-22 only the labelled objects' classes were kept,
    :func:`detector_classes`; ``benches/fit_decision.py`` still fits on those.)

Offsets
    0, and 2.5° and 5° in 8 directions (:func:`offset_conditions`; 17 conditions), injected with
    :func:`gazeintent.apps.realdata.offset_gaze`. The labels follow the recorded gaze, so with no offset
    the in-box rules agree with them almost by construction; the offsets show what a calibration
    error does.

Decision → labelled object
    A decision names a track; the decided track's box (the objects in force at that sample) is
    matched to the hand boxes of the sample's frame by IoU (:func:`name_box`): the hand box it
    overlaps most names it if the decided box carries that object's class (the label the robot
    would receive), :data:`OTHER` when no hand box reaches :data:`MIN_IOU` or the class differs
    (a detection of something unlabelled, or the right place under the wrong label: always
    wrong), :data:`~gazeintent.apps.realdata.NOTHING` without a target. For hand boxes the match
    is the box itself (IoU 1); for detector tracks it is what makes "the tracker's id 3"
    comparable with "person_4".

Scores (per condition, over the labelled samples): accuracy, Cohen's κ over the classes
{labelled objects, none, other}, the share decided as a wrong object (a miss does not count),
decision flips per second during steady looks, and time from
the start of a look at an object to its first correct decision (:func:`score`).

The Pupil Invisible video has the gaze overlay burned in where the wearer looks, which
contaminates saliency exactly there: every condition sees the frames with the overlay painted
out (:meth:`RealClip.masked_frame`), and the unmasked frames are scored once more at no offset
(``unmasked`` in the result) to show what the overlay does.
"""

from __future__ import annotations

import logging
import math
import shutil
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from gazeintent.apps import data_paths, realdata
from gazeintent.apps.realdata import NOTHING, RealClip
from gazeintent.method import classifiers
from gazeintent.method.boxes import box_iou_matrix
from gazeintent.method.pipeline import Classifier, Pipeline, TrackedFrame
from gazeintent.method.types import Detection, Frame, GazeSample

__all__ = [
    "OFFLINE_FIXATION",
    "OTHER",
    "MIN_IOU",
    "BOX_SOURCES",
    "Offset",
    "Condition",
    "CachedDetector",
    "detector_classes",
    "offset_conditions",
    "method_names",
    "name_box",
    "name_decisions",
    "run_clip",
    "score",
    "summarise",
    "evaluate",
    "timeline_plot",
    "results_markdown",
]

log = logging.getLogger(__name__)

OFFLINE_FIXATION = "fixation-offline"
OTHER = "other"
MIN_IOU = 0.1
BOX_SOURCES = ("hand", "detector")
OFFSET_RADII_DEG = (2.5, 5.0)
OFFSET_DIRECTIONS = 8


@dataclass(frozen=True, slots=True)
class Offset:
    """A constant calibration error: ``dx`` degrees right, ``dy`` degrees down."""

    dx: float
    dy: float

    @property
    def radius(self) -> float:
        """Size of the error (degrees)."""
        return math.hypot(self.dx, self.dy)

    @property
    def name(self) -> str:
        """Key in the results: ``"0"`` or e.g. ``"2.5@45"`` (size @ direction in degrees,
        0 = right, 90 = down)."""
        if self.radius == 0:
            return "0"
        ang = math.degrees(math.atan2(self.dy, self.dx)) % 360.0
        return f"{self.radius:g}@{ang:.0f}"


def offset_conditions(radii: Sequence[float] = OFFSET_RADII_DEG, directions: int = OFFSET_DIRECTIONS) -> list[Offset]:
    """No offset first, then every radius in ``directions`` evenly spaced directions (right
    first, clockwise in the image): 1 + 2 × 8 = 17 conditions by default."""
    out = [Offset(0.0, 0.0)]
    for r in radii:
        for k in range(directions):
            a = 2 * math.pi * k / directions
            out.append(Offset(round(r * math.cos(a), 12), round(r * math.sin(a), 12)))
    return out


def method_names() -> list[str]:
    """Every registered classifier (read now, so later registrations count) and the offline
    fixation baseline."""
    return [*classifiers.METHODS, OFFLINE_FIXATION]


@dataclass(frozen=True, slots=True)
class Condition:
    """One run of a clip: box source, method, calibration offset, frames masked or not."""

    boxes: str
    method: str
    offset: Offset
    masked: bool = True


class CachedDetector:
    """The detector as the pipeline calls it (image → detections), run once per clip frame.

    The caller names the frame (:meth:`select`) before feeding it to the pipelines; the first
    pipeline asking for that frame runs ``detect``, the others get the same list. Only boxes
    whose label is in ``classes`` (None: all) are returned.
    """

    def __init__(self, detect: Callable[[np.ndarray], Sequence[Detection]], classes: Sequence[str] | None = None) -> None:
        self._detect = detect
        self.classes = None if classes is None else frozenset(classes)
        self._memo: dict[int, list[Detection]] = {}
        self._index: int | None = None
        self.runs = 0
        self.seconds = 0.0

    def select(self, index: int) -> None:
        """The frame the next calls are about."""
        self._index = index

    def __call__(self, image: np.ndarray) -> list[Detection]:
        """The detections of the selected frame (computed on the first call for it)."""
        if self._index is None:
            raise RuntimeError("CachedDetector: select(frame index) before calling")
        hit = self._memo.get(self._index)
        if hit is None:
            t0 = time.perf_counter()
            dets = list(self._detect(image))
            self.seconds += time.perf_counter() - t0
            self.runs += 1
            hit = [d for d in dets if self.classes is None or d.label in self.classes]
            self._memo[self._index] = hit
        return list(hit)

    def frame_detections(self, index: int) -> list[Detection]:
        """What the detector found on frame ``index`` (KeyError if it never ran on it)."""
        return list(self._memo[index])


def detector_classes(clip: RealClip) -> list[str]:
    """The COCO classes of ``clip``'s labelled objects ("cell phone" on Neon, "person" on PI):
    the class filter ``benches/fit_decision.py`` fits under (``run_clip(..., classes=...)``).
    The evaluation itself keeps every class, as the live loop does: a decision on another class
    is scored :data:`OTHER`, which is what it is for the robot."""
    return sorted({realdata.COCO_CLASS.get(o, o) for o in clip.object_ids})


def name_box(box: Detection | None, hand: Mapping[str, Detection], min_iou: float = MIN_IOU) -> str:
    """The labelled object a decided box stands for: the hand box it overlaps most (IoU), or
    :data:`OTHER` when none reaches ``min_iou`` or when the box's label is not that object's
    class (the robot receives the label: a "person" track on the hand holding the phone is not
    the phone); :data:`NOTHING` for no box. The one mapping of decisions to labels: the
    real-data evaluation and ``benches/fit_decision.py`` (which fits and scores the decision
    model) both name tracks through it."""
    if box is None:
        return NOTHING
    if not hand:
        return OTHER
    names = list(hand)
    iou = box_iou_matrix(np.array([[box.x0, box.y0, box.x1, box.y1]]),
                         np.array([[d.x0, d.y0, d.x1, d.y1] for d in hand.values()]))[0]
    j = int(np.argmax(iou))
    return names[j] if iou[j] >= min_iou and box.label == hand[names[j]].label else OTHER


def name_decisions(
    decided: Sequence[Detection | None], clip: RealClip, hand: Sequence[Mapping[str, Detection]] | None = None
) -> list[str]:
    """Per sample, :func:`name_box` of the decided box against the hand boxes of the sample's
    frame (``hand`` overrides ``clip.boxes``, e.g. to test the mapping)."""
    boxes = clip.boxes if hand is None else hand
    return [name_box(b, boxes[int(f)]) for b, f in zip(decided, clip.sample_frame)]


def _make(method: str, clip: RealClip, samples: Sequence[GazeSample], seed: int) -> Classifier:
    if method == OFFLINE_FIXATION:
        from gazeintent.method.baselines import detect_fixations
        from gazeintent.method.baselines.classifiers import OfflineFixationClassifier

        t = np.array([s.timestamp for s in samples])
        x = np.array([s.x for s in samples])
        y = np.array([s.y for s in samples])
        c = np.array([s.confidence for s in samples])
        clf = OfflineFixationClassifier(detect_fixations(t, x, y, c, clip.camera))
        clf.method = OFFLINE_FIXATION
        return clf
    return classifiers.make_classifier(method, clip.camera, seed)


@dataclass
class ClipRun:
    """What :func:`run_clip` produced: per condition the decided box per sample (None = no
    target), the conditions that failed (with the error), the detectors' work, and per box
    source and masking (``(boxes, masked)``) the names (:func:`name_box`) of the objects in force
    at each sample — what any decision rule could choose from (:func:`ceiling_names`)."""

    decided: dict[Condition, list[Detection | None]]
    failed: dict[Condition, str] = field(default_factory=dict)
    detector_runs: int = 0
    detector_s: float = 0.0
    elapsed_s: float = 0.0
    in_force: dict[tuple[str, bool], list[frozenset[str]]] = field(default_factory=dict)


def run_clip(
    clip: RealClip,
    conditions: Sequence[Condition],
    detector: Callable[[np.ndarray], Sequence[Detection]] | None = None,
    *,
    seed: int = 0,
    progress: bool = True,
    classes: Sequence[str] | None = None,
) -> ClipRun:
    """Feed ``clip`` through one Pipeline per condition, all in one pass over the frames (each
    frame decoded, masked and detected once). Frames go in at their timestamps, each followed by
    the gaze samples shown with it; a ``hand`` condition gets ``TrackedFrame(frame, hand boxes)``,
    a ``detector`` condition the bare frame (its pipeline detects through the shared
    :class:`CachedDetector` and tracks with its own ObjectTracker). ``classes``: the detector
    classes kept (None: every class, as the live loop). A method that cannot be built (e.g. it
    needs something the clip lacks) is recorded in ``failed`` and left out."""
    from gazeintent.method.tracking import ObjectTracker

    t0 = time.perf_counter()
    overlay = realdata.mask_radius_px(clip.name) > 0
    cached = {m: CachedDetector(detector, classes) for m in (True, False)} if detector is not None else {}
    shifted: dict[Offset, list[GazeSample]] = {}
    pipes: dict[Condition, Pipeline] = {}
    failed: dict[Condition, str] = {}
    for c in conditions:
        if c.offset not in shifted:
            shifted[c.offset] = (clip.samples if c.offset.radius == 0
                                 else realdata.offset_gaze(clip.samples, c.offset.dx, c.offset.dy, clip.camera))
        if c.boxes == "detector" and detector is None:
            failed[c] = "no detector"
            continue
        try:
            clf = _make(c.method, clip, shifted[c.offset], seed)
        except Exception as e:  # a method that cannot run on this clip is reported, not fatal
            failed[c] = f"{type(e).__name__}: {e}"
            continue
        if c.boxes == "hand":
            pipes[c] = Pipeline(clf)
        elif c.boxes == "detector":
            # Masked and unmasked frames are different images: each has its own detector memo.
            pipes[c] = Pipeline(clf, detector=cached[c.masked and overlay], tracker=ObjectTracker())
        else:
            raise ValueError(f"unknown box source {c.boxes!r}; choose from {BOX_SOURCES}")
    n = len(clip.samples)
    decided: dict[Condition, list[Detection | None]] = {c: [None] * n for c in pipes}
    # The objects in force depend on the box source and the frames (masked or not), not on the
    # method or the gaze offset: one pipeline of each kind records them.
    witness: dict[Condition, tuple[str, bool]] = {}
    for c in pipes:
        key = (c.boxes, c.masked and overlay)
        if key not in witness.values():
            witness[c] = key
    in_force: dict[tuple[str, bool], list[frozenset[str]]] = {k: [frozenset()] * n for k in witness.values()}
    by_frame: dict[int, list[int]] = {}
    for i, f in enumerate(clip.sample_frame):
        by_frame.setdefault(int(f), []).append(i)
    need_masked = overlay and any(c.masked for c in pipes)
    need_plain = any(not (c.masked and overlay) for c in pipes)
    for f in tqdm(range(clip.n_frames), desc=f"real {clip.name}", unit="frame", disable=not progress,
                  postfix={"conditions": len(pipes)}):
        ts = float(clip.frame_timestamps[f])
        frames = {}
        if need_plain:
            frames[False] = Frame(ts, f, clip.frame(f))
        if need_masked:
            frames[True] = Frame(ts, f, clip.masked_frame(f))
        for cd in cached.values():
            cd.select(f)
        hand = tuple(clip.boxes[f].values())
        for c, pipe in pipes.items():
            fr = frames[c.masked and overlay]
            pipe.feed(TrackedFrame(fr, hand) if c.boxes == "hand" else fr)
        for i in by_frame.get(f, ()):
            for c, pipe in pipes.items():
                step = pipe.feed(shifted[c.offset][i])
                d = step.decision
                if d is not None and d.target is not None:
                    decided[c][i] = pipe.object(d.target)
                if c in witness:
                    in_force[witness[c]][i] = frozenset(name_box(o, clip.boxes[f]) for o in step.objects)
    clip.close()
    return ClipRun(decided, failed, sum(cd.runs for cd in cached.values()), sum(cd.seconds for cd in cached.values()),
                   time.perf_counter() - t0, in_force)


def ceiling_names(labels: Sequence[str | None], in_force: Sequence[Collection[str]]) -> list[str]:
    """The best any decision rule can do with these boxes (the *oracle*), per sample: the
    labelled object (``labels``, e.g. :attr:`RealClip.labels`) whenever an object in force is
    named it, else nothing. A decision names an object in force, so no method's accuracy exceeds
    this one's; for the detector's boxes it is the ceiling the detector and tracker set."""
    return [lab if lab is not None and lab in names else NOTHING for lab, names in zip(labels, in_force)]


def score(clip: RealClip, pred: Sequence[str]) -> dict[str, float | int]:
    """The scores of one condition's per-sample object names against ``clip.labels``.

    ``accuracy`` and ``kappa`` over the labelled samples; ``wrong_object``: the share of them
    decided as an object other than the labelled one
    (:func:`gazeintent.apps.realdata.wrong_object_rate`); ``flips_per_s``: decision changes per
    second inside steady looks (:func:`gazeintent.apps.realdata.flips_per_second`);
    ``time_to_correct_s``: mean over the looks at an object of the time from the look's start to
    its first correct decision, where a look never decided right counts with its whole duration
    (a lower bound of its latency; ``looks_missed`` says how many); ``looks``: the number of
    looks at objects.
    """
    times = clip.times
    truth = clip.labels
    lat = realdata.time_to_correct(times, truth, pred)
    vals = [x.latency if x.latency is not None else x.look.duration for x in lat]
    return {
        "accuracy": realdata.accuracy(truth, pred),
        "kappa": realdata.cohen_kappa(truth, pred),
        "wrong_object": realdata.wrong_object_rate(truth, pred),
        "flips_per_s": realdata.flips_per_second(times, truth, pred),
        "time_to_correct_s": float(np.mean(vals)) if vals else math.nan,
        "looks": len(lat),
        "looks_missed": sum(1 for x in lat if x.latency is None),
    }


_WORSE_IS_HIGHER = ("wrong_object", "flips_per_s", "time_to_correct_s", "looks_missed")


def summarise(per_offset: Mapping[str, Mapping[str, float | int]]) -> dict[str, Any]:
    """No offset, and the worst and the mean of every score over the other offsets (worst:
    lowest accuracy/κ, highest flips/latency/misses; NaN scores are left out)."""
    out: dict[str, Any] = {"no_offset": dict(per_offset["0"]) if "0" in per_offset else None}
    others = [v for k, v in per_offset.items() if k != "0"]
    if others:
        worst, mean = {}, {}
        for key in others[0]:
            vals = np.array([float(v[key]) for v in others], dtype=float)
            fin = vals[np.isfinite(vals)]
            if fin.size == 0:
                worst[key] = mean[key] = math.nan
                continue
            worst[key] = float(fin.max() if key in _WORSE_IS_HIGHER else fin.min())
            mean[key] = float(fin.mean())
        out["worst"], out["mean"], out["n_offsets"] = worst, mean, len(others)
    out["offsets"] = {k: dict(v) for k, v in per_offset.items()}
    return out


# ---------------------------------------------------------------------------------- plotting
def timeline_plot(clip: RealClip, rows: Mapping[str, Sequence[str]], path: Path, title: str) -> Path:
    """One row per entry of ``rows`` (name → object per sample) under a ground-truth row: the
    decided object over time, one colour per object, grey for none, black for an unlabelled
    detection, white (hatched) for unlabelled ground truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    t = clip.times
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    ends = np.append(t[1:], t[-1] + dt)
    objects = sorted(clip.object_ids)
    palette = matplotlib.color_sequences["tab10"]
    colour = {o: palette[k % 10] for k, o in enumerate(objects)}
    colour[NOTHING] = (0.82, 0.82, 0.82)
    colour[OTHER] = (0.1, 0.1, 0.1)
    all_rows = {"ground truth": [NOTHING if lab is None else lab for lab in clip.labels], **rows}
    unl = np.array([lab is None for lab in clip.labels])
    fig, ax = plt.subplots(figsize=(10, 0.32 * len(all_rows) + 1.6), dpi=110)
    for r, seq in enumerate(all_rows.values()):
        y = len(all_rows) - 1 - r
        seq = list(seq)
        i = 0
        while i < len(seq):
            j = i
            while j + 1 < len(seq) and seq[j + 1] == seq[i] and (r != 0 or unl[j + 1] == unl[i]):
                j += 1
            if r == 0 and unl[i]:
                ax.broken_barh([(t[i], ends[j] - t[i])], (y + 0.1, 0.8), facecolor="white", edgecolor="0.5",
                               hatch="///", lw=0)
            else:
                ax.broken_barh([(t[i], ends[j] - t[i])], (y + 0.1, 0.8), facecolor=colour.get(seq[i], "magenta"), lw=0)
            i = j + 1
    ax.set_yticks([len(all_rows) - 1 - r + 0.5 for r in range(len(all_rows))], list(all_rows), fontsize=7)
    ax.set_ylim(0, len(all_rows))
    ax.set_xlim(float(t[0]), float(ends[-1]))
    ax.set_xlabel("time since the first video frame (s)")
    ax.set_ylabel("method (box source)")
    ax.set_title(title, fontsize=9)
    handles = [Patch(facecolor=colour[o], label=o) for o in objects]
    handles += [Patch(facecolor=colour[NOTHING], label="none"),
                Patch(facecolor=colour[OTHER], label="other (unlabelled detection)"),
                Patch(facecolor="white", edgecolor="0.5", hatch="///", label="unlabelled (saccade / undecided)")]
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------- the run
def evaluate(
    out_dir: Path | None,
    *,
    data_dir: str | Path | None = None,
    clips: Sequence[str] = realdata.CLIPS,
    methods: Sequence[str] | None = None,
    box_sources: Sequence[str] = BOX_SOURCES,
    offsets: Sequence[Offset] | None = None,
    unmasked: bool = True,
    seed: int = 0,
    progress: bool = True,
    docs_img: Path | None = None,
) -> dict[str, Any]:
    """Run and score every condition (see the module docstring); write one timeline PNG per
    clip into ``out_dir`` (and a copy into ``docs_img`` if given).

    Returns ``{"clips": {clip: {...}}, "methods", "offsets", "elapsed_s", ...}``, or
    ``{"skipped": reason}`` when the real data is absent. Per clip: ``results[boxes][method]``
    is :func:`summarise` of the per-offset :func:`score` s; ``unmasked[boxes][method]`` the
    no-offset scores on the frames with the burned-in overlay (clips that have one);
    ``ceiling[boxes]`` the :func:`score` of :func:`ceiling_names` (the oracle; an offset moves
    the gaze, not the boxes, so it is the ceiling of every condition).
    """
    t0 = time.perf_counter()
    try:
        data_paths.data_dir(data_dir)
    except FileNotFoundError as e:
        return {"skipped": str(e)}
    methods = list(methods) if methods is not None else method_names()
    offsets = list(offsets) if offsets is not None else offset_conditions()
    detector = None
    det_note = None
    if "detector" in box_sources:
        try:
            from gazeintent.adapters.detection.models import load_default_detector

            detector = load_default_detector()
        except Exception as e:  # no cached model: the hand boxes still run
            det_note = f"detector boxes skipped: {e}"
            log.warning(det_note)
    res: dict[str, Any] = {
        "methods": methods,
        "box_sources": list(box_sources),
        "offsets": [o.name for o in offsets],
        "offset_deg": {o.name: [o.dx, o.dy] for o in offsets},
        "min_iou": MIN_IOU,
        "seed": seed,
        "clips": {},
    }
    if detector is not None:
        res["detector"] = repr(detector)
    if det_note:
        res["detector_skipped"] = det_note
    for name in clips:
        try:
            clip = realdata.load_clip(name, data_dir)
        except FileNotFoundError as e:
            res["clips"][name] = {"skipped": str(e)}
            continue
        overlay = realdata.mask_radius_px(name) > 0
        conds = [Condition(b, m, o, True) for b in box_sources for o in offsets for m in methods]
        if overlay and unmasked:
            zero = [o for o in offsets if o.radius == 0]
            conds += [Condition(b, m, o, False) for b in box_sources for o in zero for m in methods]
        run = run_clip(clip, conds, detector, seed=seed, progress=progress)
        names = {c: name_decisions(d, clip) for c, d in run.decided.items()}
        results: dict[str, dict[str, Any]] = {}
        plain: dict[str, dict[str, Any]] = {}
        for b in box_sources:
            for m in methods:
                per = {o.name: score(clip, names[Condition(b, m, o, True)]) for o in offsets
                       if Condition(b, m, o, True) in names}
                if per:
                    results.setdefault(b, {})[m] = summarise(per)
                for o in offsets:
                    c = Condition(b, m, o, False)
                    if c in names:
                        plain.setdefault(b, {})[m] = score(clip, names[c])
        labelled = [lab for lab in clip.labels if lab is not None]
        entry: dict[str, Any] = {
            "samples": len(clip.samples),
            "labelled": len(labelled),
            "label_counts": {k: labelled.count(k) for k in sorted(set(labelled))},
            "frames": clip.n_frames,
            "conditions": len(conds),
            "results": results,
            "failed": {f"{c.boxes}/{c.method}/{c.offset.name}/{'masked' if c.masked else 'unmasked'}": e
                       for c, e in run.failed.items()},
            "detector_runs": run.detector_runs,
            "detector_s": run.detector_s,
            "elapsed_s": run.elapsed_s,
        }
        if plain:
            entry["unmasked"] = plain
        # the boxes' ceiling (frames as every offset condition sees them): the same in every offset
        entry["ceiling"] = {b: score(clip, ceiling_names(clip.labels, run.in_force[(b, overlay)]))
                            for b in box_sources if (b, overlay) in run.in_force}
        if out_dir is not None:
            rows = {}
            no_offset = next((o for o in offsets if o.radius == 0), None)
            if no_offset is not None:
                for b in box_sources:
                    for m in methods:
                        c = Condition(b, m, no_offset, True)
                        if c in names:
                            rows[f"{m} ({b})"] = names[c]
            path = Path(out_dir) / f"realeval_timeline_{name}.png"
            timeline_plot(clip, rows, path, f"{name}: decided object per method, no offset"
                          + (" (overlay masked)" if overlay else ""))
            entry["timeline"] = path.name
            if docs_img is not None:
                Path(docs_img).mkdir(parents=True, exist_ok=True)
                shutil.copy(path, Path(docs_img) / path.name)
        res["clips"][name] = entry
    res["elapsed_s"] = time.perf_counter() - t0
    return res


# ---------------------------------------------------------------------------------- reporting
def _f(v: Any, digits: int = 2) -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "–"
    return "–" if not math.isfinite(x) else f"{x:.{digits}f}"


def results_markdown(real: Mapping[str, Any]) -> str:
    """The real-data tables as Markdown (for results.md and docs/evaluation.md)."""
    if "skipped" in real:
        return f"**Real clips** skipped: {real['skipped']}"
    out: list[str] = []
    n_off = max(len(real.get("offsets", [])) - 1, 0)
    for clip, e in real.get("clips", {}).items():
        if "skipped" in e:
            out += [f"**{clip}** skipped: {e['skipped']}", ""]
            continue
        counts = ", ".join(f"{k} {v}" for k, v in e["label_counts"].items())
        out += [f"**{clip}** — {e['labelled']} of {e['samples']} gaze samples labelled ({counts}); "
                f"{e['frames']} frames; {e['conditions']} conditions in {e['elapsed_s']:.0f} s "
                f"(detector: {e['detector_runs']} runs, {e['detector_s']:.0f} s)", "",
                "| boxes | method | acc | κ | wrong obj | flips/s | t→correct s (missed/looks) | acc worst / mean "
                "| κ worst / mean | wrong obj worst / mean | flips/s worst / mean | t→correct worst / mean |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for b, per_m in e["results"].items():
            for m, s in per_m.items():
                z = s.get("no_offset") or {}
                w, mn = s.get("worst", {}), s.get("mean", {})
                out.append(
                    f"| {b} | {m} | {_f(z.get('accuracy'))} | {_f(z.get('kappa'))} | {_f(z.get('wrong_object'))} | "
                    f"{_f(z.get('flips_per_s'), 1)} | "
                    f"{_f(z.get('time_to_correct_s'))} ({z.get('looks_missed', '–')}/{z.get('looks', '–')}) | "
                    f"{_f(w.get('accuracy'))} / {_f(mn.get('accuracy'))} | {_f(w.get('kappa'))} / {_f(mn.get('kappa'))} | "
                    f"{_f(w.get('wrong_object'))} / {_f(mn.get('wrong_object'))} | "
                    f"{_f(w.get('flips_per_s'), 1)} / {_f(mn.get('flips_per_s'), 1)} | "
                    f"{_f(w.get('time_to_correct_s'))} / {_f(mn.get('time_to_correct_s'))} |")
            z = (e.get("ceiling") or {}).get(b)
            if z is not None:
                out.append(
                    f"| {b} | *oracle (ceiling)* | {_f(z.get('accuracy'))} | {_f(z.get('kappa'))} | "
                    f"{_f(z.get('wrong_object'))} | {_f(z.get('flips_per_s'), 1)} | "
                    f"{_f(z.get('time_to_correct_s'))} ({z.get('looks_missed', '–')}/{z.get('looks', '–')}) | "
                    "same | same | same | same | same |")
        if e.get("failed"):
            out += ["", "Not run: " + "; ".join(f"{k}: {v}" for k, v in sorted(e["failed"].items())[:6])
                    + (" …" if len(e["failed"]) > 6 else "")]
        if "unmasked" in e:
            out += ["", f"*{clip}, no offset: frames with the burned-in gaze overlay masked vs as recorded*", "",
                    "| boxes | method | acc masked | acc unmasked | κ masked | κ unmasked |", "|---|---|---|---|---|---|"]
            for b, per_m in e["unmasked"].items():
                for m, s in per_m.items():
                    z = (e["results"].get(b, {}).get(m, {}) or {}).get("no_offset") or {}
                    out.append(f"| {b} | {m} | {_f(z.get('accuracy'))} | {_f(s['accuracy'])} | {_f(z.get('kappa'))} "
                               f"| {_f(s['kappa'])} |")
        out.append("")
    out.append(f"Worst and mean over the {n_off} offset conditions "
               f"({', '.join(o for o in real.get('offsets', []) if o != '0')}: size° @ direction°, 0 = right, 90 = down). "
               f"wrong obj: share of the labelled samples decided as another object than the labelled one (a miss "
               f"does not count). t→correct: mean over looks at an object, a look never decided right counts with "
               f"its whole duration. oracle: the labelled object whenever an object in force is named it, else "
               f"nothing — the best any method can do with these boxes (the same under every offset). "
               f"Total {real.get('elapsed_s', math.nan):.0f} s.")
    return "\n".join(out)
