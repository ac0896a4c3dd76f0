"""The ROS 2 messages of the robot link, as the cyclonedds structs it sends and receives.

The definitions are not here: every message comes from :mod:`gazeintent.adapters.ros_messages`
(rosbags' bundled ROS 2 types, and ``vision_msgs`` 4.x from our ``.msg`` text), made into a DDS
struct by :func:`~gazeintent.adapters.ros_messages.dds_class`. A ROS 2 message ``pkg/msg/Type``
travels over DDS with the type name ``pkg::msg::dds_::Type_``, field names unchanged, as plain
little-endian CDR (XCDR1) — the bytes rosbags produces (``tests/test_robot_messages.py``).

This module names the types the link uses (``m.JointTrajectory(...)``, positional or keyword
fields, every field defaulted) and holds the ROS time helpers. :data:`Message` is the static type
of any of them: their fields are dynamic attributes, checked by the typestore's definition.
"""

from __future__ import annotations

import math
import time

from gazeintent._extras import needs
from gazeintent.adapters.ros_messages import DdsMessage, dds_class, dds_type_name, ros_type_name, to_rosbags

# The structs below are built at import from the typestore: a missing [ros] extra is one clear line.
with needs("the ROS 2 robot link and its messages (--robot, --picks, robot-sim)"):
    import cyclonedds.idl  # noqa: F401
    import rosbags.typesys  # noqa: F401

__all__ = [
    "Message",
    "Time",
    "Duration",
    "Header",
    "String",
    "Float64",
    "Point",
    "Quaternion",
    "Pose",
    "PoseWithCovariance",
    "GeometryPose2D",
    "Point2D",
    "Pose2D",
    "BoundingBox2D",
    "ObjectHypothesis",
    "ObjectHypothesisWithPose",
    "Detection2D",
    "Detection2DArray",
    "JointTrajectoryPoint",
    "JointTrajectory",
    "JointState",
    "ROS_TYPE_NAMES",
    "dds_type_name",
    "ros_type_name",
    "time_from_seconds",
    "duration_from_seconds",
    "seconds",
    "now",
    "to_rosbags",
]

#: Any message of this module, for annotations (``stamp: Message`` is a ``Time``, as the name says).
Message = DdsMessage

Time = dds_class("builtin_interfaces/msg/Time")
Duration = dds_class("builtin_interfaces/msg/Duration")  # ``time_from_start`` of trajectory points
Header = dds_class("std_msgs/msg/Header")
String = dds_class("std_msgs/msg/String")  # selections and decisions as JSON
Float64 = dds_class("std_msgs/msg/Float64")  # the gripper command and state (docs/robot.md)
Point = dds_class("geometry_msgs/msg/Point")
Quaternion = dds_class("geometry_msgs/msg/Quaternion")  # identity by default, as in ROS
Pose = dds_class("geometry_msgs/msg/Pose")
PoseWithCovariance = dds_class("geometry_msgs/msg/PoseWithCovariance")
GeometryPose2D = dds_class("geometry_msgs/msg/Pose2D")  # the vision_msgs 3.x box centre
Point2D = dds_class("vision_msgs/msg/Point2D")
Pose2D = dds_class("vision_msgs/msg/Pose2D")
BoundingBox2D = dds_class("vision_msgs/msg/BoundingBox2D")
ObjectHypothesis = dds_class("vision_msgs/msg/ObjectHypothesis")
ObjectHypothesisWithPose = dds_class("vision_msgs/msg/ObjectHypothesisWithPose")
Detection2D = dds_class("vision_msgs/msg/Detection2D")  # a confirmed selection with its box
Detection2DArray = dds_class("vision_msgs/msg/Detection2DArray")  # what ROS 2 detector nodes publish
JointTrajectoryPoint = dds_class("trajectory_msgs/msg/JointTrajectoryPoint")
JointTrajectory = dds_class("trajectory_msgs/msg/JointTrajectory")  # what the UR controller executes
JointState = dds_class("sensor_msgs/msg/JointState")  # what the robot reports on /joint_states

#: The link's message classes → their ROS 2 interface names (``pkg/msg/Type``).
ROS_TYPE_NAMES: dict[type[Message], str] = {
    cls: ros_type_name(cls)
    for cls in (
        Time, Duration, Header, String, Float64, Point, Quaternion, Pose, PoseWithCovariance,
        GeometryPose2D, Point2D, Pose2D, BoundingBox2D, ObjectHypothesis, ObjectHypothesisWithPose,
        Detection2D, Detection2DArray, JointTrajectoryPoint, JointTrajectory, JointState,
    )
}


def _split(seconds_value: float) -> tuple[int, int]:
    if not math.isfinite(seconds_value):
        raise ValueError(f"time must be finite, got {seconds_value!r}")
    sec = math.floor(seconds_value)
    nanosec = int(round((seconds_value - sec) * 1e9))
    if nanosec >= 1_000_000_000:  # rounding pushed us to the next second
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return int(sec), nanosec


def time_from_seconds(seconds_value: float) -> Message:
    """A builtin_interfaces/Time for ``seconds_value`` seconds (nanosec always in [0, 1e9))."""
    return Time(*_split(seconds_value))


def duration_from_seconds(seconds_value: float) -> Message:
    """A builtin_interfaces/Duration for ``seconds_value`` seconds."""
    return Duration(*_split(seconds_value))


def seconds(value: Message) -> float:
    """Seconds represented by a Time or Duration."""
    return float(value.sec + value.nanosec * 1e-9)


def now() -> Message:
    """The current wall-clock time as ROS time (what a ROS 2 node with ``use_sim_time=false`` stamps)."""
    ns = time.time_ns()
    return Time(ns // 1_000_000_000, ns % 1_000_000_000)
