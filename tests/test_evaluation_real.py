"""The real-data evaluation (gazeintent.apps.evaluation_real): structure, the object mapping, the
detector path and the CLI wiring. Tests that need ../shared/data skip without it."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

from gazeintent.apps import evaluation_real as er
from gazeintent.apps import realdata
from gazeintent.apps.realdata import NOTHING
from gazeintent.method import classifiers
from gazeintent.method.types import Decision, Detection, EyeEvent, Frame, GazeSample


class FirstObject:
    """A stand-in for a classifier registered later: always the object with the lowest id."""

    method = "first-object"

    def __init__(self) -> None:
        self.objects: list[Detection] = []

    def update(self, frame: Frame | None, detections: Sequence[Detection] | None, gaze: Sequence[GazeSample],
               *, eye_events: Sequence[EyeEvent] | None = None) -> Decision:
        if detections is not None:
            self.objects = list(detections)
        ids = sorted(d.track_id for d in self.objects if d.track_id is not None)
        return Decision(gaze[-1].timestamp, ids[0] if ids else None, {}, self.method)


@pytest.fixture
def registered(monkeypatch: pytest.MonkeyPatch) -> str:
    """Register FirstObject for this test only (the registry is module state)."""
    monkeypatch.setitem(classifiers._REGISTRY, "first-object", lambda camera, seed: FirstObject())
    monkeypatch.setattr(classifiers, "METHODS", (*classifiers.METHODS, "first-object"))
    return "first-object"


def _clip(shared_data: Path, name: str) -> realdata.RealClip:
    if not (shared_data / name).is_dir():
        pytest.skip(f"{name} not in ../shared/data")
    return realdata.load_clip(name, shared_data)


# ------------------------------------------------------------------ without data
def test_offset_conditions() -> None:
    offs = er.offset_conditions()
    assert len(offs) == 17 and offs[0].radius == 0 and offs[0].name == "0"
    assert sorted({round(o.radius, 9) for o in offs}) == [0, 2.5, 5.0]
    assert len({o.name for o in offs}) == 17
    assert offs[1].name == "2.5@0" and offs[3].name == "2.5@90"  # right, then down


def test_method_names_follow_the_registry(registered: str) -> None:
    names = er.method_names()
    assert names[: len(classifiers.METHODS)] == list(classifiers.METHODS)
    assert registered in names and names[-1] == er.OFFLINE_FIXATION


def test_name_box_by_iou() -> None:
    hand = {"a": Detection(0, 0, 10, 10, "person", track_id=1), "b": Detection(20, 0, 30, 10, "person", track_id=2)}
    assert er.name_box(None, hand) == NOTHING
    assert er.name_box(Detection(19, 1, 29, 11, "person", track_id=9), hand) == "b"  # the id does not matter
    assert er.name_box(Detection(1, 0, 11, 10, "person", track_id=2), hand) == "a"
    assert er.name_box(Detection(100, 100, 110, 110, "person"), hand) == er.OTHER
    assert er.name_box(Detection(0, 0, 10, 10, "person"), {}) == er.OTHER
    # the right place under the wrong label: the robot would receive "cup", not the person
    assert er.name_box(Detection(0, 0, 10, 10, "cup", track_id=1), hand) == er.OTHER


def test_cached_detector_runs_once_per_frame() -> None:
    calls: list[int] = []

    def detect(image: np.ndarray) -> list[Detection]:
        calls.append(int(image[0, 0, 0]))
        return [Detection(0, 0, 5, 5, "person"), Detection(0, 0, 5, 5, "cup")]

    cd = er.CachedDetector(detect, classes=["person"])
    img = np.zeros((4, 4, 3), np.uint8)
    for f in range(3):
        cd.select(f)
        for _ in range(5):  # five conditions ask for the same frame
            assert [d.label for d in cd(img)] == ["person"]
    assert calls == [0, 0, 0] and cd.runs == 3
    with pytest.raises(RuntimeError):
        er.CachedDetector(detect)(img)


def test_skips_cleanly_without_data(tmp_path: Path) -> None:
    r = er.evaluate(tmp_path, data_dir=tmp_path / "absent", progress=False)
    assert set(r) == {"skipped"} and "absent" in r["skipped"]
    assert "skipped" in er.results_markdown(r)


def test_summarise_worst_and_mean() -> None:
    per = {"0": {"accuracy": 1.0, "flips_per_s": 0.0}, "a": {"accuracy": 0.5, "flips_per_s": 2.0},
           "b": {"accuracy": 0.7, "flips_per_s": math.nan}}
    s = er.summarise(per)
    assert s["no_offset"]["accuracy"] == 1.0 and s["n_offsets"] == 2
    assert s["worst"]["accuracy"] == 0.5 and s["mean"]["accuracy"] == pytest.approx(0.6)
    assert s["worst"]["flips_per_s"] == 2.0 and s["mean"]["flips_per_s"] == 2.0  # NaN left out


# ------------------------------------------------------------------ on the real clips
def test_quick_real_run_through_the_cli(shared_data: Path, tmp_path: Path, registered: str) -> None:
    """``gazeintent eval --real-only --quick``: hand boxes, three offsets, every method
    (including one registered after import); the in-box rule follows the labels by construction."""
    from gazeintent.apps.evaluation import add_arguments, main

    for name in realdata.CLIPS:
        _clip(shared_data, name)
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert main(parser.parse_args(["--out", str(tmp_path), "--real-only", "--quick", "--no-progress"])) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    real = res["real"]
    assert "observing" not in res
    assert real["methods"] == [*classifiers.METHODS, er.OFFLINE_FIXATION] and registered in real["methods"]
    assert real["offsets"][0] == "0" and len(real["offsets"]) == 3
    for name in realdata.CLIPS:
        e = real["clips"][name]
        assert e["failed"] == {}
        assert set(e["results"]) == {"hand"} and set(e["results"]["hand"]) == set(real["methods"])
        for s in e["results"]["hand"].values():
            assert set(s["offsets"]) == set(real["offsets"]) and s["n_offsets"] == 2
            for sc in s["offsets"].values():
                assert 0.0 <= sc["accuracy"] <= 1.0 and sc["looks"] > 0 and 0 <= sc["looks_missed"] <= sc["looks"]
                assert sc["flips_per_s"] >= 0 and 0 <= sc["time_to_correct_s"]
                assert 0 <= sc["wrong_object"] <= 1 - sc["accuracy"] + 1e-12  # a subset of the errors
        # every decision names an object in force, so none beats the oracle; the hand boxes hold
        # every labelled object, so their oracle is perfect
        ceiling = e["ceiling"]["hand"]
        assert ceiling["accuracy"] == 1.0 and ceiling["kappa"] == pytest.approx(1.0)
        for s in e["results"]["hand"].values():
            assert all(sc["accuracy"] <= ceiling["accuracy"] + 1e-12 for sc in s["offsets"].values())
        inbox = e["results"]["hand"]["inbox"]
        assert inbox["no_offset"]["kappa"] > 0.9 and inbox["no_offset"]["accuracy"] > 0.95
        # 5° off (the quick run's last offset) the in-box rule loses samples
        assert inbox["offsets"][real["offsets"][-1]]["accuracy"] < inbox["no_offset"]["accuracy"]
        assert (tmp_path / e["timeline"]).stat().st_size > 10_000
    pi = real["clips"][realdata.PI_CLIP]
    # the overlay is painted out for every condition and scored once as recorded; methods that
    # ignore the image cannot change
    assert set(pi["unmasked"]["hand"]) == set(real["methods"])
    for m in ("inbox", "hitscan", "fixation", er.OFFLINE_FIXATION, registered):
        assert pi["unmasked"]["hand"][m] == pi["results"]["hand"][m]["no_offset"]
    assert "unmasked" not in real["clips"][realdata.NEON_CLIP]
    md = (tmp_path / "results.md").read_text()
    assert "| hand | inbox |" in md and "burned-in gaze overlay" in md and "| hand | *oracle (ceiling)* |" in md


def test_wrong_object_mapping_is_caught(shared_data: Path) -> None:
    """Swapping the names of two people's hand boxes must make the in-box decisions disagree
    with the labels: the mapping goes through the boxes, not through ids or order."""
    clip = _clip(shared_data, realdata.PI_CLIP)
    cond = er.Condition("hand", "inbox", er.Offset(0.0, 0.0), masked=False)  # in-box ignores the image
    run = er.run_clip(clip, [cond], progress=False)
    right = er.name_decisions(run.decided[cond], clip)
    swap = {"person_4": "person_5", "person_5": "person_4"}
    swapped = [{swap.get(k, k): v for k, v in per.items()} for per in clip.boxes]
    wrong = er.name_decisions(run.decided[cond], clip, swapped)
    k_right = realdata.cohen_kappa(clip.labels, right)
    k_wrong = realdata.cohen_kappa(clip.labels, wrong)
    assert k_right > 0.9
    assert k_wrong < 0.3 and k_right - k_wrong > 0.6


def test_detector_path_tracks_and_maps_by_iou(shared_data: Path) -> None:
    """Detector conditions: boxes without ids, in shuffled order, jittered, through the merge and
    a tracker per condition; the IoU mapping gives them back their names. A stand-in detector
    (the hand boxes of the frame it is called for) keeps this test independent of the model."""
    clip = _clip(shared_data, realdata.PI_CLIP)
    rng = np.random.default_rng(3)
    seen: list[int] = []

    def detect(image: np.ndarray) -> list[Detection]:
        f = len(seen)
        seen.append(f)
        out = [Detection(d.x0 + rng.normal(0, 1), d.y0 + rng.normal(0, 1), d.x1 + rng.normal(0, 1), d.y1 + rng.normal(0, 1),
                         d.label, 0.9, d.class_id) for d in clip.boxes[f].values()]
        out.append(Detection(0, 0, 50, 50, "cup", 0.9, 41))  # not labelled, kept, never looked at
        rng.shuffle(out)  # type: ignore[arg-type]
        return out

    # unmasked frames: neither the stand-in detector nor the in-box rules look at the image
    conds = [er.Condition("detector", m, er.Offset(0.0, 0.0), masked=False) for m in ("inbox", "hitscan")]
    run = er.run_clip(clip, conds, detect, progress=False)
    assert run.detector_runs == clip.n_frames == len(seen)  # once per frame for both conditions
    names = er.name_decisions(run.decided[conds[0]], clip)
    assert er.OTHER not in names
    assert realdata.cohen_kappa(clip.labels, names) > 0.9


def test_detector_keeps_every_class_and_names_by_label(shared_data: Path) -> None:
    """As in the live loop, every class the detector reports reaches the classifiers, and a
    decision is only right if it carries the looked-at object's class: a stand-in detector that
    calls person_4 "tv" makes in-box decide that box, which the evaluation must count wrong."""
    clip = _clip(shared_data, realdata.PI_CLIP)

    def detect_as(relabel: dict[str, str]) -> Callable[[np.ndarray], list[Detection]]:
        seen = [0]

        def detect(image: np.ndarray) -> list[Detection]:
            f = seen[0]
            seen[0] += 1
            return [Detection(d.x0, d.y0, d.x1, d.y1, relabel.get(k, d.label), 0.9, d.class_id)
                    for k, d in clip.boxes[f].items()]
        return detect

    cond = er.Condition("detector", "inbox", er.Offset(0.0, 0.0), masked=False)
    kappa = {}
    for case, relabel in (("true", {}), ("tv", {"person_4": "tv"})):
        run = er.run_clip(clip, [cond], detect_as(relabel), progress=False)
        names = er.name_decisions(run.decided[cond], clip)
        kappa[case] = realdata.cohen_kappa(clip.labels, names)
        if case == "tv":
            looked = [n for n, lab in zip(names, clip.labels) if lab == "person_4"]
            assert looked.count(er.OTHER) > 0.8 * len(looked)  # decided, kept, and named wrong
    assert kappa["true"] > 0.9 and kappa["tv"] < 0.5
