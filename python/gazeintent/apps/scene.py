"""Built-in scenes: a 1280×720 "table" with objects cut from real photographs.

The photographs are the ones bundled inside the scikit-image wheel (``skimage.data``; no
download): the cup from ``coffee``, the cat from ``chelsea``, the person (astronaut) and the
space-shuttle model from ``astronaut``, the rocket from ``rocket``. Each object is placed on a
plain, slightly grainy table-coloured canvas at a known rectangle — its ground-truth box. The
canvas is deterministic (seeded grain), so the same scene comes back in every run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from gazeintent._extras import needs
from gazeintent.method.types import Detection

__all__ = ["SceneObject", "Scene", "PHOTO_OBJECTS", "table_scene", "single_object_scene", "WIDTH", "HEIGHT"]

WIDTH, HEIGHT = 1280, 720


@dataclass(frozen=True, slots=True)
class PhotoCrop:
    """Where an object sits in a bundled photograph: ``skimage.data.<photo>()[y0:y1, x0:x1]``."""

    photo: str
    y0: int
    y1: int
    x0: int
    x1: int
    label: str  # COCO class name the detector would give it


# Crops chosen by eye on the bundled photographs (object filling most of the crop).
PHOTO_OBJECTS: dict[str, PhotoCrop] = {
    "cup": PhotoCrop("coffee", 15, 310, 165, 425, "cup"),
    "cat": PhotoCrop("chelsea", 0, 300, 20, 420, "cat"),
    "person": PhotoCrop("astronaut", 0, 420, 20, 370, "person"),
    "shuttle": PhotoCrop("astronaut", 0, 290, 345, 475, "airplane"),
    "rocket": PhotoCrop("rocket", 110, 420, 285, 365, "rocket"),
}

# Default table layout: name -> (x0, y0, width, height) on the 1280×720 canvas. Sizes are those
# of table-top objects at arm's length (an 8–10 cm cup at 60–80 cm spans 6–9°, i.e. 80–120 px at
# the simulated camera's 13 px/°), so that gaze errors of 1–2° matter as they did in the paper.
TABLE_LAYOUT: dict[str, tuple[int, int, int, int]] = {
    "cup": (200, 390, 110, 125),
    "cat": (480, 190, 135, 100),
    "person": (800, 380, 105, 125),
    "shuttle": (1080, 230, 55, 125),
}


@dataclass(frozen=True, slots=True)
class SceneObject:
    """One object of a scene with its ground-truth box (frame pixels) and a stable id."""

    object_id: int
    name: str
    label: str
    box: tuple[float, float, float, float]

    def detection(self) -> Detection:
        """The ground-truth box as a :class:`Detection` carrying ``object_id`` as track id."""
        x0, y0, x1, y1 = self.box
        return Detection(x0, y0, x1, y1, self.label, 1.0, -1, self.object_id)

    @property
    def diagonal(self) -> float:
        """Box diagonal in pixels."""
        x0, y0, x1, y1 = self.box
        return float(np.hypot(x1 - x0, y1 - y0))


@dataclass(slots=True)
class Scene:
    """A BGR uint8 image with its objects."""

    image: npt.NDArray[np.uint8] = field(repr=False)
    objects: list[SceneObject]

    def by_id(self, object_id: int) -> SceneObject:
        """The object with ``object_id`` (KeyError if absent)."""
        for o in self.objects:
            if o.object_id == object_id:
                return o
        raise KeyError(object_id)

    def detections(self) -> list[Detection]:
        """Ground-truth detections of all objects."""
        return [o.detection() for o in self.objects]


def _photo(name: str) -> npt.NDArray[np.uint8]:
    with needs("the built-in scene (its photographs are scikit-image's)"):
        import skimage.data

    rgb: npt.NDArray[np.uint8] = getattr(skimage.data, name)()
    return np.ascontiguousarray(rgb[:, :, ::-1])  # RGB → BGR (OpenCV order)


def _table(seed: int = 7) -> npt.NDArray[np.uint8]:
    """A light wooden-table colour with smooth, low-contrast grain."""
    with needs("the built-in scene"):
        import cv2

    rng = np.random.default_rng(seed)
    grain = cv2.GaussianBlur(rng.normal(0, 1, (HEIGHT // 4, WIDTH // 4)).astype(np.float32), (0, 0), 3)
    grain = cv2.resize(grain, (WIDTH, HEIGHT), interpolation=cv2.INTER_CUBIC)
    grain = grain / (np.abs(grain).max() + 1e-9)
    base = np.array([120, 160, 190], np.float32)  # BGR
    img: npt.NDArray[np.float32] = base[None, None, :] * (1.0 + 0.06 * grain[:, :, None])
    return np.clip(img, 0, 255).astype(np.uint8)


def _place(canvas: np.ndarray, crop: PhotoCrop, x0: int, y0: int, w: int, h: int) -> None:
    with needs("the built-in scene"):
        import cv2

    src = _photo(crop.photo)[crop.y0 : crop.y1, crop.x0 : crop.x1]
    canvas[y0 : y0 + h, x0 : x0 + w] = cv2.resize(src, (w, h), interpolation=cv2.INTER_AREA)


def table_scene(names: list[str] | None = None, scale: float = 1.0) -> Scene:
    """The default table: cup, cat, person and shuttle (or the given subset of them).

    ``scale`` > 1 shows the objects as from closer (sizes × scale about the canvas centre),
    e.g. ``scale=2.5`` for the demo, where the tiny YOLO must find them in a 1280×720 frame.
    """
    names = list(TABLE_LAYOUT) if names is None else names
    if not (0.2 <= scale <= 3.0):
        raise ValueError(f"scale must lie in [0.2, 3], got {scale}")
    canvas = _table()
    objects = []
    for i, name in enumerate(names):
        if name not in TABLE_LAYOUT:
            raise ValueError(f"unknown object {name!r}; choose from {sorted(TABLE_LAYOUT)}")
        x0, y0, w, h = TABLE_LAYOUT[name]
        cx, cy = x0 + w / 2 - WIDTH / 2, y0 + h / 2 - HEIGHT / 2
        w, h = int(round(w * scale)), int(round(h * scale))
        x0 = int(np.clip(round(WIDTH / 2 + cx * min(scale, 1.15) - w / 2), 0, WIDTH - w))
        y0 = int(np.clip(round(HEIGHT / 2 + cy * min(scale, 1.15) - h / 2), 0, HEIGHT - h))
        _place(canvas, PHOTO_OBJECTS[name], x0, y0, w, h)
        objects.append(SceneObject(i + 1, name, PHOTO_OBJECTS[name].label, (float(x0), float(y0), float(x0 + w), float(y0 + h))))
    return Scene(canvas, objects)


def single_object_scene(name: str, object_id: int = 1, scale: float = 1.0) -> Scene:
    """One object alone near the middle of the table (the paper's "Observing Objects" set-up);
    ``scale`` multiplies its size."""
    if name not in TABLE_LAYOUT:
        raise ValueError(f"unknown object {name!r}; choose from {sorted(TABLE_LAYOUT)}")
    if not (0.2 <= scale <= 3.0):
        raise ValueError(f"scale must lie in [0.2, 3], got {scale}")
    _, _, w, h = TABLE_LAYOUT[name]
    w, h = int(round(w * scale)), int(round(h * scale))
    x0, y0 = (WIDTH - w) // 2, (HEIGHT - h) // 2
    canvas = _table()
    _place(canvas, PHOTO_OBJECTS[name], x0, y0, w, h)
    box = (float(x0), float(y0), float(x0 + w), float(y0 + h))
    return Scene(canvas, [SceneObject(object_id, name, PHOTO_OBJECTS[name].label, box)])
