"""Pick configuration: per-object joint-space trajectories and grasp profiles, joint limits, safety.

Loaded from TOML (``tomllib``) or YAML (``pyyaml``) and validated completely on load, so that a
mistake in the file is reported with its location before anything can move. See
``picks_example.toml`` next to this module for the format and ``docs/robot.md`` for its meaning.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gazeintent.adapters.robot.link import BACKENDS, UR_JOINT_NAMES, LinkTopics

__all__ = [
    "PickConfigError",
    "Waypoint",
    "JointLimit",
    "ObjectProfile",
    "PickConfig",
    "load_pick_config",
    "parse_pick_config",
    "check_within_limits",
    "check_velocity",
]

BUSY_POLICIES = ("refuse", "queue")


class PickConfigError(ValueError):
    """The pick configuration is invalid; the message names the offending entry."""


@dataclass(frozen=True)
class Waypoint:
    """Joint positions (rad, in ``PickConfig.joint_names`` order) to reach ``time_from_start`` s into a segment."""

    positions: tuple[float, ...]
    time_from_start: float


@dataclass(frozen=True)
class JointLimit:
    """Allowed position range (rad) of one joint and, optionally, its maximum speed (rad/s)."""

    min: float
    max: float
    max_velocity: float | None = None


@dataclass(frozen=True)
class ObjectProfile:
    """How to pick one object class: approach waypoints, gripper command, retreat waypoints.

    Times in ``approach`` and ``retreat`` count from the start of their own segment; the gripper
    command ``grasp`` is sent after the approach and given ``grasp_time_s`` to close.
    """

    label: str
    approach: tuple[Waypoint, ...]
    grasp: float
    grasp_time_s: float
    retreat: tuple[Waypoint, ...]


@dataclass(frozen=True)
class PickConfig:
    """Everything the pick executor needs; build it with :func:`load_pick_config`."""

    joint_names: tuple[str, ...]
    limits: Mapping[str, JointLimit]
    objects: Mapping[str, ObjectProfile]
    dry_run: bool = True
    busy_policy: str = "refuse"
    max_queue: int = 4
    cooldown_s: float = 2.0
    timeout_s: float = 1.0  # joint_states silence that counts as a dead link
    goal_tolerance: float = 0.01  # rad, per joint, for "reached the final waypoint"
    settle_timeout_s: float = 2.0  # extra time after a segment's last waypoint to get within tolerance
    discovery_timeout_s: float = 3.0  # how long to wait for the controller to subscribe
    min_confidence: float = 0.0
    backend: str = "auto"
    topics: LinkTopics = field(default_factory=LinkTopics)
    source: str = "<dict>"

    def profile(self, label: str) -> ObjectProfile:
        """The profile for ``label``; ``KeyError`` with the known labels if there is none."""
        try:
            return self.objects[label]
        except KeyError:
            raise KeyError(
                f"unknown object {label!r}: no pick profile in {self.source} "
                f"(configured: {', '.join(sorted(self.objects)) or 'none'})"
            ) from None


_TOP_KEYS = {
    "dry_run", "busy_policy", "max_queue", "cooldown_s", "timeout_s", "goal_tolerance", "settle_timeout_s",
    "discovery_timeout_s", "min_confidence", "backend", "joint_names", "topics", "limits", "objects",
}
_OBJECT_KEYS = {"approach", "grasp", "grasp_time_s", "retreat"}
_LIMIT_KEYS = {"min", "max", "max_velocity"}
_WAYPOINT_KEYS = {"positions", "time_from_start"}


def _number(value: Any, where: str, minimum: float | None = None, strictly: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PickConfigError(f"{where}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise PickConfigError(f"{where}: must be finite, got {value!r}")
    if minimum is not None and (v <= minimum if strictly else v < minimum):
        raise PickConfigError(f"{where}: must be {'>' if strictly else '>='} {minimum}, got {v}")
    return v


def _table(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise PickConfigError(f"{where}: expected a table/mapping, got {type(value).__name__}")
    return value


def _no_unknown(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise PickConfigError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(allowed))}")


def check_within_limits(
    positions: Sequence[float], joint_names: Sequence[str], limits: Mapping[str, JointLimit], where: str
) -> None:
    """Raise :class:`PickConfigError` if any position is outside its joint's [min, max]."""
    for name, q in zip(joint_names, positions):
        lim = limits[name]
        if not lim.min <= q <= lim.max:
            raise PickConfigError(f"{where}: {name} = {q:.4f} rad is outside its joint limits [{lim.min}, {lim.max}]")


def check_velocity(
    start: Sequence[float], end: Sequence[float], dt: float, joint_names: Sequence[str],
    limits: Mapping[str, JointLimit], where: str,
) -> None:
    """Raise :class:`PickConfigError` if moving start→end in ``dt`` s exceeds a joint's max velocity."""
    for name, a, b in zip(joint_names, start, end):
        vmax = limits[name].max_velocity
        if vmax is not None and abs(b - a) / dt > vmax * (1 + 1e-9):
            raise PickConfigError(
                f"{where}: {name} would move {abs(b - a):.4f} rad in {dt:.3f} s "
                f"({abs(b - a) / dt:.3f} rad/s), above its max_velocity {vmax} rad/s"
            )


def _waypoints(raw: Any, where: str, joint_names: tuple[str, ...], limits: Mapping[str, JointLimit]) -> tuple[Waypoint, ...]:
    if not isinstance(raw, Sequence) or isinstance(raw, (str, bytes)) or not raw:
        raise PickConfigError(f"{where}: expected a non-empty list of waypoints")
    out: list[Waypoint] = []
    previous_t = 0.0
    for i, item in enumerate(raw):
        w = f"{where}[{i}]"
        tab = _table(item, w)
        _no_unknown(tab, _WAYPOINT_KEYS, w)
        if "positions" not in tab or "time_from_start" not in tab:
            raise PickConfigError(f"{w}: needs 'positions' and 'time_from_start'")
        pos_raw = tab["positions"]
        if not isinstance(pos_raw, Sequence) or isinstance(pos_raw, (str, bytes)):
            raise PickConfigError(f"{w}.positions: expected a list of numbers")
        if len(pos_raw) != len(joint_names):
            raise PickConfigError(
                f"{w}.positions: expected {len(joint_names)} positions (one per joint: {', '.join(joint_names)}), "
                f"got {len(pos_raw)}"
            )
        positions = tuple(_number(v, f"{w}.positions[{j}]") for j, v in enumerate(pos_raw))
        t = _number(tab["time_from_start"], f"{w}.time_from_start")
        if t <= previous_t:
            raise PickConfigError(
                f"{w}.time_from_start: times must increase strictly (and start above 0); got {t} after {previous_t}"
            )
        check_within_limits(positions, joint_names, limits, w)
        if out:
            check_velocity(out[-1].positions, positions, t - previous_t, joint_names, limits, w)
        out.append(Waypoint(positions, t))
        previous_t = t
    return tuple(out)


def parse_pick_config(data: Mapping[str, Any], source: str = "<dict>") -> PickConfig:
    """Validate a configuration mapping (as read from TOML/YAML) and build a :class:`PickConfig`."""
    root = _table(data, source)
    _no_unknown(root, _TOP_KEYS, source)

    names_raw = root.get("joint_names", list(UR_JOINT_NAMES))
    if not isinstance(names_raw, Sequence) or isinstance(names_raw, str) or not names_raw or not all(
        isinstance(n, str) and n for n in names_raw
    ):
        raise PickConfigError(f"{source}: joint_names must be a non-empty list of joint names")
    joint_names = tuple(names_raw)
    if len(set(joint_names)) != len(joint_names):
        raise PickConfigError(f"{source}: joint_names has duplicates: {list(joint_names)}")

    limits_raw = _table(root.get("limits", {}), f"{source}: limits")
    limits: dict[str, JointLimit] = {}
    for name, raw in limits_raw.items():
        w = f"limits.{name}"
        if name not in joint_names:
            raise PickConfigError(f"{w}: unknown joint {name!r}; joints are {', '.join(joint_names)}")
        tab = _table(raw, w)
        _no_unknown(tab, _LIMIT_KEYS, w)
        if "min" not in tab or "max" not in tab:
            raise PickConfigError(f"{w}: needs 'min' and 'max' (rad)")
        lo, hi = _number(tab["min"], f"{w}.min"), _number(tab["max"], f"{w}.max")
        if lo >= hi:
            raise PickConfigError(f"{w}: min ({lo}) must be below max ({hi})")
        vmax = tab.get("max_velocity")
        limits[name] = JointLimit(lo, hi, None if vmax is None else _number(vmax, f"{w}.max_velocity", 0.0, strictly=True))
    missing = [n for n in joint_names if n not in limits]
    if missing:
        raise PickConfigError(f"{source}: no joint limits for {', '.join(missing)} (every joint needs [limits.<joint>] min/max)")

    objects_raw = _table(root.get("objects", {}), f"{source}: objects")
    if not objects_raw:
        raise PickConfigError(f"{source}: no [objects.<label>] pick profiles defined")
    objects: dict[str, ObjectProfile] = {}
    for label, raw in objects_raw.items():
        w = f"objects.{label}"
        tab = _table(raw, w)
        _no_unknown(tab, _OBJECT_KEYS, w)
        for key in ("approach", "grasp", "retreat"):
            if key not in tab:
                raise PickConfigError(f"{w}: missing {key!r}")
        approach = _waypoints(tab["approach"], f"{w}.approach", joint_names, limits)
        retreat = _waypoints(tab["retreat"], f"{w}.retreat", joint_names, limits)
        # The retreat starts where the approach ended.
        check_velocity(approach[-1].positions, retreat[0].positions, retreat[0].time_from_start, joint_names, limits,
                       f"{w}.retreat[0]")
        objects[str(label)] = ObjectProfile(
            label=str(label),
            approach=approach,
            grasp=_number(tab["grasp"], f"{w}.grasp"),
            grasp_time_s=_number(tab.get("grasp_time_s", 0.5), f"{w}.grasp_time_s", 0.0),
            retreat=retreat,
        )

    dry_run = root.get("dry_run", True)
    if not isinstance(dry_run, bool):
        raise PickConfigError(f"{source}: dry_run must be true or false, got {dry_run!r}")
    busy_policy = root.get("busy_policy", "refuse")
    if busy_policy not in BUSY_POLICIES:
        raise PickConfigError(f"{source}: busy_policy must be one of {BUSY_POLICIES}, got {busy_policy!r}")
    backend = root.get("backend", "auto")
    if backend not in BACKENDS:
        raise PickConfigError(f"{source}: backend must be one of {BACKENDS}, got {backend!r}")
    max_queue = root.get("max_queue", 4)
    if isinstance(max_queue, bool) or not isinstance(max_queue, int) or max_queue < 1:
        raise PickConfigError(f"{source}: max_queue must be an integer >= 1, got {max_queue!r}")
    topics_raw = _table(root.get("topics", {}), f"{source}: topics")
    known_topics = set(LinkTopics.__dataclass_fields__)
    _no_unknown(topics_raw, known_topics, "topics")
    try:
        topics = LinkTopics(**{k: str(v) for k, v in topics_raw.items()})
    except ValueError as exc:
        raise PickConfigError(f"topics: {exc}") from None

    return PickConfig(
        joint_names=joint_names,
        limits=limits,
        objects=objects,
        dry_run=dry_run,
        busy_policy=busy_policy,
        max_queue=max_queue,
        cooldown_s=_number(root.get("cooldown_s", 2.0), "cooldown_s", 0.0),
        timeout_s=_number(root.get("timeout_s", 1.0), "timeout_s", 0.0, strictly=True),
        goal_tolerance=_number(root.get("goal_tolerance", 0.01), "goal_tolerance", 0.0, strictly=True),
        settle_timeout_s=_number(root.get("settle_timeout_s", 2.0), "settle_timeout_s", 0.0),
        discovery_timeout_s=_number(root.get("discovery_timeout_s", 3.0), "discovery_timeout_s", 0.0),
        min_confidence=_number(root.get("min_confidence", 0.0), "min_confidence", 0.0),
        backend=backend,
        topics=topics,
        source=source,
    )


def load_pick_config(path: str | Path) -> PickConfig:
    """Read and validate a pick configuration from a ``.toml`` or ``.yaml``/``.yml`` file."""
    p = Path(path)
    if not p.is_file():
        raise PickConfigError(f"pick config {p} does not exist")
    suffix = p.suffix.lower()
    try:
        if suffix == ".toml":
            with p.open("rb") as fh:
                data = tomllib.load(fh)
        elif suffix in (".yaml", ".yml"):
            import yaml

            with p.open("r", encoding="utf-8") as fh:
                data = yaml.safe_load(fh)
        else:
            raise PickConfigError(f"pick config {p}: unsupported extension {suffix!r} (use .toml, .yaml or .yml)")
    except tomllib.TOMLDecodeError as exc:
        raise PickConfigError(f"pick config {p}: invalid TOML: {exc}") from None
    except PickConfigError:
        raise
    except Exception as exc:  # yaml.YAMLError and friends
        raise PickConfigError(f"pick config {p}: could not parse: {exc}") from None
    if data is None:
        raise PickConfigError(f"pick config {p} is empty")
    return parse_pick_config(data, source=str(p))
