"""GazeEMD's fast paths give exactly the reference results.

The fast paths: ``RadialEmd`` (all objects' radial EMDs per gaze sample in one Rust call),
``hypothetic_gaze_batch`` (saliency + sampling of all changed boxes of a frame in one call) and
``seed_sequence_state`` (numpy's SeedSequence words). The references: the per-object numpy
computation of ``GazeEMD._distances``, ``compute_hypothesis`` box by box, and numpy's
``SeedSequence``. Equality is bit for bit (floats compared by their hex form), on random
inputs and on simulated runs.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import numpy as np
import pytest

import gazeintent
from gazeintent.apps.scene import table_scene
from gazeintent.apps.simulate import make_participant, observing_script, simulate
from gazeintent.method import hypothesis
from gazeintent.method.decision import DecisionModel
from gazeintent.method.hypothesis import Hypothesis, HypothesisCache, compute_hypotheses, compute_hypothesis
from gazeintent.method.intent import GazeEMD
from gazeintent.method.pipeline import TrackedFrame
from gazeintent.method.types import Detection, EyeEvent, GazeSample


@contextlib.contextmanager
def reference_paths(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Inside: classifiers built here use the numpy per-object distances, hypotheses come box
    by box from the two kernels, and seeds from numpy's SeedSequence."""
    with monkeypatch.context() as m:
        m.setattr(hypothesis, "FUSED", False)
        yield


def _hex(d: dict[int, float]) -> dict[int, str]:
    return {k: float(v).hex() for k, v in d.items()}


def _random_hyps(rng: np.random.Generator, n: int, k: int) -> list[Hypothesis | None]:
    out: list[Hypothesis | None] = []
    for _ in range(n):
        if rng.random() < 0.15:
            out.append(None)
            continue
        x0, y0 = rng.uniform(0, 1100), rng.uniform(0, 600)
        w, h = rng.uniform(3, 300), rng.uniform(3, 300)
        offsets = rng.uniform(-0.5, 0.5, (k, 2)) * (w, h)
        out.append(Hypothesis(box=(x0, y0, x0 + w, y0 + h), center=(x0 + w / 2, y0 + h / 2), offsets=offsets,
                              radial=np.hypot(offsets[:, 0], offsets[:, 1]), diagonal=math.hypot(w, h)))
    return out


@pytest.mark.parametrize("normalize", [True, False])
def test_radial_kernel_equals_the_numpy_distances_on_random_input(normalize: bool) -> None:
    rng = np.random.default_rng(14)
    for trial in range(300):
        k = int(rng.integers(1, 60))
        bw = float(rng.uniform(0.01, 0.3)) if normalize else float(rng.uniform(0.5, 40.0))
        clf = GazeEMD(k=k, bin_width=bw, threshold=0.3, normalize=normalize)
        assert clf._fused is not None
        hyps = _random_hyps(rng, int(rng.integers(1, 9)), k)
        n = int(rng.integers(1, k + 1))
        pts = rng.uniform(-100, 1400, (n, 2))
        if trial % 3 == 0:  # gaze on or near the objects: many shared bins, ties
            h = next((h for h in hyps if h is not None), None)
            if h is not None:
                pts = np.asarray(h.center) + rng.normal(0, 5, (n, 2))
        clf.window.push([GazeSample(i * 0.005, float(x), float(y)) for i, (x, y) in enumerate(pts)])
        fast = clf._distance_list(hyps)
        ref = clf._distances(hyps).tolist()
        assert [float(v).hex() for v in fast] == [float(v).hex() for v in ref]


def test_radial_kernel_rejects_what_the_reference_rejects() -> None:
    R = gazeintent.RadialEmd
    with pytest.raises(ValueError):
        R(np.zeros((2, 2)), np.ones(3), np.zeros((2, 4)), 0.1)
    with pytest.raises(ValueError):
        R(np.zeros((1, 2)), np.zeros(1), np.zeros((1, 4)), 0.1)
    with pytest.raises(ValueError):
        R(np.zeros((1, 2)), np.ones(1), np.full((1, 4), np.nan), 0.1)
    r = R(np.zeros((1, 2)), np.ones(1), np.full((1, 4), 0.05), 0.1)
    assert len(r) == 1
    with pytest.raises(ValueError):
        r.distances(np.zeros((0, 2)))
    with pytest.raises(ValueError):
        r.distances(np.array([[np.inf, 0.0]]))


def test_batched_hypotheses_equal_box_by_box() -> None:
    rng = np.random.default_rng(3)
    base = table_scene().image.copy()
    base[100:200, 100:300] = 77  # a flat region
    for trial in range(25):
        if trial % 5 == 4:
            frame = np.ascontiguousarray(base[:, :, 0])  # grey
        elif trial % 5 == 3:
            frame = base[::-1]  # negative row stride: copied by the kernel
        elif trial % 5 == 2:
            frame = base[:, 7:]  # a crop view: rows read in place
        else:
            frame = base
        h, w = frame.shape[:2]
        dets = []
        for _ in range(int(rng.integers(1, 7))):
            x0, y0 = rng.uniform(-50, w), rng.uniform(-50, h)
            dets.append(Detection(x0, y0, x0 + rng.uniform(-5, 260), y0 + rng.uniform(-5, 260), "o"))
        if trial % 5 != 3:
            dets.append(Detection(120, 120, 260, 180, "flat"))  # inside the flat region
        dets.append(Detection(w + 5, 10, w + 50, 40, "outside"))
        seeds = [int(s) for s in rng.integers(0, 2**32, len(dets))]
        l, k = int(rng.integers(20, 3000)), int(rng.integers(1, 41))
        try:
            want = [compute_hypothesis(frame, d, l, k, s) for d, s in zip(dets, seeds)]
        except ValueError:  # a textured patch with fewer than k pixels: both raise
            with pytest.raises(ValueError):
                compute_hypotheses(frame, dets, l, k, seeds)
            continue
        got = compute_hypotheses(frame, dets, l, k, seeds)
        assert len(got) == len(want)
        for a, b in zip(got, want):
            assert (a is None) == (b is None)
            if a is None or b is None:
                continue
            assert (a.box, a.center, a.diagonal) == (b.box, b.center, b.diagonal)
            assert a.offsets.tobytes() == b.offsets.tobytes() and a.offsets.shape == b.offsets.shape
            assert a.radial.tobytes() == b.radial.tobytes()


def test_seed_words_equal_numpy() -> None:
    rng = np.random.default_rng(8)
    for _ in range(2000):
        entropy = [int(v) >> int(s) for v, s in zip(rng.integers(0, 2**63, 4), rng.integers(0, 63, 4))]
        entropy = entropy[: int(rng.integers(1, 5))] + [int(rng.integers(0, 2**32)) * 2**64]
        n = int(rng.integers(1, 9))
        assert gazeintent.seed_sequence_state(entropy, n) == np.random.SeedSequence(entropy).generate_state(n).tolist()
    cache = HypothesisCache(2000, 40, seed=12345)
    for tid, n in ((0, 0), (7, 3), (-1, 2), (2**40 + 5, 1)):
        want = int(np.random.SeedSequence([12345, tid & 0xFFFFFFFF, n]).generate_state(1)[0])
        assert cache._seed(tid, n) == want


def test_get_many_equals_get_in_order(monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    scene = table_scene()
    rng = np.random.default_rng(4)
    frames = []
    for step in range(12):
        dets = [Detection(d.x0 + rng.integers(-2, 3), d.y0, d.x1, d.y1 + rng.integers(-2, 3), d.label,
                          track_id=d.track_id) for d in scene.detections()]
        if step % 4 == 3:
            dets = dets[1:] + [Detection(-80, -80, -10, -10, "gone", track_id=99)]
        frames.append((scene.image if step % 3 else None, dets))

    def run(many: bool) -> tuple[list[list[str | None]], tuple[int, int], list[str]]:
        caplog.clear()
        cache = HypothesisCache(2000, 40, seed=5)
        out = []
        for frame, dets in frames:
            ids = [d.track_id for d in dets]
            hyps = cache.get_many(ids, dets, frame) if many else [cache.get(t, d, frame) for t, d in zip(ids, dets)]
            out.append([None if h is None else h.offsets.tobytes().hex() + repr(h.center) for h in hyps])
        return out, (cache.saliency_calls, cache.version), [r.getMessage() for r in caplog.records]

    with reference_paths(monkeypatch):
        ref = run(False)
    assert run(True) == ref


def _feed(clf, rec, n_items: int | None = None) -> list[tuple[object, dict[int, str]]]:
    """Feed a simulated recording the way the pipeline does (a frame with its boxes, then the
    samples until the next frame, in small groups) and collect every decision."""
    out = []
    frame, dets, events, batch = None, None, [], []
    for j, item in enumerate(rec.items()):
        if n_items is not None and j >= n_items:
            break
        if isinstance(item, TrackedFrame):
            frame, dets = item.frame, list(item.objects)
        elif isinstance(item, EyeEvent):
            events.append(item)
        else:
            batch.append(item)
            if len(batch) >= 1 + len(out) % 3:
                d = clf.update(frame, dets, batch, eye_events=events or None)
                out.append((d.target, _hex(d.distances)))
                frame, dets, events, batch = None, None, [], []
    return out


@pytest.fixture(scope="module")
def recording():
    return simulate(table_scene(), observing_script(2, np.random.default_rng(6), 6.0, 4.0), make_participant(3, 12.0))


@pytest.mark.parametrize("make", [lambda: GazeEMD(), lambda: GazeEMD(k=25, bin_width=0.08, normalize=True),
                                  lambda: GazeEMD(normalize=False, bin_width=6.0, threshold=40.0),
                                  lambda: DecisionModel(seed=2)],
                         ids=["gazeemd", "gazeemd-k25", "gazeemd-pixels", "decision-model"])
def test_simulated_run_decides_exactly_as_the_reference(monkeypatch: pytest.MonkeyPatch, recording, make) -> None:
    with reference_paths(monkeypatch):
        ref_clf = make()
        ref = _feed(ref_clf, recording)
    clf = make()
    got = _feed(clf, recording)
    assert getattr(clf, "emd", clf)._fused is not None and getattr(ref_clf, "emd", ref_clf)._fused is None
    assert len(got) == len(ref) > 500
    assert got == ref
    assert any(t is not None for t, _ in got) and any(t is None for t, _ in got)
