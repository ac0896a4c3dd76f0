"""The live loop (``gazeintent run``): source → detector → tracker → classifier → gesture → robot.

The per-sample step itself is :class:`gazeintent.method.pipeline.Pipeline` — the same one that
``replay --rerun``, ``demo`` and ``eval`` run; this module adds the threads, the I/O and the robot.

Threads and why:

* the **main loop** reads the source and feeds every gaze sample and eye event to the pipeline at
  once: Decision → gesture state machine → (confirmed) Selection → robot. Nothing slow runs here,
  so a 200 Hz gaze stream is never held back by images.
* a **detection worker** runs :meth:`Pipeline.track <gazeintent.method.pipeline.Pipeline.track>` (detector,
  duplicate merge, tracker and the classifier's per-frame work: the saliency of new or moved
  boxes) on *every* world frame, in order, the tracker carrying the boxes to each frame at once;
  beside it a detector thread runs the network on the frames it has time for (at most
  ``detect_hz``, 15 Hz by default) and its boxes join the tracker when it is done. The newest
  result — a frame and its tracked objects — is fed to the pipeline at the next gaze sample.
* an **asynchronous recorder** (``--record BAG``) takes items from a queue and writes them to the
  rosbag2 bag (JPEG encoding of frames happens there, not in the loop).
* the robot's :class:`~gazeintent.adapters.robot.PickExecutor` runs picks on its own thread; ``submit``
  never blocks. A robot command is only ever issued for a Selection the gesture confirmed.

Errors inside a stage (a detector exception, a malformed frame) are logged (rate-limited) and
counted in the status by name, never fatal; configuration errors (missing model, missing kernels)
fail before the loop starts, with the fix in the message. Ctrl-C stops the loop cleanly: the
source, worker, recorder (flushed) and robot link are closed in that order.
"""

from __future__ import annotations

import argparse
import functools
import logging
import math
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gazeintent.adapters.sources.base import DropCounter, EndOfStream, GazeSource, SourceStatus
from gazeintent.apps.cli_args import (
    frame_dim,
    int_range,
    keyword_or_existing_file,
    new_output_dir,
    output_file,
    pick_config_file,
    port,
    positive_float,
)
from gazeintent.method.pipeline import DetectFn, Pipeline, TrackedFrame
from gazeintent.method.types import Decision, Detection, EyeEvent, Frame, GazeSample, Selection

__all__ = ["LiveLoop", "make_pipeline", "tune_for_latency", "LiveStatus", "DetectionWorker", "AsyncRecorder", "RateMeter",
           "sim_source", "add_arguments", "main"]

log = logging.getLogger(__name__)



def tune_for_latency(switch_interval: float = 0.001) -> None:
    """Process settings for a loop whose gaze path must never wait (``LiveLoop.run`` applies them;
    ``benches/bench_latency.py`` too, as ``run`` does):

    * ``gc.collect()`` then ``gc.freeze()``: what is alive after start-up (the detector, the
      classifier's tables, every imported module) moves to the permanent generation, so a full
      collection — which stops every thread — no longer walks it;
    * ``sys.setswitchinterval(switch_interval)``: when the loop thread, woken by a gaze sample,
      wants the GIL while another thread runs Python code (the worker's tracker and box
      decoding, the recorder), it gets it after at most this long instead of CPython's 5 ms.
      Never raised above the current interval.
    """
    import gc

    gc.collect()
    gc.freeze()
    if switch_interval < sys.getswitchinterval():
        sys.setswitchinterval(switch_interval)


class RateMeter:
    """Events per second over the last ``window`` seconds."""

    def __init__(self, window: float = 2.0) -> None:
        self.window = window
        self._t: deque[float] = deque()

    def tick(self, now: float | None = None) -> None:
        """Count one event."""
        now = time.monotonic() if now is None else now
        self._t.append(now)
        while self._t and now - self._t[0] > self.window:
            self._t.popleft()

    def rate(self, now: float | None = None) -> float:
        """Current rate in Hz."""
        now = time.monotonic() if now is None else now
        while self._t and now - self._t[0] > self.window:
            self._t.popleft()
        return len(self._t) / self.window


@dataclass
class LiveStatus:
    """One snapshot for the status line."""

    source: SourceStatus
    gaze_hz: float
    frame_hz: float
    detect_hz: float
    latency_p50_ms: float
    latency_p99_ms: float
    target: str
    objects: int
    selections: int
    picks: int
    errors: dict[str, int] = field(default_factory=dict)
    tracked_hz: float = math.nan  # frames the worker tracked (detected or carried) per second

    def line(self) -> str:
        """The one-line rendering."""
        src = self.source.state
        if self.source.state == "reconnecting":
            src += f" {self.source.current_gap:.1f}s"
        if self.source.gaps:
            src += f" (outages {len(self.source.gaps)}, last {self.source.gaps[-1]:.1f}s)"
        if self.source.epochs:  # the tracker's clock restarted: timestamps are re-based from then on
            ep = self.source.epochs[-1]
            src += f" (clock epoch {ep.index}: re-based by {ep.shift:+.3f}s)"
        line = (f"{src} | gaze {self.gaze_hz:5.1f} Hz | frames {self.frame_hz:4.1f} (tracked {self.tracked_hz:4.1f}) | "
                f"det {self.detect_hz:4.1f} Hz | "
                f"latency p50 {self.latency_p50_ms:.2f} p99 {self.latency_p99_ms:.2f} ms | "
                f"objects {self.objects} | target {self.target} | selections {self.selections} | "
                f"picks {self.picks}")
        problems = self.problems()
        if problems:
            line += " | " + ", ".join(f"{k} {v}" for k, v in problems.items())
        return line

    def problems(self) -> dict[str, int]:
        """What went wrong so far, by name: messages the source dropped (``dropped <reason>``) and
        errors of a stage (``<stage> errors``). Frames the detector skipped while busy are not a
        problem (the detector runs at its own rate) and are not counted here."""
        out = {f"dropped {k}": v for k, v in self.source.dropped.items() if v}
        out.update({f"{k} errors" if not k.startswith("recorder") else k: v for k, v in self.errors.items() if v})
        return out


class DetectionWorker:
    """Tracks every frame as it comes, and runs the detector beside it on the frames it has time
    for; the loop never waits for either.

    Two threads over one :class:`~gazeintent.method.pipeline.Pipeline`:

    * the **tracking thread** takes every submitted frame in order and tracks it at once — the
      tracker carries the boxes to the frame's time and the classifier's per-frame work
      (``prepare``) runs: ~1 ms, so each frame's boxes are ready a moment after it is decoded;
    * the **detector thread** runs the network on a frame the tracking thread hands it: at most
      ``detect_hz`` times per second of frame time, only when it is idle and no newer frame is
      waiting, so a slow detector (a busy machine) lowers its own rate and never delays a frame.
      Its boxes are applied to the tracker as it was at that frame and carried to the newest
      frame (:meth:`Pipeline.finish_detection`): the tracker ends as if the detector had run in
      line.

    A frame waiting behind ``max_pending`` newer ones is dropped (``dropped``; normal operation
    drops none). Without a tracker (boxes that carry their own ids, e.g. a simulator's) nothing
    can be carried: the newest frame is detected and older waiting ones are skipped
    (``skipped``), as before.
    """

    def __init__(self, pipeline: Pipeline, errors: DropCounter, detect_hz: float = 15.0,
                 max_pending: int = 8) -> None:
        if not detect_hz > 0:
            raise ValueError(f"detect_hz must be > 0, got {detect_hz!r}")
        self.pipeline = pipeline
        self.errors = errors
        self.detect_hz = float(detect_hz)
        self.max_pending = max(1, int(max_pending))
        self.can_carry = pipeline.tracker is not None
        self.skipped = 0  # frames replaced before they were tracked (no tracker only)
        self.dropped = 0  # frames dropped behind max_pending newer ones
        self.tracked = 0
        self.rate = RateMeter()  # detector results
        self.track_rate = RateMeter()  # frames tracked
        self._pending: deque[Frame] = deque()
        self._result: TrackedFrame | None = None
        self._next_due: float | None = None  # frame time from which the detector may run again
        self._cv = threading.Condition()
        self._publish_lock = threading.Lock()  # a pipeline step and its publication, as one
        self._ticket: Any = None  # the detector's next job (a DetectionTicket)
        self._detecting = False
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="detection-worker", daemon=True)
        self._detector = threading.Thread(target=self._detect_loop, name="detector", daemon=True)
        self._thread.start()
        if self.can_carry:
            self._detector.start()

    def submit(self, frame: Frame) -> None:
        """Offer a frame (never blocks)."""
        with self._cv:
            if not self.can_carry and self._pending:
                self._pending.clear()
                self.skipped += 1
            elif len(self._pending) >= self.max_pending:
                self._pending.popleft()
                self.dropped += 1
            self._pending.append(frame)
            self._cv.notify_all()

    def take(self) -> TrackedFrame | None:
        """The newest finished frame with its tracked objects, once; None if nothing new."""
        with self._cv:
            r, self._result = self._result, None
            return r

    def _due(self, frame: Frame) -> bool:
        # 10 ms of slack: frame clocks jitter, and "every other frame at 30 fps" must count as 15 Hz
        return (not self._detecting and not self._pending
                and (self._next_due is None or frame.timestamp >= self._next_due - 0.010))

    def _schedule(self, frame: Frame) -> None:
        """The detector runs on ``frame``: when the next run is due. The schedule advances by one
        period per run, so runs that slipped (the detector was still busy when a frame was due)
        are made up at the next frames and the rate holds at ``detect_hz`` while the CPU allows
        it; it never falls more than one period behind, so a detector that is slow for a while
        does not run flat out afterwards. Runs never overlap (one detector thread)."""
        period = 1.0 / self.detect_hz
        nxt = frame.timestamp + period if self._next_due is None else self._next_due + period
        self._next_due = max(nxt, frame.timestamp)

    def _step(self, fn: Callable[[], TrackedFrame], what: str) -> TrackedFrame | None:
        with self._publish_lock:
            try:
                tracked = fn()
            except Exception as e:  # a detector or tracker failure must not stop the loop
                self.errors.drop(what, repr(e))
                return None
            with self._cv:
                self._result = tracked
            return tracked

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._pending and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                frame = self._pending.popleft()
            if not self.can_carry:
                if self._step(functools.partial(self.pipeline.track, frame, detect=True), "detector") is not None:
                    self.rate.tick()
                    self.tracked += 1
                    self.track_rate.tick()
                continue
            if self._step(functools.partial(self.pipeline.track, frame, detect=False), "tracker") is None:
                continue
            self.tracked += 1
            self.track_rate.tick()
            with self._cv:
                due = self._due(frame)
                if due:
                    self._detecting = True
                    self._schedule(frame)
            if due:  # only this thread tracks, so the tracker is still at this frame here
                ticket = self.pipeline.start_detection(frame)
                with self._cv:
                    self._ticket = ticket
                    self._cv.notify_all()

    def _detect_loop(self) -> None:
        while True:
            with self._cv:
                while self._ticket is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                ticket, self._ticket = self._ticket, None
            try:
                try:
                    dets = self.pipeline.detect(ticket.frame)  # the network: no lock held
                except Exception as e:  # a detector failure must not stop the loop
                    self.errors.drop("detector", repr(e))
                    continue
                if self._step(functools.partial(self.pipeline.finish_detection, ticket, dets), "detector") is not None:
                    self.rate.tick()
            finally:
                with self._cv:
                    self._detecting = False

    def close(self) -> None:
        """Stop the threads (after the current frame and detector run)."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._thread.join(timeout=10.0)
        if self._detector.is_alive():
            self._detector.join(timeout=10.0)


class AsyncRecorder:
    """Writes items to a :class:`~gazeintent.adapters.recording.BagWriter` from its own thread.

    At most ``max_frames`` world images wait in memory (a 1280×720 frame is 2.7 MB); beyond
    that, and beyond ``maxsize`` items in all, new items are dropped and counted.
    """

    def __init__(self, writer: Any, maxsize: int = 4096, max_frames: int = 60) -> None:
        self.writer = writer
        self.dropped = 0
        self.max_frames = max_frames
        self._frames_waiting = 0
        self._lock = threading.Lock()
        self._q: queue.Queue[Any] = queue.Queue(maxsize=maxsize)
        self._thread = threading.Thread(target=self._run, name="bag-recorder", daemon=True)
        self._thread.start()

    def write(self, item: Any) -> None:
        """Queue an item; if the disk cannot keep up it is dropped and counted."""
        is_frame = isinstance(item, Frame)
        with self._lock:
            if is_frame and self._frames_waiting >= self.max_frames:
                self.dropped += 1
                return
            try:
                self._q.put_nowait(item)
            except queue.Full:
                self.dropped += 1
                return
            if is_frame:
                self._frames_waiting += 1

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            try:
                self.writer.write(item)
            except Exception as e:
                log.warning("recording: cannot write %s: %r", type(item).__name__, e)
            if isinstance(item, Frame):
                with self._lock:
                    self._frames_waiting -= 1

    def close(self) -> None:
        """Write what is queued, then close (flush) the bag."""
        self._q.put(None)
        self._thread.join(timeout=30.0)
        self.writer.close()


class LiveLoop:
    """The live pipeline over one :class:`~gazeintent.adapters.sources.GazeSource`.

    ``pipeline`` is the per-sample step (:class:`gazeintent.method.pipeline.Pipeline`: detector,
    tracker, classifier, gesture); with a detector in it, frames go to a detection worker thread.
    Without a pipeline the loop only records. ``executor`` is a
    :class:`gazeintent.adapters.robot.PickExecutor`; ``link`` a robot link used to publish selections
    when there is no executor; ``recorder`` a :class:`gazeintent.adapters.recording.BagWriter`.
    ``on_selection`` / ``on_pick`` are called (from the loop's and the executor's thread) the
    moment a selection is confirmed / a pick has ended, so a caller can show them at once.
    ``video`` (a :class:`gazeintent.adapters.annotate.VideoSink`) gets every frame as it was processed,
    with its objects, the decision, the gaze trail, the gesture state and recent selections.
    ``detect_hz`` is the detector's highest rate (per second of frame time); the tracker
    carries the boxes to the frames in between (see :class:`DetectionWorker`).
    """

    def __init__(
        self,
        source: GazeSource,
        pipeline: Pipeline | None = None,
        executor: Any | None = None,
        link: Any | None = None,
        recorder: Any | None = None,
        on_selection: Callable[[Selection], None] | None = None,
        on_pick: Callable[[Any], None] | None = None,
        video: Any | None = None,
        detect_hz: float = 15.0,
    ) -> None:
        self.source = source
        self.pipeline = pipeline
        self.executor = executor
        self.link = link
        self.on_selection = on_selection
        self.on_pick = on_pick
        self.video = video  # gazeintent.adapters.annotate.VideoSink: every processed frame, annotated
        self._recent_gaze: deque[GazeSample] = deque()
        self._events_seen = (0, 0)  # (outages, clock epochs) of the source already recorded
        self.errors = DropCounter(log)
        self.worker = (DetectionWorker(pipeline, self.errors, detect_hz=detect_hz)
                       if pipeline is not None and pipeline.detector is not None else None)
        self.recorder = AsyncRecorder(recorder) if recorder is not None else None
        self.selections: list[Selection] = []
        self.picks: list[Any] = []
        self._gaze_rate = RateMeter()
        self._frame_rate = RateMeter()
        self._latency: deque[float] = deque(maxlen=2000)
        self._closed = False

    @property
    def detections(self) -> list[Detection]:
        """The objects in force."""
        return list(self.pipeline.objects) if self.pipeline is not None else []

    @property
    def decision(self) -> Decision | None:
        """The latest decision."""
        return self.pipeline.decision if self.pipeline is not None else None

    # -- one item ---------------------------------------------------------------------
    def step(self, item: GazeSample | Frame | EyeEvent, received: float | None = None) -> list[Selection]:
        """Process one source item; returns the selections it confirmed."""
        received = time.perf_counter() if received is None else received
        if isinstance(item, GazeSample):
            # boxes finished since the last sample apply from this one on; recorded first, so a
            # re-run from the bag applies them at the same sample (gazeintent.adapters.recording.rerun)
            self._take_detections()
        if self.recorder is not None:
            self.recorder.write(item)
        if isinstance(item, Frame):
            self._frame_rate.tick()
            if self.worker is not None:
                self.worker.submit(item)
            return []
        if isinstance(item, GazeSample):
            self._gaze_rate.tick()
            if self.video is not None:
                self._recent_gaze.append(item)
                while self._recent_gaze and self._recent_gaze[0].timestamp < item.timestamp - 1.0:
                    self._recent_gaze.popleft()
        if self.pipeline is None:
            return []
        step = self.pipeline.feed(item)
        if step.error is not None:
            self.errors.drop(step.error.split(":", 1)[0], step.error)
        if step.decision is not None:
            self._latency.append(time.perf_counter() - received)
            if self.recorder is not None:
                self.recorder.write(step.decision)
        for sel in step.selections:
            self._selected(sel)
        return list(step.selections)

    def _take_detections(self) -> None:
        if self.worker is None or self.pipeline is None:
            return
        tracked = self.worker.take()
        if tracked is None:
            return
        self.pipeline.feed(tracked)
        if self.recorder is not None:
            from gazeintent.adapters.recording import Detections

            self.recorder.write(Detections(tracked.frame.timestamp, tracked.frame.index, tracked.objects))
        if self.video is not None:
            try:
                self.video.on_frame(tracked.frame, tracked.objects, self.pipeline.decision, list(self._recent_gaze),
                                    self.pipeline.gesture_state, self.selections[-3:])
            except Exception as e:  # a full disk must not stop the loop
                self.errors.drop("video", repr(e))

    def _record_source_events(self, status: SourceStatus) -> None:
        """Write outages and clock epochs the source reported since the last call to the bag."""
        if self.recorder is None:
            return
        from gazeintent.adapters.recording import SourceEvent

        epochs = status.epochs
        n_gaps, n_epochs = self._events_seen
        for gap in status.gaps[n_gaps:]:
            self.recorder.write(SourceEvent(self.pipeline.decision.timestamp if self.pipeline is not None
                                            and self.pipeline.decision is not None else 0.0,
                                            "outage", f"the connection came back after {gap:.2f} s"))
        for ep in epochs[n_epochs:]:
            self.recorder.write(SourceEvent(ep.time, "clock_epoch",
                                            f"epoch {ep.index}: the tracker clock went back {ep.jump:.3f} s after an "
                                            f"outage of {ep.gap:.2f} s; timestamps re-based by {ep.shift:+.3f} s"))
        self._events_seen = (len(status.gaps), len(epochs))

    def _selected(self, sel: Selection) -> None:
        """A confirmed selection: record it and hand it to the robot (never blocks)."""
        self.selections.append(sel)
        log.info("selected track %d (%s) at %.3f", sel.track_id, sel.label, sel.timestamp)
        if self.on_selection is not None:
            self.on_selection(sel)
        if self.recorder is not None:
            self.recorder.write(sel)
        det = self.pipeline.object(sel.track_id) if self.pipeline is not None else None
        try:
            if self.executor is not None:
                fut = self.executor.submit(sel, det)
                fut.add_done_callback(self._pick_done)
            elif self.link is not None:
                self.link.publish_selection(sel, det)
        except Exception as e:
            self.errors.drop("robot", repr(e))

    def _pick_done(self, fut: Any) -> None:
        try:
            result = fut.result()
        except Exception as e:
            self.errors.drop("robot", repr(e))
            return
        self.picks.append(result)
        if self.on_pick is not None:
            self.on_pick(result)

    # -- the loop ---------------------------------------------------------------------
    def status(self) -> LiveStatus:
        """A snapshot for the status line."""
        lat = np.array(self._latency) * 1e3 if self._latency else np.array([math.nan])
        d = self.decision
        if d is None:
            target = "-"
        elif d.target is None:
            target = "nothing"
        else:
            target = f"{d.label or ''}#{d.target}"
        errors = self.errors.snapshot()
        if self.video is not None and getattr(self.video, "dropped", 0) > 0:
            errors["video frames dropped"] = self.video.dropped
        if self.recorder is not None and self.recorder.dropped:
            errors["recorder_dropped"] = self.recorder.dropped
        if self.worker is not None and self.worker.dropped:
            errors["worker frames dropped"] = self.worker.dropped
        return LiveStatus(
            source=self.source.status, gaze_hz=self._gaze_rate.rate(), frame_hz=self._frame_rate.rate(),
            detect_hz=self.worker.rate.rate() if self.worker is not None else 0.0,
            latency_p50_ms=float(np.nanpercentile(lat, 50)) if self._latency else math.nan,
            latency_p99_ms=float(np.nanpercentile(lat, 99)) if self._latency else math.nan,
            target=target, objects=len(self.detections), selections=len(self.selections),
            picks=len(self.picks), errors=errors,
            tracked_hz=self.worker.track_rate.rate() if self.worker is not None else math.nan)

    def run(self, duration: float | None = None, stop: threading.Event | None = None,
            on_status: Callable[[LiveStatus], None] | None = None, status_interval: float = 0.25) -> LiveStatus:
        """Run until the source ends, ``duration`` seconds pass, ``stop`` is set or Ctrl-C."""
        tune_for_latency()
        end = None if duration is None else time.monotonic() + duration
        next_status = time.monotonic()
        try:
            while not (stop is not None and stop.is_set()):
                now = time.monotonic()
                if end is not None and now >= end:
                    break
                try:
                    item = self.source.read(timeout=0.05)
                except EndOfStream:
                    break
                if item is not None:
                    self.step(item, time.perf_counter())
                if now >= next_status:
                    self._record_source_events(self.source.status)
                    if on_status is not None:
                        on_status(self.status())
                    next_status = now + status_interval
        except KeyboardInterrupt:
            log.info("interrupted; shutting down")
        if self.worker is not None:  # let the last frame's detections land
            self._take_detections()
        return self.status()

    def close(self) -> None:
        """Close everything this loop owns, in a safe order (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.source.close()
        if self.worker is not None:
            self.worker.close()
        if self.executor is not None:
            try:
                self.executor.close()
            except Exception as e:
                log.warning("closing the pick executor: %r", e)
        if self.video is not None:
            try:
                self.video.close()
            except Exception as e:
                log.warning("closing the video: %r", e)
        if self.recorder is not None:
            self._record_source_events(self.source.status)
            self.recorder.close()
        if self.link is not None:
            self.link.close()

    def __enter__(self) -> LiveLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- building the pieces from the command line ---------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent run``."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = (
        "sources:\n"
        "  pupil              Pupil Capture on --host/--port (Pupil Remote, default 127.0.0.1:50020)\n"
        "  neon               a Neon/Invisible Companion (--address, or discovery); needs gazeintent[neon]\n"
        "  recording PATH     a Pupil Player export, a Neon native recording folder, or a session bag\n"
        "  sim                a simulated participant at the built-in table scene, streamed through the\n"
        "                     Pupil Capture stand-in (real ZMQ protocol); use --detector scene\n"
        "examples:\n"
        "  gazeintent run --source sim --detector scene --duration 30\n"
        "  gazeintent run --source pupil --record session.bag\n"
    )
    parser.add_argument("--source", nargs="+", required=True, metavar="KIND",
                        help="pupil | neon | recording PATH | sim")
    parser.add_argument("--host", default="127.0.0.1", help="Pupil Capture host (default 127.0.0.1)")
    parser.add_argument("--port", type=port, default=50020, help="Pupil Remote port (default 50020)")
    parser.add_argument("--frame-size", type=frame_dim, nargs=2, metavar=("W", "H"), default=None,
                        help="world frame size if frames are not streamed (Pupil Core default 1280 720)")
    parser.add_argument("--address", default=None, help="Neon Companion address (default: discover)")
    parser.add_argument("--speed", type=positive_float, default=1.0, help="recording playback speed (default 1)")
    from gazeintent.adapters.detection.models import DEFAULT_MODEL, MODELS

    parser.add_argument("--detector", default="default", type=keyword_or_existing_file("default", *MODELS, "scene", "none"),
                        help=f"default ({MODELS[DEFAULT_MODEL].title} COCO, see 'gazeintent fetch-model'), "
                             f"{' or '.join(m for m in MODELS if m != DEFAULT_MODEL)} (fetch-model --model NAME), "
                             "an .onnx path, 'scene' (the sim's ground-truth boxes) or 'none'")
    parser.add_argument("--classes", nargs="+", default=None, help="keep only these detector classes")
    parser.add_argument("--detect-hz", type=positive_float, default=15.0, metavar="HZ",
                        help="run the detector at most this often (default 15: every other frame at 30 fps); "
                             "the tracker carries the boxes to every frame in between, and a busy machine "
                             "lowers the rate by itself")
    from gazeintent.method.classifiers import METHODS

    parser.add_argument("--method", default="default", choices=("default", *METHODS),
                        help="classifier: default (gazeintent.default_classifier: the decision model), emd "
                             "(GazeEMD with --measure) or any name of gazeintent.method.classifiers.METHODS")
    parser.add_argument("--measure", default="emd", choices=("emd", "kl", "bhattacharyya"),
                        help="GazeEMD's distance between hypothetic and real gaze with --method emd (default emd)")
    parser.add_argument("--gesture", default=None, choices=("confidence", "blinks", "aperture"),
                        help="closed-eye evidence (default: confidence for Pupil; for Neon eyelid aperture, "
                             "or blink events when the recording has no aperture)")
    parser.add_argument("--robot", default="none", choices=("none", "auto", "dds", "rclpy"),
                        help="robot link backend (default none: selections are only shown/recorded)")
    parser.add_argument("--picks", type=pick_config_file, default=None,
                        help="pick configuration TOML (trajectories per object); without it no robot motion")
    parser.add_argument("--record", type=new_output_dir, default=None, metavar="BAG", help="record the session to a rosbag2 bag")
    parser.add_argument("--no-frames-in-bag", action="store_true", help="leave world images out of the bag")
    parser.add_argument("--bag-flush", type=positive_float, default=5.0, metavar="S",
                        help="close a complete bag split every S seconds: a crash loses at most that much "
                             "(default 5)")
    parser.add_argument("--video", type=output_file, default=None, metavar="OUT.mp4",
                        help="write the annotated world frames as processed (gaze and trail, boxes with track id, "
                             "label and distance, the decision, the gesture state, selections) to this MP4")
    parser.add_argument("--show", action="store_true",
                        help="show the annotated frames in a window (where OpenCV has a GUI; the headless build "
                             "has none and says so)")
    parser.add_argument("--bag-video", default="h264", choices=("h264", "jpeg"),
                        help="world frames in the bag as H.264 (foxglove_msgs/CompressedVideo, default) or JPEG")
    parser.add_argument("--bag-frame-rate", type=positive_float, default=None, metavar="HZ",
                        help="store at most HZ frames per second (default: every frame)")
    parser.add_argument("--bag-quality", type=int_range(0, 100), default=None, metavar="Q",
                        help="h264: x264 CRF 0-51, lower is better (default 23); jpeg: quality 1-100 (default 85)")
    parser.add_argument("--duration", type=positive_float, default=None, help="stop after this many seconds")
    parser.add_argument("--localhost", "--loopback", action="store_true",
                        help="robot link on this machine only (DDS over loopback), whatever ROS_* discovery "
                             "variables or CYCLONEDDS_URI say (as 'robot-sim --localhost')")


def sim_source(speed: float = 1.0, attempts: int = 6, seed: int = 1) -> tuple[GazeSource, Any, Any, Any]:
    """A simulated participant (``attempts`` look-and-close gestures at the built-in table scene)
    streamed by the Pupil Capture stand-in and received by :class:`PupilCapture`.

    Returns (source, stand-in, scene, simulated recording); stop the stand-in after closing the
    source.
    """
    from gazeintent.adapters.sources.pupil_capture import PupilCapture
    from gazeintent.adapters.sources.standin import PupilCaptureStandIn, timeline_from_samples
    from gazeintent.apps.scene import table_scene
    from gazeintent.apps.simulate import interaction_script, make_participant, simulate
    from gazeintent.method.types import EyeEventKind

    scene = table_scene()
    rng = np.random.default_rng(seed)
    segs, _ = interaction_script([o.object_id for o in scene.objects], attempts=attempts, rng=rng)
    rec = simulate(scene, segs, make_participant(seed))
    h, w = scene.image.shape[:2]
    on = [e.timestamp for e in rec.eye_events if e.kind is EyeEventKind.BLINK_ONSET]
    off = [e.timestamp for e in rec.eye_events if e.kind is EyeEventKind.BLINK_OFFSET]
    img = scene.image
    events = timeline_from_samples(rec.samples(), (w, h), blinks=list(zip(on, off)),
                                   frames=[(t, lambda: img) for t in rec.frame_t.tolist()])
    standin = PupilCaptureStandIn(events, port=0, speed=speed, wait_for_subscriber=True).start()
    return PupilCapture(port=standin.remote_port), standin, scene, rec


def _recording_source(path: Path, args: argparse.Namespace) -> GazeSource:
    from gazeintent.adapters.sources.neon import NeonRecording
    from gazeintent.adapters.sources.pupil_recording import PupilRecording

    if (path / "gaze_positions.csv").is_file():
        w, h = args.frame_size or (1280, 720)
        return PupilRecording(path, frame_size=(int(w), int(h)), speed=args.speed)
    if any(path.glob("gaze ps*.raw")):
        return NeonRecording(path, speed=args.speed)
    if (path / "metadata.yaml").is_file():
        from gazeintent.adapters.recording import replay_bag
        from gazeintent.adapters.sources.base import ReplaySource

        items = [i for i in replay_bag(path) if isinstance(i, (GazeSample, Frame, EyeEvent))]
        return ReplaySource(items, [i.timestamp for i in items], speed=args.speed)
    raise FileNotFoundError(f"{path}: neither a Pupil Player export (gaze_positions.csv), a Neon recording "
                            "('gaze ps1.raw') nor a session bag (metadata.yaml)")


def _detector(args: argparse.Namespace, scene: Any) -> DetectFn | None:
    if args.detector == "none":
        return None
    if args.detector == "scene":
        if scene is None:
            raise ValueError("--detector scene needs --source sim (it returns the simulated scene's boxes)")
        boxes = scene.detections()
        return lambda image: boxes
    # One onnxruntime thread that does not spin: on 2 cores shared with the frame decoder and
    # the gaze loop it costs less CPU per run than the default pool (docs/benchmarks.md, "Live
    # loop on the real Neon clip"), and the detector's wall time is hidden by the tracker.
    from gazeintent.adapters.detection.models import load_detector

    return load_detector(None if args.detector == "default" else args.detector, classes=args.classes,
                         **LIVE_DETECTOR_OPTIONS)


#: onnxruntime settings of ``run``'s detector (see :func:`_detector`).
LIVE_DETECTOR_OPTIONS: dict[str, Any] = {"threads": 1, "spinning": False}


def make_pipeline(detector: DetectFn | None, measure: str = "emd", gesture: str = "confidence",
                  event_padding: float = 0.0, track: bool = True, method: str = "default",
                  camera: Any = None) -> Pipeline:
    """The pipeline ``gazeintent run`` uses: ``detector`` (merged, tracked unless ``track`` is
    False), the classifier ``method`` (``"default"``: :func:`gazeintent.default_classifier` with
    the world ``camera``'s intrinsics; ``"emd"``: GazeEMD with ``measure``'s tuned defaults; else
    :func:`gazeintent.method.classifiers.make_classifier`), the eye gesture from ``gesture`` evidence,
    errors counted rather than raised (a live loop goes on)."""
    from gazeintent.method.gesture import GestureConfig, GestureConfirmer

    confirmer = GestureConfirmer(GestureConfig(source=gesture, event_padding=event_padding,  # type: ignore[arg-type]
                                               on_backwards="skip"))
    return Pipeline(run_classifier(method, measure, camera), confirmer, detector=detector, track=track,
                    errors="count")


def run_classifier(method: str = "default", measure: str = "emd", camera: Any = None) -> Any:
    """The classifier of ``run --method`` (``--measure`` chooses GazeEMD's distance when the
    method is ``emd``; the registry has the KL and Bhattacharyya variants under those names)."""
    from gazeintent.method.classifiers import make_classifier
    from gazeintent.method.decision import default_classifier

    name = measure if method == "emd" else method
    return default_classifier(camera) if name == "default" else make_classifier(name, camera)


def _default_gesture(source: GazeSource) -> str:
    """Closed-eye evidence by tracker: Pupil Core — pupil confidence; Neon — eyelid aperture
    when available (live Neon streams it with "Compute eye state" on), else its blink events."""
    from gazeintent.adapters.sources.neon import NeonRealtime, NeonRecording

    if isinstance(source, NeonRealtime):
        return "aperture"
    if isinstance(source, NeonRecording):
        return "aperture" if source.has_aperture else "blinks"
    return "confidence"


def _check_classifier(make: Callable[[], Any]) -> None:
    """Fail before the loop if the classifier cannot run here (e.g. the installed extension lacks
    a kernel): one update of a throwaway instance on a small synthetic frame."""
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (96, 128, 3), dtype=np.uint8)
    box = Detection(30.0, 20.0, 90.0, 70.0, "probe", 1.0, -1, 0)
    gaze = [GazeSample(i * 0.005, 60.0 + i % 5, 45.0, 1.0) for i in range(50)]
    make().update(frame, [box], gaze)


def bag_writer_options(args: argparse.Namespace) -> dict[str, Any]:
    """:class:`BagWriter` keyword arguments from ``gazeintent run``'s ``--bag-*`` options."""
    return {"video": getattr(args, "bag_video", "h264"), "frame_rate": getattr(args, "bag_frame_rate", None),
            "quality": getattr(args, "bag_quality", None)}


def main(args: argparse.Namespace) -> int:
    """Build the pipeline from the options and run it with a one-line live status."""
    from rich.console import Console
    from rich.live import Live
    from rich.markup import escape  # messages quote user input and extras like [neon]
    from rich.text import Text

    from gazeintent.method.gesture import PUPIL_BLINK_EVENT_PADDING

    # soft_wrap: piped output is not hard-wrapped at rich's 80-column default.
    console = Console(stderr=True, soft_wrap=True)
    kind, rest = args.source[0], args.source[1:]
    standin = scene = None
    try:
        if kind == "pupil":
            from gazeintent.adapters.sources.pupil_capture import PupilCapture

            source: GazeSource = PupilCapture(host=args.host, port=args.port,
                                              frame_size=tuple(args.frame_size) if args.frame_size else None)
        elif kind == "neon":
            from gazeintent.adapters.sources.neon import NeonRealtime

            source = NeonRealtime(address=args.address)
        elif kind == "recording":
            if len(rest) != 1:
                console.print("[red]--source recording needs exactly one PATH[/red]")
                return 2
            source = _recording_source(Path(rest[0]), args)
        elif kind == "sim":
            source, standin, scene, _ = sim_source(args.speed)
        else:
            console.print(f"[red]unknown source {escape(repr(kind))}: choose pupil, neon, recording PATH or sim[/red]")
            return 2
        if kind != "recording" and rest:
            console.print(f"[red]--source {escape(kind)} takes no argument (got {escape(str(rest))})[/red]")
            return 2
    except (ConnectionError, FileNotFoundError, ValueError, ImportError) as e:
        # escape: the message may name the extra 'gazeintent[neon]', which rich would eat as markup
        console.print(f"[red]cannot open the source: {escape(str(e))}[/red]")
        return 1

    link: Any = None
    executor: Any = None
    video: Any = None
    writer: Any = None
    try:
        detector = _detector(args, scene)
        pipeline = None
        from gazeintent.apps import simulate
        from gazeintent.method import camera as cams

        # The world camera for the methods working in degrees (and for the bag's camera_info): the
        # simulator's; a recording's own (Neon recordings carry their calibration); Neon's nominal
        # module; for Pupil Capture, which publishes no intrinsics and may stream any frame size,
        # None: the methods then take a nominal pinhole of the first frame's size
        # (decision.nominal_camera).
        cam = {"sim": simulate.camera(), "neon": cams.NEON_SCENE_1600x1200,
               "recording": getattr(source, "camera", None)}.get(kind)
        if detector is not None:
            _check_classifier(lambda: run_classifier(args.method, args.measure, cam))
            gesture_source = args.gesture or _default_gesture(source)
            padding = PUPIL_BLINK_EVENT_PADDING if gesture_source == "blinks" and kind in ("pupil", "sim") else 0.0
            # The sim's scene boxes carry their object ids already; a real detector's boxes are tracked.
            pipeline = make_pipeline(detector, measure=args.measure, gesture=gesture_source,
                                     event_padding=padding, track=args.detector != "scene", method=args.method, camera=cam)
        if args.picks is not None:
            from gazeintent.adapters.robot import PickExecutor, load_pick_config, make_link

            config = load_pick_config(args.picks)
            link = make_link(args.robot if args.robot != "none" else config.backend, config.topics,
                             localhost=args.localhost)
            executor = PickExecutor(config, link)
        elif args.robot != "none":
            from gazeintent.adapters.robot import make_link

            link = make_link(args.robot, localhost=args.localhost)
        if args.record is not None:
            from gazeintent.adapters.recording import BagWriter

            # The camera goes into the bag (camera_info), so `replay --rerun` measures in the same degrees.
            writer = BagWriter(args.record, flush_interval=args.bag_flush, frames=not args.no_frames_in_bag,
                               camera=cam, **bag_writer_options(args))
        if (args.video is not None or args.show) and pipeline is None:
            raise ValueError("--video/--show draw the frames the detector processed: they need a detector "
                             "(--detector default|PATH|scene, not none)")
        if args.video is not None or args.show:
            from gazeintent.adapters.annotate import VideoSink

            video = VideoSink(args.video, show=args.show)
    except Exception as e:  # configuration problems: say what to fix, before anything runs
        source.close()
        for part in (executor, link, video, writer):
            if part is not None:
                part.close()
        if standin is not None:
            standin.stop()
        console.print(f"[red]cannot start: {escape(str(e))}[/red]")
        return 2

    def show_selection(s: Selection) -> None:
        console.print(Text(f"selected {s.label} (track {s.track_id}) at {s.timestamp:.3f}, "
                           f"eyes closed {s.closure_end - s.closure_start:.2f} s"))

    def show_pick(p: Any) -> None:
        status = getattr(p, "status", "?")
        console.print(Text(f"pick {getattr(p, 'label', '?')}: {getattr(status, 'value', status)} — "
                           f"{getattr(p, 'reason', '')}"))

    loop = LiveLoop(source, pipeline, executor, link, writer, on_selection=show_selection, on_pick=show_pick,
                    video=video, detect_hz=args.detect_hz)
    try:
        if console.is_terminal:
            with Live(Text("starting…"), console=console, refresh_per_second=4, transient=False) as live:
                final = loop.run(duration=args.duration, on_status=lambda s: live.update(Text(s.line())))
                live.update(Text(final.line()))
            console.line()
        else:  # piped or logged: whole status lines every 5 s, never cropped or wrapped
            final = loop.run(duration=args.duration, status_interval=5.0,
                             on_status=lambda s: print(s.line(), file=sys.stderr, flush=True))
            print(final.line(), file=sys.stderr, flush=True)
    finally:
        loop.close()
        if standin is not None:
            standin.stop()
    console.print(Text(f"{len(loop.selections)} selection(s), {len(loop.picks)} pick(s)"))
    if args.record is not None:
        console.print(f"session recorded to {args.record}")
    if args.video is not None:
        console.print(f"annotated video written to {args.video} ({video.written} frames)")
    return 0
