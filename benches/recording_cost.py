#!/usr/bin/env python3
"""What a session bag costs: MB per minute, encoder CPU per frame and decode error (PSNR), for the
real Neon scene clip (1600×1200, ~30 fps) looped to ``--seconds`` of session, recorded with each
frame setting (JPEG as before, H.264 as now, and lower-rate variants), plus the memory of the
recording path (``--memory``: tracemalloc snapshots while a BagWriter is fed for ``--seconds``).

The session is what ``gazeintent run --record`` writes: 200 Hz gaze, every world frame, the
phone's box per frame (tests/data/boxes_hand_neon_scene_phone_clip.csv, track 1) and a decision per gaze
sample (in or out of the box: the size of a decision does not depend on the method). PSNR is of
the decoded bag frames against the decoded original MP4 frames (the originals are themselves
H.264 from the Neon Companion). CPU is the process CPU time of ``BagWriter.write`` per frame
(encoder threads included), a ratio between settings measured in the same run. Splits are made
every 5 s of session time, as a live recording makes them (the bench runs slower than real time;
each split starts with a keyframe, so wall-clock splits would inflate the H.264 size).

Run: ``python benches/recording_cost.py [--seconds 60]``,
``python benches/recording_cost.py --memory [--rss-only] --seconds 180`` and
``python benches/recording_cost.py --writer-splits 60 --video h264|jpeg`` (writer alone, small
synthetic frames, no ../shared needed). The others need ../shared/data.
"""

from __future__ import annotations

import argparse
import gc
import resource
import shutil
import tempfile
import time
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from gazeintent.adapters.recording import BagReader, BagWriter, Detections
from gazeintent.method.types import Decision, Detection, Frame, GazeSample


def load_clip() -> tuple[list[np.ndarray], np.ndarray, np.ndarray, dict[int, tuple[float, float, float, float]]]:
    """Frames, frame times (s), gaze rows (t, x, y, worn) and the hand-drawn phone boxes
    (gazeintent.apps.realdata: tests/data/boxes_hand_neon_scene_phone_clip.csv)."""
    from gazeintent.apps.realdata import NEON_CLIP
    from gazeintent.apps.realdata import load_clip as load_real_clip

    try:
        clip = load_real_clip(NEON_CLIP)
    except FileNotFoundError as e:
        raise SystemExit(str(e)) from None
    frames = [clip.frame(i) for i in range(clip.n_frames)]
    g = np.array([[s.timestamp, s.x, s.y, 255 if s.confidence > 0 else 0] for s in clip.samples], dtype=np.float64)
    boxes = {i: (b.x0, b.y0, b.x1, b.y1) for i, objs in enumerate(clip.boxes) for b in [objs["cell phone"]]}
    return frames, np.asarray(clip.frame_timestamps, dtype=np.float64), g, boxes


def session(frames: list[np.ndarray], ft: np.ndarray, gaze: np.ndarray,
            boxes: dict[int, tuple[float, float, float, float]], seconds: float) -> Iterator[object]:
    """The clip looped (times continue) as the items the live loop records, in time order."""
    period = float(ft[-1] + (ft[-1] - ft[0]) / (len(ft) - 1))
    loop = 0
    while loop * period < seconds:
        off = loop * period
        fi = gi = 0
        while fi < len(ft) or gi < len(gaze):
            if gi >= len(gaze) or (fi < len(ft) and ft[fi] <= gaze[gi, 0]):
                t = off + float(ft[fi])
                if t >= seconds:
                    return
                yield Frame(t, loop * len(ft) + fi, frames[fi])
                b = boxes.get(fi)
                if b is not None:
                    yield Detections(t, loop * len(ft) + fi, (Detection(*b, label="cell phone", score=1.0, class_id=67,
                                                                        track_id=1),))
                fi += 1
            else:
                t, x, y, worn = gaze[gi]
                t += off
                yield GazeSample(float(t), float(x), float(y), 1.0 if worn == 255 else 0.0)
                f = min(int(np.searchsorted(ft, gaze[gi, 0], side="right")) - 1, len(ft) - 1)
                b = boxes.get(f)
                inside = b is not None and b[0] <= x <= b[2] and b[1] <= y <= b[3]
                yield Decision(float(t), 1 if inside else None, {1: 0.1 if inside else 0.9}, "emd",
                               "cell phone" if inside else None)
                gi += 1
        loop += 1


SETTINGS: dict[str, dict[str, object]] = {
    "jpeg q85 (before)": {"video": "jpeg", "quality": 85},
    "h264 crf23 (default)": {"video": "h264"},
    "h264 crf28": {"video": "h264", "quality": 28},
    "h264 crf23 10 Hz": {"video": "h264", "frame_rate": 10.0},
    "jpeg q70 10 Hz": {"video": "jpeg", "quality": 70, "frame_rate": 10.0},
}


def cost(seconds: float) -> None:
    frames, ft, gaze, boxes = load_clip()
    print(f"clip: {len(frames)} frames {frames[0].shape[1]}x{frames[0].shape[0]}, {len(gaze)} gaze samples, "
          f"looped to {seconds:g} s")
    print("| setting | MB/min | frames stored | CPU ms/frame (write) | PSNR dB (mean, min) |")
    print("|---|---|---|---|---|")
    tmp = Path(tempfile.mkdtemp(prefix="bagcost-"))
    try:
        for name, kw in SETTINGS.items():
            bag = tmp / name.replace(" ", "_").replace("(", "").replace(")", "")
            n_frames = 0
            cpu = 0.0
            # splits every 5 s of *session* time, as live: the bench runs slower than real time,
            # and a wall-clock flush would add keyframes (one per split) a live session does not have
            with BagWriter(bag, flush_interval=1e9, **kw) as w:  # type: ignore[arg-type]
                next_flush = 5.0
                for it in session(frames, ft, gaze, boxes, seconds):
                    if it.timestamp >= next_flush:  # type: ignore[attr-defined]
                        w.flush()
                        next_flush += 5.0
                    if isinstance(it, Frame):
                        n_frames += 1
                        c0 = time.process_time()
                        w.write(it)
                        cpu += time.process_time() - c0
                    else:
                        w.write(it)
            mb = sum(p.stat().st_size for p in bag.glob("*.mcap")) / 1e6
            psnr = [cv2.PSNR(frames[it.index % len(frames)], it.image)
                    for it in BagReader(bag) if isinstance(it, Frame)]
            stored = len(psnr)
            print(f"| {name} | {mb / seconds * 60:.1f} | {stored} of {n_frames} | {cpu / n_frames * 1e3:.1f} | "
                  f"{np.mean(psnr):.2f}, {np.min(psnr):.2f} |", flush=True)
            shutil.rmtree(bag)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def memory(seconds: float, video: str, every: float = 30.0, trace: bool = True, split: float = 5.0) -> None:
    """tracemalloc snapshots every ``every`` s of session: what grows in the recording path
    (``trace=False``: RSS only, at full speed)."""
    frames, ft, gaze, boxes = load_clip()
    tmp = Path(tempfile.mkdtemp(prefix="bagmem-"))
    try:
        if trace:
            tracemalloc.start(8)  # deep enough to name the caller inside gazeintent; deeper is much slower
        w = BagWriter(tmp / "bag", flush_interval=1e9, video=video)  # type: ignore[arg-type]
        snaps: list[tuple[float, tracemalloc.Snapshot, float]] = []
        next_snap = 10.0  # after warm-up (first split, encoder, typestore)
        next_flush = split  # splits every `split` s of session time (live: 5 s; see cost())
        for it in session(frames, ft, gaze, boxes, seconds):
            if it.timestamp >= next_flush:  # type: ignore[attr-defined]
                w.flush()
                next_flush += split
            w.write(it)  # type: ignore[arg-type]
            if it.timestamp >= next_snap:  # type: ignore[attr-defined]
                gc.collect()
                snap = tracemalloc.take_snapshot() if trace else None
                snaps.append((it.timestamp, snap, rss_mb()))  # type: ignore[attr-defined,arg-type]
                traced = tracemalloc.get_traced_memory()[0] / 1e6
                print(f"t={it.timestamp:6.1f} s  traced {traced:7.2f} MB  RSS {snaps[-1][2]:7.1f} MB  "  # type: ignore[attr-defined]
                      f"splits {w._split}", flush=True)
                next_snap += every
        w.close()
        if not trace:
            (t0, _, r0), (t1, _, r1) = snaps[0], snaps[-1]
            print(f"\nRSS {r0:.1f} -> {r1:.1f} MB over {t1 - t0:.0f} s of session = {(r1 - r0) * 1e3 / (t1 - t0):.1f} KB/s, "
                  f"{(r1 - r0) * 1e3 / ((t1 - t0) / split):.1f} KB per split")
            return
        (t0, s0, r0), (t1, s1, r1) = snaps[0], snaps[-1]
        span = t1 - t0
        diff = s1.compare_to(s0, "traceback")
        grow = sum(d.size_diff for d in diff)
        print(f"\ntraced growth {grow / 1e3:.1f} KB over {span:.0f} s = {grow / span / 1e3:.2f} KB/s; "
              f"RSS {r0:.1f} -> {r1:.1f} MB")
        print("largest growing allocation sites:")
        for d in sorted(diff, key=lambda d: d.size_diff, reverse=True)[:8]:
            if d.size_diff <= 0:
                break
            fr = [f for f in d.traceback if "gazeintent" in f.filename or "rosbags" in f.filename] or list(d.traceback)
            print(f"  +{d.size_diff / 1e3:8.1f} KB  {d.count_diff:+6d} blocks  "
                  + " <- ".join(f"{Path(f.filename).name}:{f.lineno}" for f in fr[-3:]))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def writer_memory(splits: int, video: str) -> None:
    """tracemalloc over the writer alone: what each extra split leaves behind (small frames, so it
    runs fast; 1 s splits of 200 Hz gaze and decisions and 30 fps 320×240 frames)."""
    from gazeintent.adapters.sources.standin import card_image
    from gazeintent.method.types import Selection

    imgs = [card_image(320, 240, i) for i in range(30)]
    tmp = Path(tempfile.mkdtemp(prefix="bagmem-"))
    try:
        tracemalloc.start(10)
        w = BagWriter(tmp / "bag", flush_interval=1e9, video=video)  # type: ignore[arg-type]

        def split(k: int) -> None:
            for i in range(200):
                t = k + i * 0.005
                w.write(GazeSample(t, 100.0 + i, 100.0, 0.9))
                w.write(Decision(t, 1, {1: 0.1}, "emd", "cup"))
                if i % 7 == 0:
                    w.write(Frame(t, k * 30 + i // 7, imgs[i // 7]))
                    w.write(Detections(t, k * 30 + i // 7, (Detection(1, 2, 30, 40, "cup", 0.9, 41, 1),)))
            if k % 10 == 0:
                w.write(Selection(k + 0.5, 1, "cup", 0.9, k, k + 0.4))
            w.flush()

        for k in range(10):  # warm-up: typestore, serializers, encoder
            split(k)
        gc.collect()
        s0, m0 = tracemalloc.take_snapshot(), tracemalloc.get_traced_memory()[0]
        for k in range(10, 10 + splits):
            split(k)
        gc.collect()
        s1, m1 = tracemalloc.take_snapshot(), tracemalloc.get_traced_memory()[0]
        w.close()
        print(f"{video}: traced growth {(m1 - m0) / 1e3:.1f} KB over {splits} splits = "
              f"{(m1 - m0) / splits / 1e3:.2f} KB per split")
        for d in sorted(s1.compare_to(s0, "traceback"), key=lambda d: d.size_diff, reverse=True)[:5]:
            if d.size_diff <= 0:
                break
            fr = [f for f in d.traceback if "gazeintent" in f.filename or "rosbags" in f.filename] or list(d.traceback)
            print(f"  +{d.size_diff / 1e3:7.1f} KB {d.count_diff:+5d} blocks  "
                  + " <- ".join(f"{Path(f.filename).name}:{f.lineno}" for f in fr[:4]))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="session length (the clip is looped)")
    ap.add_argument("--memory", action="store_true", help="tracemalloc run instead of the cost table")
    ap.add_argument("--video", default="h264", choices=("h264", "jpeg"), help="frames for --memory")
    ap.add_argument("--every", type=float, default=30.0, help="--memory: seconds of session between snapshots")
    ap.add_argument("--rss-only", action="store_true", help="--memory without tracemalloc (full speed, RSS only)")
    ap.add_argument("--split", type=float, default=5.0, help="--memory: seconds of session per split (live: 5)")
    ap.add_argument("--writer-splits", type=int, default=0, metavar="N",
                    help="tracemalloc over the writer alone for N extra 1 s splits (small frames)")
    a = ap.parse_args()
    if a.writer_splits:
        writer_memory(a.writer_splits, a.video)
    elif a.memory:
        memory(a.seconds, a.video, every=a.every, trace=not a.rss_only, split=a.split)
    else:
        cost(a.seconds)


if __name__ == "__main__":
    main()
