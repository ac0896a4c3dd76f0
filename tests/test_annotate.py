"""The annotation overlay (gaze, trail, boxes, target, gesture state, banners, legend) and the
video sink that writes it to MP4."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from gazeintent.adapters.annotate import COLORS, GESTURE_COLORS, VideoSink, annotate, build_overlay, gui_available
from gazeintent.method.types import Decision, Detection, Frame, GazeSample, Selection

pytestmark = pytest.mark.timeout(120)

BOXES = (Detection(100.0, 100.0, 300.0, 260.0, "cup", 0.9, 41, 7), Detection(400.0, 120.0, 560.0, 300.0, "book", 0.6, 73, 9))


def _gaze(n: int = 100, t0: float = 10.0, conf: float = 0.95) -> list[GazeSample]:
    return [GazeSample(t0 + i * 0.005, 150.0 + i, 180.0, conf) for i in range(n)]


def _bgr(c: tuple[float, float, float, float]) -> np.ndarray:
    return np.array([c[2], c[1], c[0]]) * 255


def _has_colour(img: np.ndarray, colour: tuple[float, float, float, float], region: tuple[int, int, int, int],
                tol: float = 40.0) -> bool:
    x0, y0, x1, y1 = region
    patch = img[y0:y1, x0:x1].reshape(-1, 3).astype(float)
    return bool((np.abs(patch - _bgr(colour)).max(axis=1) < tol).any())


def test_annotate_draws_on_a_copy() -> None:
    img = np.full((480, 640, 3), 90, np.uint8)
    before = img.copy()
    dec = Decision(10.495, 7, {7: 0.125, 9: math.inf}, "emd", "cup")
    out = annotate(img, BOXES, dec, _gaze(), "closed", [Selection(10.2, 7, "cup", 0.9, 9.5, 10.1)])
    assert np.array_equal(img, before) and out is not img and out.shape == img.shape
    # target box green (thick), the other cyan; gaze ring red at the last sample (249, 180)
    assert _has_colour(out, COLORS["target"], (98, 150, 103, 200))
    assert _has_colour(out, COLORS["box"], (398, 200, 403, 250))
    assert not _has_colour(out, COLORS["target"], (398, 200, 403, 250))
    assert _has_colour(out, COLORS["gaze"], (235, 165, 265, 195))
    assert _has_colour(out, COLORS["trail"], (160, 175, 230, 185))  # the trail behind it
    # gesture state top left in its colour, selection banner top centre
    assert _has_colour(out, GESTURE_COLORS["closed"], (0, 0, 120, 40), tol=60)
    assert _has_colour(out, COLORS["banner"], (250, 20, 390, 70), tol=60)


def test_overlay_contents() -> None:
    dec = Decision(10.495, 7, {7: 0.125, 9: math.inf}, "kl", "cup")
    sel = Selection(10.2, 7, "cup", 0.9, 9.5, 10.1)
    ov = build_overlay((640, 480), BOXES, dec, _gaze(), "reopening", [sel], trail_s=0.2)
    texts = [lb.text for lb in ov.labels]
    assert "#7 cup d=0.125 TARGET" in texts and "#9 book d=inf" in texts
    assert "eyes: reopening" in texts and "looks at: #7 cup" in texts and "SELECTED #7 cup" in texts
    assert any("kl distance" in t for t in texts)  # the legend names the method
    boxes = [ln for ln in ov.lines if ln.closed]
    assert [b.points for b in boxes] == [((b.x0, b.y0), (b.x1, b.y0), (b.x1, b.y1), (b.x0, b.y1)) for b in BOXES]
    (trail,) = [ln for ln in ov.lines if not ln.closed]
    # the 41 samples within 0.2 s of the last one (5 ms apart), thinned to 30 from the oldest to the newest
    g = _gaze()
    assert len(trail.points) == 30 and trail.points[0] == (g[-41].x, g[-41].y) and trail.points[-1] == (g[-1].x, g[-1].y)
    ov5 = build_overlay((640, 480), (), None, g, None, trail_s=0.1)
    assert len([ln for ln in ov5.lines if not ln.closed][0].points) == 21  # few enough: every sample
    # a selection older than banner_s gets no banner; a low-confidence gaze sample is drawn grey
    ov2 = build_overlay((640, 480), BOXES, None, _gaze(conf=0.2), None, [sel], now=11.3)
    assert not any(lb.text.startswith("SELECTED") for lb in ov2.labels)
    assert not [ln for ln in ov2.lines if not ln.closed]  # no gaze in the last 0.5 s before now
    ov3 = build_overlay((640, 480), (), None, _gaze(conf=0.2), None)
    assert ov3.circles and all(c.color == COLORS["gaze_unused"] for c in ov3.circles)
    # untracked boxes and missing distances are labelled, not dropped; NaN gaze is ignored
    ov4 = build_overlay((640, 480), (Detection(1, 1, 50, 50, "x"),), Decision(1.0, None, {}, "emd"),
                        [GazeSample(1.0, math.nan, math.nan, 1.0)], "open")
    assert "#? x d=-" in [lb.text for lb in ov4.labels] and not ov4.circles
    # a box the tracker holds while the detector misses it says for how long
    held = build_overlay((640, 480), (Detection(1, 1, 50, 50, "cup", 0.9, 41, 3, 0.83),), None, [], None)
    assert "#3 cup d=- unseen 0.8s" in [lb.text for lb in held.labels]
    assert "looks at: nothing" in [lb.text for lb in ov4.labels]


def _frames(n: int, w: int = 320, h: int = 240, t0: float = 3.0, dt: float = 0.04) -> list[Frame]:
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return [Frame(t0 + i * dt, i, np.roll(base, 4 * i, axis=1)) for i in range(n)]


@pytest.mark.parametrize("codec", ["h264", "mp4v"])
def test_video_sink_writes_every_frame(tmp_path: Path, codec: str) -> None:
    out = tmp_path / f"a_{codec}.mp4"
    frames = _frames(25)
    with VideoSink(out, codec=codec, blocking=True, fps=25) as sink:  # type: ignore[arg-type]
        for f in frames:
            drawn = sink.on_frame(f, BOXES[:1], Decision(f.timestamp, 7, {7: 0.2}, "emd", "cup"),
                                  [GazeSample(f.timestamp, 200.0, 180.0, 1.0)], "open", [])
            assert drawn.shape == f.image.shape and not np.array_equal(drawn, f.image)
    assert sink.written == 25 and sink.dropped == 0
    cap = cv2.VideoCapture(str(out))
    n = 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        n += 1
        assert img.shape == (240, 320, 3)
    assert n == 25
    if codec == "h264":  # timestamps kept (variable frame rate): 40 ms apart
        import av

        with av.open(str(out)) as c:
            times = [float(fr.pts * fr.time_base) for fr in c.decode(video=0)]
        assert np.allclose(np.diff(times), 0.04, atol=1e-3)


def test_video_sink_pads_odd_sizes_and_reports_encoder_errors(tmp_path: Path) -> None:
    with VideoSink(tmp_path / "odd.mp4", blocking=True) as sink:
        for f in _frames(5, w=161, h=121):
            sink.on_frame(f, [], None, [], None, [])
    cap = cv2.VideoCapture(str(tmp_path / "odd.mp4"))
    ok, img = cap.read()
    assert ok and img.shape == (122, 162, 3)
    bad = VideoSink(tmp_path / "no_such_dir_file" / "x" / "..", blocking=True)  # a directory, not a file
    bad.on_frame(_frames(1)[0], [], None, [], None, [])
    with pytest.raises(RuntimeError, match="video encoder failed"):
        bad.close()
    with pytest.raises(ValueError, match="needs a path"):
        VideoSink(None)


@pytest.mark.skipif(gui_available(), reason="this OpenCV build has a GUI; the headless fallback is not reached")
def test_show_without_gui_says_so_once_and_goes_on(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="gazeintent.adapters.annotate"):
        sink = VideoSink(tmp_path / "s.mp4", show=True, blocking=True)
    assert sink.show_unavailable and not sink.show
    assert [r.message for r in caplog.records if "no GUI" in r.message] and len(caplog.records) == 1
    sink.on_frame(_frames(1)[0], [], None, [], None, [])
    sink.close()
    assert sink.written == 1


def test_video_sink_drops_instead_of_blocking_the_live_loop(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import threading

    gate, started = threading.Event(), threading.Event()
    written: list[float] = []

    class StalledDisk:  # an encoder that stalls on its first frame until the gate opens
        def write(self, image: np.ndarray, t: float) -> None:
            started.set()
            gate.wait(30)
            written.append(t)

        def close(self) -> None:
            pass

    sink = VideoSink(tmp_path / "x.mp4", max_pending=3)
    monkeypatch.setattr(sink, "_open", lambda w, h: StalledDisk())
    frames = _frames(10)
    sink.on_frame(frames[0], [], None, [], None, [])
    assert started.wait(30)  # the worker holds frame 0; the queue takes 3 more, the rest are dropped
    for f in frames[1:]:
        sink.on_frame(f, [], None, [], None, [])
    assert sink.dropped == 6
    gate.set()
    sink.close()
    assert written == [f.timestamp for f in frames[:4]] and sink.written == 4
