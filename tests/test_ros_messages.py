"""One home for ROS 2 messages: every definition registered once, and the bytes on the wire pinned.

``tests/data/ros_messages_cdr.json`` holds the CDR bytes (hex) of every message type gazeintent
publishes on the robot link or writes into a session bag, made from fixed values (through the
functions that publish or record them, where there are such). They were computed before the
definitions moved into :mod:`gazeintent.adapters.ros_messages` (from the hand-written cyclonedds
structs and the recorder's own typestore), so a peer or a bag of an older version still reads what
this one sends. Frames' JPEG bytes are OpenCV's, not ours, and are left out.
"""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gazeintent.adapters import ros_messages
from gazeintent.adapters.detection.ros_adapters import detections_to_detection2d_array
from gazeintent.adapters.recording import TOPICS, BagWriter, Detections, SourceEvent
from gazeintent.adapters.robot import messages as m
from gazeintent.adapters.robot.config import Waypoint
from gazeintent.adapters.robot.executor import build_trajectory, hold_trajectory
from gazeintent.adapters.robot.link import UR_JOINT_NAMES, decision_json, selection_detection, selection_json
from gazeintent.method.types import Decision, Detection, EyeEvent, EyeEventKind, Frame, GazeSample, Selection

EXPECTED: dict[str, str] = json.loads((Path(__file__).parent / "data" / "ros_messages_cdr.json").read_text())
PKG = Path(ros_messages.__file__).resolve().parents[1]

T0 = 1_765_000_000.25
SEL = Selection(T0, 7, "cup", 0.91, T0 - 0.6, T0 - 0.05)
DET = Detection(100.0, 50.0, 180.5, 210.25, "cup", 0.86, 41, 7)
BOOK = Detection(5.0, 6.0, 20.0, 30.0, "book", 0.5, 73, None)
DEC = Decision(T0, 7, {7: 0.125, 9: math.inf}, "emd", "cup")
WAYPOINTS = [Waypoint((0.1, -1.2, 1.3, -1.4, -1.5, 0.6), 0.4), Waypoint((0.2, -1.1, 1.2, -1.3, -1.6, 0.7), 0.85)]


def _link_messages() -> dict[str, m.Message]:
    """What the robot link (and robot-sim) publish, built by the functions that publish them."""
    stamp = m.Time(1_765_000_000, 123_456_789)
    samples = {
        "std_msgs/String selection": m.String(selection_json(SEL)),
        "std_msgs/String decision": m.String(decision_json(DEC)),
        "std_msgs/Float64 gripper": m.Float64(0.8),
        "vision_msgs/Detection2D selection": selection_detection(SEL, DET, stamp=stamp),
        # the box and the pose left at their defaults (size 0, identity orientation)
        "vision_msgs/Detection2D selection without box": selection_detection(SEL, None, frame_id="cam", stamp=stamp),
        "vision_msgs/Detection2DArray": m.Detection2DArray(header=m.Header(stamp=stamp, frame_id="cam"),
                                                          detections=[selection_detection(SEL, DET, stamp=stamp)]),
        "trajectory_msgs/JointTrajectory": build_trajectory(UR_JOINT_NAMES, WAYPOINTS),
        "trajectory_msgs/JointTrajectory hold": hold_trajectory(UR_JOINT_NAMES, WAYPOINTS[0].positions),
        "sensor_msgs/JointState": m.JointState(header=m.Header(stamp=stamp, frame_id=""), name=list(UR_JOINT_NAMES),
                                               position=list(WAYPOINTS[1].positions),
                                               velocity=[0.0, 0.5, 0.0, 0.0, 0.25, 0.0], effort=[]),
    }
    return samples


def _bag_messages(tmp_path: Path) -> dict[str, bytes]:
    """The first message on every topic of a session bag, as the recorder wrote it."""
    path = tmp_path / "bag"
    with BagWriter(path, video="jpeg", flush_interval=1000.0, annotations=False) as w:
        for i in range(5):
            w.write(GazeSample(T0 + i * 0.01, 30.0 + i, 20.0, 0.9))
        w.write(EyeEvent(T0 + 0.05, EyeEventKind.BLINK_ONSET, 0.8))
        w.write(Detections(T0 + 0.06, 3, (DET, BOOK)))
        w.write(DEC)
        w.write(SEL)
        w.write(SourceEvent(T0 + 0.07, "outage", "2.5 s"))
        w.write(Frame(T0 + 0.08, 3, np.zeros((48, 64, 3), np.uint8)))  # and its index
    out: dict[str, bytes] = {}
    with Reader(path) as r:
        for conn, _, raw in r.messages():
            if conn.topic != TOPICS["frame"][0]:
                out.setdefault(conn.msgtype, bytes(raw))
    return out


def _annotations(s: dict[str, Any], stamp: Any) -> Any:
    """An ImageAnnotations with every field set (what the recorder draws depends on the overlay)."""
    p2, col = s["foxglove_msgs/msg/Point2"], s["foxglove_msgs/msg/Color"]
    red, clear = col(r=1.0, g=0.0, b=0.0, a=1.0), col(r=0.0, g=0.0, b=0.0, a=0.0)
    pa = s["foxglove_msgs/msg/PointsAnnotation"]
    return s["foxglove_msgs/msg/ImageAnnotations"](
        circles=[s["foxglove_msgs/msg/CircleAnnotation"](timestamp=stamp, position=p2(x=12.5, y=30.0), diameter=8.0,
                                                         thickness=2.0, fill_color=red, outline_color=clear)],
        points=[pa(timestamp=stamp, type=pa.LINE_LOOP, points=[p2(x=1.0, y=2.0), p2(x=30.0, y=2.0), p2(x=30.0, y=40.0)],
                   outline_color=red, outline_colors=[red, clear], fill_color=clear, thickness=3.0)],
        texts=[s["foxglove_msgs/msg/TextAnnotation"](timestamp=stamp, position=p2(x=5.0, y=45.0), text="#7 cup d=0.125",
                                                     font_size=12.0, text_color=red, background_color=clear)])


def _typestore_messages() -> dict[str, bytes]:
    """Frame and annotation messages with fixed values, and the inverse detection adapter."""
    ts = ros_messages.typestore()
    s = ts.types
    stamp = s["builtin_interfaces/msg/Time"](sec=1_765_000_000, nanosec=123_456_789)
    msgs = {
        "foxglove_msgs/msg/ImageAnnotations": _annotations(s, stamp),
        "foxglove_msgs/msg/CompressedVideo": s["foxglove_msgs/msg/CompressedVideo"](
            timestamp=stamp, frame_id="world_camera", data=np.arange(10, dtype=np.uint8), format="h264"),
        "sensor_msgs/msg/CompressedImage": s["sensor_msgs/msg/CompressedImage"](
            header=s["std_msgs/msg/Header"](stamp=stamp, frame_id="world_camera"), format="jpeg",
            data=np.arange(7, dtype=np.uint8)),
        "vision_msgs/msg/Detection2DArray from detections": detections_to_detection2d_array(
            [DET, Detection(5.0, 6.0, 20.0, 30.0, "book", 0.5, -1, None)], stamp=T0, frame_id="world", typestore=ts),
    }
    return {name: bytes(ts.serialize_cdr(msg, msg.__msgtype__)) for name, msg in msgs.items()}


def test_every_published_and_recorded_message_keeps_its_bytes(tmp_path: Path) -> None:
    link = {name: msg.serialize() for name, msg in _link_messages().items()}
    got = link | _bag_messages(tmp_path) | _typestore_messages()
    assert sorted(got) == sorted(EXPECTED), "the set of message types changed: update the pinned bytes knowingly"
    changed = [name for name in EXPECTED if got[name].hex() != EXPECTED[name]]
    assert not changed, "\n".join(f"{n}:\n  was {EXPECTED[n]}\n  now {got[n].hex()}" for n in changed)


def test_link_messages_decode_back_to_themselves() -> None:
    for name, msg in _link_messages().items():
        raw = msg.serialize()
        assert type(msg).deserialize(raw) == msg, name
        assert ros_messages.typestore().serialize_cdr(m.to_rosbags(msg), m.ros_type_name(type(msg))) == raw, name


def _definition_keys() -> list[str]:
    """The keys of the MESSAGE_DEFINITIONS literal as written (a dict silently keeps the last twin)."""
    tree = ast.parse(Path(ros_messages.__file__).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", None) == "MESSAGE_DEFINITIONS":
            assert isinstance(node.value, ast.Dict)
            return [k.value for k in node.value.keys if isinstance(k, ast.Constant)]
    raise AssertionError("MESSAGE_DEFINITIONS not found")


def test_every_definition_is_written_once_and_not_bundled_by_rosbags() -> None:
    keys = _definition_keys()
    assert len(keys) == len(ros_messages.MESSAGE_DEFINITIONS)
    assert len(set(keys)) == len(keys), sorted(k for k in keys if keys.count(k) > 1)
    for distro in (Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY):
        bundled = set(get_typestore(distro).fielddefs)
        assert not bundled & set(keys), f"rosbags ships these for {distro.name}: {sorted(bundled & set(keys))}"
    for name, text in ros_messages.MESSAGE_DEFINITIONS.items():
        assert list(get_types_from_msg(text, name)) == [name]  # one text, one type


@pytest.mark.parametrize("distro", ["ROS2_HUMBLE", "ROS2_JAZZY"])
def test_one_typestore_per_distribution_holds_everything(distro: str) -> None:
    ts = ros_messages.typestore(distro)
    assert ros_messages.typestore(distro) is ts  # built once
    assert set(ros_messages.MESSAGE_DEFINITIONS) <= set(ts.types)
    for msgtype in {*(t for _, t in TOPICS.values()), *m.ROS_TYPE_NAMES.values()}:
        assert msgtype in ts.types, msgtype


def test_no_other_module_defines_messages() -> None:
    """Typestores, .msg parsing and DDS structs are made in ros_messages only."""
    makers = {"get_types_from_msg", "get_types_from_idl", "get_typestore", "IdlStruct", "make_idl_struct"}
    offenders = []
    for path in sorted(PKG.rglob("*.py")):
        if path.name == "ros_messages.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in ("rosbags", "cyclonedds"):
                offenders += [f"{path.relative_to(PKG)}: imports {a.name}" for a in node.names if a.name in makers]
    assert not offenders, offenders


def test_dds_structs_follow_the_typestore_definitions() -> None:
    ts = ros_messages.typestore()
    for cls, msgtype in m.ROS_TYPE_NAMES.items():
        assert cls is ros_messages.dds_class(msgtype)  # one class per type
        assert list(cls.__dataclass_fields__) == [name for name, _ in ts.fielddefs[msgtype][1]], msgtype
        assert m.dds_type_name(cls) == msgtype.replace("/msg/", "::msg::dds_::") + "_"
    assert m.Quaternion().w == 1.0  # the .msg file's default, which rosbags' definitions drop
    sample = m.JointState(header=m.Header(stamp=m.Time(3, 4)), name=["a"], position=[1.5])
    assert ros_messages.from_rosbags(m.to_rosbags(sample)) == sample
