"""A study's figures (report.py writes the words): improvement over PD against one key, and
over two keys at once. Drawn in the figure workers (analysis/drawing.py)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..analysis.claims import TARGET_IMPROVEMENT
from .report import AT_TARGET, at_last_trial, is_number, label, key_values


def robustness_curve(path: Path, rows: list[dict], key: str, values: list) -> Figure:
    """Improvement at the last trial against one key: median, and the range over the others."""
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    x = np.array(values, float) if all(is_number(v) for v in values) else np.arange(len(values))
    for j in (1, 2):
        groups = [[row[f"improvement_j{j}"] for row in rows if row[f"set:{key}"] == v] for v in values]
        ax.plot(x, [np.median(g) for g in groups], "o-", label=f"joint {j} (median)", color=f"C{j - 1}")
        ax.fill_between(x, [min(g) for g in groups], [max(g) for g in groups], alpha=0.2, color=f"C{j - 1}",
                        label=f"joint {j} (range over the other keys)")
    ax.axhline(TARGET_IMPROVEMENT, color="k", ls="--", lw=1, label=f"{TARGET_IMPROVEMENT:g}×")
    ax.set_yscale("log")
    if not all(is_number(v) for v in values):
        ax.set_xticks(x, [label(v) for v in values], rotation=20, fontsize=8)
    ax.set_xlabel(key)
    ax.set_ylabel("improvement over PD, last trial")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return fig


def heatmap(path: Path, rows: list[dict], x: str, y: str) -> Figure:
    """The smaller joint's improvement at the last trial (median over the other keys: the seeds,
    for one) and the share of points at the target on both joints at the last trial, over two keys."""
    xs, ys = key_values(rows, x), key_values(rows, y)
    improvement, share = np.full((len(ys), len(xs)), np.nan), np.full((len(ys), len(xs)), np.nan)
    for i, vy in enumerate(ys):
        for k, vx in enumerate(xs):
            cell = [r for r in rows if r[f"set:{x}"] == vx and r[f"set:{y}"] == vy]
            if cell:
                improvement[i, k] = np.median([min(r["improvement_j1"], r["improvement_j2"]) for r in cell])
                share[i, k] = np.mean([at_last_trial(r) for r in cell])
    fig = Figure(figsize=(12, 4.8))
    for ax, data, title, fmt in zip(fig.subplots(1, 2), (np.log10(improvement), share),
                                    ("log10 improvement, the smaller joint (median)",
                                     f"share {AT_TARGET} on both joints at the last trial"), ("{:.1f}", "{:.0%}")):
        image = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [label(v) for v in xs], rotation=45, fontsize=8)
        ax.set_yticks(range(len(ys)), [label(v) for v in ys], fontsize=8)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(title, fontsize=10)
        for i in range(len(ys)):
            for k in range(len(xs)):
                if np.isfinite(data[i, k]):
                    ax.text(k, i, fmt.format(data[i, k]), ha="center", va="center", fontsize=7, color="w")
        fig.colorbar(image, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return fig
