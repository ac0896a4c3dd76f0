"""GazeEMD on the real Neon clip ``../shared/data/neon_scene_phone_clip``.

The scene video (1600×1200, 144 frames) is decoded with OpenCV, the 200 Hz gaze read from
``gaze.csv`` (scene pixels; samples with ``worn`` ≠ 255 get confidence 0), and the phone's box
per frame taken from, in this order:

1. ``tests/data/neon_phone_boxes.csv`` — our detector's boxes (written by the detection part),
2. ``tests/data/neon_phone_boxes_hand.csv`` — boxes drawn by hand on 7 frames and linearly
   interpolated (committed; no third-party data).

With several phone boxes in a frame the best-scored one is used; frames without a box keep the
previous frame's box (as a tracker holding its track would).

The clip's README says the wearer looks at the phone during frames ~0–70 and ~120–144 and at the
trees above it in between; :func:`evaluate` reports the agreement of the per-sample decision with
that description (note: the gaze starts 1.06 s ≈ frame 32 after the first video frame, so the
first observation period is frames 32–70) and plots docs/img/realclip_timeline.png-style timelines.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from gazeintent.data_paths import shared_data_dir
from gazeintent.intent import GazeEMD
from gazeintent.pipeline import Pipeline, TrackedFrame
from gazeintent.types import Detection, Frame, GazeSample

__all__ = ["CLIP", "load_boxes", "evaluate", "README_ON_FRAMES"]

CLIP = "neon_scene_phone_clip"
VIDEO = "raw/Neon Scene Camera v1 ps1.mp4"
# The README's description: on the phone in these frame ranges, off it otherwise.
README_ON_FRAMES = ((0, 70), (120, 144))
REPO = Path(__file__).resolve().parents[2]


BOX_FILES = {
    "detector": ("neon_phone_boxes.csv", "detector (tests/data/neon_phone_boxes.csv)"),
    "hand": ("neon_phone_boxes_hand.csv", "hand-drawn keyframes (tests/data/neon_phone_boxes_hand.csv)"),
}


def load_boxes(which: str = "auto") -> tuple[dict[int, tuple[float, float, float, float]], str]:
    """Per-frame phone boxes and where they came from: ``"detector"``, ``"hand"`` or
    ``"auto"`` (detector if present, else hand; see module docstring)."""
    order = ["detector", "hand"] if which == "auto" else [which]
    for name, source in (BOX_FILES[w] for w in order):
        path = REPO / "tests" / "data" / name
        if not path.exists():
            continue
        with path.open() as fh:
            rows = csv.DictReader(line for line in fh if not line.startswith("#"))
            out: dict[int, tuple[float, float, float, float]] = {}
            scores: dict[int, float] = {}
            for r in rows:
                keys = {k.strip().lower(): v for k, v in r.items() if k}
                label = keys.get("label", "cell phone")
                if label not in ("cell phone", "phone", ""):
                    continue
                fi = int(keys.get("frame_index", keys.get("frame", -1)))
                box = tuple(float(keys[c]) for c in ("x0", "y0", "x1", "y1"))
                score = float(keys.get("score") or 1.0)
                # Several phone boxes in one frame (the detector's two heads): keep the best.
                if fi not in out or score > scores[fi]:
                    out[fi] = box  # type: ignore[assignment]
                    scores[fi] = score
        if out:
            return out, source
    raise FileNotFoundError("no phone boxes: tests/data/neon_phone_boxes.csv or neon_phone_boxes_hand.csv")


def _frames(video: Path) -> list[np.ndarray]:
    import cv2

    cap = cv2.VideoCapture(str(video))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    cap.release()
    return frames


def readme_on(frame_index: int) -> bool:
    """The README's "looking at the phone" description for a frame."""
    return any(a <= frame_index <= b for a, b in README_ON_FRAMES)


def evaluate(out: Path | None = None, progress: bool = True, classifier: GazeEMD | None = None, boxes: str = "auto") -> dict[str, Any]:
    """Run GazeEMD over the clip; returns agreement figures (or ``{"skipped": reason}``) and
    writes ``out/realclip_timeline.png`` when ``out`` is given."""
    root = shared_data_dir()
    if root is None or not (root / CLIP).is_dir():
        return {"skipped": f"{CLIP} not present in ../shared/data (or $GAZEINTENT_SHARED_DATA)"}
    d = root / CLIP
    which = boxes
    boxes, source = load_boxes(which)
    frames = _frames(d / VIDEO)
    with (d / "scene_frame_timestamps.csv").open() as fh:
        ft = np.array([int(r["timestamp_ns"]) for r in csv.DictReader(fh)], dtype=np.int64)
    with (d / "gaze.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    gt = np.array([int(r["timestamp_ns"]) for r in rows], dtype=np.int64)
    gx = np.array([float(r["gaze_x_px"]) for r in rows])
    gy = np.array([float(r["gaze_y_px"]) for r in rows])
    worn = np.array([int(r["worn"]) for r in rows])
    t0 = ft[0]
    clf = classifier or GazeEMD()
    n = len(gt)
    frame_of = np.clip(np.searchsorted(ft, gt, side="right") - 1, 0, len(frames) - 1)
    dist = np.full(n, math.inf)
    on = np.zeros(n, bool)
    inside = np.zeros(n, bool)
    pipe = Pipeline(clf)  # the same per-sample step as the live loop
    last_f = -1
    for i in tqdm(range(n), desc="real Neon clip", disable=not progress, unit="sample"):
        f = int(frame_of[i])
        if f != last_f and f in boxes:
            det = Detection(*boxes[f], label="cell phone", score=1.0, class_id=67, track_id=1)
            pipe.feed(TrackedFrame(Frame((ft[f] - t0) * 1e-9, f, frames[f]), (det,)))
            last_f = f
        s = GazeSample((gt[i] - t0) * 1e-9, float(gx[i]), float(gy[i]), 1.0 if worn[i] == 255 else 0.0)
        dec = pipe.feed(s).decision
        assert dec is not None
        dist[i] = dec.distances.get(1, math.inf)
        on[i] = dec.target == 1
        b = boxes.get(f)
        inside[i] = b is not None and b[0] <= gx[i] <= b[2] and b[1] <= gy[i] <= b[3]
    ref = np.array([readme_on(int(f)) for f in frame_of])
    agreement = float(np.mean(on == ref))
    inside_agreement = float(np.mean(inside == ref))
    result: dict[str, Any] = {
        "boxes_source": source,
        "samples": int(n),
        "frames_with_gaze": [int(frame_of[0]), int(frame_of[-1])],
        "agreement": agreement,
        "agreement_gaze_inside_box": inside_agreement,
        "on_fraction_readme": float(ref.mean()),
        "on_fraction_emd": float(on.mean()),
        "per_period": {
            name: float(np.mean(on[m] == ref[m])) if m.any() else math.nan
            for name, m in (("on_1", ref & (frame_of <= 70)), ("off", ~ref), ("on_2", ref & (frame_of >= 120)))
        },
        "threshold": clf.threshold,
        # Not used to choose anything: how the agreement would change with the threshold.
        "agreement_by_threshold": {f"{th:g}": float(np.mean((dist <= th) == ref)) for th in (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5)},
        # Agreement with "gaze inside the phone's box" as the reference instead of the README.
        "agreement_with_inside_box": float(np.mean(on == inside)),
        "median_distance_gaze_inside_box": float(np.median(dist[inside & np.isfinite(dist)])) if (inside & np.isfinite(dist)).any() else math.nan,
        "median_distance_gaze_outside_box": float(np.median(dist[~inside & np.isfinite(dist)])) if (~inside & np.isfinite(dist)).any() else math.nan,
    }
    if out is not None:
        from gazeintent import plots

        t = (gt - t0) * 1e-9
        plots.timeline(
            t,
            {"EMD to phone": np.where(np.isfinite(dist), dist, np.nan)},
            {"README: on phone": ref, "gaze inside box": inside, "GazeEMD: phone": on},
            Path(out) / ("realclip_timeline.png" if which == "auto" else f"realclip_timeline_{which}.png"),
            title=f"Neon clip: GazeEMD decision vs the README's description (agreement {100 * agreement:.1f} %; boxes: {source.split(' (')[0]})",
            threshold=clf.threshold,
        )
        result["plot"] = str(Path(out) / ("realclip_timeline.png" if which == "auto" else f"realclip_timeline_{which}.png"))
    return result
