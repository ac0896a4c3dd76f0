"""NeonRecording on top of Pupil Labs' pupil-labs-neon-recording: multi-part order, the 200 Hz
gaze stream, each module's own calibration, Neon's fixations/saccades, and the error without the
extra. Recordings in ../shared/data; derived copies are built in tmp_path, never in the repo."""

from __future__ import annotations

import csv
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from gazeintent.adapters.sources.neon import (
    NEON_EXTRA_INSTALL,
    NeonRecording,
    read_neon_calibration,
)
from gazeintent.method.types import EyeEvent, EyeEventKind, Frame, GazeSample

pytestmark = pytest.mark.timeout(300)

CLIP = "neon_scene_phone_clip"
DEMO = "neon_demo_recording"
VIDEO = "Neon Scene Camera v1 {}.mp4"


@pytest.fixture(scope="module")
def neon_extra() -> object:
    """Pupil Labs' reader; skips the test when the ``neon`` extra is not installed."""
    return pytest.importorskip("pupil_labs.neon_recording",
                               reason=f"the neon extra is not installed ({NEON_EXTRA_INSTALL})")


def _csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def _write_times(path: Path, t_ns: np.ndarray) -> None:
    np.asarray(t_ns, dtype="<i8").tofile(path)


def _read_times(path: Path) -> np.ndarray:
    return np.fromfile(path, dtype="<i8")


def _multipart_copy(raw: Path, dest: Path, n_parts: int) -> tuple[np.ndarray, np.ndarray]:
    """``n_parts`` parts ps1…psN, each the clip's one part with its timestamps shifted past the
    previous part (the video symlinked). Returns (frame times, gaze times) in ns, in part order."""
    dest.mkdir()
    for name in ("calibration.bin", "info.json"):
        (dest / name).symlink_to(raw / name)
    streams = {name: _read_times(raw / f"{name} ps1.time") for name in ("gaze", "eye_state", "Neon Scene Camera v1")}
    t0 = min(int(t[0]) for t in streams.values())
    span = max(int(t[-1]) for t in streams.values()) - t0 + 1_000_000_000  # a 1 s pause between parts
    frames, gaze = [], []
    for k in range(1, n_parts + 1):
        shift = (k - 1) * span
        part = f"ps{k}"
        for name, t in streams.items():
            _write_times(dest / f"{name} {part}.time", t + shift)
        for name in ("gaze", "eye_state", "worn"):
            (dest / f"{name} {part}.raw").symlink_to(raw / f"{name} ps1.raw")
        (dest / VIDEO.format(part)).symlink_to(raw / VIDEO.format("ps1"))
        frames.append(streams["Neon Scene Camera v1"] + shift)
        gaze.append(streams["gaze"] + shift)
    return np.concatenate(frames), np.concatenate(gaze)


@pytest.mark.slow  # decodes 11 × 144 frames of 1600×1200 (~13 s of CPU)
def test_eleven_parts_replay_in_time_order_with_running_indices(shared_data: Path, neon_extra: object,
                                                                tmp_path: Path) -> None:
    raw = shared_data / CLIP / "raw"
    rec_dir = tmp_path / "eleven"
    frame_ns, gaze_ns = _multipart_copy(raw, rec_dir, 11)
    rec = NeonRecording(rec_dir, speed=None)
    assert rec.parts == [f"ps{k}" for k in range(1, 12)]  # numeric, not ps1, ps10, ps11, ps2 …
    assert rec.n_frames == 11 * 144 and rec.n_gaze == 11 * 639
    # streamed, keeping only a few images: 1584 frames of 1600x1200 would need 9 GB
    keep = {0, 77, 143, 144, 10 * 144 + 77}
    ts, frames, gaze, images = [], [], [], {}
    for item in rec:
        ts.append(item.timestamp)
        if isinstance(item, Frame):
            frames.append((item.index, item.timestamp))
            if item.index in keep:
                images[item.index] = item.image
        elif isinstance(item, GazeSample):
            gaze.append(item)
    assert ts == sorted(ts)
    assert [i for i, _ in frames] == list(range(11 * 144))
    np.testing.assert_array_equal([t for _, t in frames], frame_ns * 1e-9)
    np.testing.assert_array_equal([g.timestamp for g in gaze], gaze_ns * 1e-9)
    # the first frame of part 2 is index 144 and shows the video's first frame again (same file)
    assert frames[144][1] == frame_ns[144] * 1e-9 > frames[143][1]
    np.testing.assert_array_equal(images[144], images[0])
    np.testing.assert_array_equal(images[10 * 144 + 77], images[77])
    assert not np.array_equal(images[143], images[144])
    # every part's gaze is the clip's gaze again
    one = [(g.x, g.y) for g in gaze[:639]]
    assert [(g.x, g.y) for g in gaze[5 * 639:6 * 639]] == one
    rec.close()


def test_frames_match_pupil_labs_reader_and_opencv(shared_data: Path, neon_extra: object) -> None:
    """PyAV (under Pupil Labs' reader) and OpenCV in one process decode the same pixels."""
    raw = shared_data / CLIP / "raw"
    rec = NeonRecording(raw, speed=None, frames=False)
    assert rec.frame_size == (1600, 1200) and rec.n_frames == 144
    assert not any(isinstance(i, Frame) for i in rec)  # frames=False: gaze only in the replay
    official = neon_extra.open(raw).scene  # type: ignore[attr-defined]
    cap = cv2.VideoCapture(str(raw / VIDEO.format("ps1")))
    try:
        for i in range(41):
            ok, image = cap.read()
            assert ok
            if i in (0, 17, 40):
                ours = rec.frame(i)
                assert ours.index == i and ours.image.shape == (1200, 1600, 3) and ours.image.dtype == np.uint8
                np.testing.assert_array_equal(ours.image, official[i].bgr)
                np.testing.assert_array_equal(ours.image, image)
    finally:
        cap.release()
    with pytest.raises(IndexError, match="144 frames"):
        rec.frame(144)


def test_each_recording_has_its_own_calibration(shared_data: Path, neon_extra: object) -> None:
    clip = NeonRecording(shared_data / CLIP / "raw", speed=None, frames=False)
    demo = NeonRecording(shared_data / DEMO / "raw", speed=None)
    assert clip.camera is not None and demo.camera is not None
    k = np.array([[clip.camera.fx, 0, clip.camera.cx], [0, clip.camera.fy, clip.camera.cy]])
    np.testing.assert_allclose(k, [[889.71, 0, 817.06], [0, 889.47, 612.89]], atol=0.006)  # README values
    assert (clip.camera.width, clip.camera.height) == (1600, 1200) and len(clip.camera.dist or ()) == 8
    assert demo.camera.cx - clip.camera.cx == pytest.approx(-12.0, abs=0.2)  # another module
    assert "404641" in clip.camera.name and "578846" in demo.camera.name
    # the one parser agrees with Pupil Labs' Calibration record, K and distortion
    for rec, name in ((clip, CLIP), (demo, DEMO)):
        cal = neon_extra.open(shared_data / name / "raw").calibration  # type: ignore[attr-defined]
        km = np.asarray(cal.scene_camera_matrix)
        assert (rec.camera.fx, rec.camera.fy, rec.camera.cx, rec.camera.cy) == (
            km[0, 0], km[1, 1], km[0, 2], km[1, 2])
        assert rec.camera.dist == tuple(np.asarray(cal.scene_distortion_coefficients).tolist())
        assert rec.camera == read_neon_calibration(shared_data / name / "raw" / "calibration.bin")


def test_neon_fixations_and_saccades(shared_data: Path, neon_extra: object) -> None:
    d = shared_data / DEMO
    ev = _csv(d / "fixations_and_saccades.csv")
    rec = NeonRecording(d / "raw", speed=None)
    fix_rows = ev["event_type"].astype(int) == 1
    sac_rows = ev["event_type"].astype(int) == 0
    assert len(rec.fixations) == int(fix_rows.sum()) == 23 and len(rec.saccades) == int(sac_rows.sum()) == 22
    np.testing.assert_array_equal([f.start for f in rec.fixations], ev["start_timestamp_ns"][fix_rows].astype(np.int64) * 1e-9)
    np.testing.assert_array_equal([f.end for f in rec.fixations], ev["end_timestamp_ns"][fix_rows].astype(np.int64) * 1e-9)
    assert all(0.08 < f.duration < 0.72 for f in rec.fixations)
    # app 2.9.19 predates 2.9.31: the reader adds the recording's gaze offset to the mean position
    offset = (27.237305, 6.635742)
    np.testing.assert_allclose([f.x for f in rec.fixations], ev["mean_gaze_x"][fix_rows].astype(float) + offset[0], atol=2e-3)
    np.testing.assert_allclose([f.y for f in rec.fixations], ev["mean_gaze_y"][fix_rows].astype(float) - offset[1], atol=2e-3)
    np.testing.assert_allclose([f.start_x for f in rec.fixations], ev["start_gaze_x"][fix_rows].astype(float), atol=2e-3)
    np.testing.assert_array_equal([s.start for s in rec.saccades], ev["start_timestamp_ns"][sac_rows].astype(np.int64) * 1e-9)
    np.testing.assert_allclose([s.amplitude_deg for s in rec.saccades], ev["amplitude_angle_deg"][sac_rows].astype(float),
                               atol=2e-3)
    assert [e[1] for e in rec.events] == ["recording.begin", "recording.end"]
    clip = NeonRecording(shared_data / CLIP / "raw", speed=None, frames=False)
    assert clip.fixations == [] and clip.saccades == [] and clip.blinks == []  # this part has none


def test_200hz_gaze_is_preferred_and_worn_follows_it_in_time(shared_data: Path, neon_extra: object,
                                                            tmp_path: Path) -> None:
    raw = shared_data / DEMO / "raw"
    rec_dir = tmp_path / "demo"
    shutil.copytree(raw, rec_dir)
    t = _read_times(raw / "gaze ps1.time")
    xy = np.fromfile(raw / "gaze ps1.raw", dtype="<f4").reshape(-1, 2)
    # a realtime stream that went off-head for samples 100…199, and a 200 Hz stream 2 ms later
    worn = np.full(len(t), 255, np.uint8)
    worn[100:200] = 0
    worn.tofile(rec_dir / "worn ps1.raw")
    _write_times(rec_dir / "gaze_200hz.time", t + 2_000_000)
    (xy + np.float32(100.0)).astype("<f4").tofile(rec_dir / "gaze_200hz.raw")
    rec = NeonRecording(rec_dir, speed=None)
    assert rec.gaze_file == "gaze_200hz.raw"
    gaze = [i for i in rec if isinstance(i, GazeSample)]
    np.testing.assert_array_equal([g.timestamp for g in gaze], (t + 2_000_000) * 1e-9)
    np.testing.assert_array_equal([g.x for g in gaze], (xy[:, 0] + np.float32(100.0)).tolist())
    np.testing.assert_array_equal([g.confidence for g in gaze], (worn != 0).astype(float))
    # without the 200 Hz files the realtime parts are read
    for name in ("gaze_200hz.time", "gaze_200hz.raw"):
        (rec_dir / name).unlink()
    rt = NeonRecording(rec_dir, speed=None)
    assert rt.gaze_file == "gaze ps<N>.raw"
    assert [g.x for g in rt if isinstance(g, GazeSample)] == xy[:, 0].tolist()


def test_paced_replay_status_and_aperture(shared_data: Path, neon_extra: object) -> None:
    rec = NeonRecording(shared_data / DEMO / "raw", speed=50.0)
    assert rec.has_aperture and rec.status.state == "playing"
    first = rec.read(timeout=1.0)
    assert first is not None
    n = 1 + sum(1 for _ in rec)
    assert rec.status.state == "finished" and n == len(rec)
    assert rec.status.received["gaze"] == 1788
    assert rec.status.received["eye"] == 1788 + 4  # aperture per eye-state sample + 2 blinks


def _tiny_neon_folder(d: Path) -> Path:
    """A minimal folder with one gaze part (made-up numbers): enough to reach the reader."""
    d.mkdir()
    _write_times(d / "gaze ps1.time", np.arange(10) * 5_000_000 + 1_700_000_000_000_000_000)
    np.zeros(20, "<f4").tofile(d / "gaze ps1.raw")
    return d


def test_without_the_extra_one_line_names_the_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    folder = _tiny_neon_folder(tmp_path / "rec")
    monkeypatch.setitem(sys.modules, "pupil_labs.neon_recording", None)  # as if not installed
    with pytest.raises(ImportError) as e:
        NeonRecording(folder)
    msg = str(e.value)
    assert "\n" not in msg and "pip install 'gazeintent[neon]'" in msg and "pupil-labs-neon-recording" in msg
    # through the CLI the brackets survive rich's markup
    from gazeintent.apps import cli

    assert cli.main(["run", "--source", "recording", str(folder), "--detector", "none"]) == 1
    err = capsys.readouterr().err
    assert "pip install 'gazeintent[neon]'" in " ".join(err.split())


def test_events_of_the_clip_are_aperture_free(shared_data: Path, neon_extra: object) -> None:
    rec = NeonRecording(shared_data / CLIP / "raw", speed=None, frames=False)
    assert not rec.has_aperture  # data format 2.3: 14-field eye state, no eyelids
    assert not any(isinstance(i, EyeEvent) and i.kind is EyeEventKind.APERTURE for i in rec)


def test_named_neon_camera_is_the_clips_module_only(shared_data: Path) -> None:
    """NEON_SCENE_1600x1200 is the clip's calibration.bin rounded — and not the demo's module."""
    from gazeintent.method.camera import NEON_SCENE_1600x1200 as named

    clip = read_neon_calibration(shared_data / CLIP / "raw" / "calibration.bin")
    demo = read_neon_calibration(shared_data / DEMO / "raw" / "calibration.bin")
    for a in ("fx", "fy", "cx", "cy"):
        assert getattr(named, a) == pytest.approx(getattr(clip, a), abs=0.01)
    np.testing.assert_allclose(named.dist, clip.dist, rtol=1e-5, atol=1e-9)
    assert abs(named.cx - demo.cx) > 10


def test_a_record_file_that_does_not_fit_its_timestamps_is_refused(shared_data: Path, tmp_path: Path) -> None:
    """Pupil Labs' reader would cut such a pair to the shorter; a 20-field eye state without its
    .dtype file would be read as 14-field records, i.e. garbage."""
    rec_dir = tmp_path / "demo"
    shutil.copytree(shared_data / DEMO / "raw", rec_dir)
    (rec_dir / "eye_state.dtype").unlink()
    with pytest.raises(ValueError, match=r"eye_state ps1.raw: 35760 float32 values for 1788 timestamps \(want 14 each\)"):
        NeonRecording(rec_dir)
