"""The detector interface and the pieces every detector shares.

A detector takes a BGR uint8 world-camera image and returns :class:`gazeintent.method.types.Detection`
boxes in that image's pixels, labelled with COCO class ids and names. Everything after the
network (thresholds, class filter, class-aware non-maximum suppression) lives here as small
vectorised numpy functions so that every backend behaves the same.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from gazeintent._extras import needs
from gazeintent.adapters.detection.coco import COCO_NAMES, resolve_class_filter
from gazeintent.method.boxes import box_iou_matrix
from gazeintent.method.types import Detection

__all__ = [
    "Detector",
    "Letterbox",
    "check_bgr_image",
    "letterbox",
    "nms_class_aware",
    "box_iou_matrix",
]


class Detector(ABC):
    """Finds objects in a BGR image.

    Parameters shared by every detector: ``score_threshold`` (minimum class score, objectness
    included), ``nms_threshold`` (IoU above which a lower-scoring box of the same class is
    suppressed) and ``classes`` (names and/or ids to keep; None keeps all).
    """

    def __init__(
        self,
        score_threshold: float = 0.25,
        nms_threshold: float = 0.45,
        classes: Iterable[str | int] | None = None,
        names: tuple[str, ...] = COCO_NAMES,
    ) -> None:
        if not 0.0 <= score_threshold <= 1.0:
            raise ValueError(f"score_threshold must be in [0, 1], got {score_threshold}")
        if not 0.0 < nms_threshold <= 1.0:
            raise ValueError(f"nms_threshold must be in (0, 1], got {nms_threshold}")
        self.score_threshold = float(score_threshold)
        self.nms_threshold = float(nms_threshold)
        self.names = tuple(names)
        self.class_filter = resolve_class_filter(classes, self.names)

    @abstractmethod
    def detect(self, bgr_image: np.ndarray) -> list[Detection]:
        """Detections in ``bgr_image`` (H×W×3 uint8, BGR), best score first."""

    def __call__(self, bgr_image: np.ndarray) -> list[Detection]:
        """Same as :meth:`detect`."""
        return self.detect(bgr_image)


def check_bgr_image(image: object) -> np.ndarray:
    """Return ``image`` if it is an H×W×3 uint8 array with H, W ≥ 1, else raise a clear error."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a numpy array (H×W×3 uint8 BGR), got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(
            f"image must be H×W×3 (BGR colour), got shape {image.shape}"
            + (" — a grey image; convert with cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)" if image.ndim == 2 else "")
            + (" — 4 channels; drop alpha with cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)"
               if image.ndim == 3 and image.shape[2] == 4 else "")
        )
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8 (0..255), got dtype {image.dtype}")
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"image is empty: shape {image.shape}")
    return image


@dataclass(frozen=True, slots=True)
class Letterbox:
    """How an image was fitted into the network input: x_net = x_img·scale + pad."""

    scale_x: float
    scale_y: float
    pad_x: int
    pad_y: int
    image_width: int
    image_height: int

    def to_image(self, boxes: np.ndarray) -> np.ndarray:
        """Map (N,4) x0,y0,x1,y1 boxes from network-input pixels back to image pixels, clipped."""
        out = np.empty_like(boxes, dtype=np.float64)
        out[:, 0::2] = (boxes[:, 0::2] - self.pad_x) / self.scale_x
        out[:, 1::2] = (boxes[:, 1::2] - self.pad_y) / self.scale_y
        np.clip(out[:, 0::2], 0.0, self.image_width, out=out[:, 0::2])
        np.clip(out[:, 1::2], 0.0, self.image_height, out=out[:, 1::2])
        return out


def letterbox(bgr: np.ndarray, width: int, height: int, fill: float = 0.5) -> tuple[np.ndarray, Letterbox]:
    """Fit ``bgr`` into a width×height network input keeping its aspect ratio (darknet's rule).

    Returns the NCHW float32 RGB blob in [0, 1] (borders = ``fill``) and the mapping back.
    The new size and offsets use darknet's integer arithmetic (``letterbox_image``), so that
    boxes undo exactly as darknet undoes them.
    """
    with needs("the detector's letterbox"):
        import cv2

    h, w = bgr.shape[:2]
    if w * height < h * width:  # darknet: if (w/netw < h/neth) – compared without rounding
        new_h = height
        new_w = (w * height) // h
    else:
        new_w = width
        new_h = (h * width) // w
    new_w, new_h = max(new_w, 1), max(new_h, 1)
    resized = cv2.resize(bgr, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    blob = np.full((1, 3, height, width), fill, dtype=np.float32)
    px, py = (width - new_w) // 2, (height - new_h) // 2
    # BGR HWC uint8 -> RGB CHW float in [0, 1]
    blob[0, :, py : py + new_h, px : px + new_w] = resized[:, :, ::-1].transpose(2, 0, 1) * np.float32(1 / 255)
    return blob, Letterbox(new_w / w, new_h / h, px, py, w, h)


def nms_class_aware(
    boxes: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, iou_threshold: float
) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression within each class, best score first.

    Boxes of different classes never suppress each other (the usual "batched" trick: shift
    every class into its own coordinate range, then run one NMS).
    """
    n = len(scores)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    boxes = np.asarray(boxes, dtype=np.float64)
    span = float(np.max(boxes[:, 2:]) - min(float(np.min(boxes[:, :2])), 0.0)) + 1.0
    shifted = boxes + (np.asarray(class_ids, dtype=np.float64) * span)[:, None]
    order = np.argsort(-np.asarray(scores), kind="stable")
    keep: list[int] = []
    # Greedy loop over survivors; each step removes a whole row of the IoU matrix at once.
    while order.size:
        i = int(order[0])
        keep.append(i)
        if order.size == 1:
            break
        ious = box_iou_matrix(shifted[i : i + 1], shifted[order[1:]])[0]
        order = order[1:][ious <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)
