"""What a selection on the real Pupil Invisible clip hands the robot, offline and deterministic:
the clip (five people side by side on a monitor, 3–7° wide) is played three times in a row through
``make_pipeline`` — the pipeline ``gazeintent run`` builds: default classifier, eye gesture, and
either the hand-drawn boxes or the default detector with the tracker — with one 0.55 s eye closure
(confidence 0 plus blink onset/offset) injected in the second pass right after the first look at
person_4 (0.10–0.64 s, the clip's only look longer than half the gesture's attention window).

The selected track is named by the hand boxes of the frame shown at the closure
(``evaluation_real.name_box``, the same naming as the evaluation), so "person" on the wrong person
fails. The live loop on the Neon clip is ``test_live_realclip.py``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

CLOSURE_S = 0.55
LOOPS = 3


def _timeline(clip: Any, t0: float, t1: float, span: float) -> list[tuple[float, int, Any]]:
    """(time, order, item): the frames (as their index), gaze samples with the closure's
    confidence 0, and the blink onset/offset, sorted as a live source would deliver them."""
    from gazeintent.method.types import EyeEvent, EyeEventKind, GazeSample

    items: list[tuple[float, int, Any]] = []
    for loop in range(LOOPS):
        off = loop * span
        items += [(float(t) + off, 0, i) for i, t in enumerate(clip.frame_timestamps)]
        for g in clip.samples:
            t = g.timestamp + off
            items.append((t, 1, GazeSample(t, g.x, g.y, 0.0 if t0 <= t <= t1 else g.confidence)))
    items += [(t0, 2, EyeEvent(t0, EyeEventKind.BLINK_ONSET)), (t1, 2, EyeEvent(t1, EyeEventKind.BLINK_OFFSET))]
    return sorted(items, key=lambda x: (x[0], x[1]))


@pytest.mark.parametrize("boxes", ["hand", "detector"])
def test_a_closure_after_looking_at_person_4_selects_person_4(shared_data: Path, boxes: str) -> None:
    from gazeintent.apps import realdata
    from gazeintent.apps.evaluation_real import name_box
    from gazeintent.apps.live import make_pipeline
    from gazeintent.method.gesture import GestureConfig
    from gazeintent.method.pipeline import TrackedFrame
    from gazeintent.method.types import Frame

    clip = realdata.load_clip(realdata.PI_CLIP, shared_data)
    looks = [lk for lk in realdata.looks(clip.times, clip.labels) if lk.label != realdata.NOTHING]
    first = looks[0]
    cfg = GestureConfig()
    # the test's premise, from the committed labels: a look at person_4 that fills the window
    assert first.label == "person_4" and first.duration > cfg.attention_window / 2
    frames = [clip.masked_frame(i) for i in range(clip.n_frames)]
    clip.close()
    span = float(clip.frame_timestamps[-1]) + 1 / 30
    t0 = span + first.t_end + 0.005
    current = {"frame": 0}
    if boxes == "detector":
        from gazeintent.adapters.detection.models import ModelUnavailableError, load_default_detector

        try:
            detector = load_default_detector()
        except ModelUnavailableError as e:
            pytest.skip(f"default detector not installed ('gazeintent fetch-model'): {e}")
        memo: dict[int, Any] = {}

        def detect(_image: np.ndarray) -> Any:  # each clip frame is detected once, every pass reuses it
            i = current["frame"]
            if i not in memo:
                memo[i] = detector(frames[i])
            return memo[i]

        pipe = make_pipeline(detect, camera=clip.camera)
    else:
        pipe = make_pipeline(None, camera=clip.camera, track=False)
    selected = []
    for t, _, item in _timeline(clip, t0, t0 + CLOSURE_S, span):
        if isinstance(item, int):
            current["frame"] = item
            frame = Frame(t, item, frames[item])
            pipe.feed(TrackedFrame(frame, tuple(clip.boxes[item].values())) if boxes == "hand" else frame)
            continue
        for s in pipe.feed(item).selections:
            f = int(np.searchsorted(clip.frame_timestamps, s.closure_start % span, side="right") - 1)
            selected.append((s.label, name_box(pipe.object(s.track_id), clip.boxes[f]), round(s.closure_start, 3)))
    assert [(label, who) for label, who, _ in selected] == [("person", "person_4")], selected
    assert abs(selected[0][2] - t0) < 0.05, (selected, t0)
