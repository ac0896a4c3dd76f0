"""Event analysis of the "Observing Objects" experiment (paper, Section IV-C, Table I).

One *event* is one gaze sample (200 Hz) of an observation period — the ground truth says the
person attends the object — that is not part of a blink (the paper leaves blinks out). For each
such sample a method's prediction is classified, in this order:

``correct``
    the method predicts the observed object;
``deletion_saccade``
    otherwise, if the sample lies inside a saccade (simulator ground truth);
``deletion_bbox`` (deletion by gaze intention error)
    otherwise, if the measured gaze lies outside the object's box of that frame (the detector's
    jittered box) — calibration offset, drift, glasses shift, fixational noise or box jitter put
    it there;
``deletion_algo``
    otherwise: the gaze is inside the box, not in a saccade, and the method still missed it.

For the fixation baseline the paper notes that "deletion by algorithm doesn't apply" — a fixation
inside the box is always accepted — and counts such misses with the gaze-intention errors. We
report both: ``deletion_algo`` separately in results.json, and, in the Table-I view
(:func:`table_i`), fixation's ``deletion_algo`` merged into ``deletion_bbox`` with algo shown as
n/a, exactly as the paper does. (For fixation these misses are mostly the detector's onset delay:
a fixation is confirmed only after its first 80 ms.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["EventCounts", "classify_events", "table_i", "CATEGORIES"]

CATEGORIES = ("correct", "deletion_algo", "deletion_bbox", "deletion_saccade")


@dataclass(slots=True)
class EventCounts:
    """Counts of the four categories (see module docstring)."""

    correct: int = 0
    deletion_algo: int = 0
    deletion_bbox: int = 0
    deletion_saccade: int = 0

    @property
    def total(self) -> int:
        """All events counted."""
        return self.correct + self.deletion_algo + self.deletion_bbox + self.deletion_saccade

    def __iadd__(self, other: EventCounts) -> EventCounts:
        for c in CATEGORIES:
            setattr(self, c, getattr(self, c) + getattr(other, c))
        return self

    def as_dict(self) -> dict[str, int]:
        """Plain counts (with the total)."""
        return {c: int(getattr(self, c)) for c in CATEGORIES} | {"total": self.total}

    def percentages(self) -> dict[str, float]:
        """Each category as % of all events."""
        t = max(self.total, 1)
        return {c: 100.0 * getattr(self, c) / t for c in CATEGORIES}


def classify_events(
    observed: npt.NDArray[np.bool_],
    hit: npt.NDArray[np.bool_],
    saccade: npt.NDArray[np.bool_],
    inside_box: npt.NDArray[np.bool_],
) -> EventCounts:
    """Count the categories over the samples where ``observed`` is True.

    ``observed``: ground truth says the object is attended and the sample is not a blink;
    ``hit``: the method predicted that object; ``saccade``: the sample is in a saccade;
    ``inside_box``: the measured gaze is inside the object's (frame) box.
    """
    o = np.asarray(observed, bool)
    h = np.asarray(hit, bool) & o
    miss = o & ~h
    sac = miss & np.asarray(saccade, bool)
    rest = miss & ~sac
    out_box = rest & ~np.asarray(inside_box, bool)
    algo = rest & ~out_box
    return EventCounts(int(h.sum()), int(algo.sum()), int(out_box.sum()), int(sac.sum()))


def table_i(counts: EventCounts, merge_algo_into_bbox: bool) -> dict[str, float | None]:
    """The Table-I percentages; with ``merge_algo_into_bbox`` (fixation) algo is None (n/a) and
    its share is added to the bbox column, as in the paper."""
    p = counts.percentages()
    if merge_algo_into_bbox:
        return {
            "correct": p["correct"],
            "deletion_algo": None,
            "deletion_bbox": p["deletion_bbox"] + p["deletion_algo"],
            "deletion_saccade": p["deletion_saccade"],
        }
    return dict(p)
