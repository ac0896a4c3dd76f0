"""One id per physical object across frames, through a real detector's noise.

What a real detector does to one object, measured with YOLOv3-tiny on the real Neon clip
(``../shared/data/neon_scene_phone_clip``, docs/evaluation.md): it reports the phone twice (two
nested boxes from the two heads, and which of them scores higher flips from frame to frame, so
the box size jumps by 2×), misses it for up to 31 frames (1.03 s) in a row, and now and then
calls the same box "train" or "person". A greedy IoU tracker gave that phone ten ids in 15 s.

:func:`merge_duplicates` merges nested boxes of one class before tracking, and
:class:`ObjectTracker` does the rest, after ByteTrack (Zhang et al., ECCV 2022):

* **two-stage association**: boxes scoring ≥ ``high_score`` are matched first against every
  track, then the low-score boxes against the tracks still unmatched. A low-score box never opens
  a track (most false detections are low-score), but it keeps a track alive.
* **matching robust to size jumps**: the similarity of a track and a box of its class is the
  larger of their IoU and ``nested_weight`` × intersection-over-the-smaller-box, so a box nested
  in the track's box still matches. A box whose class differs from the track's voted label is
  matched on IoU alone, minus ``class_penalty``: association is across classes, because a
  misclassified frame is the same object — with about the same box. Nesting across classes is
  not: on the Pupil Invisible clip YOLOv4-tiny's "tv" box around the monitor contains every
  person on it, and with nesting counted across classes each lost person's track took that box
  (0.6 × 1 − 0.3 reached the gate) and grew to several people's width (docs/evaluation.md).
  Pairs are chosen by optimal assignment (Hungarian, scipy), gated at ``min_similarity``.
* **a motion model**: each track keeps a constant-velocity α-β filter on its centre and a slower
  one on its size (time-aware: velocities are pixels per second), so the box is smoothed and
  predicted at the next frame's time.
* **tracks survive misses** of up to ``max_lost`` seconds (default 2 s, above the 1.03 s miss
  measured on the Neon clip), and in any case until ``min_misses`` detector results in a row
  have missed them: a detector slowed down by a busy machine (one result a second) must not end
  tracks by being slow. While lost, a track's box is held where the filter last put it and is
  still reported (the person may well keep looking at an object the detector misses), with
  ``unseen_s``: the time from its last matched box to the latest detector result (the decision
  model lets a held box's evidence fade with it).
* **a label by vote**: each matched box adds its score to its class's tally; the track's label
  is the class with the largest tally, so one misclassified frame neither opens a track nor
  renames it.
* **confirmation**: a new track is reported once ``min_hits`` boxes matched it; a tentative
  track missed once is dropped (a one-frame false box never reaches the classifier).

Ids are never reused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from gazeintent.method.boxes import box_overlaps
from gazeintent.method.types import Detection

__all__ = ["ObjectTracker", "Track", "TrackerConfig", "merge_duplicates"]


def merge_duplicates(detections: Sequence[Detection], cover: float = 0.7) -> list[Detection]:
    """Merge boxes of one class that are the same object: when ≥ ``cover`` of the smaller box lies
    inside a better-scored box of the same label, both become their union box, with the better
    score and class.

    YOLOv3-tiny's two heads often report one object twice, one box nested in the other; two boxes
    of one object would compete in the 1-NN and in the tracker. The union is kept rather than the
    better-scored box because which of the two scores higher flips between frames, and the union
    does not jump in size when it does. Returns the merged boxes, best score first.
    """
    if not 0.0 < cover <= 1.0:
        raise ValueError(f"cover must lie in (0, 1], got {cover!r}")
    keep: list[Detection] = []
    for d in sorted(detections, key=lambda d: -d.score):
        for j, k in enumerate(keep):
            if k.label != d.label:
                continue
            iw = max(0.0, min(d.x1, k.x1) - max(d.x0, k.x0))
            ih = max(0.0, min(d.y1, k.y1) - max(d.y0, k.y0))
            smaller = min(d.area, k.area)
            if smaller > 0 and iw * ih >= cover * smaller:
                keep[j] = Detection(min(d.x0, k.x0), min(d.y0, k.y0), max(d.x1, k.x1), max(d.y1, k.y1),
                                    k.label, k.score, k.class_id, k.track_id)
                break
        else:
            keep.append(d)
    return keep


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """Parameters of :class:`ObjectTracker` (times in seconds; see the module docstring).

    ``high_score``: boxes at or above it take part in the first association stage and may open
    tracks (ByteTrack's track threshold; YOLOv3-tiny's phone scores 0.25–0.84 on the Neon clip,
    its false "train" boxes 0.25–0.48). ``min_similarity``: the gate on the similarity.
    ``nested_weight``: how much a nested box counts (intersection over the smaller box × this).
    ``class_penalty``: subtracted from the similarity (IoU alone then) when the box's class is
    not the track's label. ``max_lost``: how long a confirmed track survives without a matching box.
    ``min_misses``: detector results in a row that must miss a lost track before it is dropped,
    however long it has been lost. ``min_hits``: matched boxes before a track is reported. ``pos_gain``/``vel_gain``: the α and
    β of the centre filter (α = 0.6: a new box moves the centre most of the way, the rest is
    smoothing of the detector's jitter); ``size_gain``: α of the size filter (slower, so the
    nested-box flips of a detector change the size gradually); ``hold_velocity``: how long a lost
    track keeps moving with its last velocity before its box is held still.
    """

    high_score: float = 0.5
    min_similarity: float = 0.3
    nested_weight: float = 0.6
    class_penalty: float = 0.3
    max_lost: float = 2.0
    min_misses: int = 3
    min_hits: int = 2
    pos_gain: float = 0.6
    vel_gain: float = 0.2
    size_gain: float = 0.3
    hold_velocity: float = 0.2
    frame_period: float = 1.0 / 30.0  # time step assumed when update() gets no timestamp

    def __post_init__(self) -> None:
        for name in ("high_score", "min_similarity", "nested_weight", "pos_gain", "size_gain"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v <= 1.0):
                raise ValueError(f"TrackerConfig.{name} must lie in (0, 1], got {v!r}")
        for name in ("class_penalty", "vel_gain", "max_lost", "hold_velocity"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"TrackerConfig.{name} must be a finite number ≥ 0, got {v!r}")
        for name in ("min_hits", "min_misses"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"TrackerConfig.{name} must be an integer ≥ 1, got {v!r}")
        if not (self.frame_period > 0 and math.isfinite(self.frame_period)):
            raise ValueError(f"TrackerConfig.frame_period must be > 0, got {self.frame_period!r}")


@dataclass
class Track:
    """One tracked object: id, filtered box state, label tally and bookkeeping.

    ``state`` is (cx, cy, w, h) and ``velocity`` (vx, vy) in pixels per second, both at time
    ``t``; ``last_seen`` is the time of the last matched box.
    """

    track_id: int
    state: np.ndarray
    velocity: np.ndarray
    t: float
    last_seen: float
    hits: int = 1
    misses: int = 0  # detector results in a row without a matching box
    votes: dict[str, float] = field(default_factory=dict)
    class_ids: dict[str, int] = field(default_factory=dict)
    score: float = 0.0

    @property
    def label(self) -> str:
        """The class with the largest score tally (ties: the one seen first)."""
        return max(self.votes, key=lambda k: self.votes[k])

    def box(self) -> tuple[float, float, float, float]:
        """The filtered box (x0, y0, x1, y1)."""
        cx, cy, w, h = (float(v) for v in self.state)
        return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)

    def detection(self, last_result: float | None = None) -> Detection:
        """The track as a :class:`Detection` carrying its id and voted label; ``unseen_s`` is how
        long before ``last_result`` (the time of the tracker's latest detector result; None: now)
        the track was last matched: 0 for a track the latest result saw."""
        label = self.label
        ref = self.t if last_result is None else last_result
        return Detection(*self.box(), label=label, score=self.score,
                         class_id=self.class_ids.get(label, -1), track_id=self.track_id,
                         unseen_s=max(ref - self.last_seen, 0.0))


def _state(d: Detection) -> np.ndarray:
    return np.array([(d.x0 + d.x1) / 2, (d.y0 + d.y1) / 2, max(d.width, 0.0), max(d.height, 0.0)])


def _similarity(tracks: np.ndarray, boxes: np.ndarray, nested_weight: float, nested_ok: np.ndarray) -> np.ndarray:
    """max(IoU, nested_weight × intersection / smaller area) for (T, 4) × (D, 4) boxes (x0,y0,x1,y1);
    IoU alone for the pairs where the (T, D) mask ``nested_ok`` is False."""
    inter, at, ab = box_overlaps(tracks, boxes)
    union = at[:, None] + ab[None, :] - inter
    smaller = np.minimum(at[:, None], ab[None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = np.where(union > 0, inter / union, 0.0)
        ios = np.where(smaller > 0, inter / smaller, 0.0)
    return np.maximum(iou, np.where(nested_ok, nested_weight * ios, 0.0))


class ObjectTracker:
    """Assigns stable ``track_id``s to a detector's boxes; see the module docstring.

    Call :meth:`update` with each detector result (and the time of its frame); it returns the
    objects in force: every confirmed track matched now or lost for at most ``max_lost``, with
    its filtered box and voted label, ordered by track id. :meth:`predict` gives the same set at
    a time between detector runs, without a detector result (the detector may run at a lower rate
    than the frames).
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.tracks: list[Track] = []
        self._tentative: list[Track] = []
        self._next_id = 1
        self._t: float | None = None
        self._result_t: float | None = None  # time of the latest detector result (update)

    def reset(self) -> None:
        """Forget every track (ids keep increasing)."""
        self.tracks.clear()
        self._tentative.clear()
        self._t = None
        self._result_t = None

    @property
    def ids_issued(self) -> int:
        """How many track ids have been handed out so far (confirmed or not)."""
        return self._next_id - 1

    def _time(self, timestamp: float | None) -> float:
        if timestamp is None:
            t = 0.0 if self._t is None else self._t + self.config.frame_period
        else:
            t = float(timestamp)
            if not math.isfinite(t):
                raise ValueError(f"tracker timestamp must be finite, got {timestamp!r}")
            if self._t is not None and t < self._t:
                raise ValueError(f"tracker timestamps go backwards: {t} after {self._t}")
        self._t = t
        return t

    def _advance(self, track: Track, t: float) -> None:
        """Move the track's filter to time ``t`` (velocity applied for at most ``hold_velocity``
        past the last matched box)."""
        # track.t >= track.last_seen always: the state is never older than the last box.
        dt = min(t, track.last_seen + self.config.hold_velocity) - track.t
        if dt > 0:
            track.state[:2] += track.velocity * dt
        track.t = t

    def _correct(self, track: Track, det: Detection, t: float) -> None:
        cfg = self.config
        z = _state(det)
        dt = t - track.last_seen
        resid = z[:2] - track.state[:2]
        track.state[:2] += cfg.pos_gain * resid
        if dt > 0:
            track.velocity += (cfg.vel_gain / dt) * resid
        track.state[2:] += cfg.size_gain * (z[2:] - track.state[2:])
        track.last_seen = t
        track.t = t
        track.hits += 1
        track.misses = 0
        track.score = det.score
        track.votes[det.label] = track.votes.get(det.label, 0.0) + det.score
        track.class_ids.setdefault(det.label, det.class_id)

    def _new_track(self, det: Detection, t: float) -> Track:
        tr = Track(self._next_id, _state(det), np.zeros(2), t, t, hits=1, votes={det.label: det.score},
                   class_ids={det.label: det.class_id}, score=det.score)
        self._next_id += 1
        return tr

    def _match(self, tracks: list[Track], dets: list[Detection]) -> tuple[list[tuple[int, int]], list[int], list[int]]:
        """Optimal assignment of ``dets`` to ``tracks``: (pairs, unmatched tracks, unmatched dets)."""
        if not tracks or not dets:
            return [], list(range(len(tracks))), list(range(len(dets)))
        tb = np.array([t.box() for t in tracks], dtype=np.float64)
        db = np.array([[d.x0, d.y0, d.x1, d.y1] for d in dets], dtype=np.float64)
        track_labels = np.array([t.label for t in tracks], dtype=object)
        det_labels = np.array([d.label for d in dets], dtype=object)
        same = track_labels[:, None] == det_labels[None, :]
        sim = _similarity(tb, db, self.config.nested_weight, same)
        sim = sim - self.config.class_penalty * ~same
        rows, cols = linear_sum_assignment(-sim)
        pairs = [(int(r), int(c)) for r, c in zip(rows, cols) if sim[r, c] >= self.config.min_similarity]
        mt = {r for r, _ in pairs}
        md = {c for _, c in pairs}
        return pairs, [i for i in range(len(tracks)) if i not in mt], [j for j in range(len(dets)) if j not in md]

    def update(self, detections: Sequence[Detection], timestamp: float | None = None) -> list[Detection]:
        """Associate one detector result (boxes of the frame at ``timestamp`` seconds; without a
        timestamp frames are assumed ``frame_period`` apart) and return the objects in force.

        Raises ValueError for timestamps going backwards.
        """
        cfg = self.config
        t = self._time(timestamp)
        self._result_t = t
        for tr in self.tracks + self._tentative:
            self._advance(tr, t)
        dets = [d for d in detections if d.area > 0]
        high = [d for d in dets if d.score >= cfg.high_score]
        low = [d for d in dets if d.score < cfg.high_score]
        # Stage 1: high-score boxes against confirmed tracks, then the rest against tentative ones.
        pairs, un_t, un_h = self._match(self.tracks, high)
        for ti, di in pairs:
            self._correct(self.tracks[ti], high[di], t)
        rest_tracks = [self.tracks[i] for i in un_t]
        # Stage 2: low-score boxes keep the still unmatched confirmed tracks alive.
        pairs2, un_t2, _ = self._match(rest_tracks, low)
        for ti, di in pairs2:
            self._correct(rest_tracks[ti], low[di], t)
        for ti in un_t2:
            rest_tracks[ti].misses += 1
        # Tentative tracks: matched by the remaining high-score boxes, else dropped.
        left_high = [high[i] for i in un_h]
        pairs3, _, un_new = self._match(self._tentative, left_high)
        survivors: list[Track] = []
        for ti, di in pairs3:
            tr = self._tentative[ti]
            self._correct(tr, left_high[di], t)
            (self.tracks if tr.hits >= cfg.min_hits else survivors).append(tr)
        self._tentative = survivors
        for di in un_new:
            tr = self._new_track(left_high[di], t)
            (self.tracks if cfg.min_hits <= 1 else self._tentative).append(tr)
        self.tracks = [tr for tr in self.tracks if self._alive(tr, t)]
        return self._objects()

    def predict(self, timestamp: float) -> list[Detection]:
        """The objects in force at ``timestamp`` without a new detector result (frames the
        detector skipped). A track lost for longer than ``max_lost`` that ``min_misses`` detector
        results have missed is dropped."""
        t = self._time(timestamp)
        for tr in self.tracks + self._tentative:
            self._advance(tr, t)
        self.tracks = [tr for tr in self.tracks if self._alive(tr, t)]
        return self._objects()

    def _alive(self, track: Track, t: float) -> bool:
        return t - track.last_seen <= self.config.max_lost or track.misses < self.config.min_misses

    def _objects(self) -> list[Detection]:
        return [tr.detection(self._result_t) for tr in sorted(self.tracks, key=lambda tr: tr.track_id)]
