"""Validate the baselines' building blocks on real recordings and write a report (JSON + Markdown).

1. Pupil Core export ``rec_A_fix_blink``: our dispersion–duration detector against Pupil Player's
   own ``fixations.csv`` — once on 2-D gaze (norm_pos → 1280×720 pixels → rays through Pupil's
   default world-camera intrinsics: what this package does live) and once on the 3-D gaze points
   Pupil itself used (checks that the algorithm is Pupil's). Fixations are matched one-to-one in
   time (temporal IoU ≥ 0.5); precision, recall, F1 and the mean start/end offsets are reported.
2. Lund 2013 (Andersson et al. 2017): every 500 Hz sample labelled by two human coders. Our
   detector (screen geometry → angles, Pupil's default thresholds) is scored fixation-vs-other per
   sample against both coders with Cohen's kappa, next to the coders' agreement with each other,
   per stimulus type and overall.
3. The eye gesture on real blinks: how many ordinary blinks would be confirmed as a gesture with
   the default :class:`~gazeintent.method.gesture.GestureConfig`, when the person looks at an object the
   whole time (the worst case).

Run: ``gazeintent validate-fixations --out DIR`` (data from ``--data``, ``$GAZEINTENT_DATA`` or
``../shared/data`` beside a source checkout).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from gazeintent._extras import needs
from gazeintent.apps.cli_args import existing_dir, output_dir, positive_int
from gazeintent.apps.data_paths import DATA_HELP, data_dir
from gazeintent.method.baselines.fixation import (
    Fixation,
    FixationParams,
    detect_fixations,
    detect_fixations_from_rays,
    fixation_sample_mask,
)
from gazeintent.method.camera import LUND2013_SCREEN, PUPIL_CORE_WORLD_1280x720, ray_angle_deg
from gazeintent.method.gesture import PUPIL_BLINK_EVENT_PADDING, GestureConfig, GestureConfirmer
from gazeintent.method.types import Decision, EyeEvent, EyeEventKind, GazeSample

__all__ = [
    "PupilExport",
    "load_pupil_export",
    "match_intervals",
    "validate_pupil_export",
    "LundRecording",
    "load_lund",
    "validate_lund",
    "gesture_on_real_blinks",
    "main",
]

LUND_RATE = 500.0
LUND_FIXATION = 1
LUND_BLINK = 5
LUND_PURSUIT = 4


# ---------------------------------------------------------------------------------------------
# Pupil Core export
# ---------------------------------------------------------------------------------------------
@dataclass
class PupilExport:
    """A Pupil Player raw-data export: gaze arrays plus Pupil's fixations and blinks."""

    t: np.ndarray
    confidence: np.ndarray
    norm_x: np.ndarray
    norm_y: np.ndarray
    gaze_point_3d: np.ndarray  # (N, 3), mm in world-camera coordinates
    fixations: list[tuple[float, float]]  # Pupil's (start, end) in seconds
    blinks: list[tuple[float, float]]  # Pupil's blink detector (start, end)


def load_pupil_export(folder: Path) -> PupilExport:
    """Read gaze_positions.csv, fixations.csv and blinks.csv of a Pupil Player export."""
    with open(folder / "gaze_positions.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{folder / 'gaze_positions.csv'} holds no gaze")

    def col(name: str) -> np.ndarray:
        return np.array([float(r[name]) if r[name] != "" else np.nan for r in rows])

    g3 = np.stack([col("gaze_point_3d_x"), col("gaze_point_3d_y"), col("gaze_point_3d_z")], axis=1)
    fix: list[tuple[float, float]] = []
    if (folder / "fixations.csv").exists():
        with open(folder / "fixations.csv", newline="") as fh:
            for r in csv.DictReader(fh):
                s = float(r["start_timestamp"])
                fix.append((s, s + float(r["duration"]) / 1000.0))
    blinks: list[tuple[float, float]] = []
    if (folder / "blinks.csv").exists():
        with open(folder / "blinks.csv", newline="") as fh:
            blinks = [(float(r["start_timestamp"]), float(r["end_timestamp"])) for r in csv.DictReader(fh)]
    return PupilExport(col("gaze_timestamp"), col("confidence"), col("norm_pos_x"), col("norm_pos_y"), g3, fix, blinks)


def _iou(a: tuple[float, float], b: tuple[float, float]) -> float:
    inter = max(0.0, min(a[1], b[1]) - max(a[0], b[0]))
    union = max(a[1], b[1]) - min(a[0], b[0])
    return inter / union if union > 0 else 0.0


def match_intervals(
    ours: list[tuple[float, float]], theirs: list[tuple[float, float]], min_iou: float = 0.5
) -> dict[str, float | int | None]:
    """One-to-one matching of two interval lists by temporal IoU (greedy, best pairs first).

    Returns counts, precision (matched/ours), recall (matched/theirs), F1, how many of ours overlap
    any of theirs at all, exact matches (same start and end within 1 µs) and the mean signed
    start/end offsets (ours − theirs, seconds) over the matched pairs.
    """
    pairs = sorted(
        ((_iou(a, b), i, j) for i, a in enumerate(ours) for j, b in enumerate(theirs) if _iou(a, b) >= min_iou),
        reverse=True,
    )
    used_i: set[int] = set()
    used_j: set[int] = set()
    matched: list[tuple[int, int]] = []
    for _, i, j in pairs:
        if i not in used_i and j not in used_j:
            used_i.add(i)
            used_j.add(j)
            matched.append((i, j))
    n_m = len(matched)
    prec = n_m / len(ours) if ours else 0.0
    rec = n_m / len(theirs) if theirs else 0.0
    overlap = sum(any(min(a[1], b[1]) > max(a[0], b[0]) for b in theirs) for a in ours)
    exact = sum(abs(ours[i][0] - theirs[j][0]) < 1e-6 and abs(ours[i][1] - theirs[j][1]) < 1e-6 for i, j in matched)
    return {
        "ours": len(ours),
        "theirs": len(theirs),
        "matched": n_m,
        "exact": int(exact),
        "overlapping": int(overlap),
        "precision": prec,
        "recall": rec,
        "f1": 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0,
        "mean_start_offset_s": float(np.mean([ours[i][0] - theirs[j][0] for i, j in matched])) if matched else None,
        "mean_end_offset_s": float(np.mean([ours[i][1] - theirs[j][1] for i, j in matched])) if matched else None,
        "mean_abs_start_offset_s": float(np.mean([abs(ours[i][0] - theirs[j][0]) for i, j in matched])) if matched else None,
    }


def validate_pupil_export(folder: Path, params: FixationParams | None = None) -> dict[str, object]:
    """Our detector vs Pupil's fixations.csv on one export, with 2-D and with 3-D gaze."""
    rec = load_pupil_export(folder)
    cam = PUPIL_CORE_WORLD_1280x720
    x, y = cam.normalized_to_pixels(rec.norm_x, rec.norm_y)
    ours_2d = detect_fixations(rec.t, x, y, rec.confidence, cam, params)
    ours_3d = detect_fixations_from_rays(rec.t, rec.gaze_point_3d, rec.confidence, params, x=x, y=y)

    def iv(fs: list[Fixation]) -> list[tuple[float, float]]:
        return [(f.start, f.end) for f in fs]

    # How well 2-D gaze + intrinsics reproduce Pupil's 3-D gaze directions (same rays ⇒ same fixations)
    valid = rec.confidence > (params or FixationParams()).min_confidence
    g3 = rec.gaze_point_3d[valid] / np.linalg.norm(rec.gaze_point_3d[valid], axis=1, keepdims=True)
    diff = ray_angle_deg(cam.pixel_to_ray(x[valid], y[valid]), g3)
    return {
        "recording": folder.name,
        "ray_vs_gaze_point_3d_deg": {"median": float(np.median(diff)), "max": float(diff.max()),
                                     "share_below_1e-3_deg": float(np.mean(diff < 1e-3))},
        "samples": int(rec.t.size),
        "valid_samples": int(np.sum(rec.confidence > (params or FixationParams()).min_confidence)),
        "duration_s": float(rec.t[-1] - rec.t[0]),
        "gaze_2d": match_intervals(iv(ours_2d), rec.fixations),
        "gaze_3d": match_intervals(iv(ours_3d), rec.fixations),
        "_intervals": {"ours_2d": iv(ours_2d), "ours_3d": iv(ours_3d), "pupil": rec.fixations},
    }


# ---------------------------------------------------------------------------------------------
# Lund 2013
# ---------------------------------------------------------------------------------------------
@dataclass
class LundRecording:
    """One Lund recording: gaze in screen pixels and both coders' labels."""

    name: str
    stim_type: str
    x: np.ndarray
    y: np.ndarray
    valid: np.ndarray  # False where the signal was lost ((0, 0) or NaN)
    labels: dict[str, np.ndarray]  # coder → per-sample label

    @property
    def t(self) -> np.ndarray:
        """Sample times: index / 500 Hz (the dots files carry no timestamps)."""
        return np.arange(self.x.size) / LUND_RATE


def _read_lund_csv(path: Path) -> np.ndarray:
    with gzip.open(path, "rt") as fh:
        return np.genfromtxt(fh, delimiter=",", skip_header=1)


def load_lund(folder: Path, types: tuple[str, ...] = ("img", "video", "dots"),
              limit: int | None = None) -> list[LundRecording]:
    """Recordings coded by both MN and RA, using the corrected UH29 img file for MN (README)."""
    recs: list[LundRecording] = []
    fixed = {p.name.replace("_FIX_MN", "_MN"): p for p in (folder / "csv" / "fix_by_Zemblys2018").glob("*.csv.gz")}
    for stim in types:
        for mn in sorted((folder / "csv" / "article" / stim).glob("*_MN.csv.gz")):
            ra = mn.with_name(mn.name.replace("_MN.csv.gz", "_RA.csv.gz"))
            if not ra.exists():
                continue
            a_mn = _read_lund_csv(fixed.get(mn.name, mn))
            a_ra = _read_lund_csv(ra)
            n = min(a_mn.shape[0], a_ra.shape[0])
            # TH34_img_vy: MN's file has 2 trailing rows more (t = 0, gaze (0, 0)); the coders share
            # the gaze, so compare on the common prefix and refuse anything else.
            if max(a_mn.shape[0], a_ra.shape[0]) - n > 5:
                raise ValueError(f"{mn.name} and {ra.name} differ in length by more than 5 samples")
            a_mn, a_ra = a_mn[:n], a_ra[:n]
            if not np.allclose(a_mn[:, 3:5], a_ra[:, 3:5], equal_nan=True):
                raise ValueError(f"{mn.name} and {ra.name} hold different gaze")
            x, y = a_mn[:, 3], a_mn[:, 4]
            valid = np.isfinite(x) & np.isfinite(y) & ~((x == 0) & (y == 0))
            recs.append(LundRecording(mn.name.replace("_labelled_MN.csv.gz", ""), stim,
                                      np.where(valid, x, 0.0), np.where(valid, y, 0.0), valid,
                                      {"MN": a_mn[:, 5], "RA": a_ra[:, 5]}))
            if limit is not None and sum(r.stim_type == stim for r in recs) >= limit:
                break
    return recs


def lund_fixation_mask(rec: LundRecording, params: FixationParams | None = None) -> np.ndarray:
    """Per-sample "fixation" from our detector on one Lund recording."""
    conf = rec.valid.astype(float)
    fx = detect_fixations(rec.t, rec.x, rec.y, conf, LUND2013_SCREEN, params)
    return fixation_sample_mask(rec.x.size, fx, rec.valid)


def validate_lund(recs: list[LundRecording], params: FixationParams | None = None,
                  progress: bool = True) -> dict[str, dict[str, float | int]]:
    """Cohen's kappa (fixation vs other, per sample) ours–MN, ours–RA and MN–RA, pooled per type."""
    with needs("validate-fixations' kappa"):
        from sklearn.metrics import cohen_kappa_score

    pooled: dict[str, dict[str, list[np.ndarray]]] = defaultdict(lambda: defaultdict(list))
    for rec in tqdm(recs, desc="Lund 2013", disable=not progress):
        ours = lund_fixation_mask(rec, params)
        mn, ra = rec.labels["MN"] == LUND_FIXATION, rec.labels["RA"] == LUND_FIXATION
        for group in (rec.stim_type, "all"):
            pooled[group]["ours"].append(ours)
            pooled[group]["MN"].append(mn)
            pooled[group]["RA"].append(ra)
            pooled[group]["n"].append(np.array([1]))
        # I-DT cannot tell smooth pursuit from fixation; score also without the samples either
        # coder called pursuit, to separate that known limitation from the rest
        keep = (rec.labels["MN"] != LUND_PURSUIT) & (rec.labels["RA"] != LUND_PURSUIT)
        g = "all_excl_pursuit"
        pooled[g]["ours"].append(ours[keep])
        pooled[g]["MN"].append(mn[keep])
        pooled[g]["RA"].append(ra[keep])
        pooled[g]["n"].append(np.array([1]))
    out: dict[str, dict[str, float | int]] = {}
    for group, cols in pooled.items():
        o, mn, ra = (np.concatenate(cols[k]) for k in ("ours", "MN", "RA"))
        out[group] = {
            "recordings": len(cols["n"]),
            "samples": int(o.size),
            "fixation_share_ours": float(o.mean()),
            "fixation_share_MN": float(mn.mean()),
            "fixation_share_RA": float(ra.mean()),
            "kappa_ours_MN": float(cohen_kappa_score(o, mn)),
            "kappa_ours_RA": float(cohen_kappa_score(o, ra)),
            "kappa_MN_RA": float(cohen_kappa_score(mn, ra)),
        }
    return out


# ---------------------------------------------------------------------------------------------
# The gesture on real blinks
# ---------------------------------------------------------------------------------------------
def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    e = np.diff(np.r_[0, mask.astype(int), 0])
    return list(zip(np.flatnonzero(e == 1).tolist(), np.flatnonzero(e == -1).tolist()))


def _confirm_stream(t: np.ndarray, conf: np.ndarray, config: GestureConfig) -> tuple[int, list[tuple[float, float, str]]]:
    """Selections made on a confidence stream while the person 'looks at object 1' throughout."""
    g = GestureConfirmer(config)
    n = 0
    for ti, ci in zip(t.tolist(), conf.tolist()):
        g.update_decision(Decision(ti, 1, {1: 0.0}, "constant"))
        n += len(g.update_gaze(GazeSample(ti, 0.0, 0.0, ci)))
    return n, g.rejected


def _confirm_events(blinks: list[tuple[float, float]], config: GestureConfig) -> int:
    g = GestureConfirmer(config)
    n = 0
    for s, e in blinks:
        for tt in np.arange(s - 1.0, s, 0.02):
            g.update_decision(Decision(float(tt), 1, {1: 0.0}, "constant"))
        g.update_eye(EyeEvent(s, EyeEventKind.BLINK_ONSET))
        n += len(g.update_eye(EyeEvent(e, EyeEventKind.BLINK_OFFSET)))
    return n


NEON_EYE_STATE_FIELDS = 20  # float32 per sample (neon_scene_phone_clip/README.txt)
NEON_APERTURE_LEFT, NEON_APERTURE_RIGHT = 16, 19


def load_neon_aperture(raw: Path) -> tuple[np.ndarray, np.ndarray]:
    """Neon ``eye_state ps1.raw`` (+ ``.time``) → (UTC ns, eyelid aperture in mm).

    The aperture is the larger of the two eyes', so that "closed" means both eyes closed (a wink
    or one eye's tracking glitch does not count).
    """
    a = np.fromfile(raw, dtype="<f4")
    if a.size % NEON_EYE_STATE_FIELDS:
        raise ValueError(f"{raw} does not hold whole {NEON_EYE_STATE_FIELDS}-float records")
    a = a.reshape(-1, NEON_EYE_STATE_FIELDS)
    t = np.fromfile(raw.with_suffix(".time"), dtype="<i8")
    if t.size != a.shape[0]:
        raise ValueError(f"{raw}: {a.shape[0]} records but {t.size} timestamps")
    return t, np.maximum(a[:, NEON_APERTURE_LEFT], a[:, NEON_APERTURE_RIGHT]).astype(np.float64)


def gesture_on_real_blinks(data: Path, config: GestureConfig | None = None,
                           lund: list[LundRecording] | None = None) -> dict[str, object]:
    """False confirmations on real blinks (worst case: an object is attended all the time)."""
    cfg = config or GestureConfig()
    out: dict[str, object] = {"config": {"min_closure": cfg.min_closure, "max_closure": cfg.max_closure,
                                         "confidence_threshold": cfg.confidence_threshold}}
    rec_a = data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    if rec_a.is_dir():
        rec = load_pupil_export(rec_a)
        n_sel, rejected = _confirm_stream(rec.t, rec.confidence, cfg)
        closures = sorted(round(e - s, 3) for s, e, _ in rejected)
        out["pupil_rec_A_confidence"] = {"closures_s": closures, "selections": n_sel}
        blinks = rec.blinks
        no_padding = GestureConfig(source="blinks", min_closure=cfg.min_closure, max_closure=cfg.max_closure)
        with_padding = GestureConfig(source="blinks", min_closure=cfg.min_closure, max_closure=cfg.max_closure,
                                     event_padding=PUPIL_BLINK_EVENT_PADDING)
        out["pupil_rec_A_blink_events"] = {
            "durations_s": [round(e - s, 3) for s, e in blinks],
            "selections_no_padding": _confirm_events(blinks, no_padding),
            "selections_with_padding": _confirm_events(blinks, with_padding),
            "padding_s": PUPIL_BLINK_EVENT_PADDING,
        }
    neon = data / "neon_demo_recording" / "blinks.csv"
    if neon.exists():
        with open(neon, newline="") as fh:
            nb = [(int(r["start_timestamp_ns"]) / 1e9, int(r["end_timestamp_ns"]) / 1e9) for r in csv.DictReader(fh)]
        out["neon_demo_blink_events"] = {
            "durations_s": [round(e - s, 3) for s, e in nb],
            "selections": _confirm_events(
                nb, GestureConfig(source="blinks", min_closure=cfg.min_closure, max_closure=cfg.max_closure)
            ),
        }
    eye_state = data / "neon_demo_recording" / "raw" / "eye_state ps1.raw"
    if eye_state.exists():
        t_ns, aperture = load_neon_aperture(eye_state)
        acfg = GestureConfig(source="aperture", min_closure=cfg.min_closure, max_closure=cfg.max_closure,
                             aperture_threshold_mm=cfg.aperture_threshold_mm)
        g = GestureConfirmer(acfg)
        n_sel = 0
        for ti, ap in zip((t_ns / 1e9).tolist(), aperture.tolist()):
            g.update_decision(Decision(ti, 1, {1: 0.0}, "constant"))
            n_sel += len(g.update_eye(EyeEvent(ti, EyeEventKind.APERTURE, ap)))
        out["neon_demo_aperture"] = {
            "threshold_mm": acfg.aperture_threshold_mm,
            "closures_s": sorted(round(e - s, 3) for s, e, _ in g.rejected),
            "selections": n_sel,
        }
    if lund:
        loss_closures: list[float] = []
        n_sel = 0
        coded: list[float] = []
        for lund_rec in lund:
            conf = lund_rec.valid.astype(float)
            k, rejected = _confirm_stream(lund_rec.t, conf, cfg)
            n_sel += k
            loss_closures += [e - s for s, e, _ in rejected]
            for coder in ("MN", "RA"):
                coded += [(b - a) / LUND_RATE for a, b in _runs(lund_rec.labels[coder] == LUND_BLINK)]
        lc = np.array(loss_closures)
        cd = np.array(coded)
        out["lund_signal_loss"] = {
            "closures": int(lc.size + n_sel),
            "selections": n_sel,
            "median_s": float(np.median(lc)) if lc.size else None,
            "max_s": float(lc.max()) if lc.size else None,
        }
        out["lund_coded_blinks"] = {
            "episodes": int(cd.size),
            "median_s": float(np.median(cd)) if cd.size else None,
            "share_in_window": float(np.mean((cd >= cfg.min_closure) & (cd <= cfg.max_closure))) if cd.size else None,
        }
    out["min_closure_sweep"] = _sweep(out, cfg.max_closure)
    return out


def _sweep(res: dict[str, Any], max_closure: float) -> dict[str, dict[str, int]]:
    """How many of the real blinks above fall in [m, max_closure] for several lower bounds m."""
    sources: dict[str, list[float]] = {}
    if "pupil_rec_A_confidence" in res:
        sources["rec_A confidence"] = res["pupil_rec_A_confidence"]["closures_s"]
    if "pupil_rec_A_blink_events" in res:
        d = res["pupil_rec_A_blink_events"]["durations_s"]
        sources["rec_A blink events"] = d
        sources["rec_A blink events − padding"] = [x - PUPIL_BLINK_EVENT_PADDING for x in d]
    if "neon_demo_blink_events" in res:
        sources["Neon blink events"] = res["neon_demo_blink_events"]["durations_s"]
    if "neon_demo_aperture" in res:
        sources["Neon aperture"] = res["neon_demo_aperture"]["closures_s"]
    return {
        f"{m:.2f}": {name: int(sum(m <= x <= max_closure for x in xs)) for name, xs in sources.items()}
        for m in (0.25, 0.3, 0.35, 0.4, 0.45, 0.5)
    }


# ---------------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------------
def _fmt(v: object) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def render_markdown(report: dict[str, Any]) -> str:
    """The report as Markdown tables."""
    lines = ["# Baseline validation on real data", ""]
    if "pupil" in report:
        p = report["pupil"]
        lines += [f"## Pupil Core export `{p['recording']}` ({p['samples']} samples, {p['duration_s']:.2f} s)", "",
                  "Our dispersion–duration detector (defaults 1.5°, 80–220 ms, confidence > 0.6) vs Pupil Player's "
                  "fixations.csv; one-to-one matching at temporal IoU ≥ 0.5; offsets are ours − Pupil's.", "",
                  "| gaze input | ours | Pupil | matched | exact | precision | recall | F1 "
                  "| mean start offset [ms] | mean end offset [ms] |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for key, name in (("gaze_2d", "2-D norm_pos → pixels → rays (Pupil Core default intrinsics)"),
                          ("gaze_3d", "3-D gaze_point_3d (what Pupil used)")):
            m = p[key]
            so = None if m["mean_start_offset_s"] is None else 1000 * m["mean_start_offset_s"]
            eo = None if m["mean_end_offset_s"] is None else 1000 * m["mean_end_offset_s"]
            lines.append(f"| {name} | {m['ours']} | {m['theirs']} | {m['matched']} | {m['exact']} | {_fmt(m['precision'])} | "
                         f"{_fmt(m['recall'])} | {_fmt(m['f1'])} | {_fmt(so)} | {_fmt(eo)} |")
        rv = p["ray_vs_gaze_point_3d_deg"]
        lines += ["", f"Rays from 2-D norm_pos through the default intrinsics vs Pupil's 3-D gaze directions (valid samples): "
                  f"median {rv['median']:.2g}°, max {rv['max']:.3g}°, "
                  f"{100 * rv['share_below_1e-3_deg']:.1f} % within 0.001°.", ""]
    if "lund" in report:
        lines += ["## Lund 2013 — fixation vs other, per sample, Cohen's kappa", "",
                  "| stimuli | recordings | samples | fixation share ours / MN / RA | κ ours–MN | κ ours–RA "
                  "| κ MN–RA (ceiling) |",
                  "|---|---|---|---|---|---|---|"]
        for group in ("img", "video", "dots", "all", "all_excl_pursuit"):
            if group in report["lund"]:
                r = report["lund"][group]
                lines.append(f"| {group} | {r['recordings']} | {r['samples']} | {r['fixation_share_ours']:.2f} / "
                             f"{r['fixation_share_MN']:.2f} / {r['fixation_share_RA']:.2f} | {_fmt(r['kappa_ours_MN'])} | "
                             f"{_fmt(r['kappa_ours_RA'])} | {_fmt(r['kappa_MN_RA'])} |")
        lines.append("")
    if "gesture" in report:
        gz = report["gesture"]
        c = gz["config"]
        lines += ["## Eye gesture on real blinks (worst case: an object attended all the time)", "",
                  f"Default GestureConfig: closure accepted in [{c['min_closure']}, {c['max_closure']}] s, "
                  f"closed ⇔ confidence < {c['confidence_threshold']}.", "",
                  "| input | closures / blinks [s] | false confirmations |", "|---|---|---|"]
        if "pupil_rec_A_confidence" in gz:
            r = gz["pupil_rec_A_confidence"]
            longest = ", ".join(f"{x:.3f}" for x in r["closures_s"][-4:])
            lines.append(f"| rec_A confidence < 0.6 ({len(r['closures_s'])} drops) | longest: {longest} | {r['selections']} |")
        if "pupil_rec_A_blink_events" in gz:
            r = gz["pupil_rec_A_blink_events"]
            d = ", ".join(f"{x:.3f}" for x in r["durations_s"])
            lines.append(f"| rec_A Pupil blink events, no padding | {d} | {r['selections_no_padding']} |")
            lines.append(f"| rec_A Pupil blink events, padding {r['padding_s']} s | {d} | {r['selections_with_padding']} |")
        if "neon_demo_blink_events" in gz:
            r = gz["neon_demo_blink_events"]
            lines.append(f"| Neon blink events | {', '.join(f'{x:.3f}' for x in r['durations_s'])} | {r['selections']} |")
        if "neon_demo_aperture" in gz:
            r = gz["neon_demo_aperture"]
            closures = ", ".join(f"{x:.3f}" for x in r["closures_s"])
            lines.append(f"| Neon eyelid aperture < {r['threshold_mm']} mm | {closures} | {r['selections']} |")
        if "lund_signal_loss" in gz:
            r = gz["lund_signal_loss"]
            lines.append(f"| Lund signal loss (0,0) as confidence 0 ({r['closures']} losses) "
                         f"| median {_fmt(r['median_s'])}, max {_fmt(r['max_s'])} | {r['selections']} |")
        if "lund_coded_blinks" in gz:
            r = gz["lund_coded_blinks"]
            lines.append(f"| Lund human-coded blink episodes ({r['episodes']}, both coders) | median {_fmt(r['median_s'])} | "
                         f"{100 * r['share_in_window']:.0f} % in the window |")
        sweep = gz.get("min_closure_sweep", {})
        if sweep:
            names = list(next(iter(sweep.values())).keys())
            lines += ["", "Blinks that would confirm for other lower bounds (upper bound unchanged):", "",
                      "| min_closure [s] | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
            for m, row in sweep.items():
                lines.append(f"| {m} | " + " | ".join(str(row[n]) for n in names) + " |")
        lines.append("")
    return "\n".join(lines)


def _plot_pupil(intervals: dict[str, list[tuple[float, float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = min(s for v in intervals.values() for s, _ in v)
    fig, ax = plt.subplots(figsize=(11, 2.4))
    for row, ivs in enumerate((intervals["pupil"], intervals["ours_3d"], intervals["ours_2d"])):
        ax.broken_barh([(s - t0, e - s) for s, e in ivs], (row - 0.4, 0.8), color=f"C{row}", edgecolor="white")
    ax.set_yticks([0, 1, 2], ["Pupil Player", "ours, 3-D gaze", "ours, 2-D gaze"])
    ax.set_xlabel("time [s]")
    ax.set_title("rec_A fixations: Pupil Player vs our dispersion–duration detector")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent validate-fixations``."""
    parser.description = __doc__.split("\n\n")[0]
    parser.add_argument("--out", type=output_dir, required=True, help="folder for report.json, report.md and the plot")
    parser.add_argument("--data", type=existing_dir, default=None, help=DATA_HELP)
    parser.add_argument("--lund-limit", type=positive_int, default=None,
                        help="use only the first N Lund recordings per stimulus type")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(out: Path, data: Path | None = None, lund_limit: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Compute everything, write ``report.json``/``report.md``/``rec_A_fixations.png`` to ``out``."""
    data = data_dir(data)
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {}
    rec_a = data / "pupil_tutorials_core_export" / "rec_A_fix_blink"
    if rec_a.is_dir():
        report["pupil"] = validate_pupil_export(rec_a)
        _plot_pupil(report["pupil"]["_intervals"], out / "rec_A_fixations.png")
    lund_dir = data / "lund2013_andersson2017"
    lund = load_lund(lund_dir, limit=lund_limit) if lund_dir.is_dir() else []
    if lund:
        report["lund"] = validate_lund(lund, progress=progress)
    report["gesture"] = gesture_on_real_blinks(data, lund=lund)
    serialisable = {k: ({kk: vv for kk, vv in v.items() if not kk.startswith("_")} if isinstance(v, dict) else v)
                    for k, v in report.items()}
    (out / "report.json").write_text(json.dumps(serialisable, indent=2))
    (out / "report.md").write_text(render_markdown(report))
    return report


def main(args: argparse.Namespace) -> int:
    """Run ``gazeintent validate-fixations --out DIR``."""
    try:
        report = run(args.out, args.data, args.lund_limit, progress=not args.no_progress)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(render_markdown(report))
    return 0
