"""The sliding window of the last k usable gaze samples (the paper's temporal window).

A sample is *usable* when its coordinates are finite, its confidence is at least
``min_confidence`` (Pupil advises 0.6), it does not fall inside a blink, and its timestamp does
not go backwards. Unusable samples are dropped and counted in :attr:`GazeWindow.dropped` by
reason — never raised: one bad sample must not stop a live loop.

Timestamps going backwards (``t`` smaller than the newest accepted timestamp; equal is allowed,
binocular streams repeat them) are **dropped** and counted under ``"out_of_order"``, with one
logged warning per window.

The window keeps only positions: the histograms built from it do not depend on sample order, so
a ring buffer (no shifting) is enough.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from gazeintent.method.types import EyeEvent, EyeEventKind, GazeSample

__all__ = ["GazeWindow"]

log = logging.getLogger(__name__)


class GazeWindow:
    """Ring buffer of the last ``k`` usable gaze positions (x, y) in frame pixels."""

    def __init__(self, k: int, min_confidence: float = 0.6) -> None:
        if k < 1:
            raise ValueError(f"window length k must be ≥ 1, got {k}")
        self.k = int(k)
        self.min_confidence = float(min_confidence)
        self._buf = np.zeros((self.k, 2), dtype=np.float64)
        self._next = 0
        self.count = 0
        self.last_timestamp = -math.inf
        self.dropped: dict[str, int] = {"nan": 0, "low_confidence": 0, "blink": 0, "out_of_order": 0}
        self._blink_onset: float | None = None  # open blink (onset seen, offset not yet)
        self._blinks: list[tuple[float, float]] = []  # recent closed blinks, to drop late samples
        self._warned_order = False

    def clear(self) -> None:
        """Empty the window (e.g. after the world changed completely)."""
        self._next = 0
        self.count = 0

    def add_eye_events(self, events: Iterable[EyeEvent]) -> None:
        """Feed blink onsets/offsets; samples inside a blink are then dropped."""
        for ev in events:
            if ev.kind == EyeEventKind.BLINK_ONSET:
                self._blink_onset = ev.timestamp
            elif ev.kind == EyeEventKind.BLINK_OFFSET:
                start = self._blink_onset if self._blink_onset is not None else ev.timestamp
                self._blinks.append((start, ev.timestamp))
                del self._blinks[:-8]
                self._blink_onset = None

    def _in_blink(self, t: float) -> bool:
        if self._blink_onset is not None and t >= self._blink_onset:
            return True
        for a, b in self._blinks:
            if a <= t <= b:
                return True
        return False

    def push(self, samples: Iterable[GazeSample], blinking: bool = False) -> int:
        """Add new samples (oldest first); returns how many were accepted.

        ``blinking=True`` says the eyes are closed for all of these samples (a caller that has
        an eyelid signal rather than blink events).
        """
        accepted = 0
        buf = self._buf
        k = self.k
        min_c = self.min_confidence
        has_blinks = self._blink_onset is not None or bool(self._blinks)
        for s in samples:
            t, x, y = s.timestamp, s.x, s.y
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(t)):
                self.dropped["nan"] += 1
                continue
            if t < self.last_timestamp:
                self.dropped["out_of_order"] += 1
                if not self._warned_order:
                    self._warned_order = True
                    log.warning(
                        "gaze timestamp went backwards (%.6f after %.6f); such samples are dropped",
                        t,
                        self.last_timestamp,
                    )
                continue
            self.last_timestamp = t
            if s.confidence < min_c:
                self.dropped["low_confidence"] += 1
                continue
            if blinking or (has_blinks and self._in_blink(t)):
                self.dropped["blink"] += 1
                continue
            i = self._next
            buf[i, 0] = x
            buf[i, 1] = y
            self._next = i + 1 if i + 1 < k else 0
            if self.count < k:
                self.count += 1
            accepted += 1
        return accepted

    def points(self) -> npt.NDArray[np.float64]:
        """The usable positions in the window, (n, 2) with n ≤ k (order not meaningful)."""
        return self._buf[: self.count] if self.count < self.k else self._buf
