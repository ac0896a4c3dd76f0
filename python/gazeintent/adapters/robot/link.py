"""The robot link: a small interface between gazeintent and a ROS 2 robot.

Backends (chosen by :func:`gazeintent.adapters.robot.make_link`, which sits in the package because
it needs every backend and every backend needs this interface):

* ``dds``   — ROS 2 over DDS with the ``cyclonedds`` wheel, no ROS install needed (:mod:`.dds_link`);
* ``rclpy`` — a ROS 2 node through rclpy when a ROS 2 install is sourced (:mod:`.rclpy_link`);
* ``none``  — logs what would be sent and receives nothing (:mod:`.none_link`);
* ``auto``  — ``rclpy`` if ``import rclpy`` works, else ``dds``.

Everything on the wire is a topic (services and actions do not interoperate across DDS vendors).
"""

from __future__ import annotations

import abc
import importlib.util
import json
import logging
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING, Any

from gazeintent.adapters.detection.ros_adapters import from_detection2d_array
from gazeintent.method.types import Decision, Detection, Selection

if TYPE_CHECKING:  # the messages need cyclonedds ([ros]); imported where a message is built
    from gazeintent.adapters.robot import messages as m

__all__ = [
    "UR_JOINT_NAMES",
    "LinkTopics",
    "RobotLink",
    "LinkError",
    "use_loopback",
    "loopback_config_path",
    "ros_domain_id",
    "selection_json",
    "selection_detection",
    "decision_json",
]

log = logging.getLogger(__name__)

#: Joint names of Universal Robots arms in the ROS 2 driver, in controller order.
UR_JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

BACKENDS = ("auto", "dds", "rclpy", "none")


class LinkError(RuntimeError):
    """The robot link could not be created or used (missing backend, DDS failure, closed link)."""


@dataclass(frozen=True)
class LinkTopics:
    """ROS 2 topic names (ROS style, leading ``/``) the link uses."""

    trajectory: str = "/scaled_joint_trajectory_controller/joint_trajectory"
    joint_states: str = "/joint_states"
    gripper_command: str = "/gazeintent/gripper_command"
    gripper_state: str = "/gazeintent/gripper_state"
    selection: str = "/gazeintent/selection"
    selection_detection: str = "/gazeintent/selection_detection"
    decision: str = "/gazeintent/method/decision"

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            check_topic_name(value, what=f"topic {name!r}")


def check_topic_name(name: str, what: str = "topic") -> None:
    """Raise ``ValueError`` unless ``name`` is an absolute ROS 2 topic name like ``/a/b_c``."""
    if not isinstance(name, str) or not name.startswith("/") or name.endswith("/") or "//" in name:
        raise ValueError(f"{what} must be an absolute ROS 2 name like '/joint_states', got {name!r}")
    allowed = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_/")
    bad = sorted(set(name) - allowed)
    if bad:
        raise ValueError(f"{what} {name!r} contains characters ROS 2 does not allow: {''.join(bad)!r}")


def dds_topic_name(ros_name: str) -> str:
    """The DDS topic name ROS 2 uses for a ROS topic: ``/joint_states`` → ``rt/joint_states``."""
    check_topic_name(ros_name)
    return "rt" + ros_name


def ros_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment (0 when unset), validated to 0..232 as ROS 2 requires."""
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise LinkError(f"ROS_DOMAIN_ID must be an integer, got {raw!r}") from None
    if not 0 <= value <= 232:
        raise LinkError(f"ROS_DOMAIN_ID must be in 0..232, got {value}")
    return value


def loopback_config_path() -> str:
    """Path of the shipped loopback-only Cyclone DDS configuration (``cyclonedds_loopback.xml``).

    It holds the same settings as ``--localhost`` / ``make_link(..., localhost=True)``; gazeintent
    itself does not need it any more. It is for other Cyclone DDS programs that should join
    gazeintent over loopback (``CYCLONEDDS_URI=file://<this path>``).
    """
    return str(resources.files("gazeintent.adapters.robot").joinpath("cyclonedds_loopback.xml"))


def use_loopback(force: bool = False) -> str:
    """Point Cyclone DDS at the shipped loopback config unless ``CYCLONEDDS_URI`` is already set.

    Kept for scripts written before ``localhost=True``; prefer that (or ``--localhost``), which
    also holds when ``CYCLONEDDS_URI`` is set. Must run before the first DDS participant of the
    domain is created. Returns the value of ``CYCLONEDDS_URI`` in effect afterwards.
    """
    if force or not os.environ.get("CYCLONEDDS_URI"):
        os.environ["CYCLONEDDS_URI"] = "file://" + loopback_config_path()
    return os.environ["CYCLONEDDS_URI"]


def _finite(value: float, what: str) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return value


def selection_json(selection: Selection) -> str:
    """The JSON payload published on the selection topic (std_msgs/String)."""
    return json.dumps(
        {
            "type": "selection",
            "label": selection.label,
            "track_id": int(selection.track_id),
            "confidence": _finite(selection.confidence, "selection.confidence"),
            "timestamp": _finite(selection.timestamp, "selection.timestamp"),
            "closure_start": _finite(selection.closure_start, "selection.closure_start"),
            "closure_end": _finite(selection.closure_end, "selection.closure_end"),
        },
        sort_keys=True,
    )


def selection_detection(
    selection: Selection, detection: Detection | None = None, frame_id: str = "world_camera",
    stamp: m.Message | None = None,
) -> m.Message:
    """The selection as vision_msgs/Detection2D: one hypothesis (label, confidence), ``id`` = track id.

    The box is the selected object's box when ``detection`` is given, else empty (size 0).
    """
    from gazeintent.adapters.robot import messages as m

    bbox = m.BoundingBox2D()
    if detection is not None:
        cx, cy = detection.center
        bbox = m.BoundingBox2D(
            center=m.Pose2D(position=m.Point2D(cx, cy), theta=0.0),
            size_x=max(detection.width, 0.0),
            size_y=max(detection.height, 0.0),
        )
    return m.Detection2D(
        header=m.Header(stamp=stamp if stamp is not None else m.now(), frame_id=frame_id),
        results=[
            m.ObjectHypothesisWithPose(
                hypothesis=m.ObjectHypothesis(
                    class_id=selection.label, score=_finite(selection.confidence, "selection.confidence")
                )
            )
        ],
        bbox=bbox,
        id=str(int(selection.track_id)),
    )


def decision_json(decision: Decision) -> str:
    """The JSON payload published on the decision topic (std_msgs/String); inf distances → null."""
    return json.dumps(
        {
            "type": "decision",
            "timestamp": _finite(decision.timestamp, "decision.timestamp"),
            "target": decision.target,
            "label": decision.label,
            "method": decision.method,
            "distances": {str(k): (v if math.isfinite(v) else None) for k, v in decision.distances.items()},
        },
        sort_keys=True,
    )


JointStateCallback = Callable[["m.Message"], None]  # a sensor_msgs/JointState
DetectionCallback = Callable[[Any, list[Detection] | None], None]
FloatCallback = Callable[[float], None]


class RobotLink(abc.ABC):
    """What gazeintent needs from a ROS 2 robot: publish commands and selections, hear joint states.

    Callbacks run on the backend's threads; keep them short. Use as a context manager or call
    :meth:`close`. ``backend`` names the implementation (``"dds"``, ``"rclpy"``, ``"none"``).
    """

    backend: str = "abstract"

    def __init__(self, topics: LinkTopics | None = None) -> None:
        # Every link sends ROS messages, which need cyclonedds: fail here, not on the first publish.
        from gazeintent.adapters.robot import messages  # noqa: F401

        self.topics = topics or LinkTopics()

    # publishing ---------------------------------------------------------------------------------
    frame_id: str = "world_camera"  # header frame of the Detection2D selections

    @abc.abstractmethod
    def _publish(self, topic: str, sample: Any) -> None:
        """Send one message (a ``gazeintent.adapters.robot.messages`` IdlStruct) on ``topic``."""

    def publish_trajectory(self, trajectory: m.Message) -> None:
        """Send a trajectory (trajectory_msgs/JointTrajectory) to the joint trajectory controller topic."""
        self._publish(self.topics.trajectory, trajectory)

    def publish_gripper(self, value: float) -> None:
        """Send a gripper command (std_msgs/Float64) on the gripper command topic."""
        from gazeintent.adapters.robot import messages as m

        self._publish(self.topics.gripper_command, m.Float64(float(value)))

    def publish_selection(self, selection: Selection, detection: Detection | None = None) -> None:
        """Publish a confirmed selection as std_msgs/String (JSON) and vision_msgs/Detection2D."""
        from gazeintent.adapters.robot import messages as m

        self._publish(self.topics.selection, m.String(selection_json(selection)))
        self._publish(self.topics.selection_detection, selection_detection(selection, detection, self.frame_id))

    def publish_decision(self, decision: Decision) -> None:
        """Publish one decision of the intent stream as std_msgs/String (JSON)."""
        from gazeintent.adapters.robot import messages as m

        self._publish(self.topics.decision, m.String(decision_json(decision)))

    # receiving ----------------------------------------------------------------------------------
    @abc.abstractmethod
    def subscribe_joint_states(self, callback: JointStateCallback) -> None:
        """Call ``callback(JointState)`` for every message on the joint states topic."""

    @abc.abstractmethod
    def subscribe_gripper_state(self, callback: FloatCallback) -> None:
        """Call ``callback(value)`` for every std_msgs/Float64 on the gripper state topic."""

    @abc.abstractmethod
    def subscribe_detections(self, topic: str, callback: DetectionCallback) -> None:
        """Call ``callback(msg, detections)`` for every vision_msgs/Detection2DArray on ``topic``.

        ``detections`` is the message converted to :class:`gazeintent.method.types.Detection` by
        :func:`gazeintent.adapters.detection.ros_adapters.from_detection2d_array` (None when it
        cannot be converted).
        """

    # status -------------------------------------------------------------------------------------
    @abc.abstractmethod
    def trajectory_subscriber_count(self) -> int:
        """How many subscribers (controllers) currently listen on the trajectory topic."""

    def wait_for_trajectory_subscriber(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a controller to subscribe to the trajectory topic."""
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while True:
            if self.trajectory_subscriber_count() > 0:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.02)

    @abc.abstractmethod
    def close(self) -> None:
        """Release the backend's resources; further use raises :class:`LinkError`."""

    def __enter__(self) -> RobotLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def detections_callback(callback: DetectionCallback) -> Callable[[Any], None]:
    """Wrap ``callback(msg, detections)`` into a per-message callback that converts the message.

    ``detections`` is None when the message could not be converted (logged; a malformed message
    must not stop the reader).
    """

    def on_message(msg: Any) -> None:
        detections: list[Detection] | None = None
        try:
            detections = from_detection2d_array(msg)
        except Exception as exc:  # noqa: BLE001
            log.warning("could not convert Detection2DArray to detections: %s", exc)
        callback(msg, detections)

    return on_message


def rclpy_available() -> bool:
    """Whether ``import rclpy`` would succeed (a sourced ROS 2 install)."""
    return importlib.util.find_spec("rclpy") is not None


def rclpy_discovery_env(env: Mapping[str, str], localhost: bool = False) -> dict[str, str]:
    """Variables to set before rclpy initialises so that it discovers as the ``dds`` backend does.

    rcl reads ROS_LOCALHOST_ONLY (Humble) and ROS_AUTOMATIC_DISCOVERY_RANGE (Jazzy and later)
    itself; what differs is the default (this machine only, see ``dds_link.DEFAULT_DISCOVERY_RANGE``)
    and ``localhost``. Nothing is returned when CYCLONEDDS_URI or a ROS discovery variable already
    decides (and ``localhost`` is false).
    """
    if localhost:
        return {"ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    decided = ("CYCLONEDDS_URI", "ROS_LOCALHOST_ONLY", "ROS_AUTOMATIC_DISCOVERY_RANGE")
    if any(env.get(k, "").strip() for k in decided):
        return {}
    if env.get("ROS_STATIC_PEERS", "").strip():  # Humble has no static peers; Jazzy keeps them with LOCALHOST
        return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return {"ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
