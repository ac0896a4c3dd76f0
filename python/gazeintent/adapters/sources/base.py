"""The one interface every eye-tracker source implements, and the pieces they share.

A :class:`GazeSource` delivers a stream of time-stamped items — :class:`~gazeintent.method.types.Frame`
(world-camera images), :class:`~gazeintent.method.types.GazeSample` (gaze in frame pixels, origin
top-left) and :class:`~gazeintent.method.types.EyeEvent` (blink onsets/offsets, eyelid aperture) —
either pulled (``read(timeout)``, iteration) or pushed to a callback (``pump``).

Ordering contract: within each kind (frames, gaze, eye events) timestamps never go backwards.
Recordings are checked when they are loaded (an out-of-order file raises ``ValueError`` naming
the file and row); live sources *drop* an out-of-order item, log a warning and count it under
``status.dropped["out_of_order"]`` — a live loop must not die because the tracker sent one
stale datum. Across kinds, recordings are merged by timestamp; live sources deliver in arrival
order (a world frame is published after the gaze that is mapped onto it, so cross-kind order
is not a property of the wire).
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Literal

from gazeintent.method.types import EyeEvent, Frame, GazeSample

__all__ = [
    "Item",
    "ClockEpoch",
    "SourceStatus",
    "GazeSource",
    "ReplaySource",
    "OrderGuard",
    "DropCounter",
    "EndOfStream",
    "item_kind",
]

Item = Frame | GazeSample | EyeEvent

log = logging.getLogger(__name__)


class EndOfStream(Exception):
    """Raised by :meth:`GazeSource.read` once a finite source (a recording) has no more items."""


def item_kind(item: Item) -> Literal["frame", "gaze", "eye"]:
    """The stream an item belongs to: ``"frame"``, ``"gaze"`` or ``"eye"``."""
    if isinstance(item, GazeSample):
        return "gaze"
    if isinstance(item, Frame):
        return "frame"
    if isinstance(item, EyeEvent):
        return "eye"
    raise TypeError(f"not a source item: {type(item).__name__}")


@dataclass(frozen=True)
class ClockEpoch:
    """The tracker's clock went backwards (a restarted tracker, or another client set its clock):
    from here on the source adds ``shift`` seconds to the tracker's timestamps so the stream it
    delivers keeps increasing.

    ``index`` counts epochs from 1 (the clock of the first connection is epoch 0);
    ``tracker_time`` is the tracker's own clock when the jump was measured and ``time`` the same
    instant on the delivered timeline (``tracker_time + shift``); ``jump`` is how far the clock
    went back (seconds, > 0); ``gap`` the outage the epoch follows (0 when the clock jumped
    without a reconnect); ``wall_time`` is ``time.time()`` at detection. A consumer that records
    the stream should record these too: delivered timestamps of epoch ``k`` are tracker time
    + ``shift``, not tracker time.
    """

    index: int
    tracker_time: float
    time: float
    jump: float
    shift: float
    gap: float
    wall_time: float


@dataclass
class SourceStatus:
    """A snapshot of a source's health, for a status line or a log.

    ``state`` is one of ``connecting``, ``connected``, ``reconnecting``, ``playing``,
    ``finished``, ``closed``. ``gaps`` lists the length in seconds of each outage that has
    ended (connection lost → data flowing again); ``current_gap`` is the length of the outage
    in progress (0 when connected). ``epochs`` lists every backwards jump of the tracker's
    clock the source re-based (:class:`ClockEpoch`, oldest first); ``timestamp_shift`` is the
    offset currently added to the tracker's timestamps (0 until the first epoch).
    """

    state: str
    connected: bool
    received: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    gaps: list[float] = field(default_factory=list)
    current_gap: float = 0.0
    reconnects: int = 0
    detail: str = ""
    epochs: list[ClockEpoch] = field(default_factory=list)
    timestamp_shift: float = 0.0

    @property
    def dropped_total(self) -> int:
        """Number of items/messages dropped for any reason."""
        return sum(self.dropped.values())


class DropCounter:
    """Counts dropped messages by reason and logs them without flooding the log.

    The first ``log_first`` drops of each reason are logged as warnings, then every
    ``log_every``-th, so a tracker that streams garbage at 200 Hz cannot drown the console.
    """

    def __init__(self, logger: logging.Logger, log_first: int = 5, log_every: int = 1000) -> None:
        self._log = logger
        self._first = log_first
        self._every = log_every
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}

    def drop(self, reason: str, detail: str = "") -> None:
        """Record one dropped message; ``reason`` is a short key, ``detail`` the specifics."""
        with self._lock:
            n = self.counts.get(reason, 0) + 1
            self.counts[reason] = n
        if n <= self._first or n % self._every == 0:
            self._log.warning("dropped message (%s, #%d): %s", reason, n, detail)

    def snapshot(self) -> dict[str, int]:
        """A copy of the counts."""
        with self._lock:
            return dict(self.counts)


class OrderGuard:
    """Enforces non-decreasing timestamps per item kind.

    ``admit(item)`` returns True when the item may be delivered. An item older than the last
    delivered item of its kind is rejected: with ``policy="raise"`` by ``ValueError``, with
    ``policy="drop"`` by returning False (the caller counts/logs it). Equal timestamps are
    allowed (Pupil's binocular mapper can emit two data with the same timestamp).
    """

    def __init__(self, policy: Literal["raise", "drop"] = "drop") -> None:
        if policy not in ("raise", "drop"):
            raise ValueError(f"policy must be 'raise' or 'drop', got {policy!r}")
        self.policy = policy
        self._last: dict[str, float] = {}

    def admit(self, item: Item) -> bool:
        """Whether ``item`` keeps its stream in timestamp order (see class doc)."""
        kind = item_kind(item)
        last = self._last.get(kind)
        if last is not None and item.timestamp < last:
            if self.policy == "raise":
                raise ValueError(
                    f"out-of-order {kind} timestamp: {item.timestamp!r} after {last!r}"
                )
            return False
        self._last[kind] = item.timestamp
        return True

    def last(self, kind: str) -> float | None:
        """The last admitted timestamp of ``kind`` (``"frame"``, ``"gaze"``, ``"eye"``), if any."""
        return self._last.get(kind)

    def reset(self) -> None:
        """Forget the last timestamps (after the tracker's clock was reset on purpose)."""
        self._last.clear()


class GazeSource(ABC):
    """An eye-tracker stream of :data:`Item` s (frames, gaze samples, eye events).

    Use as a context manager or call :meth:`close`. ``read(timeout)`` returns the next item,
    ``None`` when nothing arrived within ``timeout`` seconds (live sources), and raises
    :class:`EndOfStream` when a finite source is exhausted. Iterating yields items until the
    end of a recording or until the source is closed.
    """

    @abstractmethod
    def read(self, timeout: float | None = None) -> Item | None:
        """The next item; ``None`` after ``timeout`` seconds without one; ``EndOfStream`` at the end."""

    @abstractmethod
    def close(self) -> None:
        """Release sockets, files and threads. Idempotent."""

    @property
    @abstractmethod
    def status(self) -> SourceStatus:
        """Current health snapshot."""

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return getattr(self, "_closed", False)

    def __iter__(self) -> Iterator[Item]:
        while not self.closed:
            try:
                item = self.read(timeout=0.1)
            except EndOfStream:
                return
            if item is not None:
                yield item

    def pump(
        self,
        callback: Callable[[Item], None],
        duration: float | None = None,
        stop: threading.Event | None = None,
    ) -> int:
        """Call ``callback(item)`` for every item until the end, ``duration`` s, or ``stop`` is set.

        Returns the number of items delivered.
        """
        deadline = None if duration is None else time.monotonic() + duration
        n = 0
        while not self.closed and not (stop is not None and stop.is_set()):
            if deadline is not None and time.monotonic() >= deadline:
                break
            try:
                item = self.read(timeout=0.05)
            except EndOfStream:
                break
            if item is not None:
                callback(item)
                n += 1
        return n

    def __enter__(self) -> GazeSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class ReplaySource(GazeSource):
    """A finite, pre-sorted item list replayed at recorded speed (``speed``× ) or, with
    ``speed=None``, as fast as the consumer reads.

    Subclasses build the item list (already validated and merged by timestamp) and pass it in;
    frames may be given lazily as zero-argument loaders so a long video is decoded only when
    its turn comes.
    """

    def __init__(self, items: Sequence[Item | Callable[[], Frame]], timestamps: Sequence[float],
                 speed: float | None = 1.0) -> None:
        if speed is not None and not speed > 0:
            raise ValueError(f"speed must be > 0 or None (as fast as possible), got {speed!r}")
        if len(items) != len(timestamps):
            raise ValueError("items and timestamps differ in length")
        self._items = items
        self._ts = timestamps
        self._speed = speed
        self._pos = 0
        self._t0_wall: float | None = None
        self._closed = False
        self._received: dict[str, int] = {"frame": 0, "gaze": 0, "eye": 0}

    def __len__(self) -> int:
        return len(self._items)

    def read(self, timeout: float | None = None) -> Item | None:
        """Next item, waiting until its recorded time when pacing (``None`` if that is beyond ``timeout``)."""
        if self._closed:
            raise EndOfStream("source closed")
        if self._pos >= len(self._items):
            raise EndOfStream("end of recording")
        if self._speed is not None:
            now = time.monotonic()
            if self._t0_wall is None:
                self._t0_wall = now
            due = self._t0_wall + (self._ts[self._pos] - self._ts[0]) / self._speed
            wait = due - now
            if wait > 0:
                if timeout is not None and wait > timeout:
                    time.sleep(timeout)
                    return None
                time.sleep(wait)
        entry = self._items[self._pos]
        self._pos += 1
        item = entry() if callable(entry) else entry
        self._received[item_kind(item)] += 1
        return item

    def close(self) -> None:
        """Stop the replay (idempotent)."""
        self._closed = True

    @property
    def status(self) -> SourceStatus:
        """``playing`` until the last item, then ``finished`` (``closed`` after close)."""
        if self._closed:
            state = "closed"
        elif self._pos >= len(self._items):
            state = "finished"
        else:
            state = "playing"
        return SourceStatus(state=state, connected=not self._closed, received=dict(self._received),
                            detail=f"{self._pos}/{len(self._items)} items")


def check_sorted(name: str, timestamps: Sequence[float]) -> None:
    """Raise ``ValueError`` naming ``name`` and the first row whose timestamp goes backwards."""
    for i in range(1, len(timestamps)):
        if timestamps[i] < timestamps[i - 1]:
            raise ValueError(
                f"{name}: out-of-order timestamps at row {i}: {timestamps[i]!r} < {timestamps[i - 1]!r}"
            )


def merge_streams(
    streams: Sequence[Sequence[tuple[float, Item | Callable[[], Frame]]]],
) -> tuple[list[Item | Callable[[], Frame]], list[float]]:
    """Merge per-kind (timestamp, item) lists, each sorted, into one list ordered by timestamp.

    Ties keep the order of ``streams`` (so a frame listed first precedes gaze at the same time).
    """
    tagged = [(t, si, i, it) for si, s in enumerate(streams) for i, (t, it) in enumerate(s)]
    tagged.sort(key=lambda r: (r[0], r[1], r[2]))
    return [r[3] for r in tagged], [r[0] for r in tagged]
