"""The Pupil Capture client against the protocol-faithful stand-in (real ZMQ sockets on loopback)."""

from __future__ import annotations

import csv
import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import zmq

from _pupil_helpers import free_port, pack, request, wait_until
from gazeintent.adapters.sources import PupilCapture, PupilCaptureStandIn, synthetic_timeline, timeline_from_recording
from gazeintent.adapters.sources.pupil_capture import MalformedMessage, decode_frame
from gazeintent.adapters.sources.standin import card_image
from gazeintent.method.types import EyeEvent, EyeEventKind, Frame, GazeSample

pytestmark = pytest.mark.timeout(60)


def _still(t: float) -> tuple[float, float, float]:
    return 0.25 + 0.1 * math.sin(t), 0.75, 0.9


def _collect(src: PupilCapture, until: Callable[[list[Any]], bool], timeout: float = 20.0) -> list[Any]:
    """Read items until ``until(items)`` or ``timeout`` s (bounded)."""
    items: list[Any] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end and not until(items):
        it = src.read(0.05)
        if it is not None:
            items.append(it)
    return items


@pytest.fixture()
def synthetic_standin() -> Iterator[PupilCaptureStandIn]:
    tl = synthetic_timeline(5.0, _still, frame_size=(320, 240), blinks=[(1.0, 1.4)])
    s = PupilCaptureStandIn(tl, loop=True, wait_for_subscriber=True).start()
    yield s
    s.stop()


def test_remote_commands(synthetic_standin: PupilCaptureStandIn) -> None:
    s = synthetic_standin
    port = s.remote_port
    assert request(port, "SUB_PORT") == str(s.sub_port)
    assert request(port, "PUB_PORT") == str(s.pub_port)
    assert s.sub_port != s.pub_port != port
    t1 = float(request(port, "t"))
    t2 = float(request(port, "t"))
    assert t2 >= t1
    assert request(port, "T 1000.5") == "Timesync successful."
    t3 = float(request(port, "t"))
    assert 1000.5 <= t3 < 1000.5 + 30.0  # the clock now counts from 1000.5
    assert request(port, "T abc") == "'abc' cannot be converted to float."
    assert request(port, "v") == s.version
    assert request(port, "R my_session") == "OK" and s.stats.recording
    assert request(port, "r") == "OK" and not s.stats.recording
    assert request(port, "C") == "OK" and s.stats.calibrating
    assert request(port, "c") == "OK" and not s.stats.calibrating
    assert request(port, "hello") == "Unknown command."
    assert request(port, "") == "Unknown command."


def test_multipart_request_is_forwarded_to_backbone(synthetic_standin: PupilCaptureStandIn) -> None:
    s = synthetic_standin
    sub = zmq.Context.instance().socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.connect(f"tcp://127.0.0.1:{s.sub_port}")
    sub.setsockopt(zmq.SUBSCRIBE, b"notify.")
    try:
        got = []

        def forwarded() -> bool:
            reply = request(s.remote_port, [b"notify.test.ping", pack({"subject": "test.ping"})])
            assert reply == "Message forwarded."
            if sub.poll(100):
                got.append(sub.recv_multipart())
            return bool(got)

        assert wait_until(forwarded, timeout=10)
        topic, payload = got[0][0], got[0][1]
        assert topic == b"notify.test.ping"
        import msgpack

        assert msgpack.unpackb(payload) == {"subject": "test.ping"}
    finally:
        sub.close(0)


def test_handshake_and_time_sync(synthetic_standin: PupilCaptureStandIn) -> None:
    with PupilCapture(port=synthetic_standin.remote_port, sync_time=50.0) as src:
        assert src.sub_port == synthetic_standin.sub_port
        assert src.version == synthetic_standin.version
        # T 50 reset the stand-in clock; the client's estimate follows it
        assert 50.0 <= src.pupil_time() < 80.0
        assert abs(src.pupil_time() - synthetic_standin.pupil_time()) < 1.0
        assert "T 50.0" in synthetic_standin.stats.commands
        assert src.status.state == "connected"


def test_streams_real_export_norm_to_pixels(shared_data: Path) -> None:
    export = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    with open(export / "gaze_positions.csv", newline="") as f:
        rows = {float(r["gaze_timestamp"]): r for r in csv.DictReader(f)}
    with open(export / "blinks.csv", newline="") as f:
        blinks = list(csv.DictReader(f))
    standin = PupilCaptureStandIn(timeline_from_recording(export), speed=2.0, wait_for_subscriber=True)
    with standin, PupilCapture(port=standin.remote_port) as src:
        items = _collect(src, lambda it: standin.finished.is_set(), timeout=30)
        n_frames = sum(isinstance(i, Frame) for i in items)
        # the decoder may still have a backlog of frames (it queues them on a busy machine): wait, bounded
        items += _collect(src, lambda it: n_frames + sum(isinstance(i, Frame) for i in it)
                          + src.status.dropped.get("frame_skipped", 0) >= standin.stats.published["frame"], timeout=20)
        items += _collect(src, lambda it: False, timeout=0.5)  # drain
        status = src.status
    assert standin.finished.is_set()
    gaze = [i for i in items if isinstance(i, GazeSample)]
    frames = [i for i in items if isinstance(i, Frame)]
    eye = [i for i in items if isinstance(i, EyeEvent)]
    # Only gaze before the first world frame may be missing (frame size unknown yet).
    assert len(gaze) + status.dropped.get("no_frame_size", 0) == len(rows)
    assert len(gaze) > 0.95 * len(rows)
    W, H = frames[0].image.shape[1], frames[0].image.shape[0]
    assert (W, H) == (1280, 720)
    for g in gaze:
        r = rows[g.timestamp]  # timestamps arrive exactly as recorded
        assert g.x == pytest.approx(float(r["norm_pos_x"]) * 1280, abs=1e-9)
        assert g.y == pytest.approx((1.0 - float(r["norm_pos_y"])) * 720, abs=1e-9)
        assert g.confidence == pytest.approx(float(r["confidence"]))
    assert [g.timestamp for g in gaze] == sorted(g.timestamp for g in gaze)
    assert [f.index for f in frames] == sorted(f.index for f in frames)
    assert [e.kind for e in eye] == [EyeEventKind.BLINK_ONSET, EyeEventKind.BLINK_OFFSET] * len(blinks)
    assert [e.timestamp for e in eye[0::2]] == [float(b["start_timestamp"]) for b in blinks]
    assert [e.timestamp for e in eye[1::2]] == [float(b["end_timestamp"]) for b in blinks]
    # nothing else was lost; frames are skipped only when the decoder's backlog overflows
    assert set(status.dropped) <= {"no_frame_size", "frame_skipped"}
    assert len(frames) + status.dropped.get("frame_skipped", 0) == standin.stats.published["frame"]


@pytest.mark.parametrize("fmt", ["bgr", "gray", "jpeg"])
def test_frame_formats(fmt: str) -> None:
    tl = synthetic_timeline(0.5, _still, frame_size=(160, 120))
    standin = PupilCaptureStandIn(tl, frame_format=fmt, wait_for_subscriber=True)
    with standin, PupilCapture(port=standin.remote_port, topics=("frame.world",)) as src:
        items = _collect(src, lambda it: len(it) >= 3)
    assert len(items) >= 3
    for f in items:
        assert isinstance(f, Frame) and f.image.shape == (120, 160, 3) and f.image.dtype == np.uint8
        card = card_image(160, 120, f.index % 30)
        if fmt == "bgr":
            assert np.array_equal(f.image, card)
        elif fmt == "gray":
            assert np.array_equal(f.image[..., 0], cv2.cvtColor(card, cv2.COLOR_BGR2GRAY))
        else:
            assert np.abs(f.image.astype(int) - card).mean() < 4.0  # JPEG q80


def test_decode_yuv_i420_and_422() -> None:
    card = card_image(64, 48, 3)
    i420 = cv2.cvtColor(card, cv2.COLOR_BGR2YUV_I420)
    meta = {"width": 64, "height": 48, "index": 1, "timestamp": 2.0, "format": "yuv"}
    f = decode_frame(meta, i420.tobytes())
    assert f.image.shape == (48, 64, 3)
    assert np.array_equal(f.image, cv2.cvtColor(i420, cv2.COLOR_YUV2BGR_I420))
    yuv = cv2.cvtColor(card, cv2.COLOR_BGR2YUV)
    planar422 = np.concatenate([yuv[..., 0].ravel(), yuv[:, ::2, 1].ravel(), yuv[:, ::2, 2].ravel()])
    g = decode_frame(meta, planar422.tobytes())
    assert np.abs(g.image.astype(int) - card).mean() < 6.0
    with pytest.raises(MalformedMessage, match="yuv frame has 10 bytes"):
        decode_frame(meta, b"0123456789")


def test_fixed_frame_size_without_frames(synthetic_standin: PupilCaptureStandIn) -> None:
    with PupilCapture(port=synthetic_standin.remote_port, topics=("gaze.",), frame_size=(640, 480)) as src:
        items = _collect(src, lambda it: len(it) >= 20)
    assert all(isinstance(i, GazeSample) for i in items)
    for g in items:
        nx, ny, _ = _still(0.0)
        assert g.y == pytest.approx((1 - 0.75) * 480)
        assert 0.15 * 640 <= g.x <= 0.35 * 640
    with pytest.raises(ValueError, match="frame_size"):
        PupilCapture(port=synthetic_standin.remote_port, topics=("gaze.",))


def _reading(src: PupilCapture, cond: Callable[[], bool], sink: list[Any]) -> Callable[[], bool]:
    """A ``wait_until`` condition that keeps reading (where heartbeats run when not threaded) and
    keeps what it reads in ``sink``."""

    def check() -> bool:
        it = src.read(0.02)
        if it is not None:
            sink.append(it)
        return cond()

    return check


def _gaze_count(items: list[Any], after: float = -math.inf) -> int:
    return sum(isinstance(i, GazeSample) and i.timestamp > after for i in items)


@pytest.mark.parametrize("threaded", [False, True])
def test_capture_restart_reconnects_and_reports_gap(threaded: bool) -> None:
    tl = synthetic_timeline(3.0, _still, frame_size=(160, 120))
    standin = PupilCaptureStandIn(tl, loop=True).start()
    src = PupilCapture(port=standin.remote_port, heartbeat_interval=0.1, heartbeat_timeout=0.3, threaded=threaded)
    items: list[Any] = []
    try:
        items += _collect(src, lambda it: _gaze_count(it) >= 20)
        standin.stop()
        t_stop = standin.pupil_time()  # the same stand-in comes back with its clock still running
        assert wait_until(_reading(src, lambda: src.status.state == "reconnecting", items), timeout=10)
        assert src.status.current_gap > 0
        standin.start()  # same ports, clock still running
        assert wait_until(_reading(src, lambda: src.status.reconnects == 1, items), timeout=10)
        # Separate "after the restart" by timestamp, not by waiting for a silence: the stream
        # never pauses for long, so a loop that drains until read() returns None may never end.
        items += _collect(src, lambda it: _gaze_count(items + it, after=t_stop) >= 20)
        st = src.status
    finally:
        src.close()
        standin.stop()
    assert st.state == "connected" and len(st.gaps) == 1 and st.gaps[0] > 0
    assert st.epochs == [] and st.timestamp_shift == 0.0  # the clock kept running: nothing re-based
    g = [i.timestamp for i in items if isinstance(i, GazeSample)]
    assert g == sorted(g) and _gaze_count(items, after=t_stop) >= 20
    assert st.dropped.get("out_of_order", 0) == 0


@pytest.mark.parametrize("threaded", [False, True])
def test_restarted_capture_with_its_clock_near_zero_starts_a_new_epoch(threaded: bool) -> None:
    """A new Capture on the same Pupil Remote port whose clock starts at 0 (the old one was at
    ~1000): gaze flows again at once, re-based onto the old timeline, nothing is dropped."""
    first = PupilCaptureStandIn(synthetic_timeline(3.0, _still, frame_size=(160, 120), t0=1000.0), loop=True).start()
    src = PupilCapture(port=first.remote_port, heartbeat_interval=0.1, heartbeat_timeout=0.3, threaded=threaded)
    second: PupilCaptureStandIn | None = None
    items: list[Any] = []
    try:
        items += _collect(src, lambda it: _gaze_count(it) >= 20)
        first.stop()
        assert wait_until(_reading(src, lambda: src.status.state == "reconnecting", items), timeout=10)
        n_old = len(items)
        second = PupilCaptureStandIn(synthetic_timeline(3.0, _still, frame_size=(160, 120)), port=first.remote_port,
                                     loop=True).start()
        assert wait_until(_reading(src, lambda: src.status.reconnects == 1, items), timeout=10)
        epoch = src.status.epochs[0]
        # 1 s of the new Capture's clock from the re-sync: its gaze must be here
        items += _collect(src, lambda it: any(isinstance(i, GazeSample) and i.timestamp - epoch.shift >= epoch.tracker_time + 1.0
                                              for i in it))
        st = src.status
    finally:
        src.close()
        first.stop()
        if second is not None:
            second.stop()
    assert len(st.epochs) == 1 and st.reconnects == 1
    assert 990.0 < epoch.jump < 1010.0 and epoch.gap > 0 and epoch.index == 1
    assert st.timestamp_shift == epoch.shift and epoch.time == pytest.approx(epoch.tracker_time + epoch.shift)
    old = [i.timestamp for i in items[:n_old] if isinstance(i, GazeSample)]
    new = [i.timestamp for i in items[n_old:] if isinstance(i, GazeSample)]
    assert all(t >= 1000.0 for t in old + new)  # the new clock's samples live on the old timeline
    assert old + new == sorted(old + new)
    raw_new = [t - epoch.shift for t in new]
    assert raw_new and min(raw_new) < 3.0  # they are the new Capture's samples (its clock starts at 0)
    first_second = [t for t in raw_new if epoch.tracker_time <= t < epoch.tracker_time + 1.0]
    # gaze flows within 1 s of the re-sync on the new clock, and keeps flowing (200 Hz published)
    assert first_second and first_second[0] < epoch.tracker_time + 1.0 and len(first_second) >= 50
    # re-based in real time: the outage is a gap of positive length, not hundreds of seconds
    assert 0.0 < min(new) - max(old) < 30.0
    assert st.dropped.get("out_of_order", 0) == 0  # before: every sample for ~1000 s


def test_a_clock_set_back_by_another_client_starts_a_new_epoch() -> None:
    """Another client sends ``T 5`` while we stream: the data goes back ~1000 s without any
    reconnect; the source re-checks the clock at once and re-bases."""
    standin = PupilCaptureStandIn(synthetic_timeline(3.0, _still, frame_size=(160, 120), t0=1000.0), loop=True,
                                  wait_for_subscriber=True).start()
    src = PupilCapture(port=standin.remote_port, heartbeat_interval=0.5, heartbeat_timeout=1.0)
    items: list[Any] = []
    try:
        items += _collect(src, lambda it: _gaze_count(it) >= 20)
        assert request(standin.remote_port, "T 5.0") == "Timesync successful."
        assert wait_until(_reading(src, lambda: len(src.status.epochs) == 1, items), timeout=10)
        epoch = src.status.epochs[0]
        items += _collect(src, lambda it: _gaze_count(it, after=epoch.time) >= 100)
        st = src.status
    finally:
        src.close()
        standin.stop()
    assert 990.0 < epoch.jump < 1010.0 and epoch.gap == 0.0 and st.reconnects == 0
    g = [i.timestamp for i in items if isinstance(i, GazeSample)]
    assert g == sorted(g) and _gaze_count(items, after=epoch.time) >= 100
    assert 0.0 < epoch.tracker_time < 50.0  # the clock the other client set
    # only what arrived between the T and the clock check is lost (< 1 s of 200 Hz gaze)
    assert st.dropped.get("out_of_order", 0) < 200


def _raw_publisher(standin: PupilCaptureStandIn) -> zmq.Socket:
    pub = zmq.Context.instance().socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.connect(f"tcp://127.0.0.1:{standin.pub_port}")  # like a Capture plugin
    return pub


def _gaze(t: float, nx: float = 0.5, ny: float = 0.5) -> list[bytes]:
    return [b"gaze.3d.01.", pack({"topic": "gaze.3d.01.", "norm_pos": [nx, ny], "confidence": 1.0,
                                   "timestamp": t, "base_data": []})]


def test_garbage_messages_are_dropped_and_counted() -> None:
    tl = synthetic_timeline(0.01, _still, frame_size=(160, 120))  # two messages, then quiet
    standin = PupilCaptureStandIn(tl).start()
    src = PupilCapture(port=standin.remote_port, frame_size=(100, 100))
    pub = _raw_publisher(standin)
    try:
        probe_t = [1e6]

        def probed() -> bool:  # until our publisher is subscribed through the backbone
            probe_t[0] += 1
            pub.send_multipart(_gaze(probe_t[0]))
            it = src.read(0.05)
            return isinstance(it, GazeSample) and it.timestamp >= 1e6

        assert wait_until(probed, timeout=10)
        base = src.status.dropped
        t = probe_t[0] + 100
        garbage = [
            [b"gaze.3d.0."],                                          # part_count
            [b"gaze.3d.0.", b"\xc1\xc1 not msgpack"],                 # bad_msgpack
            [b"gaze.3d.0.", pack([1, 2, 3])],                          # bad_payload
            [b"gaze.3d.0.", pack({"confidence": 1.0, "timestamp": t})],  # missing_field (norm_pos)
            [b"gaze.3d.0.", pack({"norm_pos": [0.5], "confidence": 1.0, "timestamp": t})],  # bad_field
            [b"gaze.3d.0.", pack({"norm_pos": [float("nan"), 0.5], "confidence": 1.0, "timestamp": t})],  # bad_field
            [b"gaze.3d.0.", pack({"norm_pos": [0.5, 0.5], "confidence": "high", "timestamp": t})],  # bad_field
            _gaze(t) + [b"extra"],                                    # part_count
            [b"frame.world", pack({"width": 4, "height": 4, "index": 0, "timestamp": t, "format": "jpeg"})],  # part_count
            [b"frame.world", pack({"width": 4, "height": 4, "index": 0, "timestamp": t, "format": "jpeg"}),
             b"not a jpeg"],                                          # bad_image (decoder thread)
            [b"blinks", pack({"type": "offset", "confidence": 0.5, "timestamp": t})],  # unpaired_blink
            [b"blinks", pack({"type": "sideways", "confidence": 0.5, "timestamp": t})],  # bad_field
            [b"gaze.\xff\xfe", pack({})],                               # bad_topic
            _gaze(1.0),                                               # out_of_order
            [b"gaze.2d.1.", pack({"topic": "gaze.2d.1.", "norm_pos": [0.1, 0.9], "confidence": 0.7,
                                   "timestamp": t + 0.5, "base_data": []})],  # valid: 2d monocular
        ]
        for m in garbage:
            pub.send_multipart(m)
        pub.send_multipart(_gaze(t + 1, 0.25, 0.25))  # sentinel: order is kept per connection
        got = _collect(src, lambda it: any(isinstance(i, GazeSample) and i.timestamp == t + 1 for i in it))
        def decoder_done() -> bool:  # the bad JPEG is counted by the decoder thread
            src.read(0.02)
            return src.status.dropped.get("bad_image", 0) - base.get("bad_image", 0) == 1

        assert wait_until(decoder_done, 5)
        d = src.status.dropped
        delta = {k: d.get(k, 0) - base.get(k, 0) for k in d}
        assert src.status.state == "connected"
    finally:
        pub.close(0)
        src.close()
        standin.stop()
    mono2d = [i for i in got if isinstance(i, GazeSample) and i.timestamp == t + 0.5]
    assert len(mono2d) == 1 and mono2d[0].x == pytest.approx(10.0) and mono2d[0].y == pytest.approx(10.0)
    sentinel = [i for i in got if isinstance(i, GazeSample) and i.timestamp == t + 1]
    assert sentinel and (sentinel[0].x, sentinel[0].y) == (25.0, 75.0)
    assert delta == {"part_count": 3, "bad_msgpack": 1, "bad_payload": 1, "missing_field": 1, "bad_field": 4,
                     "bad_image": 1, "unpaired_blink": 1, "bad_topic": 1, "out_of_order": 1}


def test_wrong_port_is_a_clear_connection_error() -> None:
    port = free_port()
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}.*did not answer 'SUB_PORT' within 0.3 s"):
        PupilCapture(port=port, connect_timeout=0.3)


def test_pupil_sim_command_serves_the_protocol(shared_data: Path) -> None:
    import os
    import signal
    import subprocess
    import sys

    port = free_port()
    export = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    p = subprocess.Popen([sys.executable, "-m", "gazeintent.apps.cli", "pupil-sim", "--recording", str(export),
                          "--port", str(port), "--duration", "30"],
                         stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        assert p.stderr is not None
        line = p.stderr.readline()
        assert f"tcp://127.0.0.1:{port}" in line
        assert request(port, "v").endswith("standin")
        with PupilCapture(port=port) as src:
            items = _collect(src, lambda it: sum(isinstance(i, GazeSample) for i in it) >= 50)
        assert sum(isinstance(i, GazeSample) for i in items) >= 50
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0 and "published" in err


def test_a_rep_socket_that_is_not_pupil_remote_is_refused() -> None:
    import threading

    rep = zmq.Context.instance().socket(zmq.REP)
    rep.setsockopt(zmq.LINGER, 0)
    port = rep.bind_to_random_port("tcp://127.0.0.1")

    def answer() -> None:
        if rep.poll(5000):
            rep.recv()
            rep.send_string("hello")

    t = threading.Thread(target=answer, daemon=True)
    t.start()
    try:
        with pytest.raises(ConnectionError, match="answered 'SUB_PORT' with 'hello', not a port number"):
            PupilCapture(port=port, connect_timeout=2.0)
    finally:
        t.join(timeout=6)
        rep.close(0)


def test_frames_wait_for_a_busy_decoder_instead_of_replacing_each_other(
        synthetic_standin: PupilCaptureStandIn, monkeypatch: pytest.MonkeyPatch) -> None:
    """Frames that arrive while the decoder works queue up (every one is decoded); beyond the
    backlog the oldest waiting frame is dropped and counted."""
    import msgpack

    from gazeintent.adapters.sources import pupil_capture

    real = pupil_capture.decode_frame
    release, busy = threading.Event(), threading.Event()

    def slow_decode(payload: Any, data: bytes) -> Frame:
        if payload["index"] == 0:
            busy.set()
            assert release.wait(10.0)
        return real(payload, data)

    monkeypatch.setattr(pupil_capture, "decode_frame", slow_decode)
    jpeg = cv2.imencode(".jpg", np.zeros((24, 32, 3), np.uint8))[1].tobytes()
    with PupilCapture(port=synthetic_standin.remote_port, topics=("blinks",), frame_size=(32, 24),
                      frame_backlog=3) as src:
        def send(i: int) -> None:
            payload = {"topic": "frame", "width": 32, "height": 24, "index": i, "timestamp": 100.0 + i,
                       "format": "jpeg"}
            src.handle_message([b"frame.world", msgpack.packb(payload), jpeg])

        send(0)
        assert busy.wait(10.0)
        for i in range(1, 6):  # 5 arrive while frame 0 decodes: 3 may wait, 2 are dropped
            send(i)
        release.set()
        items = _collect(src, lambda it: sum(isinstance(i, Frame) for i in it) >= 4, timeout=10)
        dropped = src.status.dropped.get("frame_skipped", 0)
    assert [f.index for f in items if isinstance(f, Frame)] == [0, 3, 4, 5]
    assert dropped == 2


def test_decoded_frames_waiting_to_be_read_are_bounded(synthetic_standin: PupilCaptureStandIn) -> None:
    """A consumer that stops reading holds at most frame_backlog decoded frames (megabytes each);
    the frames after them wait as JPEGs and then drop, counted."""
    import msgpack

    jpeg = cv2.imencode(".jpg", np.zeros((24, 32, 3), np.uint8))[1].tobytes()
    with PupilCapture(port=synthetic_standin.remote_port, topics=("blinks",), frame_size=(32, 24),
                      frame_backlog=2) as src:
        for i in range(10):
            payload = {"topic": "frame", "width": 32, "height": 24, "index": i, "timestamp": 100.0 + i,
                       "format": "jpeg"}
            src.handle_message([b"frame.world", msgpack.packb(payload), jpeg])
        assert wait_until(lambda: src.status.dropped.get("frame_skipped", 0) >= 5, timeout=10)
        assert src._queue.qsize() <= 2  # decoded, waiting: no more than the backlog
        items = _collect(src, lambda it: sum(isinstance(i, Frame) for i in it)
                         + src.status.dropped.get("frame_skipped", 0) >= 10, timeout=10)
        frames = [i.index for i in items if isinstance(i, Frame)]
        dropped = src.status.dropped.get("frame_skipped", 0)
    assert len(frames) + dropped == 10 and 1 <= len(frames) <= 5
    assert frames == sorted(frames)
