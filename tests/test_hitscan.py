"""HitScan: a run of consecutive in-box gaze samples selects the object."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gazeintent.method.baselines import HitScanClassifier
from gazeintent.method.types import Detection, Frame, GazeSample

CUP = Detection(100, 100, 200, 200, "cup", track_id=1)
BOTTLE = Detection(300, 100, 400, 200, "bottle", track_id=2)


def g(t: float, x: float, y: float = 150.0, c: float = 0.95) -> GazeSample:
    return GazeSample(t, x, y, c)


def test_run_length_needed_then_target() -> None:
    h = HitScanClassifier(run_length=3)
    d = h.update(None, [CUP, BOTTLE], [g(0.00, 150), g(0.01, 150)])
    assert d.target is None and d.distances == {1: math.inf, 2: math.inf}
    d = h.update(None, [CUP, BOTTLE], [g(0.02, 150)])
    assert d.target == 1 and d.label == "cup" and d.distances == {1: 0.0, 2: math.inf}
    assert d.method == "hitscan" and d.timestamp == 0.02


def test_one_sample_outside_breaks_the_run() -> None:
    h = HitScanClassifier(run_length=3)
    h.update(None, [CUP, BOTTLE], [g(0.0, 150), g(0.01, 150), g(0.02, 150)])
    d = h.update(None, [CUP, BOTTLE], [g(0.03, 250)])  # between the boxes
    assert d.target is None
    d = h.update(None, [CUP, BOTTLE], [g(0.04, 350), g(0.05, 350)])
    assert d.target is None
    d = h.update(None, [CUP, BOTTLE], [g(0.06, 350)])
    assert d.target == 2


def test_low_confidence_neither_hits_nor_breaks() -> None:
    h = HitScanClassifier(run_length=3)
    d = h.update(None, [CUP], [g(0.0, 150), g(0.01, 999, c=0.1), g(0.02, 150), g(0.03, 999, c=0.0), g(0.04, 150)])
    assert d.target == 1
    assert h.runs[1] == 3


def test_frame_timestamp_index_ids_and_vanishing_objects() -> None:
    h = HitScanClassifier(run_length=2)
    frame = Frame(timestamp=5.0, index=0, image=np.zeros((2, 2, 3), np.uint8))
    boxes = [Detection(0, 0, 10, 10, "a"), Detection(20, 0, 30, 10, "b")]  # no track ids → 0, 1
    d = h.update(frame, boxes, [g(4.9, 25, 5), g(4.95, 25, 5)])
    assert d.timestamp == 4.95 and d.target == 1 and d.label == "b"  # the newest sample's time
    d = h.update(None, boxes[:1], [g(5.0, 5, 5)])  # "b" left the scene
    assert 1 not in h.runs and d.target is None


def test_overlapping_boxes_prefer_longest_run_then_smaller_box() -> None:
    big = Detection(0, 0, 500, 500, "table", track_id=7)
    h = HitScanClassifier(run_length=2)
    d = h.update(None, [big, CUP], [g(0.0, 150), g(0.01, 150)])
    assert d.target == 1  # equal runs: the cup (smaller) wins
    d = h.update(None, [big, CUP], [g(0.02, 450), g(0.03, 450), g(0.04, 150), g(0.05, 150)])
    assert d.target == 7  # table has the longer run


def test_validation() -> None:
    with pytest.raises(ValueError):
        HitScanClassifier(run_length=0)
    h = HitScanClassifier()
    h.update(None, [CUP], [g(1.0, 150)])
    with pytest.raises(ValueError, match="backwards"):
        h.update(None, [CUP], [g(0.5, 150)])
    with pytest.raises(ValueError, match="duplicate"):
        h.update(None, [CUP, CUP], [])
    with pytest.raises(ValueError, match="GazeSample"):
        h.update(None, [CUP], [(1.0, 2.0)])  # type: ignore[list-item]
