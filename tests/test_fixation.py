"""Pupil's dispersion–duration detector: synthetic behaviour, offline == online, camera maths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gazeintent.method.baselines import (
    FixationClassifier,
    FixationParams,
    OnlineFixationDetector,
    detect_fixations,
    detect_fixations_from_rays,
)
from gazeintent.method.camera import (
    LUND2013_SCREEN,
    CameraIntrinsics,
    NEON_SCENE_1600x1200,
    PUPIL_CORE_WORLD_1280x720,
)
from gazeintent.method.types import Detection, GazeSample

PINHOLE = CameraIntrinsics(fx=800.0, fy=800.0, cx=640.0, cy=360.0, width=1280, height=720)
PX_PER_DEG = 800.0 * math.tan(math.radians(1.0))  # ≈ 13.96 px per degree near the centre


def scanpath(rng: np.random.Generator, rate: float = 200.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fixations of 150–600 ms at random places, 30 ms saccades, 0.1° jitter."""
    ts, xs, ys = [], [], []
    t = 0.0
    pos = np.array([640.0, 360.0])
    for _ in range(25):
        n_fix = int(rng.uniform(0.15, 0.6) * rate)
        for _ in range(n_fix):
            p = pos + rng.normal(0, 0.1 * PX_PER_DEG, 2)
            ts.append(t), xs.append(p[0]), ys.append(p[1])
            t += 1 / rate
        new = np.array([rng.uniform(200, 1080), rng.uniform(100, 620)])
        for k in range(1, 7):
            p = pos + (new - pos) * k / 7
            ts.append(t), xs.append(p[0]), ys.append(p[1])
            t += 1 / rate
        pos = new
    return np.array(ts), np.array(xs), np.array(ys)


def test_single_fixation_is_found_and_capped_at_max_duration() -> None:
    t = np.arange(0, 0.5, 0.005)
    x = np.full_like(t, 640.0)
    y = np.full_like(t, 360.0)
    fx = detect_fixations(t, x, y, None, PINHOLE)
    # 0.5 s of steady gaze with Pupil's 220 ms cap: consecutive non-overlapping pieces
    assert len(fx) == 2
    assert all(f.duration <= 0.22 + 1e-9 for f in fx)
    assert fx[0].start == 0.0 and fx[1].start > fx[0].end
    assert fx[0].x == pytest.approx(640.0) and fx[0].dispersion == pytest.approx(0.0, abs=1e-6)


def test_saccade_separates_fixations_and_dispersion_respects_threshold() -> None:
    t = np.arange(0, 0.4, 0.005)
    x = np.where(t < 0.2, 400.0, 400.0 + 10 * PX_PER_DEG)  # 10° jump at 0.2 s
    y = np.full_like(t, 360.0)
    fx = detect_fixations(t, x, y, None, PINHOLE, FixationParams(max_duration=1.0))
    assert len(fx) == 2
    assert fx[0].end < 0.2 <= fx[1].start
    assert all(f.dispersion <= 1.5 for f in fx)
    assert fx[1].x == pytest.approx(400.0 + 10 * PX_PER_DEG)


def test_too_short_and_too_dispersed_give_nothing() -> None:
    t = np.arange(0, 0.07, 0.005)  # 70 ms < 80 ms
    assert detect_fixations(t, np.full_like(t, 640.0), np.full_like(t, 360.0), None, PINHOLE) == []
    t = np.arange(0, 0.5, 0.005)
    rng = np.random.default_rng(1)
    x = 640 + rng.normal(0, 3 * PX_PER_DEG, t.size)  # 3° noise
    y = 360 + rng.normal(0, 3 * PX_PER_DEG, t.size)
    assert detect_fixations(t, x, y, None, PINHOLE) == []


def test_low_confidence_samples_are_excluded() -> None:
    t = np.arange(0, 0.3, 0.005)
    x = np.full_like(t, 640.0)
    y = np.full_like(t, 360.0)
    conf = np.full_like(t, 0.9)
    x[10:20] = np.nan  # lost samples carry NaN, are flagged with low confidence
    conf[10:20] = 0.1
    fx = detect_fixations(t, x, y, conf, PINHOLE, FixationParams(max_duration=1.0))
    assert len(fx) == 1 and fx[0].n_samples == t.size - 10
    conf[:] = 0.6  # Pupil keeps only confidence > 0.6
    assert detect_fixations(t, x, y, conf, PINHOLE) == []


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_online_equals_offline(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t, x, y = scanpath(rng)
    conf = np.where(rng.random(t.size) < 0.05, 0.2, 0.95)
    offline = detect_fixations(t, x, y, conf, PINHOLE)
    det = OnlineFixationDetector(PINHOLE)
    online = []
    for i in range(t.size):
        online += det.update(GazeSample(t[i], x[i], y[i], conf[i]))
    online += det.flush()
    assert len(offline) > 20
    assert [(f.first_index, f.last_index, f.n_samples) for f in online] == [
        (f.first_index, f.last_index, f.n_samples) for f in offline
    ]
    for a, b in zip(online, offline):
        assert a.start == b.start and a.end == b.end
        assert a.x == pytest.approx(b.x) and a.dispersion == pytest.approx(b.dispersion, abs=1e-6)


def test_online_current_fixation_appears_after_min_duration() -> None:
    det = OnlineFixationDetector(PINHOLE)
    seen = []
    for i in range(40):
        det.update(GazeSample(i * 0.005, 640.0, 360.0, 1.0))
        seen.append(det.current is not None)
    first = seen.index(True)
    assert 0.08 <= first * 0.005 <= 0.09  # confirmed one sample after spanning 80 ms


def test_rays_and_pixels_agree() -> None:
    rng = np.random.default_rng(3)
    t, x, y = scanpath(rng)
    rays = PUPIL_CORE_WORLD_1280x720.pixel_to_ray(x, y) * 7.0  # length does not matter
    a = detect_fixations(t, x, y, None, PUPIL_CORE_WORLD_1280x720)
    b = detect_fixations_from_rays(t, rays, x=x, y=y)
    assert [(f.first_index, f.last_index) for f in a] == [(f.first_index, f.last_index) for f in b]


def test_input_validation() -> None:
    t = np.arange(5.0)
    with pytest.raises(ValueError, match="backwards"):
        detect_fixations(t[::-1], t, t, None, PINHOLE)
    with pytest.raises(ValueError, match="shape"):
        detect_fixations(t, t[:4], t, None, PINHOLE)
    with pytest.raises(ValueError, match="NaN"):
        detect_fixations(t, np.array([1, 2, np.nan, 4, 5.0]), t, None, PINHOLE)
    with pytest.raises(ValueError, match="NaN"):
        detect_fixations(np.array([0, 1, np.nan, 3, 4.0]), t, t, None, PINHOLE)
    with pytest.raises(ValueError, match="max_duration"):
        FixationParams(min_duration=0.3, max_duration=0.2)
    det = OnlineFixationDetector(PINHOLE)
    det.update(GazeSample(1.0, 1, 1, 1.0))
    with pytest.raises(ValueError, match="backwards"):
        det.update(GazeSample(0.5, 1, 1, 1.0))


def test_camera_rays_invert_opencv_projection() -> None:
    cv2 = pytest.importorskip("cv2")
    for cam in (PUPIL_CORE_WORLD_1280x720, NEON_SCENE_1600x1200):
        rng = np.random.default_rng(0)
        # the central 80 % of the image (the Pupil Core model folds over in the extreme corners)
        x = rng.uniform(0.1, 0.9, 500) * cam.width
        y = rng.uniform(0.1, 0.9, 500) * cam.height
        rays = cam.pixel_to_ray(x, y)
        assert np.allclose(np.linalg.norm(rays, axis=1), 1.0)
        back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.matrix, np.array(cam.dist))
        assert np.abs(back.reshape(-1, 2) - np.stack([x, y], 1)).max() < 1e-6


def test_screen_geometry_angles() -> None:
    # Lund: 1° ≈ 35 px near the screen centre (README)
    assert LUND2013_SCREEN.angle_between(512, 384, 547, 384)[0] == pytest.approx(1.11, abs=0.02)
    # the full screen width subtends 2·atan(0.19/0.67)
    assert LUND2013_SCREEN.angle_between(0, 384, 1024, 384)[0] == pytest.approx(
        math.degrees(2 * math.atan(0.19 / 0.67)), rel=1e-9)
    with pytest.raises(ValueError):
        CameraIntrinsics(fx=-1, fy=1, cx=0, cy=0, width=10, height=10)
    with pytest.raises(ValueError):
        CameraIntrinsics(fx=1, fy=1, cx=0, cy=0, width=10, height=10, dist=(1.0, 2.0, 3.0))


def test_fixation_classifier_inside_outside_and_saccade() -> None:
    clf = FixationClassifier(PINHOLE)
    boxes = [Detection(500, 300, 700, 420, "cup", track_id=11), Detection(900, 300, 1100, 420, "bottle")]
    # second box has no track_id → its list index (1) names it
    t = 0.0
    decisions = []
    for _frame in range(12):  # 12 frames × 5 samples at 200 Hz on the cup
        gaze = [GazeSample(t + k * 0.005, 600.0, 360.0, 0.95) for k in range(5)]
        t += 0.025
        decisions.append(clf.update(None, boxes, gaze))
    assert decisions[0].target is None  # fixation not confirmed yet
    assert decisions[5].target == 11 and decisions[5].label == "cup"
    assert decisions[5].distances == {11: 0.0, 1: math.inf}
    assert decisions[5].method == "fixation"
    # a saccade to the bottle: no fixation during the jump and the first 80 ms there
    d = clf.update(None, boxes, [GazeSample(t, 1000.0, 360.0, 0.95)])
    assert d.target is None
    for frame in range(6):
        gaze = [GazeSample(t + 0.005 * (k + 1) + frame * 0.025, 1000.0, 360.0, 0.95) for k in range(5)]
        d = clf.update(None, boxes, gaze)
    assert d.target == 1 and d.label == "bottle"


def test_offline_fixation_classifier_uses_precomputed_fixations() -> None:
    from gazeintent.method.baselines import OfflineFixationClassifier

    t = np.arange(0, 0.6, 0.005)
    x = np.where(t < 0.3, 600.0, 1000.0)
    y = np.full_like(t, 360.0)
    fx = detect_fixations(t, x, y, None, PINHOLE, FixationParams(max_duration=1.0))
    clf = OfflineFixationClassifier(fx)
    boxes = [Detection(500, 300, 700, 420, "cup", track_id=11)]
    # no confirmation delay: the very first sample of the fixation already counts
    assert clf.update(None, boxes, [GazeSample(0.0, 600.0, 360.0)]).target == 11
    d = clf.update(None, boxes, [GazeSample(0.4, 1000.0, 360.0)])
    assert d.target is None and d.distances == {11: math.inf}
    with pytest.raises(ValueError, match="time order"):
        OfflineFixationClassifier(fx[::-1])


def test_scalar_ray_path_matches_vectorised() -> None:
    rng = np.random.default_rng(5)
    for cam in (PUPIL_CORE_WORLD_1280x720, NEON_SCENE_1600x1200, LUND2013_SCREEN, PINHOLE):
        x = rng.uniform(0, cam.width, 300)
        y = rng.uniform(0, cam.height, 300)
        one = np.array([cam.pixel_to_ray_one(a, b) for a, b in zip(x, y)])
        assert np.abs(one - cam.pixel_to_ray(x, y)).max() < 1e-8
    with pytest.raises(ValueError, match="finite"):
        PINHOLE.pixel_to_ray_one(math.nan, 1.0)


def test_fixation_classifier_sees_a_fixation_confirmed_and_completed_by_one_sample() -> None:
    """A fixation whose window passes the duration test at the very sample that breaks it is
    never in ``OnlineFixationDetector.current``, only in what ``update`` returns; the classifier
    must still decide for it at that sample (and only there: the next samples are a saccade)."""
    box = Detection(500, 300, 700, 420, "cup", track_id=7)
    # 17 samples at 200 Hz span exactly the 80 ms minimum; the 18th jumps 30° away.
    gaze = [GazeSample(k * 0.005, 600.0, 360.0, 0.95) for k in range(17)]
    gaze += [GazeSample(17 * 0.005 + k * 0.005, 1100.0 + 5 * k, 600.0, 0.95) for k in range(5)]
    det = OnlineFixationDetector(PINHOLE)
    shown, done = [], []
    for g in gaze:
        done += det.update(g)
        shown.append(det.current)
    assert len(done) == 1 and all(c is None for c in shown)  # the case this test is about
    clf = FixationClassifier(PINHOLE)
    targets = [clf.update(None, [box] if i == 0 else None, g).target for i, g in enumerate(gaze)]
    assert targets[17] == 7
    assert targets[:17] == [None] * 17 and targets[18:] == [None] * 4
