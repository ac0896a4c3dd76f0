"""Plots of the evaluation and the demo (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gazeintent._extras import needs

with needs("the evaluation's plots"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

__all__ = ["kappa_boxplot", "distance_traces", "timeline", "scene_overview"]

METHOD_NAMES = {"emd": "EMD", "emd_px": "EMD (px)", "kl": "KL", "bhattacharyya": "Bhatt", "fixation": "Fix",
                "fixation_online": "Fix (online)", "hitscan": "HitScan"}


def kappa_boxplot(kappa: Mapping[str, Mapping[str, Sequence[float]]], path: Path) -> Path:
    """Fig. 4: Cohen's kappa per object and method, box plots over participants."""
    objects = list(kappa)
    methods = list(next(iter(kappa.values())))
    fig, ax = plt.subplots(figsize=(1.9 * len(objects) + 2, 3.6), dpi=100)
    width = 0.8 / len(methods)
    colors = matplotlib.color_sequences["tab10"]
    for j, m in enumerate(methods):
        pos = [i + (j - (len(methods) - 1) / 2) * width for i in range(len(objects))]
        data = [np.asarray(kappa[o][m], float)[np.isfinite(kappa[o][m])] for o in objects]
        bp = ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True, showfliers=True)
        for patch in bp["boxes"]:
            patch.set_facecolor(colors[j % 10])
            patch.set_alpha(0.75)
        ax.plot([], [], color=colors[j % 10], lw=6, label=METHOD_NAMES.get(m, m))
    ax.set_xticks(range(len(objects)), objects)
    ax.set_ylabel("Cohen's kappa (sample to sample)")
    ax.set_ylim(min(-0.05, ax.get_ylim()[0]), 1.02)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(ncol=len(methods), fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def distance_traces(traces: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """Fig. 5: per object, EMD / KL / Bhattacharyya and the gaze's distance to the box centre
    over the samples of one participant (observation shaded)."""
    objects = list(traces)
    rows = [("emd", "EMD (box diagonals)"), ("kl", "KL (nats)"), ("bhattacharyya", "Bhattacharyya"),
            ("gaze_to_centre_px", "gaze → centre (px)")]
    fig, axes = plt.subplots(len(rows), len(objects), figsize=(3.3 * len(objects), 6.5), dpi=100, sharex="col", squeeze=False)
    for c, o in enumerate(objects):
        tr = traces[o]
        n = np.arange(len(tr["t"]))
        on = np.asarray(tr["label"]) >= 0
        for r, (key, name) in enumerate(rows):
            ax = axes[r][c]
            ax.plot(n, np.asarray(tr[key], float), lw=0.7, color=f"C{r}")
            ax.fill_between(n, 0, 1, where=on, transform=ax.get_xaxis_transform(), color="green", alpha=0.08, lw=0)
            if c == 0:
                ax.set_ylabel(name, fontsize=8)
            ax.tick_params(labelsize=7)
        axes[0][c].set_title(o, fontsize=9)
        axes[-1][c].set_xlabel("sample (200 Hz; green = observing)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def timeline(
    t: Sequence[float],
    series: Mapping[str, Sequence[float]],
    bands: Mapping[str, Sequence[bool]],
    path: Path,
    title: str = "",
    threshold: float | None = None,
) -> Path:
    """A decision timeline: distance curves on top, boolean bands (decisions, reference) below."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 4.2), dpi=100, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    times = np.asarray(t, float)
    for name, v in series.items():
        ax1.plot(times, np.asarray(v, float), lw=0.9, label=name)
    if threshold is not None:
        ax1.axhline(threshold, color="k", ls="--", lw=0.8, label="threshold")
    ax1.legend(fontsize=8)
    ax1.set_ylabel("distance")
    ax1.set_title(title, fontsize=9)
    for j, band in enumerate(bands.values()):
        ax2.fill_between(times, j, j + 0.8, where=np.asarray(band, bool), step="mid", color=f"C{j + 2}", alpha=0.8, lw=0)
    ax2.set_yticks([j + 0.4 for j in range(len(bands))], list(bands), fontsize=8)
    ax2.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def scene_overview(
    image_bgr: np.ndarray,
    boxes: Sequence[tuple[tuple[float, float, float, float], str, str]],
    gaze_xy: np.ndarray,
    gaze_target: Sequence[str | None],
    path: Path,
    title: str = "",
) -> Path:
    """The scene with boxes (coordinates, text, colour key) and gaze points coloured by the
    object the classifier chose (grey = none).

    Each box's text goes above it unless it would cover a text already placed (a ground-truth
    box and the detection of the same object share a top edge): then below the box, then inside
    its top edge. A legend gives the colour of each object and of "no target".
    """
    from matplotlib.patches import Patch, Rectangle

    fig, ax = plt.subplots(figsize=(10, 5.8), dpi=100)
    ax.imshow(image_bgr[:, :, ::-1])
    ax.set_xlim(0, image_bgr.shape[1])
    ax.set_ylim(image_bgr.shape[0], 0)
    names = sorted({b[2] for b in boxes})
    tab10 = matplotlib.color_sequences["tab10"]
    cmap = {n: tab10[i % 10] for i, n in enumerate(names)}
    placed: list[Any] = []
    for (x0, y0, x1, y1), text, key in boxes:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=2, ec=cmap[key]))
        style: dict[str, Any] = {"color": cmap[key], "fontsize": 8,
                                 "bbox": {"facecolor": "white", "alpha": 0.75, "lw": 0, "pad": 1}}
        for y, va in ((y0 - 4, "bottom"), (y1 + 4, "top"), (y0 + 4, "top")):
            t = ax.text(x0, y, text, va=va, **style)
            ext = t.get_window_extent().expanded(1.02, 1.1)  # the figure's (Agg) renderer
            if not any(ext.overlaps(e) for e in placed):
                break
            t.remove()
        else:
            t = ax.text(x0, y0 - 4, text, va="bottom", **style)  # nowhere free: overlap rather than drop
            ext = t.get_window_extent()
        placed.append(ext)
    g = np.asarray(gaze_xy, float)
    cols = [cmap.get(k, (0.5, 0.5, 0.5)) if k is not None else (0.5, 0.5, 0.5) for k in gaze_target]
    ax.scatter(g[:, 0], g[:, 1], s=2, c=cols, alpha=0.5)
    handles = [Patch(color=cmap[n], label=f"{n}: box, and gaze decided on it") for n in names]
    handles.append(Patch(color=(0.5, 0.5, 0.5), label="gaze decided on no object"))
    ax.legend(handles=handles, loc="lower right", fontsize=7, framealpha=0.8)
    ax.set_title(title, fontsize=9)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
