"""The participant simulator produces the labelled noise sources (statistical checks)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gazeintent.apps.scene import HEIGHT, WIDTH, single_object_scene, table_scene
from gazeintent.apps.simulate import (
    FRAME_HZ,
    GAZE_HZ,
    PX_PER_DEG,
    Segment,
    interaction_script,
    make_participant,
    observing_script,
    simulate,
)
from gazeintent.method.types import EyeEventKind


@pytest.fixture(scope="module")
def rec():
    scene = single_object_scene("cup")
    return simulate(scene, observing_script(1, np.random.default_rng(1), 20.0, 12.0), make_participant(5, 32.0))


def test_scene_is_real_photos_with_boxes():
    s = table_scene()
    assert s.image.shape == (HEIGHT, WIDTH, 3) and s.image.dtype == np.uint8
    assert [o.name for o in s.objects] == ["cup", "cat", "person", "shuttle"]
    for o in s.objects:
        x0, y0, x1, y1 = (int(v) for v in o.box)
        patch = s.image[y0:y1, x0:x1].astype(float)
        # A photograph: far more texture inside the box than on the plain table around it.
        assert patch.std(axis=(0, 1)).mean() > 3 * s.image[5:60, 5:60].astype(float).std(axis=(0, 1)).mean()
    with pytest.raises(ValueError, match="unknown object"):
        table_scene(["teapot"])


def test_rates_and_shapes(rec):
    n = len(rec)
    assert n == pytest.approx((0.6 + 20.0 + 12.0) * GAZE_HZ, rel=0.01)  # script: 0.6 s away, observe, away
    assert np.allclose(np.diff(rec.t), 1 / GAZE_HZ)
    assert len(rec.boxes) == pytest.approx(n / GAZE_HZ * FRAME_HZ, abs=2)
    for a in (rec.x, rec.y, rec.confidence, rec.label, rec.saccade, rec.fixation, rec.blink):
        assert a.shape == (n,)


def test_observation_has_fixations_on_the_object_and_saccades(rec):
    on = rec.label == 1
    box = rec.scene.objects[0].box
    tx, ty = rec.true_x[on & rec.fixation], rec.true_y[on & rec.fixation]
    inside = (tx >= box[0]) & (tx <= box[2]) & (ty >= box[1]) & (ty <= box[3])
    assert inside.mean() > 0.97  # the intended gaze is on the object
    # Saccades inside observation periods: several, each a few samples long.
    sac_on = rec.saccade & on
    starts = np.flatnonzero(np.diff(sac_on.astype(int)) == 1)
    assert len(starts) >= 20
    assert 0.04 < sac_on.sum() / on.sum() < 0.4
    # Fixations spread over the object (not one point): spread ≥ 20 % of the box.
    assert np.std(tx) > 0.2 * (box[2] - box[0]) / 2


def test_fixational_noise_within_spec(rec):
    p = rec.participant
    assert 0.1 * PX_PER_DEG <= p.fix_noise_px <= 0.3 * PX_PER_DEG
    # Inside fixations the measured − true residual, after removing the slowly varying offset,
    # has the tremor's std.
    m = rec.fixation & ~rec.blink & np.isfinite(rec.x) & (rec.confidence > 0.6)
    res = (rec.x - rec.true_x)[m]
    hp = res[1:] - res[:-1]  # differencing removes offsets and drift
    assert np.std(hp) / math.sqrt(2) == pytest.approx(p.fix_noise_px, rel=0.15)


def test_calibration_offset_and_glasses_shift():
    # Over many participants the offsets have the documented spread; half have a shift.
    ps = [make_participant(s, 30.0) for s in range(200)]
    off = np.array([p.calib_offset for p in ps])
    assert np.std(off) == pytest.approx(1.0 * PX_PER_DEG, rel=0.2)
    shifted = [p for p in ps if p.shift_time is not None]
    assert 0.35 < len(shifted) / len(ps) < 0.65
    mags = [math.hypot(*p.shift) / PX_PER_DEG for p in shifted]
    assert min(mags) >= 1.0 and max(mags) <= 2.5
    # In a recording, the measured gaze jumps by the shift at shift_time.
    p = shifted[0]
    rec = simulate(single_object_scene("cat"), [Segment("observe", 30.0, 1)], p)
    err = np.stack([rec.x - rec.true_x, rec.y - rec.true_y], 1)
    ok = np.isfinite(err[:, 0]) & ~rec.blink
    before = err[ok & (rec.t < p.shift_time) & (rec.t > p.shift_time - 1.0)].mean(0)
    after = err[ok & (rec.t >= p.shift_time) & (rec.t < p.shift_time + 1.0)].mean(0)
    assert np.linalg.norm(after - before - np.array(p.shift)) < 0.35 * PX_PER_DEG


def test_box_jitter_per_frame(rec):
    x0 = np.array([b[1][0] for b in rec.boxes])
    w = np.array([b[1][2] - b[1][0] for b in rec.boxes])
    true = rec.scene.objects[0].box
    assert np.std(x0 - true[0]) == pytest.approx(0.04 * (true[2] - true[0]), rel=0.2)
    assert len(np.unique(np.round(w, 3))) > 0.9 * len(w)  # changes every frame


def test_look_away_far_and_close(rec):
    box = rec.scene.objects[0].box
    kinds = np.array([rec.segments[s].kind for s in rec.segment])
    for kind, lo, hi in (("away_close", 5.0, 50.0), ("away_far", 60.0, 2000.0)):
        m = (kinds == kind) & rec.fixation
        assert m.any()
        dx = np.maximum.reduce([box[0] - rec.true_x[m], np.zeros(m.sum()), rec.true_x[m] - box[2]])
        dy = np.maximum.reduce([box[1] - rec.true_y[m], np.zeros(m.sum()), rec.true_y[m] - box[3]])
        d = np.hypot(dx, dy)
        assert np.median(d) > lo and np.median(d) < hi, (kind, np.median(d))
        assert (rec.label[m] == -1).all()


def test_blinks_lose_samples_and_emit_events(rec):
    assert rec.blink.any()
    assert (rec.confidence[rec.blink] == 0).all()
    on = [e for e in rec.eye_events if e.kind == EyeEventKind.BLINK_ONSET]
    off = [e for e in rec.eye_events if e.kind == EyeEventKind.BLINK_OFFSET]
    assert len(on) == len(off) >= 3
    dur = np.array([b.timestamp - a.timestamp for a, b in zip(on, off)])
    assert (dur >= 0.09).all() and (dur <= 0.31).all()
    assert np.isnan(rec.x).sum() > 0  # tracking loss samples


def test_gesture_durations_are_imprecise():
    rng = np.random.default_rng(3)
    segs, intended = interaction_script([1, 2, 3], 300, rng)
    d = np.array([s.duration for s in segs if s.kind == "close"])
    assert len(d) == len(intended) == 300
    assert d.mean() == pytest.approx(0.5, abs=0.03) and d.std() == pytest.approx(0.15, abs=0.03)
    rec = simulate(table_scene(), segs[:9], make_participant(1, 10.0))
    assert len(rec.closures) == 2
    a, b, oid = rec.closures[0]
    m = (rec.t >= a) & (rec.t < b)
    assert rec.blink[m].all() and (rec.label[m] == oid).all()


def test_seeded():
    s = single_object_scene("cup")
    a = simulate(s, observing_script(1, np.random.default_rng(2)), make_participant(9))
    b = simulate(s, observing_script(1, np.random.default_rng(2)), make_participant(9))
    np.testing.assert_array_equal(a.x, b.x)
    c = simulate(s, observing_script(1, np.random.default_rng(2)), make_participant(10))
    assert not np.array_equal(np.nan_to_num(a.x), np.nan_to_num(c.x))
