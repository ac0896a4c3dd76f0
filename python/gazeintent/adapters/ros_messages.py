"""ROS 2 message definitions (.msg text) of the detector topics gazeintent reads.

They are the definitions of the upstream packages, written out so that messages can be
(de)serialised without a ROS install: register them in a ``rosbags`` typestore with
:func:`register_detector_msgs` (the robot link reuses them for its DDS topics).

* ``vision_msgs`` 4.x (ros-perception/vision_msgs, Humble and later): ``BoundingBox2D.center`` is
  a ``vision_msgs/Pose2D`` with ``position`` (``Point2D``) and ``theta``.
* ``yolo_msgs`` (mgonzs13/yolo_ros, formerly ``yolov8_msgs``).
* ``darknet_ros_msgs`` (leggedrobotics/darknet_ros).
"""

from __future__ import annotations

from typing import Any

__all__ = ["MSG_DEFS", "register_detector_msgs", "detector_typestore"]

MSG_DEFS: dict[str, str] = {
    # ---- vision_msgs 4.x
    "vision_msgs/msg/Point2D": "float64 x\nfloat64 y\n",
    "vision_msgs/msg/Pose2D": "vision_msgs/Point2D position\nfloat64 theta\n",
    "vision_msgs/msg/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": (
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "vision_msgs/msg/Detection2D": (
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox2D bbox\nstring id\n"
    ),
    "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections\n",
    # ---- yolo_msgs (yolo_ros)
    "yolo_msgs/msg/Point2D": "float64 x\nfloat64 y\n",
    "yolo_msgs/msg/Vector2": "float64 x\nfloat64 y\n",
    "yolo_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "yolo_msgs/msg/Pose2D": "yolo_msgs/Point2D position\nfloat64 theta\n",
    "yolo_msgs/msg/BoundingBox2D": "yolo_msgs/Pose2D center\nyolo_msgs/Vector2 size\n",
    "yolo_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\nyolo_msgs/Vector3 size\nstring frame_id\n",
    "yolo_msgs/msg/Mask": "int32 height\nint32 width\nyolo_msgs/Point2D[] data\n",
    "yolo_msgs/msg/KeyPoint2D": "int32 id\nyolo_msgs/Point2D point\nfloat64 score\n",
    "yolo_msgs/msg/KeyPoint2DArray": "yolo_msgs/KeyPoint2D[] data\n",
    "yolo_msgs/msg/KeyPoint3D": "int32 id\ngeometry_msgs/Point point\nfloat64 score\n",
    "yolo_msgs/msg/KeyPoint3DArray": "yolo_msgs/KeyPoint3D[] data\nstring frame_id\n",
    "yolo_msgs/msg/Detection": (
        "int32 class_id\nstring class_name\nfloat64 score\nstring id\nyolo_msgs/BoundingBox2D bbox\n"
        "yolo_msgs/BoundingBox3D bbox3d\nyolo_msgs/Mask mask\nyolo_msgs/KeyPoint2DArray keypoints\n"
        "yolo_msgs/KeyPoint3DArray keypoints3d\n"
    ),
    "yolo_msgs/msg/DetectionArray": "std_msgs/Header header\nyolo_msgs/Detection[] detections\n",
    # ---- darknet_ros_msgs
    "darknet_ros_msgs/msg/BoundingBox": (
        "float64 probability\nint64 xmin\nint64 ymin\nint64 xmax\nint64 ymax\nint16 id\nstring Class\n"
    ),
    "darknet_ros_msgs/msg/BoundingBoxes": (
        "std_msgs/Header header\nstd_msgs/Header image_header\ndarknet_ros_msgs/BoundingBox[] bounding_boxes\n"
    ),
}


def register_detector_msgs(typestore: Any) -> Any:
    """Register every definition of :data:`MSG_DEFS` in a rosbags typestore; return it."""
    from rosbags.typesys import get_types_from_msg

    types: dict[str, Any] = {}
    for name, text in MSG_DEFS.items():
        types.update(get_types_from_msg(text, name))
    typestore.register(types)
    return typestore


def detector_typestore() -> Any:
    """A rosbags ROS 2 Humble typestore with the detector messages registered."""
    from rosbags.typesys import Stores, get_typestore

    return register_detector_msgs(get_typestore(Stores.ROS2_HUMBLE))
