"""``gazeintent picks-example``: print a pick configuration that works with ``gazeintent robot-sim``.

The no-hardware recipe (README, docs/robot.md)::

    gazeintent picks-example > picks.toml
    gazeintent robot-sim --localhost                                   # terminal 1
    gazeintent run --source sim --detector scene --robot dds --picks picks.toml --localhost

The printed TOML has one pick profile per label the ``--source sim`` table scene reports
(:func:`gazeintent.apps.scene.table_scene`: cup, cat, person, airplane) and per graspable COCO class
a real detector would report on a table (cup, bottle, bowl, …). Limits, topics and joint names
are those of ``picks_example.toml`` (a UR arm with the Universal Robots ROS 2 driver's topics,
which ``robot-sim`` also uses). Every approach starts from robot-sim's initial pose, so the
first pick is reachable without a move the executor would refuse.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Sequence

from gazeintent.apps.cli_args import output_file

__all__ = ["SIM_LABELS", "COCO_TABLE_LABELS", "HOME", "example_toml", "add_arguments", "main"]

# robot-sim's initial joint positions (UR joint order) and the pose every pick returns to.
HOME: tuple[float, ...] = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)


def _sim_labels() -> tuple[str, ...]:
    # Read from the scene tables (not table_scene(), which builds the image) so that a new
    # object in the sim scene gets a profile here without an edit.
    from gazeintent.apps.scene import PHOTO_OBJECTS, TABLE_LAYOUT

    return tuple(dict.fromkeys(PHOTO_OBJECTS[name].label for name in TABLE_LAYOUT))


SIM_LABELS: tuple[str, ...] = _sim_labels()
# COCO classes (gazeintent.adapters.detection.coco spelling) that a hand can pick off a table.
COCO_TABLE_LABELS: tuple[str, ...] = (
    "cup", "bottle", "wine glass", "bowl", "banana", "apple", "orange", "scissors",
    "cell phone", "remote", "mouse", "book", "teddy bear", "spoon",
)  # fmt: skip

# Joint limits of picks_example.toml: (min, max, max_velocity) per UR joint.
_LIMITS: tuple[tuple[str, float, float, float], ...] = (
    ("shoulder_pan_joint", -3.14, 3.14, 1.0),
    ("shoulder_lift_joint", -3.14, 0.0, 1.0),
    ("elbow_joint", -3.0, 3.0, 1.0),
    ("wrist_1_joint", -3.14, 3.14, 1.5),
    ("wrist_2_joint", -3.14, 3.14, 1.5),
    ("wrist_3_joint", -6.28, 6.28, 2.0),
)


def _positions(q: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:.2f}" for v in q) + "]"


def _key(label: str) -> str:
    return label if label.replace("_", "").replace("-", "").isalnum() else f'"{label}"'


def _profile(label: str, index: int, count: int) -> list[str]:
    # One table position per label: the pan angle spreads the labels over ±0.8 rad so that the
    # trajectory log shows which object was picked; lift/elbow/wrist reach down to the table.
    pan = -0.8 + 1.6 * index / max(1, count - 1)
    above = (pan, -1.35, 1.60, -1.80, -1.57, 0.0)
    down = (pan, -1.20, 1.75, -2.10, -1.57, 0.0)
    return [
        f"[objects.{_key(label)}]",
        "grasp = 0.8",
        "grasp_time_s = 0.5",
        "approach = [",
        f"  {{ positions = {_positions(above)}, time_from_start = 2.0 }},",
        f"  {{ positions = {_positions(down)}, time_from_start = 3.0 }},",
        "]",
        "retreat = [",
        f"  {{ positions = {_positions(above)}, time_from_start = 1.0 }},",
        f"  {{ positions = {_positions(HOME)}, time_from_start = 3.0 }},",
        "]",
        "",
    ]


def example_toml(dry_run: bool = False) -> str:
    """The pick configuration text (TOML) that ``gazeintent picks-example`` prints."""
    labels = list(dict.fromkeys([*SIM_LABELS, *COCO_TABLE_LABELS]))
    out = [
        "# Pick configuration for gazeintent (gazeintent.adapters.robot.load_pick_config), printed by",
        "# 'gazeintent picks-example'. Made for the stand-in arm 'gazeintent robot-sim':",
        "#   gazeintent robot-sim --localhost",
        "#   gazeintent run --source sim --detector scene --robot dds --picks picks.toml --localhost",
        "# The waypoints have never been checked on a real cell. On a real UR arm: start with",
        "# dry_run = true, check every trajectory at reduced speed on the teach pendant first.",
        "#",
        f"# Labels of the '--source sim' table scene: {', '.join(SIM_LABELS)}",
        "# (photographs the simulated detector labels so; drop them for a real cell).",
        "# COCO labels a real detector gives graspable things on a table:",
        *textwrap.wrap(", ".join(COCO_TABLE_LABELS), 96, initial_indent="#   ", subsequent_indent="#   "),
        "# A selection whose label has no [objects.<label>] table is refused (nothing is sent).",
        "",
        f"dry_run = {'true' if dry_run else 'false'}"
        + ("" if dry_run else "             # robot-sim executes the picks; true = only log them"),
        'busy_policy = "queue"       # selections made during a pick wait (at most max_queue)',
        "max_queue = 4",
        "cooldown_s = 1.0",
        "timeout_s = 1.0             # /joint_states silent this long mid-pick => abort",
        "goal_tolerance = 0.01",
        "settle_timeout_s = 2.0",
        "discovery_timeout_s = 3.0",
        "min_confidence = 0.0",
        'backend = "auto"            # rclpy if sourced, else DDS (what robot-sim speaks)',
        "",
        "joint_names = [" + ", ".join(f'"{name}"' for name, *_ in _LIMITS) + "]",
        "",
        "[topics]                    # the Universal Robots ROS 2 driver's, which robot-sim uses too",
        'trajectory = "/scaled_joint_trajectory_controller/joint_trajectory"',
        'joint_states = "/joint_states"',
        'gripper_command = "/gazeintent/gripper_command"',
        'selection = "/gazeintent/selection"',
        "",
    ]
    for name, lo, hi, vmax in _LIMITS:
        out += [f"[limits.{name}]", f"min = {lo}", f"max = {hi}", f"max_velocity = {vmax}"]
    out.append("")
    for i, label in enumerate(labels):
        out += _profile(label, i, len(labels))
    return "\n".join(out)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent picks-example``."""
    parser.description = (
        "Print a pick configuration (TOML) that works as it is with 'gazeintent robot-sim' and "
        "'gazeintent run --source sim --detector scene --robot dds --picks FILE': one pick per label of the "
        "simulated scene and per graspable COCO class. Redirect it to a file: gazeintent picks-example > picks.toml"
    )
    parser.add_argument("--dry-run", action="store_true", help="print dry_run = true (log the picks, send nothing)")
    parser.add_argument("-o", "--output", type=output_file, default=None, help="write to this file instead of stdout")


def main(args: argparse.Namespace) -> int:
    """Print (or write) the example pick configuration."""
    text = example_toml(dry_run=args.dry_run)
    if args.output is None:
        sys.stdout.write(text)
    else:
        args.output.write_text(text, encoding="utf-8")
        print(f"wrote {args.output}", file=sys.stderr)
    return 0
