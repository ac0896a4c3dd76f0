"""``gazeintent replay``: summarise, plot, re-run or render a session bag written by
``gazeintent run --record`` (the bag itself is :mod:`gazeintent.adapters.recording`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from gazeintent.adapters.recording import BagItem, BagReader, SourceEvent, annotated_video, rerun
from gazeintent.apps.cli_args import existing_dir, output_file
from gazeintent.method.types import Decision, EyeEvent, EyeEventKind, GazeSample, Selection

# -- gazeintent replay -------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent replay``."""
    parser.add_argument("bag", type=existing_dir, help="a bag written by 'gazeintent run --record'")
    parser.add_argument("--timeline", action="store_true",
                        help="print every blink, target change and selection in time order")
    parser.add_argument("--plot", type=output_file, default=None, metavar="PNG",
                        help="save a timeline plot (gaze x/y, blinks, decisions, selections)")
    parser.add_argument("--rerun", action="store_true",
                        help="recompute decisions and selections from the recorded frames, boxes and gaze "
                             "(the classifier of --method + the gesture) and compare them with the recorded ones")
    parser.add_argument("--video", type=Path, default=None, metavar="MP4",
                        help="write the recorded frames with the recorded gaze (and 0.5 s trail), boxes (those "
                             "detected on each frame), decisions, selections and the gesture state (recomputed "
                             "with --gesture) drawn on them as an H.264 MP4")
    from gazeintent.method.classifiers import METHODS

    parser.add_argument("--method", default="recorded", choices=("recorded", "default", *METHODS),
                        help="classifier of --rerun: recorded (the default: the method named in the bag's decisions, "
                             "'model' for a default 'gazeintent run'), default (gazeintent.default_classifier) or any "
                             "name of gazeintent.method.classifiers.METHODS. The methods working in degrees use the "
                             "world camera the bag records (camera_info: sessions from a Neon, a recording or the simulator); "
                             "without it a nominal pinhole of the frame size, as 'run' does for a Pupil Capture source")
    parser.add_argument("--measure", default="emd", choices=("emd", "kl", "bhattacharyya"),
                        help="GazeEMD's distance with --method emd (default emd)")
    parser.add_argument("--gesture", default="confidence", choices=("confidence", "blinks", "aperture"),
                        help="closed-eye evidence used by --rerun and for the gesture state of --video "
                             "(default confidence)")


def rerun_method(items: list[BagItem], method: str = "recorded") -> str:
    """The classifier name (for :func:`gazeintent.apps.live.run_classifier`) a re-run of ``items``
    uses: ``method`` itself, or for "recorded" the method named by the bag's first decision
    (``default`` when the bag holds none)."""
    if method != "recorded":
        return method
    recorded = next((it.method for it in items if isinstance(it, Decision)), None)
    return recorded or "default"


def _summary(items: list[BagItem]) -> dict[str, Any]:
    kinds: dict[str, list[float]] = {}
    for it in items:
        kinds.setdefault(type(it).__name__, []).append(it.timestamp)
    return {k: (len(v), min(v), max(v)) for k, v in kinds.items()}


def _timeline(items: list[BagItem]) -> list[tuple[float, str]]:
    out: list[tuple[float, str]] = []
    last_target: object = object()
    for it in items:
        if isinstance(it, EyeEvent) and it.kind is not EyeEventKind.APERTURE:
            out.append((it.timestamp, it.kind.value))
        elif isinstance(it, Decision) and it.target != last_target:
            last_target = it.target
            out.append((it.timestamp, f"looks at {it.target} ({it.label})" if it.target is not None
                        else "looks at nothing"))
        elif isinstance(it, SourceEvent):
            out.append((it.timestamp, f"source {it.kind}: {it.detail}"))
        elif isinstance(it, Selection):
            out.append((it.timestamp, f"SELECTED track {it.track_id} ({it.label}), closure "
                                      f"{it.closure_end - it.closure_start:.2f} s"))
    return sorted(out, key=lambda r: r[0])


def _plot(items: list[BagItem], out: Path, title: str = "") -> None:
    """Timeline of a session: gaze x/y on top, the decision's target below, eye closures shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    gaze = [g for g in items if isinstance(g, GazeSample)]
    t0 = min((it.timestamp for it in items), default=0.0)
    fig, ax = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    if gaze:
        t = np.array([g.timestamp for g in gaze]) - t0
        ax[0].plot(t, [g.x for g in gaze], lw=0.8, label="gaze x")
        ax[0].plot(t, [g.y for g in gaze], lw=0.8, label="gaze y")
    ax[0].set_ylabel("gaze in the world frame (px)")
    onset = None
    blinks = 0
    for it in items:
        if isinstance(it, EyeEvent) and it.kind is EyeEventKind.BLINK_ONSET:
            onset = it.timestamp
        elif isinstance(it, EyeEvent) and it.kind is EyeEventKind.BLINK_OFFSET and onset is not None:
            for a in ax:
                a.axvspan(onset - t0, it.timestamp - t0, color="0.85", lw=0)
            onset = None
            blinks += 1
    sels = [s for s in items if isinstance(s, Selection)]
    for s in sels:  # the closure that confirmed each selection
        for a in ax:
            a.axvspan(s.closure_start - t0, s.closure_end - t0, color="tab:red", alpha=0.12, lw=0)
    dec = [d for d in items if isinstance(d, Decision)]
    ids = sorted({d.target for d in dec if d.target is not None} | {s.track_id for s in sels})
    names: dict[int, str] = {}
    for d in dec:
        if d.target is not None and d.label:
            names.setdefault(d.target, d.label)
    for s in sels:
        names.setdefault(s.track_id, s.label)
    if dec:
        ax[1].step([d.timestamp - t0 for d in dec], [-1 if d.target is None else d.target for d in dec],
                   where="post", lw=1.0, color="tab:blue", label="target of the decision")
    for k, s in enumerate(sels):
        ax[1].axvline(s.timestamp - t0, color="tab:red", ls="--", lw=1.0, label="selection" if k == 0 else None)
        ax[1].annotate(s.label, (s.timestamp - t0, s.track_id), color="tab:red", fontsize=8,
                       xytext=(3, 3), textcoords="offset points")
    ax[1].set_yticks([-1, *ids], ["none", *(f"#{i} {names.get(i, '')}".strip() for i in ids)])
    ax[1].set_ylim(-1.5, (max(ids) if ids else 0) + 1.0)
    ax[1].set_ylabel("looks at (track)")
    ax[1].set_xlabel(f"time since the first item (s; t0 = {t0:.3f} s on the eye-tracker clock)")
    extra = []
    if blinks:
        extra.append(Patch(color="0.85", label="eyes closed (blink onset → offset)"))
    if sels:
        extra.append(Patch(color="tab:red", alpha=0.25, label="eye closure that confirmed a selection"))
    h0, l0 = ax[0].get_legend_handles_labels()
    if h0 or extra:
        ax[0].legend(handles=[*h0, *extra], loc="upper right", fontsize=8)
    h1, _ = ax[1].get_legend_handles_labels()
    if h1:
        ax[1].legend(loc="center right", fontsize=8)
    fig.suptitle(title or "session timeline: gaze, eye closures, decisions and selections", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    """Print a bag's summary (and timeline / plot)."""
    from rich.console import Console
    from rich.markup import escape  # error messages quote paths and may contain [brackets]
    from rich.table import Table

    console = Console()
    try:
        reader = BagReader(args.bag)
    except FileNotFoundError as e:
        console.print(f"[red]{escape(str(e))}[/red]")
        return 1
    items = list(BagReader(args.bag, decode=False))  # images are streamed by --video / --rerun below
    table = Table(title=f"{args.bag}")
    for col in ("items", "count", "first (s)", "span (s)", "rate (Hz)"):
        table.add_column(col)
    for kind, (n, a, b) in _summary(items).items():
        span = b - a
        table.add_row(kind, str(n), f"{a:.3f}", f"{span:.3f}", f"{(n - 1) / span:.1f}" if span > 0 else "-")
    console.print(table)
    if args.timeline:
        t0 = min((it.timestamp for it in items), default=0.0)
        for t, what in _timeline(items):
            console.print(f"{t - t0:9.3f}  {what}")
    if args.plot is not None:
        _plot(items, args.plot, title=f"{args.bag.name}: gaze, eye closures, decisions and selections")
        console.print(f"plot written to {args.plot}")
    if getattr(args, "video", None) is not None:
        try:
            n = annotated_video(args.bag, args.video, items=items, gesture=args.gesture, progress=True)
        except (RuntimeError, ValueError) as e:
            console.print(f"[red]cannot write the video: {e}[/red]")
            return 1
        console.print(f"annotated video ({n} frames) written to {args.video}")
    if getattr(args, "rerun", False):
        from gazeintent.apps.live import run_classifier
        from gazeintent.method.gesture import GestureConfig, GestureConfirmer

        method = rerun_method(items, getattr(args, "method", "recorded"))
        try:
            camera = reader.camera()
            res = rerun(iter(reader), run_classifier(method, args.measure, camera),
                        GestureConfirmer(GestureConfig(source=args.gesture, on_backwards="skip")))
        except (RuntimeError, ValueError) as e:
            console.print(f"[red]cannot re-run: {escape(str(e))}[/red]")
            return 1
        shown = args.measure if method == "emd" else method
        seen = camera.name if camera is not None else "none recorded: a nominal pinhole of the frame size"
        console.print(f"re-run ({shown}; world camera: {escape(seen)}): {len(res.decisions)} decisions, "
                      f"agreement with the recorded ones {res.agreement:.1%}; "
                      f"selections recorded {[s.label for s in res.recorded_selections]}, "
                      f"re-run {[s.label for s in res.selections]}")
    return 0
