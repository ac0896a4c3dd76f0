"""What the pipeline sees, drawn on the world frame: for researchers watching a session.

One frame's overlay is built once as plain primitives (:class:`Overlay`: circles, polylines,
text labels, all in image pixels with RGBA colours in [0, 1]) by :func:`build_overlay`, then
either drawn with OpenCV (:func:`draw_overlay`, :func:`annotate`) or converted to Foxglove
``ImageAnnotations`` by the bag writer (``gazeintent.adapters.recording``), so the annotated MP4 and the
overlay Foxglove shows on a session bag say the same thing.

What is drawn:

* the current gaze point (red ring; grey when its confidence is below ``min_confidence``, i.e.
  the sample is not used by the method) and its trail over the last ``trail_s`` seconds (yellow);
* every box with ``#track label d=…`` — ``d`` is the decision's ``distances[track_id]`` (EMD, KL,
  … as named by ``Decision.method``) — and, for a box the tracker holds while the detector misses
  the object, ``unseen 0.8s`` (:attr:`~gazeintent.method.types.Detection.unseen_s`); the
  decision's target is drawn thick and green;
* the gesture state (``open`` / ``closed`` / ``reopening`` / ``too_long``) top left;
* a banner for each selection during ``banner_s`` seconds after it;
* a small legend (bottom left) and an optional caption (bottom right, e.g. time and frame).

:class:`VideoSink` writes annotated frames to an MP4 file (H.264 through PyAV, or OpenCV's
``mp4v``) and/or shows them in a window where OpenCV has a GUI.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gazeintent._extras import needs
from gazeintent.method.types import Decision, Detection, Frame, GazeSample, Selection

__all__ = ["RGBA", "Circle", "Polyline", "Label", "Overlay", "COLORS", "build_overlay", "draw_overlay", "annotate",
           "gui_available", "VideoSink"]

log = logging.getLogger(__name__)

RGBA = tuple[float, float, float, float]

COLORS: dict[str, RGBA] = {
    "gaze": (1.0, 0.15, 0.15, 1.0),
    "gaze_unused": (0.6, 0.6, 0.6, 1.0),
    "trail": (1.0, 0.9, 0.1, 0.9),
    "box": (0.1, 0.8, 1.0, 1.0),
    "target": (0.1, 0.95, 0.2, 1.0),
    "text_bg": (0.0, 0.0, 0.0, 0.6),
    "banner": (1.0, 0.85, 0.0, 0.9),
    "white": (1.0, 1.0, 1.0, 1.0),
    "black": (0.0, 0.0, 0.0, 1.0),
}
GESTURE_COLORS: dict[str, RGBA] = {
    "open": (0.1, 0.6, 0.2, 0.85),
    "closed": (0.85, 0.1, 0.1, 0.85),
    "reopening": (1.0, 0.55, 0.0, 0.85),
    "too_long": (0.6, 0.1, 0.7, 0.85),
}


@dataclass(frozen=True, slots=True)
class Circle:
    """A circle centred on (x, y); ``fill`` None draws only the outline."""

    x: float
    y: float
    radius: float
    color: RGBA
    thickness: float
    fill: RGBA | None = None


@dataclass(frozen=True, slots=True)
class Polyline:
    """Connected segments through ``points``; ``closed`` joins the last point to the first."""

    points: tuple[tuple[float, float], ...]
    color: RGBA
    thickness: float
    closed: bool = False


@dataclass(frozen=True, slots=True)
class Label:
    """Text whose baseline starts at (x, y) (``anchor="left"``) or is centred on x."""

    x: float
    y: float
    text: str
    size: float  # cap height in pixels
    color: RGBA
    background: RGBA | None = None
    anchor: Literal["left", "center"] = "left"


@dataclass(frozen=True, slots=True)
class Overlay:
    """Everything drawn on one frame, in drawing order within each kind."""

    width: int
    height: int
    circles: tuple[Circle, ...] = ()
    lines: tuple[Polyline, ...] = ()
    labels: tuple[Label, ...] = ()


def _fmt_distance(d: float | None) -> str:
    if d is None:
        return "-"
    if math.isinf(d):
        return "inf"
    if math.isnan(d):
        return "nan"
    return f"{d:.3f}"


def build_overlay(
    size: tuple[int, int],
    objects: Sequence[Detection],
    decision: Decision | None,
    gaze: Sequence[GazeSample],
    gesture_state: str | None = None,
    selections: Sequence[Selection] = (),
    now: float | None = None,
    trail_s: float = 0.5,
    banner_s: float = 1.0,
    min_confidence: float = 0.6,
    caption: str | None = None,
    max_trail_points: int = 30,
) -> Overlay:
    """The overlay of one frame of ``size`` = (width, height) pixels.

    ``gaze`` are recent samples in time order (the last one is "now" unless ``now`` is given);
    only those within ``trail_s`` before ``now`` form the trail (thinned evenly to at most
    ``max_trail_points``, the newest kept: it keeps the bag's annotations small). ``selections`` are recent
    selections: those made in the ``banner_s`` seconds up to ``now`` get a banner.
    """
    w, h = int(size[0]), int(size[1])
    scale = min(w, h) / 600.0  # sizes below are tuned for a 600 px tall frame
    lw = max(1.0, round(2 * scale))
    text_px = max(9.0, 13 * scale)
    pts = [g for g in gaze if math.isfinite(g.x) and math.isfinite(g.y)]
    if now is None:
        now = pts[-1].timestamp if pts else (decision.timestamp if decision is not None else 0.0)
    circles: list[Circle] = []
    lines: list[Polyline] = []
    labels: list[Label] = []

    target = decision.target if decision is not None else None
    distances = decision.distances if decision is not None else {}
    for d in objects:
        is_target = target is not None and d.track_id == target
        color = COLORS["target"] if is_target else COLORS["box"]
        corners = ((d.x0, d.y0), (d.x1, d.y0), (d.x1, d.y1), (d.x0, d.y1))
        lines.append(Polyline(corners, color, lw * (2.0 if is_target else 1.0), closed=True))
        tid = "#?" if d.track_id is None else f"#{d.track_id}"
        dist = distances.get(d.track_id) if d.track_id is not None else None
        text = (f"{tid} {d.label} d={_fmt_distance(dist)}" + (f" unseen {d.unseen_s:.1f}s" if d.unseen_s > 0 else "")
                + (" TARGET" if is_target else ""))
        # above the box, or inside its top edge when the box touches the top of the frame
        y = d.y0 - 0.6 * text_px if d.y0 > 2 * text_px else d.y0 + 1.6 * text_px
        labels.append(Label(max(0.0, d.x0), y, text, text_px, color, COLORS["text_bg"]))

    # Closed eyes and lost pupils give garbage positions: the trail shows usable gaze only.
    trail = [g for g in pts if now - trail_s <= g.timestamp <= now and g.confidence >= min_confidence]
    if len(trail) > max_trail_points:  # 200 Hz gaze: 100 points in 0.5 s; ~30 draw the same line
        step = len(trail) / (max_trail_points - 1)
        trail = [trail[int(i * step)] for i in range(max_trail_points - 1)] + [trail[-1]]
    if len(trail) >= 2:
        lines.append(Polyline(tuple((g.x, g.y) for g in trail), COLORS["trail"], lw))
    current = next((g for g in reversed(pts) if g.timestamp <= now), None)
    if current is not None:
        used = current.confidence >= min_confidence
        c = COLORS["gaze"] if used else COLORS["gaze_unused"]
        circles.append(Circle(current.x, current.y, 9 * scale, c, lw * 1.5))
        circles.append(Circle(current.x, current.y, 2 * scale, c, lw, fill=c))

    margin = 8 * scale
    if gesture_state is not None:
        state = str(getattr(gesture_state, "value", gesture_state))
        labels.append(Label(margin, margin + 1.5 * text_px, f"eyes: {state}", 1.5 * text_px, COLORS["white"],
                            GESTURE_COLORS.get(state, COLORS["text_bg"])))
    method = decision.method if decision is not None else None
    if decision is not None:
        what = "nothing" if target is None else f"#{target} {decision.label or ''}".strip()
        labels.append(Label(margin, margin + 3.6 * text_px, f"looks at: {what}", 1.2 * text_px, COLORS["white"],
                            COLORS["text_bg"]))
    banner_y = 2.6 * text_px + margin
    for s in selections:
        if 0.0 <= now - s.timestamp <= banner_s:
            labels.append(Label(w / 2, banner_y, f"SELECTED #{s.track_id} {s.label}", 2.0 * text_px, COLORS["black"],
                                COLORS["banner"], anchor="center"))
            banner_y += 3.0 * text_px

    legend = [
        (f"gaze now, trail {trail_s:g} s", COLORS["gaze"]),
        (f"gaze not used (conf < {min_confidence:g})", COLORS["gaze_unused"]),
        (f"box: #track label, d = {method + ' ' if method else ''}distance", COLORS["box"]),
        ("target of the decision", COLORS["target"]),
    ]
    lh = 1.5 * text_px
    y0 = h - margin - lh * (len(legend) - 1)
    for i, (text, color) in enumerate(legend):
        labels.append(Label(margin, y0 + i * lh, text, text_px, color, COLORS["text_bg"]))
    if caption:
        labels.append(Label(w - margin - 0.62 * text_px * len(caption), h - margin, caption, text_px, COLORS["white"],
                            COLORS["text_bg"]))
    return Overlay(w, h, tuple(circles), tuple(lines), tuple(labels))


def _bgr(c: RGBA) -> tuple[int, int, int]:
    return (int(round(c[2] * 255)), int(round(c[1] * 255)), int(round(c[0] * 255)))


def _blend_rect(img: np.ndarray, x0: int, y0: int, x1: int, y1: int, c: RGBA) -> None:
    h, w = img.shape[:2]
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    if x1 <= x0 or y1 <= y0:
        return
    roi = img[y0:y1, x0:x1]
    a = float(c[3])
    roi[:] = (roi.astype(np.float32) * (1 - a) + np.array(_bgr(c), np.float32) * a).astype(np.uint8)


def draw_overlay(image: np.ndarray, overlay: Overlay) -> np.ndarray:
    """``overlay`` drawn on a copy of the BGR (or grey) ``image``; the input is not modified."""
    with needs("drawing the annotated frame"):
        import cv2

    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    font = cv2.FONT_HERSHEY_SIMPLEX
    aa = cv2.LINE_AA
    for ln in overlay.lines:
        p = np.round(np.array(ln.points, np.float64)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [p], ln.closed, _bgr(ln.color), max(1, int(round(ln.thickness))), aa)
    for c in overlay.circles:
        center = (int(round(c.x)), int(round(c.y)))
        r = max(1, int(round(c.radius)))
        if c.fill is not None:
            cv2.circle(out, center, r, _bgr(c.fill), -1, aa)
        cv2.circle(out, center, r, _bgr(c.color), max(1, int(round(c.thickness))), aa)
    for lb in overlay.labels:
        thick = max(1, int(round(lb.size / 10)))
        fs = cv2.getFontScaleFromHeight(font, max(1, int(round(lb.size))), thick)
        (tw, th), base = cv2.getTextSize(lb.text, font, fs, thick)
        x = int(round(lb.x - tw / 2 if lb.anchor == "center" else lb.x))
        y = int(round(lb.y))
        if lb.background is not None:
            pad = max(2, th // 4)
            _blend_rect(out, x - pad, y - th - pad, x + tw + pad, y + base + pad // 2, lb.background)
        cv2.putText(out, lb.text, (x, y), font, fs, _bgr(lb.color), thick, aa)
    return out


def annotate(
    image: np.ndarray,
    objects: Sequence[Detection],
    decision: Decision | None,
    gaze: Sequence[GazeSample],
    gesture_state: str | None = None,
    selections: Sequence[Selection] = (),
    now: float | None = None,
    trail_s: float = 0.5,
    banner_s: float = 1.0,
    caption: str | None = None,
) -> np.ndarray:
    """A copy of the BGR ``image`` with gaze, trail, boxes, target, gesture state, selection
    banners and legend drawn on it (see the module docstring)."""
    h, w = image.shape[:2]
    ov = build_overlay((w, h), objects, decision, gaze, gesture_state, selections, now=now, trail_s=trail_s,
                       banner_s=banner_s, caption=caption)
    return draw_overlay(image, ov)


def gui_available() -> bool:
    """Whether this OpenCV build can open windows (the ``-headless`` wheels cannot)."""
    with needs("a video window (--show)"):
        import cv2

    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GUI:"):
            return line.split(":", 1)[1].strip().upper() not in ("NONE", "NO", "")
    return False


class _Mp4Encoder:
    """H.264 MP4 through PyAV (libx264, yuv420p), timestamps from the frames (variable rate)."""

    def __init__(self, path: Path, width: int, height: int, crf: int) -> None:
        import av

        self._container = av.open(str(path), mode="w")
        self._stream = self._container.add_stream("libx264", rate=30)
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = "yuv420p"
        # millisecond timestamps in the codec and the stream: frames keep their own times
        self._stream.codec_context.time_base = Fraction(1, 1000)
        self._stream.time_base = Fraction(1, 1000)
        self._stream.options = {"crf": str(crf), "preset": "superfast"}
        self._last_pts = -1

    def write(self, image: np.ndarray, t: float) -> None:
        import av

        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="bgr24")
        pts = max(self._last_pts + 1, int(round(t * 1000)))
        self._last_pts = pts
        vf.pts, vf.time_base = pts, Fraction(1, 1000)
        for p in self._stream.encode(vf):
            self._container.mux(p)

    def close(self) -> None:
        for p in self._stream.encode(None):
            self._container.mux(p)
        self._container.close()


class _CvEncoder:
    """MPEG-4 part 2 (``mp4v``) through OpenCV's VideoWriter: constant frame rate."""

    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        import cv2

        self._w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (width, height))
        if not self._w.isOpened():
            raise RuntimeError(f"OpenCV cannot write mp4v to {path}")

    def write(self, image: np.ndarray, t: float) -> None:
        self._w.write(image)

    def close(self) -> None:
        self._w.release()


@dataclass
class _Pending:
    image: np.ndarray
    t: float


class VideoSink:
    """Annotated world frames to an MP4 file and/or a window.

    The live loop calls :meth:`on_frame` for each world frame with what the pipeline knows at
    that moment; drawing happens in the caller (a few ms), encoding on a worker thread with at
    most ``max_pending`` frames waiting: beyond that frames are dropped and counted in
    ``dropped`` unless ``blocking`` (offline use, e.g. ``gazeintent replay --video``).

    ``codec``: ``"h264"`` (PyAV's libx264, ``crf`` sets the quality, timestamps kept) or
    ``"mp4v"`` (OpenCV, constant ``fps``). Frame sizes must be even for H.264 (4:2:0); an odd
    edge is padded by one replicated row/column. ``show=True`` opens a window when OpenCV has a
    GUI; otherwise one warning says so and the sink only writes the file. A ``q`` or Esc key in
    the window sets ``quit_requested``.
    """

    def __init__(self, path: str | Path | None = None, fps: float = 30.0, show: bool = False,
                 codec: Literal["h264", "mp4v"] = "h264", crf: int = 23, trail_s: float = 0.5,
                 banner_s: float = 1.0, max_pending: int = 8, blocking: bool = False,
                 window: str = "gazeintent") -> None:
        if codec not in ("h264", "mp4v"):
            raise ValueError(f"codec must be 'h264' or 'mp4v', got {codec!r}")
        if path is None and not show:
            raise ValueError("VideoSink needs a path, show=True, or both")
        # Both fail here, not in the encoder thread: drawing uses OpenCV, MP4 (H.264) PyAV.
        with needs("the annotated video (--video / --show)"):
            import cv2  # noqa: F401
            if path is not None and codec == "h264":
                import av  # noqa: F401
        self.path = Path(path) if path is not None else None
        self.fps = fps
        self.codec = codec
        self.crf = crf
        self.trail_s = trail_s
        self.banner_s = banner_s
        self.blocking = blocking
        self.window = window
        self.dropped = 0
        self.written = 0
        self.quit_requested = False
        self.show = bool(show) and gui_available()
        self.show_unavailable = bool(show) and not self.show
        if self.show_unavailable:
            log.warning("--show: this OpenCV build has no GUI (opencv-python-headless); no window, "
                        "the annotated video is only written to a file%s", "" if path else " (none given)")
        self._enc: Any = None
        self._size: tuple[int, int] | None = None
        self._error: BaseException | None = None
        self._q: queue.Queue[_Pending | None] = queue.Queue(maxsize=max(1, max_pending))
        self._thread: threading.Thread | None = None
        self._closed = False
        if self.path is not None:
            self._thread = threading.Thread(target=self._run, name="video-sink", daemon=True)
            self._thread.start()

    def on_frame(self, frame: Frame, objects: Sequence[Detection], decision: Decision | None,
                 recent_gaze: Sequence[GazeSample], gesture_state: str | None = None,
                 recent_selections: Sequence[Selection] = ()) -> np.ndarray:
        """Draw one frame (returned) and queue it for the file / show it in the window."""
        if self._closed:
            raise ValueError("VideoSink is closed")
        if self._error is not None:
            raise RuntimeError(f"video encoder failed: {self._error!r}") from self._error
        img = annotate(frame.image, objects, decision, recent_gaze, gesture_state, recent_selections,
                       now=frame.timestamp, trail_s=self.trail_s, banner_s=self.banner_s,
                       caption=f"t={frame.timestamp:.3f} s  frame {frame.index}")
        if self.show:
            import cv2

            cv2.imshow(self.window, img)
            if cv2.waitKey(1) & 0xFF in (ord("q"), 27):
                self.quit_requested = True
        if self._thread is not None:
            item = _Pending(img, frame.timestamp)
            if self.blocking:
                self._q.put(item)
            else:
                try:
                    self._q.put_nowait(item)
                except queue.Full:
                    self.dropped += 1
        return img

    def _open(self, w: int, h: int) -> Any:
        assert self.path is not None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.codec == "h264":
            return _Mp4Encoder(self.path, w + w % 2, h + h % 2, self.crf)
        return _CvEncoder(self.path, w, h, self.fps)

    def _run(self) -> None:
        import cv2

        while True:
            item = self._q.get()
            if item is None:
                return
            if self._error is not None:
                continue  # keep draining so a blocking producer never hangs
            try:
                img = item.image
                h, w = img.shape[:2]
                if self._size is None:  # the first frame: open the encoder at its size
                    self._enc, self._size = self._open(w, h), (w, h)
                if (w, h) != self._size:
                    img = cv2.resize(img, self._size)  # a size change mid-stream: keep the first size
                    w, h = self._size
                if self.codec == "h264" and (w % 2 or h % 2):
                    img = cv2.copyMakeBorder(img, 0, h % 2, 0, w % 2, cv2.BORDER_REPLICATE)
                self._enc.write(img, item.t)
                self.written += 1
            except Exception as e:  # reported to the caller at its next on_frame / close
                self._error = e

    def close(self) -> None:
        """Encode what is queued, finish the file and close the window (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._q.put(None)
            self._thread.join(timeout=60.0)
        if self._enc is not None:
            self._enc.close()
        if self.show:
            import cv2

            cv2.destroyWindow(self.window)
        if self._error is not None:
            raise RuntimeError(f"video encoder failed: {self._error!r}") from self._error

    def __enter__(self) -> VideoSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
