"""Plain data types shared by every part of gazeintent.

Coordinates are frame pixels with the origin at the top-left corner of the world image
(x to the right, y down); times are seconds on the eye tracker's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

__all__ = [
    "Detection",
    "GazeSample",
    "EyeEventKind",
    "EyeEvent",
    "Frame",
    "Decision",
    "Selection",
]


@dataclass(frozen=True, slots=True)
class Detection:
    """One detected object: an axis-aligned box in frame pixels plus its class.

    ``track_id`` is set by the tracker (``gazeintent.method.tracking``) and stays the same
    for one physical object across frames; caches and decisions refer to it. ``unseen_s``, also
    the tracker's: seconds since a detector box last matched the object (0 for a box the
    detector has just reported; a lost track is held, and reported, where it was last seen).
    """

    x0: float
    y0: float
    x1: float
    y1: float
    label: str
    score: float = 1.0
    class_id: int = -1
    track_id: int | None = None
    unseen_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "x1", "y1", "score"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"Detection.{name} must be finite, got {v!r}")
        if not (math.isfinite(self.unseen_s) and self.unseen_s >= 0.0):
            raise ValueError(f"Detection.unseen_s must be a finite number of seconds ≥ 0, got {self.unseen_s!r}")

    @property
    def width(self) -> float:
        """Box width in pixels (may be ≤ 0 for a degenerate box)."""
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        """Box height in pixels (may be ≤ 0 for a degenerate box)."""
        return self.y1 - self.y0

    @property
    def center(self) -> tuple[float, float]:
        """Box centre (x, y) — the paper's p(x, y)."""
        return ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)

    @property
    def area(self) -> float:
        """Box area in square pixels, 0 for an empty box."""
        return max(self.width, 0.0) * max(self.height, 0.0)

    def contains(self, x: float, y: float) -> bool:
        """Whether the point (x, y) lies inside the box (edges included)."""
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    def with_track(self, track_id: int) -> Detection:
        """A copy carrying ``track_id``."""
        return replace(self, track_id=track_id)


@dataclass(frozen=True, slots=True)
class GazeSample:
    """One gaze estimate in frame pixels; ``confidence`` in [0, 1] (Pupil's pupil confidence)."""

    timestamp: float
    x: float
    y: float
    confidence: float = 1.0


class EyeEventKind(str, Enum):
    """What an :class:`EyeEvent` reports."""

    BLINK_ONSET = "blink_onset"  # eyes started closing (Pupil "blinks" onset, Neon blink start)
    BLINK_OFFSET = "blink_offset"  # eyes reopened
    APERTURE = "aperture"  # eyelid aperture in mm (Neon); value is the aperture


@dataclass(frozen=True, slots=True)
class EyeEvent:
    """Open/closed evidence that is not a gaze sample: blink onsets/offsets or eyelid aperture."""

    timestamp: float
    kind: EyeEventKind
    value: float = 1.0  # event confidence, or the aperture in mm for APERTURE


@dataclass(frozen=True, slots=True)
class Frame:
    """A world-camera image (BGR uint8, H×W×3) with its timestamp and index."""

    timestamp: float
    index: int
    image: np.ndarray = field(repr=False)


@dataclass(frozen=True, slots=True)
class Decision:
    """What the person looks at, at ``timestamp``: a track id, or None for "nothing".

    ``distances`` maps each object's track id to its dissimilarity (EMD, KL, …) or, for
    baselines without a distance, to 0.0 (inside) / inf (outside).
    """

    timestamp: float
    target: int | None
    distances: dict[int, float]
    method: str
    label: str | None = None


@dataclass(frozen=True, slots=True)
class Selection:
    """A confirmed choice: the object attended before an eye-closure gesture."""

    timestamp: float
    track_id: int
    label: str
    confidence: float
    closure_start: float
    closure_end: float
