#!/usr/bin/env python3
"""Run the default detector on the real Neon scene clip; write our phone boxes and a picture.

Outputs (both are *our detector's* output, not third-party data):

* ``tests/data/neon_phone_boxes.csv`` — per frame every "cell phone" box: frame index, x0, y0,
  x1, y1 (scene-camera pixels, 1600×1200), score (the detector's raw boxes, untracked). Frames without a
  phone have no row. The intention-pipeline evaluation on the real clip reads it.
* ``docs/img/detector_neon_clip.png`` — four frames with all boxes drawn, side by side.

Usage: ``python scripts/detector_neon_clip.py [--model yolov3-tiny] [--input-size 416] [--score 0.25]``
(the committed CSV and picture were made with YOLOv3-tiny, the default detector then: ``--model
yolov3-tiny`` reproduces them; tests/test_detection_neon_clip.py checks it)
(needs ``gazeintent fetch-model`` and ``../shared/data/neon_scene_phone_clip``).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from gazeintent.adapters.detection import MODELS, load_default_detector
from gazeintent.apps.detect import draw_detections

REPO = Path(__file__).resolve().parents[1]


def clip_path() -> Path:
    """The Neon scene video in the shared data folder (``$GAZEINTENT_DATA`` overrides)."""
    root = Path(os.environ.get("GAZEINTENT_DATA", REPO.parent / "shared" / "data"))
    return root / "neon_scene_phone_clip" / "raw" / "Neon Scene Camera v1 ps1.mp4"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=tuple(MODELS), default="yolov3-tiny",
                    help="detector model (default yolov3-tiny: the one the committed CSV was made with)")
    ap.add_argument("--input-size", type=int, default=416)
    ap.add_argument("--score", type=float, default=0.25)
    ap.add_argument("--frames", type=int, nargs="+", default=[2, 20, 60, 125], help="frames shown in the picture")
    ap.add_argument("--csv", type=Path, default=REPO / "tests" / "data" / "neon_phone_boxes.csv")
    ap.add_argument("--png", type=Path, default=REPO / "docs" / "img" / "detector_neon_clip.png")
    a = ap.parse_args()
    video = clip_path()
    if not video.is_file():
        print(f"error: {video} not found (../shared/data not present?)", file=sys.stderr)
        return 2
    det = load_default_detector(input_size=a.input_size, score_threshold=a.score, model=a.model)
    cap = cv2.VideoCapture(str(video))
    n_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    rows, shown = [], {}
    frames_with_phone = 0
    for i in tqdm(range(n_frames), desc="neon clip", unit="frame"):
        ok, frame = cap.read()
        if not ok:
            break
        dets = det.detect(frame)
        phones = [d for d in dets if d.label == "cell phone"]
        frames_with_phone += bool(phones)
        rows += [[i, f"{d.x0:.1f}", f"{d.y0:.1f}", f"{d.x1:.1f}", f"{d.y1:.1f}", f"{d.score:.4f}"] for d in phones]
        if i in a.frames:
            img = draw_detections(frame, dets, thickness=7)
            cv2.rectangle(img, (0, 0), (420, 110), (0, 0, 0), -1)
            cv2.putText(img, f"frame {i}", (20, 85), cv2.FONT_HERSHEY_SIMPLEX, 2.8, (255, 255, 255), 6, cv2.LINE_AA)
            shown[i] = cv2.resize(img, (360, 270), interpolation=cv2.INTER_AREA)
    cap.release()
    a.csv.parent.mkdir(parents=True, exist_ok=True)
    with a.csv.open("w", newline="") as f:
        w = csv.writer(f)
        f.write(f"# gazeintent {MODELS[a.model].title} COCO @ {a.input_size}, score > {a.score}, class-wise NMS 0.45; "
                f"'cell phone' boxes on '{video.name}' (1600x1200 px); written by scripts/detector_neon_clip.py\n")
        w.writerow(["frame", "x0", "y0", "x1", "y1", "score"])
        w.writerows(rows)
    a.png.parent.mkdir(parents=True, exist_ok=True)
    tiles = [shown[k] for k in sorted(shown)]
    tiles += [np.zeros_like(tiles[0])] * (len(tiles) % 2)
    montage = np.concatenate([np.concatenate(tiles[r : r + 2], axis=1) for r in range(0, len(tiles), 2)], axis=0)
    # A 128-colour palette keeps the committed PNG small (< 300 KB).
    from PIL import Image

    Image.fromarray(montage[:, :, ::-1]).quantize(colors=128, dither=Image.Dither.NONE).save(a.png, optimize=True)
    tracks = sorted({r[6] for r in rows})
    print(f"{frames_with_phone}/{n_frames} frames with a 'cell phone' ({len(rows)} boxes, track ids {tracks}); "
          f"wrote {a.csv} and {a.png} ({a.png.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
