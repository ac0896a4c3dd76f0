"""A protocol-faithful Pupil Capture stand-in: Pupil Remote + IPC backbone over ZMQ.

What it reproduces of Pupil Capture's Network API (pupil_src/shared_modules/pupil_remote.py,
zmq_tools.py, frame_publisher.py of pupil-labs/pupil):

* **Pupil Remote**, a ZMQ ``REP`` socket (default port 50020) answering ``SUB_PORT``,
  ``PUB_PORT``, ``t`` (Pupil time, ``repr(float)``), ``T <float>`` ("Timesync successful." or
  "'<x>' cannot be converted to float."), ``R [name]``/``r``/``C``/``c`` ("OK", and a
  ``notify.*`` message on the backbone), ``v`` (version), anything else "Unknown command.";
  a multipart request is forwarded to the backbone ("Message forwarded.").
* **IPC backbone**: an ``XSUB`` socket publishers connect to (``PUB_PORT``) forwarded to an
  ``XPUB`` socket subscribers connect to (``SUB_PORT``), subscriptions flowing back upstream.
* **Messages**: multipart ``[topic, msgpack(payload), *raw frames]``; gaze
  ``gaze.3d.{0,1,01}.`` with ``norm_pos`` (origin bottom-left), ``confidence``, ``timestamp``,
  ``base_data``; ``frame.world`` (Frame Publisher, ``format="jpeg"|"bgr"|"gray"``) with
  width/height/index/timestamp and the image bytes as the third part; ``blinks`` onset and
  offset messages (``type``, ``confidence``, ``timestamp``).

It streams a *timeline*: a Pupil Player export (:func:`timeline_from_recording`) or synthetic
gaze from a callback (:func:`synthetic_timeline`; 200 Hz gaze, 30 fps JPEG frames by default).
Its Pupil clock starts at the timeline's first timestamp, so a replayed export is published with
its recorded timestamps. ``stop()`` then ``start()`` brings it back on the same ports with the
clock still running (a Capture restart as a client sees it). A Capture that comes back with its
clock near 0 is a *new* stand-in on the old Pupil Remote port (``port=old.remote_port``, new
backbone ports) whose timeline starts at 0; ``T`` from any client moves the clock (and the
published timestamps) at once while the stream keeps its pace.
"""

from __future__ import annotations

import csv
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gazeintent._extras import needs, optional

with optional("the Pupil Capture stand-in (pupil-sim)") as _deps:
    import msgpack
    import zmq

__all__ = ["TimelineEvent", "PupilCaptureStandIn", "timeline_from_recording", "timeline_from_samples",
           "synthetic_timeline", "gaze_payload", "blink_events", "card_image"]

log = logging.getLogger(__name__)

DEFAULT_VERSION = "3.5.8-gazeintent-standin"


@dataclass(frozen=True, slots=True)
class TimelineEvent:
    """One message to publish at recorded time ``t``: topic, payload (no timestamp needed) and,
    for frames, a callable producing the BGR image (encoded at publish time), or the encoded
    image as ``bytes`` (published as they are, with the payload's width, height and format)."""

    t: float
    topic: str
    payload: dict[str, Any]
    image: Callable[[], np.ndarray | bytes] | None = None


def card_image(width: int, height: int, index: int) -> np.ndarray:
    """A BGR test image: a gradient with a moving bright square (so frames differ)."""
    x = np.linspace(0, 255, width, dtype=np.float32)
    y = np.linspace(0, 255, height, dtype=np.float32)
    img = np.empty((height, width, 3), np.uint8)
    img[..., 0] = x[None, :].astype(np.uint8)
    img[..., 1] = y[:, None].astype(np.uint8)
    img[..., 2] = 96
    s = max(8, min(width, height) // 8)
    cx = (index * 17) % max(1, width - s)
    img[height // 2 - s // 2: height // 2 + s // 2, cx: cx + s] = 255
    return img


def gaze_payload(t: float, nx: float, ny: float, conf: float, eyes: Sequence[int]) -> dict[str, Any]:
    """A gaze datum as Capture's 3d gaze mappers publish it (``eyes``: [0], [1] or [0, 1])."""
    eye_tag = "".join(str(e) for e in eyes) or "01"
    return {
        "topic": f"gaze.3d.{eye_tag}.",
        "norm_pos": [nx, ny],
        "confidence": conf,
        "timestamp": t,
        "base_data": [{"topic": f"pupil.{e}.3d", "id": e, "timestamp": t, "confidence": conf,
                       "norm_pos": [0.5, 0.5]} for e in eyes],
    }


def blink_events(blinks: Sequence[tuple[float, float, float]]) -> list[TimelineEvent]:
    """Blink detector onset and offset messages for (start, end, confidence) triples."""
    out = []
    for start, end, conf in blinks:
        for kind, t in (("onset", start), ("offset", end)):
            out.append(TimelineEvent(t, "blinks", {"topic": "blink", "type": kind, "confidence": conf,
                                                    "timestamp": t, "base_data": [], "record": True}))
    return out


def _card_frames(t0: float, t1: float, rate: float, size: tuple[int, int]) -> list[TimelineEvent]:
    w, h = size
    cache: dict[int, np.ndarray] = {}

    def card(i: int) -> Callable[[], np.ndarray]:
        """A loader of test card ``i`` (built on first use)."""
        # 30 distinct cards, reused: the content is a stand-in, the index field is exact.
        return lambda: cache.setdefault(i % 30, card_image(w, h, i % 30))

    n = int(math.floor((t1 - t0) * rate)) + 1
    return [TimelineEvent(t0 + i / rate, "frame.world",
                          {"topic": "frame", "width": w, "height": h, "index": i, "timestamp": t0 + i / rate,
                           "format": "jpeg"}, card(i)) for i in range(n)]


def timeline_from_recording(export_dir: str | Path, frame_size: tuple[int, int] = (1280, 720),
                            frame_rate: float = 30.0) -> list[TimelineEvent]:
    """The messages Capture would have published for a Pupil Player export.

    Gaze rows keep their timestamps, ``norm_pos`` and confidence; the eye ids come from
    ``base_data`` (``"<ts>-<eye>"``). World frames come from the export's video when present,
    otherwise synthetic test cards at ``frame_rate`` carry the frame messages.
    """
    from gazeintent.adapters.sources.pupil_recording import PupilRecording

    rec = PupilRecording(export_dir, frame_size=frame_size, speed=None)
    base: dict[float, list[int]] = {}
    with (rec.path / "gaze_positions.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            eyes = sorted({int(b.rsplit("-", 1)[1]) for b in r.get("base_data", "").split() if "-" in b})
            base[float(r["gaze_timestamp"])] = eyes
    events = []
    for g in rec.gaze_rows:
        payload = gaze_payload(g.timestamp, g.norm_x, g.norm_y, g.confidence, base.get(g.timestamp, [0, 1]))
        events.append(TimelineEvent(g.timestamp, payload["topic"], payload))
    events += blink_events([(b.start, b.end, b.confidence) for b in rec.blinks])
    w, h = rec.frame_size
    if rec.has_video:
        from gazeintent.method.types import Frame

        for item in rec:
            if isinstance(item, Frame):
                img = item.image
                events.append(TimelineEvent(item.timestamp, "frame.world",
                                            {"topic": "frame", "width": w, "height": h, "index": item.index,
                                             "timestamp": item.timestamp, "format": "jpeg"},
                                            lambda im=img: im))  # type: ignore[misc]  # mypy cannot infer a lambda with defaults
    else:
        events += _card_frames(rec.gaze_rows[0].timestamp, rec.gaze_rows[-1].timestamp, frame_rate, (w, h))
    events.sort(key=lambda e: e.t)
    return events


def timeline_from_samples(
    gaze: Sequence[Any],
    frame_size: tuple[int, int],
    blinks: Sequence[tuple[float, float]] = (),
    frames: Sequence[tuple[float, Callable[[], np.ndarray | bytes]]] = (),
) -> list[TimelineEvent]:
    """Messages for gaze samples in frame *pixels* (:class:`~gazeintent.method.types.GazeSample`,
    converted back to Pupil's normalised coordinates; NaN samples are left out, Capture never
    sends them), blinks as (start, end) and frames as (timestamp, image loader)."""
    from gazeintent.adapters.sources.coords import pixel_to_norm

    w, h = frame_size
    events = []
    for s in gaze:
        if math.isfinite(s.x) and math.isfinite(s.y):
            nx, ny = pixel_to_norm(s.x, s.y, w, h)
            events.append(TimelineEvent(s.timestamp, "gaze.3d.01.",
                                        gaze_payload(s.timestamp, nx, ny, s.confidence, [0, 1])))
    events += blink_events([(a, b, 0.9) for a, b in blinks])
    for i, (t, image) in enumerate(frames):
        events.append(TimelineEvent(t, "frame.world", {"topic": "frame", "width": w, "height": h, "index": i,
                                                       "timestamp": t, "format": "jpeg"}, image))
    events.sort(key=lambda e: e.t)
    return events


def synthetic_timeline(
    duration: float,
    gaze_fn: Callable[[float], tuple[float, float, float]],
    frame_size: tuple[int, int] = (1280, 720),
    gaze_rate: float = 200.0,
    frame_rate: float = 30.0,
    blinks: Sequence[tuple[float, float]] = (),
    frame_fn: Callable[[int, float], np.ndarray] | None = None,
    t0: float = 0.0,
) -> list[TimelineEvent]:
    """Synthetic stream: ``gaze_fn(t) -> (nx, ny, confidence)`` sampled at ``gaze_rate`` (binocular
    topic), frames at ``frame_rate`` (``frame_fn(index, t)`` or a test card), and blinks given as
    (start, end) times."""
    if duration <= 0 or gaze_rate <= 0 or frame_rate <= 0:
        raise ValueError("duration, gaze_rate and frame_rate must be > 0")
    n = int(duration * gaze_rate)
    events = []
    for i in range(n):
        t = t0 + i / gaze_rate
        nx, ny, c = gaze_fn(t - t0)
        events.append(TimelineEvent(t, "gaze.3d.01.", gaze_payload(t, nx, ny, c, [0, 1])))
    events += blink_events([(t0 + s, t0 + e, 0.9) for s, e in blinks])
    frames = _card_frames(t0, t0 + duration - 1e-9, frame_rate, frame_size)
    if frame_fn is not None:
        frames = [TimelineEvent(f.t, f.topic, f.payload,
                                (lambda i=f.payload["index"], t=f.t: frame_fn(i, t)))  # type: ignore[misc]  # as above
                  for f in frames]
    events += frames
    events.sort(key=lambda e: e.t)
    return events


@dataclass
class StandInStats:
    """What the stand-in has done (for tests and the CLI)."""

    published: dict[str, int] = field(default_factory=dict)
    commands: list[str] = field(default_factory=list)
    recording: bool = False
    calibrating: bool = False


class PupilCaptureStandIn:
    """Pupil Capture's network face, streaming a timeline (see module doc).

    ``port=0`` binds Pupil Remote to a free port (read it from :attr:`remote_port` after
    :meth:`start`); the backbone ports are always picked free at the first start and reused on
    restarts. ``loop=True`` replays the timeline forever, shifted so timestamps keep increasing.
    ``wait_for_subscriber`` holds the stream until a subscriber is connected (a test aid; Capture
    itself streams regardless). ``on_publish(topic, payload, perf_counter_time)`` is called right
    before each gaze message is sent (used by the latency benchmark).
    """

    def __init__(
        self,
        timeline: Sequence[TimelineEvent],
        host: str = "127.0.0.1",
        port: int = 0,
        speed: float = 1.0,
        loop: bool = False,
        jpeg_quality: int = 80,
        frame_format: str = "jpeg",
        version: str = DEFAULT_VERSION,
        wait_for_subscriber: bool = False,
        on_publish: Callable[[str, dict[str, Any], float], None] | None = None,
    ) -> None:
        _deps.check()
        if not timeline:
            raise ValueError("empty timeline: nothing to stream")
        if frame_format not in ("jpeg", "bgr", "gray"):
            raise ValueError(f"frame_format must be jpeg, bgr or gray, got {frame_format!r}")
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed!r}")
        self.timeline = list(timeline)
        self.host = host
        self.remote_port = port
        self.sub_port = 0  # XPUB: subscribers connect here (answer to SUB_PORT)
        self.pub_port = 0  # XSUB: publishers connect here (answer to PUB_PORT)
        self.speed = speed
        self.loop = loop
        self.jpeg_quality = jpeg_quality
        self.frame_format = frame_format
        self.version = version
        self.wait_for_subscriber = wait_for_subscriber
        self.on_publish = on_publish
        self.stats = StandInStats()
        self._ctx: zmq.Context[zmq.Socket[bytes]] = zmq.Context.instance()
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._subscribed = threading.Event()
        self._lock = threading.Lock()
        # Pupil clock: pupil_time = monotonic() - timebase. Starts at the timeline's first t.
        self._timebase = time.monotonic() - self.timeline[0].t
        self._pos = 0  # next timeline event
        self._cycle = 0
        self._span = self.timeline[-1].t - self.timeline[0].t + 1.0 / 200.0
        self._shift = 0.0  # added to timeline times (restarts, loops, T)
        self.running = False
        self.finished = threading.Event()

    # -- clock ---------------------------------------------------------------------------
    def pupil_time(self) -> float:
        """The stand-in's Pupil clock (what ``t`` answers)."""
        return time.monotonic() - self._timebase

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> PupilCaptureStandIn:
        """Bind the sockets and start streaming (from where a previous run stopped)."""
        if self.running:
            return self
        self._stop.clear()
        self._subscribed.clear()
        self.finished.clear()
        remote = self._ctx.socket(zmq.REP)
        xsub = self._ctx.socket(zmq.XSUB)
        xpub = self._ctx.socket(zmq.XPUB)
        for s in (remote, xsub, xpub):
            s.setsockopt(zmq.LINGER, 0)
        try:
            self.remote_port = self._bind(remote, self.remote_port)
            self.pub_port = self._bind(xsub, self.pub_port)
            self.sub_port = self._bind(xpub, self.sub_port)
        except zmq.ZMQError:
            for s in (remote, xsub, xpub):
                s.close(0)
            raise
        # the next event is due "now" on the Pupil clock: a restart continues the timeline
        nxt = self.timeline[self._pos].t + self._cycle * self._span
        self._shift = max(self._shift, self.pupil_time() - nxt) if self._pos or self._cycle else self._shift
        self._control_n = getattr(self, "_control_n", 0) + 1
        control_url = f"inproc://gazeintent-standin-{id(self)}-{self._control_n}"
        self._control = self._ctx.socket(zmq.PAIR)
        self._control.setsockopt(zmq.LINGER, 0)
        self._control.bind(control_url)
        self._threads = [
            threading.Thread(target=self._proxy_loop, args=(xsub, xpub, control_url), name="standin-backbone",
                             daemon=True),
            threading.Thread(target=self._remote_loop, args=(remote,), name="standin-remote", daemon=True),
            threading.Thread(target=self._publish_loop, name="standin-publisher", daemon=True),
        ]
        for t in self._threads:
            t.start()
        self.running = True
        return self

    def _bind(self, sock: zmq.Socket[bytes], port: int) -> int:
        if port:
            sock.bind(f"tcp://{self.host}:{port}")
            return port
        return sock.bind_to_random_port(f"tcp://{self.host}")

    def stop(self) -> None:
        """Close every socket and join the threads (Capture going away). ``start()`` resumes."""
        if not self.running:
            return
        self._stop.set()
        try:
            self._control.send(b"TERMINATE", zmq.NOBLOCK)  # waits in the pipe if the proxy has not started
        except zmq.Again:
            pass
        for t in self._threads:
            t.join(timeout=5.0)
        self._control.close(0)
        self._threads = []
        self.running = False

    def __enter__(self) -> PupilCaptureStandIn:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- threads -------------------------------------------------------------------------
    def _proxy_loop(self, xsub: zmq.Socket[bytes], xpub: zmq.Socket[bytes], control_url: str) -> None:
        # Connected first, so that stop()'s TERMINATE always has a peer to wait in.
        control = self._ctx.socket(zmq.PAIR)
        control.setsockopt(zmq.LINGER, 0)
        control.connect(control_url)
        poller = zmq.Poller()
        poller.register(xsub, zmq.POLLIN)
        poller.register(xpub, zmq.POLLIN)
        try:
            # Until the first subscription: forward here, watching for it (wait_for_subscriber).
            while not self._stop.is_set() and not self._subscribed.is_set():
                for sock, _ in poller.poll(50):
                    if sock is xsub:
                        xpub.send_multipart(xsub.recv_multipart())
                    else:
                        msg = xpub.recv_multipart()  # subscriptions (b"\x01topic") flow upstream
                        xsub.send_multipart(msg)
                        if msg and msg[0][:1] == b"\x01":
                            self._subscribed.set()
            if not self._stop.is_set():
                # Then libzmq's own proxy, as Capture's backbone runs it (zmq.proxy in a thread):
                # no Python, no GIL, per message; stop() ends it with TERMINATE.
                zmq.proxy_steerable(xsub, xpub, None, control)
        finally:
            control.close(0)
            xsub.close(0)
            xpub.close(0)

    def _remote_loop(self, remote: zmq.Socket[bytes]) -> None:
        notifier = self._ctx.socket(zmq.PUB)
        notifier.setsockopt(zmq.LINGER, 0)
        notifier.connect(f"tcp://{self.host}:{self.pub_port}")
        try:
            while not self._stop.is_set():
                if not remote.poll(50):
                    continue
                parts = remote.recv_multipart()
                if len(parts) > 1:
                    notifier.send_multipart(parts)
                    remote.send_string("Message forwarded.")
                    continue
                try:
                    msg = parts[0].decode("utf-8")
                except UnicodeDecodeError:
                    msg = ""
                remote.send_string(self._answer(msg, notifier))
        finally:
            remote.close(0)
            notifier.close(0)

    def _notify(self, notifier: zmq.Socket[bytes], subject: str, **extra: Any) -> None:
        payload = {"subject": subject, **extra}
        notifier.send_multipart([f"notify.{subject}".encode(), msgpack.packb(payload, use_bin_type=True)])

    def _answer(self, msg: str, notifier: zmq.Socket[bytes]) -> str:
        """Pupil Remote's reply to a single-part request (mirrors pupil_remote.py's on_recv)."""
        with self._lock:
            self.stats.commands.append(msg)
        if msg == "SUB_PORT":
            return str(self.sub_port)
        if msg == "PUB_PORT":
            return str(self.pub_port)
        if not msg:
            return "Unknown command."
        head = msg[0]
        if head == "R":
            self.stats.recording = True
            self._notify(notifier, "recording.should_start", session_name=msg[2:])
            return "OK"
        if head == "r":
            self.stats.recording = False
            self._notify(notifier, "recording.should_stop")
            return "OK"
        if msg == "C":
            self.stats.calibrating = True
            self._notify(notifier, "calibration.should_start")
            return "OK"
        if msg == "c":
            self.stats.calibrating = False
            self._notify(notifier, "calibration.should_stop")
            return "OK"
        if head == "T":
            try:
                target = float(msg[2:])
            except ValueError:
                return f"'{msg[2:]}' cannot be converted to float."
            with self._lock:
                old = self.pupil_time()
                self._timebase = time.monotonic() - target
                self._shift += target - old  # published timestamps follow the new clock
            return "Timesync successful."
        if head == "t":
            return repr(self.pupil_time())
        if head == "v":
            return self.version
        return "Unknown command."

    def _encode(self, image: np.ndarray) -> tuple[bytes, int, int]:
        with needs("the stand-in's world frames"):
            import cv2

        h, w = image.shape[:2]
        if self.frame_format == "jpeg":
            ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            if not ok:
                raise ValueError("JPEG encoding failed")
            return buf.tobytes(), w, h
        if self.frame_format == "gray":
            return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).tobytes(), w, h
        return np.ascontiguousarray(image).tobytes(), w, h

    def _publish_loop(self) -> None:
        pub = self._ctx.socket(zmq.PUB)
        pub.setsockopt(zmq.LINGER, 0)
        pub.connect(f"tcp://{self.host}:{self.pub_port}")
        try:
            if self.wait_for_subscriber:
                while not self._subscribed.wait(0.05):
                    if self._stop.is_set():
                        return
                time.sleep(0.1)  # let the subscription reach this PUB through the XSUB
            else:
                time.sleep(0.05)  # PUB→XSUB connect
            wall0 = time.monotonic()
            first = self.timeline[self._pos].t + self._cycle * self._span + self._shift
            shift_seen = self._shift
            while not self._stop.is_set():
                if self._shift != shift_seen:  # a client's T moved the clock: keep the pace, not the old schedule
                    first += self._shift - shift_seen
                    shift_seen = self._shift
                if self._pos >= len(self.timeline):
                    if not self.loop:
                        self.finished.set()
                        self._stop.wait()
                        return
                    self._pos = 0
                    self._cycle += 1
                ev = self.timeline[self._pos]
                ts = ev.t + self._cycle * self._span + self._shift
                due = wall0 + (ts - first) / self.speed
                delay = due - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    return
                payload = dict(ev.payload)
                payload["timestamp"] = ts
                parts = [ev.topic.encode()]
                if ev.image is not None:
                    try:
                        image = ev.image()
                        if isinstance(image, bytes):
                            # already encoded (as a camera's MJPEG that Capture's Frame Publisher
                            # forwards without re-encoding): the payload states size and format
                            data = image
                        else:
                            data, w, h = self._encode(image)
                            payload.update(width=w, height=h, format=self.frame_format)
                    except Exception as e:  # one bad image must not end the stream
                        log.warning("stand-in: cannot encode frame %s: %r", payload.get("index"), e)
                        self._pos += 1
                        continue
                    parts += [msgpack.packb(payload, use_bin_type=True), data]
                else:
                    parts.append(msgpack.packb(payload, use_bin_type=True))
                key = ev.topic.split(".")[0]
                if self.on_publish is not None and key == "gaze":
                    self.on_publish(ev.topic, payload, time.perf_counter())
                pub.send_multipart(parts, copy=False)
                self._pos += 1
                self.stats.published[key] = self.stats.published.get(key, 0) + 1
        finally:
            pub.close(0)
