"""Pick configuration loading and validation: every mistake is caught on load with a clear message."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from gazeintent.adapters.robot import UR_JOINT_NAMES, PickConfigError, load_pick_config, parse_pick_config

EXAMPLE = Path(__file__).resolve().parents[1] / "python" / "gazeintent" / "adapters" / "robot" / "picks_example.toml"
HOME = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]


def base() -> dict[str, Any]:
    return {
        "dry_run": False,
        "limits": {n: {"min": -3.2, "max": 3.2, "max_velocity": 2.0} for n in UR_JOINT_NAMES},
        "objects": {
            "cup": {
                "grasp": 0.8,
                "approach": [
                    {"positions": [0.1, -1.5, 1.5, -1.5, -1.57, 0.0], "time_from_start": 0.5},
                    {"positions": [0.2, -1.4, 1.4, -1.5, -1.57, 0.0], "time_from_start": 1.0},
                ],
                "retreat": [{"positions": HOME, "time_from_start": 0.8}],
            }
        },
    }


def test_example_file_loads_and_defaults_to_dry_run() -> None:
    cfg = load_pick_config(EXAMPLE)
    assert cfg.dry_run is True
    assert cfg.joint_names == UR_JOINT_NAMES
    assert set(cfg.objects) == {"cup", "bottle"}
    assert cfg.objects["cup"].approach[-1].time_from_start == 3.0
    assert cfg.topics.trajectory == "/scaled_joint_trajectory_controller/joint_trajectory"


def test_dry_run_is_the_default() -> None:
    raw = base()
    del raw["dry_run"]
    assert parse_pick_config(raw).dry_run is True


def test_yaml_equals_toml(tmp_path: Path) -> None:
    import tomllib

    data = tomllib.loads(EXAMPLE.read_text())
    p = tmp_path / "picks.yaml"
    p.write_text(yaml.safe_dump(data))
    assert load_pick_config(p).objects == load_pick_config(EXAMPLE).objects


def mutate(path: list[Any], value: Any) -> dict[str, Any]:
    raw = copy.deepcopy(base())
    node: Any = raw
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return raw


_DELETE = object()
APPROACH = ["objects", "cup", "approach"]


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (["limits", "elbw_joint"], {"min": -1, "max": 1}, r"limits\.elbw_joint: unknown joint 'elbw_joint'"),
        (["limits", "elbow_joint"], _DELETE, r"no joint limits for elbow_joint"),
        (APPROACH + [0, "positions"], [0.0] * 5, r"approach\[0\]\.positions: expected 6 positions .* got 5"),
        (APPROACH + [1, "time_from_start"], 0.5, r"approach\[1\]\.time_from_start: times must increase strictly"),
        (APPROACH + [0, "time_from_start"], 0.0, r"approach\[0\]\.time_from_start: times must increase"),
        (APPROACH + [1, "positions"], [0.2, -1.4, 3.5, -1.5, -1.57, 0.0],
         r"approach\[1\]: elbow_joint = 3\.5000 rad is outside its joint limits"),
        (APPROACH + [1, "positions"], [1.5, -1.4, 1.4, -1.5, -1.57, 0.0],
         r"approach\[1\]: shoulder_pan_joint would move .* above its max_velocity"),
        (["objects", "cup", "retreat", 0, "time_from_start"], 0.05, r"retreat\[0\]: .* above its max_velocity"),
        (APPROACH + [0, "positions"], [0.1, "x", 1.5, -1.5, -1.57, 0.0], r"positions\[1\]: expected a number"),
        (APPROACH + [0, "positions"], [0.1, float("nan"), 1.5, -1.5, -1.57, 0.0], r"positions\[1\]: must be finite"),
        (APPROACH, [], r"approach: expected a non-empty list"),
        (["objects", "cup", "grasp"], _DELETE, r"objects\.cup: missing 'grasp'"),
        (["objects", "cup", "speed"], 3, r"objects\.cup: unknown key\(s\) 'speed'"),
        (["objects"], {}, r"no \[objects\.<label>\] pick profiles"),
        (["busy_policy"], "wait", r"busy_policy must be one of"),
        (["dry_run"], "no", r"dry_run must be true or false"),
        (["dryrun"], False, r"unknown key\(s\) 'dryrun'"),
        (["limits", "elbow_joint", "min"], 5.0, r"limits\.elbow_joint: min \(5\.0\) must be below max"),
        (["timeout_s"], 0, r"timeout_s: must be > 0"),
        (["topics"], {"trajectory": "no_slash"}, r"topics: .*absolute ROS 2 name"),
        (["backend"], "zenoh", r"backend must be one of"),
    ],
)
def test_invalid_config_is_refused_with_a_clear_message(path: list[Any], value: Any, message: str) -> None:
    with pytest.raises(PickConfigError, match=message):
        parse_pick_config(mutate(path, value))


def test_unknown_object_lookup_names_the_known_ones() -> None:
    cfg = parse_pick_config(base())
    with pytest.raises(KeyError, match=r"unknown object 'spoon'.*configured: cup"):
        cfg.profile("spoon")


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(PickConfigError, match="does not exist"):
        load_pick_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("dry_run = = true\n")
    with pytest.raises(PickConfigError, match="invalid TOML"):
        load_pick_config(bad)
    other = tmp_path / "picks.json"
    other.write_text("{}")
    with pytest.raises(PickConfigError, match="unsupported extension"):
        load_pick_config(other)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(PickConfigError, match="is empty"):
        load_pick_config(empty)
