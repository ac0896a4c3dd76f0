"""The pick executor: turns a confirmed :class:`~gazeintent.method.types.Selection` into a robot pick, safely.

A pick of object ``label`` is three segments from its :class:`~gazeintent.adapters.robot.config.ObjectProfile`:
approach (a JointTrajectory), grasp (a gripper command, then ``grasp_time_s``), retreat (a
JointTrajectory). Each trajectory is followed through ``/joint_states`` and counts as done when every
joint is within ``goal_tolerance`` of the segment's last waypoint, no earlier than its scheduled time.

Safety rules enforced here:

* only a confirmed ``Selection`` (finite times, eyes closed then opened, confidence ≥ ``min_confidence``)
  of a configured object starts a pick; anything else is refused with a reason and nothing is sent;
* ``dry_run`` (the default) sends nothing to the controller, it logs what it would send;
* one pick at a time: others are refused or queued (``busy_policy``); a cooldown follows each pick;
* before moving: fresh joint states, a subscribed controller, the current position inside the
  limits and the first move within each joint's ``max_velocity``;
* mid-pick: ``/joint_states`` silent for ``timeout_s`` or the controller gone → abort with a reason;
  :meth:`PickExecutor.cancel` aborts too; an abort with a live link commands "hold here".
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

from gazeintent.adapters.robot.config import (
    PickConfig,
    PickConfigError,
    Waypoint,
    check_velocity,
    check_within_limits,
)
from gazeintent.adapters.robot.link import LinkError, RobotLink
from gazeintent.method.types import Detection, Selection

if TYPE_CHECKING:  # the messages need cyclonedds ([ros]); a RobotLink has checked they import
    from gazeintent.adapters.robot import messages as m

__all__ = ["PickStatus", "PickResult", "PickExecutor", "build_trajectory", "hold_trajectory"]

log = logging.getLogger(__name__)

_POLL_S = 0.01  # how often the monitor loop looks at the joint states


class PickStatus(str, Enum):
    """How a pick request ended."""

    COMPLETED = "completed"
    ABORTED = "aborted"
    REFUSED = "refused"
    DRY_RUN = "dry_run"


@dataclass(frozen=True)
class PickResult:
    """The outcome of one pick request.

    ``wait_s`` is the time from submission to the start of motion (queue, checks), ``duration_s``
    the time from the first command sent to the end; ``phase`` is where it ended
    ("checks", "approach", "grasp", "retreat", "done"); ``sent`` counts the messages published
    to the controller and gripper topics.
    """

    status: PickStatus
    reason: str
    label: str | None = None
    track_id: int | None = None
    phase: str = "checks"
    wait_s: float = 0.0
    duration_s: float = 0.0
    sent: int = 0
    planned_s: float = 0.0  # total scheduled motion + grasp time of the profile

    @property
    def ok(self) -> bool:
        """True for a completed pick or a dry run."""
        return self.status in (PickStatus.COMPLETED, PickStatus.DRY_RUN)


def build_trajectory(joint_names: Sequence[str], waypoints: Sequence[Waypoint], frame_id: str = "") -> m.Message:
    """A JointTrajectory with positions only; a zero header stamp means "start on receipt" (ROS JTC)."""
    from gazeintent.adapters.robot import messages as m

    return m.JointTrajectory(
        header=m.Header(stamp=m.Time(0, 0), frame_id=frame_id),
        joint_names=list(joint_names),
        points=[
            m.JointTrajectoryPoint(positions=list(w.positions), time_from_start=m.duration_from_seconds(w.time_from_start))
            for w in waypoints
        ],
    )


def hold_trajectory(joint_names: Sequence[str], positions: Sequence[float], settle_s: float = 0.1) -> m.Message:
    """A one-point trajectory to the current position: makes a joint trajectory controller stop there."""
    return build_trajectory(joint_names, [Waypoint(tuple(positions), settle_s)])


class _Abort(Exception):
    def __init__(self, status: PickStatus, reason: str) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason


@dataclass
class _Job:
    selection: Selection
    detection: Detection | None
    future: Future[PickResult]
    submitted: float = field(default_factory=time.monotonic)


class PickExecutor:
    """Executes picks for confirmed selections over a :class:`~gazeintent.adapters.robot.link.RobotLink`.

    ``submit(selection)`` never blocks: it returns a ``Future[PickResult]`` that is already done for
    refusals and dry runs, and completes when a real pick ends. ``on_result`` (if given) is called
    with every result: on the caller's thread for refusals and dry runs, on the executor's worker
    thread for picks that ran. The executor subscribes to the link's joint states
    at construction; it does not close the link.
    """

    def __init__(self, config: PickConfig, link: RobotLink, on_result: Callable[[PickResult], None] | None = None) -> None:
        self.config = config
        self.link = link
        self.on_result = on_result
        self.results: deque[PickResult] = deque(maxlen=1000)  # the most recent results, newest last
        self._lock = threading.Lock()
        self._state_cv = threading.Condition()
        self._positions: dict[str, float] = {}
        self._last_state: float | None = None  # monotonic time of the last joint state
        self._states_received = 0
        self._queue: deque[_Job] = deque()
        self._active: _Job | None = None
        self._cancel = threading.Event()
        self._cooldown_until = 0.0
        self._closed = False
        self._worker: threading.Thread | None = None
        link.subscribe_joint_states(self._on_joint_state)

    # --- joint state tracking ----------------------------------------------------------------
    def _on_joint_state(self, msg: m.Message) -> None:
        if len(msg.name) != len(msg.position):
            log.warning("ignoring JointState with %d names and %d positions", len(msg.name), len(msg.position))
            return
        with self._state_cv:
            for name, q in zip(msg.name, msg.position):
                if math.isfinite(q):
                    self._positions[name] = float(q)
            self._last_state = time.monotonic()
            self._states_received += 1
            self._state_cv.notify_all()

    def current_positions(self) -> tuple[float, ...] | None:
        """The latest reported positions of the configured joints, or None if some are unknown."""
        with self._state_cv:
            try:
                return tuple(self._positions[n] for n in self.config.joint_names)
            except KeyError:
                return None

    def joint_state_age(self) -> float:
        """Seconds since the last joint state (inf if none yet)."""
        with self._state_cv:
            return math.inf if self._last_state is None else time.monotonic() - self._last_state

    @property
    def busy(self) -> bool:
        """Whether a pick is running or waiting in the queue."""
        with self._lock:
            return self._active is not None or bool(self._queue)

    # --- public API ----------------------------------------------------------------------------
    def submit(self, selection: Selection, detection: Detection | None = None) -> Future[PickResult]:
        """Request the pick of a confirmed selection; see the class docstring for what happens."""
        future: Future[PickResult] = Future()
        label = getattr(selection, "label", None)
        track_id = getattr(selection, "track_id", None)

        def refuse(reason: str) -> Future[PickResult]:
            log.warning("pick refused: %s", reason)
            self._finish(future, PickResult(PickStatus.REFUSED, reason, label if isinstance(label, str) else None,
                                            track_id if isinstance(track_id, int) else None))
            return future

        problem = self._selection_problem(selection)
        if problem:
            return refuse(problem)
        try:
            profile = self.config.profile(selection.label)
        except KeyError as exc:
            return refuse(str(exc.args[0]))
        planned = _planned_time(profile.approach, profile.grasp_time_s, profile.retreat)

        if self.config.dry_run:
            for segment, wps in (("approach", profile.approach), ("retreat", profile.retreat)):
                log.info("[dry run] would send %s to %s: %r", segment, self.link.topics.trajectory,
                         build_trajectory(self.config.joint_names, wps))
            log.info("[dry run] would send gripper %.3f to %s", profile.grasp, self.link.topics.gripper_command)
            self._publish_selection(selection, detection)
            self._finish(future, PickResult(PickStatus.DRY_RUN, "dry_run = true: nothing sent to the controller",
                                            selection.label, selection.track_id, "done", planned_s=planned))
            return future

        reason: str | None = None
        with self._lock:
            now = time.monotonic()
            busy = self._active is not None or bool(self._queue)
            if self._closed:
                reason = "the pick executor is closed"
            elif busy and self.config.busy_policy == "refuse":
                running = self._active.selection.label if self._active else self._queue[0].selection.label
                reason = f"busy: a pick of {running!r} is in progress (busy_policy = 'refuse')"
            elif busy and len(self._queue) >= self.config.max_queue:
                reason = f"busy: the pick queue is full ({self.config.max_queue} waiting)"
            elif not busy and now < self._cooldown_until and self.config.busy_policy == "refuse":
                reason = f"cooldown: {self._cooldown_until - now:.2f} s left after the previous pick"
            else:
                self._queue.append(_Job(selection, detection, future))
                self._ensure_worker()
        if reason is not None:  # refused outside the lock: on_result may call back into us
            return refuse(reason)
        self._publish_selection(selection, detection)
        return future

    def cancel(self) -> int:
        """Abort the running pick (the robot is told to hold) and drop queued ones; returns how many."""
        with self._lock:
            queued, self._queue = list(self._queue), deque()
            had_active = self._active is not None
            if had_active:
                self._cancel.set()
        for job in queued:
            self._finish(job.future, PickResult(PickStatus.ABORTED, "cancelled before it started",
                                                job.selection.label, job.selection.track_id))
        return len(queued) + int(had_active)

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until no pick runs or waits; False on timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.busy:
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(_POLL_S)
        return True

    def close(self, timeout: float = 5.0) -> None:
        """Cancel everything and stop the worker thread (the link stays open)."""
        with self._lock:
            self._closed = True
        self.cancel()
        worker = self._worker
        if worker is not None:
            worker.join(timeout)

    def __enter__(self) -> PickExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- checks ------------------------------------------------------------------------------------
    def _selection_problem(self, selection: Any) -> str | None:
        if not isinstance(selection, Selection):
            return (f"not a confirmed selection: got {type(selection).__name__}; only a gazeintent.method.types.Selection "
                    "(an eye-gesture-confirmed choice) can start a pick")
        for name in ("timestamp", "closure_start", "closure_end", "confidence"):
            v = getattr(selection, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                return f"selection not confirmed: {name} = {v!r} is not a finite number"
        if not selection.closure_end > selection.closure_start:
            return (f"selection not confirmed: the eye closure ends at {selection.closure_end} which is not after "
                    f"its start {selection.closure_start}")
        if not isinstance(selection.label, str) or not selection.label:
            return f"selection has no object label: {selection.label!r}"
        if selection.confidence < self.config.min_confidence:
            return f"selection confidence {selection.confidence:.3f} is below min_confidence {self.config.min_confidence}"
        return None

    def _publish_selection(self, selection: Selection, detection: Detection | None) -> None:
        try:
            self.link.publish_selection(selection, detection)
        except Exception as exc:  # noqa: BLE001  (reporting the selection must not stop the pick logic)
            log.warning("could not publish the selection: %s", exc)

    # --- worker ------------------------------------------------------------------------------------
    def _ensure_worker(self) -> None:
        if self._worker is None or not self._worker.is_alive():
            self._worker = threading.Thread(target=self._run, name="gazeintent-pick-executor", daemon=True)
            self._worker.start()

    def _run(self) -> None:
        while True:
            with self._lock:
                if not self._queue:
                    self._worker = None
                    return
                wait = self._cooldown_until - time.monotonic()
            if wait > 0:  # queued picks wait out the cooldown
                time.sleep(min(wait, 0.05))
                continue
            with self._lock:
                if not self._queue:
                    continue
                job = self._queue.popleft()
                self._active = job
                self._cancel.clear()
            try:
                result = self._execute(job)
            except Exception as exc:  # noqa: BLE001  (never leave a future unresolved)
                log.exception("pick failed unexpectedly")
                result = PickResult(PickStatus.ABORTED, f"internal error: {exc!r}", job.selection.label, job.selection.track_id)
            with self._lock:
                self._active = None
                if result.sent:
                    self._cooldown_until = time.monotonic() + self.config.cooldown_s
            self._finish(job.future, result)

    def _finish(self, future: Future[PickResult], result: PickResult) -> None:
        self.results.append(result)
        if result.status in (PickStatus.ABORTED,):
            log.error("pick %s: %s", result.status.value, result.reason)
        else:
            log.info("pick %s: %s", result.status.value, result.reason)
        if not future.done():
            future.set_result(result)
        if self.on_result is not None:
            try:
                self.on_result(result)
            except Exception:  # noqa: BLE001
                log.exception("on_result callback raised")

    def _execute(self, job: _Job) -> PickResult:
        cfg = self.config
        sel = job.selection
        profile = cfg.profile(sel.label)
        planned = _planned_time(profile.approach, profile.grasp_time_s, profile.retreat)
        sent = 0
        phase = "checks"
        started: float | None = None

        def result(status: PickStatus, reason: str) -> PickResult:
            end = time.monotonic()
            begin = started if started is not None else end
            return PickResult(status, reason, sel.label, sel.track_id, phase, begin - job.submitted, end - begin, sent, planned)

        try:
            self._preflight(profile.approach[0])
            started = time.monotonic()
            phase = "approach"
            self.link.publish_trajectory(build_trajectory(cfg.joint_names, profile.approach))
            sent += 1
            self._follow(profile.approach, started)
            phase = "grasp"
            self.link.publish_gripper(profile.grasp)
            sent += 1
            self._watch_for(profile.grasp_time_s)
            phase = "retreat"
            t_retreat = time.monotonic()
            self.link.publish_trajectory(build_trajectory(cfg.joint_names, profile.retreat))
            sent += 1
            self._follow(profile.retreat, t_retreat)
            phase = "done"
            return result(PickStatus.COMPLETED, f"picked {sel.label!r} (track {sel.track_id})")
        except _Abort as exc:
            if exc.status is PickStatus.ABORTED and sent:
                self._hold()
            return result(exc.status, exc.reason)
        except PickConfigError as exc:
            return result(PickStatus.REFUSED, str(exc))
        except LinkError as exc:  # the link itself failed (closed, DDS error): stop, say why
            status = PickStatus.ABORTED if sent else PickStatus.REFUSED
            return result(status, f"robot link error: {exc}")

    def _preflight(self, first: Waypoint) -> tuple[float, ...]:
        cfg = self.config
        # Fresh joint states, so we know where the arm is and that the robot is alive.
        deadline = time.monotonic() + cfg.timeout_s
        with self._state_cv:
            while self._last_state is None or time.monotonic() - self._last_state > cfg.timeout_s:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise _Abort(PickStatus.REFUSED, f"robot not reporting: no joint states on {self.link.topics.joint_states} "
                                                    f"in the last {cfg.timeout_s} s; nothing sent")
                self._state_cv.wait(min(left, 0.05))
        current = self.current_positions()
        if current is None:
            with self._state_cv:
                missing = [n for n in cfg.joint_names if n not in self._positions]
            raise _Abort(PickStatus.REFUSED, f"joint states lack {', '.join(missing)}; nothing sent")
        check_within_limits(current, cfg.joint_names, cfg.limits, "current robot position")
        check_velocity(current, first.positions, first.time_from_start, cfg.joint_names, cfg.limits,
                       "first approach waypoint from the current position")
        if self._cancel.is_set():
            raise _Abort(PickStatus.ABORTED, "cancelled")
        if not self.link.wait_for_trajectory_subscriber(cfg.discovery_timeout_s):
            raise _Abort(PickStatus.REFUSED, f"no controller subscribed to {self.link.topics.trajectory} within "
                                            f"{cfg.discovery_timeout_s} s; nothing sent")
        return current

    def _check_alive(self) -> None:
        if self._cancel.is_set():
            raise _Abort(PickStatus.ABORTED, "cancelled")
        age = self.joint_state_age()
        if age > self.config.timeout_s:
            raise _Abort(PickStatus.ABORTED, f"link lost: no joint states on {self.link.topics.joint_states} for "
                                            f"{age:.2f} s (timeout_s = {self.config.timeout_s})")
        if self.link.trajectory_subscriber_count() == 0:
            raise _Abort(PickStatus.ABORTED, f"link lost: the controller stopped listening on {self.link.topics.trajectory}")

    def _watch_for(self, seconds_to_wait: float) -> None:
        end = time.monotonic() + seconds_to_wait
        while time.monotonic() < end:
            self._check_alive()
            time.sleep(_POLL_S)
        self._check_alive()

    def _follow(self, waypoints: Sequence[Waypoint], t0: float) -> None:
        cfg = self.config
        target = waypoints[-1].positions
        scheduled = t0 + waypoints[-1].time_from_start
        give_up = scheduled + cfg.settle_timeout_s
        while True:
            self._check_alive()
            now = time.monotonic()
            current = self.current_positions()
            errors = [abs(a - b) for a, b in zip(current or (), target)]
            if now >= scheduled and current is not None and max(errors) <= cfg.goal_tolerance:
                return
            if now > give_up:
                worst = max(range(len(errors)), key=errors.__getitem__) if errors else 0
                raise _Abort(PickStatus.ABORTED,
                             f"did not reach the final waypoint within {cfg.settle_timeout_s} s after its time: "
                             f"{cfg.joint_names[worst]} is {errors[worst] if errors else math.nan:.4f} rad off "
                             f"(goal_tolerance {cfg.goal_tolerance})")
            time.sleep(_POLL_S)

    def _hold(self) -> None:
        current = self.current_positions()
        if current is None:
            return
        try:
            self.link.publish_trajectory(hold_trajectory(self.config.joint_names, current))
        except Exception as exc:  # noqa: BLE001  (the link may be the thing that failed)
            log.warning("could not command the robot to hold: %s", exc)


def _planned_time(approach: Sequence[Waypoint], grasp_time_s: float, retreat: Sequence[Waypoint]) -> float:
    return approach[-1].time_from_start + grasp_time_s + retreat[-1].time_from_start
