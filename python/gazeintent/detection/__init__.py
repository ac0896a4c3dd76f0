"""Object detection for gazeintent: YOLO on ONNX, darknet conversion, tracking, ROS 2 adapters.

* :class:`Detector` — the interface (BGR image → list of :class:`~gazeintent.types.Detection`).
* :class:`YoloOnnx` — YOLO ONNX models (converted darknet YOLOv2/v3/v4, ultralytics v5/v8/v11
  exports) on onnxruntime or OpenCV DNN.
* :func:`convert_darknet` — darknet cfg + weights → ONNX (``gazeintent convert-darknet``).
* :func:`ensure_default_model` / :func:`load_default_detector` — the default COCO YOLOv3-tiny
  (``gazeintent fetch-model``).
* :class:`ObjectTracker` — one id per physical object across frames (ByteTrack-style), and
  :func:`merge_duplicates` for nested boxes of one class.
* ``from_detection2d_array`` / ``from_yolo_detection_array`` / ``from_darknet_bounding_boxes`` —
  detector topics (vision_msgs, yolo_ros, darknet_ros) → detections.
"""

from __future__ import annotations

from gazeintent.detection.base import Detector, box_iou_matrix, check_bgr_image, letterbox, nms_class_aware
from gazeintent.detection.coco import COCO_NAMES, resolve_class_filter
from gazeintent.detection.darknet import DarknetError, WeightsSizeError, convert_darknet
from gazeintent.detection.models import (
    ModelUnavailableError,
    default_model_path,
    ensure_default_model,
    load_default_detector,
)
from gazeintent.detection.ros_adapters import (
    detections_to_detection2d_array,
    from_darknet_bounding_boxes,
    from_detection2d_array,
    from_detector_message,
    from_yolo_detection_array,
)
from gazeintent.detection.tracking import ObjectTracker, TrackerConfig, merge_duplicates
from gazeintent.detection.yolo import ModelKindError, YoloOnnx

__all__ = [
    "COCO_NAMES",
    "DarknetError",
    "Detector",
    "ObjectTracker",
    "TrackerConfig",
    "merge_duplicates",
    "ModelKindError",
    "ModelUnavailableError",
    "WeightsSizeError",
    "YoloOnnx",
    "box_iou_matrix",
    "check_bgr_image",
    "convert_darknet",
    "default_model_path",
    "detections_to_detection2d_array",
    "ensure_default_model",
    "from_darknet_bounding_boxes",
    "from_detection2d_array",
    "from_detector_message",
    "from_yolo_detection_array",
    "letterbox",
    "load_default_detector",
    "nms_class_aware",
    "resolve_class_filter",
]
