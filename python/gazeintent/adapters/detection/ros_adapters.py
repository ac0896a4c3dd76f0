"""Detector topics users already run in ROS 2 → :class:`gazeintent.method.types.Detection`.

Instead of running our own YOLO, a robot setup may already publish detections. These adapters
read the three common message types by attribute name (duck typing), so they work on rclpy
messages, on ``rosbags``-deserialised messages and on DDS samples alike:

* ``vision_msgs/Detection2DArray`` (vision_msgs 4.x, e.g. ultralytics_ros): box centre
  ``bbox.center.position.{x,y}``, ``bbox.size_x/size_y``; class from the best
  ``results[].hypothesis.{class_id, score}`` (class_id is a string: an integer id or a name).
* ``yolo_msgs/DetectionArray`` (yolo_ros): ``class_id``, ``class_name``, ``score``,
  ``bbox.center.position.{x,y}``, ``bbox.size.{x,y}``, ``id`` (tracker id string).
* ``darknet_ros_msgs/BoundingBoxes`` (darknet_ros): ``probability``, ``xmin..ymax``, ``id``
  (the class id), ``Class`` (the class name).

Entries that cannot be a box (non-finite numbers, zero or negative size) are skipped with a
logged warning instead of raising, so a single bad detection does not stop a live loop; a
message that lacks the expected fields raises a :class:`TypeError` naming the missing one.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from types import SimpleNamespace
from typing import Any

from gazeintent.adapters.detection.coco import COCO_NAMES, DARKNET_ALIASES
from gazeintent.method.types import Detection

__all__ = [
    "from_detection2d_array",
    "from_yolo_detection_array",
    "from_darknet_bounding_boxes",
    "from_detector_message",
    "detections_to_detection2d_array",
]

log = logging.getLogger(__name__)
_INDEX = {n: i for i, n in enumerate(COCO_NAMES)}


def _get(obj: Any, path: str) -> Any:
    cur = obj
    for part in path.split("."):
        try:
            cur = getattr(cur, part)
        except AttributeError:
            raise TypeError(f"{type(obj).__name__} has no field {path!r} (not the expected message type?)") from None
    return cur


def _label_and_id(class_id: str | int | None, class_name: str | None, names: Sequence[str]) -> tuple[str, int]:
    """Resolve a (class id, class name) pair to (label, COCO-style id); ids unknown to ``names`` → −1."""
    cid: int | None = None
    if isinstance(class_id, int):
        cid = class_id
    elif isinstance(class_id, str) and class_id.strip().lstrip("-").isdigit():
        cid = int(class_id.strip())
    elif isinstance(class_id, str) and class_id.strip() and not class_name:
        class_name = class_id.strip()  # vision_msgs publishers often put the name in class_id
    if class_name:
        name = DARKNET_ALIASES.get(class_name.strip().lower(), class_name.strip())
        if cid is None or not (0 <= cid < len(names)) or names[cid].lower() != name.lower():
            # Trust the name: map it to our id space if we know it.
            lowered = [n.lower() for n in names]
            cid = lowered.index(name.lower()) if name.lower() in lowered else -1
        return name, cid
    if cid is not None and 0 <= cid < len(names):
        return names[cid], cid
    return (str(cid) if cid is not None else "unknown"), -1


def _track_id(raw: object) -> int | None:
    if isinstance(raw, int):
        return raw
    if isinstance(raw, str) and raw.strip().isdigit():
        return int(raw.strip())
    return None


def _make(x0: float, y0: float, x1: float, y1: float, label: str, score: float, cid: int,
          track: int | None, where: str) -> Detection | None:
    vals = (x0, y0, x1, y1, score)
    if not all(math.isfinite(v) for v in vals):
        log.warning("%s: skipped, non-finite value in box/score %s", where, vals)
        return None
    if x1 <= x0 or y1 <= y0:
        log.warning("%s: skipped, empty box (%g, %g, %g, %g)", where, x0, y0, x1, y1)
        return None
    return Detection(float(x0), float(y0), float(x1), float(y1), label=label, score=float(score), class_id=cid, track_id=track)


def from_detection2d_array(msg: Any, names: Sequence[str] = COCO_NAMES) -> list[Detection]:
    """``vision_msgs/Detection2DArray`` (4.x layout) → detections (best hypothesis per box)."""
    out = []
    for i, d in enumerate(_get(msg, "detections")):
        cx, cy = float(_get(d, "bbox.center.position.x")), float(_get(d, "bbox.center.position.y"))
        w, h = float(_get(d, "bbox.size_x")), float(_get(d, "bbox.size_y"))
        results = list(_get(d, "results"))
        if results:
            best = max(results, key=lambda r: float(_get(r, "hypothesis.score")))
            label, cid = _label_and_id(_get(best, "hypothesis.class_id"), None, names)
            score = float(_get(best, "hypothesis.score"))
        else:
            label, cid, score = "unknown", -1, 1.0
        det = _make(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2, label, score, cid, _track_id(getattr(d, "id", None)),
                    f"Detection2DArray.detections[{i}]")
        if det is not None:
            out.append(det)
    return out


def from_yolo_detection_array(msg: Any, names: Sequence[str] = COCO_NAMES) -> list[Detection]:
    """``yolo_msgs/DetectionArray`` (yolo_ros) → detections; ``id`` (tracker) becomes track_id."""
    out = []
    for i, d in enumerate(_get(msg, "detections")):
        cx, cy = float(_get(d, "bbox.center.position.x")), float(_get(d, "bbox.center.position.y"))
        w, h = float(_get(d, "bbox.size.x")), float(_get(d, "bbox.size.y"))
        label, cid = _label_and_id(int(_get(d, "class_id")), str(_get(d, "class_name")), names)
        det = _make(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2, label, float(_get(d, "score")), cid,
                    _track_id(getattr(d, "id", None)), f"DetectionArray.detections[{i}]")
        if det is not None:
            out.append(det)
    return out


def from_darknet_bounding_boxes(msg: Any, names: Sequence[str] = COCO_NAMES) -> list[Detection]:
    """``darknet_ros_msgs/BoundingBoxes`` → detections (``id`` is darknet's class id, not a track)."""
    out = []
    for i, b in enumerate(_get(msg, "bounding_boxes")):
        label, cid = _label_and_id(int(_get(b, "id")), str(_get(b, "Class")), names)
        det = _make(float(_get(b, "xmin")), float(_get(b, "ymin")), float(_get(b, "xmax")), float(_get(b, "ymax")),
                    label, float(_get(b, "probability")), cid, None, f"BoundingBoxes.bounding_boxes[{i}]")
        if det is not None:
            out.append(det)
    return out


def from_detector_message(msg: Any, names: Sequence[str] = COCO_NAMES) -> list[Detection]:
    """Dispatch on the message's fields (or its rosbags ``__msgtype__``) to the right adapter."""
    msgtype = getattr(msg, "__msgtype__", "")
    if msgtype.startswith("vision_msgs/") or (hasattr(msg, "detections") and _first_has(msg.detections, "results")):
        return from_detection2d_array(msg, names)
    if msgtype.startswith("yolo_msgs/") or (hasattr(msg, "detections") and _first_has(msg.detections, "class_name")):
        return from_yolo_detection_array(msg, names)
    if msgtype.startswith("darknet_ros_msgs/") or hasattr(msg, "bounding_boxes"):
        return from_darknet_bounding_boxes(msg, names)
    if hasattr(msg, "detections") and not list(msg.detections):
        return []
    raise TypeError(f"not a known detector message: {msgtype or type(msg).__name__}")


def _first_has(seq: Iterable[Any], field: str) -> bool:
    for item in seq:
        return hasattr(item, field)
    return False


def detections_to_detection2d_array(
    detections: Sequence[Detection],
    stamp: float = 0.0,
    frame_id: str = "",
    typestore: Any | None = None,
) -> Any:
    """Build a ``vision_msgs/Detection2DArray`` from detections (the inverse adapter).

    With a rosbags ``typestore`` (see :func:`gazeintent.adapters.ros_messages.typestore`)
    the result is a real message object ready for ``serialize_cdr``; without, a
    ``SimpleNamespace`` tree with the same attribute names. ``class_id`` carries the COCO id as
    a string (the label if the id is unknown); ``id`` the track id.
    """
    import numpy as np

    def ns(typename: str, **kw: Any) -> Any:
        if typestore is None:
            return SimpleNamespace(**kw)
        return typestore.types[typename](**kw)

    sec = int(math.floor(stamp))
    header = ns("std_msgs/msg/Header", stamp=ns("builtin_interfaces/msg/Time", sec=sec, nanosec=int(round((stamp - sec) * 1e9))),
                frame_id=frame_id)
    out = []
    for d in detections:
        cx, cy = d.center
        pose = ns(
            "geometry_msgs/msg/PoseWithCovariance",
            pose=ns("geometry_msgs/msg/Pose", position=ns("geometry_msgs/msg/Point", x=0.0, y=0.0, z=0.0),
                    orientation=ns("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36, dtype=np.float64),
        )
        hyp = ns("vision_msgs/msg/ObjectHypothesisWithPose",
                 hypothesis=ns("vision_msgs/msg/ObjectHypothesis", class_id=str(d.class_id) if d.class_id >= 0 else d.label,
                               score=float(d.score)),
                 pose=pose)
        bbox = ns("vision_msgs/msg/BoundingBox2D",
                  center=ns("vision_msgs/msg/Pose2D",
                            position=ns("vision_msgs/msg/Point2D", x=float(cx), y=float(cy)), theta=0.0),
                  size_x=float(d.width), size_y=float(d.height))
        out.append(ns("vision_msgs/msg/Detection2D", header=header, results=[hyp], bbox=bbox,
                      id="" if d.track_id is None else str(d.track_id)))
    return ns("vision_msgs/msg/Detection2DArray", header=header, detections=out)
