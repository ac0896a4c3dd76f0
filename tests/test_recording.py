"""Session bags (rosbag2 MCAP): round trip (H.264 and JPEG frames), Foxglove annotations, crash
safety, the replay command and its annotated video."""

import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gazeintent.adapters.recording import (
    TOPICS,
    BagReader,
    BagWriter,
    Detections,
    H264Decoder,
    replay_bag,
)
from gazeintent.adapters.ros_messages import from_rosbags, typestore
from gazeintent.adapters.sources.standin import card_image
from gazeintent.apps.replay import add_arguments
from gazeintent.apps.replay import main as replay_main
from gazeintent.method.types import Decision, Detection, EyeEvent, EyeEventKind, Frame, GazeSample, Selection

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
            # the cup a lost track for a while: its unseen time is recorded too
            items.append(Detections(t, i // 7, (Detection(1.5, 2.5, 30.0, 40.0, "cup", 0.9, 41, 7, 0.05 * (i % 5)),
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
            assert np.abs(b.image.astype(int) - a.image).mean() < 6.0  # lossy (JPEG / H.264)
        else:
            assert a == b


@pytest.mark.parametrize("video", ["h264", "jpeg"])
def test_round_trip(tmp_path: Path, video: str) -> None:
    items = _session()
    bag = tmp_path / "session"
    with BagWriter(bag, flush_interval=0.05, video=video) as w:  # type: ignore[arg-type]
        for it in items:
            w.write(it)
    _assert_same(items, list(replay_bag(bag)))
    topics = BagReader(bag).topics()
    image_topic = TOPICS["video" if video == "h264" else "frame"][0]
    assert topics["/gazeintent/gaze"] == 400 and topics[image_topic] == 58
    assert topics["/gazeintent/world/annotations"] == 58
    assert TOPICS["frame" if video == "h264" else "video"][0] not in topics
    # no frames requested: the rest is identical
    assert [i for i in items if not isinstance(i, Frame)] == list(replay_bag(bag, frames=False))
    # times and indices without decoding
    assert [(i.timestamp, i.index) for i in BagReader(bag, decode=False) if isinstance(i, Frame)] == \
        [(i.timestamp, i.index) for i in items if isinstance(i, Frame)]


def test_bag_written_before_detections_had_unseen_s_still_reads(tmp_path: Path) -> None:
    """Bags from before gazeintent_msgs/Detection gained ``unseen_s`` (appended) carry the older
    definition; the reader decodes with the bag's own definitions and reports 0 s unseen."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from gazeintent.adapters.ros_messages import DEFAULT_DISTRO, MESSAGE_DEFINITIONS

    old = get_typestore(Stores[DEFAULT_DISTRO])
    for name, text in MESSAGE_DEFINITIONS.items():
        if name == "gazeintent_msgs/msg/Detection":
            assert "unseen_s" in text
            text = "\n".join(line for line in text.splitlines() if not line.startswith("float64 unseen_s"))
        old.register(get_types_from_msg(text, name))
    topic, msgtype = TOPICS["detections"]
    det = old.types["gazeintent_msgs/msg/Detection"](x0=1.0, y0=2.0, x1=30.0, y1=40.0, label="cup", score=0.9,
                                                      class_id=41, track_id=7)
    msg = old.types[msgtype](timestamp=5.0, frame_index=2, detections=[det])
    bag = tmp_path / "old"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(topic, msgtype, typestore=old)
        w.write(conn, 1, old.serialize_cdr(msg, msgtype))
    assert list(replay_bag(bag)) == [Detections(5.0, 2, (Detection(1.0, 2.0, 30.0, 40.0, "cup", 0.9, 41, 7),))]


@pytest.mark.parametrize("video", ["h264", "jpeg"])
def test_bag_is_standard_rosbag2_with_embedded_schemas(tmp_path: Path, video: str) -> None:
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "s"
    written = _session()[:60]
    with BagWriter(bag, video=video) as w:  # type: ignore[arg-type]
        for it in written:
            w.write(it)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "s_0.mcap"]
    # a generic reader decodes every topic from the schemas embedded in the bag alone
    with AnyReader([bag]) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        msgs = [(c.topic, r.deserialize(raw, c.msgtype)) for c, _, raw in r.messages()]
    assert types["/gazeintent/detections"] == "gazeintent_msgs/msg/DetectionArray"
    assert types["/gazeintent/world/annotations"] == "foxglove_msgs/msg/ImageAnnotations"
    if video == "jpeg":
        assert types["/gazeintent/world/image/compressed"] == "sensor_msgs/msg/CompressedImage"
        images = [m for t, m in msgs if t == "/gazeintent/world/image/compressed"]
        assert images and all(m.format == "jpeg" and m.header.frame_id == "world_camera" for m in images)
    else:
        assert types["/gazeintent/world/video"] == "foxglove_msgs/msg/CompressedVideo"
        videos = [m for t, m in msgs if t == "/gazeintent/world/video"]
        assert videos and all(m.format == "h264" and m.frame_id == "world_camera" for m in videos)
    ann = [m for t, m in msgs if t == "/gazeintent/world/annotations"]
    # the first frame comes before any box; later ones carry the two boxes as closed polygons
    assert not any(p.type == 2 for p in ann[0].points)
    loops = [p for p in ann[-1].points if p.type == 2]
    assert len(loops) == 2 and [(q.x, q.y) for q in loops[0].points] == [(1.5, 2.5), (30.0, 2.5), (30.0, 40.0), (1.5, 40.0)]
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
    from gazeintent.adapters.recording import BagWriter
    from gazeintent.method.types import GazeSample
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
    with BagWriter(tmp_path / "noframes", frames=False) as w:
        for it in _session()[:50]:
            w.write(it)
    assert replay_main(parser.parse_args([str(tmp_path / "noframes"), "--video", str(tmp_path / "x.mp4")])) == 1
    assert "no world" in capsys.readouterr().out and not (tmp_path / "x.mp4").exists()


def test_rerun_uses_the_method_the_bag_names(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    from gazeintent.apps.replay import rerun_method

    items = _session()  # its decisions were made by "emd"
    assert rerun_method(items) == "emd" and rerun_method(items, "kl") == "kl"
    model_made = [_with_method(it, "model") for it in items]
    assert rerun_method(model_made) == "model"
    assert rerun_method([it for it in items if not isinstance(it, Decision)]) == "default"
    bag = tmp_path / "m"
    with BagWriter(bag) as w:
        for it in model_made:
            w.write(it)
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert replay_main(parser.parse_args([str(bag), "--rerun"])) == 0
    out = capsys.readouterr().out
    assert "re-run (model; world camera: none recorded" in out
    assert replay_main(parser.parse_args([str(bag), "--rerun", "--method", "emd", "--measure", "kl"])) == 0
    assert "re-run (kl;" in capsys.readouterr().out


def test_the_world_camera_round_trips_through_camera_info_and_the_rerun_uses_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A bag written with the world camera's intrinsics carries them as a standard
    sensor_msgs/CameraInfo (once, at the first frame); the reader gives them back with the same
    lens model — rays through every pixel agree — and ``replay --rerun`` measures with them."""
    import argparse

    from gazeintent.method.camera import CameraIntrinsics, NEON_SCENE_1600x1200

    four = CameraIntrinsics(700.0, 690.0, 640.5, 361.0, 1280, 720, (-0.3, 0.1, 0.001, -0.002), name="four")
    pinhole = CameraIntrinsics(500.0, 500.0, 32.0, 24.0, 64, 48, name="pinhole")
    assert NEON_SCENE_1600x1200.dist is not None and len(NEON_SCENE_1600x1200.dist) == 8
    items = [_with_method(it, "model") for it in _session()]
    for i, cam in enumerate((NEON_SCENE_1600x1200, four, pinhole)):
        bag = tmp_path / f"cam{i}"
        with BagWriter(bag, flush_interval=0.05, camera=cam) as w:
            for it in items:
                w.write(it)
        assert BagReader(bag).topics()[TOPICS["camera_info"][0]] == 1
        assert list(replay_bag(bag, frames=False)) == [it for it in items if not isinstance(it, Frame)]
        back = BagReader(bag).camera()
        assert back is not None
        assert (back.fx, back.fy, back.cx, back.cy, back.width, back.height) == \
            (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height)
        xs, ys = np.meshgrid(np.linspace(0, cam.width, 9), np.linspace(0, cam.height, 7))
        np.testing.assert_allclose(back.pixel_to_ray(xs.ravel(), ys.ravel()), cam.pixel_to_ray(xs.ravel(), ys.ravel()),
                                   atol=1e-12)
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert replay_main(parser.parse_args([str(tmp_path / "cam2"), "--rerun"])) == 0
    assert "re-run (model; world camera: camera_info of cam2):" in capsys.readouterr().out
    plain = tmp_path / "plain"
    with BagWriter(plain) as w:
        for it in items:
            w.write(it)
    assert BagReader(plain).camera() is None and TOPICS["camera_info"][0] not in BagReader(plain).topics()


def _with_method(item: object, method: str) -> object:
    """``item`` with its decision's method renamed (other items unchanged)."""
    import dataclasses

    return dataclasses.replace(item, method=method) if isinstance(item, Decision) else item


# -- H.264 frames --------------------------------------------------------------------------

def _nal_types(data: bytes) -> list[int]:
    """NAL unit types of an Annex B byte stream (start codes 00 00 01 / 00 00 00 01)."""
    out, i = [], 0
    while (j := data.find(b"\x00\x00\x01", i)) >= 0:
        out.append(data[j + 3] & 0x1F)
        i = j + 3
    return out


def test_h264_every_split_starts_with_a_keyframe_and_decodes_alone(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "v"
    frames = [Frame(10.0 + i / 30, i, card_image(96, 64, i)) for i in range(45)]
    with BagWriter(bag, flush_interval=1000.0) as w:  # splits made by hand: every 10 frames
        for f in frames:
            w.write(f)
            if f.index % 10 == 9:
                w.flush()
    splits = sorted(bag.glob("*.mcap"))
    assert len(splits) == 5
    store = typestore()
    seen = 0
    for split in splits:
        with Reader(split) as r:  # one MCAP file on its own, without the others or metadata.yaml
            msgs = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in r.messages()
                    if c.topic == TOPICS["video"][0]]
        first = _nal_types(bytes(msgs[0].data))
        assert first[0] == 7 and 8 in first and 5 in first  # SPS, PPS, IDR slice
        assert all(5 not in _nal_types(bytes(m.data)) for m in msgs[1:])  # the rest are P frames
        dec = H264Decoder()  # a fresh decoder: nothing from earlier splits
        for m in msgs:
            (img,) = dec.decode(m.data)
            ref = frames[seen].image
            assert img.shape == ref.shape and np.abs(img.astype(int) - ref).mean() < 6.0
            t = m.timestamp.sec + m.timestamp.nanosec * 1e-9
            assert abs(t - frames[seen].timestamp) < 1e-9
            seen += 1
    assert seen == len(frames)


def test_frame_rate_and_quality_settings(tmp_path: Path) -> None:
    frames = [Frame(5.0 + i / 30, i, card_image(160, 120, i)) for i in range(90)]  # 3 s at 30 fps
    sizes = {}
    for name, kw in {"every": {}, "10hz": {"frame_rate": 10.0}, "crf40": {"quality": 40},
                     "jpeg": {"video": "jpeg", "quality": 60}}.items():
        bag = tmp_path / name
        with BagWriter(bag, annotations=False, **kw) as w:
            for f in frames:
                w.write(f)
        got = [i for i in replay_bag(bag) if isinstance(i, Frame)]
        sizes[name] = sum(p.stat().st_size for p in bag.glob("*.mcap"))
        if name == "10hz":
            assert [g.index for g in got] == list(range(0, 90, 3)) and w.skipped_frames == 60
        else:
            assert [g.index for g in got] == list(range(90))
        for g in got:  # exact times, the right image
            assert g.timestamp == frames[g.index].timestamp
            assert np.abs(g.image.astype(int) - frames[g.index].image).mean() < 8.0
    assert sizes["10hz"] < 0.6 * sizes["every"] and sizes["crf40"] < sizes["every"]
    with pytest.raises(ValueError, match="0..51"):
        BagWriter(tmp_path / "x", quality=60)
    with pytest.raises(ValueError, match="even frame sizes"):
        with BagWriter(tmp_path / "odd") as w:
            w.write(Frame(0.0, 0, np.zeros((9, 16, 3), np.uint8)))
    with pytest.raises(ValueError, match="frame_rate"):
        BagWriter(tmp_path / "y", frame_rate=0)


def test_run_options_reach_the_writer() -> None:
    import argparse

    from gazeintent.apps.live import add_arguments as run_arguments
    from gazeintent.apps.live import bag_writer_options

    parser = argparse.ArgumentParser()
    run_arguments(parser)
    args = parser.parse_args(["--source", "sim", "--record", "b", "--bag-video", "jpeg", "--bag-frame-rate", "10",
                              "--bag-quality", "70"])
    assert bag_writer_options(args) == {"video": "jpeg", "frame_rate": 10.0, "quality": 70}
    assert bag_writer_options(parser.parse_args(["--source", "sim"])) == {"video": "h264", "frame_rate": None,
                                                                          "quality": None}


# -- Foxglove image annotations ------------------------------------------------------------

def test_foxglove_annotations_bytes_round_trip_and_content(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "fox"
    t0 = 1_765_000_000.25
    boxes = (Detection(10.0, 20.0, 110.0, 90.0, "cup", 0.9, 41, 7), Detection(150.0, 30.0, 200.0, 80.0, "book", 0.5, 73, 9))
    with BagWriter(bag, video="h264") as w:
        for i in range(60):
            ts = t0 + i * 0.005
            w.write(GazeSample(ts, 40.0 + i, 50.0, 0.9))
            if i == 20:
                w.write(Detections(ts, 0, boxes))
                w.write(Decision(ts, 7, {7: 0.125, 9: math.inf}, "emd", "cup"))
            if i == 40:
                w.write(Selection(ts, 7, "cup", 0.9, ts - 0.6, ts - 0.05))
        frame_t = t0 + 59 * 0.005
        w.write(Frame(frame_t, 3, card_image(320, 240, 3)))
    store = typestore()
    with Reader(bag) as r:
        raws = {c.topic: (c, raw) for c, _, raw in r.messages()}
    conn, raw = raws[TOPICS["annotations"][0]]
    assert conn.msgtype == "foxglove_msgs/msg/ImageAnnotations"
    m = store.deserialize_cdr(raw, conn.msgtype)
    # the bytes are what an independent CDR implementation (cyclonedds, in the struct made from the
    # same definition) makes of the same values, and round-trip
    assert bytes(raw) == from_rosbags(m).serialize()
    assert bytes(store.serialize_cdr(m, conn.msgtype)) == bytes(raw)
    vconn, vraw = raws[TOPICS["video"][0]]
    v = store.deserialize_cdr(vraw, vconn.msgtype)
    assert bytes(vraw) == from_rosbags(v).serialize()
    # Foxglove pairs annotations with the image of the same time stamp
    stamps = {(a.timestamp.sec, a.timestamp.nanosec) for a in [*m.circles, *m.points, *m.texts]}
    assert stamps == {(v.timestamp.sec, v.timestamp.nanosec)}
    assert abs(v.timestamp.sec + v.timestamp.nanosec * 1e-9 - frame_t) < 1e-6
    # content: two box outlines (the target drawn thicker), the gaze trail, the gaze point, labels
    loops = [p for p in m.points if p.type == 2]
    assert [[(q.x, q.y) for q in p.points] for p in loops] == [[(b.x0, b.y0), (b.x1, b.y0), (b.x1, b.y1), (b.x0, b.y1)]
                                                                for b in boxes]
    assert loops[0].thickness > loops[1].thickness
    (trail,) = [p for p in m.points if p.type == 3]
    assert len(trail.points) == 30 and (trail.points[-1].x, trail.points[-1].y) == (99.0, 50.0)
    assert (trail.points[0].x, trail.points[0].y) == (40.0, 50.0)  # 0.5 s of gaze, thinned
    assert any(abs(c.position.x - 99.0) < 1e-9 and c.diameter > 0 for c in m.circles)
    texts = [x.text for x in m.texts]
    assert "#7 cup d=0.125 TARGET" in texts and "#9 book d=inf" in texts
    assert "SELECTED #7 cup" in texts


# -- replay --video ---------------------------------------------------------------------------

def _video_session(tmp_path: Path) -> tuple[Path, list]:
    """A synthetic session with 320×240 frames: gaze sweeping right, one box, a selection."""
    items: list = []
    box = Detection(100.0, 60.0, 220.0, 180.0, "cup", 0.9, 41, 3)
    for i in range(300):  # 1.5 s of 200 Hz gaze, frames at 30 fps
        t = 50.0 + i / 200
        items.append(GazeSample(t, 60.0 + i * 0.6, 120.0, 0.95))
        if i % 7 == 0:
            items.append(Frame(t, i // 7, card_image(320, 240, i // 7)))
            items.append(Detections(t, i // 7, (box,)))
        target = 3 if box.contains(60.0 + i * 0.6, 120.0) else None
        items.append(Decision(t, target, {3: 0.1 if target else 0.9}, "emd", "cup" if target else None))
    items.append(Selection(50.8, 3, "cup", 0.9, 50.3, 50.75))
    items.sort(key=lambda it: it.timestamp)
    bag = tmp_path / "vid"
    with BagWriter(bag) as w:
        for it in items:
            w.write(it)
    return bag, items


def _read_mp4(path: Path) -> list[np.ndarray]:
    import cv2

    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(f)
    cap.release()
    return out


def test_replay_video_draws_the_recorded_session(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    bag, items = _video_session(tmp_path)
    frames = [i for i in items if isinstance(i, Frame)]
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    mp4 = tmp_path / "out.mp4"
    assert replay_main(parser.parse_args([str(bag), "--video", str(mp4)])) == 0
    assert f"annotated video ({len(frames)} frames)" in capsys.readouterr().out
    video = _read_mp4(mp4)
    assert len(video) == len(frames) and video[0].shape == (240, 320, 3)

    def green(img: np.ndarray, x: int, y: int) -> bool:  # the target colour, BGR ≈ (51, 242, 26)
        patch = img[y - 1: y + 2, x - 1: x + 2].reshape(-1, 3).astype(int)
        return bool(((patch[:, 1] > 180) & (patch[:, 2] < 120) & (patch[:, 0] < 120)).any())

    def red(img: np.ndarray, x: int, y: int, r_: int = 6) -> bool:  # the gaze ring around (x, y)
        patch = img[y - r_ - 2: y + r_ + 3, x - r_ - 2: x + r_ + 3].reshape(-1, 3).astype(int)
        return bool(((patch[:, 2] > 180) & (patch[:, 1] < 90) & (patch[:, 0] < 90)).any())

    for k, f in enumerate(frames):
        gx = 60.0 + (f.timestamp - 50.0) * 200 * 0.6
        on_box = 100.0 <= gx <= 220.0
        # the box's left edge mid-height is green exactly when the gaze (hence the decision) is on it
        assert green(video[k], 100, 90) == on_box, (k, gx)
        assert red(video[k], int(round(gx)), 120), (k, gx)
    # the selection banner (yellow) shows during the second after the selection, not before
    def yellow_banner(img: np.ndarray) -> bool:
        top = img[:40, 100:220].reshape(-1, 3).astype(int)
        return bool(((top[:, 2] > 200) & (top[:, 1] > 170) & (top[:, 0] < 80)).mean() > 0.2)

    for k, f in enumerate(frames):
        assert yellow_banner(video[k]) == (50.8 <= f.timestamp <= 51.8), (k, f.timestamp)


# -- the real Neon clip -----------------------------------------------------------------------

def _neon_items(d: Path) -> tuple[list, list[np.ndarray], dict[int, tuple[float, float, float, float]]]:
    """The Neon clip as the live loop records it: frames, 200 Hz gaze, the hand-drawn phone box of
    each frame (track 1, tests/data/boxes_hand_neon_scene_phone_clip.csv via gazeintent.apps.realdata)
    and a decision per sample (gaze inside the box or not)."""
    from gazeintent.apps.realdata import NEON_CLIP, load_clip

    clip = load_clip(NEON_CLIP, d.parent)
    frames = [clip.frame(i) for i in range(clip.n_frames)]
    boxes = {i: (b.x0, b.y0, b.x1, b.y1) for i, objs in enumerate(clip.boxes) for b in [objs["cell phone"]]}
    events: list = []
    for i, ft in enumerate(clip.frame_timestamps.tolist()):
        events.append((ft, 0, Frame(ft, i, frames[i])))
        events.append((ft, 1, Detections(ft, i, (Detection(*boxes[i], "cell phone", 1.0, 67, 1),))))
    for s, f in zip(clip.samples, clip.sample_frame.tolist()):
        b = boxes[f]
        inside = b[0] <= s.x <= b[2] and b[1] <= s.y <= b[3]
        events.append((s.timestamp, 2, s))
        events.append((s.timestamp, 3, Decision(s.timestamp, 1 if inside else None, {1: 0.1 if inside else 0.9},
                                                "inside", "cell phone" if inside else None)))
    events.sort(key=lambda e: (e[0], e[1]))
    return [e[2] for e in events], frames, boxes


@pytest.mark.timeout(400)  # 144 frames of 1600×1200 encoded three times on a shared machine
def test_real_neon_clip_h264_bag_is_small_and_faithful(shared_data: Path, tmp_path: Path) -> None:
    import cv2

    items, frames, boxes = _neon_items(shared_data / "neon_scene_phone_clip")
    sizes = {}
    for video in ("h264", "jpeg"):
        with BagWriter(tmp_path / video, video=video) as w:  # type: ignore[arg-type]
            for it in items:
                w.write(it)
        sizes[video] = sum(p.stat().st_size for p in (tmp_path / video).glob("*.mcap"))
    assert sizes["h264"] < 0.15 * sizes["jpeg"], sizes  # measured: 3.5 MB vs 45.6 MB
    got = [i for i in replay_bag(tmp_path / "h264") if isinstance(i, Frame)]
    assert [(g.timestamp, g.index) for g in got] == [(i.timestamp, i.index) for i in items if isinstance(i, Frame)]
    psnr = [cv2.PSNR(frames[g.index], g.image) for g in got]
    assert np.mean(psnr) > 31.0 and min(psnr) > 28.0, (np.mean(psnr), min(psnr))  # measured 33.7, 31.1
    # the annotated replay: the phone's box is green (the target) while the gaze is on it
    import argparse

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    mp4 = tmp_path / "neon.mp4"
    assert replay_main(parser.parse_args([str(tmp_path / "h264"), "--video", str(mp4)])) == 0
    video = _read_mp4(mp4)
    assert len(video) == len(frames) == 144
    decisions = [i for i in items if isinstance(i, Decision)]
    for k in (40, 60, 90, 100, 130):
        t = got[k].timestamp
        dec = [d for d in decisions if d.timestamp <= t][-1]
        x0, y0, x1, y1 = (int(round(v)) for v in boxes[k])
        edge = video[k][(y0 + y1) // 2 - 20:(y0 + y1) // 2 + 20, x0 - 3:x0 + 4].reshape(-1, 3).astype(int)
        green = ((edge[:, 1] > 180) & (edge[:, 0] < 120) & (edge[:, 2] < 120)).mean() > 0.1
        cyan = ((edge[:, 0] > 200) & (edge[:, 1] > 150) & (edge[:, 2] < 100)).mean() > 0.1
        assert (green, cyan) == ((True, False) if dec.target == 1 else (False, True)), (k, dec.target)
