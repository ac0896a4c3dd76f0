"""Pupil Labs Neon: native recordings read through Pupil Labs' own reader, and the realtime API.

Both need the optional extra ``gazeintent[neon]`` (``pupil-labs-neon-recording`` and
``pupil-labs-realtime-api``); without it they raise an ``ImportError`` naming
``pip install 'gazeintent[neon]'``. :func:`read_neon_calibration` is plain numpy and needs no extra.

:class:`NeonRecording` replays the folder the Companion app writes (the "raw" download) with
``pupil-labs-neon-recording`` doing the reading, so its rules are Pupil Labs' rules:

* recording parts ``ps1, ps2, …, ps10, …`` are joined in *numeric* order;
* gaze comes from ``gaze_200hz.raw`` (+ ``gaze_200hz.time``) when the recording has it (the
  Companion's full-rate re-computation), else from the realtime ``gaze ps<N>.raw`` parts;
* ``worn`` (255 = glasses on) becomes the sample's confidence 1, else 0 (Neon has no other
  per-sample confidence); when worn was sampled on other timestamps than the gaze stream, each
  gaze sample takes the nearest worn value;
* eyelid aperture (``eye_state`` with 20 fields, data format ≥ 2.4) becomes
  :class:`~gazeintent.method.types.EyeEvent` ``APERTURE`` with the mean of both eyes in mm;
  ``has_aperture`` tells whether the recording has it (format 2.3 has 14 fields and no eyelids);
* Neon's blinks become ``BLINK_ONSET``/``BLINK_OFFSET`` pairs;
* the scene video's frames keep their own timestamps, indexed 0, 1, … across all parts;
* ``fixations``/``saccades`` are Neon's on-device detector output (the reader corrects the mean
  fixation position for the gaze offset that app versions before 2.9.31 did not apply);
* ``camera`` is the module's own factory calibration from ``calibration.bin`` (every Neon
  module differs: the two modules in ``../shared/data`` are 12 px apart in cx).

Times become seconds (ns · 1e-9, UTC). Gaze is in scene-camera pixels (origin top-left,
distorted image). IMU, events and per-eye gaze are on :attr:`NeonRecording.native` (the
``pupil_labs.neon_recording.NeonRecording``).
"""

from __future__ import annotations

import gc
import logging
import queue
import struct
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from gazeintent._extras import install_hint, needs
from gazeintent.adapters.sources.base import (
    DropCounter,
    EndOfStream,
    GazeSource,
    Item,
    OrderGuard,
    ReplaySource,
    SourceStatus,
    check_sorted,
    item_kind,
    merge_streams,
)
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.types import EyeEvent, EyeEventKind, Frame, GazeSample

__all__ = [
    "NEON_EXTRA_INSTALL",
    "NeonFixation",
    "NeonRealtime",
    "NeonRecording",
    "NeonSaccade",
    "read_neon_calibration",
]

log = logging.getLogger(__name__)

NEON_BLINK_EVENT = 4  # event_type of blinks in Neon's event files and the realtime stream
NEON_SCENE_SIZE = (1600, 1200)  # the Neon scene camera's one image size
NEON_EXTRA_INSTALL = install_hint("neon")
_SCENE_VIDEO = "Neon Scene Camera v1"  # basename of the scene video parts


def read_neon_calibration(path: str | Path, size: tuple[int, int] = NEON_SCENE_SIZE) -> CameraIntrinsics:
    """The scene camera of a Neon module from its ``calibration.bin`` (format version 1).

    Layout (little-endian): u8 version, 6-byte module serial, scene K (3×3 f8), scene distortion
    (8 f8, OpenCV rational model), scene extrinsics (4×4 f8), then K, distortion and extrinsics of
    the right and the left eye camera, and a u32 CRC-32 of everything before it (the same layout
    ``pupil_labs.neon_recording.calib.Calibration`` reads; this one also checks the CRC).
    ``size`` is the image size the intrinsics belong to. Raises ValueError on a wrong size,
    version or CRC.
    """
    raw = Path(path).read_bytes()
    block = 9 * 8 + 8 * 8 + 16 * 8
    expected = 1 + 6 + 3 * block + 4
    if len(raw) != expected:
        raise ValueError(f"{path}: {len(raw)} bytes, expected {expected} for calibration.bin v1")
    if raw[0] != 1:
        raise ValueError(f"{path}: calibration version {raw[0]}, only version 1 is understood")
    (crc,) = struct.unpack("<I", raw[-4:])
    if zlib.crc32(raw[:-4]) != crc:
        raise ValueError(f"{path}: CRC mismatch (file damaged?)")
    serial = raw[1:7].decode("ascii", errors="replace")
    k = np.frombuffer(raw, "<f8", 9, 7).reshape(3, 3)
    d = np.frombuffer(raw, "<f8", 8, 7 + 72)
    w, h = size
    return CameraIntrinsics(
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        width=int(w),
        height=int(h),
        dist=tuple(float(c) for c in d),
        name=f"Neon scene camera {w}x{h}, module {serial} (calibration.bin)",
    )


@dataclass(frozen=True, slots=True)
class NeonFixation:
    """One fixation of Neon's on-device detector: times in seconds (UTC), positions in scene
    pixels. ``x``/``y`` is the mean gaze position (gaze-offset corrected by Pupil Labs' reader)."""

    start: float
    end: float
    x: float
    y: float
    start_x: float
    start_y: float
    end_x: float
    end_y: float

    @property
    def duration(self) -> float:
        """``end − start`` in seconds."""
        return self.end - self.start


@dataclass(frozen=True, slots=True)
class NeonSaccade:
    """One saccade of Neon's on-device detector: times in seconds (UTC), positions in scene
    pixels, amplitude in degrees, velocities as Neon reports them (pixels/s)."""

    start: float
    end: float
    start_x: float
    start_y: float
    end_x: float
    end_y: float
    amplitude_deg: float
    mean_velocity: float
    max_velocity: float


def _neon_recording_module() -> Any:
    with needs("NeonRecording"):
        import pupil_labs.neon_recording as nr  # the optional extra, imported lazily
    return nr


def _record_size(raw_dir: Path, basename: str, fallback: int) -> int:
    """Bytes per sample of a ``.raw`` stream: from ``<basename>.dtype`` when present (where
    Pupil Labs' reader looks it up), else the reader's fallback layout."""
    import ast

    f = raw_dir / f"{basename}.dtype"
    if f.is_file():
        return np.dtype([(str(n), t) for n, t in ast.literal_eval(f.read_text())]).itemsize
    return fallback


# Streams whose data file must hold one record per timestamp, with the record size Pupil Labs'
# reader assumes without a .dtype file (gaze: float32 x, y; eye_state: 14 float32, format 2.3).
_CHECKED_STREAMS = {"gaze": 8, "eye_state": 14 * 4}


def _check_record_files(raw_dir: Path) -> None:
    """Every gaze / eye-state data file must hold one record per timestamp. Pupil Labs' reader
    cuts a mismatched pair to the shorter one without a word, which would hide a damaged file
    (or a 20-field eye state read with the 14-field layout)."""
    for stream, fallback in _CHECKED_STREAMS.items():
        pairs = [(raw_dir / f"{stream}_200hz.raw", raw_dir / f"{stream}_200hz.time", f"{stream}_200hz")]
        pairs += [(r, r.with_suffix(".time"), stream) for r in sorted(raw_dir.glob(f"{stream} ps*.raw"))]
        for raw, tfile, basename in pairs:
            if not (raw.is_file() and tfile.is_file()):
                continue
            size = _record_size(raw_dir, basename, fallback)
            n_t = tfile.stat().st_size // 8
            n_bytes = raw.stat().st_size
            if n_bytes != size * n_t:
                raise ValueError(f"{raw}: {n_bytes // 4} float32 values for {n_t} timestamps "
                                 f"(want {size // 4} each)")


class _PartVideo:
    """One scene-video part, decoded front to back by Pupil Labs' video reader.

    The reader keeps up to a GOP of decoded frames (60 at 1600×1200 ≈ 170 MB) for random
    access; a replay only moves forward, so the reader is dropped after the part's last frame
    rather than kept for the whole recording (11 parts would otherwise hold ~1.9 GB).
    """

    def __init__(self, path: Path, n_frames: int) -> None:
        self.path = path
        self.n_frames = n_frames
        self._reader: Any = None

    def image(self, j: int) -> np.ndarray:
        """Frame ``j`` of this part as BGR uint8."""
        if self._reader is None:
            import pupil_labs.video as plv  # comes with the neon extra

            self._reader = plv.Reader(self.path)
        img = np.ascontiguousarray(self._reader[j].bgr)
        if j == self.n_frames - 1:
            self.release()
        return img

    def release(self) -> None:
        """Close the decoder (reopened if a frame is asked for again)."""
        if self._reader is not None:
            self._reader.close()
            self._reader = None
            # The reader and its buffered frames reference each other; collect the cycle now,
            # not when Python's object-count heuristics next run, so a part's frames go with it.
            gc.collect()


class NeonRecording(ReplaySource):
    """A Neon native recording folder replayed as a :class:`~gazeintent.adapters.sources.base.GazeSource`,
    read by Pupil Labs' ``pupil-labs-neon-recording`` (extra ``gazeintent[neon]``).

    ``aperture=True`` emits eyelid-aperture events when the recording has them; ``frames=False``
    leaves the scene frames out of the replay (``frame_size`` and :meth:`frame` still work);
    ``speed`` as in :class:`~gazeintent.adapters.sources.base.ReplaySource`.

    Attributes: ``camera`` (the module's scene-camera intrinsics from ``calibration.bin``, None
    if the file is absent), ``frame_size`` ((width, height) or None without scene video),
    ``frame_timestamps`` (seconds, one per frame, in replay order), ``has_aperture``,
    ``gaze_file`` (which gaze stream was read), ``parts`` (the part names in numeric order),
    ``n_gaze``, ``blinks`` ((start, end) seconds), ``fixations``, ``saccades``, ``events``
    ((time, name) of the recording's event annotations) and ``native`` (Pupil Labs' recording
    object, for IMU, per-eye gaze, pupil diameters …).
    """

    def __init__(self, raw_dir: str | Path, speed: float | None = 1.0, aperture: bool = True,
                 frames: bool = True) -> None:
        self.path = Path(raw_dir)
        if not self.path.is_dir():
            raise FileNotFoundError(f"{self.path}: no such folder (a Neon native recording folder)")
        has_200hz = (self.path / "gaze_200hz.raw").is_file() and (self.path / "gaze_200hz.time").is_file()
        if not has_200hz and not any(self.path.glob("gaze ps*.raw")):
            raise FileNotFoundError(f"{self.path}: no 'gaze ps<N>.raw' nor 'gaze_200hz.raw' "
                                    "(is this a Neon native recording folder?)")
        _check_record_files(self.path)
        nr = _neon_recording_module()
        from pupil_labs.neon_recording.utils import find_sorted_multipart_files

        self.native = nr.open(self.path)
        self.parts = [g.stem[len("gaze "):] for g, _ in find_sorted_multipart_files(self.path, "gaze")]
        self.gaze_file = "gaze_200hz.raw" if has_200hz else "gaze ps<N>.raw"

        try:
            gaze_ts = self.native.gaze
        except self.native.SensorError as e:
            raise ValueError(f"{self.path}: Pupil Labs' reader cannot read the gaze: {e.__cause__ or e}") from e
        t_ns = np.asarray(gaze_ts.time, dtype=np.int64)
        check_sorted(f"{self.path}: gaze ({self.gaze_file})", t_ns.tolist())
        xy = np.asarray(gaze_ts.point)
        worn = self._worn(t_ns)
        gaze = [(ti * 1e-9, GazeSample(ti * 1e-9, x, y, c))
                for ti, (x, y), c in zip(t_ns.tolist(), xy.tolist(), worn.tolist())]
        self.n_gaze = len(gaze)

        eye: list[tuple[float, EyeEvent]] = []
        self.has_aperture = False
        if aperture:
            eyelid = self._optional("eyelid")
            if eyelid is not None:
                self.has_aperture = True
                et = np.asarray(eyelid.time, dtype=np.int64)
                check_sorted(f"{self.path}: eye_state", et.tolist())
                ap = (np.asarray(eyelid.aperture_left, dtype=np.float64)
                      + np.asarray(eyelid.aperture_right, dtype=np.float64)) / 2.0
                eye += [(ti * 1e-9, EyeEvent(ti * 1e-9, EyeEventKind.APERTURE, a))
                        for ti, a in zip(et.tolist(), ap.tolist()) if np.isfinite(a)]
        blinks = self._optional("blinks")
        self.blinks: list[tuple[float, float]] = []
        if blinks is not None:
            for s_ns, e_ns in zip(np.asarray(blinks.start_time).tolist(), np.asarray(blinks.stop_time).tolist()):
                self.blinks.append((s_ns * 1e-9, e_ns * 1e-9))
                eye.append((s_ns * 1e-9, EyeEvent(s_ns * 1e-9, EyeEventKind.BLINK_ONSET, 1.0)))
                eye.append((e_ns * 1e-9, EyeEvent(e_ns * 1e-9, EyeEventKind.BLINK_OFFSET, 1.0)))
        eye.sort(key=lambda r: r[0])

        self.fixations = self._fixations()
        self.saccades = self._saccades()
        ev = self._optional("events")
        self.events: list[tuple[float, str]] = (
            [] if ev is None else [(t * 1e-9, str(n)) for t, n in zip(np.asarray(ev.time).tolist(), ev.event)])

        self._videos: list[_PartVideo] = []
        self._frame_part = np.zeros(0, dtype=np.int64)
        self._frame_offset = np.zeros(1, dtype=np.int64)
        self.frame_timestamps: npt.NDArray[np.float64] = np.zeros(0, dtype=np.float64)
        self.frame_size: tuple[int, int] | None = None
        self._load_scene()
        frame_items: list[tuple[float, Callable[[], Frame]]] = []
        if frames:
            frame_items = [(t, self._loader(i)) for i, t in enumerate(self.frame_timestamps.tolist())]

        calib = self.path / "calibration.bin"
        self.camera: CameraIntrinsics | None = (
            read_neon_calibration(calib, self.frame_size or NEON_SCENE_SIZE) if calib.is_file() else None)
        if self.camera is None:
            log.warning("%s: no calibration.bin; NeonRecording.camera is None", self.path)

        items, ts = merge_streams([frame_items, gaze, eye])
        super().__init__(items, ts, speed=speed)

    def _optional(self, name: str) -> Any:
        """A stream of the native recording, or None when the recording lacks it."""
        try:
            return getattr(self.native, name)
        except self.native.SensorError as e:
            log.debug("%s: no %s stream (%s)", self.path, name, e.__cause__ or e)
            return None

    def _worn(self, gaze_ns: np.ndarray) -> np.ndarray:
        """Per gaze sample 1.0 when the glasses were worn, else 0.0 (1.0 without a worn stream)."""
        worn = self._optional("worn")
        if worn is None or len(worn) == 0:
            return np.ones(len(gaze_ns))
        if not np.array_equal(np.asarray(worn.time), gaze_ns):
            worn = worn.sample(gaze_ns, method="nearest")
        flags: npt.NDArray[np.float64] = (np.asarray(worn.worn) != 0).astype(np.float64)
        return flags

    def _fixations(self) -> list[NeonFixation]:
        fx = self._optional("fixations")
        if fx is None:
            return []
        d = fx.data
        cols = ("start_time", "stop_time", "mean_gaze_x", "mean_gaze_y", "start_gaze_x", "start_gaze_y",
                "stop_gaze_x", "stop_gaze_y")
        rows = zip(*(np.asarray(d[c]).tolist() for c in cols))
        return [NeonFixation(s * 1e-9, e * 1e-9, *rest) for s, e, *rest in rows]

    def _saccades(self) -> list[NeonSaccade]:
        sc = self._optional("saccades")
        if sc is None:
            return []
        d = sc.data
        cols = ("start_time", "stop_time", "start_gaze_x", "start_gaze_y", "stop_gaze_x", "stop_gaze_y",
                "amplitude_angle", "mean_velocity", "max_velocity")
        rows = zip(*(np.asarray(d[c]).tolist() for c in cols))
        return [NeonSaccade(s * 1e-9, e * 1e-9, *rest) for s, e, *rest in rows]

    def _load_scene(self) -> None:
        """Frame timestamps and the part layout of the scene video, as Pupil Labs' reader has them."""
        scene = self._optional("scene")
        if scene is None or len(scene) == 0:
            return
        readers = scene.data.multi_video_reader.readers  # one per part, in numeric part order
        counts = [len(r) for r in readers]
        if sum(counts) != len(scene):
            raise ValueError(f"{self.path}: scene video parts hold {sum(counts)} frames, "
                             f"their .time files {len(scene)} timestamps")
        t_ns = np.asarray(scene.time, dtype=np.int64)
        check_sorted(f"{self.path}: scene video timestamps", t_ns.tolist())
        self._videos = [_PartVideo(Path(str(r.source)), n) for r, n in zip(readers, counts)]
        self._frame_part = np.repeat(np.arange(len(counts)), counts)
        self._frame_offset = np.concatenate([[0], np.cumsum(counts)])
        self.frame_timestamps = t_ns.astype(np.float64) * 1e-9
        self.frame_size = (int(scene.width), int(scene.height))

    @property
    def n_frames(self) -> int:
        """Number of scene frames (0 without video)."""
        return len(self.frame_timestamps)

    def frame(self, index: int) -> Frame:
        """Scene frame ``index`` (0-based across all parts) with its own timestamp."""
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame {index} out of range: the recording has {self.n_frames} frames")
        k = int(self._frame_part[index])
        img = self._videos[k].image(index - int(self._frame_offset[k]))
        return Frame(float(self.frame_timestamps[index]), index, img)

    def _loader(self, index: int) -> Callable[[], Frame]:
        return lambda: self.frame(index)

    def close(self) -> None:
        """Stop the replay and release the video decoders (idempotent)."""
        super().close()
        for v in self._videos:
            v.release()
        self.native.close()


class _RealtimeGaze(Protocol):
    """What :class:`NeonRealtime` reads of a gaze datum of ``pupil_labs.realtime_api`` (untyped);
    ``worn`` and the eyelid apertures are read with ``getattr`` as not every device sends them."""

    timestamp_unix_seconds: float
    x: float
    y: float


class NeonRealtime(GazeSource):
    """Live Neon (or Pupil Invisible) over ``pupil-labs-realtime-api`` (install ``gazeintent[neon]``).

    Scene frames and gaze arrive matched from the Companion device; gaze is already in scene
    pixels. With a Neon that streams eye state, eyelid aperture (mean of both eyes, mm) becomes
    ``APERTURE`` events. ``address``/``port`` pick a device; without them the first device found
    on the network within ``discover_timeout`` seconds is used.
    """

    def __init__(self, address: str | None = None, port: int = 8080, discover_timeout: float = 10.0,
                 frames: bool = True, queue_size: int = 512) -> None:
        with needs("NeonRealtime"):
            from pupil_labs.realtime_api import simple  # noqa: PLC0415 (optional extra, imported lazily)
        if address is None:
            device = simple.discover_one_device(max_search_duration_seconds=discover_timeout)
            if device is None:
                raise ConnectionError(f"no Neon/Invisible device found on the network within {discover_timeout} s")
        else:
            device = simple.Device(address=address, port=port)
        self._device = device
        self._frames = frames
        self._queue: queue.Queue[Item] = queue.Queue(maxsize=queue_size)
        self._guard = OrderGuard("drop")
        self._drops = DropCounter(log)
        self._received = {"frame": 0, "gaze": 0, "eye": 0}
        self._closed = False
        self._state = "connected"
        self._index = 0
        self._has_aperture = False
        self._thread = threading.Thread(target=self._run, name="neon-realtime", daemon=True)
        self._thread.start()

    def _put(self, item: Item) -> None:
        if not self._guard.admit(item):
            self._drops.drop("out_of_order", f"{item_kind(item)} at {item.timestamp}")
            return
        try:
            self._queue.put_nowait(item)
            self._received[item_kind(item)] += 1
        except queue.Full:
            self._drops.drop("queue_full", "consumer too slow")

    def _gaze_items(self, gaze: _RealtimeGaze) -> None:
        ts = float(gaze.timestamp_unix_seconds)
        worn = bool(getattr(gaze, "worn", True))
        self._put(GazeSample(ts, float(gaze.x), float(gaze.y), 1.0 if worn else 0.0))
        left = getattr(gaze, "eyelid_aperture_left", None)
        right = getattr(gaze, "eyelid_aperture_right", None)
        if left is not None and right is not None:
            self._has_aperture = True
            self._put(EyeEvent(ts, EyeEventKind.APERTURE, (float(left) + float(right)) / 2.0))

    def _eye_events(self) -> None:
        """Neon's blink events (event_type 4) arrive once the blink is over; they become an
        onset/offset pair. When eyelid aperture is streamed it already carries the closure (and
        its 200 Hz timestamps are newer than a finished blink's onset), so blinks are skipped."""
        receive = getattr(self._device, "receive_eye_events", None)
        if receive is None or self._has_aperture:
            return
        try:
            ev = receive(timeout_seconds=0.0)
        except TimeoutError:
            return
        if ev is None or getattr(ev, "event_type", None) != NEON_BLINK_EVENT:
            return
        start, end = getattr(ev, "start_time_ns", None), getattr(ev, "end_time_ns", None)
        if start is None or end is None:
            return
        self._put(EyeEvent(start * 1e-9, EyeEventKind.BLINK_ONSET, 1.0))
        self._put(EyeEvent(end * 1e-9, EyeEventKind.BLINK_OFFSET, 1.0))

    def _run(self) -> None:
        # The realtime API's gaze types (one class per stream layout) are read by field through
        # _gaze_items, whichever layout arrives: typed as Any here.
        gaze: Any
        while not self._closed:
            try:
                if self._frames:
                    matched = self._device.receive_matched_scene_video_frame_and_gaze(timeout_seconds=0.5)
                    if matched is None:
                        continue
                    frame, gaze = matched.frame, matched.gaze
                    self._put(Frame(float(frame.timestamp_unix_seconds), self._index, frame.bgr_pixels))
                    self._index += 1
                else:
                    gaze = self._device.receive_gaze_datum(timeout_seconds=0.5)
                    if gaze is None:
                        continue
                self._gaze_items(gaze)
                self._eye_events()
            except TimeoutError:
                continue
            except Exception as e:  # a dropped Companion connection must not kill the caller
                self._state = "reconnecting"
                self._drops.drop("device_error", repr(e))
                time.sleep(0.5)
            else:
                self._state = "connected"

    def read(self, timeout: float | None = None) -> Item | None:
        """Next item or ``None`` after ``timeout`` seconds."""
        if self._closed:
            raise EndOfStream("source closed")
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def close(self) -> None:
        """Stop receiving and close the device connection."""
        if self._closed:
            return
        self._closed = True
        self._thread.join(timeout=2.0)
        try:
            self._device.close()
        except Exception:  # closing a dead connection
            pass

    @property
    def status(self) -> SourceStatus:
        """Connection state, item counts, drops."""
        return SourceStatus(state="closed" if self._closed else self._state, connected=self._state == "connected",
                            received=dict(self._received), dropped=self._drops.snapshot())
