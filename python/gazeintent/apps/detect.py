"""``gazeintent detect``: run the detector on images or videos, print / draw / save the boxes."""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gazeintent.apps.cli_args import (
    existing_file,
    float_range,
    keyword_or_existing_file,
    output_dir,
    output_file,
    yolo_input_size,
)
from gazeintent.method.types import Detection

__all__ = ["add_arguments", "main", "draw_detections", "iter_frames"]

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v"}


def draw_detections(bgr: np.ndarray, detections: list[Detection], thickness: int = 2) -> np.ndarray:
    """A copy of ``bgr`` with each detection's box and "label score [#track]" drawn on it."""
    import cv2

    out = bgr.copy()
    scale = max(0.5, min(out.shape[:2]) / 700)
    for d in detections:
        # A fixed colour per class so that the same class looks the same across frames.
        rng = np.random.default_rng(d.class_id + 1000)
        colour = tuple(int(c) for c in rng.integers(64, 256, 3))
        p0, p1 = (int(round(d.x0)), int(round(d.y0))), (int(round(d.x1)), int(round(d.y1)))
        cv2.rectangle(out, p0, p1, colour, max(1, int(thickness * scale)))
        text = f"{d.label} {d.score:.2f}" + (f" #{d.track_id}" if d.track_id is not None else "")
        (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, max(1, int(scale)))
        y = max(p0[1], th + base + 2)
        cv2.rectangle(out, (p0[0], y - th - base - 2), (p0[0] + tw + 2, y), colour, -1)
        cv2.putText(out, text, (p0[0] + 1, y - base), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (0, 0, 0), max(1, int(scale)),
                    cv2.LINE_AA)
    return out


def iter_frames(path: Path) -> Iterator[tuple[int, np.ndarray]]:
    """(index, BGR frame) of an image file (one frame) or of every frame of a video file."""
    import cv2

    if not path.exists():
        raise FileNotFoundError(f"input not found: {path}")
    if path.suffix.lower() in VIDEO_SUFFIXES:
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise ValueError(f"cannot open video {path}")
        try:
            i = 0
            while True:
                ok, frame = cap.read()
                if not ok:
                    break
                yield i, frame
                i += 1
        finally:
            cap.release()
        return
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"cannot read image {path} (not an image file?)")
    yield 0, img


def _frames_and_rate(path: Path) -> tuple[int | None, float | None]:
    """An input's frame count (1 for an image) and frames per second (None for an image), each
    None when the video does not say."""
    import cv2

    if path.suffix.lower() not in VIDEO_SUFFIXES:
        return 1, None
    cap = cv2.VideoCapture(str(path))
    n, fps = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), float(cap.get(cv2.CAP_PROP_FPS))
    cap.release()
    return (n if n > 0 else None), (fps if math.isfinite(fps) and fps > 0 else None)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent detect``."""
    parser.description = (
        "Run the YOLO detector on image or video files. Prints one line per detection; --draw writes annotated "
        "images, --csv a table (file, frame, label, class_id, score, x0, y0, x1, y1, track_id, unseen_s: with --track, the "
        "seconds since the tracker last matched a box to a held object, by the video's frame rate). Uses the default "
        "model (run 'gazeintent fetch-model' once) unless --model is given."
    )
    parser.add_argument("inputs", nargs="+", type=existing_file, help="image files (png/jpg/…) or videos (mp4/avi/…)")
    from gazeintent.adapters.detection.models import DEFAULT_MODEL, MODELS

    parser.add_argument("--model", type=keyword_or_existing_file(*MODELS), default=None,
                        help=f"{' or '.join(MODELS)} (cached by 'gazeintent fetch-model --model NAME') or an ONNX "
                             f"file (default: the cached {DEFAULT_MODEL} COCO)")
    parser.add_argument("--kind", default="auto", choices=["auto", "yolov2", "darknet_yolo", "yolov5", "yolov8"],
                        help="output layout of --model (default: from its metadata / output shapes)")
    parser.add_argument("--input-size", type=yolo_input_size, default=None,
                        help="network input size, a multiple of 32 (default model: 416)")
    parser.add_argument("--backend", default="auto", choices=["auto", "onnxruntime", "opencv"], help="inference backend")
    parser.add_argument("--classes", default=None, help="comma-separated class names or ids to keep, e.g. 'cup,bottle,scissors'")
    parser.add_argument("--score", type=float_range(0.0, 1.0), default=0.25,
                        help="score threshold (objectness × class probability)")
    parser.add_argument("--nms", type=float_range(0.0, 1.0), default=0.45, help="NMS IoU threshold (within a class)")
    parser.add_argument("--track", action="store_true",
                        help="track objects across the frames of a video (one id per object; an object is shown once "
                             "two frames confirmed it)")
    parser.add_argument("--draw", type=output_dir, default=None, help="folder to write annotated frames into")
    parser.add_argument("--csv", type=output_file, default=None, help="write every detection to this CSV file")


def _parse_classes(spec: str | None) -> list[str | int] | None:
    if spec is None:
        return None
    return [int(s) if s.strip().isdigit() else s.strip() for s in spec.split(",") if s.strip()]


def main(args: argparse.Namespace) -> int:
    """Run ``gazeintent detect``."""
    import cv2
    from tqdm import tqdm

    from gazeintent.adapters.detection.models import ModelUnavailableError, load_detector
    from gazeintent.method.tracking import ObjectTracker, merge_duplicates

    kw = dict(score_threshold=args.score, nms_threshold=args.nms, classes=_parse_classes(args.classes), backend=args.backend)
    try:
        det = load_detector(args.model, input_size=args.input_size, kind=args.kind, **kw)
    except (ModelUnavailableError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    writer = None
    csv_file = None
    if args.csv is not None:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        csv_file = args.csv.open("w", newline="")
        writer = csv.writer(csv_file)
        writer.writerow(["file", "frame", "label", "class_id", "score", "x0", "y0", "x1", "y1", "track_id", "unseen_s"])
    if args.draw is not None:
        args.draw.mkdir(parents=True, exist_ok=True)
    try:
        for path in args.inputs:
            tracker = ObjectTracker() if args.track else None
            total, fps = _frames_and_rate(path)
            found = 0
            try:
                frames = iter_frames(path)
                for i, frame in tqdm(frames, total=total, desc=path.name, unit="frame", disable=None, leave=False):
                    dets = det.detect(frame)
                    if tracker is not None:  # as the pipeline does: nested duplicates merged, then tracked
                        dets = tracker.update(merge_duplicates(dets), None if fps is None else i / fps)
                    found += len(dets)
                    for d in dets:
                        tid = "" if d.track_id is None else d.track_id
                        unseen = "" if tracker is None else f"{d.unseen_s:.3f}"
                        tqdm.write(f"{path}:{i} {d.label} {d.score:.3f} [{d.x0:.0f},{d.y0:.0f},{d.x1:.0f},{d.y1:.0f}]"
                                   + (f" #{tid}" if tid != "" else "")
                                   + (f" unseen {d.unseen_s:.2f}s" if d.unseen_s > 0 else ""))
                        if writer is not None:
                            writer.writerow([str(path), i, d.label, d.class_id, f"{d.score:.4f}", f"{d.x0:.1f}", f"{d.y0:.1f}",
                                             f"{d.x1:.1f}", f"{d.y1:.1f}", tid, unseen])
                    if args.draw is not None:
                        name = f"{path.stem}_{i:05d}.jpg" if path.suffix.lower() in VIDEO_SUFFIXES else f"{path.stem}.jpg"
                        cv2.imwrite(str(args.draw / name), draw_detections(frame, dets))
            except (FileNotFoundError, ValueError) as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            if not found:
                print(f"{path}: no objects found (score >= {args.score:g}"
                      + (f", classes {args.classes}" if args.classes else "") + ")")
    finally:
        if csv_file is not None:
            csv_file.close()
    return 0
