"""The real Neon clip, end to end, through what a user runs: the project's Pupil Capture stand-in
(Pupil Remote + PUB: gaze.3d.01. at 200 Hz, frame.world JPEG, blinks) → PupilCapture → the live
loop with the default detector (YOLOv3-tiny COCO), tracker, GazeEMD and gesture → the pick
executor. The clip is streamed three times in a row; an eye closure of 0.55 s (confidence 0 plus
blink onset/offset, as Capture reports one) is injected once while the wearer looks at the phone
and once while the wearer looks at the trees above it.

What is checked is what the robot side receives: the selections the loop confirmed and the pick
requests the executor got (dry run, nothing sent)."""

from __future__ import annotations

import csv
import json
import threading
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from gazeintent.types import GazeSample

pytestmark = pytest.mark.timeout(300)

REPO = Path(__file__).resolve().parents[1]
CLIP = "neon_scene_phone_clip"
CLOSURE_S = 0.55
LOOPS = 3
# Clip-relative times (s) of the injected closures. Where the wearer looks was read off the gaze
# track (gaze.csv; the README's frame ranges are approximate): on the phone 1.0-2.2 s and
# 3.1-4.55 s, on the trees above it 2.35-2.95 s (gaze 80-230 px above the phone's box), saccades
# in between. Each closure follows at least 0.6 s of one kind of look, the gesture's attention
# window (0.6 s, ending 0.05 s before the closure).
PHONE_CLOSURE = (1, 2.00)  # (loop, clip time)
TREES_CLOSURE = (2, 3.00)
PHONE_LOOKS = ((1.1, 2.15), (3.15, 4.5))  # for the flip count, saccades excluded


def _load_clip(root: Path) -> tuple[list[np.ndarray], np.ndarray, list[GazeSample]]:
    d = root / CLIP
    cap = cv2.VideoCapture(str(d / "raw" / "Neon Scene Camera v1 ps1.mp4"))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    with (d / "scene_frame_timestamps.csv").open() as fh:
        ft = np.array([int(r["timestamp_ns"]) for r in csv.DictReader(fh)], dtype=np.int64)
    t0 = ft[0]
    with (d / "gaze.csv").open() as fh:
        gaze = [GazeSample((int(r["timestamp_ns"]) - t0) * 1e-9, float(r["gaze_x_px"]), float(r["gaze_y_px"]),
                           1.0 if int(r["worn"]) == 255 else 0.0) for r in csv.DictReader(fh)]
    return frames, (ft - t0) * 1e-9, gaze


def _looped_timeline(frames: list[np.ndarray], ft: np.ndarray, gaze: list[GazeSample]) -> tuple[list[Any], dict[str, tuple[float, float]]]:
    from gazeintent.sources.standin import timeline_from_samples

    span = float(ft[-1]) + 1 / 30
    closures = {"phone": PHONE_CLOSURE, "trees": TREES_CLOSURE}
    windows = {k: (loop * span + t, loop * span + t + CLOSURE_S) for k, (loop, t) in closures.items()}
    samples, frame_events = [], []
    for loop in range(LOOPS):
        off = loop * span
        for g in gaze:
            t = g.timestamp + off
            closed = any(a <= t <= b for a, b in windows.values())
            samples.append(GazeSample(t, g.x, g.y, 0.0 if closed else g.confidence))
        frame_events += [(float(t) + off, (lambda im=im: im)) for t, im in zip(ft, frames)]
    events = timeline_from_samples(samples, (frames[0].shape[1], frames[0].shape[0]),
                                   blinks=list(windows.values()), frames=frame_events)
    return events, windows


def _config_with_phone() -> Any:
    """The shipped example pick config (dry run) with a profile for "cell phone" (the cup's)."""
    import tomllib

    from gazeintent.robot.config import parse_pick_config

    data = tomllib.loads((REPO / "python" / "gazeintent" / "robot" / "picks_example.toml").read_text())
    data["objects"]["cell phone"] = dict(data["objects"]["cup"])
    data["dry_run"] = True
    return parse_pick_config(data, source="picks_example.toml + cell phone")


def test_real_clip_through_the_live_loop_selects_the_phone_once_and_nothing_on_the_trees(shared_data: Path, tmp_path: Path) -> None:
    from gazeintent.detection.models import ModelUnavailableError, load_default_detector
    from gazeintent.live import LiveLoop, make_pipeline
    from gazeintent.recording import BagWriter, replay_bag
    from gazeintent.robot import PickExecutor, make_link
    from gazeintent.sources.pupil_capture import PupilCapture
    from gazeintent.sources.standin import PupilCaptureStandIn
    from gazeintent.types import Decision

    try:
        detector = load_default_detector()
    except ModelUnavailableError as e:
        pytest.skip(f"default detector not installed ('gazeintent fetch-model'): {e}")
    frames, ft, gaze = _load_clip(shared_data)
    events, windows = _looped_timeline(frames, ft, gaze)
    standin = PupilCaptureStandIn(events, port=0, wait_for_subscriber=True).start()
    link = make_link("none")
    executor = PickExecutor(_config_with_phone(), link)
    pipeline = make_pipeline(detector)
    bag = tmp_path / "session"
    loop = LiveLoop(PupilCapture(port=standin.remote_port), pipeline, executor, link, BagWriter(bag))
    stop = threading.Event()

    def stop_when_streamed() -> None:
        # Bounded: the timeline lasts ~15 s. The closures are in loops 2 and 3 with seconds of
        # stream after them, so stopping as soon as the stand-in has sent everything loses
        # nothing that is checked.
        standin.finished.wait(timeout=120)
        stop.set()

    threading.Thread(target=stop_when_streamed, daemon=True).start()
    try:
        status = loop.run(duration=150, stop=stop)
        executor.wait_idle(timeout=10)
    finally:
        loop.close()
        standin.stop()

    items = list(replay_bag(bag, frames=False))
    decisions = [d for d in items if isinstance(d, Decision)]
    phone_ids = {d.track_id for it in items if type(it).__name__ == "Detections" for d in it.detections
                 if d.label == "cell phone"}
    # Decision flips per second while the wearer looks at the phone (README periods, all loops).
    span = float(ft[-1]) + 1 / 30
    on_phone = [d for d in decisions if any(a <= d.timestamp % span <= b for a, b in PHONE_LOOKS)
                and not any(a - 0.7 <= d.timestamp <= b + 0.1 for a, b in windows.values())]
    flips = sum(1 for a, b in zip(on_phone, on_phone[1:]) if a.target != b.target and b.timestamp - a.timestamp < 0.1)
    phone_time = sum(b.timestamp - a.timestamp for a, b in zip(on_phone, on_phone[1:]) if b.timestamp - a.timestamp < 0.1)
    report = {
        "selections": [(s.label, round(s.closure_start, 2)) for s in loop.selections],
        "picks": [(p.label, p.status.value) for p in loop.picks],
        "phone_track_ids": sorted(phone_ids),
        "decision_flips_per_s_on_phone": round(flips / phone_time, 2) if phone_time else None,
        "share_of_phone_decisions_on_phone": round(np.mean([d.label == "cell phone" for d in on_phone]), 3) if on_phone else None,
        "gaze_received": status.source.received.get("gaze", 0),
        "detector_hz": round(status.detect_hz, 1),
        "problems": status.problems(),
    }
    print("\nREAL-CLIP LIVE RUN " + json.dumps(report))

    phone_sel = [s for s in loop.selections if abs(s.closure_start - windows["phone"][0]) < 0.1]
    trees_sel = [s for s in loop.selections if abs(s.closure_start - windows["trees"][0]) < 0.1]
    assert [s.label for s in phone_sel] == ["cell phone"], report
    assert trees_sel == [], report
    assert len(loop.selections) == 1, report  # nothing else was selected
    # the robot got exactly that one request, labelled as the user saw it
    assert [(p.label, p.status.value) for p in loop.picks] == [("cell phone", "dry_run")], report
    assert len(phone_ids) == 1, report
