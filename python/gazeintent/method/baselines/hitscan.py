"""HitScan: an object is looked at once the gaze stayed inside its box for a run of samples.

The GazeEMD journal paper (Shi, Copot, Vanlanduit, Robotics 10(2):68, 2021) compares its method
with "HitScan with a run length": each gaze sample that falls inside an object's bounding box is a
hit; the object becomes the target when it has collected ``run_length`` consecutive hits, and stays
the target while the hits continue. A sample outside the box ends the object's run. Samples with
confidence below ``min_confidence`` neither hit nor break a run (blinks and tracking loss are not
evidence either way).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from gazeintent.method.baselines._common import GazeInput, ObjectsInForce, label_of
from gazeintent.method.types import Decision, Detection, EyeEvent, Frame

__all__ = ["HitScanClassifier"]


class HitScanClassifier:
    """Per-frame HitScan with GazeEMD's ``update(frame, detections, gaze) -> Decision`` surface.

    ``run_length``: consecutive in-box gaze samples needed (default 5, a parameter the evaluation
    sweeps; at Pupil Core's ~120–240 Hz that is 20–40 ms of gaze). Decision.method is
    ``"hitscan"``; ``distances`` maps each object to 0.0 when its run is complete and to inf
    otherwise; the target is the object with a complete run (the longest run when boxes overlap,
    the smaller box on a tie), else None. Runs are kept per object id across frames and forgotten
    when the object leaves the detections.
    """

    method = "hitscan"

    def __init__(self, run_length: int = 5, min_confidence: float = 0.6) -> None:
        """See the class docstring; ``run_length`` must be ≥ 1."""
        if int(run_length) != run_length or run_length < 1:
            raise ValueError(f"run_length must be a positive integer, got {run_length!r}")
        if not (0.0 <= min_confidence <= 1.0):
            raise ValueError(f"min_confidence must lie in [0, 1], got {min_confidence!r}")
        self.run_length = int(run_length)
        self.min_confidence = float(min_confidence)
        self.runs: dict[int, int] = {}
        self._last_t = -math.inf
        self._objects = ObjectsInForce()

    def reset(self) -> None:
        """Forget all runs."""
        self.runs.clear()
        self._last_t = -math.inf

    def update(self, frame: Frame | None, detections: Sequence[Detection] | None, gaze: GazeInput,
               *, eye_events: Sequence[EyeEvent] | None = None) -> Decision:
        """Count the new gaze samples against the objects; returns the Decision at the newest sample.

        ``detections``: the objects in force (None: the previous call's objects). ``gaze``: a
        GazeSample, a sequence of them (those since the previous call) or None. ``eye_events``
        is accepted for the pipeline's surface and not used (low-confidence samples already
        neither hit nor break a run). Samples with NaN/inf coordinates count as lost. Timestamps
        going backwards raise ValueError. Decision.timestamp is the newest gaze sample's, else
        the frame's, else the previous one.
        """
        samples = self._objects.take(detections, gaze)
        detections, ids = self._objects.detections, self._objects.ids
        self.runs = {tid: self.runs.get(tid, 0) for tid in ids}
        for g in samples:
            if not math.isfinite(g.timestamp):
                raise ValueError(f"gaze timestamp must be finite, got {g.timestamp!r}")
            if g.timestamp < self._last_t:
                raise ValueError(f"gaze timestamps go backwards: {g.timestamp} after {self._last_t}")
            self._last_t = g.timestamp
            if math.isnan(g.confidence) or g.confidence < self.min_confidence:
                continue
            if not (math.isfinite(g.x) and math.isfinite(g.y)):
                continue  # tracking loss: no evidence either way
            for d, tid in zip(detections, ids):
                self.runs[tid] = self.runs[tid] + 1 if d.contains(g.x, g.y) else 0
        hits = [(self.runs[tid], -d.area, tid) for d, tid in zip(detections, ids) if self.runs[tid] >= self.run_length]
        target = max(hits)[2] if hits else None
        distances = {tid: (0.0 if self.runs[tid] >= self.run_length else math.inf) for tid in ids}
        t = self._objects.stamp(frame, samples)
        return Decision(timestamp=t, target=target, distances=distances, method=self.method,
                        label=label_of(target, detections, ids))
