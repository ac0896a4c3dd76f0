"""The real Neon clip, end to end, through what a user runs: the project's Pupil Capture stand-in
(Pupil Remote + PUB: gaze.3d.01. at 200 Hz, frame.world JPEG, blinks) → PupilCapture → the live
loop with the default detector (YOLOv4-tiny COCO), tracker, default classifier and gesture → the pick
executor. The clip is streamed three times in a row; an eye closure of 0.55 s (confidence 0 plus
blink onset/offset, as Capture reports one) is injected once while the wearer looks at the phone
and once while the wearer looks at the trees above it.

What is checked is what the robot side receives: the selections the loop confirmed and the pick
requests the executor got (dry run, nothing sent)."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gazeintent.method.types import GazeSample

pytestmark = pytest.mark.timeout(300)

CLOSURE_S = 0.55
LOOPS = 3


def _closures(clip: Any) -> dict[str, tuple[int, float]]:
    """(loop, clip time) of the two injected closures, from the committed labels
    (tests/data/labels_neon_scene_phone_clip.csv, made by looking at the frames): each starts
    right after the last sample of a labelled look — the phone look before the wearer looks up
    (1.52-2.22 s), and the trees look (2.40-3.02 s) — in different loops of the stream."""
    from gazeintent.apps.realdata import NOTHING, looks

    all_looks = looks(clip.times, clip.labels)
    phone = next(lk for lk in all_looks if lk.label == "cell phone" and lk.duration >= 0.6)
    trees = max((lk for lk in all_looks if lk.label == NOTHING), key=lambda lk: lk.t_end)
    return {"phone": (1, phone.t_end + 0.005), "trees": (2, trees.t_end + 0.005)}


def _looped_timeline(clip: Any) -> tuple[list[Any], dict[str, tuple[float, float]], float]:
    from gazeintent.adapters.sources.standin import timeline_from_samples

    ft = clip.frame_timestamps
    span = float(ft[-1]) + 1 / 30
    windows = {k: (loop * span + t, loop * span + t + CLOSURE_S) for k, (loop, t) in _closures(clip).items()}
    samples, frame_events = [], []
    frames = [clip.frame(i) for i in range(clip.n_frames)]
    for loop in range(LOOPS):
        off = loop * span
        for g in clip.samples:
            t = g.timestamp + off
            closed = any(a <= t <= b for a, b in windows.values())
            samples.append(GazeSample(t, g.x, g.y, 0.0 if closed else g.confidence))
        frame_events += [(float(t) + off, (lambda im=im: im)) for t, im in zip(ft, frames)]
    events = timeline_from_samples(samples, (frames[0].shape[1], frames[0].shape[0]),
                                   blinks=list(windows.values()), frames=frame_events)
    return events, windows, span


def _dry_run_config() -> Any:
    """``gazeintent picks-example --dry-run``: profiles for the COCO labels ("cell phone" too)."""
    import tomllib

    from gazeintent.adapters.robot.config import parse_pick_config
    from gazeintent.apps.picks_example import example_toml

    return parse_pick_config(tomllib.loads(example_toml(dry_run=True)), source="picks-example --dry-run")


def test_real_clip_through_the_live_loop_selects_the_phone_once_and_nothing_on_the_trees(
    shared_data: Path, tmp_path: Path
) -> None:
    from gazeintent.adapters.detection.models import ModelUnavailableError, load_default_detector
    from gazeintent.adapters.recording import BagWriter, replay_bag
    from gazeintent.adapters.robot import PickExecutor, make_link
    from gazeintent.adapters.sources.pupil_capture import PupilCapture
    from gazeintent.adapters.sources.standin import PupilCaptureStandIn
    from gazeintent.apps.live import LiveLoop, make_pipeline
    from gazeintent.method.gesture import GestureConfig
    from gazeintent.method.types import Decision

    try:
        detector = load_default_detector()
    except ModelUnavailableError as e:
        pytest.skip(f"default detector not installed ('gazeintent fetch-model'): {e}")
    from gazeintent.apps.realdata import NEON_CLIP, flips_per_second, load_clip

    clip = load_clip(NEON_CLIP, shared_data)
    attention = GestureConfig().attention_window + GestureConfig().guard
    for kind, (_loop, t) in _closures(clip).items():  # the test's premise, from the labels
        before = [lab for s, lab in zip(clip.samples, clip.labels) if t - attention <= s.timestamp < t and lab]
        assert np.mean([lab == ("cell phone" if kind == "phone" else "none") for lab in before]) >= 0.9, kind
    events, windows, span = _looped_timeline(clip)
    standin = PupilCaptureStandIn(events, port=0, wait_for_subscriber=True).start()
    link = make_link("none")
    executor = PickExecutor(_dry_run_config(), link)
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
    # Decision flips per second while the wearer looks steadily at the phone (labelled phone
    # looks, every loop, away from the injected closures and their attention windows).
    clip_t = clip.times
    truth, pred, times = [], [], []
    for d in decisions:
        i = int(np.searchsorted(clip_t, (d.timestamp % span) - 1e-6))
        if i >= len(clip_t) or abs(clip_t[i] - d.timestamp % span) > 1e-4:
            continue
        near_closure = any(a - attention <= d.timestamp <= b + 0.1 for a, b in windows.values())
        truth.append(None if near_closure or clip.labels[i] != "cell phone" else "cell phone")
        pred.append(d.label if d.target is not None else None)
        times.append(d.timestamp)
    on_phone = [p for t_, p in zip(truth, pred) if t_ is not None]
    report = {
        "selections": [(s.label, round(s.closure_start, 2)) for s in loop.selections],
        "picks": [(p.label, p.status.value) for p in loop.picks],
        "phone_track_ids": sorted(phone_ids),
        "decision_flips_per_s_on_phone": round(flips_per_second(times, truth, pred), 2),
        "share_of_phone_samples_decided_phone": round(float(np.mean([p == "cell phone" for p in on_phone])), 3),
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
    # `gazeintent replay --rerun` of the bag, with the method the bag names (the decision model),
    # reproduces what the robot got: the recorded boxes carry how long each had gone unseen
    from gazeintent.adapters.recording import rerun
    from gazeintent.apps.live import run_classifier
    from gazeintent.apps.replay import rerun_method
    from gazeintent.method.gesture import GestureConfirmer

    method = rerun_method(items)
    res = rerun(replay_bag(bag), run_classifier(method), GestureConfirmer(GestureConfig(on_backwards="skip")))
    assert method == "model" and res.recorded_decisions == decisions
    assert res.agreement > 0.98, (res.agreement, res.missing_frames)
    assert [s.label for s in res.selections] == ["cell phone"], [s.label for s in res.selections]
