"""The pick executor against a real robot stand-in over real DDS (loopback), two processes.

``gazeintent robot-sim`` runs in a subprocess on a random ROS domain; the executor runs here.
Checks: the trajectory arrives with ROS type name, UR joint names, points and timing; joint states
flow back; the pick completes; unsafe requests are refused with nothing on the wire; killing the
robot mid-pick aborts the pick within the timeout instead of hanging.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from cyclonedds.domain import DomainParticipant

from gazeintent.adapters.robot import UR_JOINT_NAMES, PickExecutor, PickStatus, make_link, parse_pick_config, use_loopback
from gazeintent.adapters.robot import messages as m
from gazeintent.adapters.robot.executor import build_trajectory
from gazeintent.adapters.robot.link import RobotLink
from gazeintent.adapters.ros_messages import typestore
from gazeintent.apps.probe import RawCapture
from gazeintent.apps.robot_sim import plan
from gazeintent.method.types import Decision, Selection

use_loopback()

BASE_DOMAIN = random.randint(50, 190)  # random per run: parallel runs on one machine must not talk
HOME = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
GRASP_AT = [0.2, -1.4, 1.5, -1.5, -1.57, 0.1]
TRAJ_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"


def config(**overrides: Any) -> Any:
    raw: dict[str, Any] = {
        "dry_run": False,
        "timeout_s": 0.5,
        "cooldown_s": 0.3,
        "settle_timeout_s": 1.0,
        "discovery_timeout_s": 3.0,
        "min_confidence": 0.5,
        "limits": {n: {"min": -3.2, "max": 3.2, "max_velocity": 2.0} for n in UR_JOINT_NAMES},
        "objects": {
            "cup": {
                "grasp": 0.8, "grasp_time_s": 0.2,
                "approach": [
                    {"positions": [0.1, -1.5, 1.55, -1.55, -1.57, 0.05], "time_from_start": 0.4},
                    {"positions": GRASP_AT, "time_from_start": 0.8},
                ],
                "retreat": [{"positions": HOME, "time_from_start": 0.5}],
            },
            # A slow approach, for cancelling mid-way.
            "slow": {
                "grasp": 0.5,
                "approach": [{"positions": GRASP_AT, "time_from_start": 2.0}],
                "retreat": [{"positions": HOME, "time_from_start": 1.0}],
            },
            # Its first waypoint is reachable only at > max_velocity from HOME: refused at run time.
            "far": {
                "grasp": 0.5,
                "approach": [{"positions": [2.5, -1.57, 1.57, -1.57, -1.57, 0.0], "time_from_start": 0.5}],
                "retreat": [{"positions": [2.4, -1.57, 1.57, -1.57, -1.57, 0.0], "time_from_start": 0.5}],
            },
        },
    }
    raw.update(overrides)
    return parse_pick_config(raw, source="test config")


def selection(label: str = "cup", track_id: int = 4, confidence: float = 0.9) -> Selection:
    return Selection(timestamp=100.0, track_id=track_id, label=label, confidence=confidence,
                     closure_start=99.4, closure_end=99.95)


@dataclass
class Sim:
    proc: subprocess.Popen[str]
    domain: int
    log: Path

    def records(self) -> list[dict[str, Any]]:
        if not self.log.exists():
            return []
        # The simulator appends while we read: a last line without its newline is still being
        # written (seen once on a loaded machine: a JSON string cut mid-way), not a record yet.
        text = self.log.read_text()
        complete = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
        return [json.loads(line) for line in complete.splitlines() if line.strip()]

    def stop(self) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=10)
        return out


def start_sim(domain: int, log: Path, *extra: str) -> Sim:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    proc = subprocess.Popen(
        [sys.executable, "-m", "gazeintent.apps.cli", "robot-sim", "--rate", "100", "--duration", "60",
         "--gripper-speed", "20", "--trajectory-log", str(log), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
    )
    assert proc.stdout is not None
    ready: list[str] = []
    reader = threading.Thread(target=lambda: ready.append(proc.stdout.readline()), daemon=True)  # type: ignore[union-attr]
    reader.start()
    reader.join(20)
    if not ready or "robot-sim ready" not in ready[0]:
        proc.kill()
        pytest.fail(f"robot-sim did not start: {ready!r} {proc.communicate()[0]!r}")
    return Sim(proc, domain, log)


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sim]:
    s = start_sim(BASE_DOMAIN, tmp_path_factory.mktemp("sim") / "trajectories.jsonl")
    yield s
    out = s.stop()
    assert s.proc.returncode == 0, out
    assert "robot-sim stopped" in out


@pytest.fixture()
def link(sim: Sim) -> Iterator[RobotLink]:
    lk = make_link("dds", domain_id=sim.domain)
    assert lk.wait_for_trajectory_subscriber(10), "robot-sim never subscribed to the trajectory topic"
    yield lk
    lk.close()


@pytest.fixture()
def capture(sim: Sim) -> Iterator[RawCapture]:
    """A separate DDS reader on the trajectory topic: sees exactly what the controller would see."""
    participant = DomainParticipant(sim.domain)
    cap = RawCapture(participant, TRAJ_TOPIC, m.JointTrajectory)
    yield cap
    participant.__del__()


def wait_for_joint_states(ex: PickExecutor, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while ex.current_positions() is None:
        assert time.monotonic() < deadline, "no joint states from robot-sim"
        time.sleep(0.02)


def wait_for_writer(cap: RawCapture, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while cap.writer_count() == 0:
        assert time.monotonic() < deadline, "the executor's writer never matched the test reader"
        time.sleep(0.02)


def test_pick_completes_and_the_robot_gets_the_right_trajectory(sim: Sim, link: RobotLink, capture: RawCapture) -> None:
    cfg = config()
    gripper: list[float] = []
    link.subscribe_gripper_state(gripper.append)
    ex = PickExecutor(cfg, link)
    wait_for_joint_states(ex)
    wait_for_writer(capture)
    before = len(sim.records())
    t_submit = time.time()
    result = ex.submit(selection()).result(timeout=15)

    assert result.status is PickStatus.COMPLETED, result
    assert result.phase == "done" and result.sent == 3
    # Completion means "final waypoint reached within tolerance, not before its scheduled time".
    assert result.duration_s >= result.planned_s == pytest.approx(0.8 + 0.2 + 0.5)
    # Joint states flowed back: the executor saw the arm return home.
    assert max(abs(a - b) for a, b in zip(ex.current_positions() or (), HOME)) <= cfg.goal_tolerance
    # The gripper command reached the robot and its state came back.
    assert gripper and max(gripper) == pytest.approx(0.8)

    # Robot side (the other process): approach then retreat, ROS type name, UR joints, points, times.
    records = sim.records()[before:]
    assert [r["accepted"] for r in records] == [True, True], records
    approach, retreat = records
    for r in records:
        assert r["type_name"] == "trajectory_msgs::msg::dds_::JointTrajectory_"
        assert r["joint_names"] == list(UR_JOINT_NAMES)
    assert [p["positions"] for p in approach["points"]] == [list(w.positions) for w in cfg.objects["cup"].approach]
    assert [p["time_from_start"] for p in approach["points"]] == pytest.approx([0.4, 0.8], abs=1e-9)
    assert [p["positions"] for p in retreat["points"]] == [HOME]
    assert approach["start_position"] == pytest.approx(HOME, abs=cfg.goal_tolerance)
    assert retreat["start_position"] == pytest.approx(GRASP_AT, abs=cfg.goal_tolerance)
    # The retreat was sent only after the approach's time and the grasp time had passed (both
    # clocks are this machine's wall clock; receipt can only be later than sending).
    assert approach["received_at"] >= t_submit
    assert retreat["received_at"] - t_submit >= 0.8 + 0.2

    # On the wire: byte-identical to rosbags' serialisation of the same message (Humble), up to
    # Cyclone's padding to 4 bytes.
    assert capture.wait_for(2, 2.0)
    wire = capture.samples[0][1]
    expected = build_trajectory(cfg.joint_names, cfg.objects["cup"].approach)
    assert m.JointTrajectory.deserialize(wire) == expected
    ts = typestore()
    theirs = bytes(ts.serialize_cdr(m.to_rosbags(expected, ts), "trajectory_msgs/msg/JointTrajectory"))
    assert wire[: len(theirs)] == theirs and not wire[len(theirs):].strip(b"\x00")


def test_unsafe_requests_are_refused_and_nothing_is_sent(sim: Sim, link: RobotLink, capture: RawCapture) -> None:
    ex = PickExecutor(config(), link)
    wait_for_joint_states(ex)
    wait_for_writer(capture)
    before = len(sim.records())
    bad: dict[str, Any] = {
        "a Decision, not a confirmed Selection": Decision(1.0, 4, {4: 0.1}, "emd", "cup"),
        "a plain dict": {"label": "cup", "track_id": 4},
        "eyes never closed": Selection(100.0, 4, "cup", 0.9, closure_start=99.9, closure_end=99.9),
        "NaN time": Selection(100.0, 4, "cup", 0.9, closure_start=math.nan, closure_end=99.9),
        "unknown object": selection("spoon"),
        "low confidence": selection(confidence=0.2),
        "first move too fast for the joint limits": selection("far"),
    }
    expected = {
        "a Decision, not a confirmed Selection": "not a confirmed selection: got Decision",
        "a plain dict": "not a confirmed selection: got dict",
        "eyes never closed": "selection not confirmed: the eye closure ends at 99.9 which is not after its start",
        "NaN time": "selection not confirmed: closure_start = nan",
        "unknown object": "unknown object 'spoon'",
        "low confidence": "below min_confidence 0.5",
        "first move too fast for the joint limits": "shoulder_pan_joint would move 2.5000 rad in 0.500 s",
    }
    for what, request in bad.items():
        result = ex.submit(request).result(timeout=10)  # type: ignore[arg-type]
        assert result.status is PickStatus.REFUSED, (what, result)
        assert expected[what] in result.reason, (what, result.reason)
        assert result.sent == 0
    # The robot stands outside the configured limits (HOME has shoulder_lift = -1.57): refused.
    narrow = config(limits={n: {"min": -1.0 if n == "shoulder_lift_joint" else -3.2,
                                "max": 0.0 if n == "shoulder_lift_joint" else 3.2} for n in UR_JOINT_NAMES},
                    objects={"cup": {"grasp": 0.5,
                                     "approach": [{"positions": [0.0, -0.9, 1.57, -1.57, -1.57, 0.0], "time_from_start": 1.0}],
                                     "retreat": [{"positions": [0.0, -0.8, 1.57, -1.57, -1.57, 0.0], "time_from_start": 1.0}]}})
    outside = PickExecutor(narrow, link)
    wait_for_joint_states(outside)
    result = outside.submit(selection()).result(timeout=10)
    assert result.status is PickStatus.REFUSED and result.sent == 0
    assert "current robot position: shoulder_lift_joint = -1.5700 rad is outside its joint limits" in result.reason
    time.sleep(0.3)  # anything sent would have arrived on loopback by now
    assert capture.samples == [], "a refused request reached the trajectory topic"
    assert sim.records()[before:] == [], "a refused request reached the robot"


def test_one_pick_at_a_time_then_cooldown(sim: Sim, link: RobotLink, capture: RawCapture) -> None:
    ex = PickExecutor(config(cooldown_s=5.0), link)
    wait_for_joint_states(ex)
    wait_for_writer(capture)
    first = ex.submit(selection(track_id=1))
    second = ex.submit(selection(track_id=2)).result(timeout=1)
    assert second.status is PickStatus.REFUSED and "busy: a pick of 'cup' is in progress" in second.reason
    assert first.result(timeout=15).status is PickStatus.COMPLETED
    third = ex.submit(selection(track_id=3)).result(timeout=1)
    assert third.status is PickStatus.REFUSED and third.reason.startswith("cooldown:")
    time.sleep(0.3)
    assert len(capture.samples) == 2, "only the first pick's approach and retreat may be sent"


def test_queue_policy_runs_picks_in_turn(sim: Sim, link: RobotLink) -> None:
    ex = PickExecutor(config(busy_policy="queue", cooldown_s=0.2), link)
    wait_for_joint_states(ex)
    before = len(sim.records())
    futures = [ex.submit(selection(track_id=i)) for i in (1, 2)]
    results = [f.result(timeout=20) for f in futures]
    assert [r.status for r in results] == [PickStatus.COMPLETED, PickStatus.COMPLETED]
    assert [r.track_id for r in results] == [1, 2]
    assert results[1].wait_s >= results[0].duration_s  # the second waited for the first
    records = sim.records()[before:]
    assert len(records) == 4
    assert records[2]["received_at"] - records[1]["received_at"] >= 0.2  # the cooldown in between


def test_dry_run_sends_nothing_to_the_controller(sim: Sim, link: RobotLink, capture: RawCapture) -> None:
    participant = DomainParticipant(sim.domain)
    selections = RawCapture(participant, "/gazeintent/selection", m.String)
    selection_detections = RawCapture(participant, "/gazeintent/selection_detection", m.Detection2D)
    ex = PickExecutor(config(dry_run=True), link)
    for cap in (capture, selections, selection_detections):
        wait_for_writer(cap)
    result = ex.submit(selection()).result(timeout=5)
    assert result.status is PickStatus.DRY_RUN and result.ok and result.sent == 0
    assert selections.wait_for(1, 5.0), "the selection was not published"
    payload = json.loads(selections.decoded()[0].data)
    assert payload["label"] == "cup" and payload["track_id"] == 4 and payload["confidence"] == 0.9
    assert selection_detections.wait_for(1, 5.0), "the selection was not published as Detection2D"
    det = selection_detections.decoded()[0]
    assert det.id == "4" and det.results[0].hypothesis.class_id == "cup" and det.results[0].hypothesis.score == 0.9
    time.sleep(0.3)
    assert capture.samples == []
    participant.__del__()


def test_cancel_mid_pick_stops_the_robot(sim: Sim, link: RobotLink) -> None:
    ex = PickExecutor(config(cooldown_s=0.0), link)
    wait_for_joint_states(ex)
    before = len(sim.records())
    future = ex.submit(selection("slow"))
    time.sleep(0.3)
    assert ex.cancel() == 1
    result = future.result(timeout=5)
    assert result.status is PickStatus.ABORTED and result.reason == "cancelled" and result.phase == "approach"
    deadline = time.monotonic() + 5
    while len(sim.records()) < before + 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    approach, hold = sim.records()[before:before + 2]
    assert len(hold["points"]) == 1, "the abort should command a one-point 'hold here' trajectory"
    # Held where it was: well short of the grasp pose, and it stays there.
    time.sleep(0.6)
    here = ex.current_positions()
    assert here is not None
    assert here == pytest.approx(hold["points"][0]["positions"], abs=0.02)
    assert max(abs(a - b) for a, b in zip(here, GRASP_AT)) > 0.05
    # Back home for the next test.
    home = config(objects={"home": {"grasp": 0.0, "grasp_time_s": 0.0,
                                    "approach": [{"positions": HOME, "time_from_start": 0.5}],
                                    "retreat": [{"positions": HOME, "time_from_start": 0.1}]}})
    assert PickExecutor(home, link).submit(selection("home")).result(timeout=10).status is PickStatus.COMPLETED


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_the_robot_mid_pick_aborts_within_the_timeout(tmp_path: Path, how: signal.Signals) -> None:
    robot = start_sim(BASE_DOMAIN + (1 if how == signal.SIGKILL else 4), tmp_path / "log.jsonl")
    lk = make_link("dds", domain_id=robot.domain)
    try:
        assert lk.wait_for_trajectory_subscriber(10)
        cfg = config()
        ex = PickExecutor(cfg, lk)
        wait_for_joint_states(ex)
        future = ex.submit(selection())
        deadline = time.monotonic() + 5
        while not robot.records() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert robot.records(), "the approach never reached the robot"
        # SIGKILL: no goodbye on DDS, only silence; SIGTERM: the sim leaves the domain cleanly.
        robot.proc.send_signal(how)
        killed = time.monotonic()
        result = future.result(timeout=10)  # must not hang
        waited = time.monotonic() - killed
        assert result.status is PickStatus.ABORTED, result
        assert result.phase == "approach"
        assert "link lost" in result.reason
        if how == signal.SIGKILL:
            assert "no joint states on /joint_states" in result.reason
        # The requirement is "abort within the joint-state timeout, do not hang"; 2 s of slack
        # keeps this robust on a loaded machine while still failing if the watchdog is missing.
        assert waited < cfg.timeout_s + 2.0, waited
    finally:
        lk.close()
        robot.proc.wait(5)


def test_no_robot_no_motion() -> None:
    lk = make_link("dds", domain_id=BASE_DOMAIN + 2)  # nobody else on this domain
    try:
        result = PickExecutor(config(timeout_s=0.2), lk).submit(selection()).result(timeout=5)
        assert result.status is PickStatus.REFUSED and result.sent == 0
        assert "robot not reporting: no joint states on /joint_states" in result.reason
    finally:
        lk.close()


def test_sim_stops_cleanly_on_ctrl_c_and_on_duration(tmp_path: Path) -> None:
    robot = start_sim(BASE_DOMAIN + 3, tmp_path / "log.jsonl")
    out = robot.stop()
    assert robot.proc.returncode == 0 and "robot-sim stopped after 0 trajectories" in out
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 3))
    done = subprocess.run([sys.executable, "-m", "gazeintent.apps.cli", "robot-sim", "--duration", "0.3"],
                          capture_output=True, text=True, env=env, timeout=30)
    assert done.returncode == 0 and "robot-sim stopped" in done.stdout
    bad = subprocess.run([sys.executable, "-m", "gazeintent.apps.cli", "robot-sim", "--duration", "-1"],
                         capture_output=True, text=True, env=env, timeout=30)
    assert bad.returncode == 2 and "argument --duration: must be > 0" in bad.stderr


def test_a_second_process_discovers_ros_type_names_and_qos(sim: Sim, link: RobotLink) -> None:
    """DCPSPublication as seen from another process: our writer looks like a ROS 2 publisher."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(sim.domain))
    done = subprocess.run(
        [sys.executable, "-m", "gazeintent", "ros-probe", "--wait", "10",
         "--until-topic", "rt/scaled_joint_trajectory_controller/joint_trajectory"],
        capture_output=True, text=True, env=env, timeout=60,
    )
    assert done.returncode == 0, done.stderr
    endpoints = [json.loads(line) for line in done.stdout.splitlines()]
    pubs = [e for e in endpoints if e["kind"] == "publication" and e["topic_name"] == "rt/" + TRAJ_TOPIC[1:]]
    assert pubs, endpoints
    assert {e["type_name"] for e in pubs} == {"trajectory_msgs::msg::dds_::JointTrajectory_"}
    qos = pubs[0]["qos"]
    for policy in ("Reliability.Reliable", "Durability.Volatile", "History.KeepLast(depth=10)",
                   "use_cdrv0_representation=True, use_xcdrv2_representation=False"):
        assert policy in qos, (policy, qos)
    subs = {(e["topic_name"], e["type_name"]) for e in endpoints if e["kind"] == "subscription"}
    assert ("rt/" + TRAJ_TOPIC[1:], "trajectory_msgs::msg::dds_::JointTrajectory_") in subs  # robot-sim
    pub_types = {(e["topic_name"], e["type_name"]) for e in endpoints if e["kind"] == "publication"}
    assert ("rt/joint_states", "sensor_msgs::msg::dds_::JointState_") in pub_types


def test_sim_plan_interpolates_like_a_trajectory_controller() -> None:
    msg = m.JointTrajectory(
        joint_names=["elbow_joint", "shoulder_pan_joint"],  # a subset, out of order
        points=[m.JointTrajectoryPoint(positions=[1.0, 0.5], time_from_start=m.duration_from_seconds(1.0)),
                m.JointTrajectoryPoint(positions=[2.0, 0.5], time_from_start=m.duration_from_seconds(2.0))],
    )
    current = (0.0, -1.0, 0.0, 0.0, 0.0, 0.0)
    active = plan(msg, UR_JOINT_NAMES, current, now=10.0)
    pos, vel = active.sample(10.5)
    assert pos == pytest.approx((0.25, -1.0, 0.5, 0.0, 0.0, 0.0)) and vel == pytest.approx((0.5, 0.0, 1.0, 0, 0, 0))
    assert active.sample(11.5)[0] == pytest.approx((0.5, -1.0, 1.5, 0, 0, 0))
    assert active.sample(99.0)[0] == pytest.approx((0.5, -1.0, 2.0, 0, 0, 0)) and active.sample(99.0)[1] == (0.0,) * 6
    with pytest.raises(ValueError, match="unknown joints"):
        plan(m.JointTrajectory(joint_names=["knee"], points=msg.points), UR_JOINT_NAMES, current, 0.0)
    with pytest.raises(ValueError, match="empty trajectory"):
        plan(m.JointTrajectory(joint_names=["elbow_joint"]), UR_JOINT_NAMES, current, 0.0)
    with pytest.raises(ValueError, match="does not increase"):
        plan(m.JointTrajectory(joint_names=["elbow_joint", "shoulder_pan_joint"], points=msg.points[::-1]),
             UR_JOINT_NAMES, current, 0.0)


def test_closing_the_link_mid_pick_aborts_with_the_link_error(sim: Sim) -> None:
    lk = make_link("dds", domain_id=sim.domain)
    assert lk.wait_for_trajectory_subscriber(10)
    ex = PickExecutor(config(cooldown_s=0.0), lk)
    wait_for_joint_states(ex)
    future = ex.submit(selection("slow"))
    time.sleep(0.3)
    lk.close()
    result = future.result(timeout=5)
    assert result.status is PickStatus.ABORTED and "robot link error: the DDS link is closed" in result.reason
    # Bring the (still running) robot back home for whatever runs next.
    home_link = make_link("dds", domain_id=sim.domain)
    try:
        assert home_link.wait_for_trajectory_subscriber(10)
        home = config(objects={"home": {"grasp": 0.0, "grasp_time_s": 0.0,
                                        "approach": [{"positions": HOME, "time_from_start": 1.0}],
                                        "retreat": [{"positions": HOME, "time_from_start": 0.1}]}})
        back = PickExecutor(home, home_link)
        wait_for_joint_states(back)
        assert back.submit(selection("home")).result(timeout=10).status is PickStatus.COMPLETED
    finally:
        home_link.close()
