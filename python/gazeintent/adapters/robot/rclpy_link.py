"""The ``rclpy`` robot link: the same behaviour as :class:`~gazeintent.adapters.robot.dds_link.DdsLink`
through a ROS 2 node, for machines with a sourced ROS 2 install.

rclpy is not on PyPI, so this module is only importable where ROS 2 is installed; it converts
between our cyclonedds message classes and the ROS message classes field by field (the field
names are identical by construction) and spins the node on a background executor thread.
"""

from __future__ import annotations

import dataclasses
import importlib
import threading
from typing import Any

from gazeintent.adapters.robot import messages as m
from gazeintent.adapters.robot.link import (
    DetectionCallback,
    FloatCallback,
    JointStateCallback,
    LinkError,
    LinkTopics,
    RobotLink,
    detections_callback,
)

__all__ = ["RclpyLink", "to_ros", "from_ros"]

try:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
except ImportError as exc:  # pragma: no cover - exercised only without ROS
    raise LinkError("rclpy is not importable: source a ROS 2 install or use the 'dds' backend") from exc


def _ros_class(cls: type) -> Any:
    pkg, _, name = m.ros_type_name(cls).split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def to_ros(sample: Any) -> Any:
    """Our IdlStruct message → the equivalent rclpy message (recursively, by field name)."""
    out = _ros_class(type(sample))()
    for name in sample.__dataclass_fields__:
        value = getattr(sample, name)
        if hasattr(value, "__idl_typename__"):
            value = to_ros(value)
        elif isinstance(value, list) and value and hasattr(value[0], "__idl_typename__"):
            value = [to_ros(v) for v in value]
        setattr(out, name, value)
    return out


def from_ros(msg: Any, cls: type[Any]) -> Any:
    """An rclpy message → our IdlStruct class ``cls`` (recursively, by field name)."""
    import typing

    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for name in (f.name for f in dataclasses.fields(cls)):
        value = getattr(msg, name)
        hint = hints[name]
        args = typing.get_args(hint)  # Sequence[X] for sequences and arrays (annotations stripped)
        if isinstance(hint, type) and hasattr(hint, "__idl_typename__"):
            value = from_ros(value, hint)
        elif args and isinstance(args[0], type) and hasattr(args[0], "__idl_typename__"):
            value = [from_ros(v, args[0]) for v in value]
        elif not isinstance(value, (str, int, float)):
            value = [float(v) for v in value] if args and args[0] is not str else list(value)
        kwargs[name] = value
    return cls(**kwargs)


def _qos() -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=10,
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
    )


class RclpyLink(RobotLink):
    """The ``rclpy`` backend: a ROS 2 node named ``node_name``."""

    backend = "rclpy"

    def __init__(self, topics: LinkTopics | None = None, domain_id: int | None = None,
                 node_name: str = "gazeintent", frame_id: str = "world_camera") -> None:
        super().__init__(topics)
        self.frame_id = frame_id
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = rclpy.create_node(node_name, context=self._context)
        self._pubs: dict[str, Any] = {}
        for topic, cls in (
            (self.topics.trajectory, m.JointTrajectory), (self.topics.gripper_command, m.Float64),
            (self.topics.selection, m.String), (self.topics.selection_detection, m.Detection2D),
            (self.topics.decision, m.String),
        ):
            self._pubs[topic] = self._node.create_publisher(_ros_class(cls), topic, _qos())
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._executor.spin, name="gazeintent-rclpy", daemon=True)
        self._thread.start()

    def _publish(self, topic: str, sample: Any) -> None:
        if not self._context.ok():
            raise LinkError("the rclpy link is closed")
        self._pubs[topic].publish(to_ros(sample))

    def _subscribe(self, topic: str, cls: type, callback: Any) -> None:
        self._node.create_subscription(_ros_class(cls), topic, lambda msg: callback(from_ros(msg, cls)), _qos())

    def subscribe_joint_states(self, callback: JointStateCallback) -> None:
        """Deliver every sensor_msgs/JointState on the joint states topic."""
        self._subscribe(self.topics.joint_states, m.JointState, callback)

    def subscribe_gripper_state(self, callback: FloatCallback) -> None:
        """Deliver every gripper state value."""
        self._subscribe(self.topics.gripper_state, m.Float64, lambda s: callback(float(s.data)))

    def subscribe_detections(self, topic: str, callback: DetectionCallback) -> None:
        """Deliver every vision_msgs/Detection2DArray on ``topic`` (plus converted detections)."""
        self._subscribe(topic, m.Detection2DArray, detections_callback(callback))

    def trajectory_subscriber_count(self) -> int:
        """Controllers subscribed to the trajectory topic."""
        return int(self._pubs[self.topics.trajectory].get_subscription_count())

    def close(self) -> None:
        """Stop spinning and shut the node down."""
        if self._context.ok():
            self._executor.shutdown()
            self._node.destroy_node()
            rclpy.shutdown(context=self._context)
