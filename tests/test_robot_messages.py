"""Every ROS 2 message gazeintent publishes serialises to the same bytes as rosbags' serializer.

rosbags is an independent implementation of ROS 2 CDR with its own copies of the Humble and Jazzy
message definitions; equality of the full serialised sample (encapsulation header + payload) for
both distributions is what makes the DDS link interoperable. The wire test at the end checks the
bytes DDS actually delivers, not just what ``serialize()`` returns.
"""

from __future__ import annotations

import random
import time
from typing import Any

import pytest
from rosbags.typesys import Stores

from gazeintent.adapters import ros_messages
from gazeintent.adapters.robot import messages as m
from gazeintent.adapters.robot.link import use_loopback

use_loopback()

STORES = [Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY]


def typestore(store: Stores) -> Any:
    """gazeintent's typestore for that distribution (vision_msgs 4.x registered: rosbags does not ship it)."""
    return ros_messages.typestore(store.name)


def to_rosbags(sample: Any, ts: Any) -> Any:
    return m.to_rosbags(sample, ts)


def rosbags_bytes(sample: Any, store: Stores) -> bytes:
    ts = typestore(store)
    return bytes(ts.serialize_cdr(to_rosbags(sample, ts), m.ros_type_name(type(sample))))


def stamp() -> m.Message:
    return m.Time(1_765_000_000, 123_456_789)


def samples() -> dict[str, Any]:
    """One realistic, fully populated instance of every type we publish or read."""
    rng = random.Random(7)
    joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    det = m.Detection2D(
        header=m.Header(stamp=stamp(), frame_id="world_camera"),
        results=[
            m.ObjectHypothesisWithPose(
                hypothesis=m.ObjectHypothesis(class_id="cup", score=0.87),
                pose=m.PoseWithCovariance(
                    pose=m.Pose(m.Point(0.1, -0.2, 0.3), m.Quaternion(0.0, 0.0, 0.38, 0.92)),
                    covariance=[rng.uniform(-1, 1) for _ in range(36)],
                ),
            ),
            m.ObjectHypothesisWithPose(hypothesis=m.ObjectHypothesis(class_id="bottle", score=0.05)),
        ],
        bbox=m.BoundingBox2D(center=m.Pose2D(m.Point2D(321.5, 240.25), 0.1), size_x=80.0, size_y=120.5),
        id="17",
    )
    return {
        "String": m.String('{"label": "cup", "track_id": 17}'),
        "String_empty": m.String(""),
        "Float64": m.Float64(0.8),
        "Detection2D": det,
        "Detection2DArray": m.Detection2DArray(header=m.Header(stamp=stamp(), frame_id="cam"),
                                               detections=[det, m.Detection2D(id="a")]),
        "JointTrajectory": m.JointTrajectory(
            header=m.Header(stamp=m.Time(0, 0), frame_id=""),
            joint_names=joints,
            points=[
                m.JointTrajectoryPoint(positions=[rng.uniform(-3, 3) for _ in joints],
                                       time_from_start=m.duration_from_seconds(0.5)),
                m.JointTrajectoryPoint(
                    positions=[rng.uniform(-3, 3) for _ in joints], velocities=[0.0] * 6, accelerations=[],
                    effort=[], time_from_start=m.duration_from_seconds(1.25),
                ),
            ],
        ),
        "JointState": m.JointState(
            header=m.Header(stamp=stamp(), frame_id=""), name=joints,
            position=[rng.uniform(-3, 3) for _ in joints], velocity=[0.1] * 6, effort=[],
        ),
        "GeometryPose2D": m.GeometryPose2D(1.0, 2.0, 0.5),
    }


@pytest.mark.parametrize("store", STORES, ids=lambda s: s.name)
@pytest.mark.parametrize("name", list(samples()))
def test_bytes_equal_rosbags(name: str, store: Stores) -> None:
    sample = samples()[name]
    ours = sample.serialize()
    theirs = rosbags_bytes(sample, store)
    assert ours[:4] == b"\x00\x01\x00\x00", "expected the XCDR1 little-endian encapsulation header"
    assert ours == theirs, f"{name}: cyclonedds {ours.hex()} != rosbags {theirs.hex()}"
    # And back: rosbags' bytes decode to the same message with our types.
    assert type(sample).deserialize(theirs) == sample


def test_humble_and_jazzy_agree_on_these_types() -> None:
    """The published types have the same definition in Humble and Jazzy (so one encoding fits both)."""
    humble, jazzy = typestore(Stores.ROS2_HUMBLE), typestore(Stores.ROS2_JAZZY)
    for cls in m.ROS_TYPE_NAMES:
        name = m.ros_type_name(cls)
        assert humble.generate_msgdef(name) == jazzy.generate_msgdef(name), name


def test_dds_names_follow_ros_conventions() -> None:
    assert m.dds_type_name(m.JointTrajectory) == "trajectory_msgs::msg::dds_::JointTrajectory_"
    assert m.dds_type_name(m.Detection2D) == "vision_msgs::msg::dds_::Detection2D_"
    assert m.ros_type_name(m.JointState) == "sensor_msgs/msg/JointState"
    for cls in m.ROS_TYPE_NAMES:
        pkg, kind, dds, typ = m.dds_type_name(cls).split("::")
        assert kind == "msg" and dds == "dds_" and typ.endswith("_"), cls


@pytest.mark.parametrize("value", [0.0, 1.5, 2.999999999, 1e-9, 123456.000000001])
def test_duration_split(value: float) -> None:
    d = m.duration_from_seconds(value)
    assert 0 <= d.nanosec < 1_000_000_000
    assert abs(m.seconds(d) - value) <= 1e-9


def test_time_rejects_nan() -> None:
    with pytest.raises(ValueError, match="finite"):
        m.duration_from_seconds(float("nan"))


def test_wire_bytes_equal_rosbags() -> None:
    """What a DDS reader receives off the wire is byte-identical to rosbags' serialisation."""
    from cyclonedds.domain import DomainParticipant

    from gazeintent.adapters.robot.dds_link import DdsNode
    from gazeintent.apps.probe import RawCapture

    domain = random.randint(50, 200)
    node = DdsNode(domain)
    reader_participant = DomainParticipant(domain)
    try:
        cases = {"/test/trajectory": samples()["JointTrajectory"], "/test/detection": samples()["Detection2D"],
                 "/test/string": samples()["String"], "/test/float": samples()["Float64"],
                 "/test/joint_states": samples()["JointState"]}
        captures = {topic: RawCapture(reader_participant, topic, type(s)) for topic, s in cases.items()}
        for topic, s in cases.items():
            node.writer(topic, type(s))
        deadline = time.monotonic() + 5
        while any(c.writer_count() == 0 for c in captures.values()) and time.monotonic() < deadline:
            time.sleep(0.02)
        for topic, s in cases.items():
            node.publish(topic, s)
        for topic, s in cases.items():
            assert captures[topic].wait_for(1, 5.0), f"nothing arrived on {topic}"
            wire = captures[topic].samples[0][1]
            for store in STORES:
                theirs = rosbags_bytes(s, store)
                # Cyclone pads the serialised sample to a multiple of 4 bytes on the wire (CDR
                # readers ignore trailing padding); apart from that the bytes must be identical.
                assert wire[: len(theirs)] == theirs, f"{topic} ({store.name}): {wire.hex()} vs {theirs.hex()}"
                padding = wire[len(theirs):]
                assert padding == b"\x00" * len(padding) and len(padding) < 4 and len(wire) % 4 == 0, padding
                assert type(s).deserialize(wire) == s
    finally:
        node.close()
