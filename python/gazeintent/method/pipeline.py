"""The per-sample step, written once: what every caller (``run``, ``replay --rerun``, ``demo``,
``eval``, the real-clip evaluation) runs between its input and its output.

Items go in, in time order, one at a time (:meth:`Pipeline.feed`):

* a :class:`~gazeintent.method.types.Frame` — with a detector, its boxes are found, nested duplicates
  merged (:func:`~gazeintent.method.tracking.merge_duplicates`) and tracked
  (:class:`~gazeintent.method.tracking.ObjectTracker`); the tracked objects take effect at
  the next gaze sample. A live caller that detects in a worker thread calls :meth:`Pipeline.track`
  there and feeds the resulting :class:`TrackedFrame` instead;
* a :class:`TrackedFrame` — a frame with its objects already known (ground-truth boxes of the
  simulator, boxes recorded in a bag, a worker's result);
* an :class:`~gazeintent.method.types.EyeEvent` — blink onset/offset or eyelid aperture, to the
  classifier (samples inside a blink are not evidence) and to the gesture;
* a :class:`~gazeintent.method.types.GazeSample` — the classifier decides (:class:`Decision`) and the
  gesture confirmer may confirm a :class:`~gazeintent.method.types.Selection`.

Each call returns a :class:`Step`: the decision (on gaze samples), the selections it confirmed,
and the objects in force. A selection names the tracked object the decisions named, with the
label the tracker voted for that object: there is no second numbering to mix up.

Threads, I/O and the robot stay outside: the pipeline never blocks and never sends anything.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from gazeintent.method.types import Decision, Detection, EyeEvent, Frame, GazeSample, Selection

__all__ = [
    "Classifier",
    "Confirmer",
    "Tracker",
    "TrackedFrame",
    "DetectionTicket",
    "Step",
    "Pipeline",
    "PipelineItem",
    "DetectFn",
]


@runtime_checkable
class Classifier(Protocol):
    """What the pipeline needs of a classifier (GazeEMD, the baselines, the decision model).

    ``update`` gets the frame the objects were seen on (or None when nothing changed since the
    previous call), the objects (None: the previous call's objects still hold), the new gaze
    samples (oldest first) and the eye events since the previous call; it returns the decision
    at the newest sample. ``method`` names the method in decisions and reports.
    """

    # Read-only: GazeEMD derives its name from the measure and signature (a property).
    @property
    def method(self) -> str: ...

    def update(
        self,
        frame: Frame | None,
        detections: Sequence[Detection] | None,
        gaze: Sequence[GazeSample],
        *,
        eye_events: Sequence[EyeEvent] | None = None,
    ) -> Decision:
        """Feed what arrived since the last call; return the current decision."""
        ...


@runtime_checkable
class Confirmer(Protocol):
    """What the pipeline needs of a gesture confirmer (:class:`gazeintent.method.gesture.GestureConfirmer`)."""

    def update_decision(self, decision: Decision) -> list[Selection]:
        """Remember what was looked at."""
        ...

    def update_gaze(self, sample: GazeSample) -> list[Selection]:
        """Per-sample open/closed evidence."""
        ...

    def update_eye(self, event: EyeEvent) -> list[Selection]:
        """Blink events or eyelid aperture."""
        ...


class Tracker(Protocol):
    """What the pipeline needs of a tracker (:class:`gazeintent.method.tracking.ObjectTracker`)."""

    def update(self, detections: Sequence[Detection], timestamp: float | None = None) -> list[Detection]:
        """One detector result at ``timestamp`` → the objects in force, with track ids."""
        ...

    def predict(self, timestamp: float) -> list[Detection]:
        """The objects in force at ``timestamp`` without a detector result."""
        ...


DetectFn = Callable[[np.ndarray], Sequence[Detection]]


@dataclass(frozen=True, slots=True)
class TrackedFrame:
    """A world frame with the tracked objects seen on it (each with a ``track_id``)."""

    frame: Frame
    objects: tuple[Detection, ...]

    @property
    def timestamp(self) -> float:
        """The frame's timestamp."""
        return self.frame.timestamp


PipelineItem = GazeSample | EyeEvent | Frame | TrackedFrame


@dataclass(frozen=True, slots=True)
class DetectionTicket:
    """A detector run in flight (:meth:`Pipeline.start_detection`): the frame it runs on and
    the tracker as it was at that frame."""

    frame: Frame
    tracker: Tracker | None


@dataclass(frozen=True, slots=True)
class Step:
    """What one item produced: the decision (gaze samples only; None otherwise, or when the
    classifier failed on this sample), the selections confirmed, and the objects in force."""

    decision: Decision | None
    selections: tuple[Selection, ...] = ()
    objects: tuple[Detection, ...] = ()
    error: str | None = None


@dataclass
class _Counters:
    frames: int = 0
    detector_runs: int = 0
    errors: dict[str, int] = field(default_factory=dict)


class Pipeline:
    """Detector → duplicate merge → tracker → classifier → gesture, one item at a time.

    Parameters
    ----------
    classifier:
        anything with the :class:`Classifier` surface. If it has a ``prepare(frame, objects)``
        method (GazeEMD: the saliency of new or moved boxes), :meth:`track` calls it, so a caller
        that runs :meth:`track` in a worker thread keeps that work off the gaze path.
    confirmer:
        the gesture (:class:`Confirmer`), or None for decisions only.
    detector:
        a callable BGR image → detections, or None when boxes arrive as :class:`TrackedFrame`.
    tracker:
        gives the detector's boxes stable ids (default: a new
        :class:`~gazeintent.method.tracking.ObjectTracker` when there is a detector).
    track:
        False: no tracker at all (for boxes that already carry their ids, such as a simulator's
        ground truth); a box keeps the ``track_id`` it came with, else its list index.
    merge:
        merge nested boxes of one class before tracking (default True).
    detect_every:
        run the detector on every n-th frame only; the tracker carries the boxes in between
        (:meth:`Tracker.predict`). 1 = every frame.
    errors:
        ``"raise"`` (default): an exception of the classifier or the confirmer propagates;
        ``"count"`` (a live loop): it is counted in ``counters.errors``, the Step carries it in
        ``error`` and the loop goes on.
    """

    def __init__(
        self,
        classifier: Classifier,
        confirmer: Confirmer | None = None,
        detector: DetectFn | None = None,
        tracker: Tracker | None = None,
        *,
        track: bool = True,
        merge: bool = True,
        detect_every: int = 1,
        errors: Literal["raise", "count"] = "raise",
    ) -> None:
        if errors not in ("raise", "count"):
            raise ValueError(f"errors must be 'raise' or 'count', got {errors!r}")
        self.errors = errors
        if int(detect_every) != detect_every or detect_every < 1:
            raise ValueError(f"detect_every must be a positive integer, got {detect_every!r}")
        if not track:
            if tracker is not None:
                raise ValueError("track=False and a tracker contradict each other")
        elif tracker is None and detector is not None:
            from gazeintent.method.tracking import ObjectTracker

            tracker = ObjectTracker()
        self.classifier = classifier
        self.confirmer = confirmer
        self.detector = detector
        self.tracker = tracker
        self.merge = bool(merge)
        self.detect_every = int(detect_every)
        self.objects: tuple[Detection, ...] = ()
        self.decision: Decision | None = None
        self.counters = _Counters()
        self._pending: TrackedFrame | None = None
        self._eye: list[EyeEvent] = []
        self._prepare = getattr(classifier, "prepare", None)
        self._track_lock = threading.Lock()
        self._last_tracked: Frame | None = None

    # -- objects ----------------------------------------------------------------------------
    def track(self, frame: Frame, detections: Sequence[Detection] | None = None, *,
              detect: bool | None = None) -> TrackedFrame:
        """The objects of ``frame``: ``detections`` if given (else the detector's, or the
        tracker's prediction on frames the detector skips), merged and tracked, with the
        classifier's per-frame work done (``prepare``). ``detect`` overrides ``detect_every``
        for this frame: True runs the detector, False lets the tracker carry the boxes to the
        frame (a live worker decides by the time it has). Safe to call from one worker thread
        while another thread feeds gaze. Raises what the detector raises."""
        with self._track_lock:
            self.counters.frames += 1
            due = (self.counters.frames - 1) % self.detect_every == 0 if detect is None else detect
            if detections is None and self.detector is not None and due:
                detections = self.detect(frame)
                self.counters.detector_runs += 1
            if detections is None:
                if self.tracker is None:
                    objects = list(self.objects)
                else:
                    objects = self.tracker.predict(frame.timestamp)
            else:
                objects = self._identify(self.tracker, detections, frame.timestamp)
            if self._prepare is not None:
                self._prepare(frame, objects)
            self._last_tracked = frame
            return TrackedFrame(frame, tuple(objects))

    # -- the detector beside the tracker ----------------------------------------------------
    # A live worker tracks every frame at once (track(frame, detect=False): the tracker carries
    # the boxes) while the detector runs on an earlier frame in another thread. When it is done,
    # its boxes are applied to the tracker *as it was at that frame* and the result carried to the
    # newest tracked frame: the same tracker state as if the detector had run in line (between
    # two detector results the tracker only predicts, which is deterministic), without any frame
    # waiting for the network.

    def start_detection(self, frame: Frame) -> DetectionTicket:
        """Remember the tracker's state at ``frame`` (tracked already) for a detector run on it."""
        import copy

        with self._track_lock:
            return DetectionTicket(frame, copy.deepcopy(self.tracker))

    def detect(self, frame: Frame) -> list[Detection]:
        """The detector's boxes on ``frame`` (no tracking; any thread). Raises what it raises."""
        if self.detector is None:
            raise ValueError("this pipeline has no detector")
        return list(self.detector(frame.image))

    def finish_detection(self, ticket: DetectionTicket, detections: Sequence[Detection]) -> TrackedFrame:
        """Apply a detector result to the tracker state of its ticket's frame, carry it to the
        newest frame tracked since (that frame's objects, with ``prepare`` done) and make it
        the pipeline's tracker."""
        with self._track_lock:
            self.counters.detector_runs += 1
            frame = ticket.frame
            latest = self._last_tracked if self._last_tracked is not None else frame
            objects = self._identify(ticket.tracker, detections, frame.timestamp)
            if ticket.tracker is not None:
                if latest.timestamp > frame.timestamp:
                    objects = ticket.tracker.predict(latest.timestamp)
                self.tracker = ticket.tracker
            if self._prepare is not None:
                self._prepare(latest, objects)
            self._last_tracked = latest
            return TrackedFrame(latest, tuple(objects))

    def _identify(self, tracker: Tracker | None, detections: Sequence[Detection], t: float) -> list[Detection]:
        """``detections`` merged (nested boxes of one class) and given ids: by ``tracker``,
        updated to time ``t``, or without one in their order (ids they carry are kept)."""
        dets = list(detections)
        if self.merge:
            from gazeintent.method.tracking import merge_duplicates

            dets = merge_duplicates(dets)
        if tracker is None:
            return [d if d.track_id is not None else d.with_track(i) for i, d in enumerate(dets)]
        return tracker.update(dets, t)

    # -- the step ---------------------------------------------------------------------------
    def feed(self, item: PipelineItem) -> Step:
        """Process one item (see the module docstring). With ``errors="count"`` a failure of the
        classifier or the gesture on one item is counted and carried in ``Step.error`` instead
        of raised, so a live loop goes on. Raises TypeError for an item of another type."""
        if isinstance(item, GazeSample):
            return self._gaze(item)
        if isinstance(item, TrackedFrame):
            self._pending = item
            return Step(None, (), item.objects)
        if isinstance(item, Frame):
            if self.detector is None:
                # Without a detector, objects arrive as TrackedFrame; a bare frame changes nothing.
                return Step(None, (), self.objects)
            tracked = self.track(item)
            self._pending = tracked
            return Step(None, (), tracked.objects)
        if isinstance(item, EyeEvent):
            self._eye.append(item)
            return Step(None, self._confirm("update_eye", item), self.objects)
        raise TypeError(f"Pipeline.feed takes GazeSample, EyeEvent, Frame or TrackedFrame, got {type(item).__name__}")

    def _gaze(self, sample: GazeSample) -> Step:
        pending, self._pending = self._pending, None
        eye, self._eye = self._eye, []
        if pending is not None:
            self.objects = pending.objects
        error = None
        try:
            decision: Decision | None = self.classifier.update(
                pending.frame if pending is not None else None,
                list(pending.objects) if pending is not None else None,
                [sample],
                eye_events=eye or None,
            )
        except Exception as e:  # one bad sample must not stop a live loop
            if self.errors == "raise":
                raise
            decision, error = None, f"classifier: {e!r}"
            self._count("classifier")
        self.decision = decision
        selections: tuple[Selection, ...] = ()
        if decision is not None:
            selections += self._confirm("update_decision", decision)
        selections += self._confirm("update_gaze", sample)
        return Step(decision, selections, self.objects, error)

    def _confirm(self, method: str, arg: Decision | GazeSample | EyeEvent) -> tuple[Selection, ...]:
        if self.confirmer is None:
            return ()
        try:
            return tuple(getattr(self.confirmer, method)(arg))
        except Exception:  # a malformed eye signal must not stop the loop either
            if self.errors == "raise":
                raise
            self._count("gesture")
            return ()

    def _count(self, what: str) -> None:
        self.counters.errors[what] = self.counters.errors.get(what, 0) + 1

    @property
    def gesture_state(self) -> str | None:
        """The confirmer's state name (open / closed / reopening / too_long), if it has one."""
        state = getattr(self.confirmer, "state", None)
        return None if state is None else str(getattr(state, "value", state))

    def object(self, track_id: int) -> Detection | None:
        """The object in force with this track id, or None."""
        return next((d for d in self.objects if d.track_id == track_id), None)

