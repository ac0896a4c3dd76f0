"""``gazeintent robot-sim``: a stand-in UR robot node over ROS 2 DDS.

It behaves towards gazeintent like the Universal Robots ROS 2 driver does: it subscribes to
``trajectory_msgs/JointTrajectory`` on the controller topic, executes the latest trajectory in time
(linear interpolation from the position at receipt through the points, like a joint trajectory
controller given positions only; a new trajectory replaces the running one), and publishes
``sensor_msgs/JointState`` with the UR joint names at ``--rate`` Hz. It also follows
``std_msgs/Float64`` gripper commands (at ``--gripper-speed`` per second) and publishes the gripper
state. A trajectory naming unknown joints is rejected, as a controller would.
"""

from __future__ import annotations

import argparse
import bisect
import json
import logging
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, TextIO

from gazeintent.adapters.robot.link import UR_JOINT_NAMES, LinkTopics
from gazeintent.apps.cli_args import int_range, output_file, positive_float, ros_topic

if TYPE_CHECKING:  # the messages need cyclonedds ([ros]); imported where used, so --help needs no extra
    from gazeintent.adapters.robot import messages as m

__all__ = ["ActiveTrajectory", "RobotSim", "add_arguments", "main"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ActiveTrajectory:
    """A trajectory being executed: knots (time since start, full joint vector), started at ``t0``."""

    t0: float  # wall-clock seconds
    times: tuple[float, ...]  # knot times; times[0] == 0 is the position at receipt
    positions: tuple[tuple[float, ...], ...]

    def sample(self, t: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(positions, velocities) at wall-clock time ``t``: linear between knots, held after the last."""
        s = t - self.t0
        if s <= 0:
            return self.positions[0], tuple(0.0 for _ in self.positions[0])
        if s >= self.times[-1]:
            return self.positions[-1], tuple(0.0 for _ in self.positions[-1])
        i = bisect.bisect_right(self.times, s) - 1
        ta, tb = self.times[i], self.times[i + 1]
        a, b = self.positions[i], self.positions[i + 1]
        f = (s - ta) / (tb - ta)
        pos = tuple(x + f * (y - x) for x, y in zip(a, b))
        vel = tuple((y - x) / (tb - ta) for x, y in zip(a, b))
        return pos, vel


def plan(msg: m.Message, joint_names: tuple[str, ...], current: tuple[float, ...], now: float) -> ActiveTrajectory:
    """Turn a JointTrajectory into an :class:`ActiveTrajectory`; ``ValueError`` if a controller would reject it."""
    from gazeintent.adapters.robot import messages as m

    unknown = [n for n in msg.joint_names if n not in joint_names]
    if unknown:
        raise ValueError(f"unknown joints {unknown}")
    if len(set(msg.joint_names)) != len(msg.joint_names):
        raise ValueError("duplicate joint names")
    if not msg.points:
        raise ValueError("empty trajectory")
    index = {n: i for i, n in enumerate(msg.joint_names)}
    times = [0.0]
    knots = [current]
    for k, p in enumerate(msg.points):
        if len(p.positions) != len(msg.joint_names):
            raise ValueError(f"point {k} has {len(p.positions)} positions for {len(msg.joint_names)} joints")
        if not all(math.isfinite(q) for q in p.positions):
            raise ValueError(f"point {k} has non-finite positions")
        t = m.seconds(p.time_from_start)
        if t <= times[-1] and not (k == 0 and t == 0.0):
            raise ValueError(f"point {k}: time_from_start {t} does not increase")
        # Joints the message leaves out keep their current position (as a JTC does for partial goals).
        full = tuple(p.positions[index[n]] if n in index else knots[-1][j] for j, n in enumerate(joint_names))
        if t == 0.0:
            knots[0] = full
            continue
        times.append(t)
        knots.append(full)
    stamp = m.seconds(msg.header.stamp)
    t0 = now if stamp == 0.0 else stamp  # zero stamp: start on receipt
    return ActiveTrajectory(t0, tuple(times), tuple(knots))


class RobotSim:
    """The simulated robot; :meth:`run` blocks until :meth:`stop` or ``duration`` elapses."""

    def __init__(
        self, topics: LinkTopics | None = None, domain_id: int | None = None, rate_hz: float = 50.0,
        initial: tuple[float, ...] | None = None, joint_names: tuple[str, ...] = UR_JOINT_NAMES,
        gripper_speed: float = 2.0, trajectory_log: TextIO | None = None, localhost: bool = False,
    ) -> None:
        from gazeintent.adapters.robot import messages as m
        from gazeintent.adapters.robot.dds_link import DdsNode

        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate must be a positive number of Hz, got {rate_hz}")
        self.topics = topics or LinkTopics()
        self.joint_names = joint_names
        self.rate_hz = rate_hz
        self.gripper_speed = gripper_speed
        start = initial if initial is not None else (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
        if len(start) != len(joint_names):
            raise ValueError(f"initial position needs {len(joint_names)} values, got {len(start)}")
        self._lock = threading.Lock()
        self._position = tuple(float(q) for q in start)
        self._velocity = tuple(0.0 for _ in start)
        self._active: ActiveTrajectory | None = None
        self._gripper = 0.0
        self._gripper_target = 0.0
        self._stop = threading.Event()
        self._log = trajectory_log
        self.received = 0
        self.node = DdsNode(domain_id, localhost=localhost)
        self.node.writer(self.topics.joint_states, m.JointState)
        self.node.writer(self.topics.gripper_state, m.Float64)
        self.node.subscribe(self.topics.trajectory, m.JointTrajectory, self._on_trajectory)
        self.node.subscribe(self.topics.gripper_command, m.Float64, self._on_gripper)

    def _on_trajectory(self, msg: m.Message) -> None:
        from gazeintent.adapters.robot import messages as m

        now = time.time()
        with self._lock:
            current = self._current(now)
            try:
                self._active = plan(msg, self.joint_names, current, now)
                accepted, reason = True, ""
            except ValueError as exc:
                accepted, reason = False, str(exc)
            self.received += 1
        if accepted:
            log.info("executing trajectory: %d points over %.2f s", len(msg.points), m.seconds(msg.points[-1].time_from_start))
        else:
            log.error("rejected trajectory: %s", reason)
        if self._log is not None:
            record = {
                "received_at": now,
                "accepted": accepted,
                "reason": reason,
                "type_name": m.dds_type_name(type(msg)),
                "joint_names": list(msg.joint_names),
                "points": [
                    {"positions": list(p.positions), "time_from_start": m.seconds(p.time_from_start)} for p in msg.points
                ],
                "start_position": list(current),
            }
            self._log.write(json.dumps(record) + "\n")
            self._log.flush()

    def _on_gripper(self, msg: m.Message) -> None:
        if math.isfinite(msg.data):
            with self._lock:
                self._gripper_target = float(msg.data)

    def _current(self, now: float) -> tuple[float, ...]:
        if self._active is None:
            return self._position
        pos, _ = self._active.sample(now)
        return pos

    def step(self, now: float, dt: float) -> m.Message:
        """Advance the simulation to ``now`` and return the joint state to publish."""
        from gazeintent.adapters.robot import messages as m

        with self._lock:
            if self._active is not None:
                self._position, self._velocity = self._active.sample(now)
                if now - self._active.t0 >= self._active.times[-1]:
                    self._active = None
            else:
                self._velocity = tuple(0.0 for _ in self._position)
            delta = self._gripper_target - self._gripper
            limit = self.gripper_speed * dt
            self._gripper += max(-limit, min(limit, delta))
            ns = int(now * 1e9)
            return m.JointState(
                header=m.Header(stamp=m.Time(ns // 1_000_000_000, ns % 1_000_000_000), frame_id=""),
                name=list(self.joint_names),
                position=list(self._position),
                velocity=list(self._velocity),
                effort=[],
            )

    def stop(self) -> None:
        """Make :meth:`run` return."""
        self._stop.set()

    def run(self, duration_s: float | None = None) -> None:
        """Publish joint states at the sim rate until stopped (or for ``duration_s`` seconds)."""
        from gazeintent.adapters.robot import messages as m

        period = 1.0 / self.rate_hz
        start = time.monotonic()
        next_tick = start
        last = time.time()
        while not self._stop.is_set():
            if duration_s is not None and time.monotonic() - start >= duration_s:
                break
            now = time.time()
            self.node.publish(self.topics.joint_states, self.step(now, now - last))
            self.node.publish(self.topics.gripper_state, m.Float64(self._gripper))
            last = now
            next_tick += period
            self._stop.wait(max(0.0, next_tick - time.monotonic()))

    def close(self) -> None:
        """Leave the DDS domain."""
        self.node.close()


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"positions must be finite, got {text!r}")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent robot-sim``."""
    parser.description = (
        "A stand-in UR robot over ROS 2 DDS (no ROS install needed). Subscribes to JointTrajectory on the "
        "controller topic like the Universal Robots ROS 2 driver, executes it in time (linear interpolation) "
        "and publishes sensor_msgs/JointState with the UR joint names; follows std_msgs/Float64 gripper "
        "commands. Ctrl-C stops it. Domain id: --domain-id or ROS_DOMAIN_ID (default 0). Discovery: as "
        "ROS 2 reads ROS_LOCALHOST_ONLY / ROS_AUTOMATIC_DISCOVERY_RANGE / ROS_STATIC_PEERS, this machine only "
        "when none is set, or CYCLONEDDS_URI (see docs/robot.md)."
    )
    d = LinkTopics()
    parser.add_argument("--domain-id", type=int_range(0, 232), default=None, help="DDS domain (default: $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--rate", type=positive_float, default=50.0, help="joint state rate in Hz (default 50)")
    parser.add_argument("--duration", type=positive_float, default=None,
                        help="stop after this many seconds (default: run until Ctrl-C)")
    parser.add_argument("--initial", type=_floats, default=None,
                        help="initial joint positions in rad, comma-separated, UR joint order "
                             "(default 0,-1.57,1.57,-1.57,-1.57,0)")
    parser.add_argument("--trajectory-topic", type=ros_topic, default=d.trajectory,
                        help=f"controller topic (default {d.trajectory})")
    parser.add_argument("--joint-states-topic", type=ros_topic, default=d.joint_states,
                        help=f"joint state topic (default {d.joint_states})")
    parser.add_argument("--gripper-command-topic", type=ros_topic, default=d.gripper_command, help=f"default {d.gripper_command}")
    parser.add_argument("--gripper-state-topic", type=ros_topic, default=d.gripper_state, help=f"default {d.gripper_state}")
    parser.add_argument("--gripper-speed", type=positive_float, default=2.0, help="gripper command units per second (default 2)")
    parser.add_argument("--localhost", "--loopback", action="store_true",
                        help="DDS on this machine only (loopback), whatever ROS_* discovery variables or "
                             "CYCLONEDDS_URI say")
    parser.add_argument("--trajectory-log", type=output_file, default=None,
                        help="append every received trajectory as a JSON line to this file")
    parser.add_argument("-v", "--verbose", action="store_true", help="log every trajectory")


def main(args: argparse.Namespace) -> int:
    """Run the simulated robot until Ctrl-C / SIGTERM or ``--duration``."""
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        print(f"robot-sim: --duration must be a positive number of seconds, got {args.duration}", file=sys.stderr)
        return 2
    topics = LinkTopics(trajectory=args.trajectory_topic, joint_states=args.joint_states_topic,
                        gripper_command=args.gripper_command_topic, gripper_state=args.gripper_state_topic)
    log_file = args.trajectory_log.open("a", encoding="utf-8") if args.trajectory_log else None
    try:
        sim = RobotSim(topics, args.domain_id, args.rate, args.initial, gripper_speed=args.gripper_speed,
                       trajectory_log=log_file, localhost=args.localhost)
    except ValueError as exc:
        print(f"robot-sim: {exc}", file=sys.stderr)
        return 2
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in previous:
        signal.signal(s, lambda *_: sim.stop())
    try:
        print(f"robot-sim ready: domain {sim.node.domain_id}, discovery {sim.node.discovery.describe()}, "
              f"listening on {topics.trajectory}, publishing {topics.joint_states} at {args.rate:g} Hz", flush=True)
        sim.run(args.duration)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        sim.close()
        if log_file is not None:
            log_file.close()
    print(f"robot-sim stopped after {sim.received} trajectories", flush=True)
    return 0
