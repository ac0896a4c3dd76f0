"""The decision model (gazeintent.method.decision): the filter's stickiness, objects appearing and
disappearing, the evidence calibration, the pipeline's Classifier surface, and one check on the
real Neon clip (skipped without ../shared/data)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.decision import (
    CUE_NAMES,
    DEFAULT_EVIDENCE,
    DEFAULT_PARAMS,
    DecisionModel,
    DecisionParams,
    Evidence,
    GazeFilter,
    TraceStep,
    box_geometry,
    fit_evidence,
    nominal_camera,
    replay,
)
from gazeintent.method.pipeline import Classifier, Pipeline, TrackedFrame
from gazeintent.method.types import Detection, EyeEvent, EyeEventKind, Frame, GazeSample

CAM = CameraIntrinsics(fx=745.0, fy=745.0, cx=640.0, cy=360.0, width=1280, height=720, name="test pinhole")
A = Detection(200.0, 260.0, 400.0, 460.0, "cup", track_id=1)
B = Detection(800.0, 260.0, 1000.0, 460.0, "cat", track_id=2)
C = Detection(500.0, 500.0, 640.0, 700.0, "book", track_id=3)


def _steps(geom, points, t0=0.0, dt=0.005, emd=0.3):
    """TraceSteps at ``points`` (None = unusable sample), EMD ``emd`` for every object."""
    return [TraceStep(t0 + i * dt, p, geom, tuple(emd for _ in geom.ids)) for i, p in enumerate(points)]


def _centre(d: Detection) -> tuple[float, float]:
    return d.center


# ------------------------------------------------------------------------------ the filter
def test_sticky_one_outlier_does_not_switch_but_a_look_does():
    geom = box_geometry([A, B], [1, 2], CAM)
    f = GazeFilter()
    decisions = [f.step(s) for s in _steps(geom, [_centre(A)] * 200)]
    assert decisions[-1] == 1
    # One sample on B — an outlier, not a look (a fixation lasts ≥ 80 ms) — leaves it on A.
    burst = [f.step(s) for s in _steps(geom, [_centre(B)], t0=1.0)]
    assert burst == [1]
    back = [f.step(s) for s in _steps(geom, [_centre(A)] * 20, t0=1.005)]
    assert back[-1] == 1
    # A real look at B (0.3 s) switches, and the switch happens once.
    look = [f.step(s) for s in _steps(geom, [_centre(B)] * 60, t0=1.105)]
    assert look[0] == 1 and look[-1] == 2
    first = look.index(2)
    assert all(d == 2 for d in look[first:])  # one switch, no flicker


def test_hysteresis_holds_the_decision_until_a_challenger_leads_clearly():
    # Two touching boxes and a gaze wobbling ±30 px across their shared edge every 60 ms: the
    # plain MAP follows the crossings; with hysteresis the decision holds until the posterior
    # favours the other object by the margin, so it changes less often — and a real look still
    # switches it.
    left = Detection(200.0, 260.0, 400.0, 460.0, "cup", track_id=1)
    right = Detection(400.0, 260.0, 600.0, 460.0, "cat", track_id=2)
    geom = box_geometry([left, right], [1, 2], CAM)
    wobble = [(400.0 + (-30.0 if (i // 12) % 2 else 30.0), 360.0) for i in range(240)]
    # Evidence and rates explicit (independent of the shipped fit).
    ev = Evidence(weights=(-1.4, -0.3, -0.5, -1.0), bias=3.4, base_rate=0.6)
    flips = {}
    for h in (0.0, 3.0):
        f = GazeFilter(replace(DEFAULT_PARAMS, hysteresis_nats=h, recalibrate_s=0.0, tolerance_deg=2.0,
                               sample_tolerance_deg=0.0, evidence_rate=20.0, switch_rate=3.0), ev)
        dec = [f.step(s) for s in _steps(geom, [_centre(left)] * 100 + wobble)]
        flips[h] = sum(1 for a, b in itertools.pairwise(dec[100:]) if a != b)
        look = [f.step(s) for s in _steps(geom, [_centre(right)] * 100, t0=2.0)]
        assert look[-1] == 2
    assert flips[0.0] >= 4
    assert flips[3.0] < flips[0.0]


def test_switch_cost_is_per_second_not_per_sample():
    # The same 0.2 s of evidence at 200 Hz and at 50 Hz ends in nearly the same posterior.
    geom = box_geometry([A], [1], CAM)
    post = []
    for dt in (0.005, 0.02):
        f = GazeFilter()
        n = round(0.2 / dt)
        for s in _steps(geom, [_centre(A)] * n, dt=dt):
            f.step(s)
        post.append(f.posterior[1])
    assert abs(post[0] - post[1]) < 0.05


def test_far_gaze_means_nothing_and_unusable_samples_are_no_evidence():
    geom = box_geometry([A], [1], CAM)
    f = GazeFilter()
    for s in _steps(geom, [(1200.0, 50.0)] * 100):
        f.step(s)
    assert max(f.posterior, key=f.posterior.__getitem__) is None
    p_none = f.posterior[None]
    # Lost samples: only time passes (the posterior drifts towards uniform, slowly).
    for s in _steps(geom, [None] * 20, t0=0.5):
        assert f.step(s) is None
    assert f.posterior[None] <= p_none
    assert f.posterior[None] > 0.5


def test_object_disappearing_hands_its_mass_to_nothing_and_a_new_one_can_win():
    g1 = box_geometry([A, B], [1, 2], CAM)
    f = GazeFilter()
    for s in _steps(g1, [_centre(A)] * 100):
        f.step(s)
    p1, p_none = f.posterior[1], f.posterior[None]
    g2 = box_geometry([B, C], [2, 3], CAM)  # A is gone, C appears
    d = f.step(TraceStep(0.5, _centre(C), g2, (0.3, 0.3)))
    assert 1 not in f.posterior and set(f.posterior) == {None, 2, 3}
    assert d is None  # A's mass went to "nothing", not to B or the newcomer
    assert f.posterior[None] >= p_none + 0.9 * p1 - 0.05
    later = [f.step(s) for s in _steps(g2, [_centre(C)] * 80, t0=0.505)]
    assert later[-1] == 3
    assert math.isclose(sum(f.posterior.values()), 1.0, rel_tol=1e-9)


def _nested_held_hand(fade: float) -> tuple[list, list]:
    """The live test's failure, through the real tracker: a phone the detector sees at 6 Hz and a
    hand whose box lies partly inside it, which the detector stops seeing at 0.5 s (the tracker
    holds and reports its box). The gaze rests on the hand's part outside the phone from 1.0 to
    1.2 s, then inside both boxes until 2.4 s. Returns the decisions after 1.2 s and the
    reported hand unseen times."""
    from gazeintent.method.tracking import ObjectTracker

    phone = Detection(300.0, 300.0, 500.0, 600.0, "cell phone", 0.9, 67)
    hand = Detection(420.0, 250.0, 560.0, 560.0, "person", 0.6, 0)
    tracker = ObjectTracker()
    model = DecisionModel(CAM, params=replace(DEFAULT_PARAMS, unseen_fade_s=fade))
    after, unseen = [], []
    objects: list[Detection] = []
    for i in range(480):  # 200 Hz gaze, a detector result every 1/6 s, the tracker's prediction between
        t = i / 200.0
        new = None
        if i % 33 == 0:
            new = objects = tracker.update([phone, hand] if t < 0.5 else [phone], t)
        elif i % 7 == 0:
            new = objects = tracker.predict(t)
        gaze = (550.0, 255.0) if 1.0 <= t < 1.2 else (460.0, 450.0)  # ≈ 4° beside the phone, in the hand / in both
        d = model.update(None, new, [GazeSample(t, *gaze, 1.0)])
        held = [o for o in objects if o.label == "person"]
        if held:
            unseen.append((t, held[0].unseen_s))
        if t >= 1.2:
            after.append(d.label)
    return after, unseen


def test_a_lost_track_held_inside_a_seen_one_does_not_keep_the_decision():
    after, unseen = _nested_held_hand(DEFAULT_PARAMS.unseen_fade_s)
    # the tracker reports the held hand with the time since the detector last saw it
    assert unseen and unseen[-1][1] > 1.5 and all(u == 0.0 for t, u in unseen if t < 0.5)
    # the glance at the hand's part outside the phone decides the hand...
    assert after[0] == "person"
    # ...but once the gaze lies in both boxes, the box the detector sees wins, and keeps it
    switch = after.index("cell phone")
    assert switch < 0.3 * 200 and set(after[switch:]) == {"cell phone"}
    # without the fading the tie keeps the held hand to the end: the failure this guards against
    stale, _ = _nested_held_hand(math.inf)
    assert set(stale) == {"person"}


def test_first_objects_start_from_a_uniform_posterior():
    f = GazeFilter()
    assert f.posterior == {None: 1.0}
    geom = box_geometry([A, B], [1, 2], CAM)
    f.step(TraceStep(0.0, None, geom, (0.3, 0.3)))
    assert f.posterior == pytest.approx({None: 1 / 3, 1: 1 / 3, 2: 1 / 3})


def test_recalibration_learns_a_constant_offset():
    # Gaze steadily 20 px (≈ 1.5°) left of A, within the tolerance of an evidence that trusts
    # it: with recalibration on, the estimated offset moves the gaze into the box.
    geom = box_geometry([A], [1], CAM)
    # Evidence rate and switch rate explicit: the posterior must pass recal_confidence on this
    # evidence (independent of the shipped defaults).
    params = replace(DEFAULT_PARAMS, recalibrate_s=0.5, tolerance_deg=5.0, evidence_rate=40.0, switch_rate=3.0)
    ev = Evidence(weights=(-0.2, -0.2, -2.0, -1.0), bias=2.0, base_rate=0.5)
    f = GazeFilter(params, ev)
    for s in _steps(geom, [(A.x0 - 20.0, 360.0)] * 600):
        f.step(s)
    assert f.offset_px[0] < -30.0  # the gaze reads left of the object: offset negative in x
    assert abs(f.offset_px[1]) < 5.0
    assert f.posterior[1] > 0.95
    f0 = GazeFilter(replace(params, recalibrate_s=0.0), ev)
    for s in _steps(geom, [(A.x0 - 20.0, 360.0)] * 600):
        f0.step(s)
    assert f0.offset_px == (0.0, 0.0)


def test_a_look_at_part_of_a_large_object_teaches_no_large_offset():
    # A box 24° tall (the Neon clip's phone) and a gaze resting 3° inside its top edge: a person
    # looking at its upper part, not a calibration error. Half the half-size as the margin pulls
    # that gaze 3° down; bounded at 2° inside the edge, it is already where it should be.
    tall = Detection(500.0, 100.0, 660.0, 420.0, "cell phone", track_id=1)
    geom = box_geometry([tall], [1], CAM)
    ky = geom.scale[0][1]
    gaze = (tall.center[0], tall.y0 + 3.0 / ky)
    offsets = {}
    for bound in (math.inf, 2.0):
        f = GazeFilter(replace(DEFAULT_PARAMS, recal_margin_max_deg=bound))
        for s in _steps(geom, [gaze] * 600):
            f.step(s)
        assert f.posterior[1] > 0.95
        offsets[bound] = f.offset_deg[1]
    assert offsets[math.inf] < -2.0  # unbounded: the gaze reads "too high" by about 3°
    assert abs(offsets[2.0]) < 0.1


def test_confident_time_narrows_the_tolerance_so_a_close_look_away_counts():
    # Two seconds inside A teach the filter to trust its calibration; a gaze then 15 px
    # (≈ 1°) beyond A's edge lies inside the initial 2° tolerance but outside the narrowed one.
    geom = box_geometry([A], [1], CAM)
    params = replace(DEFAULT_PARAMS, recalibrate_s=0.5, tolerance_deg=2.0, calibrated_tolerance_deg=0.0,
                     calibration_trust_s=1.0, evidence_rate=40.0, switch_rate=3.0)
    ev = Evidence(weights=(-0.2, -0.2, -2.0, -1.0), bias=2.0, base_rate=0.5)
    beside = (A.x1 + 15.0, A.center[1])
    trusting = GazeFilter(params, ev)
    assert trusting.tolerance == 2.0
    for s in _steps(geom, [A.center] * 400):
        trusting.step(s)
    assert trusting.trust > 0.8
    assert trusting.tolerance < 0.4
    # The cues of a gaze (and smoothed gaze) resting beside A, under the tolerance in force.
    i = CUE_NAMES.index("angle_excess")
    excess = trusting.cues(*beside, *beside, geom, (0.3,))[0][i]
    # The same gaze for a filter without confident time: within the tolerance, no excess.
    fresh = GazeFilter(params, ev)
    assert fresh.trust == 0.0
    assert fresh.cues(*beside, *beside, geom, (0.3,))[0][i] == 0.0
    kx = geom.scale[0][0]
    assert excess == pytest.approx(15.0 * kx - trusting.tolerance)  # the angle beyond the edge, less the tolerance
    assert excess > 0.5
    # A recalibration switched off never narrows it.
    off = GazeFilter(replace(params, recalibrate_s=0.0), ev)
    for s in _steps(geom, [A.center] * 400):
        off.step(s)
    assert off.trust == 0.0 and off.tolerance == 2.0


def test_sample_tolerance_discounts_the_sample_angle_until_the_offset_is_trusted():
    # A gaze 30 px (≈ 2°) beside A: its sample angle counts only beyond sample_tolerance_deg,
    # for a filter that has not yet learnt its calibration; once trusted the full angle counts.
    geom = box_geometry([A], [1], CAM)
    beside = (A.x1 + 30.0, A.center[1])
    i = CUE_NAMES.index("angle_now")
    kx = geom.scale[0][0]
    plain = GazeFilter(replace(DEFAULT_PARAMS, sample_tolerance_deg=0.0))
    assert plain.cues(*beside, *beside, geom, (0.3,))[0][i] == pytest.approx(30.0 * kx)
    params = replace(DEFAULT_PARAMS, sample_tolerance_deg=1.5, recalibrate_s=0.5, calibration_trust_s=1.0)
    fresh = GazeFilter(params)
    assert fresh.cues(*beside, *beside, geom, (0.3,))[0][i] == pytest.approx(30.0 * kx - 1.5)
    near = (A.x1 + 10.0, A.center[1])  # < 1° beside: inside the dead zone
    assert fresh.cues(*near, *near, geom, (0.3,))[0][i] == 0.0
    trusting = GazeFilter(params)
    for s in _steps(geom, [A.center] * 400):
        trusting.step(s)
    assert trusting.trust > 0.8
    got = trusting.cues(*beside, *beside, geom, (0.3,))[0][i]
    assert got == pytest.approx(30.0 * kx - 1.5 * (1.0 - trusting.trust))
    assert got > 30.0 * kx - 0.3


def test_box_geometry_degrees_per_pixel_match_the_camera():
    g = box_geometry([A], [1], CAM)
    kx, ky = g.scale[0]
    # A pinhole at f = 745 px: ~1/13 degree per pixel near the centre, less at the edge.
    assert 0.06 < kx < 1 / 13.0 + 1e-3 and 0.06 < ky < 1 / 13.0 + 1e-3
    direct = float(CAM.angle_between(A.center[0], A.center[1], A.center[0] + 20.0, A.center[1])[0])
    assert kx * 20.0 == pytest.approx(direct, rel=0.02)


def test_params_are_validated():
    with pytest.raises(ValueError):
        DecisionParams(switch_rate=0.0)
    with pytest.raises(ValueError):
        DecisionParams(recal_confidence=1.5)
    with pytest.raises(ValueError):
        DecisionParams(hysteresis_nats=-1.0)
    with pytest.raises(ValueError):
        DecisionParams(calibrated_tolerance_deg=-0.5)
    with pytest.raises(ValueError):
        DecisionParams(calibration_trust_s=0.0)
    with pytest.raises(ValueError):
        DecisionParams(sample_tolerance_deg=-1.0)
    with pytest.raises(ValueError):
        DecisionParams(recal_margin_max_deg=-1.0)
    assert DecisionParams(recal_margin_max_deg=math.inf).recal_margin_max_deg == math.inf
    with pytest.raises(ValueError):
        DecisionParams(unseen_fade_s=0.0)
    with pytest.raises(ValueError):
        DecisionParams(unseen_fade_s=math.nan)
    assert DecisionParams(unseen_fade_s=math.inf).unseen_fade_s == math.inf
    with pytest.raises(ValueError):
        Evidence(weights=(1.0,), bias=0.0, base_rate=0.5)


# ------------------------------------------------------------------------------ evidence fit
def test_fit_evidence_recovers_a_logistic_model_and_is_calibrated():
    rng = np.random.default_rng(3)
    n = 20000
    X = np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 8, n), rng.uniform(0, 5, n), rng.uniform(0, 2, n)])
    w_true = np.array([-0.7, -0.3, -0.8, -1.2])
    z = X @ w_true + 6.0
    y = rng.random(n) < 1 / (1 + np.exp(-z))
    ev = fit_evidence(X, y, source="synthetic")
    assert np.allclose(ev.weights, w_true, atol=0.15)
    assert ev.base_rate == pytest.approx(y.mean())
    # Reliability: in bins of predicted probability the observed frequency matches.
    p = ev.probability(X)
    checked = 0
    for lo in (0.0, 0.2, 0.4, 0.6, 0.8):
        m = (p >= lo) & (p < lo + 0.2)
        if m.sum() < 300:
            continue
        checked += 1
        assert abs(y[m].mean() - p[m].mean()) < 0.05
    assert checked >= 4
    # The likelihood ratio is the posterior odds over the base rate's odds.
    row = X[:1]
    odds = p[0] / (1 - p[0])
    assert float(ev.log_lr(row)[0]) == pytest.approx(math.log(odds) - math.log(ev.base_rate / (1 - ev.base_rate)))


def test_fit_evidence_never_lets_a_distance_count_for_the_object():
    # Data in which a larger second cue goes with looking (an unconstrained fit gives it a
    # positive weight): the fit bounds it at 0 and still learns the first cue.
    rng = np.random.default_rng(5)
    n = 20000
    X = np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 8, n), np.zeros(n), np.zeros(n)])
    z = -0.9 * X[:, 0] + 0.6 * X[:, 1] + 1.0
    y = rng.random(n) < 1 / (1 + np.exp(-z))
    ev = fit_evidence(X, y)
    assert all(w <= 0.0 for w in ev.weights)
    assert ev.weights[1] == pytest.approx(0.0, abs=1e-9)
    assert ev.weights[0] < -0.5


def test_fit_evidence_needs_both_classes():
    with pytest.raises(ValueError):
        fit_evidence(np.zeros((5, len(CUE_NAMES))), np.ones(5, bool))


# ------------------------------------------------------------------------------ the Classifier
def _frame(t: float = 0.0) -> Frame:
    rng = np.random.default_rng(0)
    return Frame(t, 0, rng.integers(0, 255, (720, 1280, 3), dtype=np.uint8))


@pytest.mark.parametrize("emd_weight", [0.0, -0.5])
def test_protocol_pipeline_labels_distances_and_prepare(emd_weight):
    ev = replace(DEFAULT_EVIDENCE, weights=DEFAULT_EVIDENCE.weights[:-1] + (emd_weight,))
    model = DecisionModel(CAM, evidence=ev)
    assert isinstance(model, Classifier) and model.method == "model"
    assert model.uses_emd == (emd_weight != 0.0)
    calls = []
    inner = model.emd.prepare
    model.emd.prepare = lambda frame, objects: (calls.append(len(objects)), inner(frame, objects))  # type: ignore[method-assign]
    pipe = Pipeline(model, track=False)
    tf = pipe.track(_frame(), [A, B])
    # The worker's step forwards prepare to GazeEMD only when the evidence weighs the EMD: the
    # saliency is the per-frame cost, and an EMD weighing 0 would be computed for nothing.
    assert calls == ([2] if emd_weight else [])
    pipe.feed(tf)
    decisions = [pipe.feed(GazeSample(0.005 * (i + 1), *_centre(B))).decision for i in range(100)]
    d = decisions[-1]
    assert d is not None and d.method == "model"
    assert d.target == 2 and d.label == "cat"
    assert set(d.distances) == {1, 2}
    assert all(0.0 <= v <= 1.0 for v in d.distances.values())
    assert d.distances[2] == pytest.approx(1.0 - model.posterior[2])
    assert d.timestamp == pytest.approx(0.5)
    # detections=None keeps the objects; NaN and low-confidence samples are no evidence.
    d2 = model.update(None, None, [GazeSample(0.505, math.nan, math.nan), GazeSample(0.51, 300.0, 360.0, 0.1)])
    assert d2.target == 2 and set(d2.distances) == {1, 2}


def test_skipping_an_unweighted_emd_changes_no_decision():
    """With the EMD weighing 0 the model skips it unless it records; recording (which computes
    it) must give the same posteriors, and the window's drop counts must still be kept."""
    rng = np.random.default_rng(3)
    gaze = [GazeSample(0.005 * (i + 1), *(np.array(_centre(A if i < 150 else B)) + rng.normal(0, 30, 2)),
                       confidence=0.2 if i % 17 == 0 else 1.0) for i in range(300)]
    gaze[40] = GazeSample(0.205, math.nan, math.nan)
    out = []
    unweighted = replace(DEFAULT_EVIDENCE, weights=DEFAULT_EVIDENCE.weights[:-1] + (0.0,))
    for record in (None, []):
        model = DecisionModel(CAM, evidence=unweighted)
        model.record = record
        assert model.uses_emd == (record is not None)
        ds = [model.update(_frame() if i == 0 else None, [A, B] if i == 0 else None, gaze[i:i + 3])
              for i in range(0, len(gaze), 3)]
        out.append(([d.target for d in ds], [d.distances for d in ds], model.dropped))
    assert out[0][0] == out[1][0] and out[0][2] == out[1][2]
    assert out[0][2]["nan"] == 1 and out[0][2]["low_confidence"] > 0
    for a, b in zip(out[0][1], out[1][1]):
        assert a == pytest.approx(b, abs=1e-12)
    assert record and math.isfinite(record[-1].emd[0])  # the recorded run did compute the EMD


def test_blink_samples_are_not_evidence():
    model = DecisionModel(CAM)
    model.update(_frame(), [A, B], [GazeSample(0.005 * (i + 1), *_centre(A)) for i in range(100)])
    onset = EyeEvent(0.5, EyeEventKind.BLINK_ONSET)
    d = model.update(None, None, [GazeSample(0.5 + 0.005 * (i + 1), *_centre(B)) for i in range(100)], eye_events=[onset])
    assert d.target == 1
    offset = EyeEvent(1.0, EyeEventKind.BLINK_OFFSET)
    d = model.update(None, None, [GazeSample(1.0 + 0.005 * (i + 1), *_centre(B)) for i in range(100)], eye_events=[offset])
    assert d.target == 2


def test_replay_of_the_record_reproduces_the_live_decisions():
    model = DecisionModel(CAM)
    model.record = []
    rng = np.random.default_rng(5)
    live = []
    for k in range(6):
        objs = [A, B] if k % 3 else [A, B, C]
        model.update(_frame(k * 0.2), objs, [])
        centre = _centre([A, B, C][k % 3])
        for i in range(40):
            g = GazeSample(k * 0.2 + 0.005 * (i + 1), centre[0] + rng.normal(0, 8), centre[1] + rng.normal(0, 8))
            live.append(model.update(None, None, [g]).target)
    assert replay(model.record, model.params, model.filter.evidence) == live
    assert len(set(live)) >= 2


def test_no_camera_uses_a_nominal_pinhole_of_the_frame_size():
    model = DecisionModel()
    model.update(_frame(), [A], [GazeSample(0.005, *_centre(A))])
    assert model.camera == nominal_camera(1280, 720)


def test_registered_as_model_and_default_classifier():
    from gazeintent import default_classifier
    from gazeintent.method.classifiers import METHODS, make_classifier

    assert "model" in METHODS
    assert isinstance(make_classifier("model", CAM), DecisionModel)
    clf = default_classifier(CAM)
    assert isinstance(clf, Classifier)


# ------------------------------------------------------------------------------ real clip
def test_real_neon_clip_hand_boxes(shared_data: Path):
    """On the Neon clip with hand boxes, no offset and 2.5° right: kappa ≥ 0.9
    and ≤ 1 decision flip per second during steady looks. (The default evidence was fitted on
    data including this clip: this guards the implementation, it is not a held-out result —
    see docs/evaluation.md for those.)"""
    from gazeintent.apps import realdata as rd

    if not (shared_data / rd.NEON_CLIP).is_dir():
        pytest.skip(f"{rd.NEON_CLIP} not in {shared_data}")
    clip = rd.load_clip(rd.NEON_CLIP, data_dir=shared_data)
    for dx, dy in ((0.0, 0.0), (2.5, 0.0)):
        samples = rd.offset_gaze(clip.samples, dx, dy, clip.camera) if (dx or dy) else clip.samples
        pipe = Pipeline(DecisionModel(clip.camera), track=False)
        last = -1
        pred = []
        for i, s in enumerate(samples):
            f = int(clip.sample_frame[i])
            if f != last:
                pipe.feed(TrackedFrame(Frame(float(clip.frame_timestamps[f]), f, clip.frame(f)), tuple(clip.boxes[f].values())))
                last = f
            d = pipe.feed(s).decision
            pred.append(None if d is None else d.label)
        k = rd.cohen_kappa(clip.labels, pred)
        flips = rd.flips_per_second(clip.times, clip.labels, pred)
        assert k >= 0.9, (dx, dy, k)
        assert flips <= 1.0, (dx, dy, flips)
    clip.close()
