"""Fit and measure the decision model (gazeintent.method.decision) on the real clips and the simulator.

Stage 1 (slow, cached in ``--cache``): every data set is run once through the pipeline
(:class:`gazeintent.method.pipeline.Pipeline`) with, in lockstep on the same items, the decision model
(recording its :class:`~gazeintent.method.decision.TraceStep` per sample), GazeEMD, HitScan and
in-box; the GazeEMDs share one hypothesis cache so saliency is computed once per box.

* real clips (``gazeintent.apps.realdata``): Neon phone clip and the Pupil Invisible monitor clip
  (its burned-in overlay masked, :meth:`RealClip.masked_frame`), with the hand boxes and with the
  boxes of a detector (``--detector-model``; default YOLOv3-tiny, the boxes the shipped defaults
  were fitted on, although ``run``'s default detector is now YOLOv4-tiny) tracked by the
  pipeline's tracker (``load_default_detector`` through
  the real-data evaluation's :class:`~gazeintent.apps.evaluation_real.CachedDetector` with the class
  filter :func:`~gazeintent.apps.evaluation_real.detector_classes` — the labelled objects' classes,
  the protocol of the shipped fit; the evaluation itself keeps every class), each under 17 calibration
  conditions: no offset, and 2.5° and 5° in 8 directions (:func:`gazeintent.apps.realdata.offset_gaze`);
* simulator (``gazeintent.apps.evaluation``): Observing Objects recordings of the tuning participants
  (base seed 101, 2 participants × 4 objects) and the evaluation participants (base seed 0,
  ``EvalConfig()``: 9 × 4).

Stage 2 (fast): the evidence (logistic regression) and the temporal parameters are fitted on
one part of the data by replaying the recorded traces (:func:`gazeintent.method.decision.replay`) and
scored on the other part:

* fold A: fit on the Neon clip (all conditions, both box sources) + simulator tuning seeds;
  report on the PI clip + simulator evaluation seeds;
* fold B: fit on the PI clip + simulator tuning seeds; report on the Neon clip + evaluation seeds;
* shipped defaults: fit on both clips + tuning seeds (in-sample on the clips: not a result).

Real-clip scoring: a prediction names a tracked object, and the object is named exactly as
``gazeintent eval --real-only`` names it (:func:`gazeintent.apps.evaluation_real.name_box`): the hand
box of that frame it overlaps most if IoU ≥ ``evaluation_real.MIN_IOU`` (a hand box names
itself), else "other" (wrong against every label). Kappa, accuracy over
labelled samples (:func:`gazeintent.apps.realdata.cohen_kappa`), flips per second during steady looks
(:func:`gazeintent.apps.realdata.flips_per_second`).

Usage::

    PYTHONPATH=python python3 benches/fit_decision.py [--quick] [--cache /tmp/decision_traces.pkl]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import pickle
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gazeintent.adapters.detection.models import MODELS
from gazeintent.apps import realdata
from gazeintent.apps.evaluation_real import CachedDetector, ceiling_names, detector_classes, name_box
from gazeintent.method.classifiers import make_classifier
from gazeintent.method.decision import (
    DEFAULT_EVIDENCE,
    DEFAULT_PARAMS,
    DecisionModel,
    DecisionParams,
    Evidence,
    GazeFilter,
    TraceStep,
    fit_evidence,
    replay,
)
from gazeintent.method.hypothesis import HypothesisCache
from gazeintent.method.intent import GazeEMD
from gazeintent.method.pipeline import Pipeline, TrackedFrame
from gazeintent.method.types import Detection, Frame

BASELINES = ("emd", "hitscan", "inbox")
DIRECTIONS = [(math.cos(a), math.sin(a)) for a in np.arange(8) * math.pi / 4]
CONDITIONS: list[tuple[float, float]] = [(0.0, 0.0)] + [
    (round(r * c, 6), round(r * s, 6)) for r in (2.5, 5.0) for c, s in DIRECTIONS
]


@dataclass
class Run:
    """One data set × condition: per-sample truth (object name / "none" / None), times, the
    baselines' predictions as names, the model's trace and the id → name map per sample."""

    kind: str  # "real" or "sim"
    name: str
    truth: list[str | None]
    times: np.ndarray
    preds: dict[str, list[str | None]]
    trace: list[TraceStep]
    names: list[dict[int, str]]
    meta: dict[str, Any] = field(default_factory=dict)


def _names(objects: tuple[Detection, ...], hand: dict[str, Detection]) -> dict[int, str]:
    """Track id → labelled object, through the real-data evaluation's one mapping
    (:func:`gazeintent.apps.evaluation_real.name_box`: the hand box of the frame with the highest IoU
    ≥ ``MIN_IOU``, else "other"; a hand box names itself)."""
    out: dict[int, str] = {}
    for d in objects:
        assert d.track_id is not None
        out[d.track_id] = name_box(d, hand)
    return out


# The detector whose boxes the shipped defaults were fitted on (run's default is YOLOv4-tiny since
# 2026-12-22; refits on its boxes were tried and not adopted, docs/evaluation.md).
FIT_DETECTOR = "yolov3-tiny"
# ... and the detector classes they kept: the labelled objects' only (evaluation_real.detector_classes).
FIT_CLASSES = "labelled"


def real_runs(clip_name: str, source: str, conditions: list[tuple[float, float]],
              detector_model: str = FIT_DETECTOR, classes: str = FIT_CLASSES) -> list[Run]:
    """The clip under every condition with ``source`` boxes ("hand" or "detector"); ``classes``:
    the detector classes kept, "labelled" (the labelled objects' classes) or "all"."""
    clip = realdata.load_clip(clip_name)
    cam = clip.camera
    detector = None
    if source == "detector":
        from gazeintent.adapters.detection.models import load_default_detector

        # The real-data evaluation's detector cache (one run per clip frame). "labelled" is the
        # protocol the shipped defaults were fitted under; ``gazeintent eval`` keeps every class
        # since 2026-12-22 (the live loop's input), which "all" reproduces.
        keep = detector_classes(clip) if classes == "labelled" else None
        detector = CachedDetector(load_default_detector(model=detector_model), keep)
    # Objects per frame, tracked once (deterministic, independent of the gaze): the detector
    # through the pipeline's duplicate merge and tracker, as evaluation_real.run_clip does.
    tracker_pipe = Pipeline(make_classifier("inbox"), detector=detector)
    hcache = HypothesisCache(2000, 40, seed=0)
    setups = []
    for dx, dy in conditions:
        samples = realdata.offset_gaze(clip.samples, dx, dy, cam) if (dx or dy) else list(clip.samples)
        model = DecisionModel(cam, emd=GazeEMD(seed=0, cache=hcache))
        model.record = []
        pipes = {"model": Pipeline(model, track=False)}
        pipes["emd"] = Pipeline(GazeEMD(seed=0, cache=hcache), track=False)
        pipes["hitscan"] = Pipeline(make_classifier("hitscan"), track=False)
        pipes["inbox"] = Pipeline(make_classifier("inbox"), track=False)
        setups.append((samples, model, pipes))
    n = len(clip.samples)
    preds = [{m: [None] * n for m in BASELINES} for _ in conditions]
    names_per = [[{} for _ in range(n)] for _ in conditions]
    by_frame: dict[int, list[int]] = {}
    for i, f in enumerate(clip.sample_frame):
        by_frame.setdefault(int(f), []).append(i)
    # Every frame goes in, also those without gaze samples (the tracker must see them), and each
    # frame's samples after it: the order of evaluation_real.run_clip.
    for f in range(clip.n_frames):
        frame = Frame(float(clip.frame_timestamps[f]), f, clip.masked_frame(f))
        if detector is None:
            tf = TrackedFrame(frame, tuple(clip.boxes[f].values()))
        else:
            detector.select(f)
            tf = tracker_pipe.track(frame)
        for _, _, pipes in setups:
            for p in pipes.values():
                p.feed(tf)
        nm = _names(tf.objects, clip.boxes[f])
        for i in by_frame.get(f, ()):
            for c, (samples, _model, pipes) in enumerate(setups):
                names_per[c][i] = nm
                for m, p in pipes.items():
                    d = p.feed(samples[i]).decision
                    if m in preds[c]:
                        preds[c][m][i] = None if d is None or d.target is None else nm.get(d.target, "?")
    out = []
    for c, (dx, dy) in enumerate(conditions):
        out.append(Run("real", f"{clip_name}/{source}/{dx:+.2f},{dy:+.2f}", list(clip.labels), clip.times,
                       preds[c], setups[c][1].record or [], names_per[c],
                       {"clip": clip_name, "boxes": source, "offset": (dx, dy)}))
    clip.close()
    return out


def sim_runs(base_seed: int, participants: int, quick: bool) -> list[Run]:
    """Observing Objects recordings of one seed set: truth "obj" on object 1, else "none"."""
    from gazeintent.apps.evaluation import (
        EvalConfig,
        observing_recordings,
        participant_seed,
        run_recording,
    )
    from gazeintent.apps.simulate import camera

    cfg = EvalConfig.quick(base_seed) if quick else EvalConfig(participants=participants, seed=base_seed)
    out = []
    for p, name, rec in observing_recordings(cfg, base_seed):
        seed = participant_seed(base_seed, p)
        hc = HypothesisCache(2000, 40, seed=seed)
        model = DecisionModel(camera(), emd=GazeEMD(seed=seed, cache=hc))
        model.record = []
        clfs = {"model": model, "emd": GazeEMD(seed=seed, cache=hc), "hitscan": make_classifier("hitscan"),
                "inbox": make_classifier("inbox")}
        res = run_recording(rec, clfs, focus_id=1)  # type: ignore[arg-type]
        truth: list[str | None] = [None if b else ("obj" if lab == 1 else "none") for lab, b in zip(rec.label, rec.blink)]
        preds = {m: [("obj" if v == 1 else None) for v in res[m].pred] for m in BASELINES}
        out.append(Run("sim", f"sim{base_seed}/p{p}/{name}", truth, rec.t, preds, model.record or [],
                       [{1: "obj"}] * len(rec), {"seed": base_seed}))
    return out


# ------------------------------------------------------------------------------- scoring
def model_pred(run: Run, params: DecisionParams, ev: Evidence) -> list[str | None]:
    """The model's decisions on a run as names."""
    ids = replay(run.trace, params, ev)
    return [None if k is None else run.names[i].get(k, "?") for i, k in enumerate(ids)]


def oracle_pred(run: Run) -> list[str | None]:
    """The best any decision among the objects in force can do — the ceiling the boxes set: the
    evaluation's :func:`~gazeintent.apps.evaluation_real.ceiling_names` over the run's names."""
    return list(ceiling_names(run.truth, [set(nm.values()) for nm in run.names]))


def score(run: Run, pred: list[str | None]) -> dict[str, float]:
    """Kappa, accuracy and flips/s of ``pred`` against the run's truth."""
    if run.kind == "sim":
        from gazeintent.apps.evaluation import kappa

        keep = np.array([t is not None for t in run.truth])
        gt = np.array([t == "obj" for t in run.truth])[keep]
        pr = np.array([p == "obj" for p in pred])[keep]
        k = kappa(gt, pr)
        acc = float(np.mean(gt == pr))
    else:
        k = realdata.cohen_kappa(run.truth, pred)
        acc = realdata.accuracy(run.truth, pred)
    lat = [x.latency for x in realdata.time_to_correct(run.times, run.truth, pred)]
    never = sum(1 for v in lat if v is None)
    got = [v for v in lat if v is not None]
    return {"kappa": k, "accuracy": acc, "flips_per_s": realdata.flips_per_second(run.times, run.truth, pred),
            "time_to_correct_median_s": float(np.median(got)) if got else math.nan, "looks_never_correct": never,
            "looks": len(lat)}


def cue_table(runs: list[Run], params: DecisionParams,
              evidence: Evidence | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cue rows, positive, weight) over the labelled usable samples of ``runs``; each group
    (real clip × box source, simulator) gets the same total weight.

    Without ``evidence`` the cues come from a filter without recalibration (they then do not
    depend on any evidence: the first pass); with it, from a filter running ``params`` (its
    recalibration and the tolerance that narrows with it) on that evidence — the cues the
    model will really see (the second pass, :func:`fit_two_pass`)."""
    X, y, g = [], [], []
    for run in runs:
        f = (GazeFilter(replace(params, recalibrate_s=0.0), DEFAULT_EVIDENCE) if evidence is None
             else GazeFilter(params, evidence))
        group = run.meta.get("clip", "sim") + "/" + run.meta.get("boxes", "")
        for i, s in enumerate(run.trace):
            f.step(s)
            lab = run.truth[i]
            if lab is None or not f.last_cues:
                continue
            for k, row in f.last_cues.items():
                X.append(row)
                y.append(run.names[i].get(k) == lab)
                g.append(group)
    garr = np.array(g)
    w = np.ones(len(g))
    for grp in set(g):
        m = garr == grp
        w[m] = 1.0 / m.sum()
    return np.array(X), np.array(y), w * len(g) / w.sum()


def first_pass(runs: list[Run], params: DecisionParams, source: str, use: list[str] | None = None) -> Evidence:
    """The evidence fitted on the cues of a filter without recalibration (they depend on the
    tolerance, not on the recalibration's parameters nor on any evidence)."""
    X, y, w = cue_table(runs, params)
    return fit_evidence(X, y, source=source, sample_weight=w, use=use)


def fit_two_pass(runs: list[Run], params: DecisionParams, source: str, use: list[str] | None = None,
                 first: Evidence | None = None) -> Evidence:
    """The evidence for ``params``: the :func:`first_pass` (or ``first``, computed for the same
    tolerance), then refitted on the cues the filter with ``params`` sees when it runs on that
    first evidence (recalibrated gaze, narrowing tolerance). Deterministic in the data."""
    if first is None:
        first = first_pass(runs, params, source, use)
    if params.recalibrate_s <= 0.0:
        return first
    X, y, w = cue_table(runs, params, first)
    return fit_evidence(X, y, source=source, sample_weight=w, use=use)


# The rates the second pass runs the filter at (its posterior gates the recalibration, so the
# cues depend on them). Fixed here rather than taken from DEFAULT_PARAMS: the fit writes those
# defaults, and a fit that read them would change its own result after every refit. These are
# the rates of the defaults the shipped fit of 2026-12-15 (night) started from.
SECOND_PASS_RATES = {"switch_rate": 3.0, "evidence_rate": 20.0}


def fit(runs: list[Run], grid: dict[str, list[float]], source: str, log: bool = True,
        use: list[str] | None = None) -> tuple[DecisionParams, Evidence, dict[str, Any]]:
    """Fit evidence per tolerance and the temporal parameters by grid search on ``runs``:
    objective = ½ real + ½ simulator − 0.1 per flip/s above 1 during steady looks, where real =
    the mean over (clip × box source) of ½ (mean kappa over the offset conditions + worst
    condition's kappa) and simulator = the mean kappa over its recordings."""
    best: tuple[float, DecisionParams, Evidence, dict[str, Any]] | None = None
    # Runs whose boxes do not contain the labelled objects (the detector on the PI monitor
    # clip: oracle kappa ≈ 0) carry no information about the decision: left out of the fit.
    runs = [r for r in runs if r.kind == "sim" or score(r, oracle_pred(r))["kappa"] >= 0.3]
    real = [r for r in runs if r.kind == "real"]
    sim = [r for r in runs if r.kind == "sim"]
    narrowing = list(itertools.product(grid.get("calibrated_tolerance_deg", [DEFAULT_PARAMS.calibrated_tolerance_deg]),
                                       grid.get("calibration_trust_s", [DEFAULT_PARAMS.calibration_trust_s])))
    candidates = [(tol, st, rc, ct, cs)
                  for tol, st, rc in itertools.product(grid["tolerance_deg"], grid.get("sample_tolerance_deg", [0.0]),
                                                       grid.get("recalibrate_s", [0.0]))
                  # without recalibration the trust never grows: one narrowing candidate is enough
                  for ct, cs in (narrowing if rc > 0.0 else narrowing[:1])]
    firsts: dict[tuple[float, float], Evidence] = {}
    for tol, st, rc, ct, cs in candidates:
        base = replace(DEFAULT_PARAMS, tolerance_deg=tol, sample_tolerance_deg=st, recalibrate_s=rc,
                       calibrated_tolerance_deg=ct, calibration_trust_s=cs, **SECOND_PASS_RATES)
        if (tol, st) not in firsts:
            firsts[tol, st] = first_pass(runs, base, source, use)
        ev = fit_two_pass(runs, base, source, use, first=firsts[tol, st])
        for sr, er, hy in itertools.product(grid["switch_rate"], grid["evidence_rate"], grid.get("hysteresis_nats", [0.0])):
            params = replace(base, switch_rate=sr, evidence_rate=er, hysteresis_nats=hy)
            rk = [score(r, model_pred(r, params, ev)) for r in real]
            sk = [score(r, model_pred(r, params, ev)) for r in sim]
            by_group: dict[str, list[float]] = {}
            for r, sc in zip(real, rk):
                if not math.isnan(sc["kappa"]):
                    by_group.setdefault(f"{r.meta['clip']}/{r.meta['boxes']}", []).append(sc["kappa"])
            kr = [k for ks_ in by_group.values() for k in ks_]
            ks = [s_["kappa"] for s_ in sk if not math.isnan(s_["kappa"])]
            flips = np.nanmean([s_["flips_per_s"] for s_ in rk]) if rk else 0.0
            # Half real clips (per clip × box source: mean and worst condition alike), half simulator.
            real_part = float(np.mean([0.5 * np.mean(v) + 0.5 * np.min(v) for v in by_group.values()])) if by_group else None
            sim_part = float(np.mean(ks)) if ks else None
            parts = [x for x in (real_part, sim_part) if x is not None]
            obj = float(np.mean(parts)) - 0.1 * max(flips - 1.0, 0.0)
            info = {"tolerance_deg": tol, "sample_tolerance_deg": st, "switch_rate": sr, "evidence_rate": er,
                    "recalibrate_s": rc, "hysteresis_nats": hy,
                    "calibrated_tolerance_deg": ct, "calibration_trust_s": cs,
                    "objective": obj,
                    "real_mean_kappa": float(np.mean(kr)) if kr else None, "real_min_kappa": float(np.min(kr)) if kr else None,
                    "sim_mean_kappa": float(np.mean(ks)) if ks else None, "real_flips": float(flips)}
            if log:
                print("  ", json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in info.items()}), flush=True)
            if best is None or obj > best[0]:
                best = (obj, params, ev, info)
    assert best is not None
    return best[1], best[2], best[3]


def report(runs: list[Run], params: DecisionParams, ev: Evidence, title: str) -> dict[str, Any]:
    """Per condition: the model's and the baselines' kappa / accuracy / flips."""
    rows = []
    for r in runs:
        row = {"run": r.name, **r.meta, "model": score(r, model_pred(r, params, ev))}
        for m in BASELINES:
            row[m] = score(r, r.preds[m])
        row["oracle"] = score(r, oracle_pred(r))
        rows.append(row)
    print(f"\n== {title}")
    summary: dict[str, Any] = {}
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        g = f"{row.get('clip', 'sim')}/{row.get('boxes', '')}" if "clip" in row else f"sim{row.get('seed')}"
        groups.setdefault(g, []).append(row)
    for g, rs in groups.items():
        line = {}
        for m in ("model",) + BASELINES + ("oracle",):
            ks = np.array([x[m]["kappa"] for x in rs], dtype=float)
            fl = np.array([x[m]["flips_per_s"] for x in rs], dtype=float)
            k0 = rs[0][m]["kappa"] if "offset" in rs[0] else float("nan")
            line[m] = {"kappa_no_offset": k0, "kappa_median": float(np.nanmedian(ks)), "kappa_min": float(np.nanmin(ks)),
                       "flips_median": float(np.nanmedian(fl)), "flips_max": float(np.nanmax(fl)),
                       "accuracy_median": float(np.nanmedian([x[m]["accuracy"] for x in rs])),
                       "time_to_correct_median_s": float(np.nanmedian([x[m]["time_to_correct_median_s"] for x in rs])),
                       "looks_never_correct": int(sum(x[m]["looks_never_correct"] for x in rs)),
                       "looks": int(sum(x[m]["looks"] for x in rs))}
        if not rs[0].get("clip"):
            objs = sorted({x["run"].rsplit("/", 1)[-1] for x in rs})
            line["per_object_median"] = {m: {o: float(np.nanmedian([x[m]["kappa"] for x in rs if x["run"].endswith("/" + o)]))
                                             for o in objs} for m in ("model",) + BASELINES}
            for m in ("model",) + BASELINES:
                print(f"   {m:<8} per-object median κ "
                      + " ".join(f"{o} {v:.3f}" for o, v in line["per_object_median"][m].items()))
        if "offset" in rs[0]:
            better = sum(1 for x in rs if x["model"]["kappa"] >= max(x[m]["kappa"] for m in BASELINES) - 1e-9)
            line["model_at_least_best_baseline"] = f"{better}/{len(rs)}"
        summary[g] = line
        print(f"{g}:")
        for m in ("model",) + BASELINES + ("oracle",):
            v = line[m]
            print(f"   {m:<8} κ0 {v['kappa_no_offset']:6.3f}  κ median {v['kappa_median']:6.3f}  κ min {v['kappa_min']:6.3f}  "
                  f"flips/s median {v['flips_median']:5.2f} max {v['flips_max']:5.2f}  acc median {v['accuracy_median']:.3f}  "
                  f"time-to-correct median {v['time_to_correct_median_s']:.3f} s, "
                  f"never right {v['looks_never_correct']}/{v['looks']} looks")
        if "model_at_least_best_baseline" in line:
            print(f"   model ≥ best baseline in {line['model_at_least_best_baseline']} conditions")
    return {"rows": rows, "summary": summary}


ABLATIONS: dict[str, tuple[list[str] | None, bool]] = {
    "all cues, recalibration": (None, True),
    "all cues, no recalibration": (None, False),
    "angles only (no EMD)": (["angle_now", "angle_smooth", "angle_excess"], True),
    "angle of the sample only": (["angle_now"], True),
    "EMD only": (["emd"], True),
}


def ablation(train: list[Run], test: list[Run], params: DecisionParams) -> dict[str, Any]:
    """At the fold's temporal parameters: the evidence refitted on ``train`` with a subset of the
    cues (and recalibration on/off), scored on ``test``: mean and worst kappa per group."""
    keep = [r for r in train if r.kind == "sim" or score(r, oracle_pred(r))["kappa"] >= 0.3]
    out: dict[str, Any] = {}
    for name, (use, recal) in ABLATIONS.items():
        p = params if recal else replace(params, recalibrate_s=0.0)
        ev = fit_two_pass(keep, p, name, use)
        groups: dict[str, list[float]] = {}
        for r in test:
            g = f"{r.meta['clip']}/{r.meta['boxes']}" if r.kind == "real" else "sim"
            groups.setdefault(g, []).append(score(r, model_pred(r, p, ev))["kappa"])
        out[name] = {g: {"mean": float(np.nanmean(v)), "min": float(np.nanmin(v))} for g, v in groups.items()}
        print(f"  {name:<30} " + "  ".join(f"{g}: mean {v['mean']:.3f} min {v['min']:.3f}" for g, v in out[name].items()),
              flush=True)
    return out


def interaction(params: DecisionParams, ev: Evidence, participants: int = 9, base_seed: int = 0) -> dict[str, Any]:
    """Table II (the paper's Interaction experiment, as ``gazeintent.apps.evaluation``) for GazeEMD and
    the model with these parameters, on the same recordings, each with its own GestureConfirmer."""
    from gazeintent.apps.evaluation import (
        EvalConfig,
        match_selections,
        participant_seed,
        run_recording,
    )
    from gazeintent.apps.scene import table_scene
    from gazeintent.apps.simulate import (
        camera,
        interaction_script,
        make_participant,
        simulate,
    )
    from gazeintent.method.gesture import GestureConfirmer

    cfg = EvalConfig(participants=participants, seed=base_seed)
    scene = table_scene()
    ids = [o.object_id for o in scene.objects]
    keys = ("attempts", "correct", "deletion_classification", "deletion_detection", "insertions")
    total = {m: dict.fromkeys(keys, 0) for m in ("emd", "model")}
    for p in range(cfg.participants):
        ps = participant_seed(cfg.seed, p)
        rng = np.random.default_rng([ps, 77])
        script, _ = interaction_script(ids, cfg.attempts, rng)
        rec = simulate(scene, script, make_participant(ps * 10 + 9, duration_hint=cfg.attempts * 4.0))
        clfs = {"emd": GazeEMD(seed=ps), "model": DecisionModel(camera(), params, ev, seed=ps)}
        res = run_recording(rec, clfs, confirmers={m: GestureConfirmer() for m in clfs})  # type: ignore[arg-type]
        for m in clfs:
            r = match_selections(res[m].selections, rec.closures)
            for k in keys:
                total[m][k] += r[k]
    for m, t in total.items():
        print(f"interaction {m:<6}: {t}")
    return total


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer conditions, quick simulator config")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/decision_traces.pkl"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/decision_fit.json"))
    ap.add_argument("--sources", default="hand,detector")
    ap.add_argument("--defaults", action="store_true", help="only score the shipped defaults (no fitting)")
    ap.add_argument("--ablate", type=Path, default=None,
                    help="results JSON of an earlier run: ablations at its folds' parameters")
    ap.add_argument("--use", default="", help="comma-separated cues to fit (ablation); default all")
    ap.add_argument("--fits", default="A,B,all",
                    help="which fits to run: fold A, fold B and/or the shipped defaults (all); e.g. run "
                         "'A,B' and 'all' in two processes")
    ap.add_argument("--detector-model", choices=tuple(MODELS), default=FIT_DETECTOR,
                    help=f"detector of the 'detector' box source (default {FIT_DETECTOR}: the shipped defaults were "
                         "fitted on its boxes; run's default detector is yolov4-tiny, see docs/evaluation.md)")
    ap.add_argument("--classes", choices=("labelled", "all"), default=FIT_CLASSES,
                    help=f"detector classes kept (default {FIT_CLASSES}: the labelled objects' classes, the shipped "
                         "fit's protocol; 'all': every class, as the live loop and gazeintent eval)")
    ap.add_argument("--grid", default="", help='JSON overrides of the search grid, e.g. {"recalibrate_s": [0]}')
    args = ap.parse_args()
    cache: dict[str, Any] = {}
    if args.cache.exists():
        cache = pickle.loads(args.cache.read_bytes())
    conds = CONDITIONS[:3] if args.quick else CONDITIONS
    t0 = time.time()
    runs: dict[str, list[Run]] = {}
    for clip in realdata.CLIPS:
        for src in args.sources.split(","):
            key = f"runs:{clip}:{src}:{len(conds)}:{args.detector_model}"
            if args.classes != FIT_CLASSES:
                key += f":{args.classes}"
            if key not in cache:
                cache[key] = real_runs(clip, src, conds, args.detector_model, args.classes)
                args.cache.write_bytes(pickle.dumps(cache))
            runs[f"{clip}:{src}"] = cache[key]
            print(f"{clip} {src}: {len(cache[key])} conditions ({time.time() - t0:.0f} s)", flush=True)
    for seed, parts in ((101, 2), (0, 9)):
        key = f"sim:{seed}:{parts}:{args.quick}"
        if key not in cache:
            cache[key] = sim_runs(seed, parts, args.quick)
            args.cache.write_bytes(pickle.dumps(cache))
        runs[f"sim{seed}"] = cache[key]
        print(f"sim {seed}: {len(cache[key])} recordings ({time.time() - t0:.0f} s)", flush=True)
    # Switch rate 0.3/s and evidence rate 10/s were never chosen by any fold in earlier runs
    # (training data only); the recalibration's rate and the output hysteresis joined the grid.
    # Hysteresis left the grid (only one fold chose it, and it cost kappa on the held-out clip);
    # the narrowing tolerance (calibrated_tolerance_deg, calibration_trust_s) joined it, and on
    # 2026-12-22 the sample angle's own tolerance (searched as {0, 1, 2} and {2, 3, 4} in two runs).
    grid = {"tolerance_deg": [2.0, 3.0, 4.0], "switch_rate": [1.0, 3.0], "evidence_rate": [20.0, 40.0, 80.0],
            "recalibrate_s": [0.0, 0.5, 2.0], "hysteresis_nats": [0.0],
            "calibrated_tolerance_deg": [0.0, 1.0], "calibration_trust_s": [1.0, 3.0],
            "sample_tolerance_deg": [0.0, 1.0, 2.0, 3.0, 4.0]}
    if args.grid:
        grid = {**grid, **json.loads(args.grid)}
    srcs = args.sources.split(",")
    use = args.use.split(",") if args.use else None
    neon = [r for s in srcs for r in runs[f"{realdata.NEON_CLIP}:{s}"]]
    pi = [r for s in srcs for r in runs[f"{realdata.PI_CLIP}:{s}"]]
    # The split (docs/evaluation.md, "How it was fitted and scored"): each fold is fitted on one
    # real clip + the simulator's tuning seeds and reported on the other clip + the evaluation
    # seeds; the shipped defaults are fitted on both clips + the tuning seeds (the evaluation
    # seeds stay held out; the clips are then in-sample).
    folds = {"A (fit Neon + sim101; report PI + sim0)": (neon + runs["sim101"], pi + runs["sim0"]),
             "B (fit PI + sim101; report Neon + sim0)": (pi + runs["sim101"], neon + runs["sim0"])}
    shipped_train = neon + pi + runs["sim101"]
    if args.defaults:
        print("\nthe shipped defaults (gazeintent.method.decision.DEFAULT_PARAMS / DEFAULT_EVIDENCE)", flush=True)
        res = {"real_in_sample": report(neon + pi, DEFAULT_PARAMS, DEFAULT_EVIDENCE, "defaults: real clips (in-sample)"),
               "sim0": report(runs["sim0"], DEFAULT_PARAMS, DEFAULT_EVIDENCE, "defaults: simulator evaluation seeds"),
               "interaction": interaction(DEFAULT_PARAMS, DEFAULT_EVIDENCE, participants=2 if args.quick else 9)}
        args.out.write_text(json.dumps(res, indent=1, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))
        return 0
    if args.ablate is not None:
        prev = json.loads(args.ablate.read_text())
        abl = {}
        for fold, (train, test) in folds.items():
            print(f"\nablation, fold {fold}", flush=True)
            abl[fold] = ablation(train, test, DecisionParams(**prev[fold]["params"]))
        args.out.write_text(json.dumps(abl, indent=1))
        return 0
    results: dict[str, Any] = {}
    wanted = set(args.fits.split(","))
    for fold, (train, test) in folds.items():
        if fold.split(" ")[0] not in wanted:
            continue
        print(f"\nfold {fold}: fitting", flush=True)
        params, ev, info = fit(train, grid, source=f"fold {fold}", log=False, use=use)
        print("  chosen", info, "\n  evidence", ev)
        params_dict = (params.__dict__ if hasattr(params, "__dict__")
                       else {f: getattr(params, f) for f in params.__dataclass_fields__})
        results[fold] = {"params": params_dict,
                         "evidence": {"weights": ev.weights, "bias": ev.bias, "base_rate": ev.base_rate}, "fit": info,
                         "test": report(test, params, ev, f"fold {fold}: held-out")}
    if "all" in wanted:
        print("\nshipped defaults: fit on both clips + sim101", flush=True)
        params, ev, info = fit(shipped_train, grid, source="both clips + sim101", log=False, use=use)
        print("  chosen", info, "\n  evidence", ev)
        results["all"] = {"params": {f: getattr(params, f) for f in params.__dataclass_fields__},
                          "evidence": {"weights": ev.weights, "bias": ev.bias, "base_rate": ev.base_rate}, "fit": info,
                          "eval_sim0": report(runs["sim0"], params, ev, "shipped: simulator evaluation seeds")["summary"],
                          "in_sample_real": report(neon + pi, params, ev, "shipped: real clips (IN-SAMPLE)")["summary"]}
        results["all"]["interaction"] = interaction(params, ev, participants=2 if args.quick else 9)
        results["all"]["evidence_repr"] = repr(ev)
        results["all"]["params_repr"] = repr(params)
    args.out.write_text(json.dumps(results, indent=1, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))
    print(f"\nwrote {args.out} in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
