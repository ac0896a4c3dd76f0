"""The two real recordings with scene video, their hand-made ground truth, and the scoring rules.

Clips (third-party data in ``../shared/data``, never in the repository; see each README.txt):

* ``neon_scene_phone_clip`` — Pupil Labs Neon, 1600×1200 scene video (144 frames), 200 Hz gaze in
  scene pixels; the wearer looks at a phone held in the hand, up at the trees, and back.
* ``gazeclassify_pupil_invisible`` — Pupil Invisible, 1088×1080 world video (58 frames) exported by
  Pupil Player with the gaze overlay **burned in**, ~77 Hz gaze as ``norm_pos`` (origin
  bottom-left); the wearer watches five people on a monitor.

Ground truth committed under ``tests/data/`` (each file's ``#`` header says how it was made):

* ``labels_<clip>.csv`` — per gaze sample, the object looked at: ``"cell phone"`` /
  ``"person_1"``…``"person_5"`` (numbered left to right by screen position in frame 0), the
  string :data:`NOTHING` (``"none"``: trees, wall, monitor background), or empty = unlabelled
  (saccades between objects and samples a human could not decide).
* ``boxes_hand_<clip>.csv`` — hand-drawn boxes on keyframes, linearly interpolated in between.

:func:`load_clip` returns a :class:`RealClip`: frames decoded on demand (small LRU cache), frame
and gaze times in seconds relative to the first video frame, :class:`~gazeintent.method.types.GazeSample`
in frame pixels, per-sample labels (None = unlabelled), per-frame boxes as
:class:`~gazeintent.method.types.Detection` keyed by a stable object name, and the scene camera's
intrinsics. The scoring functions at the bottom (:func:`accuracy`, :func:`cohen_kappa`,
:func:`flips_per_second`, :func:`time_to_correct`) are pure functions of per-sample arrays;
:func:`offset_gaze` injects a constant calibration error in degrees.

The labels follow the *recorded* gaze as a person judges it on the frames; they cannot know a
calibration error. With the hand boxes and no offset, "gaze inside the box" agrees with them on
100 % (Neon) and 98.9 % (PI) of the labelled samples, so a fair comparison also scores every
method on :func:`offset_gaze`-shifted gaze (e.g. 3° right: the in-box rule drops to 93 % / 16 %).

Camera intrinsics: Neon — read from the recording's ``raw/calibration.bin`` (its CRC is checked).
Pupil Invisible — the recording carries none, so :data:`PI_WORLD_1088x1080` is Pupil Player's
built-in default for the "PI world v1" camera at (1088, 1080) (``default_intrinsics`` in
``pupil_src/shared_modules/camera_models.py`` of pupil-labs/pupil; radial model, 8 OpenCV
rational coefficients). Every PI unit differs a little; the angles derived from it are nominal.
"""

from __future__ import annotations

import csv
import math
import os
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from gazeintent.adapters.sources.neon import read_neon_calibration  # one parser, shared with NeonRecording
from gazeintent.apps import data_paths
from gazeintent.method.camera import CameraIntrinsics, PI_WORLD_1088x1080
from gazeintent.method.types import Detection, GazeSample

if TYPE_CHECKING:
    import cv2

__all__ = [
    "CLIPS",
    "NEON_CLIP",
    "PI_CLIP",
    "NOTHING",
    "COCO_CLASS",
    "PI_WORLD_1088x1080",
    "PI_OVERLAY_RADIUS_PX",
    "RealClip",
    "Look",
    "LookLatency",
    "load_clip",
    "read_neon_calibration",
    "read_labels",
    "read_hand_boxes",
    "mask_radius_px",
    "mask_gaze_overlay",
    "overlay_mask",
    "fill_smooth",
    "gaze_velocity_deg_s",
    "saccade_mask",
    "offset_gaze",
    "labelled_mask",
    "accuracy",
    "cohen_kappa",
    "wrong_object_rate",
    "looks",
    "flips_per_second",
    "time_to_correct",
]

NEON_CLIP = "neon_scene_phone_clip"
PI_CLIP = "gazeclassify_pupil_invisible"
CLIPS = (NEON_CLIP, PI_CLIP)
NOTHING = "none"
# COCO class of each labelled object (what a COCO detector would call it).
COCO_CLASS = {"cell phone": "cell phone", **{f"person_{k}": "person" for k in range(1, 10)}}
_COCO_ID = {"person": 0, "cell phone": 67}

REPO_TESTS_DATA = Path(__file__).resolve().parents[3] / "tests" / "data"

_NEON_VIDEO = "raw/Neon Scene Camera v1 ps1.mp4"
_PI_FIRST_WORLD_INDEX = 1910  # world.mp4 frame 0 is frame 1910 of the original recording (README)

# The Pupil Player export burns into every PI frame, at the gaze of that frame: a semi-transparent
# green disc (radius ≈ 19 px) and, during a fixation, a yellow ring (radii ≈ 23–27 px) centred on
# the fixation's centroid, which lies up to ~10 px from the frame's samples (measured: yellow
# pixels sit ≤ 39 px from the nearest sample of their frame in all 58 frames). 40 px covers both.
PI_OVERLAY_RADIUS_PX = 40
# …plus the fixation id in blue digits to the right of the ring: measured at x ∈ [+25, +80],
# y ∈ [−18, +8] px from the gaze point; this box (x0, y0, x1, y1) is painted out with it.
PI_OVERLAY_TEXT_BOX = (20, -24, 92, 14)


# --------------------------------------------------------------------------------------------
# locating and reading the data


def _data_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def read_labels(path: str | os.PathLike[str]) -> tuple[list[str], list[str | None], list[str]]:
    """A ``labels_*.csv`` file → (timestamp strings, labels with None for unlabelled, notes).

    The first column is the sample's timestamp exactly as in the recording's gaze file
    (``timestamp_ns`` for Neon, ``gaze_timestamp`` for Pupil), so samples match by string.
    """
    rows = _data_rows(Path(path))
    if not rows:
        raise ValueError(f"{path}: no rows")
    key = next(iter(rows[0]))
    stamps = [r[key] for r in rows]
    labels = [(r["label"] or None) for r in rows]
    notes = [r.get("note", "") or "" for r in rows]
    return stamps, labels, notes


def read_hand_boxes(path: str | os.PathLike[str]) -> dict[int, dict[str, tuple[float, float, float, float]]]:
    """A ``boxes_hand_*.csv`` file → {frame index: {object name: (x0, y0, x1, y1)}}."""
    out: dict[int, dict[str, tuple[float, float, float, float]]] = {}
    for r in _data_rows(Path(path)):
        box = (float(r["x0"]), float(r["y0"]), float(r["x1"]), float(r["y1"]))
        out.setdefault(int(r["frame_index"]), {})[r["object"]] = box
    return out


# --------------------------------------------------------------------------------------------
# the clip


@dataclass(eq=False)
class RealClip:
    """One real recording with its ground truth. Times are seconds after the first video frame.

    ``samples[i]`` is a gaze sample in frame pixels; ``sample_frame[i]`` the last video frame shown
    at or before it (what a live system would have); ``labels[i]`` the object looked at, or
    :data:`NOTHING`, or None (unlabelled). ``boxes[f]`` maps each hand-boxed object's stable name
    to its :class:`Detection` in frame ``f`` (``label`` = COCO class, ``track_id`` =
    ``object_ids[name]``). Frames are decoded on demand by :meth:`frame` (an LRU cache of
    ``cache_size`` frames), or all at load with ``load_clip(..., preload=True)``.
    """

    name: str
    path: Path
    video: Path
    frame_timestamps: np.ndarray
    samples: list[GazeSample]
    sample_frame: np.ndarray
    labels: list[str | None]
    label_notes: list[str]
    boxes: list[dict[str, Detection]]
    object_ids: dict[str, int]
    camera: CameraIntrinsics
    time_origin: float
    overlay_frame: np.ndarray
    cache_size: int = 8
    _cache: OrderedDict[int, np.ndarray] = field(default_factory=OrderedDict, repr=False)
    _cap: cv2.VideoCapture | None = field(default=None, repr=False)
    _next: int = field(default=0, repr=False)

    @property
    def n_frames(self) -> int:
        """Number of video frames."""
        return int(len(self.frame_timestamps))

    @property
    def times(self) -> np.ndarray:
        """Sample timestamps (s), shape (N,)."""
        return np.array([s.timestamp for s in self.samples])

    @property
    def xy(self) -> np.ndarray:
        """Sample positions in frame pixels, shape (N, 2)."""
        return np.array([(s.x, s.y) for s in self.samples], dtype=np.float64).reshape(-1, 2)

    def label_array(self) -> np.ndarray:
        """The labels as a numpy object array (None = unlabelled)."""
        return np.array(self.labels, dtype=object)

    def samples_of_frame(self, index: int) -> list[int]:
        """Indices of the samples whose last shown frame is ``index``."""
        return [int(i) for i in np.flatnonzero(self.sample_frame == index)]

    def frame(self, index: int) -> np.ndarray:
        """Frame ``index`` as BGR uint8 (H×W×3), decoded on demand; do not modify it in place."""
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame {index} out of range 0..{self.n_frames - 1}")
        if index in self._cache:
            self._cache.move_to_end(index)
            return self._cache[index]
        import cv2

        # Sequential reads are the common case (a replay); seeking only when going back or far.
        if self._cap is None or index < self._next or index > self._next + 30:
            if self._cap is not None:
                self._cap.release()
            cap = cv2.VideoCapture(str(self.video))
            if not cap.isOpened():
                raise OSError(f"cannot open {self.video}")
            if index:
                cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            self._cap, self._next = cap, index
        img = None
        while self._next <= index:
            ok, img = self._cap.read()
            if not ok:
                raise OSError(f"{self.video}: could not decode frame {self._next}")
            self._next += 1
            self._remember(self._next - 1, img)
        assert img is not None
        return img

    def _remember(self, index: int, img: np.ndarray) -> None:
        self._cache[index] = img
        self._cache.move_to_end(index)
        while len(self._cache) > max(self.cache_size, 1):
            self._cache.popitem(last=False)

    def frames(self) -> Iterator[np.ndarray]:
        """All frames in order (decoded one by one)."""
        for i in range(self.n_frames):
            yield self.frame(i)

    def preload(self) -> None:
        """Decode every frame now and keep them all (the cache grows to the clip's length)."""
        self.cache_size = max(self.cache_size, self.n_frames)
        for _ in self.frames():
            pass

    def close(self) -> None:
        """Release the video decoder (the cache stays)."""
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def overlay_points(self, index: int, previous: int = 1) -> np.ndarray:
        """Where the video's burned-in gaze overlay is drawn in frame ``index`` (N×2 pixels):
        the samples Pupil Player assigned (nearest frame in time) to that frame and to the
        ``previous`` frames before it — a fixation's ring stays on screen for a frame or two
        after the gaze has moved on. Empty for clips without an overlay."""
        if mask_radius_px(self.name) == 0:
            return np.zeros((0, 2))
        sel = (self.overlay_frame <= index) & (self.overlay_frame >= index - previous)
        return self.xy[sel]

    def masked_frame(self, index: int) -> np.ndarray:
        """Frame ``index`` with the burned-in gaze overlay painted out (:func:`mask_gaze_overlay`);
        the plain frame for clips without one."""
        img = self.frame(index)
        r = mask_radius_px(self.name)
        if r == 0:
            return img
        return mask_gaze_overlay(img, self.overlay_points(index), radius_px=r)


def _detection(name: str, box: tuple[float, float, float, float], track_id: int) -> Detection:
    cls = COCO_CLASS.get(name, name)
    return Detection(*box, label=cls, score=1.0, class_id=_COCO_ID.get(cls, -1), track_id=track_id)


def _attach_truth(
    name: str, stamps: Sequence[str], n_frames: int, labels_dir: Path
) -> tuple[list[str | None], list[str], list[dict[str, Detection]], dict[str, int]]:
    lab_stamps, labels, notes = read_labels(labels_dir / f"labels_{name}.csv")
    if list(lab_stamps) != list(stamps):
        raise ValueError(f"labels_{name}.csv does not list the recording's gaze samples one to one")
    raw = read_hand_boxes(labels_dir / f"boxes_hand_{name}.csv")
    names = sorted({o for per in raw.values() for o in per})
    ids = {o: k + 1 for k, o in enumerate(names)}
    boxes = [{o: _detection(o, b, ids[o]) for o, b in sorted(raw.get(f, {}).items())} for f in range(n_frames)]
    return labels, notes, boxes, ids


def _load_neon(d: Path, labels_dir: Path) -> RealClip:
    with (d / "scene_frame_timestamps.csv").open() as fh:
        ft_ns = np.array([int(r["timestamp_ns"]) for r in csv.DictReader(fh)], dtype=np.int64)
    rows = _data_rows(d / "gaze.csv")
    t_ns = np.array([int(r["timestamp_ns"]) for r in rows], dtype=np.int64)
    t0 = int(ft_ns[0])
    samples = [
        GazeSample(
            (int(r["timestamp_ns"]) - t0) * 1e-9,
            float(r["gaze_x_px"]),
            float(r["gaze_y_px"]),
            1.0 if int(r["worn"]) == 255 else 0.0,
        )
        for r in rows
    ]
    frame_of = np.clip(np.searchsorted(ft_ns, t_ns, side="right") - 1, 0, len(ft_ns) - 1)
    labels, notes, boxes, ids = _attach_truth(NEON_CLIP, [r["timestamp_ns"] for r in rows], len(ft_ns), labels_dir)
    return RealClip(
        name=NEON_CLIP,
        path=d,
        video=d / _NEON_VIDEO,
        frame_timestamps=(ft_ns - t0) * 1e-9,
        samples=samples,
        sample_frame=frame_of,
        labels=labels,
        label_notes=notes,
        boxes=boxes,
        object_ids=ids,
        camera=read_neon_calibration(d / "raw" / "calibration.bin"),
        time_origin=t0 * 1e-9,
        overlay_frame=frame_of.copy(),
    )


def _load_pi(d: Path, labels_dir: Path) -> RealClip:
    with (d / "world_timestamps.csv").open() as fh:
        next(fh)  # "# timestamps [seconds],pts"
        wt = np.array([float(line.split(",")[0]) for line in fh if line.strip()])
    rows = _data_rows(d / "gaze_positions.csv")
    cam = PI_WORLD_1088x1080
    t0 = float(wt[0])
    samples = []
    for r in rows:
        x, y = cam.normalized_to_pixels(float(r["norm_pos_x"]), float(r["norm_pos_y"]))
        samples.append(GazeSample(float(r["gaze_timestamp"]) - t0, float(x[0]), float(y[0]), float(r["confidence"])))
    t = np.array([float(r["gaze_timestamp"]) for r in rows])
    frame_of = np.clip(np.searchsorted(wt, t, side="right") - 1, 0, len(wt) - 1)
    # Pupil's world_index: the frame nearest in time, where Player drew the sample's overlay.
    overlay = np.array([int(r["world_index"]) - _PI_FIRST_WORLD_INDEX for r in rows])
    labels, notes, boxes, ids = _attach_truth(PI_CLIP, [r["gaze_timestamp"] for r in rows], len(wt), labels_dir)
    return RealClip(
        name=PI_CLIP,
        path=d,
        video=d / "world.mp4",
        frame_timestamps=wt - t0,
        samples=samples,
        sample_frame=frame_of,
        labels=labels,
        label_notes=notes,
        boxes=boxes,
        object_ids=ids,
        camera=cam,
        time_origin=t0,
        overlay_frame=overlay,
    )


def load_clip(
    name: str,
    data_dir: str | os.PathLike[str] | None = None,
    *,
    preload: bool = False,
    cache_size: int = 8,
    labels_dir: str | os.PathLike[str] | None = None,
) -> RealClip:
    """Load ``name`` (one of :data:`CLIPS`) from ``data_dir`` (see :func:`gazeintent.apps.data_paths.data_dir`) with
    its ground truth from ``labels_dir`` (default: the repository's ``tests/data``).

    ``preload=True`` decodes every frame at once (Neon: 144 × 1600×1200×3 ≈ 830 MB); otherwise
    frames are decoded on demand with an LRU cache of ``cache_size`` frames. Raises
    FileNotFoundError when the data folder or the clip is missing, ValueError for an unknown name.
    """
    if name not in CLIPS:
        raise ValueError(f"unknown clip {name!r}; known: {', '.join(CLIPS)}")
    root = data_paths.data_dir(data_dir)
    d = root / name
    if not d.is_dir():
        raise FileNotFoundError(f"{d} does not exist (set ${data_paths.DATA_ENV} to the folder holding {name}/)")
    ldir = Path(labels_dir) if labels_dir is not None else REPO_TESTS_DATA
    clip = _load_neon(d, ldir) if name == NEON_CLIP else _load_pi(d, ldir)
    clip.cache_size = cache_size
    if preload:
        clip.preload()
    return clip


# --------------------------------------------------------------------------------------------
# the burned-in overlay


def mask_radius_px(name: str) -> int:
    """Radius (px) of the disc around each gaze point that hides the clip's burned-in overlay:
    :data:`PI_OVERLAY_RADIUS_PX` for the Pupil Invisible export, 0 for the raw Neon video."""
    return PI_OVERLAY_RADIUS_PX if name == PI_CLIP else 0


def fill_smooth(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A copy of ``image`` whose pixels where ``mask`` ≠ 0 are replaced by a smooth membrane
    through the surrounding colours (push–pull: mask-weighted Gaussian pyramid down until the
    hole is covered, then back up, keeping every known pixel exactly).

    Unlike ``cv2.inpaint``, whose Telea and Navier–Stokes fills streak radially across a hole
    this size (40 px), the fill has no edges or texture of its own, so a saliency map sees no
    structure there; it does see the hole's average colour against its surroundings.
    """
    import cv2

    known = (np.asarray(mask) == 0).astype(np.float32)
    if known.all():
        return image.copy()
    if not known.any():
        raise ValueError("mask covers the whole image: nothing to fill from")
    img = image.astype(np.float32)
    levels = [(img * known[..., None], known)]
    while (levels[-1][1] < 1e-4).any() and min(levels[-1][1].shape) > 2:
        a, w = levels[-1]
        levels.append((cv2.pyrDown(a).reshape(-1, (a.shape[1] + 1) // 2, 3), cv2.pyrDown(w)))
    a, w = levels[-1]
    est = a / np.maximum(w, 1e-6)[..., None]
    for a, w in reversed(levels[:-1]):
        up = cv2.pyrUp(est, dstsize=(a.shape[1], a.shape[0])).reshape(a.shape)
        wc = np.clip(w, 0.0, 1.0)[..., None]
        est = wc * (a / np.maximum(w, 1e-6)[..., None]) + (1.0 - wc) * up
    out = image.copy()
    hole = known == 0
    out[hole] = np.clip(np.rint(est[hole]), 0, 255).astype(image.dtype)
    return out


def overlay_mask(
    shape: tuple[int, ...],
    points: np.ndarray | Sequence[tuple[float, float]],
    radius_px: int = PI_OVERLAY_RADIUS_PX,
    text_box: tuple[int, int, int, int] | None = PI_OVERLAY_TEXT_BOX,
) -> np.ndarray:
    """uint8 mask (255 = overlay) of discs of ``radius_px`` around ``points`` plus the
    fixation-id box ``text_box`` (x0, y0, x1, y1 relative to each point)."""
    import cv2

    mask = np.zeros(shape[:2], np.uint8)
    for x, y in np.asarray(points, dtype=np.float64).reshape(-1, 2):
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        cv2.circle(mask, (int(round(x)), int(round(y))), int(radius_px), 255, -1)
        if text_box is not None:
            x0, y0, x1, y1 = text_box
            cv2.rectangle(mask, (int(x + x0), int(y + y0)), (int(x + x1), int(y + y1)), 255, -1)
    return mask


def mask_gaze_overlay(
    image: np.ndarray,
    points: np.ndarray | Sequence[tuple[float, float]],
    radius_px: int = PI_OVERLAY_RADIUS_PX,
    text_box: tuple[int, int, int, int] | None = PI_OVERLAY_TEXT_BOX,
) -> np.ndarray:
    """A copy of ``image`` with the burned-in gaze overlay around ``points`` painted out: the
    :func:`overlay_mask` region is filled by :func:`fill_smooth`. What remains is a smooth blob
    of the surrounding colours where the person looked — no ring, but no real texture either,
    so saliency right at the gaze point is still not what the unmarked scene would give."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0 or radius_px <= 0:
        return image.copy()
    return fill_smooth(image, overlay_mask(image.shape, pts, radius_px, text_box))


# --------------------------------------------------------------------------------------------
# gaze geometry


def _arrays(samples: Sequence[GazeSample]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.array([s.timestamp for s in samples], dtype=np.float64)
    x = np.array([s.x for s in samples], dtype=np.float64)
    y = np.array([s.y for s in samples], dtype=np.float64)
    return t, x, y


def gaze_velocity_deg_s(samples: Sequence[GazeSample], camera: CameraIntrinsics, half_window_s: float = 0.01) -> np.ndarray:
    """Angular gaze speed (deg/s) per sample: the visual angle between the samples ``h`` before
    and ``h`` after it divided by their time apart, ``h = max(1, round(half_window_s / median
    spacing))`` samples (clamped at the ends). The central difference over ~20 ms smooths the
    sample-to-sample noise of head-mounted trackers (±30–60 deg/s at 200 Hz) below saccade speeds."""
    t, x, y = _arrays(samples)
    n = len(t)
    if n < 2:
        return np.zeros(n)
    dt = float(np.median(np.diff(t)))
    h = max(1, int(round(half_window_s / dt))) if dt > 0 else 1
    idx = np.arange(n)
    a = np.clip(idx - h, 0, n - 1)
    c = np.clip(idx + h, 0, n - 1)
    rays = camera.pixel_to_ray(x, y)
    cos = np.clip(np.sum(rays[a] * rays[c], axis=1), -1.0, 1.0)
    span = t[c] - t[a]
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.degrees(np.arccos(cos)) / span
    return np.where(span > 0, v, 0.0)


def saccade_mask(
    samples: Sequence[GazeSample],
    camera: CameraIntrinsics,
    threshold_deg_s: float = 60.0,
    half_window_s: float = 0.01,
    dilate: int = 1,
) -> np.ndarray:
    """Boolean mask of samples in a saccade: :func:`gaze_velocity_deg_s` above
    ``threshold_deg_s``, widened by ``dilate`` samples on each side (the on- and offset of a
    saccade are slower than its peak). The rule the label files use to leave transitions out."""
    v = gaze_velocity_deg_s(samples, camera, half_window_s)
    m = v > threshold_deg_s
    out = m.copy()
    for k in range(1, dilate + 1):
        out[:-k] |= m[k:]
        out[k:] |= m[:-k]
    return out


def offset_gaze(samples: Sequence[GazeSample], dx_deg: float, dy_deg: float, camera: CameraIntrinsics) -> list[GazeSample]:
    """The samples with a constant calibration error injected: every gaze ray is turned by
    ``dy_deg`` about the camera's x axis (positive = down in the image) and then by ``dx_deg``
    about its y axis (positive = right), and projected back through the lens model. Near the
    image centre that moves a point by ≈ fx·tan(dx) right and fy·tan(dy) down; towards the edges
    the distortion makes the pixel shift differ, as a real angular error does. Times and
    confidences are kept; points may leave the image (not clipped)."""
    if not samples:
        return []
    t, x, y = _arrays(samples)
    rays = camera.pixel_to_ray(x, y)
    ax, ay = math.radians(dx_deg), math.radians(dy_deg)
    # pitch: z → (0, sin, cos), i.e. towards +y (down); then yaw: z → (sin, 0, cos), towards +x.
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(ay), math.sin(ay)], [0.0, -math.sin(ay), math.cos(ay)]])
    ry = np.array([[math.cos(ax), 0.0, math.sin(ax)], [0.0, 1.0, 0.0], [-math.sin(ax), 0.0, math.cos(ax)]])
    turned = rays @ (ry @ rx).T
    z = turned[:, 2]
    if np.any(z <= 1e-9):
        raise ValueError("offset turns some gaze rays behind the camera")
    xd, yd = camera.distort_normalized(turned[:, 0] / z, turned[:, 1] / z)
    px = camera.fx * xd + camera.cx
    py = camera.fy * yd + camera.cy
    return [GazeSample(s.timestamp, float(u), float(v), s.confidence) for s, u, v in zip(samples, px, py)]


# --------------------------------------------------------------------------------------------
# scoring (pure functions of per-sample arrays)


def _norm_pred(pred: Sequence[str | None]) -> list[str]:
    return [NOTHING if p is None else str(p) for p in pred]


def labelled_mask(truth: Sequence[str | None]) -> np.ndarray:
    """True where the ground truth has a label (not None)."""
    return np.array([t is not None for t in truth], dtype=bool)


def _pairs(truth: Sequence[str | None], pred: Sequence[str | None]) -> tuple[list[str], list[str]]:
    if len(truth) != len(pred):
        raise ValueError(f"truth and pred differ in length: {len(truth)} vs {len(pred)}")
    p = _norm_pred(pred)
    keep = [i for i, t in enumerate(truth) if t is not None]
    return [str(truth[i]) for i in keep], [p[i] for i in keep]


def accuracy(truth: Sequence[str | None], pred: Sequence[str | None]) -> float:
    """Fraction of labelled samples (truth not None) where ``pred`` equals the label; a None in
    ``pred`` means "nothing" (:data:`NOTHING`). NaN when no sample is labelled."""
    from sklearn.metrics import accuracy_score

    t, p = _pairs(truth, pred)
    return float(accuracy_score(t, p)) if t else math.nan


def cohen_kappa(truth: Sequence[str | None], pred: Sequence[str | None]) -> float:
    """Cohen's κ between truth and ``pred`` over the labelled samples (sklearn's
    ``cohen_kappa_score``; pred None = :data:`NOTHING`). κ is undefined (NaN) when truth and
    prediction each use one and the same single class, and for no labelled samples."""
    from sklearn.metrics import cohen_kappa_score

    t, p = _pairs(truth, pred)
    if not t or len(set(t) | set(p)) < 2:
        return math.nan
    return float(cohen_kappa_score(t, p))


def wrong_object_rate(truth: Sequence[str | None], pred: Sequence[str | None]) -> float:
    """Fraction of labelled samples decided as an object that is not the labelled one: another
    object while the wearer looks at one, or any object while the label is :data:`NOTHING`.
    A miss (``pred`` None or :data:`NOTHING`) does not count. For a robot this is the costly
    error: a closure then selects the wrong object, where a miss only selects nothing. NaN when
    no sample is labelled."""
    t, p = _pairs(truth, pred)
    if not t:
        return math.nan
    return sum(1 for a, b in zip(t, p) if b != a and b != NOTHING) / len(t)


@dataclass(frozen=True)
class Look:
    """A steady look: samples ``start``..``stop - 1`` all carry ``label`` (no unlabelled sample
    and no other label in between); ``t_start``/``t_end`` are its first and last sample times."""

    label: str
    start: int
    stop: int
    t_start: float
    t_end: float

    @property
    def duration(self) -> float:
        """``t_end - t_start`` (0 for a single sample)."""
        return self.t_end - self.t_start


@dataclass(frozen=True)
class LookLatency:
    """Time from the start of a look to the first sample whose decision equals the look's
    label (``latency`` None when the decision never got it right during the look)."""

    look: Look
    latency: float | None


def looks(
    times: Sequence[float] | npt.NDArray[np.float64], truth: Sequence[str | None], include_nothing: bool = True
) -> list[Look]:
    """The steady looks in ``truth``: maximal runs of consecutive samples with one and the same
    label. An unlabelled sample (saccade, undecided) ends a look, so a saccade within one object
    splits it in two. ``include_nothing=False`` drops looks at :data:`NOTHING`."""
    if len(times) != len(truth):
        raise ValueError(f"times and truth differ in length: {len(times)} vs {len(truth)}")
    out: list[Look] = []
    i, n = 0, len(truth)
    while i < n:
        lab = truth[i]
        if lab is None:
            i += 1
            continue
        j = i
        while j + 1 < n and truth[j + 1] == lab:
            j += 1
        if include_nothing or lab != NOTHING:
            out.append(Look(str(lab), i, j + 1, float(times[i]), float(times[j])))
        i = j + 1
    return out


def flips_per_second(
    times: Sequence[float] | npt.NDArray[np.float64],
    truth: Sequence[str | None],
    pred: Sequence[str | None],
    min_look_s: float = 0.0,
) -> float:
    """Decision flips per second during steady looks (:func:`looks`, of at least ``min_look_s``):
    the number of consecutive sample pairs inside a look whose decisions differ (pred None =
    :data:`NOTHING`), summed over the looks, divided by the looks' summed duration. A stable
    method scores 0 however wrong it is — read it next to :func:`accuracy`. NaN when the looks
    have no duration."""
    if len(pred) != len(truth):
        raise ValueError(f"truth and pred differ in length: {len(truth)} vs {len(pred)}")
    p = _norm_pred(pred)
    flips = 0
    dur = 0.0
    for lk in looks(times, truth):
        if lk.duration < min_look_s:
            continue
        seg = p[lk.start : lk.stop]
        flips += sum(1 for a, b in zip(seg, seg[1:]) if a != b)
        dur += lk.duration
    return flips / dur if dur > 0 else math.nan


def time_to_correct(
    times: Sequence[float] | npt.NDArray[np.float64],
    truth: Sequence[str | None],
    pred: Sequence[str | None],
    include_nothing: bool = False,
) -> list[LookLatency]:
    """For each steady look (:func:`looks`; looks at :data:`NOTHING` only with
    ``include_nothing``): the time from its first sample to the first sample in it whose decision
    equals the label (0 when right from the start), None when never right during the look."""
    if len(pred) != len(truth):
        raise ValueError(f"truth and pred differ in length: {len(truth)} vs {len(pred)}")
    p = _norm_pred(pred)
    out = []
    for lk in looks(times, truth, include_nothing=include_nothing):
        hit = next((i for i in range(lk.start, lk.stop) if p[i] == lk.label), None)
        out.append(LookLatency(lk, None if hit is None else float(times[hit]) - lk.t_start))
    return out
