"""Replaying real Pupil Player and Neon recordings through the source interface gives exactly
what reading their files directly gives."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from gazeintent.adapters.sources import EndOfStream, NeonRecording, PupilRecording
from gazeintent.adapters.sources.base import OrderGuard
from gazeintent.method.types import EyeEvent, EyeEventKind, Frame, GazeSample

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def neon_extra() -> None:
    """NeonRecording reads through pupil-labs-neon-recording; skip without the extra."""
    pytest.importorskip("pupil_labs.neon_recording", reason="the neon extra is not installed "
                        "(pip install 'gazeintent[neon]')")


def _csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def test_pupil_export_matches_csv(shared_data: Path) -> None:
    export = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    g = _csv(export / "gaze_positions.csv")
    b = _csv(export / "blinks.csv")
    rec = PupilRecording(export, speed=None)
    items = list(rec)
    gaze = [i for i in items if isinstance(i, GazeSample)]
    eye = [i for i in items if isinstance(i, EyeEvent)]
    assert len(gaze) == len(g["gaze_timestamp"]) == 2054
    np.testing.assert_array_equal([s.timestamp for s in gaze], g["gaze_timestamp"].astype(float))
    np.testing.assert_allclose([s.x for s in gaze], g["norm_pos_x"].astype(float) * 1280, rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.y for s in gaze], (1 - g["norm_pos_y"].astype(float)) * 720, rtol=0, atol=1e-9)
    np.testing.assert_array_equal([s.confidence for s in gaze], g["confidence"].astype(float))
    onsets = [e.timestamp for e in eye if e.kind is EyeEventKind.BLINK_ONSET]
    offsets = [e.timestamp for e in eye if e.kind is EyeEventKind.BLINK_OFFSET]
    np.testing.assert_array_equal(onsets, b["start_timestamp"].astype(float))
    np.testing.assert_array_equal(offsets, b["end_timestamp"].astype(float))
    # merged stream is in time order, and the recording is exhausted afterwards
    ts = [i.timestamp for i in items]
    assert ts == sorted(ts)
    with pytest.raises(EndOfStream):
        rec.read()
    assert rec.status.state == "finished" and rec.status.received["gaze"] == 2054
    assert len(rec.fixations) == 36


def test_pupil_export_options(shared_data: Path) -> None:
    export = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    conf = _csv(export / "gaze_positions.csv")["confidence"].astype(float)
    kept = [i for i in PupilRecording(export, speed=None, min_confidence=0.6) if isinstance(i, GazeSample)]
    assert len(kept) == int((conf >= 0.6).sum()) and all(s.confidence >= 0.6 for s in kept)
    small = [i for i in PupilRecording(export, frame_size=(640, 480), speed=None) if isinstance(i, GazeSample)]
    big = [i for i in PupilRecording(export, speed=None) if isinstance(i, GazeSample)]
    assert small[0].x == pytest.approx(big[0].x / 2) and small[0].y == pytest.approx(big[0].y * 480 / 720)
    assert sum(isinstance(i, GazeSample) for i in PupilRecording(
        shared_data / "pupil_tutorials_core_export" / "rec_B_velocity", speed=None)) == 9302


def test_pupil_export_with_world_video(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    export = tmp_path / "exports" / "000"
    export.mkdir(parents=True)
    with open(src / "gaze_positions.csv", newline="") as f:
        lines = f.readlines()
    (export / "gaze_positions.csv").write_text("".join(lines[:200]))
    g = _csv(export / "gaze_positions.csv")
    t = g["gaze_timestamp"].astype(float)
    wts = np.arange(t[0], t[-1], 1 / 30.0)
    np.save(export / "world_timestamps.npy", wts)
    vw = cv2.VideoWriter(str(export / "world.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30, (320, 240))
    assert vw.isOpened()
    for i in range(len(wts)):
        vw.write(np.full((240, 320, 3), (i * 7) % 255, np.uint8))
    vw.release()
    rec = PupilRecording(export, speed=None)
    assert rec.has_video and rec.frame_size == (320, 240)
    items = list(rec)
    frames = [i for i in items if isinstance(i, Frame)]
    gaze = [i for i in items if isinstance(i, GazeSample)]
    assert [f.index for f in frames] == list(range(len(wts)))
    np.testing.assert_array_equal([f.timestamp for f in frames], wts)
    assert all(f.image.shape == (240, 320, 3) for f in frames)
    assert abs(int(frames[5].image.mean()) - 35) <= 3  # the frame written as grey level 5·7
    np.testing.assert_allclose([s.x for s in gaze], g["norm_pos_x"].astype(float) * 320)


def test_pupil_export_bad_files(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink" / "gaze_positions.csv"
    lines = src.read_text().splitlines(keepends=True)
    (tmp_path / "gaze_positions.csv").write_text(lines[0] + lines[5] + lines[3] + lines[6])
    with pytest.raises(ValueError, match="out-of-order timestamps at row 1"):
        PupilRecording(tmp_path)
    (tmp_path / "gaze_positions.csv").write_text("gaze_timestamp,confidence\n1.0,0.5\n")
    with pytest.raises(ValueError, match=r"missing column\(s\) \['world_index', 'norm_pos_x', 'norm_pos_y'\]"):
        PupilRecording(tmp_path)
    with pytest.raises(FileNotFoundError, match="no gaze_positions.csv"):
        PupilRecording(tmp_path / "nowhere")


def test_neon_clip_matches_csv(shared_data: Path, neon_extra: None) -> None:
    clip = shared_data / "neon_scene_phone_clip"
    g = _csv(clip / "gaze.csv")
    fts = _csv(clip / "scene_frame_timestamps.csv")["timestamp_ns"].astype(np.int64)
    rec = NeonRecording(clip / "raw", speed=None)
    assert rec.frame_size == (1600, 1200) and not rec.has_aperture  # format 2.3: 14-field eye_state
    items = list(rec)
    gaze = [i for i in items if isinstance(i, GazeSample)]
    frames = [i for i in items if isinstance(i, Frame)]
    assert len(gaze) == 639 and len(frames) == 144 == len(fts)
    np.testing.assert_array_equal([s.timestamp for s in gaze], g["timestamp_ns"].astype(np.int64) * 1e-9)
    # the CSV rounds the float32 pixels to 3 decimals
    np.testing.assert_allclose([s.x for s in gaze], g["gaze_x_px"].astype(float), atol=6e-4)
    np.testing.assert_allclose([s.y for s in gaze], g["gaze_y_px"].astype(float), atol=6e-4)
    np.testing.assert_array_equal([s.confidence for s in gaze], (g["worn"].astype(int) == 255).astype(float))
    np.testing.assert_array_equal([f.timestamp for f in frames], fts * 1e-9)
    assert [f.index for f in frames] == list(range(144))
    assert frames[40].image.shape == (1200, 1600, 3)
    assert not np.array_equal(frames[0].image, frames[100].image)
    ts = [i.timestamp for i in items]
    assert ts == sorted(ts)


def test_neon_demo_blinks_and_aperture(shared_data: Path, neon_extra: None) -> None:
    raw = shared_data / "neon_demo_recording" / "raw"
    b = _csv(shared_data / "neon_demo_recording" / "blinks.csv")
    rec = NeonRecording(raw, speed=None)
    assert rec.has_aperture and rec.frame_size is None  # no video in this one
    eye = [i for i in rec if isinstance(i, EyeEvent)]
    on = [e.timestamp for e in eye if e.kind is EyeEventKind.BLINK_ONSET]
    off = [e.timestamp for e in eye if e.kind is EyeEventKind.BLINK_OFFSET]
    np.testing.assert_array_equal(on, b["start_timestamp_ns"].astype(np.int64) * 1e-9)
    np.testing.assert_array_equal(off, b["end_timestamp_ns"].astype(np.int64) * 1e-9)
    es = np.fromfile(raw / "eye_state ps1.raw", dtype="<f4").reshape(-1, 20)
    ap = [e.value for e in eye if e.kind is EyeEventKind.APERTURE]
    np.testing.assert_allclose(ap, (es[:, 16].astype(float) + es[:, 19]) / 2)
    # eyes closed during a blink: the aperture there is below the recording's median
    t_ap = np.array([e.timestamp for e in eye if e.kind is EyeEventKind.APERTURE])
    inside = (t_ap > on[0]) & (t_ap < off[0])
    assert np.array(ap)[inside].mean() < np.median(ap)


def test_neon_bad_folder(tmp_path: Path, shared_data: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no 'gaze ps<N>.raw'"):
        NeonRecording(tmp_path)
    raw = shared_data / "neon_scene_phone_clip" / "raw"
    for name in ("gaze ps1.raw", "gaze ps1.time"):
        shutil.copy(raw / name, tmp_path / name)
    with open(tmp_path / "gaze ps1.raw", "ab") as f:
        f.write(b"\0\0\0\0")
    with pytest.raises(ValueError, match="1279 float32 values for 639 timestamps"):
        NeonRecording(tmp_path)


def test_order_guard_policies() -> None:
    g = OrderGuard("drop")
    assert g.admit(GazeSample(1.0, 0, 0)) and g.admit(GazeSample(1.0, 0, 0))
    assert not g.admit(GazeSample(0.5, 0, 0))
    assert g.admit(EyeEvent(0.2, EyeEventKind.BLINK_ONSET))  # streams are independent
    r = OrderGuard("raise")
    r.admit(GazeSample(2.0, 0, 0))
    with pytest.raises(ValueError, match="out-of-order gaze timestamp: 1.0 after 2.0"):
        r.admit(GazeSample(1.0, 0, 0))


def test_neon_realtime_without_the_extra_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from gazeintent.adapters.sources import NeonRealtime

    monkeypatch.setitem(sys.modules, "pupil_labs.realtime_api", None)  # as if not installed
    with pytest.raises(ImportError, match=r"pip install 'gazeintent\[neon\]' \(package pupil-labs-realtime-api;"):
        NeonRealtime(address="127.0.0.1")
