"""Every ROS 2 message gazeintent reads, publishes or records: its definitions and its typestore.

One ``rosbags`` typestore (:func:`typestore`, ROS 2 Humble by default) holds them all. The
standard packages (``builtin_interfaces``, ``std_msgs``, ``geometry_msgs``, ``sensor_msgs``,
``trajectory_msgs``, …) come with rosbags; only what it does not ship is written out here as
``.msg`` text, in :data:`MESSAGE_DEFINITIONS`:

* ``vision_msgs`` 4.x (ros-perception/vision_msgs, Humble and later): ``BoundingBox2D.center`` is
  a ``vision_msgs/Pose2D`` with ``position`` (``Point2D``) and ``theta``. Detector topics, and the
  robot link's ``selection_detection``.
* ``yolo_msgs`` (mgonzs13/yolo_ros, formerly ``yolov8_msgs``) and ``darknet_ros_msgs``
  (leggedrobotics/darknet_ros): detector topics.
* ``gazeintent_msgs``: the session bags' own small types (``gazeintent replay``).
* ``foxglove_msgs`` (github.com/foxglove/schemas, ros2/*.msg): what Foxglove's Image panel decodes
  and draws (world video, annotations). Field names, types and order are the interface.

The DDS robot link needs the same types as cyclonedds structs: :func:`dds_class` makes one from
the typestore's definition (named the way ROS 2 names it on DDS, ``pkg::msg::dds_::Type_``, so a
ROS 2 node sees an ordinary peer), and :func:`to_rosbags` / :func:`from_rosbags` convert between
the two representations. Both encode plain little-endian CDR (XCDR1) with the same bytes.
"""

from __future__ import annotations

import dataclasses
import functools
import types as pytypes
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    "MESSAGE_DEFINITIONS",
    "DEFAULT_DISTRO",
    "typestore",
    "DdsMessage",
    "dds_class",
    "dds_type_name",
    "ros_type_name",
    "to_rosbags",
    "from_rosbags",
]

#: ``.msg`` text of every message gazeintent uses that rosbags does not ship, by ROS 2 name.
MESSAGE_DEFINITIONS: dict[str, str] = {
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
    # ---- gazeintent_msgs (session bags; times are float64 s on the eye tracker's clock)
    "gazeintent_msgs/msg/GazeSample": """\
# One gaze estimate in world-frame pixels (origin top-left).
float64 timestamp  # s, eye-tracker clock
float64 x
float64 y
float64 confidence
""",
    "gazeintent_msgs/msg/EyeEvent": """\
float64 timestamp  # s, eye-tracker clock
string kind        # blink_onset | blink_offset | aperture
float64 value      # confidence, or eyelid aperture in mm
""",
    "gazeintent_msgs/msg/FrameIndex": """\
float64 timestamp  # s, eye-tracker clock (exact; the image header stamp is rounded to ns)
int64 index
""",
    "gazeintent_msgs/msg/Detection": """\
float64 x0
float64 y0
float64 x1
float64 y1
string label
float64 score
int32 class_id
int64 track_id     # -1: not tracked
float64 unseen_s   # s since the tracker last matched a detector box to it (0: seen in the latest result)
""",
    "gazeintent_msgs/msg/DetectionArray": """\
float64 timestamp
int64 frame_index
gazeintent_msgs/Detection[] detections
""",
    "gazeintent_msgs/msg/Decision": """\
float64 timestamp
bool has_target
int64 target       # track id, valid when has_target
int64[] track_ids
float64[] distances
string method
bool has_label
string label
""",
    "gazeintent_msgs/msg/Selection": """\
float64 timestamp
int64 track_id
string label
float64 confidence
float64 closure_start
float64 closure_end
""",
    "gazeintent_msgs/msg/SourceEvent": """\
# Something the eye-tracker source reported: an outage that ended, or a new clock epoch (the
# tracker's clock went back, e.g. a restarted Pupil Capture; later timestamps are re-based).
float64 timestamp  # s, on the delivered (re-based) timeline
string kind        # outage | clock_epoch
string detail
""",
    # ---- foxglove_msgs (comments are ours)
    "foxglove_msgs/msg/Point2": """\
float64 x  # px, origin at the top-left corner of the top-left pixel
float64 y
""",
    "foxglove_msgs/msg/Color": """\
float64 r  # 0..1
float64 g
float64 b
float64 a
""",
    "foxglove_msgs/msg/CircleAnnotation": """\
builtin_interfaces/Time timestamp
foxglove_msgs/Point2 position
float64 diameter
float64 thickness
foxglove_msgs/Color fill_color
foxglove_msgs/Color outline_color
""",
    "foxglove_msgs/msg/PointsAnnotation": """\
builtin_interfaces/Time timestamp
uint8 UNKNOWN=0
uint8 POINTS=1
uint8 LINE_LOOP=2
uint8 LINE_STRIP=3
uint8 LINE_LIST=4
uint8 type
foxglove_msgs/Point2[] points
foxglove_msgs/Color outline_color
foxglove_msgs/Color[] outline_colors
foxglove_msgs/Color fill_color
float64 thickness
""",
    "foxglove_msgs/msg/TextAnnotation": """\
builtin_interfaces/Time timestamp
foxglove_msgs/Point2 position  # bottom-left of the text
string text
float64 font_size
foxglove_msgs/Color text_color
foxglove_msgs/Color background_color
""",
    "foxglove_msgs/msg/ImageAnnotations": """\
foxglove_msgs/CircleAnnotation[] circles
foxglove_msgs/PointsAnnotation[] points
foxglove_msgs/TextAnnotation[] texts
""",
    "foxglove_msgs/msg/CompressedVideo": """\
builtin_interfaces/Time timestamp
string frame_id
uint8[] data    # h264: Annex B, one access unit (frame); keyframes carry SPS and PPS
string format   # h264 | h265 | vp9 | av1
""",
}

#: The distribution whose bundled definitions :func:`typestore` starts from (a ``Stores`` name).
#: The types gazeintent puts on the wire are the same in Humble and Jazzy (checked in the tests).
DEFAULT_DISTRO = "ROS2_HUMBLE"

# Default values the upstream .msg files declare and rosbags' parsed definitions drop. They
# matter for messages built with some fields left out (an identity orientation, as in ROS).
_ROS_DEFAULTS: dict[str, dict[str, object]] = {"geometry_msgs/msg/Quaternion": {"w": 1.0}}


@functools.cache
def typestore(distro: str = DEFAULT_DISTRO) -> Typestore:
    """The rosbags typestore of ``distro`` (a ``rosbags.typesys.Stores`` name) with our definitions.

    Built once per distribution and shared: treat it as read-only (register nothing more).
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores[distro])
    types: dict[str, Any] = {}
    for name, text in MESSAGE_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


# --- the DDS side: cyclonedds structs made from the typestore's definitions ---------------------


class DdsMessage(Protocol):
    """A message as the DDS link sends and receives it: a cyclonedds struct made by :func:`dds_class`.

    Fields are attributes under their ROS names (nested messages, lists for sequences and
    arrays); every field has a default (zero, empty, or the .msg file's own default), so
    ``dds_class("std_msgs/msg/String")("hi")`` and keyword construction both work.
    """

    __msgtype__: ClassVar[str]  # the ROS 2 name, e.g. ``std_msgs/msg/String``
    __idl_typename__: ClassVar[str]  # the DDS name with dots, e.g. ``std_msgs.msg.dds_.String_``

    def __init__(self, *args: Any, **kwargs: Any) -> None: ...

    def __getattr__(self, name: str) -> Any: ...

    def serialize(self) -> bytes:
        """The sample as XCDR1 with its 4-byte encapsulation header (what DDS puts on the wire)."""
        ...

    @classmethod
    def deserialize(cls, data: bytes, has_header: bool = True) -> DdsMessage:
        """A sample from its serialised bytes."""
        ...


def _idl_types() -> Any:
    """cyclonedds' annotation types (``array[...]``, ``sequence[...]`` are indexable at run time only)."""
    from cyclonedds.idl import types

    return types


def _base_idl_type(base: str, bound: int) -> tuple[Any, Any]:
    """(cyclonedds annotation, default) for a ROS 2 primitive."""
    t = _idl_types()
    if base == "string":
        return (t.bounded_str[bound] if bound else str), ""
    if base == "bool":
        return bool, False
    numeric: dict[str, Any] = {
        "float32": t.float32, "float64": t.float64,
        "int8": t.int8, "uint8": t.uint8, "int16": t.int16, "uint16": t.uint16,
        "int32": t.int32, "uint32": t.uint32, "int64": t.int64, "uint64": t.uint64,
        "byte": t.byte, "char": t.uint8,  # ROS 2 maps byte to octet and char to uint8
    }
    if base not in numeric:
        raise TypeError(f"no DDS mapping for the ROS 2 type {base!r}")
    return numeric[base], 0.0 if base.startswith("float") else 0


def _idl_field(node: tuple[Any, Any]) -> tuple[Any, Callable[[], Any]]:
    """(cyclonedds annotation, default factory) for one rosbags field description."""
    from rosbags.interfaces import Nodetype

    kind, detail = node
    if kind == Nodetype.BASE:
        annotation, default = _base_idl_type(*detail)
        return annotation, lambda: default
    if kind == Nodetype.NAME:
        cls = dds_class(detail)
        return cls, cls
    sub, count = detail
    sub_annotation, sub_default = _idl_field(sub)
    t = _idl_types()
    if kind == Nodetype.ARRAY:
        return t.array[sub_annotation, count], lambda: [sub_default() for _ in range(count)]
    if kind == Nodetype.SEQUENCE:
        return (t.sequence[sub_annotation, count] if count else t.sequence[sub_annotation]), list
    raise TypeError(f"unsupported field kind {kind!r}")


@functools.cache
def dds_class(msgtype: str) -> type[DdsMessage]:
    """The cyclonedds struct of ``msgtype`` (e.g. ``trajectory_msgs/msg/JointTrajectory``).

    Made once from :func:`typestore`'s definition: same fields in the same order, DDS type name
    ``pkg::msg::dds_::Type_``, *final* extensibility (the ``IdlStruct`` default), so cyclonedds
    encodes it as XCDR1 with the header ``00 01 00 00`` — the bytes rosbags and ROS 2 produce.
    """
    from cyclonedds.idl import IdlStruct

    pkg, kind, name = msgtype.split("/")
    _, fields = typestore().fielddefs[msgtype]
    defaults = _ROS_DEFAULTS.get(msgtype, {})
    annotations: dict[str, Any] = {}
    body: dict[str, Any] = {"__msgtype__": msgtype, "__module__": __name__, "__qualname__": name}
    for field_name, node in fields:
        annotations[field_name], factory = _idl_field(node)
        if field_name in defaults:
            body[field_name] = dataclasses.field(default=defaults[field_name])
        else:
            body[field_name] = dataclasses.field(default_factory=factory)

    def fill(namespace: dict[str, Any]) -> None:
        namespace["__annotations__"].update(annotations)  # cyclonedds reads real types from here
        namespace.update(body)

    cls = pytypes.new_class(name, (IdlStruct,), {"typename": f"{pkg}.{kind}.dds_.{name}_"}, fill)
    made: type[DdsMessage] = dataclasses.dataclass(cls)
    return made


def dds_type_name(cls: type[DdsMessage]) -> str:
    """The DDS type name as it appears in discovery, e.g. ``trajectory_msgs::msg::dds_::JointTrajectory_``."""
    return cls.__idl_typename__.replace(".", "::")


def ros_type_name(cls: type[DdsMessage]) -> str:
    """The ROS 2 interface name, e.g. ``trajectory_msgs/msg/JointTrajectory``."""
    return cls.__msgtype__


def to_rosbags(sample: DdsMessage, store: Typestore | None = None) -> Any:
    """The rosbags message equal to the DDS ``sample`` (default store: :func:`typestore`)."""
    store = typestore() if store is None else store
    msgtype = ros_type_name(type(sample))
    _, fields = store.fielddefs[msgtype]
    return store.types[msgtype](**{name: _value_to_rosbags(getattr(sample, name), node, store) for name, node in fields})


def _value_to_rosbags(value: Any, node: tuple[Any, Any], store: Typestore) -> Any:
    from rosbags.interfaces import Nodetype

    kind, detail = node
    if kind == Nodetype.NAME:
        return to_rosbags(value, store)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        (sub_kind, sub_detail), _ = detail
        if sub_kind == Nodetype.BASE and sub_detail[0] != "string":
            # rosbags keeps numeric sequences as numpy arrays of the element type
            return np.asarray(value, dtype=_NUMPY_DTYPES[sub_detail[0]])
        return [_value_to_rosbags(v, detail[0], store) for v in value]
    return value


_NUMPY_DTYPES: dict[str, str] = {
    "bool": "bool", "byte": "uint8", "char": "uint8", "float32": "float32", "float64": "float64",
    "int8": "int8", "uint8": "uint8", "int16": "int16", "uint16": "uint16",
    "int32": "int32", "uint32": "uint32", "int64": "int64", "uint64": "uint64",
}


def from_rosbags(msg: Any) -> DdsMessage:
    """The DDS message equal to the rosbags message ``msg`` (recursively, by field)."""
    msgtype: str = msg.__msgtype__
    _, fields = typestore().fielddefs[msgtype]
    return dds_class(msgtype)(**{name: _value_from_rosbags(getattr(msg, name), node) for name, node in fields})


def _value_from_rosbags(value: Any, node: tuple[Any, Any]) -> Any:
    from rosbags.interfaces import Nodetype

    kind, detail = node
    if kind == Nodetype.NAME:
        return from_rosbags(value)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return [_value_from_rosbags(v, detail[0]) for v in value]
    if isinstance(value, np.generic):  # an element of a numpy sequence
        return value.item()
    return value
