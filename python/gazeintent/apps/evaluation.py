"""``gazeintent eval``: the paper's two experiments on simulated participants (plus the real clip).

1. **Observing Objects** (paper IV-B.1): one object at a time on the table; each simulated
   participant observes it, then looks away (far and just outside the box). Sample-to-sample
   Cohen's kappa (binary: on the object or not; blink samples left out, as in the paper) per
   object and participant for GazeEMD (EMD), KL divergence, Bhattacharyya distance, the fixation
   baseline and HitScan; and the event analysis of Table I (:mod:`gazeintent.apps.events`).
2. **Interaction** (paper IV-B.2): all objects on the table; participants look at an object and
   close their eyes (~N(0.5, 0.15) s) to select it; GazeEMD decisions go through
   :class:`~gazeintent.method.gesture.GestureConfirmer`. Table II: correct / deletion by
   misclassification / deletion by missed gesture (plus insertions: selections nobody asked for).
3. The real clips with video (:mod:`gazeintent.apps.evaluation_real`), when ``../shared/data`` is
   present: every registered method plus the offline fixation baseline, hand and detector boxes,
   17 calibration offsets, scored against the hand-made labels (``--no-real`` skips it,
   ``--real-only`` runs only it).

``--tune`` runs the grid search that chose GazeEMD's defaults on TUNING participants (seeds
disjoint from the evaluation seeds) and prints the table for docs/evaluation.md.

Outputs in ``--out``: results.json (everything), results.md (the tables), traces.json (Fig. 5
data), kappa.png (Fig. 4), distances.png (Fig. 5), realeval_timeline_<clip>.png.
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from tqdm import tqdm

from gazeintent._extras import needs
from gazeintent.apps.cli_args import existing_dir, float_range, nonneg_int, output_dir, positive_int
from gazeintent.apps.data_paths import DATA_HELP
from gazeintent.apps.events import EventCounts, classify_events, table_i
from gazeintent.apps.scene import TABLE_LAYOUT, single_object_scene, table_scene
from gazeintent.apps.simulate import (
    Recording,
    camera,
    interaction_script,
    make_participant,
    observing_script,
    simulate,
)
from gazeintent.method.decision import default_classifier
from gazeintent.method.hypothesis import HypothesisCache
from gazeintent.method.intent import DEFAULTS, MEASURE_DEFAULTS, GazeEMD, Measure, SignatureKind
from gazeintent.method.pipeline import Classifier, Confirmer, Pipeline
from gazeintent.method.types import GazeSample, Selection

__all__ = [
    "run_recording",
    "observing_experiment",
    "interaction_experiment",
    "tune",
    "tuning_markdown",
    "results_markdown",
    "EvalConfig",
    "add_arguments",
    "main",
]

_K = TypeVar("_K")  # how run_recording's caller names its classifiers (a method name, a tuning variant)

log = logging.getLogger(__name__)

# "fixation": Pupil Player's offline I-DT over the whole recording (what the paper used);
# "fixation_online": the same detector run causally (confirms a fixation after 80 ms).
# "emd_px": EMD on pixel distances (no normalisation by the box diagonal), with the parameters of
# the best pixel row of the tuning table — to measure whether normalising helps.
# "model" is the package default (gazeintent.default_classifier): the decision model that must
# not lose to the paper's EMD here either.
METHODS = ("emd", "emd_px", "kl", "bhattacharyya", "fixation", "fixation_online", "hitscan", "model")
EMD_PX = {"l": 2000, "k": 40, "bin_width": 7.93, "threshold": 37.1}
TUNING_GRID: dict[str, list[Any]] = {"l": [500, 2000, 8000], "k": [40, 80], "bin_width": [0.025, 0.05, 0.1], "normalize": [True]}
TUNING_GRID_2D: dict[str, list[Any]] = {"l": [8000], "k": [40, 80], "bin_width": [0.05, 0.1, 0.2], "normalize": [True]}
TUNING_GRID_PIXELS: dict[str, list[Any]] = {"l": [2000], "k": [40, 80], "bin_width": [0.025, 0.05, 0.1], "normalize": [False]}


@dataclass(frozen=True, slots=True)
class EvalConfig:
    """Sizes of the experiments (``quick`` shrinks everything for tests)."""

    participants: int = 9
    seed: int = 0
    objects: tuple[str, ...] = tuple(TABLE_LAYOUT)
    observe_s: float = 10.0
    away_s: float = 8.0
    attempts: int = 12
    scale: float = 1.0  # object size factor of the Observing Objects scenes

    @staticmethod
    def quick(seed: int = 0) -> EvalConfig:
        """Two participants, two objects, short recordings."""
        return EvalConfig(participants=2, seed=seed, objects=("cup", "shuttle"), observe_s=4.0, away_s=3.0, attempts=4)


def participant_seed(base: int, p: int) -> int:
    """Seed of participant ``p`` of the set with base seed ``base``."""
    return base * 1000 + p


@dataclass(slots=True)
class RunResult:
    """Per-sample output of one classifier over a recording: predicted object id (-1 = none),
    the distance to ``focus_id`` (inf when unknown), and the selections its gesture confirmed."""

    pred: np.ndarray
    dist: np.ndarray
    selections: list[Selection]


def offline_fixations(rec: Recording) -> list[Any]:
    """Pupil Player-style offline fixations of a recording (NaN samples count as lost)."""
    from gazeintent.method.baselines import detect_fixations

    conf = np.where(np.isfinite(rec.x) & np.isfinite(rec.y), rec.confidence, 0.0)
    return detect_fixations(rec.t, rec.x, rec.y, conf, camera())


def default_classifiers(seed: int, rec: Recording | None = None, methods: Sequence[str] = METHODS) -> dict[str, Classifier]:
    """The methods of the comparison with their default parameters (``rec`` is needed for the
    offline fixation baseline)."""
    from gazeintent.method.baselines import FixationClassifier, HitScanClassifier
    from gazeintent.method.baselines.classifiers import OfflineFixationClassifier

    # EMD, KL and Bhattacharyya each with its own tuned bin width and threshold, sharing one
    # hypothesis cache (the same hypothetic points and window; saliency is the expensive part).
    cache = HypothesisCache(DEFAULTS.l, DEFAULTS.k, seed=seed)
    out: dict[str, Classifier] = {m: GazeEMD(measure=m, seed=seed, cache=cache)
                                  for m in ("emd", "kl", "bhattacharyya") if m in methods}
    if "emd_px" in methods:
        emd = out.get("emd")
        shared = emd.cache if isinstance(emd, GazeEMD) and (emd.l, emd.k) == (EMD_PX["l"], EMD_PX["k"]) else None
        out["emd_px"] = GazeEMD(l=int(EMD_PX["l"]), k=int(EMD_PX["k"]), bin_width=EMD_PX["bin_width"],
                                threshold=EMD_PX["threshold"], normalize=False, seed=seed, cache=shared)
    if "fixation" in methods and rec is not None:
        out["fixation"] = OfflineFixationClassifier(offline_fixations(rec))
    if "fixation_online" in methods:
        out["fixation_online"] = FixationClassifier(camera())
    if "hitscan" in methods:
        out["hitscan"] = HitScanClassifier()
    if "model" in methods:
        out["model"] = default_classifier(camera(), seed=seed)
    return out


def run_recording(
    rec: Recording,
    classifiers: Mapping[_K, Classifier],
    focus_id: int | None = None,
    confirmers: Mapping[_K, Confirmer] | None = None,
) -> dict[_K, RunResult]:
    """Feed the recording (:meth:`Recording.items`: 30 fps frames with their jittered boxes, eye
    events, 200 Hz gaze) through one :class:`~gazeintent.method.pipeline.Pipeline` per classifier —
    the same per-sample step as the live loop — with that classifier's gesture confirmer from
    ``confirmers`` if any. NaN samples (tracking loss) are passed as they are: every classifier
    counts them as lost."""
    confirmers = confirmers or {}
    pipes = {name: Pipeline(clf, confirmers.get(name)) for name, clf in classifiers.items()}
    n = len(rec)
    pred = {k: np.full(n, -1, dtype=np.int64) for k in classifiers}
    dist = {k: np.full(n, math.inf) for k in classifiers}
    sels: dict[_K, list[Selection]] = {k: [] for k in classifiers}
    i = 0
    for item in rec.items():
        is_gaze = isinstance(item, GazeSample)
        for name, pipe in pipes.items():
            step = pipe.feed(item)
            sels[name] += step.selections
            d = step.decision
            if is_gaze and d is not None:
                if d.target is not None:
                    pred[name][i] = d.target
                if focus_id is not None:
                    dist[name][i] = d.distances.get(focus_id, math.inf)
        i += is_gaze
    return {k: RunResult(pred[k], dist[k], sels[k]) for k in classifiers}


def kappa(gt_on: np.ndarray, pred_on: np.ndarray) -> float:
    """Cohen's kappa of two binary sequences (1.0 when both are constant and equal)."""
    from sklearn.metrics import cohen_kappa_score

    gt_on = np.asarray(gt_on, bool)
    pred_on = np.asarray(pred_on, bool)
    if gt_on.size == 0:
        return math.nan
    if np.all(gt_on == gt_on[0]) and np.all(pred_on == pred_on[0]):
        return 1.0 if gt_on[0] == pred_on[0] else 0.0
    return float(cohen_kappa_score(gt_on, pred_on))


def _inside(rec: Recording) -> np.ndarray:
    return np.array([rec.inside_box(i) for i in range(len(rec))], dtype=bool)


def observing_recordings(cfg: EvalConfig, base_seed: int) -> list[tuple[int, str, Recording]]:
    """(participant, object, recording) for every participant × object of the set."""
    out = []
    scenes = {name: single_object_scene(name, scale=cfg.scale) for name in cfg.objects}
    for p in range(cfg.participants):
        ps = participant_seed(base_seed, p)
        for j, name in enumerate(cfg.objects):
            rng = np.random.default_rng([ps, j, 5])
            script = observing_script(1, rng, cfg.observe_s, cfg.away_s)
            part = make_participant(ps * 10 + j, duration_hint=cfg.observe_s + cfg.away_s)
            out.append((p, name, simulate(scenes[name], script, part)))
    return out


def observing_experiment(cfg: EvalConfig, progress: bool = True) -> dict[str, Any]:
    """Experiment 1: kappa per object × method × participant, Table I, and one participant's
    distance traces for Fig. 5."""
    recs = observing_recordings(cfg, cfg.seed)
    kap: dict[str, dict[str, list[float]]] = {o: {m: [] for m in METHODS} for o in cfg.objects}
    events: dict[str, dict[str, EventCounts]] = {o: {m: EventCounts() for m in METHODS} for o in cfg.objects}
    traces: dict[str, Any] = {}
    for p, name, rec in tqdm(recs, desc="observing objects", disable=not progress, unit="rec"):
        res = run_recording(rec, default_classifiers(participant_seed(cfg.seed, p), rec), focus_id=1)
        valid = ~rec.blink
        gt = rec.label == 1
        inside = _inside(rec)
        for m, r in res.items():
            hit = r.pred == 1
            kap[name][m].append(kappa(gt[valid], hit[valid]))
            events[name][m] += classify_events(gt & valid, hit, rec.saccade, inside)
        if p == 0:
            cx = (rec.scene.objects[0].box[0] + rec.scene.objects[0].box[2]) / 2
            cy = (rec.scene.objects[0].box[1] + rec.scene.objects[0].box[3]) / 2
            traces[name] = {
                "t": rec.t[valid].tolist(),
                "gaze_to_centre_px": np.hypot(rec.x - cx, rec.y - cy)[valid].tolist(),
                "label": rec.label[valid].tolist(),
                **{m: np.where(np.isfinite(res[m].dist), res[m].dist, np.nan)[valid].tolist()
                   for m in ("emd", "kl", "bhattacharyya")},
            }
    table = {
        o: {m: {"counts": events[o][m].as_dict(), "percent": table_i(events[o][m], merge_algo_into_bbox=m.startswith("fixation"))}
            for m in METHODS}
        for o in cfg.objects
    }
    summary = {
        o: {m: {"median": float(np.nanmedian(v)), "mean": float(np.nanmean(v)), "min": float(np.nanmin(v)),
                "max": float(np.nanmax(v))}
            for m, v in kap[o].items()}
        for o in cfg.objects
    }
    return {"kappa": kap, "kappa_summary": summary, "table_i": table, "traces": traces}


def match_selections(
    selections: Sequence[Selection], closures: Sequence[tuple[float, float, int | None]], slack: float = 0.5
) -> dict[str, int]:
    """Table II: each gesture closure (an attempt) is *correct* when a selection of its intended
    object is confirmed within [closure start, closure end + slack], *deletion by
    misclassification* when the selection names another object, *deletion by detection* when no
    selection comes. Selections matching no attempt are *insertions*."""
    used = set()
    out = {"attempts": len(closures), "correct": 0, "deletion_classification": 0, "deletion_detection": 0, "insertions": 0}
    for a, b, oid in closures:
        match = None
        for j, s in enumerate(selections):
            if j not in used and a - 0.05 <= s.timestamp <= b + slack:
                match = j
                break
        if match is None:
            out["deletion_detection"] += 1
            continue
        used.add(match)
        if selections[match].track_id == oid:
            out["correct"] += 1
        else:
            out["deletion_classification"] += 1
    out["insertions"] = len(selections) - len(used)
    return out


INTERACTION_METHODS = ("emd", "model")


def interaction_experiment(cfg: EvalConfig, progress: bool = True) -> dict[str, Any]:
    """Experiment 2: select objects with the eye gesture, through the paper's GazeEMD and through
    the package default (the decision model), each followed by its own GestureConfirmer.
    ``table_ii`` is the paper's method; ``table_ii_model`` the default."""
    try:
        from gazeintent.method.gesture import GestureConfirmer
    except ImportError as exc:  # pragma: no cover - only while the module is missing
        return {"skipped": f"gazeintent.method.gesture not available: {exc}"}
    scene = table_scene()
    ids = [o.object_id for o in scene.objects]
    keys = ("attempts", "correct", "deletion_classification", "deletion_detection", "insertions")
    totals = {meth: dict.fromkeys(keys, 0) for meth in INTERACTION_METHODS}
    per_participant = []
    for p in tqdm(range(cfg.participants), desc="interaction", disable=not progress, unit="participant"):
        ps = participant_seed(cfg.seed, p)
        rng = np.random.default_rng([ps, 77])
        script, intended = interaction_script(ids, cfg.attempts, rng)
        rec = simulate(scene, script, make_participant(ps * 10 + 9, duration_hint=cfg.attempts * 4.0))
        res = run_recording(rec, default_classifiers(ps, methods=INTERACTION_METHODS),
                            confirmers={meth: GestureConfirmer() for meth in INTERACTION_METHODS})
        row: dict[str, Any] = {}
        for meth in INTERACTION_METHODS:
            m = match_selections(res[meth].selections, rec.closures)
            for key in keys:
                totals[meth][key] += m[key]
            row[meth] = m
        row["closure_durations_s"] = [round(b - a, 3) for a, b, _ in rec.closures]
        per_participant.append(row)

    def accuracy(total: dict[str, int]) -> float:
        made = total["correct"] + total["deletion_classification"]
        return (total["correct"] / made) if made else math.nan

    return {
        "table_ii": totals["emd"],
        "accuracy_within_predictions": accuracy(totals["emd"]),
        "table_ii_model": totals["model"],
        "accuracy_within_predictions_model": accuracy(totals["model"]),
        "per_participant": per_participant,
    }


# ---------------------------------------------------------------------------------- tuning
def tune(
    participants: int = 3,
    base_seed: int = 101,
    grid: Mapping[str, Sequence[Any]] | None = None,
    objects: tuple[str, ...] = tuple(TABLE_LAYOUT),
    observe_s: float = 8.0,
    away_s: float = 6.0,
    measures: Sequence[Measure] = ("emd", "kl", "bhattacharyya"),
    progress: bool = True,
    signature: SignatureKind = "radial",
) -> list[dict[str, Any]]:
    """Grid search of l, k, bin width and normalisation on the TUNING participants (seeds
    ``base_seed*1000 + p``, disjoint from the evaluation's ``seed*1000 + p`` for base seeds
    0–100). For each combination and measure the threshold maximising the mean kappa (over
    participants × objects) is found by sweeping it over quantiles of the recorded distances.
    Rows sorted best first per measure."""
    grid = grid or {"l": [500, 2000, 8000], "k": [40, 80], "bin_width": [0.025, 0.05, 0.1], "normalize": [True, False]}
    cfg = EvalConfig(participants=participants, objects=objects, observe_s=observe_s, away_s=away_s)
    recs = observing_recordings(cfg, base_seed)
    # Without normalisation bins are pixels: the same bins as the normalised ones on a box of
    # the objects' mean diagonal.
    mean_diag = float(np.mean([rec.scene.objects[0].diagonal for _, _, rec in recs]))
    rows: list[dict[str, Any]] = []
    # Classifiers that share l and k share one hypothesis cache (saliency is the expensive
    # part), so each (l, k) is one pass over the recordings with every other combination.
    lk = list(itertools.product(grid["l"], grid["k"]))
    variants = list(itertools.product(grid["bin_width"], grid["normalize"], measures))
    for l, k in tqdm(lk, desc="tuning (l, k)", disable=not progress, unit="pass"):
        dists: dict[tuple[Any, ...], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {v: [] for v in variants}
        for p, _name, rec in recs:
            cache = HypothesisCache(int(l), int(k), seed=participant_seed(base_seed, p))
            clfs = {
                v: GazeEMD(l=int(l), k=int(k), bin_width=float(v[0]) if v[1] else float(v[0]) * mean_diag,
                           threshold=math.inf, measure=v[2], normalize=bool(v[1]), cache=cache,
                           signature=signature)
                for v in variants
            }
            res = run_recording(rec, clfs, focus_id=1)
            for v in variants:
                dists[v].append((res[v].dist, rec.label == 1, ~rec.blink))
        for v in variants:
            finite = np.concatenate([d[0][np.isfinite(d[0])] for d in dists[v]])
            ths = np.unique(np.quantile(finite, np.linspace(0.02, 0.98, 97)))
            best = (-math.inf, math.nan)
            for th in ths:
                mk = float(np.nanmean([kappa(gt[vv], (d <= th)[vv]) for d, gt, vv in dists[v]]))
                if mk > best[0]:
                    best = (mk, float(th))
            bw = float(v[0]) if v[1] else float(v[0]) * mean_diag
            rows.append({"measure": v[2] if signature == "radial" else f"{v[2]}-{signature}", "l": int(l), "k": int(k),
                         "bin_width": bw, "normalize": bool(v[1]), "best_threshold": best[1], "mean_kappa": best[0]})
    rows.sort(key=lambda r: (r["measure"], -r["mean_kappa"]))
    return rows


def tuning_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The tuning table as Markdown (for docs/evaluation.md)."""
    lines = ["| measure | l | k | bin width | normalised | best threshold | mean kappa |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        unit = "diag" if r["normalize"] else "px"
        lines.append(f"| {r['measure']} | {r['l']} | {r['k']} | {r['bin_width']:.3g} {unit} | {r['normalize']} | "
                     f"{r['best_threshold']:.3g} | {r['mean_kappa']:.3f} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent eval``."""
    parser.description = (
        "Run the paper's experiments on simulated participants over the built-in scene "
        "(Observing Objects: kappa per object and method, Table I event analysis; Interaction: "
        "gesture selections, Table II) and, when ../shared/data is present, every method on the real clips "
        "with video (hand and detector boxes, 17 calibration offsets). "
        "Writes results.json and PNG plots."
    )
    parser.add_argument("--out", type=output_dir, required=True, help="output directory (created)")
    parser.add_argument("--participants", type=positive_int, default=None,
                        help="simulated participants (default 9; 2 with --quick)")
    parser.add_argument("--seed", type=nonneg_int, default=0, help="base seed of the EVALUATION participants (tuning uses 101)")
    parser.add_argument("--quick", action="store_true", help="small run (2 participants, 2 objects, short recordings) for tests")
    parser.add_argument("--scale", type=float_range(0.2, 3.0), default=1.0,  # scene.single_object_scene's range
                        help="object size factor for Observing Objects, 0.2 to 3 (e.g. 2: the same objects seen from closer)")
    parser.add_argument("--tune", action="store_true", help="also run the parameter grid search on the tuning seeds")
    parser.add_argument("--data", type=existing_dir, default=None, metavar="DIR",
                        help=DATA_HELP + "; absent: the real clips are skipped with a note")
    parser.add_argument("--no-real", action="store_true", help="skip the real clips even if the data folder is present")
    parser.add_argument("--real-only", action="store_true", help="run only the real-clip evaluation (no simulated experiments)")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _print_summary(res: dict[str, Any]) -> None:
    obs = res.get("observing")
    if obs is None:
        _print_real(res)
        return
    print("\nObserving Objects — median Cohen's kappa over participants")
    print("object    " + "".join(f"{m:>16}" for m in METHODS))
    for o, row in obs["kappa_summary"].items():
        print(f"{o:<10}" + "".join(f"{row[m]['median']:>16.3f}" for m in METHODS))
    print("\nTable I — events while observing (% of events): EMD | fixation")
    for o, row in obs["table_i"].items():
        e, f = row["emd"]["percent"], row["fixation"]["percent"]
        fa = "n/a" if f["deletion_algo"] is None else f"{f['deletion_algo']:.1f}"
        print(f"{o:<10} correct {e['correct']:5.1f} | {f['correct']:5.1f}   del(algo) {e['deletion_algo']:4.1f} | {fa:>4}   "
              f"del(bbox) {e['deletion_bbox']:4.1f} | {f['deletion_bbox']:4.1f}   "
              f"del(sac) {e['deletion_saccade']:4.1f} | {f['deletion_saccade']:4.1f}")
    inter = res["interaction"]
    if "table_ii" in inter:
        t = inter["table_ii"]
        print(f"\nInteraction — {t['attempts']} attempts: correct {t['correct']}, deletion(classification) "
              f"{t['deletion_classification']}, deletion(detection) {t['deletion_detection']}, insertions {t['insertions']}; "
              f"accuracy within predictions {100 * inter['accuracy_within_predictions']:.1f} %")
        if "table_ii_model" in inter:
            t = inter["table_ii_model"]
            print(f"  the default (decision model): correct {t['correct']}, deletion(classification) "
                  f"{t['deletion_classification']}, deletion(detection) {t['deletion_detection']}, insertions "
                  f"{t['insertions']}; accuracy within predictions {100 * inter['accuracy_within_predictions_model']:.1f} %")
    else:
        print(f"\nInteraction skipped: {inter.get('skipped')}")
    _print_real(res)


def _print_real(res: dict[str, Any]) -> None:
    real = res.get("real", {})
    if real:
        from gazeintent.apps import evaluation_real

        print("\nReal clips (per gaze sample against the hand-made labels)\n")
        print(evaluation_real.results_markdown(real))


def results_markdown(res: dict[str, Any]) -> str:
    """The result tables as Markdown (what docs/evaluation.md shows), from a results dict."""
    real = _real_markdown(res)
    if "observing" not in res:
        return real
    obs = res["observing"]
    methods = list(next(iter(obs["kappa_summary"].values())))
    out = ["**Cohen's kappa per object** (median [min–max] over participants)", "",
           "| object | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
    for o, row in obs["kappa_summary"].items():
        out.append(f"| {o} | "
                   + " | ".join(f"{row[m]['median']:.2f} [{row[m]['min']:.2f}–{row[m]['max']:.2f}]" for m in methods) + " |")
    out += ["", "**Table I** — events while observing, % of all events (EMD / offline fixation / online fixation)", "",
            "| object | method | correct | deletion (algo) | deletion (bbox) | deletion (saccade) | events |",
            "|---|---|---|---|---|---|---|"]
    for o, row in obs["table_i"].items():
        for m in ("emd", "emd_px", "fixation", "fixation_online"):
            if m not in row:
                continue
            p = row[m]["percent"]
            algo = "n/a" if p["deletion_algo"] is None else f"{p['deletion_algo']:.1f}"
            out.append(f"| {o} | {m} | {p['correct']:.1f} | {algo} | {p['deletion_bbox']:.1f} | {p['deletion_saccade']:.1f} "
                       f"| {row[m]['counts']['total']} |")
    inter = res.get("interaction", {})
    if "table_ii" in inter:
        cols = [("EMD (paper)", inter["table_ii"], inter["accuracy_within_predictions"])]
        if "table_ii_model" in inter:
            cols.append(("decision model (default)", inter["table_ii_model"], inter["accuracy_within_predictions_model"]))
        out += ["", "**Table II** — Interaction (sum over participants)", "",
                "| | " + " | ".join(c[0] for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
        for key, what in (("attempts", "attempts"), ("correct", "correct"),
                          ("deletion_classification", "deletion (classification)"),
                          ("deletion_detection", "deletion (detection: gesture missed)"),
                          ("insertions", "insertions (unintended selections)")):
            out.append(f"| {what} | " + " | ".join(str(c[1][key]) for c in cols) + " |")
        out.append("| accuracy within predictions | " + " | ".join(f"{100 * c[2]:.1f} %" for c in cols) + " |")
    if real:
        out += ["", real]
    return "\n".join(out)


def _real_markdown(res: dict[str, Any]) -> str:
    real = res.get("real")
    if not real:
        return ""
    from gazeintent.apps import evaluation_real

    return "**Real clips** (per gaze sample against the hand-made labels)\n\n" + evaluation_real.results_markdown(real)


def main(args: argparse.Namespace) -> int:
    """Run ``gazeintent eval``."""
    with needs("gazeintent eval", extra="opencv,eval"):  # the scene, kappa and the plots: before the first experiment
        import cv2  # noqa: F401
        import skimage  # noqa: F401
        import sklearn  # noqa: F401
    from gazeintent.apps import plots

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    cfg = EvalConfig.quick(args.seed) if args.quick else EvalConfig(seed=args.seed)
    if args.participants is not None or args.scale != 1.0:
        cfg = EvalConfig(**{**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__},
                            "participants": args.participants or cfg.participants, "scale": args.scale})
    progress = not args.no_progress
    t0 = time.perf_counter()
    res: dict[str, Any] = {
        "config": {f: getattr(cfg, f) for f in cfg.__dataclass_fields__},
        "classifier_defaults": {**{f"{m}-{sig}": list(v) for (m, sig), v in MEASURE_DEFAULTS.items()},
                                "l": DEFAULTS.l, "k": DEFAULTS.k, "normalize": DEFAULTS.normalize, "emd_px": EMD_PX},
    }
    if not args.real_only:
        res["observing"] = observing_experiment(cfg, progress)
        res["interaction"] = interaction_experiment(cfg, progress)
    if args.no_real:
        res["real"] = {"skipped": "--no-real"}
    else:
        from gazeintent.apps import evaluation_real

        if args.quick:
            # tests: hand boxes only (the detector is the slow part), three offsets
            offs = evaluation_real.offset_conditions()
            res["real"] = evaluation_real.evaluate(out, box_sources=("hand",), offsets=[offs[0], offs[1], offs[-1]],
                                                   data_dir=args.data, progress=progress)
        else:
            res["real"] = evaluation_real.evaluate(out, data_dir=args.data, progress=progress)
    if args.tune:
        if args.quick:
            res["tuning"] = tune(participants=1, grid={"l": [2000], "k": [40], "bin_width": [0.05], "normalize": [True]},
                                 objects=("cup",), observe_s=4.0, away_s=3.0, progress=progress)
        else:
            # What chose the defaults (docs/evaluation.md): every measure on normalised
            # distances, then EMD in pixels for the normalisation question.
            res["tuning"] = tune(participants=2, grid=TUNING_GRID, progress=progress)
            res["tuning"] += tune(participants=2, grid=TUNING_GRID_PIXELS, measures=("emd",), progress=progress)
            res["tuning"] += tune(participants=2, grid=TUNING_GRID_2D, measures=("emd",), progress=progress, signature="2d")
        print(tuning_markdown(res["tuning"]))
    if "observing" in res:
        plots.kappa_boxplot(res["observing"]["kappa"], out / "kappa.png")
        plots.distance_traces(res["observing"]["traces"], out / "distances.png")
        traces = res["observing"].pop("traces")
        (out / "traces.json").write_text(json.dumps(traces, default=float))
    res["elapsed_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(res, indent=1, default=float))
    (out / "results.md").write_text(results_markdown(res) + "\n")
    _print_summary(res)
    print(f"\nwrote {out / 'results.json'}, results.md and the plots in {res['elapsed_s']:.0f} s")
    return 0
