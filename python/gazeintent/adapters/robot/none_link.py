"""The ``none`` robot link: logs what it would publish, receives nothing.

For running the pipeline without a robot; the pick executor treats it like a robot that never
reports joint states, so real picks are refused while dry runs work.
"""

from __future__ import annotations

import logging

from gazeintent.adapters.robot.link import (
    DetectionCallback,
    FloatCallback,
    JointStateCallback,
    LinkError,
    LinkTopics,
    RobotLink,
)

__all__ = ["NoneLink"]

log = logging.getLogger(__name__)


class NoneLink(RobotLink):
    """A link that only logs (logger ``gazeintent.adapters.robot.none_link``) and counts what it was asked to send."""

    backend = "none"

    def __init__(self, topics: LinkTopics | None = None) -> None:
        super().__init__(topics)
        self.sent: list[tuple[str, object]] = []  # (topic, message) in order, for inspection
        self._closed = False

    def _publish(self, topic: str, msg: object) -> None:
        if self._closed:
            raise LinkError("the link is closed")
        self.sent.append((topic, msg))
        log.info("[none link] would publish on %s: %r", topic, msg)

    def subscribe_joint_states(self, callback: JointStateCallback) -> None:
        """Nothing ever arrives."""

    def subscribe_gripper_state(self, callback: FloatCallback) -> None:
        """Nothing ever arrives."""

    def subscribe_detections(self, topic: str, callback: DetectionCallback) -> None:
        """Nothing ever arrives."""

    def trajectory_subscriber_count(self) -> int:
        """No controller is ever listening."""
        return 0

    def close(self) -> None:
        """Mark closed."""
        self._closed = True
