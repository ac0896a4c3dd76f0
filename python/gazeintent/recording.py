"""Session recording as rosbag2 (MCAP) bags, and their replay (``gazeintent replay``).

What a bag holds (topic: message type — content):

* ``/gazeintent/gaze``: ``gazeintent_msgs/msg/GazeSample`` — every gaze sample
* ``/gazeintent/eye_events``: ``gazeintent_msgs/msg/EyeEvent`` — blink onset/offset, aperture
* ``/gazeintent/world/image/compressed``: ``sensor_msgs/msg/CompressedImage`` — world frames, JPEG
* ``/gazeintent/world/index``: ``gazeintent_msgs/msg/FrameIndex`` — that frame's index and exact time
* ``/gazeintent/detections``: ``gazeintent_msgs/msg/DetectionArray`` — tracked boxes per frame
* ``/gazeintent/decisions``: ``gazeintent_msgs/msg/Decision`` — GazeEMD's output per gaze sample
* ``/gazeintent/selections``: ``gazeintent_msgs/msg/Selection`` — confirmed choices

Frames use the standard ``sensor_msgs/CompressedImage`` so Foxglove and ``rqt_image_view``
show them; the rest are small ``gazeintent_msgs`` types (defined below, embedded in the MCAP
schemas by rosbags, so ``ros2 bag info``/Foxglove can decode them without our package). Times
inside messages are float64 seconds on the eye tracker's clock, exactly as the items carry
them; the bag's log time is the wall clock at writing (strictly increasing, so a replay
reproduces the write order).

Crash safety: the bag is written in *splits* (rosbag2's multi-file bags, as ``ros2 bag record
--max-bag-duration`` makes): every ``flush_interval`` seconds (default 5: at most that much is
lost in a crash, and an hour makes 720 files) the current MCAP file is closed (complete,
indexed) and ``metadata.yaml`` rewritten to list it. A process killed mid-session
leaves a valid bag holding everything up to the last flush; the unfinished split lives in a
hidden ``.split*`` folder that readers ignore.
"""

from __future__ import annotations

import argparse
import math
import shutil
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np
import yaml

from gazeintent.cli_args import existing_dir, output_file
from gazeintent.types import Decision, Detection, EyeEvent, EyeEventKind, Frame, GazeSample, Selection

__all__ = ["Detections", "BagWriter", "BagReader", "replay_bag", "rerun", "RerunResult", "TOPICS", "make_typestore",
           "add_arguments", "main"]

MSG_DEFS: dict[str, str] = {
    "gazeintent_msgs/msg/GazeSample": """\
# One gaze estimate in world-frame pixels (origin top-left).
float64 timestamp  # s, eye-tracker clock
float64 x
float64 y
float64 confidence
""",
    "gazeintent_msgs/msg/EyeEvent": """\
float64 timestamp  # s, eye-tracker clock
string kind        # blink_onset | blink_offset | aperture
float64 value      # confidence, or eyelid aperture in mm
""",
    "gazeintent_msgs/msg/FrameIndex": """\
float64 timestamp  # s, eye-tracker clock (exact; the image header stamp is rounded to ns)
int64 index
""",
    "gazeintent_msgs/msg/Detection": """\
float64 x0
float64 y0
float64 x1
float64 y1
string label
float64 score
int32 class_id
int64 track_id     # -1: not tracked
""",
    "gazeintent_msgs/msg/DetectionArray": """\
float64 timestamp
int64 frame_index
gazeintent_msgs/Detection[] detections
""",
    "gazeintent_msgs/msg/Decision": """\
float64 timestamp
bool has_target
int64 target       # track id, valid when has_target
int64[] track_ids
float64[] distances
string method
bool has_label
string label
""",
    "gazeintent_msgs/msg/Selection": """\
float64 timestamp
int64 track_id
string label
float64 confidence
float64 closure_start
float64 closure_end
""",
}

TOPICS: dict[str, tuple[str, str]] = {
    "gaze": ("/gazeintent/gaze", "gazeintent_msgs/msg/GazeSample"),
    "eye": ("/gazeintent/eye_events", "gazeintent_msgs/msg/EyeEvent"),
    "frame_index": ("/gazeintent/world/index", "gazeintent_msgs/msg/FrameIndex"),
    "frame": ("/gazeintent/world/image/compressed", "sensor_msgs/msg/CompressedImage"),
    "detections": ("/gazeintent/detections", "gazeintent_msgs/msg/DetectionArray"),
    "decision": ("/gazeintent/decisions", "gazeintent_msgs/msg/Decision"),
    "selection": ("/gazeintent/selections", "gazeintent_msgs/msg/Selection"),
}
_BY_TOPIC = {topic: key for key, (topic, _) in TOPICS.items()}
WORLD_FRAME_ID = "world_camera"


@dataclass(frozen=True, slots=True)
class Detections:
    """The detector's (tracked) boxes for one world frame."""

    timestamp: float
    frame_index: int
    detections: tuple[Detection, ...]


BagItem = Union[GazeSample, EyeEvent, Frame, Detections, Decision, Selection]


def make_typestore() -> Any:
    """A ROS 2 (Humble) rosbags typestore with the ``gazeintent_msgs`` types registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in MSG_DEFS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def _stamp(store: Any, t: float) -> Any:
    sec = math.floor(t)
    nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return store.types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=nsec)


class BagWriter:
    """Writes a session to a rosbag2 MCAP bag, flushing a complete split every ``flush_interval`` s.

    ``frames=False`` leaves world images out (they dominate the size); ``jpeg_quality`` sets
    their compression. Thread-safe: the live loop writes from several threads.
    """

    def __init__(self, path: str | Path, flush_interval: float = 5.0, frames: bool = True,
                 jpeg_quality: int = 85) -> None:
        if not flush_interval > 0:
            raise ValueError(f"flush_interval must be > 0 s, got {flush_interval!r}")
        if not 1 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already; bags are never overwritten")
        self.path.mkdir(parents=True)
        self.flush_interval = flush_interval
        self.frames = frames
        self.jpeg_quality = jpeg_quality
        self._store = make_typestore()
        self._lock = threading.RLock()
        self._writer: Any = None
        self._conns: dict[str, Any] = {}
        self._split = 0
        self._split_opened = 0.0
        self._files: list[dict[str, Any]] = []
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
            self._put("gaze", s[TOPICS["gaze"][1]](timestamp=float(item.timestamp), x=float(item.x),
                                                   y=float(item.y), confidence=float(item.confidence)))
        elif isinstance(item, EyeEvent):
            self._put("eye", s[TOPICS["eye"][1]](timestamp=float(item.timestamp), kind=EyeEventKind(item.kind).value,
                                                 value=float(item.value)))
        elif isinstance(item, Frame):
            if self.frames:
                self._put_frame(item)
        elif isinstance(item, Detections):
            det_t = s["gazeintent_msgs/msg/Detection"]
            dets = [det_t(x0=d.x0, y0=d.y0, x1=d.x1, y1=d.y1, label=d.label, score=float(d.score),
                          class_id=int(d.class_id), track_id=-1 if d.track_id is None else int(d.track_id))
                    for d in item.detections]
            self._put("detections", s[TOPICS["detections"][1]](timestamp=float(item.timestamp),
                                                               frame_index=int(item.frame_index), detections=dets))
        elif isinstance(item, Decision):
            ids = sorted(item.distances)
            self._put("decision", s[TOPICS["decision"][1]](
                timestamp=float(item.timestamp), has_target=item.target is not None,
                target=-1 if item.target is None else int(item.target),
                track_ids=np.array(ids, dtype=np.int64),
                distances=np.array([item.distances[i] for i in ids], dtype=np.float64),
                method=item.method, has_label=item.label is not None, label=item.label or ""))
        elif isinstance(item, Selection):
            self._put("selection", s[TOPICS["selection"][1]](
                timestamp=float(item.timestamp), track_id=int(item.track_id), label=item.label,
                confidence=float(item.confidence), closure_start=float(item.closure_start),
                closure_end=float(item.closure_end)))
        else:
            raise TypeError(f"cannot record a {type(item).__name__}")

    def write_detections(self, timestamp: float, frame_index: int, detections: Sequence[Detection]) -> None:
        """Append the boxes found on frame ``frame_index``."""
        self.write(Detections(timestamp, frame_index, tuple(detections)))

    def _put_frame(self, frame: Frame) -> None:
        import cv2

        img = frame.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim not in (2, 3):
            raise ValueError(f"frame {frame.index}: image must be a uint8 H×W(×3) array")
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise ValueError(f"frame {frame.index}: JPEG encoding failed")
        s = self._store.types
        header = s["std_msgs/msg/Header"](stamp=_stamp(self._store, frame.timestamp), frame_id=WORLD_FRAME_ID)
        with self._lock:  # index and image stay adjacent
            self._put("frame_index", s[TOPICS["frame_index"][1]](timestamp=float(frame.timestamp),
                                                                 index=int(frame.index)))
            self._put("frame", s[TOPICS["frame"][1]](header=header, format="jpeg", data=buf.ravel()))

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
            meta["relative_file_paths"] = [name]
            meta["files"][0]["path"] = name
            self._files.append(meta)
            self._split += 1
            self.flushed += self._in_split
            self._in_split = 0
            self._write_metadata()

    def _write_metadata(self) -> None:
        first = self._files[0]
        topics: dict[str, dict[str, Any]] = {}
        for f in self._files:
            for t in f["topics_with_message_count"]:
                name = t["topic_metadata"]["name"]
                if name in topics:
                    topics[name]["message_count"] += t["message_count"]
                else:
                    topics[name] = {"topic_metadata": t["topic_metadata"], "message_count": t["message_count"]}
        start = min(f["starting_time"]["nanoseconds_since_epoch"] for f in self._files)
        end = max(f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"] for f in self._files)
        info = {
            "version": first["version"],
            "storage_identifier": first["storage_identifier"],
            "relative_file_paths": [f["relative_file_paths"][0] for f in self._files],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["message_count"] for f in self._files),
            "topics_with_message_count": list(topics.values()),
            "compression_format": "",
            "compression_mode": "",
            "files": [f["files"][0] for f in self._files],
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


class BagReader:
    """Reads a gazeintent bag back as the items that were written (frames JPEG-decoded)."""

    def __init__(self, path: str | Path, frames: bool = True) -> None:
        self.path = Path(path)
        if not (self.path / "metadata.yaml").is_file():
            hint = " (the recording was stopped before its first flush)" if any(self.path.glob(".split*")) else ""
            raise FileNotFoundError(f"{self.path}: not a rosbag2 bag, no metadata.yaml{hint}")
        self.frames = frames
        self._store = make_typestore()

    def topics(self) -> dict[str, int]:
        """Message count per topic."""
        from rosbags.rosbag2 import Reader

        with Reader(self.path) as r:
            return {c.topic: c.msgcount for c in r.connections}

    def __iter__(self) -> Iterator[BagItem]:
        import cv2
        from rosbags.rosbag2 import Reader

        pending_index: tuple[float, int] | None = None
        with Reader(self.path) as r:
            for conn, _, raw in r.messages():
                key = _BY_TOPIC.get(conn.topic)
                if key is None:
                    continue  # a topic someone else added to the bag
                if key == "frame" and not self.frames:
                    continue
                m = self._store.deserialize_cdr(raw, conn.msgtype)
                if key == "gaze":
                    yield GazeSample(m.timestamp, m.x, m.y, m.confidence)
                elif key == "eye":
                    yield EyeEvent(m.timestamp, EyeEventKind(m.kind), m.value)
                elif key == "frame_index":
                    pending_index = (m.timestamp, m.index)
                elif key == "frame":
                    img = cv2.imdecode(np.asarray(m.data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
                    if img is None:
                        raise ValueError(f"{self.path}: undecodable image in {conn.topic}")
                    stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                    if pending_index is not None and abs(pending_index[0] - stamp) < 1e-6:
                        ts, index = pending_index
                    else:
                        ts, index = stamp, -1
                    pending_index = None
                    yield Frame(ts, index, img)
                elif key == "detections":
                    yield Detections(m.timestamp, m.frame_index, tuple(
                        Detection(d.x0, d.y0, d.x1, d.y1, d.label, d.score, d.class_id,
                                  None if d.track_id < 0 else d.track_id) for d in m.detections))
                elif key == "decision":
                    yield Decision(m.timestamp, m.target if m.has_target else None,
                                   {int(i): float(v) for i, v in zip(m.track_ids, m.distances)},
                                   m.method, m.label if m.has_label else None)
                elif key == "selection":
                    yield Selection(m.timestamp, m.track_id, m.label, m.confidence, m.closure_start, m.closure_end)


def replay_bag(path: str | Path, frames: bool = True) -> Iterator[BagItem]:
    """The items of a gazeintent bag, in the order they were written."""
    return iter(BagReader(path, frames=frames))


@dataclass
class RerunResult:
    """Decisions and selections recomputed from a bag, next to the recorded ones."""

    decisions: list[Decision]
    selections: list[Selection]
    recorded_decisions: list[Decision]
    recorded_selections: list[Selection]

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
    per-sample step as the live loop (:class:`gazeintent.pipeline.Pipeline`).

    Recorded boxes take effect at the same gaze sample as live (the loop records a box set right
    before the decision that first uses it), together with the frame they were detected on, so
    only the frames' compression separates a rerun with the same settings from the live run.
    Raises ``ValueError`` if the bag has boxes but not their frames (recorded with
    ``--no-frames-in-bag``).
    """
    from gazeintent.pipeline import Pipeline, TrackedFrame

    pipe = Pipeline(classifier, confirmer)
    frames: dict[int, Frame] = {}
    out = RerunResult([], [], [], [])
    for it in items:
        if isinstance(it, Frame):
            frames[it.index] = it
            for old in [k for k in frames if k < it.index - 64]:
                del frames[old]
        elif isinstance(it, Detections):
            frame = frames.get(it.frame_index)
            if frame is None:
                raise ValueError(f"boxes of frame {it.frame_index} but not the frame itself: re-running needs "
                                 "the world images in the bag (recorded without --no-frames-in-bag)")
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
    return out


# -- gazeintent replay -------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent replay``."""
    parser.add_argument("bag", type=existing_dir, help="a bag written by 'gazeintent run --record'")
    parser.add_argument("--timeline", action="store_true",
                        help="print every blink, target change and selection in time order")
    parser.add_argument("--plot", type=output_file, default=None, metavar="PNG",
                        help="save a timeline plot (gaze x/y, blinks, decisions, selections)")
    parser.add_argument("--rerun", action="store_true",
                        help="recompute decisions and selections from the recorded frames, boxes and gaze "
                             "(GazeEMD + gesture) and compare them with the recorded ones")
    parser.add_argument("--measure", default="emd", choices=("emd", "kl", "bhattacharyya"),
                        help="distance used by --rerun (default emd)")
    parser.add_argument("--gesture", default="confidence", choices=("confidence", "blinks", "aperture"),
                        help="closed-eye evidence used by --rerun (default confidence)")


def _summary(items: list[BagItem]) -> dict[str, Any]:
    kinds: dict[str, list[float]] = {}
    for it in items:
        kinds.setdefault(type(it).__name__, []).append(it.timestamp)
    return {k: (len(v), min(v), max(v)) for k, v in kinds.items()}


def _timeline(items: list[BagItem]) -> list[tuple[float, str]]:
    out: list[tuple[float, str]] = []
    last_target: object = object()
    for it in items:
        if isinstance(it, EyeEvent) and it.kind is not EyeEventKind.APERTURE:
            out.append((it.timestamp, it.kind.value))
        elif isinstance(it, Decision) and it.target != last_target:
            last_target = it.target
            out.append((it.timestamp, f"looks at {it.target} ({it.label})" if it.target is not None
                        else "looks at nothing"))
        elif isinstance(it, Selection):
            out.append((it.timestamp, f"SELECTED track {it.track_id} ({it.label}), closure "
                                      f"{it.closure_end - it.closure_start:.2f} s"))
    return sorted(out, key=lambda r: r[0])


def _plot(items: list[BagItem], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gaze = [g for g in items if isinstance(g, GazeSample)]
    t0 = min((it.timestamp for it in items), default=0.0)
    fig, ax = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    if gaze:
        t = np.array([g.timestamp for g in gaze]) - t0
        ax[0].plot(t, [g.x for g in gaze], lw=0.8, label="gaze x")
        ax[0].plot(t, [g.y for g in gaze], lw=0.8, label="gaze y")
        ax[0].set_ylabel("px")
        ax[0].legend(loc="upper right")
    onset = None
    for it in items:
        if isinstance(it, EyeEvent) and it.kind is EyeEventKind.BLINK_ONSET:
            onset = it.timestamp
        elif isinstance(it, EyeEvent) and it.kind is EyeEventKind.BLINK_OFFSET and onset is not None:
            for a in ax:
                a.axvspan(onset - t0, it.timestamp - t0, color="0.85")
            onset = None
    dec = [d for d in items if isinstance(d, Decision)]
    if dec:
        ax[1].step([d.timestamp - t0 for d in dec], [-1 if d.target is None else d.target for d in dec],
                   where="post", label="target (−1 = nothing)")
    for s in (s for s in items if isinstance(s, Selection)):
        ax[1].axvline(s.timestamp - t0, color="r", ls="--")
        ax[1].annotate(s.label, (s.timestamp - t0, s.track_id), color="r")
    ax[1].set_ylabel("track id")
    ax[1].set_xlabel("s")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    """Print a bag's summary (and timeline / plot)."""
    from rich.console import Console
    from rich.markup import escape  # error messages quote paths and may contain [brackets]
    from rich.table import Table

    console = Console()
    try:
        reader = BagReader(args.bag)
    except FileNotFoundError as e:
        console.print(f"[red]{escape(str(e))}[/red]")
        return 1
    items = list(reader)
    table = Table(title=f"{args.bag}")
    for col in ("items", "count", "first (s)", "span (s)", "rate (Hz)"):
        table.add_column(col)
    for kind, (n, a, b) in _summary(items).items():
        span = b - a
        table.add_row(kind, str(n), f"{a:.3f}", f"{span:.3f}", f"{(n - 1) / span:.1f}" if span > 0 else "-")
    console.print(table)
    if args.timeline:
        t0 = min((it.timestamp for it in items), default=0.0)
        for t, what in _timeline(items):
            console.print(f"{t - t0:9.3f}  {what}")
    if args.plot is not None:
        _plot(items, args.plot)
        console.print(f"plot written to {args.plot}")
    if getattr(args, "rerun", False):
        from gazeintent.gesture import GestureConfig, GestureConfirmer
        from gazeintent.intent import GazeEMD

        try:
            res = rerun(items, GazeEMD(measure=args.measure),
                        GestureConfirmer(GestureConfig(source=args.gesture, on_backwards="skip")))
        except (RuntimeError, ValueError) as e:
            console.print(f"[red]cannot re-run: {escape(str(e))}[/red]")
            return 1
        console.print(f"re-run ({args.measure}): {len(res.decisions)} decisions, "
                      f"agreement with the recorded ones {res.agreement:.1%}; "
                      f"selections recorded {[s.label for s in res.recorded_selections]}, "
                      f"re-run {[s.label for s in res.selections]}")
    return 0
