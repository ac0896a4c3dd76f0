"""``gazeintent picks-example`` prints a pick config that loads, covers the labels, and fits robot-sim."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from gazeintent.adapters.detection.coco import COCO_NAMES
from gazeintent.adapters.robot import UR_JOINT_NAMES, LinkTopics, load_pick_config
from gazeintent.adapters.robot.config import check_velocity
from gazeintent.adapters.robot.executor import build_trajectory
from gazeintent.apps.cli import main
from gazeintent.apps.picks_example import HOME
from gazeintent.apps.robot_sim import plan
from gazeintent.apps.scene import table_scene


def _printed(capsys: pytest.CaptureFixture[str], tmp_path: Path, *args: str) -> Path:
    assert main(["picks-example", *args]) == 0
    path = tmp_path / "picks.toml"
    path.write_text(capsys.readouterr().out)
    return path


def test_printed_config_loads_and_names_the_sim_and_coco_labels(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cfg = load_pick_config(_printed(capsys, tmp_path))
    assert cfg.dry_run is False  # robot-sim executes the picks as printed
    sim_labels = {o.label for o in table_scene().objects}
    assert sim_labels <= set(cfg.objects), f"--source sim labels without a profile: {sim_labels - set(cfg.objects)}"
    assert {"cup", "bottle", "bowl", "scissors"} <= set(cfg.objects)
    assert set(cfg.objects) <= sim_labels | set(COCO_NAMES)  # every label is one a detector can report
    text = (tmp_path / "picks.toml").read_text()
    for label in sim_labels:
        assert label in text.split("[limits.")[0], "the header comment names the sim labels"
    assert load_pick_config(_printed(capsys, tmp_path, "--dry-run")).dry_run is True


def test_every_trajectory_is_valid_for_robot_sim(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cfg = load_pick_config(_printed(capsys, tmp_path))
    # robot-sim's joints and topics: the UR driver's, which robot-sim uses by default.
    assert cfg.joint_names == UR_JOINT_NAMES
    d = LinkTopics()
    assert (cfg.topics.trajectory, cfg.topics.joint_states, cfg.topics.gripper_command) == (
        d.trajectory, d.joint_states, d.gripper_command)
    for label, prof in cfg.objects.items():
        # The executor's preflight: the first waypoint is reachable from robot-sim's start pose.
        check_velocity(HOME, prof.approach[0].positions, prof.approach[0].time_from_start,
                       cfg.joint_names, cfg.limits, f"{label} approach from home")
        start = HOME
        for segment in (prof.approach, prof.retreat):
            active = plan(build_trajectory(cfg.joint_names, segment), UR_JOINT_NAMES, start, now=0.0)
            assert active.positions[-1] == segment[-1].positions, label
            start = segment[-1].positions
        assert prof.retreat[-1].positions == HOME, f"{label}: a pick ends back at home"


@pytest.mark.slow
def test_the_no_hardware_recipe_completes_picks(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The README recipe: robot-sim --localhost + run --source sim --detector scene --robot dds --picks."""
    picks = _printed(capsys, tmp_path)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(50, 190)), PYTHONUNBUFFERED="1")
    env.pop("CYCLONEDDS_URI", None)
    log = tmp_path / "traj.jsonl"
    sim = subprocess.Popen([sys.executable, "-m", "gazeintent.apps.cli", "robot-sim", "--localhost", "--duration", "120",
                            "--trajectory-log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, env=env)
    try:
        ready: list[str] = []
        reader = threading.Thread(target=lambda: ready.append(sim.stdout.readline()), daemon=True)  # type: ignore[union-attr]
        reader.start()
        reader.join(30)
        assert ready and "robot-sim ready" in ready[0], ready
        run = subprocess.run([sys.executable, "-m", "gazeintent.apps.cli", "run", "--source", "sim", "--detector", "scene",
                              "--robot", "dds", "--picks", str(picks), "--localhost", "--duration", "40"],
                             capture_output=True, text=True, env=env, timeout=300)
    finally:
        sim.terminate()
        sim.communicate(timeout=30)
    assert run.returncode == 0, run.stderr[-2000:]
    completed = [line for line in run.stderr.splitlines() if line.startswith("pick ") and ": completed" in line]
    assert completed, run.stderr[-2000:]
    assert log.read_text().count('"accepted": true') >= 2 * len(completed)  # approach + retreat per pick
