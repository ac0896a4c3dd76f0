"""ObjectTracker: one id per physical object through what a real detector does (nested duplicate
boxes, size jumps, misses of a second, misclassified frames, one-frame false boxes)."""

from __future__ import annotations

import json
import math

import cv2
import pytest

from gazeintent.method.tracking import ObjectTracker, TrackerConfig, merge_duplicates
from gazeintent.method.types import Detection

PERIOD = 1 / 30


def box(cx: float, cy: float, w: float = 40, h: float = 40, label: str = "cup", score: float = 0.9) -> Detection:
    return Detection(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2, label, score)


def run(tracker: ObjectTracker, frames: list[list[Detection]], t0: float = 0.0) -> list[list[Detection]]:
    return [tracker.update(dets, t0 + i * PERIOD) for i, dets in enumerate(frames)]


def test_two_moving_objects_keep_their_ids_and_confirmation_needs_two_hits() -> None:
    tr = ObjectTracker()
    frames = [[box(100 + 3 * i, 100), box(300 - 3 * i, 120, label="bottle")] for i in range(20)]
    out = run(tr, frames)
    assert out[0] == []  # tentative after one box: a one-frame false box never reaches the classifier
    ids = {(d.label, d.track_id) for objs in out[1:] for d in objs}
    assert len(ids) == 2 and {lab for lab, _ in ids} == {"cup", "bottle"}
    # the filtered box follows the motion (within the detector's step)
    cup = next(d for d in out[-1] if d.label == "cup")
    assert abs(cup.center[0] - (100 + 3 * 19)) < 6


def test_a_miss_of_one_second_keeps_the_id_and_the_box_then_expires() -> None:
    tr = ObjectTracker(TrackerConfig(max_lost=2.0))
    frames = [[box(200, 200)]] * 5 + [[]] * 31 + [[box(202, 201, score=0.3)]] * 3  # low-score box after the miss
    out = run(tr, frames)
    tid = out[4][0].track_id
    assert all(len(o) == 1 and o[0].track_id == tid for o in out[4:])  # held through the 1.03 s miss
    assert out[20][0].center == pytest.approx((200, 200), abs=2)
    # past max_lost the track is gone, and a new object gets a new id
    out2 = run(tr, [[]] * 70 + [[box(200, 200)]] * 2, t0=len(frames) * PERIOD)
    assert out2[69] == [] and out2[-1][0].track_id != tid


def test_unseen_time_counts_detector_results_that_missed_the_track_not_frames_between_them() -> None:
    tr = ObjectTracker()
    tr.update([box(200, 200), box(400, 200, label="book")], 0.0)
    seen = tr.update([box(200, 200), box(400, 200, label="book")], 0.1)
    assert [d.unseen_s for d in seen] == [0.0, 0.0]
    # between detector results nothing is missed yet: the prediction keeps both at 0
    assert [d.unseen_s for d in tr.predict(0.25)] == [0.0, 0.0]
    # the next results miss the book: it is reported, held, with the time since it was last matched
    tr.update([box(201, 200)], 0.3)
    assert [d.unseen_s for d in tr.predict(0.4)] == pytest.approx([0.0, 0.2])
    out = tr.update([box(202, 200)], 0.6)
    assert [(d.label, d.unseen_s) for d in out] == [("cup", 0.0), ("book", pytest.approx(0.5))]
    # matched again: back to 0
    out = tr.update([box(203, 200), box(400, 200, label="book")], 0.7)
    assert [d.unseen_s for d in out] == [0.0, 0.0]


def test_a_slow_detector_does_not_end_tracks_by_being_slow() -> None:
    # One detector result every 1.5 s (a loaded machine), the object missed by two of them: the
    # track lives on, since only min_misses (3) results in a row that miss it can end it.
    tr = ObjectTracker(TrackerConfig(max_lost=2.0, min_misses=3))
    times = [0.0, 0.03, 1.5, 3.0, 4.5]
    results = [[box(200, 200)], [box(200, 200)], [], [], [box(201, 200)]]
    out = [tr.update(d, t) for d, t in zip(results, times)]
    assert len({o.track_id for objs in out[1:] for o in objs}) == 1 and len(out[-1]) == 1
    # three misses in a row past max_lost do end it
    out = [tr.update([], t) for t in (6.0, 7.5, 9.0)]
    assert out[-1] == []


def test_nested_box_size_jumps_and_misclassified_frames_keep_one_id_and_label() -> None:
    tr = ObjectTracker()
    outer, inner = box(500, 500, 200, 400, "cell phone", 0.8), box(505, 520, 110, 270, "cell phone", 0.7)
    frames = []
    for i in range(60):
        frames.append([inner] if i % 3 == 0 else [outer])  # the better head flips: size jumps 2x
        if i % 7 == 0:
            frames[-1] = [box(500, 500, 200, 400, "train", 0.4)]  # the same box, misclassified
    out = run(tr, frames)
    ids = {d.track_id for o in out for d in o}
    labels = {d.label for o in out[2:] for d in o}
    assert len(ids) == 1 and labels == {"cell phone"}


def test_a_large_box_of_another_class_around_a_lost_track_does_not_take_it_over() -> None:
    """The Pupil Invisible clip's case: people on a monitor, a "tv" box around all of them. When
    the detector misses a person, the person's track must stay person-sized, not match the tv box
    (nested in it, another class) and grow towards the monitor's size."""
    tr = ObjectTracker()
    person = box(500, 500, 60, 150, "person", 0.8)
    tv = box(550, 400, 800, 600, "tv", 0.35)
    out = run(tr, [[person]] * 5 + [[tv]] * 10)
    held = [d for d in out[-1] if d.label == "person"]
    assert len(held) == 1
    assert held[0].width < 70 and held[0].height < 160  # held where it was, not grown into the tv's box
    assert held[0].unseen_s > 0.25  # and known to be unseen since the person's last box


def test_low_score_boxes_never_open_tracks() -> None:
    tr = ObjectTracker()
    out = run(tr, [[box(100, 100, score=0.3)]] * 10)
    assert all(o == [] for o in out) and tr.tracks == []


def test_overlapping_objects_of_different_classes_do_not_swap() -> None:
    tr = ObjectTracker()
    person = box(200, 200, 200, 300, "person")
    frames = [[person, box(200 + 4 * i, 250, 40, 50, "cup")] for i in range(20)]
    out = run(tr, frames)
    by_label: dict[str, set[int]] = {}
    for o in out:
        for d in o:
            by_label.setdefault(d.label, set()).add(d.track_id)  # type: ignore[arg-type]
    assert len(by_label["person"]) == 1 and len(by_label["cup"]) == 1
    assert by_label["person"] != by_label["cup"]


def test_predict_carries_boxes_between_detector_runs_and_timestamps_must_not_go_back() -> None:
    tr = ObjectTracker()
    run(tr, [[box(100 + 6 * i, 100)] for i in range(6)])
    before = tr.predict(6 * PERIOD)[0]
    assert before.center[0] > 100 + 6 * 5  # moved on with its velocity
    with pytest.raises(ValueError, match="backwards"):
        tr.update([], 0.0)
    with pytest.raises(ValueError, match="finite"):
        tr.update([], math.nan)


def test_bad_parameters() -> None:
    with pytest.raises(ValueError, match="min_hits"):
        TrackerConfig(min_hits=0)
    with pytest.raises(ValueError, match="min_misses"):
        TrackerConfig(min_misses=0)
    with pytest.raises(ValueError, match="high_score"):
        TrackerConfig(high_score=0)
    with pytest.raises(ValueError, match="max_lost"):
        TrackerConfig(max_lost=-1)
    with pytest.raises(ValueError, match="cover"):
        merge_duplicates([], cover=0)


def test_merge_duplicates_takes_the_union_of_nested_boxes_of_one_class() -> None:
    a = Detection(0, 0, 100, 100, "cup", 0.9)
    b = Detection(10, 10, 120, 90, "cup", 0.8)  # 8/9 of it inside a: the same object
    c = Detection(10, 10, 90, 90, "cat", 0.7)  # another class: kept
    d = Detection(200, 0, 300, 100, "cup", 0.5)  # elsewhere: kept
    merged = merge_duplicates([b, a, c, d])
    assert merged == [Detection(0, 0, 120, 100, "cup", 0.9), c, d]


def test_real_detector_boxes_on_the_neon_clip_give_one_phone_id(shared_data) -> None:
    """The real output of the default detector (YOLOv4-tiny) on the whole Neon clip, three times in a row (as a looped
    stream): the phone keeps one id, labelled "cell phone" throughout. (The detector also finds
    the hand holding it, as "person" in a third of the frames: kept out here, the live loop test
    runs without a class filter.)"""
    from gazeintent.adapters.detection.models import ModelUnavailableError, load_default_detector

    try:
        detector = load_default_detector(classes=["cell phone"])
    except ModelUnavailableError as e:
        pytest.skip(f"default detector not installed: {e}")
    cap = cv2.VideoCapture(str(shared_data / "neon_scene_phone_clip" / "raw" / "Neon Scene Camera v1 ps1.mp4"))
    results = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        results.append(detector.detect(frame))
    assert len(results) == 144
    tr = ObjectTracker()
    phone_ids, labels, frames_with_object = set(), set(), 0
    for loop in range(3):
        for i, dets in enumerate(results):
            objs = tr.update(merge_duplicates(dets), (loop * len(results) + i) * PERIOD)
            frames_with_object += bool(objs)
            for o in objs:
                phone_ids.add(o.track_id)
                labels.add(o.label)
    print(json.dumps({"phone_track_ids": sorted(phone_ids), "labels": sorted(labels),
                      "frames_with_an_object": frames_with_object, "frames": 3 * len(results)}))
    assert len(phone_ids) == 1 and labels == {"cell phone"}
    assert frames_with_object >= 3 * len(results) - 5  # held through every miss after the first hits


def test_real_detector_tracks_on_the_pi_clip_stay_person_sized(shared_data) -> None:
    """The default detector on the Pupil Invisible clip (every class, as the live loop keeps them,
    overlay masked): it reports the monitor as "tv", a box around the five people on it. No track
    named after a person may grow beyond twice the widest hand-drawn person box of its frame;
    before cross-class matches went by IoU alone, lost people's tracks took the tv box and grew
    to 150–470 px on people 45–100 px wide."""
    from gazeintent.adapters.detection.models import ModelUnavailableError, load_default_detector
    from gazeintent.apps import realdata
    from gazeintent.apps.evaluation_real import name_box

    try:
        detector = load_default_detector()
    except ModelUnavailableError as e:
        pytest.skip(f"default detector not installed: {e}")
    clip = realdata.load_clip(realdata.PI_CLIP, shared_data)
    tr = ObjectTracker()
    checked, tv_frames, worst = 0, 0, 0.0
    for f in range(clip.n_frames):
        dets = detector.detect(clip.masked_frame(f))
        tv_frames += any(d.label == "tv" for d in dets)
        widest = max(b.width for b in clip.boxes[f].values())
        for o in tr.update(merge_duplicates(dets), float(clip.frame_timestamps[f])):
            if o.label == "person" and name_box(o, clip.boxes[f]).startswith("person_"):
                checked += 1
                worst = max(worst, o.width / widest)
    clip.close()
    print(json.dumps({"frames_with_tv": tv_frames, "person_tracks_checked": checked, "worst_width_ratio": round(worst, 2)}))
    assert tv_frames >= 10  # the case this test is about is really in the data (23 of 58 frames)
    assert checked >= clip.n_frames
    assert worst <= 2.0
