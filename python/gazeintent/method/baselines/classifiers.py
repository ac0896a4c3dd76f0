"""Per-frame baseline classifiers with GazeEMD's surface: ``update(frame, detections, gaze) -> Decision``.

Both ignore the image (``frame`` may be None) and answer, for each world frame, which detected
object the person looks at. ``detections`` are the frame's boxes; an object is named by its
``track_id`` — when that is None the position in the list is used instead (so, without a tracker,
ids are only stable while the detector returns the objects in the same order). ``gaze`` holds the
gaze samples received since the previous frame (one :class:`GazeSample`, a sequence of them, or
None/empty), in frame pixels.

* :class:`FixationClassifier` — the paper's fixation baseline: Pupil's dispersion–duration
  detector (:class:`OnlineFixationDetector`) runs on the gaze; the target is the object whose box
  contains the centre of the fixation in progress (or of a fixation the newest sample both
  confirmed and completed), None during saccades or while no fixation has been confirmed yet.
* :class:`HitScanClassifier` lives in :mod:`gazeintent.method.baselines.hitscan`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

from gazeintent.method.baselines._common import GazeInput, ObjectsInForce, box_containing, label_of
from gazeintent.method.baselines.fixation import Fixation, FixationParams, OnlineFixationDetector
from gazeintent.method.baselines.hitscan import HitScanClassifier
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.types import Decision, Detection, EyeEvent, Frame, GazeSample

__all__ = ["FixationClassifier", "OfflineFixationClassifier", "HitScanClassifier"]

class FixationClassifier:
    """"Fixation centre inside the box" (paper's fixation baseline), frame by frame.

    Decision.method is ``"fixation"``; ``distances`` maps every object to 0.0 when the current
    fixation centre lies inside its box and to inf otherwise. The detector's thresholds default to
    Pupil Player's (1.5°, 80–220 ms, confidence > 0.6). Because a fixation is confirmed only once
    ``min_duration`` of gaze stayed within the threshold, the classifier answers None for the first
    ``min_duration`` of each fixation (Pupil's offline detector, which sees the future, does not
    have that delay); with Pupil's ``max_duration`` a long fixation is cut into pieces, each of
    which starts with that delay again.
    """

    method = "fixation"

    def __init__(self, camera: CameraIntrinsics, params: FixationParams | None = None) -> None:
        """``camera``: intrinsics of the world camera the gaze pixels refer to (for the angles)."""
        self.detector = OnlineFixationDetector(camera, params)
        self._objects = ObjectsInForce()
        self.completed: list[Fixation] = []  # fixations finished so far (for inspection/plots)
        self._shown = -1  # first_index of the newest fixation ``current`` has shown

    @property
    def current_fixation(self) -> Fixation | None:
        """The fixation in progress after the last update, or None."""
        return self.detector.current

    def update(self, frame: Frame | None, detections: Sequence[Detection] | None, gaze: GazeInput,
               *, eye_events: Sequence[EyeEvent] | None = None) -> Decision:
        """Feed the objects in force (None: the previous call's) and the gaze since the last call;
        returns the Decision at the newest sample.

        Samples with NaN/inf coordinates count as lost (confidence 0), as Pupil's detector treats
        low-confidence samples. ``eye_events`` is accepted for the pipeline's surface and not used.
        Decision.timestamp is the newest gaze sample's, else the frame's, else the previous one.
        """
        samples = self._objects.take(detections, gaze)
        unseen: Fixation | None = None
        for g in samples:
            if not (math.isfinite(g.x) and math.isfinite(g.y)):
                g = GazeSample(g.timestamp, g.x, g.y, 0.0)
            done = self.detector.update(g)
            self.completed.extend(done)
            # ``current`` never shows a fixation that one sample both confirms and ends (the
            # window passes the duration test and the same sample breaks the dispersion or the
            # duration limit): it exists only in what update() returns. Such a fixation counts
            # for the decision at the sample that completed it, else the classifier could never
            # see it (6 of 35 fixations of Pupil's rec_A_fix_blink, 14 of 169 of rec_B_velocity).
            # A fixation that ``current`` did show ended at the previous sample and is not
            # repeated at the sample that left it.
            fresh = [f for f in done if f.first_index != self._shown]
            unseen = fresh[-1] if fresh else None
            cur = self.detector.current
            if cur is not None:
                self._shown = cur.first_index
        t = self._objects.stamp(frame, samples)
        fix = self.detector.current
        if fix is None and unseen is not None:
            fix = unseen
        return fixation_decision(t, fix, self._objects.detections, self._objects.ids, self.method)


class OfflineFixationClassifier:
    """"Fixation centre inside the box" with fixations detected beforehand (as in Pupil Player).

    For evaluating recordings: ``fixations`` come from :func:`detect_fixations` over the whole
    recording, so there is no confirmation delay; a frame's fixation is the one whose
    [start, end] contains the frame timestamp (or, when ``frame`` is None, the newest gaze
    sample's timestamp). Same Decision surface as :class:`FixationClassifier`.
    """

    method = "fixation"

    def __init__(self, fixations: Sequence[Fixation]) -> None:
        """``fixations`` in time order (as the detector returns them)."""
        self.fixations = list(fixations)
        starts = [f.start for f in self.fixations]
        if any(b < a for a, b in zip(starts, starts[1:])):
            raise ValueError("fixations must be in time order")
        self._starts = starts
        self._objects = ObjectsInForce()

    def fixation_at(self, t: float) -> Fixation | None:
        """The fixation covering time ``t``, or None."""
        i = bisect.bisect_right(self._starts, t) - 1
        if i >= 0 and self.fixations[i].contains_time(t):
            return self.fixations[i]
        return None

    def update(self, frame: Frame | None, detections: Sequence[Detection] | None, gaze: GazeInput,
               *, eye_events: Sequence[EyeEvent] | None = None) -> Decision:
        """The Decision at the newest gaze sample from the precomputed fixations (the gaze only
        supplies the time; ``detections`` None keeps the previous call's objects)."""
        samples = self._objects.take(detections, gaze)
        t = self._objects.stamp(frame, samples)
        fix = self.fixation_at(t)
        return fixation_decision(t, fix, self._objects.detections, self._objects.ids, self.method)


def fixation_decision(
    t: float, fix: Fixation | None, detections: Sequence[Detection], ids: Sequence[int], method: str
) -> Decision:
    """"Fixation centre inside the box": the Decision of both fixation classifiers at time ``t``.

    Distances are 0.0 for every box containing the fixation centre, inf otherwise; the target is
    the box :func:`box_containing` picks (None without a fixation).
    """
    target = None if fix is None else box_containing(fix.x, fix.y, detections, ids)
    distances = {
        tid: (0.0 if fix is not None and d.contains(fix.x, fix.y) else math.inf)
        for d, tid in zip(detections, ids)
    }
    return Decision(timestamp=t, target=target, distances=distances, method=method,
                    label=label_of(target, detections, ids))
