"""Detector-topic adapters on real CDR round-trips through rosbags' serializer."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from gazeintent.adapters.detection import (
    detections_to_detection2d_array,
    from_darknet_bounding_boxes,
    from_detection2d_array,
    from_detector_message,
    from_yolo_detection_array,
)
from gazeintent.adapters.ros_messages import MESSAGE_DEFINITIONS, typestore
from gazeintent.method.types import Detection


@pytest.fixture(scope="module")
def ts():  # noqa: ANN201
    return typestore()


def _roundtrip(ts, msg, typename: str):  # noqa: ANN001, ANN202
    raw = ts.serialize_cdr(msg, typename)
    assert len(raw) > 20
    return ts.deserialize_cdr(raw, typename)


def _header(ts, sec: int = 12, frame: str = "world_camera"):  # noqa: ANN001, ANN202
    T = ts.types
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=500), frame_id=frame)


def test_all_definitions_register(ts) -> None:  # noqa: ANN001
    for name in MESSAGE_DEFINITIONS:
        assert name in ts.types


def test_vision_msgs_roundtrip_and_inverse(ts) -> None:  # noqa: ANN001
    dets = [
        Detection(100.0, 50.0, 180.0, 210.0, label="cup", score=0.86, class_id=41, track_id=3),
        Detection(300.5, 20.25, 340.0, 90.0, label="bottle", score=0.4, class_id=39),
    ]
    msg = detections_to_detection2d_array(dets, stamp=12.25, frame_id="world", typestore=ts)
    back = _roundtrip(ts, msg, "vision_msgs/msg/Detection2DArray")
    assert back.header.stamp.sec == 12 and back.header.stamp.nanosec == 250_000_000
    assert back.detections[0].bbox.center.position.x == pytest.approx(140.0)
    got = from_detection2d_array(back)
    assert got == dets  # same boxes, labels, ids, scores and track ids
    assert from_detector_message(back) == dets
    # the namespace builder gives the same attribute tree
    assert from_detection2d_array(detections_to_detection2d_array(dets)) == dets


def test_vision_msgs_class_id_as_name_and_best_hypothesis(ts) -> None:  # noqa: ANN001
    T = ts.types
    pose = T["geometry_msgs/msg/PoseWithCovariance"](
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=np.zeros(36))
    hyps = [T["vision_msgs/msg/ObjectHypothesisWithPose"](
                hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=c, score=s), pose=pose)
            for c, s in (("bottle", 0.3), ("scissors", 0.7), ("67", 0.5))]
    center = T["vision_msgs/msg/Pose2D"](position=T["vision_msgs/msg/Point2D"](x=50.0, y=60.0), theta=0.0)
    bbox = T["vision_msgs/msg/BoundingBox2D"](center=center, size_x=20.0, size_y=10.0)
    d2d = T["vision_msgs/msg/Detection2D"](header=_header(ts), results=hyps, bbox=bbox, id="tracker-a")
    msg = T["vision_msgs/msg/Detection2DArray"](header=_header(ts), detections=[d2d])
    (d,) = from_detection2d_array(_roundtrip(ts, msg, "vision_msgs/msg/Detection2DArray"))
    assert (d.label, d.class_id, d.score) == ("scissors", 76, 0.7)
    assert (d.x0, d.y0, d.x1, d.y1) == (40.0, 55.0, 60.0, 65.0)
    assert d.track_id is None  # non-numeric tracker id


def _yolo_detection(ts, class_id: int, name: str, score: float, cx: float, cy: float, w: float, h: float, tid: str):  # noqa: ANN001, ANN202
    T = ts.types
    P2, V2 = T["yolo_msgs/msg/Point2D"], T["yolo_msgs/msg/Vector2"]
    bbox = T["yolo_msgs/msg/BoundingBox2D"](center=T["yolo_msgs/msg/Pose2D"](position=P2(x=cx, y=cy), theta=0.0),
                                           size=V2(x=w, y=h))
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                       orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    bbox3d = T["yolo_msgs/msg/BoundingBox3D"](center=pose, size=T["yolo_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0), frame_id="")
    return T["yolo_msgs/msg/Detection"](
        class_id=class_id, class_name=name, score=score, id=tid, bbox=bbox, bbox3d=bbox3d,
        mask=T["yolo_msgs/msg/Mask"](height=0, width=0, data=[P2(x=1.0, y=2.0)]),
        keypoints=T["yolo_msgs/msg/KeyPoint2DArray"](data=[]),
        keypoints3d=T["yolo_msgs/msg/KeyPoint3DArray"](data=[], frame_id=""))


def test_yolo_msgs_roundtrip(ts, caplog: pytest.LogCaptureFixture) -> None:  # noqa: ANN001
    T = ts.types
    msg = T["yolo_msgs/msg/DetectionArray"](header=_header(ts), detections=[
        _yolo_detection(ts, 67, "cell phone", 0.77, 820.0, 900.0, 200.0, 460.0, "7"),
        _yolo_detection(ts, 0, "my_custom_thing", 0.5, 10.0, 10.0, 4.0, 4.0, ""),
        _yolo_detection(ts, 41, "cup", 0.6, 10.0, 10.0, 0.0, 4.0, "9"),  # empty box: skipped
    ])
    back = _roundtrip(ts, msg, "yolo_msgs/msg/DetectionArray")
    with caplog.at_level(logging.WARNING):
        got = from_yolo_detection_array(back)
    assert "empty box" in caplog.text
    assert len(got) == 2
    phone, custom = got
    assert (phone.label, phone.class_id, phone.track_id) == ("cell phone", 67, 7)
    assert (phone.x0, phone.y0, phone.x1, phone.y1) == (720.0, 670.0, 920.0, 1130.0)
    # a custom model's class 0 is not COCO "person": the name wins, id unknown to COCO
    assert (custom.label, custom.class_id, custom.track_id) == ("my_custom_thing", -1, None)
    assert from_detector_message(back) == got


def test_darknet_ros_msgs_roundtrip(ts) -> None:  # noqa: ANN001
    T = ts.types
    BB = T["darknet_ros_msgs/msg/BoundingBox"]
    msg = T["darknet_ros_msgs/msg/BoundingBoxes"](header=_header(ts), image_header=_header(ts, 11), bounding_boxes=[
        BB(probability=0.91, xmin=10, ymin=20, xmax=110, ymax=220, id=62, Class="tvmonitor"),
        BB(probability=0.55, xmin=5, ymin=5, xmax=50, ymax=60, id=41, Class="cup"),
    ])
    back = _roundtrip(ts, msg, "darknet_ros_msgs/msg/BoundingBoxes")
    got = from_darknet_bounding_boxes(back)
    assert [(d.label, d.class_id, d.score, d.track_id) for d in got] == [("tv", 62, 0.91, None), ("cup", 41, 0.55, None)]
    assert (got[0].x0, got[0].y1) == (10.0, 220.0)
    assert from_detector_message(back) == got


def test_wrong_message_type_names_the_missing_field() -> None:
    from types import SimpleNamespace

    with pytest.raises(TypeError, match="bbox.size_x"):
        no_size = SimpleNamespace(bbox=SimpleNamespace(center=SimpleNamespace(position=SimpleNamespace(x=1, y=2))))
        from_detection2d_array(SimpleNamespace(detections=[no_size]))
    with pytest.raises(TypeError, match="not a known detector message"):
        from_detector_message(SimpleNamespace(foo=1))
    assert from_detector_message(SimpleNamespace(detections=[])) == []


def test_non_finite_entries_are_skipped(caplog: pytest.LogCaptureFixture) -> None:
    from types import SimpleNamespace as NS

    box = NS(probability=float("nan"), xmin=0, ymin=0, xmax=10, ymax=10, id=41, Class="cup")
    with caplog.at_level(logging.WARNING):
        assert from_darknet_bounding_boxes(NS(bounding_boxes=[box])) == []
    assert "non-finite" in caplog.text
