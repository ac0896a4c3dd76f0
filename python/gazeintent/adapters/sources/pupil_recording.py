"""Replay a Pupil Player export (Raw Data Exporter output) as a :class:`GazeSource`.

An export folder holds ``gaze_positions.csv`` (required) and optionally ``blinks.csv``,
``fixations.csv``, ``world_timestamps.npy`` with ``world.mp4`` (the World Video Exporter's
output, or the recording's own world video one level up). Gaze ``norm_pos`` (origin
bottom-left) becomes frame pixels (origin top-left) with the world frame size: taken from the
video when there is one, else from ``frame_size`` (Pupil Core's default world camera mode,
1280×720, unless told otherwise).
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gazeintent.adapters.sources.base import ReplaySource, check_sorted, merge_streams
from gazeintent.adapters.sources.coords import check_frame_size, norm_to_pixel
from gazeintent.method.types import EyeEvent, EyeEventKind, Frame, GazeSample

if TYPE_CHECKING:
    import cv2

__all__ = ["PupilRecording", "PupilGazeRow", "PupilBlink", "PupilFixation", "read_gaze_positions",
           "read_blinks", "read_fixations"]

VIDEO_NAMES = ("world.mp4", "world.mjpeg", "world.avi", "world.mkv")


@dataclass(frozen=True, slots=True)
class PupilGazeRow:
    """One row of ``gaze_positions.csv`` (the columns gazeintent uses)."""

    timestamp: float
    world_index: int
    confidence: float
    norm_x: float
    norm_y: float


@dataclass(frozen=True, slots=True)
class PupilBlink:
    """One row of ``blinks.csv``."""

    start: float
    end: float
    confidence: float


@dataclass(frozen=True, slots=True)
class PupilFixation:
    """One row of ``fixations.csv`` (duration in ms, dispersion in degrees, like Pupil)."""

    start: float
    duration_ms: float
    norm_x: float
    norm_y: float
    dispersion_deg: float
    confidence: float


def _rows(path: Path, required: tuple[str, ...]) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in required if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: missing column(s) {missing}; found {reader.fieldnames}")
        return list(reader)


def _float(path: Path, row: int, col: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{path}: row {row + 1}, column {col!r}: not a number: {text!r}") from None


def read_gaze_positions(path: Path) -> list[PupilGazeRow]:
    """Parse ``gaze_positions.csv``; raises ``ValueError`` on missing columns, bad numbers, disorder."""
    cols = ("gaze_timestamp", "world_index", "confidence", "norm_pos_x", "norm_pos_y")
    out = [
        PupilGazeRow(
            _float(path, i, "gaze_timestamp", r["gaze_timestamp"]),
            int(_float(path, i, "world_index", r["world_index"])),
            _float(path, i, "confidence", r["confidence"]),
            _float(path, i, "norm_pos_x", r["norm_pos_x"]),
            _float(path, i, "norm_pos_y", r["norm_pos_y"]),
        )
        for i, r in enumerate(_rows(path, cols))
    ]
    check_sorted(str(path), [g.timestamp for g in out])
    return out


def read_blinks(path: Path) -> list[PupilBlink]:
    """Parse ``blinks.csv`` (start/end timestamps, confidence), checked for order and end ≥ start."""
    cols = ("start_timestamp", "end_timestamp", "confidence")
    out = []
    for i, r in enumerate(_rows(path, cols)):
        b = PupilBlink(_float(path, i, "start_timestamp", r["start_timestamp"]),
                       _float(path, i, "end_timestamp", r["end_timestamp"]),
                       _float(path, i, "confidence", r["confidence"]))
        if b.end < b.start:
            raise ValueError(f"{path}: row {i + 1}: blink ends ({b.end}) before it starts ({b.start})")
        out.append(b)
    check_sorted(str(path), [b.start for b in out])
    return out


def read_fixations(path: Path) -> list[PupilFixation]:
    """Parse ``fixations.csv`` (Pupil's dispersion-duration detector output)."""
    cols = ("start_timestamp", "duration", "norm_pos_x", "norm_pos_y", "dispersion", "confidence")
    return [
        PupilFixation(*(_float(path, i, c, r[c]) for c in cols))
        for i, r in enumerate(_rows(path, cols))
    ]


class PupilRecording(ReplaySource):
    """A Pupil Player export replayed through the :class:`~gazeintent.adapters.sources.base.GazeSource` interface.

    Parameters
    ----------
    export_dir:
        Folder containing ``gaze_positions.csv`` (e.g. ``<recording>/exports/000``).
    frame_size:
        World image (width, height) for norm→pixel conversion when there is no world video.
    speed:
        1.0 replays at recorded speed, 2.0 twice as fast, ``None`` as fast as it is read.
    min_confidence:
        If set, gaze rows below it are left out (Pupil advises 0.6).
    """

    def __init__(
        self,
        export_dir: str | Path,
        frame_size: tuple[int, int] = (1280, 720),
        speed: float | None = 1.0,
        min_confidence: float | None = None,
    ) -> None:
        self.path = Path(export_dir)
        gaze_csv = self.path / "gaze_positions.csv"
        if not gaze_csv.is_file():
            raise FileNotFoundError(f"{self.path}: no gaze_positions.csv (is this a Pupil Player export folder?)")
        if min_confidence is not None and not 0.0 <= min_confidence <= 1.0:
            raise ValueError(f"min_confidence must be in [0, 1], got {min_confidence!r}")
        self.gaze_rows = read_gaze_positions(gaze_csv)
        self.blinks = read_blinks(self.path / "blinks.csv") if (self.path / "blinks.csv").is_file() else []
        self.fixations = (read_fixations(self.path / "fixations.csv")
                          if (self.path / "fixations.csv").is_file() else [])
        self.video_path, self.world_timestamps = self._find_video()
        self.frame_size = check_frame_size(frame_size)
        if self.video_path is not None:
            self.frame_size = _video_size(self.video_path)
        w, h = self.frame_size

        gaze = [
            (g.timestamp, GazeSample(g.timestamp, *norm_to_pixel(g.norm_x, g.norm_y, w, h), g.confidence))
            for g in self.gaze_rows
            if min_confidence is None or g.confidence >= min_confidence
        ]
        eye: list[tuple[float, EyeEvent]] = []
        for b in self.blinks:
            eye.append((b.start, EyeEvent(b.start, EyeEventKind.BLINK_ONSET, b.confidence)))
            eye.append((b.end, EyeEvent(b.end, EyeEventKind.BLINK_OFFSET, b.confidence)))
        eye.sort(key=lambda r: r[0])
        frames: list[tuple[float, Callable[[], Frame]]] = []
        if self.video_path is not None and self.world_timestamps is not None:
            reader = _SequentialVideo(self.video_path)
            frames = [(float(t), reader.loader(i, float(t))) for i, t in enumerate(self.world_timestamps)]
        items, ts = merge_streams([frames, gaze, eye])
        super().__init__(items, ts, speed=speed)

    @property
    def has_video(self) -> bool:
        """Whether world frames are part of the replay."""
        return self.video_path is not None and self.world_timestamps is not None

    def _find_video(self) -> tuple[Path | None, np.ndarray | None]:
        for folder in (self.path, self.path.parent, self.path.parent.parent):
            ts_file = folder / "world_timestamps.npy"
            for name in VIDEO_NAMES:
                if (folder / name).is_file() and ts_file.is_file():
                    ts = np.load(ts_file).astype(np.float64).ravel()
                    check_sorted(str(ts_file), ts.tolist())
                    return folder / name, ts
        return None, None


def _video_size(path: Path) -> tuple[int, int]:
    import cv2

    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise ValueError(f"{path}: OpenCV cannot open this video")
        return int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    finally:
        cap.release()


class _SequentialVideo:
    """Decodes a video front to back on demand; frame i is decoded when its loader is called.

    Replay reads frames in order, so one sequential ``VideoCapture`` suffices (seeking in
    H.264 is slow and inexact). A loader called out of order reopens the video.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._cap: cv2.VideoCapture | None = None
        self._next = 0

    def loader(self, index: int, timestamp: float) -> Callable[[], Frame]:
        """A zero-argument callable decoding frame ``index`` when called."""
        return lambda: Frame(timestamp, index, self._decode(index))

    def _decode(self, index: int) -> np.ndarray:
        import cv2

        if self._cap is None or index < self._next:
            self._cap = cv2.VideoCapture(str(self.path))
            self._next = 0
        while self._next <= index:
            ok, image = self._cap.read()
            if not ok:
                raise ValueError(f"{self.path}: video ends before frame {index} (world_timestamps has more entries)")
            self._next += 1
        return image
