"""Session bags (rosbag2 MCAP): round trip, crash safety, the replay command."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gazeintent.sources.standin import card_image
from gazeintent.recording import BagReader, BagWriter, Detections, main as replay_main, replay_bag, add_arguments
from gazeintent.types import Decision, Detection, EyeEvent, EyeEventKind, Frame, GazeSample, Selection

pytestmark = pytest.mark.timeout(120)


def _session() -> list:
    rng = np.random.default_rng(3)
    items: list = []
    for i in range(400):
        t = 100.0 + i / 200.0
        items.append(GazeSample(t, float(rng.uniform(0, 1280)), float(rng.uniform(0, 720)), float(rng.uniform())))
        if i % 7 == 0:
            img = card_image(64, 48, i)
            items.append(Frame(t, i // 7, img))
            items.append(Detections(t, i // 7, (Detection(1.5, 2.5, 30.0, 40.0, "cup", 0.9, 41, 7),
                                               Detection(0, 0, 5, 5, "book", 0.4, 73, None))))
        if i % 3 == 0:
            target = 7 if i % 2 else None
            items.append(Decision(t, target, {7: float(rng.uniform()), 9: math.inf}, "emd",
                                  "cup" if target else None))
    items.insert(100, EyeEvent(100.3, EyeEventKind.BLINK_ONSET, 0.8))
    items.insert(140, EyeEvent(100.9, EyeEventKind.BLINK_OFFSET, 0.8))
    items.append(EyeEvent(101.9, EyeEventKind.APERTURE, 9.5))
    items.append(Selection(101.95, 7, "cup", 0.93, 100.3, 100.9))
    return items


def _assert_same(written: list, read: list) -> None:
    assert len(read) == len(written)
    for a, b in zip(written, read):
        assert type(a) is type(b)
        if isinstance(a, Frame):
            assert (a.timestamp, a.index) == (b.timestamp, b.index)
            assert b.image.shape == a.image.shape
            assert np.abs(b.image.astype(int) - a.image).mean() < 6.0  # JPEG
        else:
            assert a == b


def test_round_trip(tmp_path: Path) -> None:
    items = _session()
    bag = tmp_path / "session"
    with BagWriter(bag, flush_interval=0.05) as w:
        for it in items:
            w.write(it)
    _assert_same(items, list(replay_bag(bag)))
    topics = BagReader(bag).topics()
    assert topics["/gazeintent/gaze"] == 400 and topics["/gazeintent/world/image/compressed"] == 58
    # no frames requested: the rest is identical
    assert [i for i in items if not isinstance(i, Frame)] == list(replay_bag(bag, frames=False))


def test_bag_is_standard_rosbag2_with_embedded_schemas(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "s"
    written = _session()[:60]
    with BagWriter(bag) as w:
        for it in written:
            w.write(it)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "s_0.mcap"]
    # a generic reader decodes every topic from the schemas embedded in the bag alone
    with AnyReader([bag]) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        msgs = [(c.topic, r.deserialize(raw, c.msgtype)) for c, _, raw in r.messages()]
    assert types["/gazeintent/world/image/compressed"] == "sensor_msgs/msg/CompressedImage"
    assert types["/gazeintent/detections"] == "gazeintent_msgs/msg/DetectionArray"
    images = [m for t, m in msgs if t == "/gazeintent/world/image/compressed"]
    assert images and all(m.format == "jpeg" and m.header.frame_id == "world_camera" for m in images)
    dets = [m for t, m in msgs if t == "/gazeintent/detections"]
    assert dets[0].detections[0].label == "cup" and dets[0].detections[1].track_id == -1
    gaze = [m for t, m in msgs if t == "/gazeintent/gaze"]
    assert [g.x for g in gaze] == [i.x for i in written if isinstance(i, GazeSample)]


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as w:
        with pytest.raises(TypeError, match="cannot record a str"):
            w.write("gaze")  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="uint8"):
            w.write(Frame(1.0, 0, np.zeros((4, 4), np.float32)))
    with pytest.raises(FileExistsError, match="never overwritten"):
        BagWriter(tmp_path / "b")
    with pytest.raises(ValueError, match="is closed"):
        w.write(GazeSample(1.0, 1.0, 1.0))
    with pytest.raises(FileNotFoundError, match="no metadata.yaml"):
        BagReader(tmp_path)


CHILD = textwrap.dedent("""
    import sys, time
    from gazeintent.recording import BagWriter
    from gazeintent.types import GazeSample
    w = BagWriter(sys.argv[1], flush_interval=0.1)
    last = -1
    for i in range(1_000_000):
        w.write(GazeSample(float(i), float(i % 1280), 1.0, 0.5))
        if w.flushed != last:
            last = w.flushed
            print("flushed", last, flush=True)
        time.sleep(0.0005)
""")


def test_killed_writer_leaves_readable_bag_up_to_last_flush(tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(bag)], stdout=subprocess.PIPE, text=True, env=env)
    reported = 0
    flushes = 0
    try:
        assert p.stdout is not None
        for line in p.stdout:  # the child flushes every 0.1 s; kill it after its 4th flush
            reported = int(line.split()[1])
            flushes += reported > 0
            if flushes >= 4:
                break
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    assert p.returncode == -signal.SIGKILL
    assert reported > 0
    assert any(bag.glob(".split*"))  # the split being written when killed
    got = list(replay_bag(bag))
    # everything flushed is there, in order, unchanged
    assert len(got) >= reported
    assert got == [GazeSample(float(i), float(i % 1280), 1.0, 0.5) for i in range(len(got))]


def test_replay_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    bag = tmp_path / "s"
    with BagWriter(bag) as w:
        for it in _session():
            w.write(it)
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    png = tmp_path / "t.png"
    assert replay_main(parser.parse_args([str(bag), "--timeline", "--plot", str(png)])) == 0
    out = capsys.readouterr().out
    assert "GazeSample" in out and "400" in out
    assert "blink_onset" in out and "SELECTED track 7 (cup), closure 0.60 s" in out
    assert png.stat().st_size > 10_000
    with pytest.raises(SystemExit) as refused:  # a missing bag is refused while parsing
        parser.parse_args([str(tmp_path / "none")])
    assert refused.value.code == 2
