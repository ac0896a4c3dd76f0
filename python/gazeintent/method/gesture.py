"""Eye-gesture confirmation: close the eyes for about half a second, open them, and the object
looked at just before is selected (paper, Section III-D: "closing the eyes for 0.5 seconds and
opening the eyes again").

:class:`GestureConfirmer` is a small explicit state machine fed with three kinds of input:

* ``update_decision(Decision)`` — what the person looked at (GazeEMD or a baseline); a short
  history is kept so that the object attended *before* the closure is chosen, never one "seen"
  with closed eyes.
* ``update_gaze(GazeSample)`` — with ``source="confidence"`` (Pupil Core): the eyes count as closed
  while the pupil confidence is below ``confidence_threshold``.
* ``update_eye(EyeEvent)`` — with ``source="blinks"``: paired blink onset/offset events (Pupil's
  ``blinks`` topic, Neon blink events); with ``source="aperture"`` (Neon): closed while the eyelid
  aperture is below ``aperture_threshold_mm``.

States: ``OPEN`` → (closed evidence) ``CLOSED`` → (open evidence) ``REOPENING`` → (stays open for
``reopen_min``) ``OPEN`` + a Selection when the closure lasted between ``min_closure`` and
``max_closure``. ``CLOSED`` → ``TOO_LONG`` once the closure passes ``max_closure`` (gaze lost, eyes
kept shut, glasses taken off): the next opening returns to ``OPEN`` without a selection. Short
re-openings (< ``reopen_min``) inside a closure are treated as dropouts of the closed signal and
do not end it.

Default closure window [0.4 s, 1.2 s] — why: the paper asks for 0.5 s and reports that 29 of 119
attempts failed because people cannot time their eye closure (so the window must be generous);
ordinary blinks last ~0.1–0.3 s. Measured on real data (docs/baselines.md): the longest
confidence drops of the Pupil Core recording rec_A (its three blinks) last 0.11–0.28 s, Neon's
two blinks are 0.24–0.26 s as blink events and 0.08–0.11 s below 2 mm eyelid aperture, so none
confirms; but Pupil's *blink detector* reports the same three blinks as
0.38–0.45 s (its filter widens the event by ~0.2 s), so with ``source="blinks"`` on Pupil events
set ``event_padding`` (≈ 0.2 s, :data:`PUPIL_BLINK_EVENT_PADDING`) or two of the three would
confirm. Long blinks do occur (a third of the human-coded "blink" episodes of the Lund 2013 data
last ≥ 0.4 s): the gesture is a trade-off between missed gestures and false confirmations.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from enum import Enum
from typing import Literal

from gazeintent.method.types import Decision, EyeEvent, EyeEventKind, GazeSample, Selection

__all__ = ["GestureConfig", "GestureConfirmer", "GestureState", "PUPIL_BLINK_EVENT_PADDING"]

# Pupil's blink detector reports blinks ~0.22–0.27 s longer than the confidence drop they come
# from (measured on rec_A: 0.375/0.451/0.436 s events vs 0.109/0.228/0.217 s confidence closures).
PUPIL_BLINK_EVENT_PADDING = 0.2


class GestureState(str, Enum):
    """Where the confirmer is."""

    OPEN = "open"
    CLOSED = "closed"
    REOPENING = "reopening"  # open evidence seen, waiting for it to last reopen_min
    TOO_LONG = "too_long"  # closed longer than max_closure: wait for the eyes to open, select nothing


@dataclass(frozen=True, slots=True)
class GestureConfig:
    """Tolerances of the gesture (seconds unless stated).

    ``min_closure``/``max_closure``: accepted closure durations. ``reopen_min``: how long the open
    evidence must last to end a closure (per-sample sources only; shorter re-openings are dropouts).
    The aperture threshold of 2 mm sits between Neon's open eyes (≈ 6–8 mm in the demo recording)
    and closed lids (< 0.3 mm); feed the larger of the two eyes' apertures so a wink does not count.
    ``source``: which input says "closed" — ``"confidence"`` (update_gaze), ``"blinks"``
    (update_eye onset/offset) or ``"aperture"`` (update_eye APERTURE); the other inputs are ignored.
    ``confidence_threshold``: closed ⇔ confidence < this. ``aperture_threshold_mm``: closed ⇔
    aperture < this. ``event_padding``: subtracted from blink-event durations (see module doc).
    ``attention_window``: the decisions in [closure_start − attention_window − guard,
    closure_start − guard] choose the target; ``guard`` skips the last moment before the closure
    (the lids are already moving, gaze estimates go astray). 0.6 s is about two fixations; not
    fitted. Measured (docs/evaluation.md): with 0.3 s the Interaction experiment's GazeEMD completes
    76 of 108 selections instead of 78 (the decision model 81 either way), and on the Pupil
    Invisible clip a closure less than half the window after a saccade still selects the object
    looked at before it. ``min_attention``: the winning
    target's share of the window needed to select it. ``on_backwards``: timestamps going
    backwards within one input stream raise ValueError (``"raise"``) or the item is dropped
    (``"skip"``).
    """

    min_closure: float = 0.4
    max_closure: float = 1.2
    reopen_min: float = 0.03
    source: Literal["confidence", "blinks", "aperture"] = "confidence"
    confidence_threshold: float = 0.6
    aperture_threshold_mm: float = 2.0
    event_padding: float = 0.0
    attention_window: float = 0.6
    guard: float = 0.05
    min_attention: float = 0.5
    on_backwards: Literal["raise", "skip"] = "raise"

    def __post_init__(self) -> None:
        for name in ("min_closure", "max_closure", "reopen_min", "event_padding", "attention_window", "guard"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"GestureConfig.{name} must be a finite number ≥ 0, got {v!r}")
        if self.max_closure <= self.min_closure:
            raise ValueError(f"max_closure ({self.max_closure}) must exceed min_closure ({self.min_closure})")
        if self.attention_window <= 0:
            raise ValueError("attention_window must be > 0")
        if self.source not in ("confidence", "blinks", "aperture"):
            raise ValueError(f"source must be 'confidence', 'blinks' or 'aperture', got {self.source!r}")
        if not (0.0 < self.confidence_threshold <= 1.0):
            raise ValueError(f"confidence_threshold must lie in (0, 1], got {self.confidence_threshold!r}")
        if not (0.0 < self.min_attention <= 1.0):
            raise ValueError(f"min_attention must lie in (0, 1], got {self.min_attention!r}")
        if self.on_backwards not in ("raise", "skip"):
            raise ValueError(f"on_backwards must be 'raise' or 'skip', got {self.on_backwards!r}")


class GestureConfirmer:
    """The gesture state machine; see the module docstring. Each ``update_*`` returns the
    Selections it confirmed (a list, almost always empty)."""

    def __init__(self, config: GestureConfig | None = None) -> None:
        """A selection is labelled with the label its decisions carried for the chosen track
        (the tracker's voted label), else ``"object <id>"``."""
        self.config = config or GestureConfig()
        self.state = GestureState.OPEN
        self._closure_start: float | None = None
        self._reopen_at: float | None = None
        self._history: deque[Decision] = deque()
        self._last: dict[str, float] = {}
        self.rejected: list[tuple[float, float, str]] = []  # (start, end, reason) of closures not confirmed

    # -- inputs ----------------------------------------------------------------------------------
    def update_decision(self, decision: Decision) -> list[Selection]:
        """Remember what was looked at (history for the pre-closure target); never selects."""
        if not self._in_order("decision", decision.timestamp):
            return []
        self._history.append(decision)
        horizon = decision.timestamp - (self.config.max_closure + self.config.attention_window
                                        + self.config.guard + 1.0)
        while self._history and self._history[0].timestamp < horizon:
            self._history.popleft()
        return []

    def update_gaze(self, sample: GazeSample) -> list[Selection]:
        """Per-sample open/closed evidence from the pupil confidence (source "confidence")."""
        if not self._in_order("gaze", sample.timestamp):
            return []
        if self.config.source != "confidence":
            return []
        if math.isnan(sample.confidence):
            raise ValueError(f"gaze sample at t={sample.timestamp} has NaN confidence")
        return self._observe(sample.timestamp, sample.confidence < self.config.confidence_threshold)

    def update_eye(self, event: EyeEvent) -> list[Selection]:
        """Blink onset/offset events (source "blinks") or eyelid aperture in mm (source "aperture")."""
        if not self._in_order("eye", event.timestamp):
            return []
        src = self.config.source
        if src == "aperture" and event.kind is EyeEventKind.APERTURE:
            if math.isnan(event.value):
                raise ValueError(f"aperture at t={event.timestamp} is NaN")
            return self._observe(event.timestamp, event.value < self.config.aperture_threshold_mm)
        if src == "blinks" and event.kind is EyeEventKind.BLINK_ONSET:
            return self._blink_onset(event.timestamp)
        if src == "blinks" and event.kind is EyeEventKind.BLINK_OFFSET:
            return self._blink_offset(event.timestamp)
        return []

    def reset(self) -> None:
        """Back to OPEN with no history (e.g. after a selection has been handled)."""
        self.state = GestureState.OPEN
        self._closure_start = None
        self._reopen_at = None
        self._history.clear()

    # -- the machine -----------------------------------------------------------------------------
    def _in_order(self, stream: str, t: float) -> bool:
        if not math.isfinite(t):
            raise ValueError(f"{stream} timestamp must be finite, got {t!r}")
        last = self._last.get(stream, -math.inf)
        if t < last:
            if self.config.on_backwards == "raise":
                raise ValueError(f"{stream} timestamps go backwards: {t} after {last}")
            return False
        self._last[stream] = t
        return True

    def _observe(self, t: float, closed: bool) -> list[Selection]:
        """One per-sample observation (confidence or aperture)."""
        cfg = self.config
        out: list[Selection] = []
        if self.state is GestureState.OPEN:
            if closed:
                self.state, self._closure_start = GestureState.CLOSED, t
        elif self.state is GestureState.CLOSED:
            if not closed:
                self.state, self._reopen_at = GestureState.REOPENING, t
            else:
                self._check_too_long(t)
        elif self.state is GestureState.REOPENING:
            assert self._reopen_at is not None
            if closed:  # a dropout of the closed signal: the closure goes on
                self.state, self._reopen_at = GestureState.CLOSED, None
                self._check_too_long(t)
            elif t - self._reopen_at >= cfg.reopen_min:
                out.extend(self._end_closure(self._reopen_at, padding=0.0, confirm_at=t))
        elif self.state is GestureState.TOO_LONG:
            if not closed:
                if self._reopen_at is None:
                    self._reopen_at = t
                if t - self._reopen_at >= cfg.reopen_min:
                    self._back_to_open()
            else:
                self._reopen_at = None
        return out

    def _blink_onset(self, t: float) -> list[Selection]:
        if self.state is GestureState.OPEN:
            self.state, self._closure_start = GestureState.CLOSED, t
        elif self.state is GestureState.CLOSED:
            self._check_too_long(t)  # duplicate onset: keep the first one
        return []

    def _blink_offset(self, t: float) -> list[Selection]:
        if self.state is GestureState.CLOSED:
            self._check_too_long(t)
            if self.state is GestureState.CLOSED:
                return self._end_closure(t, padding=self.config.event_padding, confirm_at=t)
        if self.state is GestureState.TOO_LONG:
            self._back_to_open()
        return []  # an offset without onset is ignored

    def _check_too_long(self, t: float) -> None:
        assert self._closure_start is not None
        if t - self._closure_start - self._padding() > self.config.max_closure:
            self.rejected.append((self._closure_start, t, "too long"))
            self.state, self._reopen_at = GestureState.TOO_LONG, None

    def _padding(self) -> float:
        return self.config.event_padding if self.config.source == "blinks" else 0.0

    def _back_to_open(self) -> None:
        self.state, self._closure_start, self._reopen_at = GestureState.OPEN, None, None

    def _end_closure(self, end: float, padding: float, confirm_at: float) -> list[Selection]:
        start = self._closure_start
        assert start is not None
        self._back_to_open()
        duration = end - start - padding
        if duration < self.config.min_closure:
            self.rejected.append((start, end, "too short"))
            return []
        if duration > self.config.max_closure:
            self.rejected.append((start, end, "too long"))
            return []
        picked = self._attended_before(start)
        if picked is None:
            self.rejected.append((start, end, "nothing attended"))
            return []
        track_id, share, label = picked
        return [Selection(timestamp=confirm_at, track_id=track_id, label=label, confidence=share,
                          closure_start=start, closure_end=end)]

    def _attended_before(self, closure_start: float) -> tuple[int, float, str] | None:
        """The stable target of the window before the closure: (id, share of the window, label)."""
        cfg = self.config
        hi = closure_start - cfg.guard
        lo = hi - cfg.attention_window
        window = [d for d in self._history if lo <= d.timestamp <= hi]
        if not window:
            return None
        counts = Counter(d.target for d in window if d.target is not None)
        if not counts:
            return None
        best = max(counts.values())
        # ties: the target seen most recently wins
        tied = {tid for tid, n in counts.items() if n == best}
        track_id = next(d.target for d in reversed(window) if d.target in tied)
        assert track_id is not None
        share = best / len(window)
        if share < cfg.min_attention:
            return None
        label = next((d.label for d in reversed(window) if d.target == track_id and d.label), None
                     ) or f"object {track_id}"
        return track_id, share, label
