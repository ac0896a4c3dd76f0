"""The baselines on real recordings (skipped when ../shared/data is absent).

Lower bounds were set after measuring (docs/baselines.md), with margin: rec_A 36/36 matched,
34 exact; Lund img subset (first 3 recordings) κ ours–MN 0.46, ours–RA 0.30.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gazeintent.apps.validate_fixations import (
    gesture_on_real_blinks,
    load_lund,
    load_pupil_export,
    validate_lund,
    validate_pupil_export,
)
from gazeintent.method.gesture import PUPIL_BLINK_EVENT_PADDING, GestureConfig


def _rec_a(shared_data: Path) -> Path:
    p = shared_data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    if not p.is_dir():
        pytest.skip("pupil_tutorials_core_export/rec_A_fix_blink not in ../shared/data")
    return p


def test_rec_a_matches_pupil_players_fixations(shared_data: Path) -> None:
    res = validate_pupil_export(_rec_a(shared_data))
    m2, m3 = res["gaze_2d"], res["gaze_3d"]
    assert m3["theirs"] == 36
    # the algorithm itself: on the 3-D gaze Pupil used, nearly every fixation is identical
    # (the two that differ sit at the cut ends of this exported slice)
    assert m3["exact"] >= 32 and m3["f1"] >= 0.95
    # what runs live: 2-D gaze through the default Pupil Core intrinsics
    assert m2["f1"] >= 0.9 and m2["exact"] >= 30
    assert abs(m2["mean_start_offset_s"]) < 0.01
    # Pupil's norm_pos is the projection of its 3-D gaze through these intrinsics: the rays agree
    assert res["ray_vs_gaze_point_3d_deg"]["share_below_1e-3_deg"] > 0.99


def test_rec_a_online_detector_equals_offline(shared_data: Path) -> None:
    from gazeintent.method.baselines import OnlineFixationDetector, detect_fixations
    from gazeintent.method.camera import PUPIL_CORE_WORLD_1280x720 as cam
    from gazeintent.method.types import GazeSample

    rec = load_pupil_export(_rec_a(shared_data))
    x, y = cam.normalized_to_pixels(rec.norm_x, rec.norm_y)
    offline = detect_fixations(rec.t, x, y, rec.confidence, cam)
    det = OnlineFixationDetector(cam)
    online = []
    for i in range(rec.t.size):
        online += det.update(GazeSample(float(rec.t[i]), float(x[i]), float(y[i]), float(rec.confidence[i])))
    online += det.flush()
    assert [(f.first_index, f.last_index) for f in online] == [(f.first_index, f.last_index) for f in offline]


def test_lund_img_agreement_with_human_coders(shared_data: Path) -> None:
    d = shared_data / "lund2013_andersson2017"
    if not d.is_dir():
        pytest.skip("lund2013_andersson2017 not in ../shared/data")
    recs = load_lund(d, types=("img",), limit=3)
    assert len(recs) == 3
    res = validate_lund(recs, progress=False)["img"]
    assert res["kappa_ours_MN"] > 0.3
    assert res["kappa_ours_RA"] > 0.2
    assert 0.5 < res["fixation_share_ours"] < 1.0


def test_gesture_defaults_ignore_real_blinks(shared_data: Path) -> None:
    _rec_a(shared_data)
    res = gesture_on_real_blinks(shared_data, GestureConfig())
    conf = res["pupil_rec_A_confidence"]
    assert conf["selections"] == 0
    assert max(conf["closures_s"]) < GestureConfig().min_closure
    ev = res["pupil_rec_A_blink_events"]
    # Pupil's blink detector widens blinks: two of three would confirm without the padding
    assert ev["selections_no_padding"] == 2 and ev["selections_with_padding"] == 0
    assert ev["padding_s"] == PUPIL_BLINK_EVENT_PADDING
    if "neon_demo_blink_events" in res:
        assert res["neon_demo_blink_events"]["selections"] == 0
    assert np.all(np.array(ev["durations_s"]) > 0.3)
    if "neon_demo_aperture" in res:  # Neon's eyelid aperture: its two blinks are short closures
        ap = res["neon_demo_aperture"]
        assert ap["selections"] == 0 and len(ap["closures_s"]) >= 2
