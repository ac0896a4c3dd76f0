#!/usr/bin/env python3
"""Detector timing: a converted model (default: the default detector, YOLOv4-tiny) on onnxruntime
vs OpenCV 5 DNN, at 320 and 416; then the default model against every other model of MODELS (YOLOv3-tiny, the
earlier default) on onnxruntime, calls interleaved, with the ratio.

Both backends run the same ONNX file in the same process, one after the other, on the same
images (scikit-image's coffee photo 600×400 and, if ../shared/data is present, a 1600×1200 Neon
scene frame). Reported per image: the median (and minimum) wall time of the network alone (``infer`` on the
prepared blob) and of the whole ``detect`` call (letterbox + network + decoding + NMS), and the
ratio OpenCV / onnxruntime. The two backends' calls are interleaved so that both see the same
load of a shared machine. Run: ``python benches/bench_detector.py [--repeats 30] [--model yolov3-tiny]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import onnxruntime
import skimage.data
from tqdm import tqdm

from gazeintent.adapters.detection import YoloOnnx, letterbox
from gazeintent.adapters.detection.models import DEFAULT_MODEL, MODELS, ensure_default_model

REPO = Path(__file__).resolve().parents[1]


def _interleaved_ms(fns: dict[str, Callable[[], object]], repeats: int, warmup: int = 3) -> dict[str, tuple[float, float]]:
    """(median, min) wall time in ms of each function, calls interleaved so all see the same machine load."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: (statistics.median(v) * 1e3, min(v) * 1e3) for k, v in times.items()}


def _images() -> dict[str, np.ndarray]:
    imgs = {"coffee 600×400": np.ascontiguousarray(skimage.data.coffee()[:, :, ::-1])}
    data = Path(os.environ.get("GAZEINTENT_DATA", REPO.parent / "shared" / "data"))
    video = data / "neon_scene_phone_clip" / "raw" / "Neon Scene Camera v1 ps1.mp4"
    if video.is_file():
        cap = cv2.VideoCapture(str(video))
        for _ in range(60):
            ok, frame = cap.read()
        cap.release()
        if ok:
            imgs["neon frame 1600×1200"] = frame
    return imgs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--sizes", type=int, nargs="+", default=[320, 416])
    ap.add_argument("--model", choices=tuple(MODELS), default=DEFAULT_MODEL, help="model of the backend table")
    a = ap.parse_args()
    images = _images()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores; onnxruntime {onnxruntime.__version__} "
          f"(default threads), OpenCV {cv2.__version__} (cv2.getNumThreads()={cv2.getNumThreads()}); median of {a.repeats}; "
          f"model {a.model}")
    print("| input | image | step | onnxruntime ms (median / min) | OpenCV DNN ms (median / min) "
          "| OpenCV / onnxruntime (median) |")
    print("|---|---|---|---|---|---|")
    jobs = [(s, n) for s in a.sizes for n in images]
    side_rows: list[str] = []
    for size, name in tqdm(jobs, desc="bench", leave=False):
        path = ensure_default_model(size, model=a.model)
        img = images[name]
        blob, _ = letterbox(img, size, size)
        ort_det, cv_det = YoloOnnx(path, backend="onnxruntime"), YoloOnnx(path, backend="opencv")
        raw = ort_det.infer(blob)
        _, lb = letterbox(img, size, size)
        post = _interleaved_ms({"numpy": lambda: ort_det.postprocess(ort_det.decode(raw), lb),
                                "letterbox": lambda: letterbox(img, size, size)}, a.repeats)
        side_rows.append(f"| {size} | {name} | {post['letterbox'][0]:.2f} | {post['numpy'][0]:.2f} |")
        for step, (f_ort, f_cv) in {
            "network": (lambda: ort_det.infer(blob), lambda: cv_det.infer(blob)),
            "detect()": (lambda: ort_det.detect(img), lambda: cv_det.detect(img)),
        }.items():
            r = _interleaved_ms({"ort": f_ort, "cv": f_cv}, a.repeats)
            (om, on), (cm, cn) = r["ort"], r["cv"]
            print(f"| {size} | {name} | {step} | {om:.1f} / {on:.1f} | {cm:.1f} / {cn:.1f} | {cm / om:.2f}× |", flush=True)
    print("\n| input | image | letterbox ms (median) | decode + NMS ms (median, numpy) |")
    print("|---|---|---|---|")
    print("\n".join(side_rows))
    # The default against every other model, same backend (onnxruntime), calls interleaved.
    for other in (m for m in MODELS if m != DEFAULT_MODEL):
        print(f"\n| input | image | {DEFAULT_MODEL} detect() ms (median / min) | {other} detect() ms (median / min) "
              f"| {DEFAULT_MODEL} / {other} (median) |")
        print("|---|---|---|---|---|")
        for size, name in tqdm(jobs, desc=f"vs {other}", leave=False):
            img = images[name]
            dets = {m: YoloOnnx(ensure_default_model(size, model=m), backend="onnxruntime") for m in (DEFAULT_MODEL, other)}
            r = _interleaved_ms({m: (lambda d=d: d.detect(img)) for m, d in dets.items()}, a.repeats)
            (dm, dn), (om, on) = r[DEFAULT_MODEL], r[other]
            print(f"| {size} | {name} | {dm:.1f} / {dn:.1f} | {om:.1f} / {on:.1f} | {dm / om:.2f}× |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
