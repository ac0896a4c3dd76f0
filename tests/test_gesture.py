"""GestureConfirmer on scripted sequences (confidence, blink events, aperture)."""

from __future__ import annotations

import math

import pytest

from gazeintent.method.gesture import GestureConfig, GestureConfirmer, GestureState
from gazeintent.method.types import Decision, EyeEvent, EyeEventKind, GazeSample, Selection

RATE = 120.0  # Hz, Pupil Core eye camera rate


def decisions(confirmer: GestureConfirmer, t0: float, t1: float, target: int | None, label: str | None = None,
              rate: float = 30.0) -> None:
    """Feed decisions at ``rate`` Hz for [t0, t1)."""
    n = int(round((t1 - t0) * rate))
    for i in range(n):
        t = t0 + i / rate
        dist = {} if target is None else {target: 0.0}
        confirmer.update_decision(Decision(t, target, dist, "emd", label))


def run_confidence(confirmer: GestureConfirmer, segments: list[tuple[float, float]]) -> list[Selection]:
    """``segments``: (duration, confidence) pieces fed as 120 Hz gaze samples; returns selections."""
    out: list[Selection] = []
    t = 0.0
    for dur, conf in segments:
        for _ in range(int(round(dur * RATE))):
            out += confirmer.update_gaze(GazeSample(t, 100.0, 100.0, conf))
            t += 1.0 / RATE
    return out


def test_half_second_closure_selects_the_object_attended_before() -> None:
    g = GestureConfirmer(GestureConfig())
    decisions(g, 0.0, 1.0, 7, "cup")
    sel = run_confidence(g, [(1.0, 0.95), (0.5, 0.1), (0.3, 0.95)])
    assert len(sel) == 1
    s = sel[0]
    assert s.track_id == 7 and s.label == "cup"
    assert s.closure_start == pytest.approx(1.0, abs=1 / RATE)
    assert s.closure_end - s.closure_start == pytest.approx(0.5, abs=1.5 / RATE)
    assert s.confidence == pytest.approx(1.0)
    assert s.timestamp >= s.closure_end
    assert g.state is GestureState.OPEN


@pytest.mark.parametrize("closure", [0.1, 0.25, 0.35])
def test_ordinary_blinks_do_not_confirm(closure: float) -> None:
    g = GestureConfirmer()
    decisions(g, 0.0, 1.0, 3, "bottle")
    assert run_confidence(g, [(1.0, 0.95), (closure, 0.05), (0.5, 0.95)]) == []
    assert g.rejected and g.rejected[-1][2] == "too short"


def test_blink_burst_is_not_a_gesture() -> None:
    # five 0.2 s blinks separated by 0.1 s of open eyes: each is too short, none merges
    g = GestureConfirmer()
    decisions(g, 0.0, 3.0, 1, "cup")
    segs = [(0.5, 0.95)] + [(0.2, 0.1), (0.1, 0.95)] * 5 + [(0.5, 0.95)]
    assert run_confidence(g, segs) == []
    assert sum(r[2] == "too short" for r in g.rejected) == 5


def test_short_dropout_inside_a_closure_is_tolerated() -> None:
    # 0.25 s closed, 2 samples (17 ms) of spurious high confidence, 0.25 s closed: one 0.52 s closure
    g = GestureConfirmer()
    decisions(g, 0.0, 1.0, 2, "scissors")
    sel = run_confidence(g, [(1.0, 0.9), (0.25, 0.2), (2 / RATE, 0.9), (0.25, 0.2), (0.3, 0.9)])
    assert [s.track_id for s in sel] == [2]


def test_too_long_closure_and_lost_gaze_select_nothing() -> None:
    g = GestureConfirmer()
    decisions(g, 0.0, 1.0, 2, "scissors")
    assert run_confidence(g, [(1.0, 0.9), (2.0, 0.0), (0.5, 0.9)]) == []
    assert any(r[2] == "too long" for r in g.rejected)
    # gaze lost for good: the confidence never comes back
    g2 = GestureConfirmer()
    decisions(g2, 0.0, 1.0, 2)
    assert run_confidence(g2, [(1.0, 0.9), (3.0, 0.0)]) == []
    assert g2.state is GestureState.TOO_LONG


def test_gap_in_the_stream_counts_as_a_long_closure() -> None:
    g = GestureConfirmer()
    decisions(g, 0.0, 1.0, 4)
    assert g.update_gaze(GazeSample(1.0, 0, 0, 0.1)) == []
    assert g.update_gaze(GazeSample(3.0, 0, 0, 0.9)) == []  # 2 s later, samples resume open
    assert g.update_gaze(GazeSample(3.1, 0, 0, 0.9)) == []
    assert g.rejected[-1][2] == "too long"


def test_no_object_attended_gives_no_selection() -> None:
    g = GestureConfirmer()
    decisions(g, 0.0, 1.0, None)
    assert run_confidence(g, [(1.0, 0.9), (0.5, 0.1), (0.3, 0.9)]) == []
    assert g.rejected[-1][2] == "nothing attended"
    # and without any decision at all
    g2 = GestureConfirmer()
    assert run_confidence(g2, [(1.0, 0.9), (0.5, 0.1), (0.3, 0.9)]) == []


def test_object_changing_during_closure_pre_closure_object_wins() -> None:
    g = GestureConfirmer()
    decisions(g, 0.0, 1.0, 5, "mug")  # the mug before the closure
    decisions(g, 1.0, 1.8, 9, "bottle")  # garbage "decisions" while the eyes are closed
    sel = run_confidence(g, [(1.0, 0.9), (0.5, 0.1), (0.3, 0.9)])
    assert [(s.track_id, s.label) for s in sel] == [(5, "mug")]


def test_selection_label_is_the_attended_objects_label_and_cannot_be_overridden() -> None:
    # The label of a selection is the one the decisions carried for that track (the tracker's
    # voted label): a table of labels in another numbering cannot be passed any more.
    with pytest.raises(TypeError):
        GestureConfirmer(labels={5: "mug"})  # type: ignore[call-arg]
    g = GestureConfirmer()
    decisions(g, 0.0, 1.0, 5, "cup")
    sel = run_confidence(g, [(1.0, 0.9), (0.5, 0.1), (0.3, 0.9)])
    assert [(s.track_id, s.label) for s in sel] == [(5, "cup")]


def test_mixed_window_majority_and_confidence() -> None:
    g = GestureConfirmer()
    decisions(g, 0.0, 0.6, 1, "a")  # older part of the window
    decisions(g, 0.6, 0.8, 2, "b")
    decisions(g, 0.8, 1.0, None)
    sel = run_confidence(g, [(1.0, 0.9), (0.5, 0.1), (0.3, 0.9)])
    # window [0.35, 0.95]: target 1 for 0.35–0.6, 2 for 0.6–0.8, None after: nobody ≥ 50 %
    assert sel == []
    g2 = GestureConfirmer(GestureConfig(min_attention=0.3))
    decisions(g2, 0.0, 0.6, 1, "a")
    decisions(g2, 0.6, 0.8, 2, "b")
    decisions(g2, 0.8, 1.0, None)
    sel2 = run_confidence(g2, [(1.0, 0.9), (0.5, 0.1), (0.3, 0.9)])
    assert len(sel2) == 1 and sel2[0].track_id == 1
    assert 0.3 <= sel2[0].confidence < 0.5


def ev(t: float, kind: EyeEventKind, value: float = 1.0) -> EyeEvent:
    return EyeEvent(t, kind, value)


def test_blink_events_paired_and_unpaired() -> None:
    cfg = GestureConfig(source="blinks")
    g = GestureConfirmer(cfg)
    decisions(g, 0.0, 1.0, 3, "cup")
    assert g.update_eye(ev(0.5, EyeEventKind.BLINK_OFFSET)) == []  # offset without onset: ignored
    assert g.update_eye(ev(1.0, EyeEventKind.BLINK_ONSET)) == []
    assert g.update_eye(ev(1.1, EyeEventKind.BLINK_ONSET)) == []  # duplicate onset keeps the first
    sel = g.update_eye(ev(1.55, EyeEventKind.BLINK_OFFSET))
    assert [(s.track_id, s.closure_start, s.closure_end) for s in sel] == [(3, 1.0, 1.55)]
    # an onset never followed by an offset: too long once time passes max_closure
    assert g.update_eye(ev(3.0, EyeEventKind.BLINK_ONSET)) == []
    assert g.update_eye(ev(5.0, EyeEventKind.BLINK_ONSET)) == []
    assert g.state is GestureState.TOO_LONG
    assert g.update_eye(ev(5.2, EyeEventKind.BLINK_OFFSET)) == []
    assert g.state is GestureState.OPEN


def test_event_padding_discounts_pupils_wide_blink_events() -> None:
    # Pupil's real blinks in rec_A are reported as 0.38–0.45 s
    for padding, expected in ((0.0, 2), (0.2, 0)):
        g = GestureConfirmer(GestureConfig(source="blinks", event_padding=padding))
        n = 0
        for start, dur in ((1.0, 0.375), (4.0, 0.451), (7.0, 0.436)):
            decisions(g, start - 1.0, start, 1, "cup")
            g.update_eye(ev(start, EyeEventKind.BLINK_ONSET))
            n += len(g.update_eye(ev(start + dur, EyeEventKind.BLINK_OFFSET)))
        assert n == expected


def test_aperture_source() -> None:
    g = GestureConfirmer(GestureConfig(source="aperture", aperture_threshold_mm=2.0))
    decisions(g, 0.0, 1.0, 8, "phone")
    out = []
    t = 0.0
    for dur, ap in ((1.0, 9.0), (0.6, 0.5), (0.2, 9.0)):
        for _ in range(int(dur * 200)):
            out += g.update_eye(ev(t, EyeEventKind.APERTURE, ap))
            t += 0.005
    assert [s.track_id for s in out] == [8]
    # gaze confidence is ignored in this mode
    assert run_confidence(g, []) == []


def test_timestamps_going_backwards() -> None:
    g = GestureConfirmer()
    g.update_gaze(GazeSample(1.0, 0, 0, 0.9))
    with pytest.raises(ValueError, match="gaze timestamps go backwards"):
        g.update_gaze(GazeSample(0.5, 0, 0, 0.9))
    g.update_decision(Decision(2.0, None, {}, "emd"))
    with pytest.raises(ValueError, match="decision timestamps go backwards"):
        g.update_decision(Decision(1.0, None, {}, "emd"))
    # streams are checked separately: an older decision than the newest gaze sample is fine
    g.update_decision(Decision(2.0, 1, {1: 0.0}, "emd"))
    skip = GestureConfirmer(GestureConfig(on_backwards="skip"))
    skip.update_gaze(GazeSample(1.0, 0, 0, 0.9))
    assert skip.update_gaze(GazeSample(0.5, 0, 0, 0.1)) == []
    assert skip.state is GestureState.OPEN
    with pytest.raises(ValueError, match="finite"):
        g.update_gaze(GazeSample(math.nan, 0, 0, 0.9))


@pytest.mark.parametrize(
    "kwargs",
    [dict(min_closure=0.8, max_closure=0.5), dict(min_closure=-1.0), dict(source="eyelids"),
     dict(confidence_threshold=0.0), dict(min_attention=1.5), dict(attention_window=0.0)],
)
def test_config_validation(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        GestureConfig(**kwargs)
