"""Helpers the per-frame baselines share: object ids, the gaze argument, point-in-box lookup."""

from __future__ import annotations

import math
from collections.abc import Sequence

from gazeintent.method.types import Detection, Frame, GazeSample

__all__ = ["GazeInput", "track_ids", "as_samples", "box_containing", "label_of", "ObjectsInForce"]

GazeInput = GazeSample | Sequence[GazeSample] | None


def track_ids(detections: Sequence[Detection]) -> list[int]:
    """The id of each detection: its ``track_id``, or its list index when that is None.

    Raises ValueError when two detections end up with the same id.
    """
    ids = [d.track_id if d.track_id is not None else i for i, d in enumerate(detections)]
    if len(set(ids)) != len(ids):
        raise ValueError(f"detections carry duplicate ids {ids} (track_id, or list index when None)")
    return ids


def as_samples(gaze: GazeInput) -> list[GazeSample]:
    """Normalise the ``gaze`` argument to a list of samples (checks the element type)."""
    if gaze is None:
        return []
    if isinstance(gaze, GazeSample):
        return [gaze]
    out = list(gaze)
    for g in out:
        if not isinstance(g, GazeSample):
            raise ValueError(f"gaze must hold GazeSample objects, got {type(g).__name__}")
    return out


def box_containing(x: float, y: float, detections: Sequence[Detection], ids: Sequence[int]) -> int | None:
    """The id of the box containing (x, y); the smallest such box when boxes overlap, else None."""
    best: tuple[float, int] | None = None
    for d, tid in zip(detections, ids):
        if d.contains(x, y) and (best is None or d.area < best[0]):
            best = (d.area, tid)
    return None if best is None else best[1]


def label_of(target: int | None, detections: Sequence[Detection], ids: Sequence[int]) -> str | None:
    """The class label of the detection named ``target`` (None for no target)."""
    if target is None:
        return None
    return next(d.label for d, tid in zip(detections, ids) if tid == target)


class ObjectsInForce:
    """The pipeline's calling convention shared by the baselines: ``detections=None`` keeps the
    previous call's objects, and a decision is stamped with the newest gaze sample's time (else
    the frame's, else the previous time), so decisions stay in time order even when a frame's
    boxes arrive after later gaze samples."""

    def __init__(self) -> None:
        self.detections: list[Detection] = []
        self.ids: list[int] = []
        self.last_t = -math.inf

    def take(self, detections: Sequence[Detection] | None, gaze: GazeInput) -> list[GazeSample]:
        """Adopt ``detections`` (unless None) and return the new gaze samples as a list."""
        if detections is not None:
            self.detections = list(detections)
            self.ids = track_ids(self.detections)
        return as_samples(gaze)

    def stamp(self, frame: Frame | None, samples: Sequence[GazeSample]) -> float:
        """The decision time for this call."""
        if samples:
            self.last_t = max(self.last_t, samples[-1].timestamp)
        elif frame is not None:
            self.last_t = max(self.last_t, frame.timestamp)
        return self.last_t
