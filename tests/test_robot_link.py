"""The link factory, the none backend, topic naming and the JSON payloads."""

from __future__ import annotations

import importlib.util
import json
import logging
import math
import os

import pytest

from gazeintent.adapters.robot import LinkError, LinkTopics, make_link, use_loopback
from gazeintent.adapters.robot import link as link_mod
from gazeintent.adapters.robot.link import (
    dds_topic_name,
    decision_json,
    loopback_config_path,
    selection_detection,
    selection_json,
)
from gazeintent.method.types import Decision, Detection, Selection

use_loopback()

RCLPY = importlib.util.find_spec("rclpy") is not None


@pytest.mark.skipif(RCLPY, reason="rclpy is installed here; the fallback only applies without it")
def test_auto_picks_dds_without_rclpy() -> None:
    link = make_link("auto", domain_id=201)
    try:
        assert link.backend == "dds"
        assert link.domain_id == 201
    finally:
        link.close()


@pytest.mark.skipif(RCLPY, reason="rclpy is installed here")
def test_asking_for_rclpy_without_ros_is_a_clear_error() -> None:
    with pytest.raises(LinkError, match=r"'rclpy' requested but 'import rclpy' fails: source a ROS 2 install"):
        make_link("rclpy")


def test_unknown_backend() -> None:
    with pytest.raises(LinkError, match="unknown robot link backend 'ros1'"):
        make_link("ros1")


def test_none_link_logs_and_receives_nothing(caplog: pytest.LogCaptureFixture) -> None:
    link = make_link("none")
    sel = Selection(10.0, 3, "cup", 0.9, 9.0, 9.5)
    with caplog.at_level("INFO"):
        link.publish_selection(sel)
        link.publish_gripper(0.5)
    assert [t for t, _ in link.sent] == ["/gazeintent/selection", "/gazeintent/selection_detection",
                                         "/gazeintent/gripper_command"]
    assert "would publish on /gazeintent/selection" in caplog.text
    assert link.trajectory_subscriber_count() == 0
    assert not link.wait_for_trajectory_subscriber(0.05)
    link.close()
    with pytest.raises(LinkError, match="closed"):
        link.publish_gripper(0.1)


def test_topic_names() -> None:
    assert dds_topic_name("/scaled_joint_trajectory_controller/joint_trajectory") == (
        "rt/scaled_joint_trajectory_controller/joint_trajectory"
    )
    with pytest.raises(ValueError, match="absolute ROS 2 name"):
        LinkTopics(trajectory="joint_trajectory")
    with pytest.raises(ValueError, match="characters ROS 2 does not allow"):
        LinkTopics(selection="/gaze intent")


def test_ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert link_mod.ros_domain_id() == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert link_mod.ros_domain_id() == 42
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    with pytest.raises(LinkError, match="0..232"):
        link_mod.ros_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(LinkError, match="must be an integer"):
        link_mod.ros_domain_id()


def test_use_loopback_respects_an_existing_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CYCLONEDDS_URI", "file:///etc/mine.xml")
    assert use_loopback() == "file:///etc/mine.xml"
    monkeypatch.delenv("CYCLONEDDS_URI")
    uri = use_loopback()
    assert uri == "file://" + loopback_config_path() and os.path.isfile(loopback_config_path())
    text = open(loopback_config_path()).read()
    assert '<NetworkInterface address="127.0.0.1"/>' in text and "<AllowMulticast>false</AllowMulticast>" in text
    assert '<Peer address="127.0.0.1"/>' in text


def test_selection_payloads() -> None:
    sel = Selection(12.5, 7, "cup", 0.83, 11.9, 12.45)
    payload = json.loads(selection_json(sel))
    assert payload == {"type": "selection", "label": "cup", "track_id": 7, "confidence": 0.83, "timestamp": 12.5,
                       "closure_start": 11.9, "closure_end": 12.45}
    det = selection_detection(sel, Detection(100, 50, 180, 170, "cup", 0.9, 41, 7), frame_id="cam")
    assert det.id == "7" and det.header.frame_id == "cam"
    assert det.results[0].hypothesis.class_id == "cup" and det.results[0].hypothesis.score == 0.83
    assert (det.bbox.center.position.x, det.bbox.center.position.y, det.bbox.size_x, det.bbox.size_y) == (140, 110, 80, 120)
    with pytest.raises(ValueError, match="selection.confidence must be finite"):
        selection_json(Selection(1.0, 1, "cup", math.nan, 0.0, 0.5))


def test_decision_payload_maps_inf_to_null() -> None:
    d = Decision(3.0, 2, {2: 0.4, 5: math.inf}, "emd", "cup")
    assert json.loads(decision_json(d))["distances"] == {"2": 0.4, "5": None}


def test_subscribe_detections_delivers_messages_over_dds() -> None:
    """A detector's Detection2DArray on a DDS topic reaches the callback, converted to detections."""
    import random
    import threading

    from gazeintent.adapters.robot import messages as m
    from gazeintent.adapters.robot.dds_link import DdsNode

    domain = random.randint(50, 200)
    link = make_link("dds", domain_id=domain)
    detector = DdsNode(domain)  # stands in for e.g. ultralytics_ros, in the same process
    got: list[tuple[object, object]] = []
    arrived = threading.Event()

    def on_detections(msg: object, detections: object) -> None:
        got.append((msg, detections))
        arrived.set()

    try:
        link.subscribe_detections("/yolo/detections", on_detections)
        msg = m.Detection2DArray(
            header=m.Header(stamp=m.Time(5, 0), frame_id="cam"),
            detections=[m.Detection2D(
                results=[m.ObjectHypothesisWithPose(hypothesis=m.ObjectHypothesis(class_id="cup", score=0.9))],
                bbox=m.BoundingBox2D(center=m.Pose2D(m.Point2D(100.0, 60.0)), size_x=40.0, size_y=20.0),
                id="3",
            )],
        )
        for _ in range(100):  # publish until the reader has matched (discovery takes a moment)
            detector.publish("/yolo/detections", msg)
            if arrived.wait(0.05):
                break
        assert got, "no Detection2DArray arrived"
        received, detections = got[0]
        assert received == msg
        assert isinstance(detections, list) and len(detections) == 1
        d = detections[0]
        assert d.label == "cup" and (d.x0, d.y0, d.x1, d.y1) == (80.0, 50.0, 120.0, 70.0)
    finally:
        detector.close()
        link.close()


def test_a_message_that_is_no_detection_array_reaches_the_callback_unconverted(caplog: pytest.LogCaptureFixture) -> None:
    from gazeintent.adapters.robot import messages as m
    from gazeintent.adapters.robot.link import detections_callback

    got: list[tuple[object, object]] = []
    on_message = detections_callback(lambda msg, dets: got.append((msg, dets)))
    wrong = m.String("not a Detection2DArray")
    with caplog.at_level(logging.WARNING):
        on_message(wrong)
    assert got == [(wrong, None)]
    assert "could not convert Detection2DArray" in caplog.text
