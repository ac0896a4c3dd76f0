"""ROS 2 message types as cyclonedds ``IdlStruct`` classes, named the way ROS 2 names them on DDS.

A ROS 2 message ``pkg/msg/Type`` travels over DDS with the type name ``pkg::msg::dds_::Type_``
(in Python: ``pkg.msg.dds_.Type_``), field names unchanged, as plain little-endian CDR (XCDR1).
Every struct here is *final* (the default for ``IdlStruct``), so cyclonedds encodes it as XCDR1
with the 4-byte encapsulation header ``00 01 00 00`` — the same bytes ``rosbags`` produces (checked
in ``tests/test_robot_messages.py`` against the Humble and Jazzy definitions).

The Python class names carry the ROS name without the trailing underscore; the trailing underscore
lives only in the DDS type name. ``vision_msgs`` is not part of rosbags' built-in stores, so its
4.x definitions are kept here as ``.msg`` text (:data:`VISION_MSGS_DEFINITIONS`) for registering with
a rosbags typestore (recording, cross-checks).
"""

# No ``from __future__ import annotations``: cyclonedds reads the field annotations as real types.

import math
import time
import typing
from dataclasses import dataclass, field
from typing import Any

from gazeintent._extras import needs
from gazeintent.adapters.ros_messages import MSG_DEFS

with needs("the ROS 2 robot link and its messages (--robot, --picks, robot-sim)"):
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl import types as t

__all__ = [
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
    "VISION_MSGS_DEFINITIONS",
    "dds_type_name",
    "ros_type_name",
    "time_from_seconds",
    "duration_from_seconds",
    "seconds",
    "now",
    "rosbags_typestore",
    "to_rosbags",
]


# --- builtin_interfaces ------------------------------------------------------------------------


@dataclass
class Time(IdlStruct, typename="builtin_interfaces.msg.dds_.Time_"):
    """builtin_interfaces/Time: seconds and nanoseconds since the epoch (ROS time)."""

    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class Duration(IdlStruct, typename="builtin_interfaces.msg.dds_.Duration_"):
    """builtin_interfaces/Duration: a signed span of time (used for ``time_from_start``)."""

    sec: t.int32 = 0
    nanosec: t.uint32 = 0


# --- std_msgs ------------------------------------------------------------------------------------


@dataclass
class Header(IdlStruct, typename="std_msgs.msg.dds_.Header_"):
    """std_msgs/Header: time stamp and coordinate frame of the data."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class String(IdlStruct, typename="std_msgs.msg.dds_.String_"):
    """std_msgs/String."""

    data: str = ""


@dataclass
class Float64(IdlStruct, typename="std_msgs.msg.dds_.Float64_"):
    """std_msgs/Float64 — the gripper command / state (see docs/robot.md)."""

    data: t.float64 = 0.0


# --- geometry_msgs -------------------------------------------------------------------------------


@dataclass
class Point(IdlStruct, typename="geometry_msgs.msg.dds_.Point_"):
    """geometry_msgs/Point."""

    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs.msg.dds_.Quaternion_"):
    """geometry_msgs/Quaternion (identity by default, as in ROS)."""

    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs.msg.dds_.Pose_"):
    """geometry_msgs/Pose."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs.msg.dds_.PoseWithCovariance_"):
    """geometry_msgs/PoseWithCovariance: a pose and its row-major 6×6 covariance."""

    pose: Pose = field(default_factory=Pose)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class GeometryPose2D(IdlStruct, typename="geometry_msgs.msg.dds_.Pose2D_"):
    """geometry_msgs/Pose2D (x, y, theta) — the vision_msgs 3.x box centre; kept for old detectors."""

    x: t.float64 = 0.0
    y: t.float64 = 0.0
    theta: t.float64 = 0.0


# --- vision_msgs 4.x -----------------------------------------------------------------------------


@dataclass
class Point2D(IdlStruct, typename="vision_msgs.msg.dds_.Point2D_"):
    """vision_msgs/Point2D: a point in image pixels."""

    x: t.float64 = 0.0
    y: t.float64 = 0.0


@dataclass
class Pose2D(IdlStruct, typename="vision_msgs.msg.dds_.Pose2D_"):
    """vision_msgs/Pose2D (4.x): ``position`` (Point2D) and ``theta``."""

    position: Point2D = field(default_factory=Point2D)
    theta: t.float64 = 0.0


@dataclass
class BoundingBox2D(IdlStruct, typename="vision_msgs.msg.dds_.BoundingBox2D_"):
    """vision_msgs/BoundingBox2D (4.x): centre pose and full size in pixels."""

    center: Pose2D = field(default_factory=Pose2D)
    size_x: t.float64 = 0.0
    size_y: t.float64 = 0.0


@dataclass
class ObjectHypothesis(IdlStruct, typename="vision_msgs.msg.dds_.ObjectHypothesis_"):
    """vision_msgs/ObjectHypothesis: a class id (string in 4.x) and its score."""

    class_id: str = ""
    score: t.float64 = 0.0


@dataclass
class ObjectHypothesisWithPose(IdlStruct, typename="vision_msgs.msg.dds_.ObjectHypothesisWithPose_"):
    """vision_msgs/ObjectHypothesisWithPose."""

    hypothesis: ObjectHypothesis = field(default_factory=ObjectHypothesis)
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)


@dataclass
class Detection2D(IdlStruct, typename="vision_msgs.msg.dds_.Detection2D_"):
    """vision_msgs/Detection2D (4.x): hypotheses, box and a tracking ``id`` string."""

    header: Header = field(default_factory=Header)
    results: t.sequence[ObjectHypothesisWithPose] = field(default_factory=list)
    bbox: BoundingBox2D = field(default_factory=BoundingBox2D)
    id: str = ""


@dataclass
class Detection2DArray(IdlStruct, typename="vision_msgs.msg.dds_.Detection2DArray_"):
    """vision_msgs/Detection2DArray: what ROS 2 detector nodes publish per image."""

    header: Header = field(default_factory=Header)
    detections: t.sequence[Detection2D] = field(default_factory=list)


# --- trajectory_msgs / sensor_msgs ---------------------------------------------------------------


@dataclass
class JointTrajectoryPoint(IdlStruct, typename="trajectory_msgs.msg.dds_.JointTrajectoryPoint_"):
    """trajectory_msgs/JointTrajectoryPoint: positions (rad) reached at ``time_from_start``."""

    positions: t.sequence[t.float64] = field(default_factory=list)
    velocities: t.sequence[t.float64] = field(default_factory=list)
    accelerations: t.sequence[t.float64] = field(default_factory=list)
    effort: t.sequence[t.float64] = field(default_factory=list)
    time_from_start: Duration = field(default_factory=Duration)


@dataclass
class JointTrajectory(IdlStruct, typename="trajectory_msgs.msg.dds_.JointTrajectory_"):
    """trajectory_msgs/JointTrajectory: what the UR joint trajectory controller executes."""

    header: Header = field(default_factory=Header)
    joint_names: t.sequence[str] = field(default_factory=list)
    points: t.sequence[JointTrajectoryPoint] = field(default_factory=list)


@dataclass
class JointState(IdlStruct, typename="sensor_msgs.msg.dds_.JointState_"):
    """sensor_msgs/JointState: what the robot reports on ``/joint_states``."""

    header: Header = field(default_factory=Header)
    name: t.sequence[str] = field(default_factory=list)
    position: t.sequence[t.float64] = field(default_factory=list)
    velocity: t.sequence[t.float64] = field(default_factory=list)
    effort: t.sequence[t.float64] = field(default_factory=list)


# --- naming and time helpers ---------------------------------------------------------------------

#: Python class → ROS 2 interface name (``pkg/msg/Type``).
ROS_TYPE_NAMES: dict[type, str] = {
    cls: "/".join(cls.__idl_typename__.replace(".dds_", "").split("."))[:-1]
    for cls in (
        Time, Duration, Header, String, Float64, Point, Quaternion, Pose, PoseWithCovariance,
        GeometryPose2D, Point2D, Pose2D, BoundingBox2D, ObjectHypothesis, ObjectHypothesisWithPose,
        Detection2D, Detection2DArray, JointTrajectoryPoint, JointTrajectory, JointState,
    )
}


def dds_type_name(cls: type) -> str:
    """The DDS type name as it appears in discovery, e.g. ``trajectory_msgs::msg::dds_::JointTrajectory_``."""
    return str(cls.__idl_typename__).replace(".", "::")


def ros_type_name(cls: type) -> str:
    """The ROS 2 interface name, e.g. ``trajectory_msgs/msg/JointTrajectory``."""
    return ROS_TYPE_NAMES[cls]


def _split(seconds_value: float) -> tuple[int, int]:
    if not math.isfinite(seconds_value):
        raise ValueError(f"time must be finite, got {seconds_value!r}")
    sec = math.floor(seconds_value)
    nanosec = int(round((seconds_value - sec) * 1e9))
    if nanosec >= 1_000_000_000:  # rounding pushed us to the next second
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return int(sec), nanosec


def time_from_seconds(seconds_value: float) -> Time:
    """A builtin_interfaces/Time for ``seconds_value`` seconds (nanosec always in [0, 1e9))."""
    return Time(*_split(seconds_value))


def duration_from_seconds(seconds_value: float) -> Duration:
    """A builtin_interfaces/Duration for ``seconds_value`` seconds."""
    return Duration(*_split(seconds_value))


def seconds(value: Time | Duration) -> float:
    """Seconds represented by a Time or Duration."""
    return value.sec + value.nanosec * 1e-9


def now() -> Time:
    """The current wall-clock time as ROS time (what a ROS 2 node with ``use_sim_time=false`` stamps)."""
    ns = time.time_ns()
    return Time(ns // 1_000_000_000, ns % 1_000_000_000)


# vision_msgs 4.x message definitions (ros-perception/vision_msgs, ROS 2 Humble 4.1 / Jazzy 4.1),
# for registering with a rosbags typestore, which does not ship them. One copy lives in the
# detection package (it also reads these messages); the robot link uses the same text.
VISION_MSGS_DEFINITIONS: dict[str, str] = {
    name: text for name, text in MSG_DEFS.items() if name.startswith("vision_msgs/")
}


def rosbags_typestore(store: Any = None) -> Any:
    """A rosbags typestore (default ROS 2 Humble) with the vision_msgs 4.x definitions registered.

    ``store`` is a ``rosbags.typesys.Stores`` member (e.g. ``Stores.ROS2_JAZZY``). Used for writing
    rosbag2 recordings of what gazeintent publishes and for cross-checking our serialisation.
    """
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    ts = get_typestore(Stores.ROS2_HUMBLE if store is None else store)
    types: dict[str, Any] = {}
    for name, text in VISION_MSGS_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def to_rosbags(sample: Any, typestore: Any) -> Any:
    """The rosbags message equal to our IdlStruct ``sample`` (recursively, by ROS field name)."""
    import dataclasses

    import numpy as np

    cls = typestore.types[ros_type_name(type(sample))]
    kwargs: dict[str, Any] = {}
    hints = typing.get_type_hints(type(sample))
    for f in dataclasses.fields(sample):
        value = getattr(sample, f.name)
        if hasattr(value, "__idl_typename__"):
            value = to_rosbags(value, typestore)
        elif isinstance(value, list):
            args = typing.get_args(hints[f.name])  # Sequence[X] for sequences and arrays alike
            sub = args[0] if args else float
            if isinstance(sub, type) and hasattr(sub, "__idl_typename__"):
                value = [to_rosbags(v, typestore) for v in value]
            elif sub is not str:  # rosbags wants numeric sequences as numpy arrays
                value = np.asarray(value, dtype=np.float64)
        kwargs[f.name] = value
    return cls(**kwargs)
