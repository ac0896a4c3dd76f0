"""How the per-frame cost of the live loop grows with the number of objects and the frame size.

For each frame size (720p, Neon's 1600×1200, 1080p) and each number of objects (1, 5, 20, 50
boxes of 200×200 px, every box moved by a pixel per frame so each frame recomputes every
hypothesis, the worst case), the stages one world frame costs at 30 fps with 200 Hz gaze, each
timed on its own (median of repeats):

* ``decode``   — JPEG decode of the frame (cv2.imdecode, quality 80, a real photograph scaled)
* ``detect``   — the default YOLOv3-tiny at 416 on the frame (independent of the object count;
  skipped when the model is not installed)
* ``track``    — merge_duplicates + ObjectTracker.update with the N boxes
* ``prepare``  — GazeEMD.prepare: saliency and hypothetic gaze of the N moved boxes
* ``gaze``     — 6.67 gaze-only GazeEMD.update calls with N objects (200 Hz / 30 fps)

and their sum against the 33.3 ms frame period. On 2 cores the live loop runs decode and gaze
on the main/receiving threads and detect/track/prepare in the detection worker, so the
real-time test is per thread: worker = detect + track + prepare ≤ 33.3 ms and loop = decode +
gaze ≤ 33.3 ms (and their sum ≤ 2 × 33.3 ms of CPU). Writes docs/img/bench_scale.png with
``--plot``.

Usage::

    python benches/bench_scale.py [--repeats 5] [--plot docs/img/bench_scale.png]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from gazeintent.method.intent import GazeEMD
from gazeintent.method.tracking import ObjectTracker, merge_duplicates
from gazeintent.method.types import Detection, Frame, GazeSample

SIZES = {"720p": (1280, 720), "1600x1200": (1600, 1200), "1080p": (1920, 1080)}
COUNTS = (1, 5, 20, 50)
PERIOD_MS = 1000.0 / 30.0
GAZE_PER_FRAME = 200.0 / 30.0


def _image(w: int, h: int) -> np.ndarray:
    from skimage import data

    img = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR)
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_LINEAR)


def _boxes(n: int, w: int, h: int, shift: int) -> list[Detection]:
    rng = np.random.default_rng(n)
    xs = rng.uniform(0, w - 200, n)
    ys = rng.uniform(0, h - 200, n)
    return [Detection(x + shift, y + shift, x + 200 + shift, y + 200 + shift, "obj", 0.9, -1, i + 1)
            for i, (x, y) in enumerate(zip(xs, ys))]


def _median_ms(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def measure(repeats: int) -> list[dict[str, float | int | str]]:
    """One row per (frame size, object count) with each stage's median ms."""
    try:
        from gazeintent.adapters.detection.models import load_default_detector

        detector = load_default_detector()
    except Exception as e:  # no model installed: the other stages are still measured
        print(f"detector not measured: {e}")
        detector = None
    rows = []
    for size_name, (w, h) in SIZES.items():
        img = _image(w, h)
        jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes()
        buf = np.frombuffer(jpeg, np.uint8)
        decode = _median_ms(lambda: cv2.imdecode(buf, cv2.IMREAD_COLOR), repeats * 3)
        decode_half = _median_ms(lambda: cv2.imdecode(buf, cv2.IMREAD_REDUCED_COLOR_2), repeats * 3)
        detect = _median_ms(lambda: detector.detect(img), repeats) if detector is not None else float("nan")
        for n in COUNTS:
            clf = GazeEMD()
            tracker = ObjectTracker()
            shift = [0]

            def prepare() -> None:
                shift[0] += 1
                clf.prepare(Frame(0.0, 0, img), _boxes(n, w, h, shift[0] % 2))

            prepare()  # warm the cache and the kernels
            boxes = _boxes(n, w, h, 0)
            t_frame = [0.0]

            def track() -> None:
                t_frame[0] += 1 / 30
                tracker.update(merge_duplicates(boxes), t_frame[0])

            clf.update(None, boxes, [GazeSample(0.0, w / 2, h / 2)])
            for i in range(40):
                clf.update(None, None, [GazeSample(i / 200, w / 2 + i % 7, h / 2)])
            k = [40]

            def gaze() -> None:
                for _ in range(20):
                    k[0] += 1
                    clf.update(None, None, [GazeSample(k[0] / 200, w / 2 + k[0] % 7, h / 2)])

            row: dict[str, float | int | str] = {
                "size": size_name, "objects": n, "decode_ms": decode, "decode_half_ms": decode_half,
                "detect_ms": detect, "track_ms": _median_ms(track, repeats * 3),
                "prepare_ms": _median_ms(prepare, repeats),
                "gaze_ms": _median_ms(gaze, repeats) / 20 * GAZE_PER_FRAME,
            }
            det = 0.0 if not np.isfinite(detect) else detect
            row["worker_ms"] = det + float(row["track_ms"]) + float(row["prepare_ms"])
            row["loop_ms"] = decode + float(row["gaze_ms"])
            row["realtime"] = "yes" if max(float(row["worker_ms"]), float(row["loop_ms"])) <= PERIOD_MS else "no"
            rows.append(row)
            print(f"{size_name:>10} {n:3d} objects: decode {decode:5.1f} (½-scale {decode_half:4.1f}) | detect {det:5.1f} | "
                  f"track {row['track_ms']:5.2f} | prepare {row['prepare_ms']:6.1f} | gaze {row['gaze_ms']:5.2f} ms "
                  f"→ worker {row['worker_ms']:6.1f} / loop {row['loop_ms']:5.1f} ms of {PERIOD_MS:.1f}: "
                  f"real-time {row['realtime']}")
    return rows


def plot(rows: list[dict[str, float | int | str]], path: Path) -> None:
    """Stacked per-frame cost per stage, one group of bars per frame size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = [("decode_ms", "JPEG decode (loop)"), ("gaze_ms", "gaze updates (loop)"), ("detect_ms", "detector (worker)"),
              ("track_ms", "tracker (worker)"), ("prepare_ms", "saliency of moved boxes (worker)")]
    fig, axes = plt.subplots(1, len(SIZES), figsize=(13, 4.2), sharey=True)
    for ax, size in zip(axes, SIZES):
        rs = [r for r in rows if r["size"] == size]
        x = np.arange(len(rs))
        for offset, group in ((-0.2, stages[:2]), (0.2, stages[2:])):
            bottom = np.zeros(len(rs))
            for key, name in group:
                vals = np.array([0.0 if not np.isfinite(float(r[key])) else float(r[key]) for r in rs])
                ax.bar(x + offset, vals, 0.38, bottom=bottom, label=name)
                bottom += vals
        ax.axhline(PERIOD_MS, color="k", ls="--", lw=1, label="frame period at 30 fps")
        ax.set_xticks(x, [str(r["objects"]) for r in rs])
        ax.set_xlabel("objects (200×200 px boxes, all moved)")
        ax.set_title(size)
    axes[0].set_ylabel("ms per world frame (left bar: loop thread, right: worker)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles[: len(stages) + 1], labels[: len(stages) + 1], loc="lower center", ncol=3, fontsize=8)
    fig.suptitle("Per-frame cost of the live loop vs objects and frame size (one frame at 30 fps, 200 Hz gaze)")
    fig.tight_layout(rect=(0, 0.12, 1, 0.95))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats per stage (median)")
    ap.add_argument("--plot", type=Path, default=None, help="write the stacked-bar plot here")
    ap.add_argument("--json", type=Path, default=None, help="write the rows as JSON here")
    ap.add_argument("--from-json", type=Path, default=None, help="plot rows written by an earlier --json run")
    a = ap.parse_args()
    rows = json.loads(a.from_json.read_text()) if a.from_json is not None else measure(a.repeats)
    if a.plot is not None:
        plot(rows, a.plot)
        print(f"wrote {a.plot}")
    if a.json is not None:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
