"""The report's figures, drawn with matplotlib (Agg) into PNG files.

- :func:`training_curves`: loss against step from each trainer's ``metrics.csv``.
- :func:`success_map`: where the cubes started in each evaluation rollout and how it ended (the paper
  saw MoCo's failures cluster in one corner of the workspace, Sec. V-C).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from r900ssl.spec import WORKSPACE_HALF


def read_curve(csv_path: str | Path, x: str = "step", y: str = "loss") -> tuple[list[float], list[float]]:
    """The ``(x, y)`` columns of a metrics CSV, skipping rows where either is missing or not finite."""
    xs, ys = [], []
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                xv, yv = float(row[x]), float(row[y])
            except (KeyError, TypeError, ValueError):
                continue
            if math.isfinite(xv) and math.isfinite(yv):
                xs.append(xv)
                ys.append(yv)
    return xs, ys


def training_curves(
    curves: Mapping[str, str | Path], out_png: str | Path, title: str, y: str = "loss"
) -> Path | None:
    """One panel per run: ``y`` against step. Returns None when no CSV had any point to draw."""
    data = {name: read_curve(path, y=y) for name, path in curves.items() if Path(path).exists()}
    data = {k: v for k, v in data.items() if v[0]}
    if not data:
        return None
    n = len(data)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax, (name, (xs, ys)) in zip(axes.flat, data.items(), strict=False):
        ax.plot(xs, ys, lw=1.2)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("step")
        ax.set_ylabel(y)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return Path(out_png)


def success_map(
    rollouts: Sequence[Mapping[str, Any]], out_png: str | Path, title: str, metrics: Sequence[str]
) -> Path | None:
    """Start positions of every rollout, coloured by the furthest stage it reached.

    Each rollout needs ``red_start`` and ``green_start`` (x, y[, z] in metres) and a boolean per name in
    ``metrics`` (ordered from first stage to last, e.g. ``s_grasping, s_one, s_two``).
    """
    if not rollouts:
        return None
    colours = ["#d62728", "#ff7f0e", "#bcbd22", "#2ca02c"][-(len(metrics) + 1) :]
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 4.0))
    for ax, cube in zip(axes, ("red_start", "green_start"), strict=True):
        for r in rollouts:
            reached = 0
            for m in metrics:
                if not r.get(m):
                    break
                reached += 1
            x, y = r[cube][0], r[cube][1]
            ax.scatter(x * 100, y * 100, c=colours[reached], s=45, edgecolors="k", linewidths=0.5)
        lim = WORKSPACE_HALF * 100
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
        ax.set_title(f"{cube.split('_')[0]} cube start", fontsize=9)
        ax.grid(alpha=0.3)
    labels = ["failed", *[f"reached {m}" for m in metrics]]
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, markeredgecolor="k") for c in colours]
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return Path(out_png)
