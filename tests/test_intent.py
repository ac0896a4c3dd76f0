"""GazeEMD: right object on synthetic gaze, caching, window, malformed input, kernels vs reference."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

import _reference_kernels as ref
import gazeintent
from gazeintent.apps.scene import table_scene
from gazeintent.method.hypothesis import HypothesisCache, crop_box
from gazeintent.method.intent import GazeEMD
from gazeintent.method.types import Detection, EyeEvent, EyeEventKind, Frame, GazeSample
from gazeintent.method.window import GazeWindow


@pytest.fixture(scope="module")
def scene():
    return table_scene()


def gaze_around(x: float, y: float, n: int, sd: float, t0: float = 0.0, seed: int = 0) -> list[GazeSample]:
    rng = np.random.default_rng(seed)
    return [GazeSample(t0 + i * 0.005, float(x + rng.normal(0, sd)), float(y + rng.normal(0, sd))) for i in range(n)]


def spread_over(det: Detection, n: int, t0: float = 0.0, seed: int = 0, shrink: float = 0.35) -> list[GazeSample]:
    """Gaze scattered over the object (several fixations' worth)."""
    rng = np.random.default_rng(seed)
    cx, cy = det.center
    return [GazeSample(t0 + i * 0.005, float(cx + rng.uniform(-shrink, shrink) * det.width),
                       float(cy + rng.uniform(-shrink, shrink) * det.height)) for i in range(n)]


# ------------------------------------------------------------------------ decisions
@pytest.mark.parametrize("measure", ["emd", "kl", "bhattacharyya"])
@pytest.mark.parametrize("signature", ["radial", "2d"])
def test_gaze_on_object_selects_it(scene, measure, signature):
    dets = scene.detections()
    # Sparse 2-D histograms of 40 points rarely share a cell at fine bins: KL/Bhattacharyya
    # need coarse cells there (EMD does not).
    bw = 0.2 if (signature == "2d" and measure != "emd") else 0.05
    clf = GazeEMD(measure=measure, signature=signature, threshold=math.inf, bin_width=bw)
    for target in dets:
        clf.window.clear()
        d = clf.update(scene.image, dets, spread_over(target, clf.k, t0=float(target.track_id), seed=target.track_id))
        assert d.target == target.track_id, (measure, signature, d.distances)
        assert d.label == target.label
        assert set(d.distances) == {o.track_id for o in dets}
        assert d.method == (measure if signature == "radial" else f"{measure}-2d")


def test_far_gaze_is_rejected_and_emd_grows_with_distance(scene):
    dets = scene.detections()
    cup = dets[0]
    clf = GazeEMD(threshold=0.3)
    emds = []
    for j, dx in enumerate((0, 150, 300, 450)):
        clf.window.clear()
        cx, cy = cup.center
        d = clf.update(scene.image, [cup], gaze_around(cx + dx, cy + 330, clf.k, 3.0, t0=float(j)))
        emds.append(d.distances[cup.track_id])
    # Far away (330 px below the box, off the table of objects): nothing.
    assert d.target is None
    # EMD keeps growing with the distance (the paper's point against KL/Bhattacharyya).
    assert all(b > a for a, b in zip(emds, emds[1:])), emds


def test_kl_and_bhattacharyya_saturate_where_emd_does_not(scene):
    cup = scene.detections()[0]
    cx, cy = cup.center
    vals = {m: [] for m in ("emd", "kl", "bhattacharyya")}
    cache = HypothesisCache(2000, 40)
    clfs = {m: GazeEMD(l=2000, k=40, measure=m, threshold=math.inf, cache=cache) for m in vals}
    for j, dy in enumerate((400, 600)):
        for m, c in clfs.items():
            c.window.clear()
            vals[m].append(c.update(scene.image, [cup], gaze_around(cx, cy + dy, 40, 2.0, t0=float(j))).distances[cup.track_id])
    assert vals["emd"][1] > vals["emd"][0] * 1.3
    assert vals["bhattacharyya"] == pytest.approx([1.0, 1.0], abs=1e-6)
    # Disjoint histograms: KL = log(1e10) − H(gaze histogram) ≈ 23 whatever the distance.
    assert vals["kl"][0] > 20 and vals["kl"][1] == pytest.approx(vals["kl"][0], rel=0.02)


def test_between_two_objects_picks_the_nearer_or_none(scene):
    dets = scene.detections()
    cup, cat = dets[0], dets[1]
    clf = GazeEMD(threshold=math.inf)
    # Gaze mostly on the cup's region, nearer the cup than the cat: cup.
    mx = 0.8 * np.array(cup.center) + 0.2 * np.array(cat.center)
    d = clf.update(scene.image, [cup, cat], gaze_around(*mx, clf.k, 5.0))
    assert d.target == cup.track_id
    assert d.distances[cup.track_id] < d.distances[cat.track_id]
    # Exactly between two objects with a realistic threshold: neither.
    clf2 = GazeEMD(threshold=0.3)
    mid = 0.5 * (np.array(cup.center) + np.array(cat.center))
    assert clf2.update(scene.image, [cup, cat], gaze_around(*mid, clf2.k, 5.0)).target is None


def test_track_id_none_uses_the_index(scene):
    dets = [Detection(d.x0, d.y0, d.x1, d.y1, d.label) for d in scene.detections()]
    clf = GazeEMD(threshold=math.inf)
    d = clf.update(scene.image, dets, spread_over(dets[2], clf.k))
    assert d.target == 2 and set(d.distances) == {0, 1, 2, 3}


# ------------------------------------------------------------------------ caching
def test_saliency_recomputed_only_when_the_box_changes(scene):
    dets = scene.detections()
    clf = GazeEMD()
    clf.update(scene.image, dets, gaze_around(200, 400, 5, 1.0))
    assert clf.cache.saliency_calls == 4
    for i in range(5):  # same boxes, new frames and gaze: no recomputation
        clf.update(scene.image, dets, gaze_around(200, 400, 5, 1.0, t0=0.1 * (i + 1)))
    clf.update(None, None, gaze_around(200, 400, 5, 1.0, t0=1.0))
    assert clf.cache.saliency_calls == 4
    # Sub-tolerance wobble (0.3 px) keeps the cache.
    wob = [Detection(d.x0 + 0.3, d.y0, d.x1, d.y1 - 0.3, d.label, track_id=d.track_id) for d in dets]
    clf.update(scene.image, wob, gaze_around(200, 400, 5, 1.0, t0=1.2))
    assert clf.cache.saliency_calls == 4
    # One box moves by 5 px: only that object is recomputed.
    moved = list(dets)
    moved[1] = Detection(dets[1].x0 + 5, dets[1].y0, dets[1].x1 + 5, dets[1].y1, dets[1].label, track_id=dets[1].track_id)
    clf.update(scene.image, moved, gaze_around(200, 400, 5, 1.0, t0=1.4))
    assert clf.cache.saliency_calls == 5


def test_ended_tracks_are_forgotten(scene):
    dets = scene.detections()
    clf = GazeEMD()
    clf.update(scene.image, dets, [])
    clf.update(scene.image, dets[:2], [])
    assert set(clf.cache._entries) == {dets[0].track_id, dets[1].track_id}
    clf.update(scene.image, dets, [])  # a track that comes back is recomputed
    assert clf.cache.saliency_calls == 6


def test_moved_box_without_frame_is_recomputed_at_next_frame(scene):
    dets = scene.detections()[:1]
    clf = GazeEMD()
    clf.update(scene.image, dets, [])
    moved = [Detection(dets[0].x0 + 10, dets[0].y0, dets[0].x1 + 10, dets[0].y1, "cup", track_id=dets[0].track_id)]
    clf.update(None, moved, [])  # no image: cached points re-centred, no saliency
    assert clf.cache.saliency_calls == 1
    clf.update(scene.image, moved, [])  # same box, but now with an image: recomputed once
    clf.update(scene.image, moved, [])
    assert clf.cache.saliency_calls == 2


def test_accepts_frame_objects_and_grey_images(scene):
    dets = scene.detections()[:2]
    clf = GazeEMD(threshold=math.inf)
    d = clf.update(Frame(0.0, 0, scene.image), dets, spread_over(dets[0], 40))
    assert d.target == dets[0].track_id
    grey = np.ascontiguousarray(scene.image[:, :, 1])
    clf2 = GazeEMD(threshold=math.inf)
    assert clf2.update(grey, dets, spread_over(dets[1], 40)).target == dets[1].track_id


# ------------------------------------------------------------------------ window
def test_window_slides_and_filters():
    w = GazeWindow(k=4, min_confidence=0.6)
    w.push([GazeSample(0.0, 1, 1), GazeSample(0.01, 2, 2, 0.5), GazeSample(0.02, math.nan, 3), GazeSample(0.03, 4, 4)])
    assert sorted(w.points()[:, 0].tolist()) == [1, 4]
    assert w.dropped["low_confidence"] == 1 and w.dropped["nan"] == 1
    w.push([GazeSample(0.04 + 0.01 * i, 10 + i, 0) for i in range(4)])
    assert sorted(w.points()[:, 0].tolist()) == [10, 11, 12, 13]  # the last k only
    w.push([GazeSample(0.0, 99, 99)])  # backwards in time: dropped, counted
    assert w.dropped["out_of_order"] == 1 and 99 not in w.points()[:, 0]
    w.push([GazeSample(0.07, 20, 0)])  # equal timestamp to the newest: accepted
    assert 20 in w.points()[:, 0]


def test_window_excludes_blinks():
    w = GazeWindow(k=10)
    w.add_eye_events([EyeEvent(1.0, EyeEventKind.BLINK_ONSET), EyeEvent(1.2, EyeEventKind.BLINK_OFFSET)])
    w.push([GazeSample(0.9, 1, 0), GazeSample(1.1, 2, 0), GazeSample(1.3, 3, 0)])
    assert sorted(w.points()[:, 0].tolist()) == [1, 3] and w.dropped["blink"] == 1
    w.add_eye_events([EyeEvent(1.4, EyeEventKind.BLINK_ONSET)])  # open blink: drop until offset
    w.push([GazeSample(1.5, 4, 0)])
    w.push([GazeSample(1.6, 5, 0)], blinking=True)
    assert w.dropped["blink"] == 3


# ------------------------------------------------------------------------ malformed input
def test_empty_detections_give_no_target(scene):
    d = GazeEMD().update(scene.image, [], gaze_around(10, 10, 5, 1.0))
    assert d.target is None and d.distances == {}


def test_degenerate_boxes_get_inf_and_a_warning(scene, caplog):
    good = scene.detections()[0]
    empty = Detection(500, 500, 500, 520, "x", track_id=7)
    outside = Detection(2000, 100, 2100, 200, "y", track_id=8)
    clf = GazeEMD(threshold=math.inf)
    with caplog.at_level(logging.WARNING, logger="gazeintent.method.hypothesis"):
        d = clf.update(scene.image, [good, empty, outside], spread_over(good, 40))
    assert d.target == good.track_id
    assert d.distances[7] == math.inf and d.distances[8] == math.inf
    assert sum("distance inf" in r.message for r in caplog.records) == 2
    # Partly outside the frame: clipped crop, still works.
    half = Detection(-50, 100, 60, 250, "z", track_id=9)
    assert crop_box(scene.image.shape, half) == (0, 100, 60, 250)
    assert math.isfinite(clf.update(scene.image, [half], spread_over(half, 40)).distances[9])


def test_nan_and_backwards_gaze_dropped_and_counted(scene):
    dets = scene.detections()
    clf = GazeEMD(threshold=math.inf)
    g = spread_over(dets[0], 40, t0=1.0)
    bad = [GazeSample(1.3, math.nan, 5.0), GazeSample(0.5, 300, 300)]
    d = clf.update(scene.image, dets, g + bad)
    assert d.target == dets[0].track_id
    assert clf.dropped["nan"] == 1 and clf.dropped["out_of_order"] == 1


def test_no_usable_gaze_gives_inf(scene):
    dets = scene.detections()
    d = GazeEMD().update(scene.image, dets, [GazeSample(0.0, 1, 1, 0.1)])
    assert d.target is None and all(v == math.inf for v in d.distances.values())


@pytest.mark.parametrize(
    "frame, msg",
    [
        (np.zeros((10, 10, 3), np.float32), "dtype uint8"),
        (np.zeros((10, 10, 4), np.uint8), "shape"),
        (np.zeros((10,), np.uint8), "shape"),
        ([[1, 2]], "numpy array"),
    ],
)
def test_bad_frames_raise_clear_errors(scene, frame, msg):
    with pytest.raises(ValueError, match=msg):
        GazeEMD().update(frame, scene.detections(), [])


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="measure"):
        GazeEMD(measure="chi2")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bin_width"):
        GazeEMD(bin_width=0)
    with pytest.raises(ValueError, match="duplicate"):
        GazeEMD().update(None, [Detection(0, 0, 5, 5, "a", track_id=1), Detection(0, 0, 5, 5, "b", track_id=1)], [])


# ------------------------------------------------------------------------ kernels vs reference


def test_saliency_matches_cv2(scene):
    import cv2

    if not hasattr(cv2, "saliency"):
        pytest.skip("cv2.saliency needs opencv-contrib")
    patch = scene.image[330:580, 110:330]  # a strided view
    ours = np.asarray(gazeintent._core.saliency_vsf(patch))
    assert ours.dtype == np.float32 and ours.shape == patch.shape[:2]
    np.testing.assert_array_equal(ours, ref.saliency_vsf(patch))


def test_hypothetic_gaze_comes_from_top_l_pixels(scene):
    sal = ref.saliency_vsf(scene.image[330:580, 110:330])
    pts = np.asarray(gazeintent._core.sample_hypothetic_gaze(sal, 500, 400, 3))
    assert pts.shape == (400, 2)
    thr = np.sort(sal.ravel())[::-1][499]
    assert np.all(sal[pts[:, 1].astype(int), pts[:, 0].astype(int)] >= thr)


def test_emd_kernels_match_reference():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.uniform(0, 3, 7), rng.uniform(0, 3, 5)
        wa, wb = rng.uniform(0.1, 1, 7), rng.uniform(0.1, 1, 5)
        wa, wb = wa / wa.sum(), wb / wb.sum()
        assert gazeintent._core.emd(a, wa, b, wb) == pytest.approx(ref.emd(a, wa, b, wb), rel=1e-9, abs=1e-12)
        assert gazeintent._core.emd_1d(a, wa, b, wb) == pytest.approx(ref.emd_1d(a, wa, b, wb), rel=1e-9, abs=1e-12)
        p2, q2 = rng.uniform(0, 3, (6, 2)), rng.uniform(0, 3, (4, 2))
        w6, w4 = np.full(6, 1 / 6), np.full(4, 0.25)
        assert gazeintent._core.emd(p2, w6, q2, w4) == pytest.approx(ref.emd(p2, w6, q2, w4), rel=1e-9)
    pa, pb = rng.uniform(0, 2, (5, 40)), rng.uniform(0, 2, (5, 30))
    wa, wb = np.full((5, 40), 1 / 40), np.full((5, 30), 1 / 30)
    np.testing.assert_allclose(gazeintent._core.emd_batch(pa, wa, pb, wb), ref.emd_batch(pa, wa, pb, wb), rtol=1e-9)
    p = rng.uniform(0, 1, 12)
    q = rng.uniform(0, 1, 12)
    q[3] = 0
    p, q = p / p.sum(), q / q.sum()
    assert gazeintent._core.kl_divergence(p, q) == pytest.approx(ref.kl_divergence(p, q), rel=1e-5)
    assert gazeintent._core.bhattacharyya(p, q) == pytest.approx(ref.bhattacharyya(p, q), rel=1e-5)


def test_reference_radial_emd_equals_closed_form(scene):
    """The classifier's EMD (through whatever kernels are installed) equals the 1-D closed form
    computed here from its own hypothesis and window."""
    cup = scene.detections()[0]
    clf = GazeEMD(threshold=math.inf)
    d = clf.update(scene.image, [cup], gaze_around(cup.center[0] + 40, cup.center[1], 40, 8.0))
    hyp = clf.cache.get(cup.track_id, cup, None)
    assert hyp is not None
    bw, diag = clf.bin_width, hyp.diagonal
    hs = (np.floor(hyp.radial / diag / bw) + 0.5) * bw
    g = clf.window.points()
    gs = (np.floor(np.hypot(g[:, 0] - cup.center[0], g[:, 1] - cup.center[1]) / diag / bw) + 0.5) * bw
    expect = ref.emd_1d(hs, np.ones_like(hs), gs, np.ones_like(gs))
    assert d.distances[cup.track_id] == pytest.approx(expect, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("fused", [True, False])
def test_a_textured_box_smaller_than_k_pixels_gets_its_k_points(monkeypatch: pytest.MonkeyPatch, fused: bool) -> None:
    """A far object can be a 5×5 px box: fewer pixels than k. Its k points are drawn with
    replacement among them (it used to raise "k: 40 exceeds l = 25" and lose the sample)."""
    from gazeintent.method import hypothesis

    monkeypatch.setattr(hypothesis, "FUSED", fused)
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, size=(120, 160, 3), dtype=np.uint8)
    clf = GazeEMD(seed=1)
    assert clf.k > 25
    tiny = Detection(50, 40, 55, 45, "cup", 0.9, 41, 7)  # 5×5 px of noise: textured, not flat
    big = Detection(90, 30, 150, 100, "cat", 0.9, 15, 8)
    decision = clf.update(Frame(0.0, 0, img), [tiny, big], [GazeSample(0.0, 52.0, 42.0, 1.0)])
    assert decision is not None and set(decision.distances) == {7, 8}
    hyp = clf.cache.get(7, tiny, None)  # cached by the update: no frame needed
    assert hyp is not None and hyp.offsets.shape == (clf.k, 2)
    # Every point lies on one of the box's 25 pixels, relative to its centre.
    assert np.all(np.abs(hyp.offsets) <= 2.5)
