"""Ground truth of the real clips (tests/data/labels_*.csv, boxes_hand_*.csv), the loader and the
scoring functions of gazeintent.apps.realdata. Tests that need ../shared/data skip when it is absent."""

from __future__ import annotations

import math
import re
import struct
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from gazeintent.apps import realdata as rd
from gazeintent.apps.data_paths import DATA_ENV
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.types import GazeSample

DATA = Path(__file__).parent / "data"
N_SAMPLES = {rd.NEON_CLIP: 639, rd.PI_CLIP: 145}
N_FRAMES = {rd.NEON_CLIP: 144, rd.PI_CLIP: 58}
OBJECTS = {rd.NEON_CLIP: {"cell phone"}, rd.PI_CLIP: {f"person_{k}" for k in range(1, 6)}}
PINHOLE = CameraIntrinsics(fx=800.0, fy=800.0, cx=400.0, cy=300.0, width=800, height=600)


def _header(path: Path) -> list[str]:
    return [line[1:].strip() for line in path.read_text().splitlines() if line.startswith("#")]


# ---------------------------------------------------------------- the committed files


@pytest.mark.parametrize("clip", rd.CLIPS)
def test_label_file_parses_and_counts_match_header(clip):
    path = DATA / f"labels_{clip}.csv"
    stamps, labels, notes = rd.read_labels(path)
    assert len(stamps) == len(labels) == len(notes) == N_SAMPLES[clip]
    assert len(set(stamps)) == len(stamps)
    assert {lab for lab in labels if lab is not None} <= OBJECTS[clip] | {rd.NOTHING}
    for lab, note in zip(labels, notes):
        # a label, or no label and a reason — never both, never neither
        assert (lab is None) == (note in ("saccade", "undecided")), (lab, note)
    header = _header(path)
    assert any("LOOKING at the frames" in h for h in header)
    line = next(h for h in header if h.startswith("Counts per label:"))
    claimed = dict(re.findall(r"([\w ]+?)=(\d+)", line.removeprefix("Counts per label:")))
    claimed = {k.strip(): int(v) for k, v in claimed.items()}
    have = Counter(lab for lab in labels if lab is not None)
    for lab, n in have.items():
        assert claimed[lab] == n, lab
    unl = Counter(n for lab, n in zip(labels, notes) if lab is None)
    assert claimed["unlabelled"] == sum(unl.values())
    assert claimed["saccade"] == unl["saccade"] and claimed["undecided"] == unl["undecided"]
    assert claimed["total"] == len(labels)
    # both clips have real looks at objects, and a sizeable share is left out rather than guessed
    assert sum(have.values()) > 0.5 * len(labels) and sum(unl.values()) > 0.05 * len(labels)


@pytest.mark.parametrize("clip", rd.CLIPS)
def test_box_file_covers_every_frame_and_interpolates_its_keyframes(clip):
    path = DATA / f"boxes_hand_{clip}.csv"
    boxes = rd.read_hand_boxes(path)
    assert sorted(boxes) == list(range(N_FRAMES[clip]))
    w, h = (1600, 1200) if clip == rd.NEON_CLIP else (1088, 1080)
    for per in boxes.values():
        assert set(per) == OBJECTS[clip]
        for x0, y0, x1, y1 in per.values():
            assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h
    rows = rd._data_rows(path)
    for obj in OBJECTS[clip]:
        mine = [r for r in rows if r["object"] == obj]
        assert all(r["label"] == rd.COCO_CLASS[obj] for r in mine)
        key = [r for r in mine if r["keyframe"] == "1"]
        assert int(key[0]["frame_index"]) == 0 and int(key[-1]["frame_index"]) == N_FRAMES[clip] - 1
        kf = np.array([float(r["frame_index"]) for r in key])
        for c in ("x0", "y0", "x1", "y1"):
            kv = np.array([float(r[c]) for r in key])
            for r in mine:
                assert float(r[c]) == pytest.approx(np.interp(float(r["frame_index"]), kf, kv), abs=0.051)


# ---------------------------------------------------------------- pure functions


def test_accuracy_and_kappa_known_values():
    truth = ["a", "a", "b", "b", None, None]
    pred = ["a", "b", "b", "b", "a", None]
    assert rd.accuracy(truth, pred) == pytest.approx(0.75)
    # po = 0.75, pe = 0.5·0.25 + 0.5·0.75 = 0.5 → κ = 0.5
    assert rd.cohen_kappa(truth, pred) == pytest.approx(0.5)
    # None in pred means "nothing"
    assert rd.accuracy(["none", "a"], [None, "a"]) == 1.0
    assert math.isnan(rd.accuracy([None, None], ["a", "b"]))
    assert math.isnan(rd.cohen_kappa(["a", "a"], ["a", "a"]))
    with pytest.raises(ValueError):
        rd.accuracy(["a"], ["a", "b"])


def test_wrong_object_rate_counts_other_objects_not_misses():
    truth = ["a", "a", "a", "none", "none", None, "b"]
    pred = ["a", "b", None, "a", "none", "b", "none"]
    # wrong objects: "b" for a, "a" while looking at nothing; the misses (None, "none") do not
    # count, nor does the unlabelled sample
    assert rd.wrong_object_rate(truth, pred) == pytest.approx(2 / 6)
    assert rd.wrong_object_rate(["a"], ["a"]) == 0.0
    assert math.isnan(rd.wrong_object_rate([None], ["a"]))


def test_looks_flips_and_latency_known_values():
    t = np.arange(10) * 0.1
    truth = ["a"] * 5 + [None] + ["b"] * 4
    lk = rd.looks(t, truth)
    assert [(x.label, x.start, x.stop) for x in lk] == [("a", 0, 5), ("b", 6, 10)]
    assert lk[0].duration == pytest.approx(0.4) and lk[1].duration == pytest.approx(0.3)
    pred = ["a", "b", "a", "a", "a", "zzz", "b", "b", "b", "b"]
    # two flips inside the look at a, none inside b, none counted across the unlabelled sample
    assert rd.flips_per_second(t, truth, pred) == pytest.approx(2 / 0.7)
    assert rd.flips_per_second(t, truth, pred, min_look_s=0.35) == pytest.approx(2 / 0.4)
    lat = rd.time_to_correct(t, truth, [None, None, "a", "a", "a", "a", "c", "c", "c", "c"])
    assert [x.look.label for x in lat] == ["a", "b"]
    assert lat[0].latency == pytest.approx(0.2) and lat[1].latency is None
    # looks at nothing are left out of latencies unless asked for
    t2, tr2 = [0.0, 0.1, 0.2], ["none", "none", "a"]
    assert [x.look.label for x in rd.time_to_correct(t2, tr2, ["a", "none", "a"])] == ["a"]
    both = rd.time_to_correct(t2, tr2, ["a", "none", "a"], include_nothing=True)
    assert both[0].latency == pytest.approx(0.1) and both[1].latency == 0.0
    assert math.isnan(rd.flips_per_second([0.0], ["a"], ["a"]))


def test_offset_gaze_moves_by_the_angle():
    s = [GazeSample(0.5, 400.0, 300.0, 0.7)]
    (m,) = rd.offset_gaze(s, 2.0, 0.0, PINHOLE)
    assert m.x == pytest.approx(400.0 + 800.0 * math.tan(math.radians(2.0)))
    assert m.y == pytest.approx(300.0) and m.timestamp == 0.5 and m.confidence == 0.7
    (d,) = rd.offset_gaze(s, 0.0, 3.0, PINHOLE)
    assert d.y > 300.0 and d.x == pytest.approx(400.0)  # positive dy = down
    cam = rd.PI_WORLD_1088x1080
    pts = [GazeSample(i * 0.01, x, y) for i, (x, y) in enumerate([(100.0, 900.0), (543.6, 566.1), (1000.0, 200.0)])]
    moved = rd.offset_gaze(pts, 4.0, 0.0, cam)
    back = rd.offset_gaze(moved, -4.0, 0.0, cam)
    for a, b in zip(pts, back):
        assert (b.x, b.y) == pytest.approx((a.x, a.y), abs=1e-4)
    ang = cam.angle_between([p.x for p in pts], [p.y for p in pts], [p.x for p in moved], [p.y for p in moved])
    assert ang[1] == pytest.approx(4.0, abs=1e-6) and np.all(ang <= 4.0 + 1e-6)
    # the distortion makes the pixel shift differ across the image
    shifts = [b.x - a.x for a, b in zip(pts, moved)]
    assert max(shifts) - min(shifts) > 3.0
    assert rd.offset_gaze([], 1.0, 1.0, cam) == []


def test_saccade_mask_finds_a_synthetic_saccade():
    t = np.arange(200) * 0.005
    x = np.where(t < 0.5, 200.0, 600.0)  # 400 px ≈ 26° jump …
    ramp = (t >= 0.48) & (t < 0.5)  # … over 20 ms
    x[ramp] = 200.0 + 400.0 * (t[ramp] - 0.48) / 0.02
    rng = np.random.default_rng(0)
    samples = [GazeSample(float(a), float(b + rng.normal(0, 1)), 300.0 + float(rng.normal(0, 1))) for a, b in zip(t, x)]
    m = rd.saccade_mask(samples, PINHOLE)
    idx = np.flatnonzero(m)
    assert idx.min() >= 90 and idx.max() <= 106 and m[96:100].all()
    assert not m[:85].any() and not m[110:].any()
    v = rd.gaze_velocity_deg_s(samples, PINHOLE)
    assert v[98] > 500 and np.median(v) < 30


def test_mask_gaze_overlay_removes_a_ring():
    import cv2

    img = np.full((200, 300, 3), (40, 80, 120), np.uint8)
    img[:, 150:] = (120, 80, 40)
    marked = img.copy()
    cv2.circle(marked, (100, 100), 25, (0, 255, 255), 4)
    cv2.putText(marked, "313", (130, 105), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 160, 120), 1)
    out = rd.mask_gaze_overlay(marked, [(100.0, 100.0)])
    mask = rd.overlay_mask(img.shape, [(100.0, 100.0)]) > 0
    assert np.array_equal(out[~mask], marked[~mask])  # nothing outside the mask changes
    inside = out[mask].astype(int)
    assert not ((inside[:, 1] > 200) & (inside[:, 2] > 200)).any()  # no yellow left
    # left of the colour edge the fill is the flat colour it came from
    assert np.abs(out[100, 70].astype(int) - (40, 80, 120)).max() <= 2
    assert np.array_equal(rd.mask_gaze_overlay(marked, []), marked)
    assert rd.mask_radius_px(rd.PI_CLIP) == rd.PI_OVERLAY_RADIUS_PX > 0 and rd.mask_radius_px(rd.NEON_CLIP) == 0


def _calibration_bytes(k: np.ndarray, d: np.ndarray, crc_ok: bool = True) -> bytes:
    body = bytes([1]) + b"123456" + k.astype("<f8").tobytes() + d.astype("<f8").tobytes() + np.eye(4).astype("<f8").tobytes()
    body += 2 * (np.eye(3).astype("<f8").tobytes() + np.zeros(8).astype("<f8").tobytes() + np.eye(4).astype("<f8").tobytes())
    crc = zlib.crc32(body) ^ (0 if crc_ok else 1)
    return body + struct.pack("<I", crc)


def test_read_neon_calibration_format(tmp_path):
    k = np.array([[900.5, 0, 810.25], [0, 899.5, 600.75], [0, 0, 1]])
    d = np.array([-0.1, 0.1, 0.0, 0.0, 0.0, 0.2, 0.05, 0.02])
    p = tmp_path / "calibration.bin"
    p.write_bytes(_calibration_bytes(k, d))
    assert p.stat().st_size == 803
    cam = rd.read_neon_calibration(p)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (900.5, 899.5, 810.25, 600.75)
    assert cam.dist == pytest.approx(tuple(d)) and "123456" in cam.name
    p.write_bytes(_calibration_bytes(k, d, crc_ok=False))
    with pytest.raises(ValueError, match="CRC"):
        rd.read_neon_calibration(p)
    p.write_bytes(b"\x01" * 100)
    with pytest.raises(ValueError):
        rd.read_neon_calibration(p)


def test_missing_data_names_the_env_var(tmp_path, monkeypatch):
    monkeypatch.setenv(DATA_ENV, str(tmp_path / "nope"))
    with pytest.raises(FileNotFoundError, match=DATA_ENV):
        rd.load_clip(rd.NEON_CLIP)
    monkeypatch.setenv(DATA_ENV, str(tmp_path))
    with pytest.raises(FileNotFoundError, match=DATA_ENV):
        rd.load_clip(rd.PI_CLIP)
    with pytest.raises(ValueError):
        rd.load_clip("no_such_clip", data_dir=tmp_path)


# ---------------------------------------------------------------- against the real recordings


def _clip(shared_data: Path, name: str) -> rd.RealClip:
    if not (shared_data / name).is_dir():
        pytest.skip(f"{name} not in {shared_data}")
    return rd.load_clip(name, data_dir=shared_data)


def _box_distance(x: float, y: float, b) -> float:
    return math.hypot(max(b.x0 - x, 0.0, x - b.x1), max(b.y0 - y, 0.0, y - b.y1))


@pytest.mark.parametrize("clip", rd.CLIPS)
def test_labelled_samples_lie_on_their_objects(shared_data, clip):
    c = _clip(shared_data, clip)
    assert len(c.samples) == len(c.labels) == N_SAMPLES[clip]
    for i, (s, lab) in enumerate(zip(c.samples, c.labels)):
        if lab is None:
            continue
        per = c.boxes[int(c.sample_frame[i])]
        if lab == rd.NOTHING:
            # looking at nothing: clearly away from every boxed object
            assert min(_box_distance(s.x, s.y, b) for b in per.values()) >= 40.0, i
        else:
            # looking at an object: on its hand box (a few px of slack for the box's edge)
            assert _box_distance(s.x, s.y, per[lab]) <= 10.0, (i, lab)


@pytest.mark.parametrize("clip", rd.CLIPS)
def test_saccades_are_unlabelled(shared_data, clip):
    c = _clip(shared_data, clip)
    sac = rd.saccade_mask(c.samples, c.camera)
    assert sac.sum() >= 10
    for i in np.flatnonzero(sac):
        # inside a stretch left out by eye ("undecided") the note says that instead
        assert c.labels[i] is None and c.label_notes[i] in ("saccade", "undecided"), i
    noted = np.array([n == "saccade" for n in c.label_notes])
    assert np.array_equal(noted & ~sac, np.zeros_like(sac))  # "saccade" only where the rule says so


def test_neon_loader_round_trip(shared_data):
    import csv

    c = _clip(shared_data, rd.NEON_CLIP)
    assert c.n_frames == 144 and c.frame_timestamps[0] == 0.0
    assert np.all(np.diff(c.frame_timestamps) > 0)
    # gaze starts ~1.06 s after the first frame (README), in frame 32
    assert 1.0 < c.samples[0].timestamp < 1.1 and c.sample_frame[0] == 32
    with (c.path / "gaze.csv").open() as fh:
        first = next(csv.DictReader(fh))
    assert (c.samples[0].x, c.samples[0].y) == (float(first["gaze_x_px"]), float(first["gaze_y_px"]))
    assert all(s.confidence == 1.0 for s in c.samples)  # worn == 255 throughout
    # K from calibration.bin matches the README's
    assert (c.camera.fx, c.camera.fy, c.camera.cx, c.camera.cy) == pytest.approx((889.71, 889.47, 817.06, 612.89), abs=0.01)
    f100 = c.frame(100).copy()
    f40 = c.frame(40).copy()  # seeks back
    assert f40.shape == (1200, 1600, 3) and f40.dtype == np.uint8
    fresh = rd.load_clip(rd.NEON_CLIP, data_dir=shared_data, cache_size=2)
    seq = [fresh.frame(i) for i in range(41)]  # sequential decoding
    assert np.array_equal(seq[40], f40) and not np.array_equal(f40, f100)
    assert len(fresh._cache) <= 2
    d = c.boxes[60]["cell phone"]
    assert d.label == "cell phone" and d.track_id == c.object_ids["cell phone"]
    assert c.masked_frame(10) is c.frame(10) and len(c.overlay_points(10)) == 0
    c.close()
    fresh.close()


def test_pi_loader_round_trip_and_overlay_mask(shared_data):
    import csv

    import cv2

    c = _clip(shared_data, rd.PI_CLIP)
    assert c.n_frames == 58 and len(c.samples) == 145
    with (c.path / "gaze_positions.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    s0 = c.samples[0]
    assert s0.x == pytest.approx(float(rows[0]["norm_pos_x"]) * 1088)
    assert s0.y == pytest.approx((1.0 - float(rows[0]["norm_pos_y"])) * 1080)  # origin bottom-left
    assert list(c.overlay_frame) == [int(r["world_index"]) - 1910 for r in rows]
    assert {d.label for per in c.boxes for d in per.values()} == {"person"}
    assert sorted(c.object_ids) == sorted(OBJECTS[rd.PI_CLIP])

    def yellow_near_gaze(img: np.ndarray, pts: np.ndarray) -> int:
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        ys, xs = np.nonzero((hsv[..., 0] >= 22) & (hsv[..., 0] <= 38) & (hsv[..., 1] > 150) & (hsv[..., 2] > 170))
        if len(xs) == 0:
            return 0
        d = np.min(np.hypot(xs[:, None] - pts[None, :, 0], ys[:, None] - pts[None, :, 1]), axis=1)
        return int((d < 60).sum())

    for f in (4, 26, 40, 56):  # frames with a fixation ring drawn
        pts = c.overlay_points(f, previous=0)
        assert yellow_near_gaze(c.frame(f), pts) > 300
        assert yellow_near_gaze(c.masked_frame(f), pts) <= 5
