"""The robot side of gazeintent: a ROS 2 link (over DDS without ROS, or rclpy) and the pick executor.

Typical use from the live loop::

    from gazeintent.adapters.robot import load_pick_config, make_link, PickExecutor

    config = load_pick_config("picks.toml")
    link = make_link(config.backend, config.topics)
    executor = PickExecutor(config, link)
    future = executor.submit(selection)        # a confirmed gazeintent.method.types.Selection
    result = future.result()                   # PickResult(status=..., reason=...)

See docs/robot.md.
"""

from __future__ import annotations

from gazeintent.adapters.robot.config import PickConfig, PickConfigError, load_pick_config, parse_pick_config
from gazeintent.adapters.robot.executor import PickExecutor, PickResult, PickStatus
from gazeintent.adapters.robot.link import UR_JOINT_NAMES, LinkError, LinkTopics, RobotLink, make_link, use_loopback

__all__ = [
    "RobotLink",
    "LinkTopics",
    "LinkError",
    "UR_JOINT_NAMES",
    "make_link",
    "use_loopback",
    "PickExecutor",
    "PickConfig",
    "PickConfigError",
    "load_pick_config",
    "parse_pick_config",
    "PickResult",
    "PickStatus",
]
