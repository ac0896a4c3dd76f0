"""Pupil Core live: a client of Pupil Capture's Network API (Pupil Remote + IPC backbone).

Handshake: a ``REQ`` socket to Pupil Remote asks ``SUB_PORT`` (the backbone port subscribers
connect to), ``v`` (version) and ``t`` (Pupil time, to estimate the clock offset); ``T <t>``
optionally sets the Pupil clock. Then a ``SUB`` socket subscribes to the topics
(``gaze.`` — every 2d/3d monocular/binocular mapper —, ``frame.world`` from the Frame Publisher
plugin, ``blinks``).

Threads: whoever services the sockets — :meth:`PupilCapture.read` itself by default, or a
background receiver thread with ``threaded=True`` — turns gaze and blink messages into items at
once and hands world frames to a *decoder* thread (JPEG decoding takes milliseconds and must
never delay a gaze sample). Every frame is decoded: frames wait for the decoder in a queue of
``frame_backlog`` frames, so a decoder held up for a moment by a busy machine catches up instead
of losing frames; only beyond that — the machine cannot keep up, and older frames would only
make the boxes stale — is the oldest waiting frame dropped (``frame_skipped``). Decoded frames
come back through a bounded queue (at most ``frame_backlog`` frames in it), with an inproc ZMQ
wake-up so a ``read`` waiting in ``poll`` returns them at once.

Liveness: every ``heartbeat_interval`` the socket owner sends ``t`` on its REQ socket. No answer
within ``heartbeat_timeout`` means Capture is gone: the REQ socket is thrown away (a REQ socket
that missed its reply is stuck in the send-receive lockstep) and recreated; the state becomes
``reconnecting`` until Pupil Remote answers ``SUB_PORT`` again; then the clock is
re-synchronised with ``t`` at once, the SUB socket is reconnected if Capture came back with a new
backbone port (on the same port ZMQ has already reconnected it, and replacing it would only lose
messages while the new subscription propagates), and the outage length is appended to
``status.gaps``.

Clock epochs: a restarted Capture, or one whose clock another client set with ``T``, may count
from near 0 again. Its timestamps would then all be older than the last delivered one, and the
ordering contract (``base.OrderGuard``) would drop every item until the new clock passed the
old. Instead, every ``t`` reply is compared with the clock offset measured before: when the
Pupil clock went back by more than ``EPOCH_TOLERANCE`` (plus the round trip), a new *epoch*
starts and ``clock offset before − clock offset now`` is added to every later timestamp. The
delivered stream thus stays on the first connection's timeline, in real time: the outage shows
as a gap of its true length (not squeezed to one sample period), so durations that span it
(a closure, a dwell) stay right. Each epoch is logged and listed in ``status.epochs``
(:class:`~gazeintent.adapters.sources.base.ClockEpoch`); ``status.timestamp_shift`` is the offset in
force. A backwards jump seen in the data while connected (another client's ``T``) triggers the
clock check at once instead of at the next heartbeat; a message stamped by the old clock that
arrives after the switch (it is later than the new clock can be) keeps the old offset. Forward
jumps are not re-based (they keep the order; they are logged).

Robustness: a malformed message (wrong number of parts, undecodable msgpack, a payload that is
not a map, missing/ill-typed/non-finite fields, an undecodable image) is dropped with a logged,
rate-limited warning and counted in ``status.dropped[reason]``; out-of-order timestamps
likewise (``out_of_order``). Blink onsets and offsets are paired: an offset without an onset,
or a second onset, is dropped (``unpaired_blink``).
"""

from __future__ import annotations

import logging
import math
import os
import queue
import threading
import time
from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np

from gazeintent._extras import needs, optional

with optional("the Pupil Capture source (--source pupil)") as _deps:
    import msgpack
    import zmq

from gazeintent.adapters.sources.base import (
    ClockEpoch,
    DropCounter,
    EndOfStream,
    GazeSource,
    Item,
    OrderGuard,
    SourceStatus,
    item_kind,
)
from gazeintent.adapters.sources.coords import check_frame_size, norm_to_pixel
from gazeintent.method.types import EyeEvent, EyeEventKind, Frame, GazeSample

__all__ = ["PupilCapture", "PupilRemote", "decode_frame", "parse_gaze", "parse_blink", "EPOCH_TOLERANCE"]

log = logging.getLogger(__name__)

#: A backwards step of the Pupil clock (seconds, beyond the ``t`` round trip) that starts a new
#: clock epoch. Smaller steps are estimate jitter, or too small to matter: items older than the
#: last delivered are dropped as ``out_of_order`` for at most that long.
EPOCH_TOLERANCE = 0.25
#: An item stamped this much later than the current Pupil clock cannot come from it: it is a
#: straggler of the previous epoch and keeps that epoch's offset.
_STRAGGLER_SLACK = 0.1


class MalformedMessage(ValueError):
    """A backbone message that does not follow the protocol; ``reason`` is the drop-counter key."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


def _number(payload: dict[str, Any], key: str) -> float:
    if key not in payload:
        raise MalformedMessage("missing_field", f"no {key!r} in {sorted(payload)[:8]}")
    v = payload[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MalformedMessage("bad_field", f"{key!r} is {type(v).__name__}, not a number")
    v = float(v)
    if not math.isfinite(v):
        raise MalformedMessage("bad_field", f"{key!r} is not finite: {v}")
    return v


def parse_gaze(payload: dict[str, Any], frame_size: tuple[int, int]) -> GazeSample:
    """A gaze datum (``norm_pos``, ``confidence``, ``timestamp``) → :class:`GazeSample` in pixels."""
    if "norm_pos" not in payload:
        raise MalformedMessage("missing_field", "gaze datum without 'norm_pos'")
    pos = payload["norm_pos"]
    if not isinstance(pos, (list, tuple)) or len(pos) != 2 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pos):
        raise MalformedMessage("bad_field", f"'norm_pos' must be two finite numbers, got {pos!r}")
    conf = _number(payload, "confidence")
    ts = _number(payload, "timestamp")
    x, y = norm_to_pixel(float(pos[0]), float(pos[1]), *frame_size)
    return GazeSample(ts, x, y, conf)


def parse_blink(payload: dict[str, Any]) -> EyeEvent:
    """A blink detector message (``type`` onset/offset, ``confidence``, ``timestamp``) → :class:`EyeEvent`."""
    kind = payload.get("type")
    if kind not in ("onset", "offset"):
        raise MalformedMessage("bad_field" if "type" in payload else "missing_field",
                               f"blink 'type' must be 'onset' or 'offset', got {kind!r}")
    return EyeEvent(_number(payload, "timestamp"),
                    EyeEventKind.BLINK_ONSET if kind == "onset" else EyeEventKind.BLINK_OFFSET,
                    _number(payload, "confidence"))


def decode_frame(payload: dict[str, Any], data: bytes) -> Frame:
    """A ``frame.world`` message (payload + image bytes) → :class:`Frame` with a BGR H×W×3 image.

    Formats: ``jpeg`` (cv2.imdecode), ``bgr`` (H·W·3 bytes), ``gray`` (H·W bytes), ``yuv``
    (planar 4:2:2 as Pupil's ``yuv_buffer``, H·W·2 bytes, or I420, H·W·3/2 bytes).
    """
    with needs("decoding Pupil Capture's world frames"):
        import cv2

    w = int(_number(payload, "width"))
    h = int(_number(payload, "height"))
    if w <= 0 or h <= 0:
        raise MalformedMessage("bad_field", f"frame size {w}×{h}")
    index = int(_number(payload, "index"))
    ts = _number(payload, "timestamp")
    fmt = payload.get("format")
    buf = np.frombuffer(data, dtype=np.uint8)
    if fmt == "jpeg":
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        if img is None:
            raise MalformedMessage("bad_image", f"undecodable JPEG ({len(data)} bytes)")
        if img.shape[:2] != (h, w):
            raise MalformedMessage("bad_image", f"JPEG is {img.shape[1]}×{img.shape[0]}, message says {w}×{h}")
    elif fmt == "bgr":
        if buf.size != w * h * 3:
            raise MalformedMessage("bad_image", f"bgr frame has {buf.size} bytes, want {w * h * 3}")
        img = buf.reshape(h, w, 3).copy()
    elif fmt == "gray":
        if buf.size != w * h:
            raise MalformedMessage("bad_image", f"gray frame has {buf.size} bytes, want {w * h}")
        img = cv2.cvtColor(buf.reshape(h, w), cv2.COLOR_GRAY2BGR)
    elif fmt == "yuv":
        if buf.size == w * h * 3 // 2:
            img = cv2.cvtColor(buf.reshape(h * 3 // 2, w), cv2.COLOR_YUV2BGR_I420)
        elif buf.size == w * h * 2:
            y = buf[: w * h].reshape(h, w)
            u = np.repeat(buf[w * h: w * h * 3 // 2].reshape(h, w // 2), 2, axis=1)
            v = np.repeat(buf[w * h * 3 // 2:].reshape(h, w // 2), 2, axis=1)
            img = cv2.cvtColor(np.dstack([y, u, v]), cv2.COLOR_YUV2BGR)
        else:
            raise MalformedMessage("bad_image", f"yuv frame has {buf.size} bytes for {w}×{h}")
    else:
        raise MalformedMessage("bad_field", f"unknown frame format {fmt!r}")
    return Frame(ts, index, img)


def _lower_thread_priority(niceness: int = 10) -> None:
    """Make the calling thread yield the CPU to the gaze path when cores are scarce (Linux: a
    thread is a task with its own nice value; raising it needs no privileges)."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), niceness)
    except (AttributeError, OSError):  # not Linux / not permitted: keep the default priority
        pass


class PupilRemote:
    """A REQ client of Pupil Remote with a receive timeout; recreates its socket after a timeout.

    Not thread-safe: one per thread.
    """

    def __init__(self, ctx: zmq.Context[zmq.Socket[bytes]], host: str, port: int, timeout: float) -> None:
        self.ctx, self.url, self.timeout = ctx, f"tcp://{host}:{port}", timeout
        self.sock: zmq.Socket[bytes] | None = None
        self._open()

    @property
    def open_sock(self) -> zmq.Socket[bytes]:
        """The REQ socket; ``ConnectionError`` once :meth:`close` has closed it."""
        if self.sock is None:
            raise ConnectionError(f"the Pupil Remote client of {self.url} is closed")
        return self.sock

    def _open(self) -> None:
        if self.sock is not None:
            self.sock.close(0)
        self.sock = self.ctx.socket(zmq.REQ)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.RCVTIMEO, int(self.timeout * 1000))
        self.sock.setsockopt(zmq.SNDTIMEO, int(self.timeout * 1000))
        self.sock.connect(self.url)

    def request(self, cmd: str) -> str:
        """Send ``cmd``, return the reply; ``ConnectionError`` if none within the timeout."""
        assert self.sock is not None
        try:
            self.sock.send_string(cmd)
            return self.sock.recv_string()
        except zmq.Again:
            self._open()  # a REQ that missed its reply cannot send again
            raise ConnectionError(
                f"Pupil Remote at {self.url} did not answer {cmd!r} within {self.timeout:g} s "
                "(is Pupil Capture running with the Pupil Remote plugin on that port?)") from None

    def close(self) -> None:
        """Close the socket."""
        if self.sock is not None:
            self.sock.close(0)
            self.sock = None


class PupilCapture(GazeSource):
    """Live gaze, world frames and blinks from Pupil Capture (or the stand-in).

    Parameters
    ----------
    host, port:
        Pupil Remote address (default ``127.0.0.1:50020``).
    topics:
        Backbone topic prefixes to subscribe to.
    frame_size:
        World image (width, height) for norm→pixel conversion. ``None``: taken from the latest
        ``frame.world`` message (gaze before the first frame is dropped, ``no_frame_size``).
    connect_timeout:
        Seconds to wait for Pupil Remote's first answer; otherwise ``ConnectionError``.
    sync_time:
        If given, ``T <sync_time>`` sets Capture's clock during the handshake.
    heartbeat_interval, heartbeat_timeout:
        Liveness check period and how long an unanswered ``t`` may take before reconnecting.
    threaded:
        ``False`` (default): the sockets are serviced inside :meth:`read` — one thread hand-off
        less per sample, the lowest latency (see docs/benchmarks.md); call ``read`` (or iterate)
        from one thread only, and keep calling it (heartbeats happen there). ``True``: a
        background receiver thread services them; ``read`` may then be called from any thread
        and liveness is tracked even while nobody reads.
    frame_backlog:
        World frames (still JPEG) that may wait for the decoder; beyond that the oldest waiting
        one is dropped and counted as ``frame_skipped``. 4 (133 ms at 30 fps) rides out a
        decoder stalled for a moment; a longer backlog would only make every later frame late.
        As many decoded frames at most wait to be read (memory stays bounded when the consumer
        stalls: the decoder then waits, and the JPEG backlog drops).
    decoder_niceness:
        Nice value added to the decoder thread (Linux). 0 (default): the decoder competes on
        equal terms — at +10, as before, other processes' work on a loaded 2-core machine
        starved it and most 1600×1200 frames were dropped (docs/benchmarks.md, "Live loop on
        the real Neon clip"); the gaze path does not need it lower, a thread woken for one
        sample preempts the decoder anyway.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 50020,
        topics: tuple[str, ...] = ("gaze.", "frame.world", "blinks"),
        frame_size: tuple[int, int] | None = None,
        connect_timeout: float = 2.0,
        sync_time: float | None = None,
        heartbeat_interval: float = 0.5,
        heartbeat_timeout: float = 1.0,
        queue_size: int = 2048,
        threaded: bool = False,
        frame_backlog: int = 4,
        decoder_niceness: int = 0,
    ) -> None:
        _deps.check()
        if not topics:
            raise ValueError("topics must name at least one backbone topic")
        if frame_backlog < 1:
            raise ValueError(f"frame_backlog must be ≥ 1, got {frame_backlog!r}")
        if frame_size is None and not any("frame.world".startswith(t) or t.startswith("frame") for t in topics):
            raise ValueError("without 'frame.world' in topics, frame_size=(width, height) is needed "
                             "to convert normalised gaze to pixels")
        self.host, self.port, self.topics = host, port, tuple(topics)
        self._fixed_size = check_frame_size(frame_size) if frame_size is not None else None
        self._frame_size = self._fixed_size
        self.heartbeat_interval, self.heartbeat_timeout = heartbeat_interval, heartbeat_timeout
        self._ctx: zmq.Context[zmq.Socket[bytes]] = zmq.Context.instance()
        self._drops = DropCounter(log)
        self._guard = OrderGuard("drop")
        self._guard_lock = threading.Lock()
        self._queue: queue.Queue[Item] = queue.Queue(maxsize=queue_size)
        self._received = {"frame": 0, "gaze": 0, "eye": 0, "other": 0}
        self._closed = False
        self._blink_open = False
        self._gaps: list[float] = []
        self._gap_start: float | None = None
        self._reconnects = 0
        self._state = "connecting"
        self._syncing = False  # reconnecting: SUB_PORT answered, waiting for the 't' re-sync
        self._new_sub_port = 0
        self._shift = 0.0  # added to Pupil timestamps (current clock epoch)
        self._prev_shift: float | None = None  # the previous epoch's, for its stragglers
        self._epochs: list[ClockEpoch] = []

        # Handshake, in the caller's thread so a wrong port fails right here.
        remote = PupilRemote(self._ctx, host, port, connect_timeout)
        try:
            self.sub_port = self._port_reply(remote.request("SUB_PORT"), "SUB_PORT")
            self.version = remote.request("v")
            if sync_time is not None:
                reply = remote.request(f"T {float(sync_time)!r}")
                if reply != "Timesync successful.":
                    raise ConnectionError(f"Pupil Remote refused time sync: {reply!r}")
            self.clock_offset = self._sync_clock(remote)
        except BaseException:
            remote.close()
            raise
        remote.open_sock.setsockopt(zmq.RCVTIMEO, -1)  # the receiver polls instead
        self._remote = remote
        self._sub = self._open_sub()
        self._state = "connected"
        self._frames_waiting: deque[tuple[dict[str, Any], bytes, float]] = deque()
        self._frame_backlog = int(frame_backlog)
        self._frames_out = threading.Semaphore(self._frame_backlog)  # decoded frames not yet read
        self._decoder_niceness = int(decoder_niceness)
        self._frame_cv = threading.Condition()
        # The decoder wakes a receiver blocked in zmq poll through this inproc pair.
        self._wake_url = f"inproc://gazeintent-pupil-frames-{id(self)}"
        self._wake_rx = self._ctx.socket(zmq.PAIR)
        self._wake_rx.setsockopt(zmq.LINGER, 0)
        self._wake_rx.bind(self._wake_url)
        self._poller = zmq.Poller()
        for sock in (self._sub, self._remote.sock, self._wake_rx):
            self._poller.register(sock, zmq.POLLIN)
        self._last_heard = time.monotonic()
        self._pending: tuple[str, float] | None = None  # (command, sent at)
        self._next_beat = time.monotonic() + self.heartbeat_interval
        self._threaded = threaded
        self._sockets_closed = False
        self._decoder = threading.Thread(target=self._decode_loop, name="pupil-frame-decoder", daemon=True)
        self._decoder.start()
        self._receiver: threading.Thread | None = None
        if threaded:
            self._receiver = threading.Thread(target=self._receive_loop, name="pupil-receiver", daemon=True)
            self._receiver.start()

    # -- handshake helpers ------------------------------------------------------------
    def _port_reply(self, reply: str, what: str) -> int:
        try:
            port = int(reply)
        except ValueError:
            raise ConnectionError(f"Pupil Remote answered {what!r} with {reply!r}, not a port number") from None
        if not 0 < port < 65536:
            raise ConnectionError(f"Pupil Remote answered {what!r} with an invalid port {port}")
        return port

    def _sync_clock(self, remote: PupilRemote) -> float:
        """Pupil time − local monotonic time, from one ``t`` round trip (mid-point estimate)."""
        t0 = time.monotonic()
        reply = remote.request("t")
        t1 = time.monotonic()
        try:
            return float(reply) - (t0 + t1) / 2.0
        except ValueError:
            raise ConnectionError(f"Pupil Remote answered 't' with {reply!r}, not a time") from None

    def _open_sub(self) -> zmq.Socket[bytes]:
        sub = self._ctx.socket(zmq.SUB)
        sub.setsockopt(zmq.LINGER, 0)
        sub.setsockopt(zmq.RCVHWM, 10000)
        sub.connect(f"tcp://{self.host}:{self.sub_port}")
        for t in self.topics:
            sub.setsockopt(zmq.SUBSCRIBE, t.encode())
        return sub

    def pupil_time(self) -> float:
        """Current Pupil time on the timeline of the delivered timestamps (the tracker's clock
        plus ``status.timestamp_shift``), estimated from the local clock and the last ``t``."""
        return time.monotonic() + self.clock_offset + self._shift

    def _shift_for(self, tracker_ts: Any) -> float:
        """The offset to add to an item stamped ``tracker_ts`` by the tracker (see module doc)."""
        if (self._prev_shift is not None and isinstance(tracker_ts, (int, float))
                and tracker_ts > time.monotonic() + self.clock_offset + _STRAGGLER_SLACK):
            return self._prev_shift
        return self._shift

    def _check_clock(self, tracker_now: float, offset: float, rtt: float) -> None:
        """Compare a fresh clock offset with the previous one; start an epoch if the clock went back."""
        jump = offset - self.clock_offset
        self.clock_offset = offset
        if jump < -(EPOCH_TOLERANCE + rtt):
            self._prev_shift = self._shift
            self._shift -= jump
            gap = 0.0 if self._gap_start is None else time.monotonic() - self._gap_start
            epoch = ClockEpoch(index=len(self._epochs) + 1, tracker_time=tracker_now, time=tracker_now + self._shift,
                               jump=-jump, shift=self._shift, gap=gap, wall_time=time.time())
            self._epochs.append(epoch)
            log.warning("Pupil clock went back %.3f s%s: clock epoch %d, timestamps re-based by %+.3f s "
                        "so that they keep increasing", -jump, " across the reconnect" if gap else "",
                        epoch.index, self._shift)
        elif jump > EPOCH_TOLERANCE + rtt:
            log.info("Pupil clock jumped forward %.3f s (timestamps follow it)", jump)

    # -- receiving --------------------------------------------------------------------
    def _emit(self, item: Item, shift: float = 0.0) -> bool:
        """Deliver ``item`` (True) or count why not (False)."""
        if shift:
            item = replace(item, timestamp=item.timestamp + shift)
        kind = item_kind(item)
        with self._guard_lock:
            ok = self._guard.admit(item)
            last = self._guard.last(kind)
        if not ok:
            self._drops.drop("out_of_order", f"{kind} timestamp {item.timestamp!r} went backwards")
            if last is not None and last - item.timestamp > EPOCH_TOLERANCE and self._state == "connected":
                self._next_beat = 0.0  # maybe the clock was set back: check it now, not at the next beat
            return False
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._drops.drop("queue_full", "consumer is not reading fast enough")
            return False
        self._received[item_kind(item)] += 1
        return True

    def _delivered(self, item: Item | None) -> Item | None:
        if type(item) is Frame:
            self._frames_out.release()  # a decoded frame left the queue: the decoder may add one
        return item

    def handle_message(self, parts: list[bytes]) -> None:
        """Parse one multipart backbone message and deliver its item (or count the drop)."""
        try:
            self._handle(parts)
        except MalformedMessage as e:
            self._drops.drop(e.reason, str(e))
        except Exception as e:  # never let one message kill the receiver
            self._drops.drop("error", repr(e))

    def _handle(self, parts: list[bytes]) -> None:
        if len(parts) < 2:
            raise MalformedMessage("part_count", f"{len(parts)} part(s); want [topic, payload, *frames]")
        try:
            topic = bytes(parts[0]).decode("utf-8")
        except UnicodeDecodeError:
            raise MalformedMessage("bad_topic", "topic is not UTF-8") from None
        try:
            payload = msgpack.unpackb(parts[1], raw=False)
        except Exception as e:
            raise MalformedMessage("bad_msgpack", f"{topic}: payload is not msgpack ({e})") from None
        if not isinstance(payload, dict):
            raise MalformedMessage("bad_payload", f"{topic}: payload is {type(payload).__name__}, not a map")
        if topic.startswith("gaze."):
            if len(parts) != 2:
                raise MalformedMessage("part_count", f"{topic}: {len(parts)} parts, gaze has 2")
            if self._frame_size is None:
                raise MalformedMessage("no_frame_size", "gaze before the first world frame: give the frame size "
                                       "(gazeintent run --frame-size W H, PupilCapture(frame_size=...))")
            gaze = parse_gaze(payload, self._frame_size)
            self._emit(gaze, self._shift_for(gaze.timestamp))
        elif topic.startswith("frame.world"):
            if len(parts) != 3:
                raise MalformedMessage("part_count", f"{topic}: {len(parts)} parts, want 3 (image as the third)")
            w, h = int(_number(payload, "width")), int(_number(payload, "height"))
            if self._fixed_size is None and w > 0 and h > 0:
                self._frame_size = (w, h)
            with self._frame_cv:
                if len(self._frames_waiting) >= self._frame_backlog:
                    self._frames_waiting.popleft()
                    self._drops.drop("frame_skipped", f"decoder {self._frame_backlog} frames behind; "
                                     "the oldest waiting frame is dropped")
                # the epoch is decided now, on arrival: the decoder may run after a clock switch
                self._frames_waiting.append((payload, bytes(parts[2]), self._shift_for(payload.get("timestamp"))))
                self._frame_cv.notify()
        elif topic.startswith("blinks"):
            ev = parse_blink(payload)
            if ev.kind is EyeEventKind.BLINK_ONSET:
                if self._blink_open:
                    raise MalformedMessage("unpaired_blink", "second onset without an offset")
                self._blink_open = True
            else:
                if not self._blink_open:
                    raise MalformedMessage("unpaired_blink", "offset without an onset")
                self._blink_open = False
            self._emit(ev, self._shift_for(ev.timestamp))
        else:
            self._received["other"] += 1

    def _decode_loop(self) -> None:
        if self._decoder_niceness:
            _lower_thread_priority(self._decoder_niceness)
        wake = self._ctx.socket(zmq.PAIR)
        wake.setsockopt(zmq.LINGER, 0)
        wake.connect(self._wake_url)
        try:
            while not self._closed:
                with self._frame_cv:
                    while not self._frames_waiting and not self._closed:
                        self._frame_cv.wait(0.1)
                    slot = self._frames_waiting.popleft() if self._frames_waiting else None
                if slot is None:
                    continue  # closed while waiting
                payload, data, shift = slot
                # At most frame_backlog decoded frames (5.8 MB each at 1600×1200) wait to be read:
                # a consumer that stalls makes frames wait as JPEGs (and then drop), not as images.
                while not self._frames_out.acquire(timeout=0.1):
                    if self._is_closed():  # set by close() in another thread
                        return
                try:
                    delivered = self._emit(decode_frame(payload, data), shift)
                except MalformedMessage as e:
                    delivered = False
                    self._drops.drop(e.reason, str(e))
                except Exception as e:
                    delivered = False
                    self._drops.drop("bad_image", repr(e))
                if not delivered:
                    self._frames_out.release()
                else:
                    try:
                        wake.send(b"", zmq.NOBLOCK)
                    except zmq.Again:  # the receiver has wake-ups queued already
                        pass
        finally:
            wake.close(0)

    def _receive_loop(self) -> None:
        while not self._closed:
            self._service(0.02)
        self._close_sockets()

    def _service(self, timeout: float) -> None:
        """One round of socket work: wait up to ``timeout`` s for messages, parse them, run the
        heartbeat / reconnection state machine. Runs in the thread that owns the sockets."""
        now = time.monotonic()
        wait = max(0.0, min(timeout, self._next_beat - now))
        events = dict(self._poller.poll(int(wait * 1000) if wait > 0 else 0))
        now = time.monotonic()
        if self._wake_rx in events:
            while True:
                try:
                    self._wake_rx.recv(zmq.NOBLOCK)
                except zmq.Again:
                    break
        if self._sub in events:
            for _ in range(1000):  # drain, but bounded
                try:
                    parts = self._sub.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                self.handle_message(parts)
        if self._remote.sock in events and self._pending is not None:
            reply = self._remote.open_sock.recv_string()
            cmd, sent = self._pending
            self._pending = None
            self._last_heard = now
            if cmd == "t":
                try:
                    tracker_now = float(reply)
                except ValueError:
                    self._drops.drop("bad_reply", f"'t' answered {reply!r}")
                else:
                    if math.isfinite(tracker_now):
                        self._check_clock(tracker_now, tracker_now - (sent + now) / 2.0, now - sent)
                    else:
                        self._drops.drop("bad_reply", f"'t' answered {reply!r}")
                if self._syncing:
                    self._syncing = False
                    self._reconnected()
            elif cmd == "SUB_PORT":
                try:
                    self._new_sub_port = self._port_reply(reply, "SUB_PORT")
                except ConnectionError as e:
                    self._drops.drop("bad_reply", str(e))
                else:
                    # Re-sync the clock before any new data is judged: send 't' right away.
                    self._syncing = True
                    self._next_beat = now
        if self._pending is not None and now - self._pending[1] > self.heartbeat_timeout:
            # Capture is gone (or the reply was lost): a REQ without its reply is stuck.
            self._poller.unregister(self._remote.sock)
            self._remote._open()
            self._remote.open_sock.setsockopt(zmq.RCVTIMEO, -1)
            self._poller.register(self._remote.sock, zmq.POLLIN)
            self._pending = None
            self._syncing = False
            if self._state == "connected":
                self._state = "reconnecting"
                self._gap_start = self._last_heard
                log.warning("Pupil Capture at %s:%d stopped answering; reconnecting", self.host, self.port)
        if self._pending is None and now >= self._next_beat:
            cmd = "t" if self._state == "connected" or self._syncing else "SUB_PORT"
            try:
                self._remote.open_sock.send_string(cmd, zmq.NOBLOCK)
                self._pending = (cmd, now)
            except zmq.Again:
                pass
            self._next_beat = now + self.heartbeat_interval

    def _reconnected(self) -> None:
        """Pupil Remote answered SUB_PORT and ``t`` again: back to ``connected``."""
        port = self._new_sub_port
        if port != self.sub_port:
            self._poller.unregister(self._sub)
            self._sub.close(0)
            self.sub_port = port
            self._sub = self._open_sub()
            self._poller.register(self._sub, zmq.POLLIN)
        gap = time.monotonic() - (self._gap_start if self._gap_start is not None else time.monotonic())
        self._gaps.append(gap)
        self._gap_start = None
        self._reconnects += 1
        self._state = "connected"
        self._blink_open = False  # a blink cannot span a restart we did not see
        log.warning("reconnected to Pupil Capture after %.2f s (SUB_PORT %d)", gap, port)

    def _close_sockets(self) -> None:
        if self._sockets_closed:
            return
        self._sockets_closed = True
        self._sub.close(0)
        self._remote.close()
        self._wake_rx.close(0)

    # -- GazeSource -------------------------------------------------------------------
    def read(self, timeout: float | None = None) -> Item | None:
        """Next item, or ``None`` after ``timeout`` seconds without one (``None``: wait)."""
        if self._closed:
            raise EndOfStream("source closed")
        if self._threaded:
            try:
                return self._delivered(self._queue.get(timeout=timeout))
            except queue.Empty:
                return None
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                return self._delivered(self._queue.get_nowait())
            except queue.Empty:
                pass
            left = 0.05 if end is None else end - time.monotonic()
            if left <= 0 or self._closed:
                return None
            self._service(min(left, 0.05))

    def _is_closed(self) -> bool:
        # A method, so that a type checker does not narrow the flag another thread sets.
        return self._closed

    def close(self) -> None:
        """Stop the threads and close the sockets (idempotent). Without ``threaded``, call it
        from the thread that reads (ZMQ sockets are not thread-safe)."""
        if self._closed:
            return
        self._closed = True
        with self._frame_cv:
            self._frame_cv.notify_all()
        self._decoder.join(timeout=2.0)
        if self._receiver is not None:
            self._receiver.join(timeout=2.0)  # the receiver closes its sockets
        self._close_sockets()

    @property
    def frame_size(self) -> tuple[int, int] | None:
        """World frame size used for gaze conversion (fixed or from the latest frame)."""
        return self._frame_size

    @property
    def status(self) -> SourceStatus:
        """connected / reconnecting (with the running gap) / closed, counts, drops, past gaps."""
        gap = 0.0 if self._gap_start is None else time.monotonic() - self._gap_start
        state = "closed" if self._closed else self._state
        return SourceStatus(state=state, connected=state == "connected", received=dict(self._received),
                            dropped=self._drops.snapshot(), gaps=list(self._gaps), current_gap=gap,
                            reconnects=self._reconnects, epochs=list(self._epochs), timestamp_shift=self._shift,
                            detail=f"Pupil Capture {self.version} at {self.host}:{self.port}, SUB_PORT {self.sub_port}")
