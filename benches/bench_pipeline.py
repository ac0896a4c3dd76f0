"""Speed of ``GazeEMD.update`` vs the same pipeline in Python + OpenCV (``peer_pipeline.py``).

Scene: the built-in 1280×720 table with 5 objects of about 200×200 px. Two cases, median over
many calls, both measured in the same process, one after the other:

* ``update, boxes changed`` — every object's box moves (a new detector frame), so the saliency
  and hypothetic gaze of all 5 objects are recomputed, plus one new gaze sample;
* ``update, gaze only`` — boxes unchanged (``frame=None, detections=None``), one new gaze sample:
  the per-sample hot path.

Then GazeEMD's fast paths against its reference paths in the same run (``run_ab``, alternating
the two every few calls so that both see the same load): ``RadialEmd`` vs the per-object numpy
distances + ``emd_1d_batch`` (gaze only), and ``hypothetic_gaze_batch`` + ``seed_sequence_state``
vs ``saliency_vsf`` and ``sample_hypothetic_gaze`` box by box + numpy's SeedSequence (boxes
changed). Both give the same decisions bit for bit (tests/test_intent_fused.py).

Then the decision model (:class:`gazeintent.method.decision.DecisionModel`, which holds a GazeEMD)
against GazeEMD alone, in the same run, on the same scene with the Pupil Core 720p intrinsics
(lens distortion included): boxes changed with the saliency done in ``update`` (as above), boxes
changed with the saliency already done by ``prepare`` (what the live loop's worker does, so the
gaze thread only sees the rest), and gaze only. Its extra cost is the difference of the medians.
Twice: with the shipped evidence, which weighs the EMD 0 (the model then skips GazeEMD's saliency
and EMD and feeds its window only), and with the same evidence weighing the EMD (−0.5 per box
diagonal: what a refit that used the cue would cost).

Usage::

    python benches/bench_pipeline.py [--quick] [--model-only] [--ab-only]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import gazeintent  # noqa: E402
from gazeintent.apps.scene import table_scene  # noqa: E402
from gazeintent.method.intent import GazeEMD  # noqa: E402
from gazeintent.method.types import Detection, GazeSample  # noqa: E402

KERNELS = ("saliency_vsf", "sample_hypothetic_gaze", "signature", "emd", "emd_batch", "emd_1d_batch", "kl_divergence",
           "bhattacharyya")


def _boxes(shift: int) -> list[Detection]:
    # Five ~200×200 boxes; ``shift`` moves them all by whole pixels (forces recomputation).
    xs = [60, 300, 540, 780, 1020]
    return [Detection(x + shift, 260 + shift, x + 200 + shift, 460 + shift, "obj", track_id=i + 1) for i, x in enumerate(xs)]


def _median_us(fn, n: int) -> float:
    ts = []
    for i in range(n):
        t = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t)
    return statistics.median(ts) * 1e6


def run(quick: bool = False) -> list[dict]:
    """Measure both pipelines; returns one row per case with µs and the ratio."""
    from peer_pipeline import PeerPipeline

    img = table_scene().image
    n_changed = 30 if quick else 200
    n_gaze = 500 if quick else 5000
    rng = np.random.default_rng(0)
    pts = rng.uniform([60, 260], [1220, 460], size=(n_changed + n_gaze + 100, 2))
    rows = []
    from gazeintent.method.intent import DEFAULTS

    l, k, bw, th = DEFAULTS.l, DEFAULTS.k, DEFAULTS.bin_width, DEFAULTS.threshold
    for name, make in (("gazeintent", lambda: GazeEMD()),
                       ("peer (cv2.saliency + cv2.EMD)", lambda: PeerPipeline(l=l, k=k, bin_width=bw, threshold=th))):
        clf = make()
        t_counter = [0.0]

        def sample(i: int) -> list[GazeSample]:
            t_counter[0] += 0.005
            return [GazeSample(t_counter[0], float(pts[i, 0]), float(pts[i, 1]))]

        boxes = [_boxes(s % 3) for s in range(3)]
        for i in range(40):  # fill the window
            clf.update(img, boxes[0], sample(i))
        changed = _median_us(lambda i: clf.update(img, boxes[(i + 1) % 3], sample(i)), n_changed)
        clf.update(img, boxes[0], sample(0))
        gaze_only = _median_us(lambda i: clf.update(None, None, sample(i)), n_gaze)
        rows.append({"impl": name, "update_boxes_changed_us": changed, "update_gaze_only_us": gaze_only})
    ours, peer = rows
    # Where the boxes-changed time goes: the two Rust kernels alone on the same 5 patches.
    patches = [img[int(d.y0):int(d.y1), int(d.x0):int(d.x1)] for d in _boxes(0)]
    sal = [gazeintent.saliency_vsf(p) for p in patches]
    t_sal = _median_us(lambda i: [gazeintent.saliency_vsf(p) for p in patches], n_changed)
    t_smp = _median_us(lambda i: [gazeintent.sample_hypothetic_gaze(s, l, k, i) for s in sal], n_changed)
    print(f"  of which: saliency_vsf ×5 {t_sal:.0f} µs, sample_hypothetic_gaze(l={l}) ×5 {t_smp:.0f} µs")
    ours["saliency_x5_us"], ours["sampling_x5_us"] = t_sal, t_smp
    out = [
        {"case": "update, 5 boxes changed (saliency included)", "gazeintent_us": ours["update_boxes_changed_us"],
         "peer_us": peer["update_boxes_changed_us"], "speedup": peer["update_boxes_changed_us"] / ours["update_boxes_changed_us"],
         "target_us": 2000.0},
        {"case": "update, gaze only (boxes unchanged)", "gazeintent_us": ours["update_gaze_only_us"],
         "peer_us": peer["update_gaze_only_us"], "speedup": peer["update_gaze_only_us"] / ours["update_gaze_only_us"],
         "target_us": 50.0},
    ]
    out[0].update({k2: v for k2, v in ours.items() if k2.endswith("x5_us")})
    for r in out:
        r["kernels"] = "rust"
        print(f"{r['case']:<48} gazeintent {r['gazeintent_us']:9.1f} µs   peer {r['peer_us']:9.1f} µs   "
              f"speed-up ×{r['speedup']:.1f}   (target ≤ {r['target_us']:.0f} µs)")
    return out


def run_ab(quick: bool = False) -> list[dict]:
    """GazeEMD's fast paths vs its reference paths, interleaved in one run (see the module
    docstring). Returns one row per case with both medians (µs) and the speed-up."""
    import contextlib

    import gazeintent.method.hypothesis as hyp_mod

    @contextlib.contextmanager
    def reference() -> Iterator[None]:
        # Classifiers built inside use the per-object numpy distances, hypotheses come box by
        # box from the two kernels, and seeds from numpy's SeedSequence.
        hyp_mod.FUSED = False
        try:
            yield
        finally:
            hyp_mod.FUSED = True

    img = table_scene().image
    rng = np.random.default_rng(2)
    pts = rng.uniform([60, 260], [1220, 460], size=(20000, 2))
    boxes = [_boxes(s % 3) for s in range(3)]
    n_changed = 40 if quick else 300
    n_gaze = 1000 if quick else 10000
    t = [0.0]

    def sample(i: int) -> list[GazeSample]:
        t[0] += 0.005
        return [GazeSample(t[0], float(pts[i % len(pts), 0]), float(pts[i % len(pts), 1]))]

    fast = GazeEMD()
    with reference():
        ref = GazeEMD()  # built without the fused kernel
    for clf in (fast, ref):
        for i in range(40):
            clf.update(img, boxes[0], sample(i))
    times: dict[tuple[str, str], list[float]] = {(c, w): [] for c in ("changed", "gaze") for w in ("fast", "ref")}
    for case, n, block in (("changed", n_changed, 5), ("gaze", n_gaze, 50)):
        for b in range(0, n, block):
            for which, clf in (("fast", fast), ("ref", ref)):
                ctx = reference() if which == "ref" else contextlib.nullcontext()
                with ctx:
                    for i in range(b, b + block):
                        if case == "changed":
                            args = (img, boxes[(i + 1) % 3], sample(i))
                        else:
                            args = (None, None, sample(i))
                        t0 = time.perf_counter()
                        clf.update(*args)
                        times[(case, which)].append(time.perf_counter() - t0)
    out = []
    for case, label in (("changed", "update, 5 boxes changed"), ("gaze", "update, gaze only")):
        f = statistics.median(times[(case, "fast")]) * 1e6
        r = statistics.median(times[(case, "ref")]) * 1e6
        out.append({"case": label, "fast_us": f, "reference_us": r, "speedup": r / f})
        print(f"A/B {label:<28} fast path {f:8.1f} µs   reference path {r:8.1f} µs   ×{r / f:.2f}")
    return out


def run_model(quick: bool = False) -> list[dict]:
    """The decision model vs GazeEMD alone (see module docstring); µs medians and the model's
    extra cost. Targets: ≤ 50 µs per gaze sample, ≤ 2 ms per frame with 5 changed boxes."""
    from dataclasses import replace

    from gazeintent.method.camera import PUPIL_CORE_WORLD_1280x720
    from gazeintent.method.decision import DEFAULT_EVIDENCE, DecisionModel
    from gazeintent.method.types import Frame

    img = table_scene().image
    n_changed = 30 if quick else 200
    n_gaze = 500 if quick else 5000
    rng = np.random.default_rng(1)
    pts = rng.uniform([60, 260], [1220, 460], size=(n_changed + n_gaze + 100, 2))
    boxes = [_boxes(s % 3) for s in range(3)]
    res: dict[str, dict[str, float]] = {}
    cam = PUPIL_CORE_WORLD_1280x720
    weighed = replace(DEFAULT_EVIDENCE, weights=DEFAULT_EVIDENCE.weights[:-1] + (-0.5,))
    makers = (("gazeemd", lambda: GazeEMD()), ("model", lambda: DecisionModel(cam)),
              ("model_emd", lambda: DecisionModel(cam, evidence=weighed)))
    for name, make in makers:
        clf = make()
        t = [0.0]

        def sample(i: int) -> list[GazeSample]:
            t[0] += 0.005
            return [GazeSample(t[0], float(pts[i, 0]), float(pts[i, 1]))]

        for i in range(40):
            clf.update(img, boxes[0], sample(i))
        frame = Frame(0.0, 0, img)
        changed = _median_us(lambda i: clf.update(img, boxes[(i + 1) % 3], sample(i)), n_changed)

        # Saliency done ahead by prepare() (the worker), then only the update is timed.
        def prepared(i: int, clf=clf) -> None:
            clf.update(frame, boxes[(i + 1) % 3], sample(i))

        ts = []
        for i in range(n_changed):
            clf.prepare(frame, boxes[(i + 1) % 3])
            t0 = time.perf_counter()
            prepared(i)
            ts.append(time.perf_counter() - t0)
        changed_prepared = statistics.median(ts) * 1e6
        clf.update(img, boxes[0], sample(0))
        gaze_only = _median_us(lambda i: clf.update(None, None, sample(i)), n_gaze)
        # The model recomputes the EMD every other sample at 200 Hz: the median of single calls
        # hides that; the median of two consecutive calls (halved) does not, and unlike a mean
        # it is not thrown by the other processes on this shared machine.
        gaze_mean = _median_us(lambda i: (clf.update(None, None, sample(2 * i)), clf.update(None, None, sample(2 * i + 1))),
                               n_gaze // 2) / 2
        res[name] = {"boxes_changed_us": changed, "boxes_changed_prepared_us": changed_prepared, "gaze_only_us": gaze_only,
                     "gaze_only_mean_us": gaze_mean}
    out = []
    for case, key, target in (("5 boxes changed, saliency in update", "boxes_changed_us", 2000.0),
                              ("5 boxes changed, saliency prepared", "boxes_changed_prepared_us", 2000.0),
                              ("gaze only (median)", "gaze_only_us", 50.0),
                              ("gaze only (pairs of calls, per call)", "gaze_only_mean_us", 50.0)):
        g, m, me = res["gazeemd"][key], res["model"][key], res["model_emd"][key]
        out.append({"case": case, "gazeemd_us": g, "model_us": m, "model_extra_us": m - g, "ratio": m / g,
                    "model_emd_weighed_us": me, "ratio_emd_weighed": me / g, "target_us": target})
        print(f"model vs GazeEMD, {case:<36} GazeEMD {g:8.1f} µs   model {m:8.1f} µs (×{m / g:.2f})   "
              f"model weighing the EMD {me:8.1f} µs (×{me / g:.2f})   (target ≤ {target:.0f} µs)")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--model-only", action="store_true", help="only the decision model vs GazeEMD")
    ap.add_argument("--ab-only", action="store_true", help="only GazeEMD's fast paths vs its reference paths")
    a = ap.parse_args()
    if a.ab_only:
        run_ab(a.quick)
        raise SystemExit(0)
    if not a.model_only:
        run(a.quick)
        run_ab(a.quick)
    run_model(a.quick)
