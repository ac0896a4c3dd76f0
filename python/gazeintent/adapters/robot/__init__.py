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

import os

from gazeintent.adapters.robot.config import PickConfig, PickConfigError, load_pick_config, parse_pick_config
from gazeintent.adapters.robot.executor import PickExecutor, PickResult, PickStatus
from gazeintent.adapters.robot.link import (
    BACKENDS,
    UR_JOINT_NAMES,
    LinkError,
    LinkTopics,
    RobotLink,
    rclpy_available,
    rclpy_discovery_env,
    use_loopback,
)
from gazeintent.adapters.robot.none_link import NoneLink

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


def make_link(
    backend: str = "auto", topics: LinkTopics | None = None, domain_id: int | None = None,
    node_name: str = "gazeintent", localhost: bool = False,
) -> RobotLink:
    """Create a robot link: ``auto`` (rclpy if importable, else dds), ``dds``, ``rclpy`` or ``none``.

    ``domain_id`` defaults to ROS_DOMAIN_ID (0 when unset). Discovery follows the ROS 2
    environment (this machine only when nothing is set; docs/robot.md); ``localhost=True``
    (``--localhost``) keeps the link on this machine whatever the environment says.
    """
    if backend not in BACKENDS:
        raise LinkError(f"unknown robot link backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if backend == "auto":
        backend = "rclpy" if rclpy_available() else "dds"
    if backend == "none":
        return NoneLink(topics)
    if backend == "rclpy":
        if not rclpy_available():
            raise LinkError(
                "robot link backend 'rclpy' requested but 'import rclpy' fails: source a ROS 2 install "
                "(e.g. 'source /opt/ros/jazzy/setup.bash') or use backend 'dds', which speaks ROS 2 "
                "over Cyclone DDS without ROS"
            )
        os.environ.update(rclpy_discovery_env(os.environ, localhost))  # rcl reads them at init
        # Only here: rclpy exists only where a ROS 2 install is sourced, and rcl must see the
        # discovery variables above before it is imported.
        from gazeintent.adapters.robot.rclpy_link import RclpyLink

        return RclpyLink(topics, domain_id=domain_id, node_name=node_name)
    # Here, not at the top: the DDS backend needs cyclonedds (the [ros] extra), and importing the
    # package (for the pick config, say) must not.
    from gazeintent.adapters.robot.dds_link import DdsLink

    return DdsLink(topics, domain_id=domain_id, localhost=localhost)
