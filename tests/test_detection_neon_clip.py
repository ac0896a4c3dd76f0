"""YOLOv3-tiny on the real Neon scene clip reproduces tests/data/neon_phone_boxes.csv (written with
YOLOv3-tiny when it was the default detector; the default YOLOv4-tiny finds the phone in every
frame, tests/test_detection_tracking.py)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from gazeintent.adapters.detection import box_iou_matrix, load_default_detector
from gazeintent.adapters.detection.models import default_model_path

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("GAZEINTENT_DATA", REPO.parent / "shared" / "data"))
VIDEO = DATA / "neon_scene_phone_clip" / "raw" / "Neon Scene Camera v1 ps1.mp4"
CSV = REPO / "tests" / "data" / "neon_phone_boxes.csv"


def _rows() -> dict[int, list[list[float]]]:
    out: dict[int, list[list[float]]] = {}
    with CSV.open() as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    for r in csv.DictReader(lines):
        out.setdefault(int(r["frame"]), []).append([float(r[k]) for k in ("x0", "y0", "x1", "y1", "score")])
    return out


def test_phone_boxes_csv_is_reproduced() -> None:
    if not VIDEO.is_file():
        pytest.skip(f"{VIDEO} not found: ../shared/data not present")
    if not default_model_path(416, "yolov3-tiny").is_file():
        pytest.skip("YOLOv3-tiny absent: run 'gazeintent fetch-model --model yolov3-tiny'")
    det = load_default_detector(classes=["cell phone"], input_size=416, model="yolov3-tiny")
    expected = _rows()
    check = {0, 20, 60, 100, 125, 143}
    cap = cv2.VideoCapture(str(VIDEO))
    seen = 0
    for i in range(144):
        ok, frame = cap.read()
        assert ok, f"frame {i} unreadable"
        if i not in check:
            continue
        seen += 1
        got = det.detect(frame)
        exp = expected.get(i, [])
        assert len(got) == len(exp), f"frame {i}: {len(got)} phones vs {len(exp)} in the CSV"
        for g, e in zip(got, exp):
            iou = box_iou_matrix(np.array([[g.x0, g.y0, g.x1, g.y1]]), np.array([e[:4]]))[0, 0]
            assert iou > 0.99 and abs(g.score - e[4]) < 0.01
            # the phone is held in the lower middle of the 1600×1200 scene image
            cx, cy = g.center
            assert 500 < cx < 1100 and 600 < cy < 1200
    cap.release()
    assert seen == len(check)


def test_csv_covers_the_clip() -> None:
    rows = _rows()
    assert min(rows) >= 0 and max(rows) <= 143
    assert 0.4 * 144 < len(rows) < 144  # phone found in many, not all, frames (see docs/benchmarks.md)
