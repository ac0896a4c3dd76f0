"""gazeintent.method.pipeline: the one per-sample step every caller runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gazeintent.method.baselines import FixationClassifier, HitScanClassifier
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.gesture import GestureConfirmer
from gazeintent.method.intent import MEASURE_DEFAULTS, GazeEMD, GazeEMDConfig
from gazeintent.method.pipeline import Classifier, Confirmer, Pipeline, TrackedFrame
from gazeintent.method.types import Decision, Detection, EyeEvent, EyeEventKind, Frame, GazeSample

IMAGE = np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8)
CUP = Detection(40, 40, 140, 160, "cup", 0.9)
BOTTLE = Detection(200, 60, 280, 200, "bottle", 0.9)


def frame(t: float, i: int = 0) -> Frame:
    return Frame(t, i, IMAGE)


def gaze_at(det: Detection, t0: float, n: int, rate: float = 200.0, conf: float = 1.0) -> list[GazeSample]:
    cx, cy = det.center
    rng = np.random.default_rng(int(t0 * 1000))
    return [GazeSample(t0 + i / rate, cx + rng.normal(0, 6), cy + rng.normal(0, 6), conf) for i in range(n)]


def test_every_classifier_and_the_gesture_satisfy_the_protocols() -> None:
    cam = CameraIntrinsics(fx=500, fy=500, cx=160, cy=120, width=320, height=240)
    for clf in (GazeEMD(), GazeEMD(measure="kl"), FixationClassifier(cam), HitScanClassifier()):
        assert isinstance(clf, Classifier), clf
    assert isinstance(GestureConfirmer(), Confirmer)


def test_objects_take_effect_at_the_next_gaze_sample_and_decisions_name_them() -> None:
    pipe = Pipeline(HitScanClassifier(run_length=3), track=False)
    objs = (CUP.with_track(7), BOTTLE.with_track(9))
    step = pipe.feed(TrackedFrame(frame(0.0), objs))
    assert step.decision is None and pipe.objects == ()  # not yet: at the next sample
    steps = [pipe.feed(s) for s in gaze_at(CUP, 0.01, 5)]
    assert pipe.objects == objs
    assert [s.decision.target for s in steps] == [None, None, 7, 7, 7]  # type: ignore[union-attr]
    assert steps[-1].decision.label == "cup"  # type: ignore[union-attr]


def test_a_detector_in_the_pipeline_is_merged_and_tracked() -> None:
    # The detector reports the cup twice (nested boxes, as YOLOv3-tiny's two heads do).
    calls = []

    def detector(image: np.ndarray) -> list[Detection]:
        calls.append(image.shape)
        return [CUP, Detection(50, 50, 130, 150, "cup", 0.8), BOTTLE]

    pipe = Pipeline(GazeEMD(), detector=detector, detect_every=2)
    for i in range(6):
        pipe.feed(frame(i / 30, i))
        pipe.feed(GazeSample(i / 30 + 0.001, *CUP.center, 1.0))
    assert len(calls) == 3  # every 2nd frame; the tracker carries the boxes in between
    labels = sorted(d.label for d in pipe.objects)
    assert labels == ["bottle", "cup"] and len({d.track_id for d in pipe.objects}) == 2


def test_selections_carry_the_tracked_objects_label() -> None:
    pipe = Pipeline(GazeEMD(), GestureConfirmer(), track=False)
    pipe.feed(TrackedFrame(frame(0.0), (CUP.with_track(3), BOTTLE.with_track(4))))
    sels = []
    for s in gaze_at(BOTTLE, 0.0, 200):  # 1 s on the bottle
        sels += pipe.feed(s).selections
    for s in gaze_at(BOTTLE, 1.0, 110, conf=0.0):  # eyes closed 0.55 s
        sels += pipe.feed(s).selections
    for s in gaze_at(BOTTLE, 1.55, 40):  # open again
        sels += pipe.feed(s).selections
    assert [(s.track_id, s.label) for s in sels] == [(4, "bottle")]


def test_errors_raise_by_default_and_are_counted_in_a_live_pipeline() -> None:
    class Broken:
        method = "broken"

        def update(self, frame, detections, gaze, *, eye_events=None):  # type: ignore[no-untyped-def]
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        Pipeline(Broken()).feed(GazeSample(0.0, 1.0, 1.0))
    pipe = Pipeline(Broken(), errors="count")
    step = pipe.feed(GazeSample(0.0, 1.0, 1.0))
    assert step.decision is None and step.error is not None and "boom" in step.error
    assert pipe.counters.errors == {"classifier": 1}
    with pytest.raises(TypeError, match="GazeSample, EyeEvent, Frame or TrackedFrame"):
        pipe.feed("gaze")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="errors"):
        Pipeline(Broken(), errors="ignore")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="detect_every"):
        Pipeline(Broken(), detect_every=0)


def test_eye_events_reach_the_classifier_and_the_gesture() -> None:
    emd = GazeEMD()
    pipe = Pipeline(emd, GestureConfirmer(), track=False)
    pipe.feed(TrackedFrame(frame(0.0), (CUP.with_track(1),)))
    pipe.feed(EyeEvent(0.0, EyeEventKind.BLINK_ONSET))
    pipe.feed(GazeSample(0.01, *CUP.center, 1.0))  # inside the blink: not evidence
    assert emd.dropped["blink"] == 1


def test_nan_samples_do_not_stop_any_classifier() -> None:
    cam = CameraIntrinsics(fx=500, fy=500, cx=160, cy=120, width=320, height=240)
    for clf in (GazeEMD(), FixationClassifier(cam), HitScanClassifier()):
        pipe = Pipeline(clf, track=False)
        pipe.feed(TrackedFrame(frame(0.0), (CUP.with_track(1),)))
        step = pipe.feed(GazeSample(0.01, math.nan, math.nan, 1.0))
        assert step.decision is not None and step.decision.target is None, clf


@pytest.mark.parametrize("measure", ["emd", "kl", "bhattacharyya"])
def test_each_measure_uses_its_own_tuned_threshold_and_selects(measure: str) -> None:
    """GazeEMD(measure=...) — what run --measure and replay --measure build — takes that
    measure's tuned bin width and threshold; with EMD's threshold KL never selected anything.
    Checked on simulated interaction (the paper's second experiment, one participant)."""
    from gazeintent.apps.evaluation import match_selections, run_recording
    from gazeintent.apps.scene import table_scene
    from gazeintent.apps.simulate import interaction_script, make_participant, simulate

    clf = GazeEMD(measure=measure)  # type: ignore[arg-type]
    bw, th = MEASURE_DEFAULTS[(measure, "radial")]
    assert (clf.bin_width, clf.threshold) == (bw, th)
    scene = table_scene()
    script, _ = interaction_script([o.object_id for o in scene.objects], 4, np.random.default_rng(5))
    rec = simulate(scene, script, make_participant(55, duration_hint=16.0))
    res = run_recording(rec, {measure: clf}, confirmers={measure: GestureConfirmer()})
    table = match_selections(res[measure].selections, rec.closures)
    assert table["correct"] >= 2, table


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="normalize=False"):
        GazeEMDConfig.for_measure("emd", normalize=False)
    assert GazeEMDConfig.for_measure("emd", normalize=False, bin_width=8.0, threshold=37.0).threshold == 37.0
    with pytest.raises(ValueError, match="no tuned defaults"):
        GazeEMDConfig.for_measure("kl", "2d")
    with pytest.raises(TypeError, match="unknown"):
        GazeEMDConfig.for_measure("emd", colour="red")
    bhattacharyya = GazeEMD(config=GazeEMDConfig.for_measure("bhattacharyya"))
    assert bhattacharyya.threshold == MEASURE_DEFAULTS[("bhattacharyya", "radial")][1]


def test_decision_timestamps_follow_the_gaze_for_every_classifier() -> None:
    """The gesture needs decisions in time order; a frame detected late (live: the worker) must
    not stamp a decision earlier than the sample it is applied at."""
    cam = CameraIntrinsics(fx=500, fy=500, cx=160, cy=120, width=320, height=240)
    for clf in (GazeEMD(), FixationClassifier(cam), HitScanClassifier()):
        pipe = Pipeline(clf, track=False)
        pipe.feed(GazeSample(0.50, *CUP.center, 1.0))
        pipe.feed(TrackedFrame(frame(0.40), (CUP.with_track(1),)))  # an older frame's boxes
        d: Decision | None = pipe.feed(GazeSample(0.505, *CUP.center, 1.0)).decision
        assert d is not None and d.timestamp == 0.505, clf
