"""Session recording as rosbag2 (MCAP) bags, and their replay (``gazeintent replay``).

What a bag holds (topic: message type — content):

* ``/gazeintent/gaze``: ``gazeintent_msgs/msg/GazeSample`` — every gaze sample
* ``/gazeintent/eye_events``: ``gazeintent_msgs/msg/EyeEvent`` — blink onset/offset, aperture
* ``/gazeintent/world/video``: ``foxglove_msgs/msg/CompressedVideo`` — world frames as H.264
  (``video="h264"``, the default), or
  ``/gazeintent/world/image/compressed``: ``sensor_msgs/msg/CompressedImage`` — JPEG (``video="jpeg"``)
* ``/gazeintent/world/index``: ``gazeintent_msgs/msg/FrameIndex`` — that frame's index and exact time
* ``/gazeintent/world/annotations``: ``foxglove_msgs/msg/ImageAnnotations`` — gaze, trail, boxes,
  labels and the target, drawn by Foxglove over the frame with the same time stamp
* ``/gazeintent/detections``: ``gazeintent_msgs/msg/DetectionArray`` — tracked boxes per frame
* ``/gazeintent/world/camera_info``: ``sensor_msgs/msg/CameraInfo`` — the world camera's intrinsics
  and lens distortion, once, at the first stored frame (when the writer was given them: a Neon, a
  recording or the simulator; Pupil Capture publishes none)
* ``/gazeintent/decisions``: ``gazeintent_msgs/msg/Decision`` — the classifier's output per gaze sample
* ``/gazeintent/selections``: ``gazeintent_msgs/msg/Selection`` — confirmed choices
* ``/gazeintent/source_events``: ``gazeintent_msgs/msg/SourceEvent`` — outages and tracker clock epochs
  (a restarted Pupil Capture: later timestamps are re-based)

Frames use standard types so Foxglove (and, for JPEG, ``rqt_image_view``) shows them; the rest
are small ``gazeintent_msgs`` types and the ``foxglove_msgs`` types (defined with every other
message in :mod:`gazeintent.adapters.ros_messages`; rosbags embeds them in the MCAP schemas, so
``ros2 bag info``/Foxglove can decode them without our package). Times inside messages are float64
seconds on the eye tracker's clock, exactly as the items carry them; the bag's log time is the wall
clock at writing (strictly increasing, so a replay reproduces the write order).

H.264 (libx264 through PyAV, ``tune=zerolatency``: no B-frames, one Annex B access unit per
message, SPS/PPS in front of every IDR, as Foxglove's ``CompressedVideo`` asks) is ~14× smaller
than JPEG at quality 85 on the Neon scene camera (docs/benchmarks.md, "Recording cost"). Every
split starts with a fresh encoder, hence an IDR frame, so each split decodes on its own.

Crash safety: the bag is written in *splits* (rosbag2's multi-file bags, as ``ros2 bag record
--max-bag-duration`` makes): every ``flush_interval`` seconds (default 5: at most that much is
lost in a crash, and an hour makes 720 files) the current MCAP file is closed (complete,
indexed) and ``metadata.yaml`` rewritten to list it. A process killed mid-session
leaves a valid bag holding everything up to the last flush; the unfinished split lives in a
hidden ``.split*`` folder that readers ignore.
"""

from __future__ import annotations

import math
import shutil
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gazeintent._extras import needs, optional

with optional("session bags (rosbag2)") as _deps:
    import rosbags  # noqa: F401  -- imported where used; here only to fail early with the extra's name
    import yaml

from gazeintent.adapters.ros_messages import typestore
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.types import Decision, Detection, EyeEvent, EyeEventKind, Frame, GazeSample, Selection

__all__ = ["Detections", "SourceEvent", "BagWriter", "BagReader", "H264Encoder", "H264Decoder", "overlay_to_annotations",
           "replay_bag", "rerun", "RerunResult", "TOPICS", "annotated_video"]

TOPICS: dict[str, tuple[str, str]] = {
    "gaze": ("/gazeintent/gaze", "gazeintent_msgs/msg/GazeSample"),
    "eye": ("/gazeintent/eye_events", "gazeintent_msgs/msg/EyeEvent"),
    "frame_index": ("/gazeintent/world/index", "gazeintent_msgs/msg/FrameIndex"),
    "camera_info": ("/gazeintent/world/camera_info", "sensor_msgs/msg/CameraInfo"),
    "frame": ("/gazeintent/world/image/compressed", "sensor_msgs/msg/CompressedImage"),
    "video": ("/gazeintent/world/video", "foxglove_msgs/msg/CompressedVideo"),
    "annotations": ("/gazeintent/world/annotations", "foxglove_msgs/msg/ImageAnnotations"),
    "detections": ("/gazeintent/detections", "gazeintent_msgs/msg/DetectionArray"),
    "decision": ("/gazeintent/decisions", "gazeintent_msgs/msg/Decision"),
    "selection": ("/gazeintent/selections", "gazeintent_msgs/msg/Selection"),
    "source_event": ("/gazeintent/source_events", "gazeintent_msgs/msg/SourceEvent"),
}
_BY_TOPIC = {topic: key for key, (topic, _) in TOPICS.items()}
WORLD_FRAME_ID = "world_camera"


@dataclass(frozen=True, slots=True)
class Detections:
    """The detector's (tracked) boxes for one world frame."""

    timestamp: float
    frame_index: int
    detections: tuple[Detection, ...]


@dataclass(frozen=True, slots=True)
class SourceEvent:
    """A source's health event worth keeping with the session: ``kind`` "outage" (the connection
    came back after ``detail``) or "clock_epoch" (the tracker's clock went back; timestamps from
    ``timestamp`` on are re-based)."""

    timestamp: float
    kind: str
    detail: str


BagItem = GazeSample | EyeEvent | Frame | Detections | Decision | Selection | SourceEvent


def camera_info_msg(store: Any, camera: CameraIntrinsics, t: float) -> Any:
    """``camera`` as a ``sensor_msgs/msg/CameraInfo`` stamped ``t``: K and P from the focal
    lengths and principal point, R the identity (a monocular camera), D OpenCV's coefficients
    under ROS's names — ``plumb_bob`` (k1 k2 p1 p2 k3; four coefficients get k3 = 0, the same
    model) or ``rational_polynomial`` (eight)."""
    d = tuple(camera.dist or ())
    if len(d) in (0, 4):
        d = d + (0.0,) * (5 - len(d))
    model = "rational_polynomial" if len(d) == 8 else "plumb_bob"
    fx, fy, cx, cy = float(camera.fx), float(camera.fy), float(camera.cx), float(camera.cy)
    t_ = store.types
    return t_["sensor_msgs/msg/CameraInfo"](
        header=t_["std_msgs/msg/Header"](stamp=_stamp(store, t), frame_id=WORLD_FRAME_ID),
        height=int(camera.height), width=int(camera.width), distortion_model=model,
        d=np.array(d, dtype=np.float64),
        k=np.array([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]),
        r=np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        p=np.array([fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
        binning_x=0, binning_y=0,
        roi=t_["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def camera_from_info(msg: Any, name: str = "") -> CameraIntrinsics:
    """The :class:`CameraIntrinsics` of a ``sensor_msgs/msg/CameraInfo`` (K and D; the models
    :func:`camera_info_msg` writes). Raises ValueError for another distortion model."""
    k = [float(v) for v in msg.k]
    d = tuple(float(v) for v in msg.d)
    if msg.distortion_model not in ("plumb_bob", "rational_polynomial", ""):
        raise ValueError(f"camera_info: distortion model {msg.distortion_model!r} is not OpenCV's plumb_bob or "
                         "rational_polynomial")
    return CameraIntrinsics(fx=k[0], fy=k[4], cx=k[2], cy=k[5], width=int(msg.width), height=int(msg.height),
                            dist=d or None, name=name)


def _stamp(store: Any, t: float) -> Any:
    sec = math.floor(t)
    nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return store.types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=nsec)


VideoFormat = Literal["h264", "jpeg"]
DEFAULT_QUALITY: dict[str, int] = {"h264": 23, "jpeg": 85}


class H264Encoder:
    """One H.264 stream (libx264 via PyAV): BGR frames in, one Annex B access unit out per frame.

    ``tune=zerolatency`` gives no B-frames and no lookahead, so every :meth:`encode` returns
    exactly the packet of that frame (what Foxglove's ``CompressedVideo`` needs); the first
    packet is an IDR with SPS/PPS in front. ``crf`` is x264's constant rate factor (0–51,
    lower is better; 23 is x264's default).
    """

    def __init__(self, width: int, height: int, crf: int = 23, preset: str = "superfast", gop: int = 300) -> None:
        with needs("H.264 video in session bags (or --bag-video jpeg)"):
            import av

        if width % 2 or height % 2:
            raise ValueError(f"H.264 (4:2:0) needs even frame sizes, got {width}×{height}; record with "
                             "--bag-video jpeg")
        self.width, self.height = width, height
        ctx = av.CodecContext.create("libx264", "w")
        ctx.width, ctx.height = width, height
        ctx.pix_fmt = "yuv420p"
        ctx.time_base = Fraction(1, 1000)
        ctx.gop_size = gop
        ctx.options = {"preset": preset, "tune": "zerolatency", "crf": str(crf)}
        self._ctx = ctx
        self._last_pts = -1

    def encode(self, image: np.ndarray, t: float) -> bytes:
        """The access unit of one BGR (or grey) uint8 frame at time ``t`` (s)."""
        import av

        fmt = "gray" if image.ndim == 2 else "bgr24"
        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format=fmt)
        self._last_pts = max(self._last_pts + 1, int(round(t * 1000)))
        vf.pts = self._last_pts
        packets = self._ctx.encode(vf)
        if len(packets) != 1:  # zerolatency never delays; anything else would misalign frames and times
            raise RuntimeError(f"H.264 encoder returned {len(packets)} packets for one frame")
        return bytes(packets[0])


class H264Decoder:
    """Decodes the access units an :class:`H264Encoder` wrote, in order, to BGR images."""

    def __init__(self) -> None:
        with needs("reading the H.264 video of a session bag"):
            import av

        self._ctx = av.CodecContext.create("h264", "r")
        self._ctx.thread_count = 1  # frame threads would delay the output by one frame per thread

    def decode(self, data: bytes | np.ndarray) -> list[np.ndarray]:
        """The images decoded from one message's data (normally one)."""
        import av

        out = self._ctx.decode(av.Packet(bytes(data)))
        return [f.to_ndarray(format="bgr24") for f in out]

    def flush(self) -> list[np.ndarray]:
        """Images still held by the decoder at the end of the stream."""
        return [f.to_ndarray(format="bgr24") for f in self._ctx.decode(None)]


def _color(store: Any, c: tuple[float, float, float, float] | None) -> Any:
    r, g, b, a = c if c is not None else (0.0, 0.0, 0.0, 0.0)
    return store.types["foxglove_msgs/msg/Color"](r=float(r), g=float(g), b=float(b), a=float(a))


def overlay_to_annotations(store: Any, overlay: Any, t: float) -> Any:
    """A :class:`gazeintent.adapters.annotate.Overlay` as ``foxglove_msgs/msg/ImageAnnotations`` stamped ``t``.

    Circles become ``CircleAnnotation``; polylines ``PointsAnnotation`` (LINE_LOOP when closed —
    the boxes —, LINE_STRIP otherwise — the gaze trail); labels ``TextAnnotation`` (Foxglove puts
    the text's bottom-left at the position; centred labels are shifted by an estimated width).
    """
    s = store.types
    stamp = _stamp(store, t)
    p2 = s["foxglove_msgs/msg/Point2"]
    pa = s["foxglove_msgs/msg/PointsAnnotation"]
    circles = [s["foxglove_msgs/msg/CircleAnnotation"](
        timestamp=stamp, position=p2(x=float(c.x), y=float(c.y)), diameter=2.0 * float(c.radius),
        thickness=float(c.thickness), fill_color=_color(store, c.fill), outline_color=_color(store, c.color))
        for c in overlay.circles]
    points = [pa(timestamp=stamp, type=pa.LINE_LOOP if ln.closed else pa.LINE_STRIP,
                 points=[p2(x=float(x), y=float(y)) for x, y in ln.points], outline_color=_color(store, ln.color),
                 outline_colors=[], fill_color=_color(store, None), thickness=float(ln.thickness))
              for ln in overlay.lines]
    texts = []
    for lb in overlay.labels:
        font = float(lb.size) / 0.72  # cap height → font size (em), roughly, for sans fonts
        x = float(lb.x) - (0.55 * font * len(lb.text) / 2 if lb.anchor == "center" else 0.0)
        texts.append(s["foxglove_msgs/msg/TextAnnotation"](
            timestamp=stamp, position=p2(x=x, y=float(lb.y)), text=lb.text, font_size=font,
            text_color=_color(store, lb.color), background_color=_color(store, lb.background)))
    return s["foxglove_msgs/msg/ImageAnnotations"](circles=circles, points=points, texts=texts)


class BagWriter:
    """Writes a session to a rosbag2 MCAP bag, flushing a complete split every ``flush_interval`` s.

    ``frames=False`` leaves world images out (they dominate the size). ``video`` chooses how
    frames are stored: ``"h264"`` (``foxglove_msgs/CompressedVideo``, default) or ``"jpeg"``
    (``sensor_msgs/CompressedImage``); ``quality`` is x264's CRF for H.264 (0–51, lower is
    better, default 23) and the JPEG quality for JPEG (1–100, default 85; ``jpeg_quality`` is
    its older name). ``frame_rate`` stores at most that many frames per second of the eye
    tracker's clock (None: every frame); note that ``rerun`` needs the frames that boxes were
    detected on. ``annotations`` adds a ``foxglove_msgs/ImageAnnotations`` message per stored
    frame (gaze, trail, boxes, distances, target, selection banners; see
    :mod:`gazeintent.adapters.annotate`). Thread-safe: the live loop writes from several threads.
    """

    def __init__(self, path: str | Path, flush_interval: float = 5.0, frames: bool = True,
                 jpeg_quality: int | None = None, video: VideoFormat = "h264", frame_rate: float | None = None,
                 quality: int | None = None, annotations: bool = True, trail_s: float = 0.5,
                 camera: CameraIntrinsics | None = None) -> None:
        if not flush_interval > 0:
            raise ValueError(f"flush_interval must be > 0 s, got {flush_interval!r}")
        if video not in DEFAULT_QUALITY:
            raise ValueError(f"video must be 'h264' or 'jpeg', got {video!r}")
        if jpeg_quality is not None:
            if video != "jpeg" or quality is not None:
                raise ValueError("jpeg_quality is the JPEG quality: use quality= with video='jpeg'")
            quality = jpeg_quality
        quality = DEFAULT_QUALITY[video] if quality is None else int(quality)
        lo, hi = (0, 51) if video == "h264" else (1, 100)
        if not lo <= quality <= hi:
            raise ValueError(f"quality for {video} must be in {lo}..{hi}, got {quality!r}")
        if frame_rate is not None and not frame_rate > 0:
            raise ValueError(f"frame_rate must be > 0 Hz (or None for every frame), got {frame_rate!r}")
        _deps.check()
        if frames and video == "h264":  # fail here, not on the first frame in the recorder thread
            with needs("H.264 video in session bags (or --bag-video jpeg)"):
                import av  # noqa: F401
        elif frames:
            with needs("JPEG frames in session bags"):
                import cv2  # noqa: F401
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already; bags are never overwritten")
        self.path.mkdir(parents=True)
        self.flush_interval = flush_interval
        self.frames = frames
        self.video = video
        self.quality = quality
        self.frame_rate = frame_rate
        self.annotations = annotations
        self.trail_s = trail_s
        self.camera = camera
        self._camera_written = False
        self.skipped_frames = 0  # frames left out by frame_rate
        self._store = typestore()
        self._lock = threading.RLock()
        self._writer: Any = None
        self._encoder: H264Encoder | None = None
        self._next_due = -math.inf
        # what the annotations of the next frame show: bounded by time (the trail) and count
        self._gaze: deque[GazeSample] = deque(maxlen=4096)
        self._boxes: tuple[Detection, ...] = ()
        self._decision: Decision | None = None
        self._selections: deque[Selection] = deque(maxlen=8)
        self._conns: dict[str, Any] = {}
        self._split = 0
        self._split_opened = 0.0
        # metadata.yaml is rewritten from these at every flush; per split only a small tuple is
        # kept (name, start ns, duration ns, message count), not the split's parsed YAML (~8 KB)
        self._files: list[tuple[str, int, int, int]] = []
        self._topics: dict[str, dict[str, Any]] = {}
        self._bag_format: tuple[Any, Any] | None = None  # (version, storage_identifier)
        self._last_ns = 0
        self._closed = False
        self.counts: dict[str, int] = {k: 0 for k in TOPICS}
        self._in_split = 0
        self.flushed = 0  # messages in completed splits: what survives a crash
        self._stop = threading.Event()
        self._timer = threading.Thread(target=self._flush_loop, name="bag-flush", daemon=True)
        self._timer.start()

    # -- writing ---------------------------------------------------------------------
    def write(self, item: BagItem) -> None:
        """Append one item (gaze, eye event, frame, detections, decision or selection)."""
        s = self._store.types
        if isinstance(item, GazeSample):
            with self._lock:
                self._gaze.append(item)
                while self._gaze and self._gaze[0].timestamp < item.timestamp - self.trail_s:
                    self._gaze.popleft()
            self._put("gaze", s[TOPICS["gaze"][1]](timestamp=float(item.timestamp), x=float(item.x),
                                                   y=float(item.y), confidence=float(item.confidence)))
        elif isinstance(item, EyeEvent):
            self._put("eye", s[TOPICS["eye"][1]](timestamp=float(item.timestamp), kind=EyeEventKind(item.kind).value,
                                                 value=float(item.value)))
        elif isinstance(item, Frame):
            if self.frames:
                self._put_frame(item)
        elif isinstance(item, Detections):
            self._boxes = item.detections
            det_t = s["gazeintent_msgs/msg/Detection"]
            dets = [det_t(x0=d.x0, y0=d.y0, x1=d.x1, y1=d.y1, label=d.label, score=float(d.score),
                          class_id=int(d.class_id), track_id=-1 if d.track_id is None else int(d.track_id),
                          unseen_s=float(d.unseen_s))
                    for d in item.detections]
            self._put("detections", s[TOPICS["detections"][1]](timestamp=float(item.timestamp),
                                                               frame_index=int(item.frame_index), detections=dets))
        elif isinstance(item, Decision):
            self._decision = item
            ids = sorted(item.distances)
            self._put("decision", s[TOPICS["decision"][1]](
                timestamp=float(item.timestamp), has_target=item.target is not None,
                target=-1 if item.target is None else int(item.target),
                track_ids=np.array(ids, dtype=np.int64),
                distances=np.array([item.distances[i] for i in ids], dtype=np.float64),
                method=item.method, has_label=item.label is not None, label=item.label or ""))
        elif isinstance(item, Selection):
            self._selections.append(item)
            self._put("selection", s[TOPICS["selection"][1]](
                timestamp=float(item.timestamp), track_id=int(item.track_id), label=item.label,
                confidence=float(item.confidence), closure_start=float(item.closure_start),
                closure_end=float(item.closure_end)))
        elif isinstance(item, SourceEvent):
            self._put("source_event", s[TOPICS["source_event"][1]](
                timestamp=float(item.timestamp), kind=str(item.kind), detail=str(item.detail)))
        else:
            raise TypeError(f"cannot record a {type(item).__name__}")

    def write_detections(self, timestamp: float, frame_index: int, detections: Sequence[Detection]) -> None:
        """Append the boxes found on frame ``frame_index``."""
        self.write(Detections(timestamp, frame_index, tuple(detections)))

    def _due(self, t: float) -> bool:
        """Whether the frame at ``t`` is stored under ``frame_rate`` (10 % slack for jitter)."""
        if self.frame_rate is None:
            return True
        period = 1.0 / self.frame_rate
        if t + 0.1 * period < self._next_due:
            return False
        # due times advance by whole periods (the average rate is frame_rate) but never lag this
        # frame by more than half a period, so a gap in the frames is not followed by a burst
        self._next_due = t + period if self._next_due == -math.inf else max(self._next_due + period, t + 0.5 * period)
        return True

    def _put_frame(self, frame: Frame) -> None:
        img = frame.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim not in (2, 3):
            raise ValueError(f"frame {frame.index}: image must be a uint8 H×W(×3) array")
        s = self._store.types
        with self._lock:  # index, image and annotations stay adjacent; the encoder belongs to the split
            if self._closed:
                raise ValueError(f"bag {self.path} is closed")
            if not self._due(frame.timestamp):
                self.skipped_frames += 1
                return
            if self._writer is None:
                self._open_split()
            stamp = _stamp(self._store, frame.timestamp)
            if self.video == "h264":
                h, w = img.shape[:2]
                if self._encoder is None or (self._encoder.width, self._encoder.height) != (w, h):
                    self._encoder = H264Encoder(w, h, crf=self.quality)
                data = np.frombuffer(self._encoder.encode(img, frame.timestamp), dtype=np.uint8)
                msg = s[TOPICS["video"][1]](timestamp=stamp, frame_id=WORLD_FRAME_ID, data=data, format="h264")
                key = "video"
            else:
                with needs("JPEG frames in session bags"):
                    import cv2

                ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
                if not ok:
                    raise ValueError(f"frame {frame.index}: JPEG encoding failed")
                header = s["std_msgs/msg/Header"](stamp=stamp, frame_id=WORLD_FRAME_ID)
                msg = s[TOPICS["frame"][1]](header=header, format="jpeg", data=buf.ravel())
                key = "frame"
            if self.camera is not None and not self._camera_written:
                self._put("camera_info", camera_info_msg(self._store, self.camera, frame.timestamp))
                self._camera_written = True
            self._put("frame_index", s[TOPICS["frame_index"][1]](timestamp=float(frame.timestamp),
                                                                 index=int(frame.index)))
            self._put(key, msg)
            if self.annotations:
                self._put("annotations", self._annotations(img.shape[1], img.shape[0], frame.timestamp))

    def _annotations(self, width: int, height: int, t: float) -> Any:
        from gazeintent.adapters.annotate import build_overlay

        recent = [s for s in self._selections if 0.0 <= t - s.timestamp <= 1.0]
        ov = build_overlay((width, height), self._boxes, self._decision, list(self._gaze), None, recent,
                           now=t, trail_s=self.trail_s)
        return overlay_to_annotations(self._store, ov, t)

    def _put(self, key: str, msg: Any) -> None:
        topic, msgtype = TOPICS[key]
        data = self._store.serialize_cdr(msg, msgtype)
        with self._lock:
            if self._closed:
                raise ValueError(f"bag {self.path} is closed")
            if self._writer is None:
                self._open_split()
            conn = self._conns.get(key)
            if conn is None:
                conn = self._writer.add_connection(topic, msgtype, typestore=self._store)
                self._conns[key] = conn
            ns = max(self._last_ns + 1, time.time_ns())
            self._last_ns = ns
            self._writer.write(conn, ns, data)
            self.counts[key] += 1
            self._in_split += 1

    # -- splits ----------------------------------------------------------------------
    def _split_dir(self) -> Path:
        return self.path / f".split{self._split}"

    def _open_split(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self._writer = Writer(self._split_dir(), version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._conns = {}
        self._encoder = None  # a fresh encoder starts with an IDR: every split decodes on its own
        self._split_opened = time.monotonic()

    def flush(self) -> None:
        """Close the current split (complete MCAP file) and rewrite ``metadata.yaml``."""
        with self._lock:
            if self._writer is None:
                return
            self._writer.close()
            self._writer = None
            d = self._split_dir()
            meta = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            name = f"{self.path.name}_{self._split}.mcap"
            (d / meta["relative_file_paths"][0]).replace(self.path / name)
            shutil.rmtree(d)
            f = meta["files"][0]
            self._files.append((name, int(f["starting_time"]["nanoseconds_since_epoch"]),
                                int(f["duration"]["nanoseconds"]), int(f["message_count"])))
            if self._bag_format is None:
                self._bag_format = (meta["version"], meta["storage_identifier"])
            for t in meta["topics_with_message_count"]:
                topic = self._topics.setdefault(t["topic_metadata"]["name"],
                                                {"topic_metadata": t["topic_metadata"], "message_count": 0})
                topic["message_count"] += int(t["message_count"])
            self._split += 1
            self.flushed += self._in_split
            self._in_split = 0
            self._write_metadata()

    def _write_metadata(self) -> None:
        assert self._bag_format is not None
        start = min(f[1] for f in self._files)
        end = max(f[1] + f[2] for f in self._files)
        info = {
            "version": self._bag_format[0],
            "storage_identifier": self._bag_format[1],
            "relative_file_paths": [f[0] for f in self._files],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f[3] for f in self._files),
            "topics_with_message_count": list(self._topics.values()),
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": f[0], "starting_time": {"nanoseconds_since_epoch": f[1]},
                       "duration": {"nanoseconds": f[2]}, "message_count": f[3]} for f in self._files],
            "custom_data": None,
            "ros_distro": "rosbags",
        }
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
        tmp.replace(self.path / "metadata.yaml")  # atomic: a reader never sees half a file

    def _flush_loop(self) -> None:
        while not self._stop.wait(min(0.1, self.flush_interval)):
            with self._lock:
                due = self._writer is not None and time.monotonic() - self._split_opened >= self.flush_interval
                if due and not self._closed:
                    self.flush()

    def close(self) -> None:
        """Flush and finish the bag (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._timer.join(timeout=2.0)
        self.flush()
        if not self._files:
            with self._lock:  # an empty session still leaves a readable (empty) bag
                self._open_split()
                self.flush()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_NO_IMAGE = np.zeros((0, 0, 3), np.uint8)
_NO_IMAGE.flags.writeable = False


class BagReader:
    """Reads a gazeintent bag back as the items that were written.

    Frames come back decoded (H.264 or JPEG, whichever the bag holds; bags from before H.264
    keep working) as :class:`Frame` items with the exact time and index the writer was given
    (grey frames come back as 3-channel BGR from H.264).
    ``frames=False`` skips the images (and their decoding); ``decode=False`` yields the frames'
    times and indices with an empty (0×0×3) image, without decoding. Topics this package did not
    write, and the Foxglove annotations (derived from the other topics), are skipped.
    """

    def __init__(self, path: str | Path, frames: bool = True, decode: bool = True) -> None:
        self.path = Path(path)
        if not (self.path / "metadata.yaml").is_file():
            hint = " (the recording was stopped before its first flush)" if any(self.path.glob(".split*")) else ""
            raise FileNotFoundError(f"{self.path}: not a rosbag2 bag, no metadata.yaml{hint}")
        _deps.check()
        self.frames = frames
        self.decode = decode
        self._store = typestore()

    def topics(self) -> dict[str, int]:
        """Message count per topic."""
        from rosbags.rosbag2 import Reader

        with Reader(self.path) as r:
            return {c.topic: c.msgcount for c in r.connections}

    def camera(self) -> CameraIntrinsics | None:
        """The world camera's intrinsics the bag records (``/gazeintent/world/camera_info``; the
        first message), or None when it records none (a Pupil Capture session, or a bag written
        before the topic existed)."""
        from rosbags.highlevel import AnyReader

        with AnyReader([self.path], default_typestore=self._store) as r:
            conns = [c for c in r.connections if c.topic == TOPICS["camera_info"][0]]
            if not conns:  # (messages() of no connections would be every message)
                return None
            for conn, _, raw in r.messages(connections=conns):
                return camera_from_info(r.deserialize(raw, conn.msgtype), name=f"camera_info of {self.path.name}")
        return None

    def _frame(self, image: np.ndarray, stamp: float, pending_index: tuple[float, int] | None) -> Frame:
        if pending_index is not None and abs(pending_index[0] - stamp) < 1e-6:
            ts, index = pending_index
        else:
            ts, index = stamp, -1
        return Frame(ts, index, image)

    def __iter__(self) -> Iterator[BagItem]:
        # AnyReader deserialises with the definitions the bag itself carries, so a bag written
        # before a message gained a field (gazeintent_msgs/Detection's unseen_s) still reads.
        from rosbags.highlevel import AnyReader

        pending_index: tuple[float, int] | None = None
        decoder: H264Decoder | None = None
        with AnyReader([self.path], default_typestore=self._store) as r:
            for conn, _, raw in r.messages():
                key = _BY_TOPIC.get(conn.topic)
                if key is None or key in ("annotations", "camera_info"):
                    continue  # a topic someone else added to the bag, derived data, or :meth:`camera`
                if key in ("frame", "video") and not self.frames:
                    continue
                m: Any = r.deserialize(raw, conn.msgtype)
                if key == "gaze":
                    yield GazeSample(m.timestamp, m.x, m.y, m.confidence)
                elif key == "eye":
                    yield EyeEvent(m.timestamp, EyeEventKind(m.kind), m.value)
                elif key == "frame_index":
                    pending_index = (m.timestamp, m.index)
                elif not self.decode and key in ("frame", "video"):
                    stamp = m.header.stamp if key == "frame" else m.timestamp
                    yield self._frame(_NO_IMAGE, stamp.sec + stamp.nanosec * 1e-9, pending_index)
                    pending_index = None
                elif key == "frame":
                    with needs("reading the JPEG frames of a session bag"):
                        import cv2

                    img = cv2.imdecode(np.asarray(m.data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
                    if img is None:
                        raise ValueError(f"{self.path}: undecodable image in {conn.topic}")
                    yield self._frame(img, m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, pending_index)
                    pending_index = None
                elif key == "video":
                    if m.format != "h264":
                        raise ValueError(f"{self.path}: {conn.topic} holds {m.format!r} video; only h264 is read")
                    if decoder is None:
                        decoder = H264Decoder()
                    images = decoder.decode(m.data)
                    if len(images) != 1:  # the writer's streams never delay: one message, one image
                        raise ValueError(f"{self.path}: {conn.topic} message decoded to {len(images)} images")
                    yield self._frame(images[0], m.timestamp.sec + m.timestamp.nanosec * 1e-9, pending_index)
                    pending_index = None
                elif key == "detections":
                    yield Detections(m.timestamp, m.frame_index, tuple(
                        Detection(d.x0, d.y0, d.x1, d.y1, d.label, d.score, d.class_id,
                                  None if d.track_id < 0 else d.track_id, getattr(d, "unseen_s", 0.0))
                        for d in m.detections))
                elif key == "decision":
                    yield Decision(m.timestamp, m.target if m.has_target else None,
                                   {int(i): float(v) for i, v in zip(m.track_ids, m.distances)},
                                   m.method, m.label if m.has_label else None)
                elif key == "selection":
                    yield Selection(m.timestamp, m.track_id, m.label, m.confidence, m.closure_start, m.closure_end)
                elif key == "source_event":
                    yield SourceEvent(m.timestamp, m.kind, m.detail)


def replay_bag(path: str | Path, frames: bool = True) -> Iterator[BagItem]:
    """The items of a gazeintent bag, in the order they were written."""
    return iter(BagReader(path, frames=frames))


class _SessionState:
    """What was known at any time of a recorded session (everything but the images), for drawing.

    Boxes are those detected on the frame itself when the bag has them, else the last ones
    detected on an earlier frame (what a tracker holds); decision, gaze trail, selections and
    gesture state are the latest at the frame's time. The gesture state is recomputed by a
    :class:`~gazeintent.method.gesture.GestureConfirmer` from the recorded gaze, eye events and
    decisions (bags do not store it).
    """

    def __init__(self, items: Sequence[BagItem], gesture: str = "confidence", trail_s: float = 0.5) -> None:
        from gazeintent.method.gesture import GestureConfig, GestureConfirmer

        confirmer = GestureConfirmer(GestureConfig(source=gesture, on_backwards="skip"))  # type: ignore[arg-type]
        self.trail_s = trail_s
        self.boxes: dict[int, tuple[Detection, ...]] = {}
        self.gaze: list[GazeSample] = []
        self.decisions: list[Decision] = []
        self.selections: list[Selection] = []
        self.gesture: list[tuple[float, str]] = []
        for it in items:
            if isinstance(it, Detections):
                self.boxes[it.frame_index] = it.detections
                continue
            if isinstance(it, GazeSample):
                self.gaze.append(it)
                confirmer.update_gaze(it)
            elif isinstance(it, EyeEvent):
                confirmer.update_eye(it)
            elif isinstance(it, Decision):
                self.decisions.append(it)
                confirmer.update_decision(it)
            elif isinstance(it, Selection):
                self.selections.append(it)
            else:
                continue
            state = confirmer.state.value
            if not self.gesture or self.gesture[-1][1] != state:
                self.gesture.append((it.timestamp, state))
        # the bag keeps write order; times are what the lookups below bisect on
        self.gaze.sort(key=lambda g: g.timestamp)
        self.decisions.sort(key=lambda d: d.timestamp)
        self.gesture.sort(key=lambda g: g[0])
        self._gaze_t = [g.timestamp for g in self.gaze]
        self._dec_t = [d.timestamp for d in self.decisions]
        self._ges_t = [g[0] for g in self.gesture]
        self._box_idx = sorted(self.boxes)

    def at(self, frame: Frame) -> tuple[tuple[Detection, ...], Decision | None, list[GazeSample], str | None,
                                        list[Selection]]:
        """(boxes, decision, recent gaze, gesture state, recent selections) at ``frame``."""
        import bisect

        t = frame.timestamp
        boxes = self.boxes.get(frame.index)
        if boxes is None:
            k = bisect.bisect_left(self._box_idx, frame.index)
            boxes = self.boxes[self._box_idx[k - 1]] if k > 0 else ()
        i = bisect.bisect_right(self._dec_t, t)
        decision = self.decisions[i - 1] if i > 0 else None
        hi = bisect.bisect_right(self._gaze_t, t)
        lo = bisect.bisect_left(self._gaze_t, t - self.trail_s)
        j = bisect.bisect_right(self._ges_t, t)
        state = self.gesture[j - 1][1] if j > 0 else None
        recent = [s for s in self.selections if 0.0 <= t - s.timestamp <= 5.0]
        return boxes, decision, self.gaze[lo:hi], state, recent


def annotated_video(bag: str | Path, out: str | Path, items: Sequence[BagItem] | None = None,
                    gesture: str = "confidence", codec: Literal["h264", "mp4v"] = "h264",
                    progress: bool = False) -> int:
    """Write the bag's frames with the recorded gaze, boxes, decisions and selections drawn on
    them (:mod:`gazeintent.adapters.annotate`) to the MP4 ``out``; returns the number of frames.

    ``items``: the bag's items without images if already read (saves a pass). Frames are
    streamed one at a time, so memory stays bounded for long sessions.
    """
    from tqdm import tqdm

    from gazeintent.adapters.annotate import VideoSink

    if items is None:
        items = list(BagReader(bag, frames=False))
    state = _SessionState(items, gesture=gesture)
    n_frames = BagReader(bag).topics()
    total = sum(v for k, v in n_frames.items() if k in (TOPICS["frame"][0], TOPICS["video"][0]))
    if total == 0:
        raise ValueError(f"{bag} holds no world frames (recorded with --no-frames-in-bag?): nothing to draw on")
    n = 0
    with VideoSink(out, codec=codec, blocking=True) as sink, \
            tqdm(total=total, disable=not progress, unit="frame", desc="video") as bar:
        for it in BagReader(bag):
            if isinstance(it, Frame):
                boxes, decision, gaze, ges, sel = state.at(it)
                sink.on_frame(it, boxes, decision, gaze, ges, sel)
                n += 1
                bar.update()
    if n != total:
        raise RuntimeError(f"{bag}: {total} frames in the bag but {n} decoded")
    return n


@dataclass
class RerunResult:
    """Decisions and selections recomputed from a bag, next to the recorded ones."""

    decisions: list[Decision]
    selections: list[Selection]
    recorded_decisions: list[Decision]
    recorded_selections: list[Selection]
    #: box sets whose frame the bag lacks (the live recorder dropped it under load): skipped,
    #: the previous boxes stay in force
    missing_frames: int = 0

    @property
    def agreement(self) -> float:
        """Share of gaze samples whose recomputed target equals the recorded one (NaN if none)."""
        n = min(len(self.decisions), len(self.recorded_decisions))
        if n == 0:
            return math.nan
        same = sum(a.target == b.target for a, b in zip(self.decisions, self.recorded_decisions))
        return same / n


def rerun(items: Iterator[BagItem] | list[BagItem], classifier: Any, confirmer: Any | None = None) -> RerunResult:
    """Recompute decisions (and gesture selections) from a recorded session through the same
    per-sample step as the live loop (:class:`gazeintent.method.pipeline.Pipeline`).

    Recorded boxes take effect at the same gaze sample as live (the loop records a box set right
    before the decision that first uses it), together with the frame they were detected on, so
    only the frames' compression separates a rerun with the same settings from the live run.
    Raises ``ValueError`` if the bag has boxes but no frames (recorded with
    ``--no-frames-in-bag``); a box set whose single frame is missing (the recorder drops frames
    it cannot keep up with) is skipped and counted in ``missing_frames``.
    """
    from gazeintent.method.pipeline import Pipeline, TrackedFrame

    pipe = Pipeline(classifier, confirmer)
    frames: dict[int, Frame] = {}
    any_frame = False
    out = RerunResult([], [], [], [])
    for it in items:
        if isinstance(it, Frame):
            frames[it.index] = it
            for old in [k for k in frames if k < it.index - 64]:
                del frames[old]
        elif isinstance(it, Detections):
            frame = frames.get(it.frame_index)
            if frame is None:
                out.missing_frames += 1
                continue
            pipe.feed(TrackedFrame(frame, tuple(it.detections)))
        elif isinstance(it, (EyeEvent, GazeSample)):
            step = pipe.feed(it)
            if step.decision is not None:
                out.decisions.append(step.decision)
            out.selections += step.selections
        elif isinstance(it, Decision):
            out.recorded_decisions.append(it)
        elif isinstance(it, Selection):
            out.recorded_selections.append(it)
        if isinstance(it, Frame):
            any_frame = True
    if out.missing_frames and not any_frame:
        raise ValueError("the bag has boxes but no frames: re-running needs the world images in the bag "
                         "(recorded without --no-frames-in-bag)")
    return out
