"""The live loop end to end: simulated participant → Pupil Capture stand-in (ZMQ) → PupilCapture
→ detection worker → GazeEMD → gesture → pick executor (dry run), recorded to a bag."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gazeintent.adapters.recording import BagWriter, replay_bag, rerun
from gazeintent.adapters.sources import PupilRecording
from gazeintent.adapters.sources.base import DropCounter
from gazeintent.apps.live import LiveLoop, sim_source
from gazeintent.method.pipeline import Pipeline
from gazeintent.method.types import Decision, GazeSample, Selection

pytestmark = pytest.mark.timeout(180)

REPO = Path(__file__).resolve().parents[1]




def _stop_when_finished(standin: Any, stop: threading.Event) -> threading.Thread:
    """Set ``stop`` half a second after the stand-in has published its whole timeline."""
    def watch() -> None:
        while not standin.finished.wait(0.1):
            if stop.is_set():
                return
        time.sleep(0.5)  # let the last messages arrive
        stop.set()

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t


def test_sim_pipeline_selects_the_looked_at_objects(tmp_path: Path) -> None:
    from gazeintent.adapters.robot import PickExecutor, PickStatus, load_pick_config, make_link
    from gazeintent.method.gesture import GestureConfig, GestureConfirmer
    from gazeintent.method.intent import GazeEMD

    src, standin, scene, rec = sim_source(speed=3.0, attempts=3, seed=2)
    boxes = scene.detections()
    link = make_link("none")
    config = load_pick_config(REPO / "python" / "gazeintent" / "adapters" / "robot" / "picks_example.toml")
    executor = PickExecutor(config, link)
    bag = tmp_path / "session"
    pipeline = Pipeline(GazeEMD(), GestureConfirmer(GestureConfig(source="confidence", on_backwards="skip")),
                        detector=lambda image: boxes, track=False, errors="count")
    loop = LiveLoop(src, pipeline, executor, link, BagWriter(bag))
    stop = threading.Event()
    _stop_when_finished(standin, stop)
    try:
        status = loop.run(duration=90, stop=stop)
        executor.wait_idle(timeout=10)
    finally:
        loop.close()
        standin.stop()
    assert status.gaze_hz >= 0 and status.objects == len(boxes)
    assert loop.selections, "no gesture confirmed"
    # each selection names the object the simulated person looked at before closing the eyes
    for sel in loop.selections:
        closure = min(rec.closures, key=lambda c: abs(c[0] - sel.closure_start))
        assert abs(closure[0] - sel.closure_start) < 0.15
        assert sel.track_id == closure[2]
    # the robot got exactly one request per selection, none otherwise; dry run sends no trajectory
    assert [p.track_id for p in loop.picks] == [s.track_id for s in loop.selections]
    assert all(p.status in (PickStatus.DRY_RUN, PickStatus.REFUSED) for p in loop.picks)
    assert not [t for t, _ in link.sent if "trajectory" in t]
    # everything went to the bag
    items = list(replay_bag(bag, frames=False))
    assert [i for i in items if isinstance(i, Selection)] == loop.selections
    decisions = [i for i in items if isinstance(i, Decision)]
    gaze = [i for i in items if isinstance(i, GazeSample)]
    assert len(decisions) == len(gaze) > 1000
    # re-running the bag (recorded frames + boxes + gaze) reproduces the live decisions; only the
    # JPEG compression of the recorded frames separates the two
    res = rerun(replay_bag(bag), GazeEMD(), GestureConfirmer(GestureConfig(source="confidence", on_backwards="skip")))
    assert res.recorded_decisions == decisions
    assert res.agreement > 0.9
    assert [s.track_id for s in res.selections] == [s.track_id for s in loop.selections]
    import argparse

    from gazeintent.apps.replay import add_arguments
    from gazeintent.apps.replay import main as replay_main

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert replay_main(parser.parse_args([str(bag), "--rerun"])) == 0


def test_recording_through_loop_is_recorded_unchanged(shared_data: Path, tmp_path: Path) -> None:
    export = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    expected = list(PupilRecording(export, speed=None))
    bag = tmp_path / "rec"
    with LiveLoop(PupilRecording(export, speed=None), recorder=BagWriter(bag)) as loop:
        status = loop.run()
    assert status.source.state == "finished"
    assert list(replay_bag(bag)) == expected


def test_detector_errors_are_counted_not_fatal() -> None:
    src, standin, _, _ = sim_source(speed=4.0, attempts=1, seed=3)

    def broken(image: Any) -> list[Any]:
        raise RuntimeError("detector exploded")

    stop = threading.Event()
    _stop_when_finished(standin, stop)
    from gazeintent.method.intent import GazeEMD

    loop = LiveLoop(src, Pipeline(GazeEMD(), detector=broken, errors="count"))
    try:
        status = loop.run(duration=60, stop=stop)
    finally:
        loop.close()
        standin.stop()
    assert status.errors.get("detector", 0) > 0
    assert status.source.received["gaze"] > 500
    assert "detector errors" in status.line()


def test_run_command_ctrl_c_shuts_down_cleanly(tmp_path: Path) -> None:
    bag = tmp_path / "live"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "gazeintent.apps.cli", "run", "--source", "sim", "--detector", "none",
                          "--record", str(bag), "--bag-flush", "0.5", "--duration", "60"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (bag / "metadata.yaml").exists():
            time.sleep(0.1)
        assert (bag / "metadata.yaml").exists(), "the session never flushed"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "session recorded to" in err
    assert not list(bag.glob(".split*"))  # closed properly: no unfinished split
    assert sum(isinstance(i, GazeSample) for i in replay_bag(bag, frames=False)) > 100
    from gazeintent.adapters.recording import BagReader
    from gazeintent.apps.simulate import camera

    recorded, sim = BagReader(bag).camera(), camera()  # the world camera went into the bag (camera_info)
    assert recorded is not None and (recorded.fx, recorded.cx, recorded.width) == (sim.fx, sim.cx, sim.width)


def test_recording_source_kinds(shared_data: Path, tmp_path: Path) -> None:
    import argparse

    from gazeintent.adapters.sources import NeonRecording
    from gazeintent.apps.live import _default_gesture, _recording_source

    pytest.importorskip("pupil_labs.neon_recording", reason="NeonRecording needs the neon extra")
    args = argparse.Namespace(frame_size=None, speed=None)
    neon = _recording_source(shared_data / "neon_scene_phone_clip" / "raw", args)
    assert isinstance(neon, NeonRecording) and _default_gesture(neon) == "blinks"  # format 2.3: no aperture
    demo = _recording_source(shared_data / "neon_demo_recording" / "raw", args)
    assert _default_gesture(demo) == "aperture"
    export = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    pupil = _recording_source(export, args)
    assert isinstance(pupil, PupilRecording) and _default_gesture(pupil) == "confidence"
    bag = tmp_path / "b"
    expected = list(PupilRecording(export, speed=None))
    with BagWriter(bag) as w:
        for it in expected:
            w.write(it)
    assert list(_recording_source(bag, args)) == expected  # a session bag replays as a source
    with pytest.raises(FileNotFoundError, match="neither a Pupil Player export"):
        _recording_source(tmp_path, args)


def test_saliency_runs_in_the_detection_worker_not_in_front_of_gaze(monkeypatch: pytest.MonkeyPatch) -> None:
    import gazeintent.method.hypothesis as hyp
    from gazeintent.method.intent import GazeEMD

    threads: list[str] = []
    real, real_many = hyp.compute_hypothesis, hyp.compute_hypotheses

    def spy(*a: Any, **kw: Any) -> Any:  # the real computation, noting which thread ran it
        threads.append(threading.current_thread().name)
        return real(*a, **kw)

    def spy_many(*a: Any, **kw: Any) -> Any:  # the batched one (all changed boxes of a frame)
        threads.append(threading.current_thread().name)
        return real_many(*a, **kw)

    monkeypatch.setattr(hyp, "compute_hypothesis", spy)
    monkeypatch.setattr(hyp, "compute_hypotheses", spy_many)
    src, standin, scene, _ = sim_source(speed=4.0, attempts=1, seed=4)
    boxes = scene.detections()
    stop = threading.Event()
    _stop_when_finished(standin, stop)
    loop = LiveLoop(src, Pipeline(GazeEMD(), detector=lambda image: boxes, track=False, errors="count"))
    try:
        status = loop.run(duration=60, stop=stop)
    finally:
        loop.close()
        standin.stop()
    assert threads and set(threads) == {"detection-worker"}
    assert status.target != "-" and status.errors.get("classifier", 0) == 0


def test_run_without_capture_fails_with_the_reason() -> None:
    from _pupil_helpers import free_port

    port = free_port()
    p = subprocess.run([sys.executable, "-m", "gazeintent.apps.cli", "run", "--source", "pupil", "--port", str(port),
                        "--detector", "none"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 1
    assert "cannot open the source" in p.stderr and f"127.0.0.1:{port}" in p.stderr
    bad = subprocess.run([sys.executable, "-m", "gazeintent.apps.cli", "run", "--source", "recording"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "needs exactly one PATH" in bad.stderr


def test_async_recorder_bounds_waiting_frames(tmp_path: Path) -> None:
    import numpy as np

    from gazeintent.apps.live import AsyncRecorder
    from gazeintent.method.types import Frame

    gate = threading.Event()

    class SlowDisk:  # a real BagWriter behind a disk that stalls until the gate opens
        def __init__(self) -> None:
            self.bag = BagWriter(tmp_path / "slow")

        def write(self, item: Any) -> None:
            gate.wait(10)
            self.bag.write(item)

        def close(self) -> None:
            self.bag.close()

    rec = AsyncRecorder(SlowDisk(), max_frames=3)
    img = np.zeros((8, 8, 3), np.uint8)
    for i in range(10):
        rec.write(Frame(float(i), i, img))
    for i in range(5):
        rec.write(GazeSample(100.0 + i, 1.0, 2.0, 1.0))  # gaze is never refused for want of frame room
    gate.set()
    rec.close()
    items = list(replay_bag(tmp_path / "slow"))
    frames = [i for i in items if not isinstance(i, GazeSample)]
    # the first frame may already be with the stalled writer, so 3 or 4 got in; the rest were dropped
    assert len(frames) in (3, 4) and rec.dropped == 10 - len(frames)
    assert sum(isinstance(i, GazeSample) for i in items) == 5


def test_run_video_writes_the_annotated_frames_as_processed(tmp_path: Path) -> None:
    """``run --video``: every frame the detection worker processed, drawn with its boxes."""
    import cv2

    from gazeintent.adapters.annotate import VideoSink
    from gazeintent.method.intent import GazeEMD

    src, standin, scene, _ = sim_source(speed=4.0, attempts=1, seed=4)
    boxes = scene.detections()
    stop = threading.Event()
    _stop_when_finished(standin, stop)
    out = tmp_path / "run.mp4"
    loop = LiveLoop(src, Pipeline(GazeEMD(), detector=lambda image: boxes, track=False, errors="count"),
                    video=VideoSink(out))
    try:
        loop.run(duration=60, stop=stop)
    finally:
        loop.close()
        standin.stop()
    cap = cv2.VideoCapture(str(out))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    assert n > 10 and loop.video.written == n
    ok, first = cap.read()
    assert ok and first.shape == scene.image.shape
    # the first box's outline is drawn where the scene has its photograph's pixels
    b = boxes[0]
    edge = first[int((b.y0 + b.y1) / 2), int(b.x0)].astype(int)
    raw = scene.image[int((b.y0 + b.y1) / 2), int(b.x0)].astype(int)
    assert np.abs(edge - raw).sum() > 60


def test_a_clock_epoch_of_the_source_is_recorded_in_the_bag(tmp_path: Path) -> None:
    """Another client sets Pupil Capture's clock back while we record: the source re-bases its
    timestamps (a new clock epoch) and the session bag says so."""
    from _pupil_helpers import request, wait_until
    from gazeintent.adapters.recording import SourceEvent
    from gazeintent.adapters.sources import PupilCapture, PupilCaptureStandIn, synthetic_timeline

    standin = PupilCaptureStandIn(synthetic_timeline(3.0, lambda t: (0.5, 0.5, 1.0), frame_size=(160, 120), t0=1000.0),
                                  loop=True, wait_for_subscriber=True).start()
    src = PupilCapture(port=standin.remote_port, heartbeat_interval=0.5, heartbeat_timeout=1.0)
    bag = tmp_path / "epoch"
    loop = LiveLoop(src, recorder=BagWriter(bag))
    stop = threading.Event()
    runner = threading.Thread(target=lambda: loop.run(duration=60, stop=stop, status_interval=0.1,
                                                      on_status=lambda s: None), daemon=True)
    runner.start()
    try:
        assert wait_until(lambda: src.status.received.get("gaze", 0) > 20, timeout=20)
        assert request(standin.remote_port, "T 5.0") == "Timesync successful."
        assert wait_until(lambda: len(src.status.epochs) == 1, timeout=20)
    finally:
        stop.set()
        runner.join(timeout=20)
        loop.close()
        standin.stop()
    events = [it for it in replay_bag(bag, frames=False) if isinstance(it, SourceEvent)]
    assert [e.kind for e in events] == ["clock_epoch"]
    assert "re-based" in events[0].detail and events[0].timestamp > 990.0


def _frame(i: int, fps: float = 30.0) -> Any:
    """Frame ``i`` of a 30 fps stream; its pixels carry the index (a fake detector reads it)."""
    from gazeintent.method.types import Frame

    return Frame(i / fps, i, np.full((48, 64, 3), i, np.uint8))


class _Prepared:
    """A classifier stand-in that records what the pipeline prepared (frame index, boxes)."""

    method = "test"

    def __init__(self, hold: dict[int, threading.Event] | None = None) -> None:
        self.prepared: list[tuple[int, tuple[Any, ...]]] = []
        self.hold = hold or {}

    def prepare(self, frame: Any, objects: Any) -> None:
        if frame.index in self.hold and not any(i == frame.index for i, _ in self.prepared):
            assert self.hold[frame.index].wait(10.0)
        self.prepared.append((frame.index, tuple(objects)))

    def update(self, *a: Any, **k: Any) -> Any:
        raise AssertionError("not used here")


def _moving_box(frame_index: int) -> Any:
    from gazeintent.method.types import Detection

    x = 10.0 + 2.0 * frame_index  # the object moves 2 px a frame
    return Detection(x, 10.0, x + 20.0, 30.0, "cup", 0.9, 41)


def _tracker() -> Any:
    from gazeintent.method.tracking import ObjectTracker, TrackerConfig

    return ObjectTracker(TrackerConfig(min_hits=1))


def test_worker_tracks_every_frame_and_runs_the_detector_at_its_rate() -> None:
    """Every submitted frame is tracked, in order; the detector (in its own thread) runs on
    frames at least 1/detect_hz apart in frame time."""
    from gazeintent.apps.live import DetectionWorker

    seen: list[int] = []
    tracked = {i: threading.Event() for i in range(30)}
    ran = threading.Event()

    def detector(image: np.ndarray) -> list[Any]:
        seen.append(int(image[0, 0, 0]))
        ran.set()
        return [_moving_box(int(image[0, 0, 0]))]

    p = Pipeline(_Prepared(), detector=detector, tracker=_tracker())
    track = p.track

    def track_and_signal(frame: Any, **k: Any) -> Any:
        r = track(frame, **k)
        tracked[frame.index].set()
        return r

    p.track = track_and_signal  # type: ignore[method-assign]
    worker = DetectionWorker(p, DropCounter(logging.getLogger("test")), detect_hz=15.0)
    try:
        for i in range(30):  # as a camera delivers them: the next once this one is tracked
            worker.submit(_frame(i))
            assert tracked[i].wait(10.0)
        # On a loaded machine the detector thread may not have been scheduled yet: close() drops
        # a run that has not started, so wait (bounded) for the first one.
        assert ran.wait(10.0)
    finally:
        worker.close()
    carried = [i for i, _ in p.classifier.prepared]
    assert sorted(set(carried)) == list(range(30))  # every frame
    assert seen and seen[0] == 0
    # At most 15 Hz: the k-th run is on a frame at least k periods (less the 10 ms of slack)
    # after the first. A run that slipped because the machine was busy may be made up on the
    # very next frame (test_a_detector_run_that_slipped_a_frame_is_made_up_at_the_next_one), so
    # "every other frame" holds only on average; this bound holds under any load.
    assert all(b > a for a, b in zip(seen, seen[1:]))  # in order, never twice on one frame
    assert all(i / 30.0 >= k / 15.0 - 0.010 for k, i in enumerate(seen)), seen
    assert len(seen) <= 15
    assert worker.dropped == 0 and worker.tracked == 30 and p.counters.detector_runs == len(seen)


def test_frames_are_tracked_while_a_slow_detector_runs_and_its_boxes_join_the_newest_frame() -> None:
    from gazeintent.apps.live import DetectionWorker

    release, busy = threading.Event(), threading.Event()
    tracked = {i: threading.Event() for i in range(5)}

    def detector(image: np.ndarray) -> list[Any]:
        i = int(image[0, 0, 0])
        if i == 0:
            busy.set()
            assert release.wait(10.0)  # the network "runs" until the test has sent more frames
        return [_moving_box(i)]

    p = Pipeline(_Prepared(), detector=detector, tracker=_tracker())
    track = p.track

    def track_and_signal(frame: Any, **k: Any) -> Any:
        r = track(frame, **k)
        tracked[frame.index].set()
        return r

    p.track = track_and_signal  # type: ignore[method-assign]
    worker = DetectionWorker(p, DropCounter(logging.getLogger("test")), detect_hz=30.0)
    try:
        worker.submit(_frame(0))
        assert busy.wait(10.0)
        for i in range(1, 5):
            worker.submit(_frame(i))
            assert tracked[i].wait(10.0)  # tracked although the detector is still busy
        assert [i for i, _ in p.classifier.prepared] == [0, 1, 2, 3, 4]
        release.set()
        deadline = time.monotonic() + 10.0
        while p.counters.detector_runs < 1 and time.monotonic() < deadline:
            time.sleep(0.01)  # bounded poll of a counter the worker thread sets
    finally:
        worker.close()
    # the detector's boxes of frame 0 were applied at frame 0 and carried to frame 4
    idx, objects = p.classifier.prepared[5]
    assert idx == 4 and [d.label for d in objects] == ["cup"]
    result = worker.take()
    assert result is not None and result.frame.index == 4


def test_a_detection_finished_late_leaves_the_tracker_as_if_it_had_run_in_line() -> None:
    """Detector result of frame 1 applied after frames 2 and 3 were carried: the objects at
    frame 3 equal those of running the detector on frame 1 in line."""
    def run(inline: bool) -> tuple[Any, ...]:
        p = Pipeline(_Prepared(), detector=lambda im: [_moving_box(int(im[0, 0, 0]))], tracker=_tracker())
        p.track(_frame(0), detect=True)
        if inline:
            p.track(_frame(1), detect=True)
            p.track(_frame(2), detect=False)
            return p.track(_frame(3), detect=False).objects
        p.track(_frame(1), detect=False)
        ticket = p.start_detection(_frame(1))
        p.track(_frame(2), detect=False)
        p.track(_frame(3), detect=False)
        done = p.finish_detection(ticket, p.detect(_frame(1)))
        assert done.frame.index == 3
        return done.objects

    inline, late = run(True), run(False)
    assert len(inline) == len(late) == 1
    for a, b in zip(inline, late):
        assert (a.x0, a.y0, a.x1, a.y1, a.track_id) == pytest.approx((b.x0, b.y0, b.x1, b.y1, b.track_id))


def test_worker_drops_the_oldest_frames_beyond_its_backlog() -> None:
    from gazeintent.apps.live import DetectionWorker

    hold = threading.Event()
    p = Pipeline(_Prepared({0: hold}), detector=lambda im: [], tracker=_tracker())
    worker = DetectionWorker(p, DropCounter(logging.getLogger("test")), max_pending=3)
    try:
        worker.submit(_frame(0))  # its tracking waits in prepare until released
        deadline = time.monotonic() + 10.0
        while worker._pending and time.monotonic() < deadline:
            time.sleep(0.005)  # bounded: until the worker has taken frame 0
        for i in range(1, 10):
            worker.submit(_frame(i))
        hold.set()
        deadline = time.monotonic() + 10.0
        while worker.tracked < 4 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        worker.close()
    assert sorted({i for i, _ in p.classifier.prepared}) == [0, 7, 8, 9] and worker.dropped == 6


def test_pipeline_track_detect_flag_overrides_detect_every() -> None:
    from gazeintent.method.intent import GazeEMD
    from gazeintent.method.types import Detection, Frame

    runs: list[int] = []
    box = Detection(1.0, 1.0, 3.0, 3.0, "cup", 0.9, 41)

    def detector(image: Any) -> list[Detection]:
        runs.append(1)
        return [box]

    p = Pipeline(GazeEMD(), detector=detector)
    img = np.zeros((8, 8, 3), np.uint8)
    p.track(Frame(0.0, 0, img), detect=True)
    p.track(Frame(0.1, 1, img), detect=True)  # two hits confirm the track
    carried = p.track(Frame(0.2, 2, img), detect=False)
    assert len(runs) == 2 and [d.label for d in carried.objects] == ["cup"]
    assert p.counters.detector_runs == 2


def test_a_detector_run_that_slipped_a_frame_is_made_up_at_the_next_one() -> None:
    """The detector was still busy when a frame was due: the schedule advances by one period per
    run, so the slipped runs are made up at the next frames and the rate stays at detect_hz."""
    from gazeintent.apps.live import DetectionWorker

    p = Pipeline(_Prepared(), detector=lambda im: [], tracker=_tracker())
    worker = DetectionWorker(p, DropCounter(logging.getLogger("test")), detect_hz=15.0)
    worker.close()  # the scheduling rule alone, without the threads
    def runs(busy: set[int]) -> list[int]:
        worker._next_due = None
        out = []
        for i in range(13):
            frame = _frame(i)
            worker._detecting = i in busy  # a run started earlier is still going at this frame
            if worker._due(frame):
                worker._schedule(frame)
                out.append(i)
        return out

    assert runs(set()) == [0, 2, 4, 6, 8, 10, 12]
    assert runs({2}) == [0, 3, 4, 6, 8, 10, 12]  # made up at once
    assert runs({2, 3}) == [0, 4, 5, 6, 8, 10, 12]  # two made up, back on schedule at frame 6
    # a long stall: the schedule restarts at most one period behind (8 and 9 catch up), the rest is lost
    assert runs({2, 3, 4, 5, 6}) == [0, 7, 8, 9, 11]
