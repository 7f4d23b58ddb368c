"""Evaluation outputs in the run folder: ``results.json``, ``results.md`` and the success map PNG.

The success map answers the paper's observation that MoCo policies' failures "cluster in one corner"
(R900 Sec. V-C): every rollout's cube start positions drawn in the 15 cm x 15 cm workspace, coloured
by outcome, one panel per metric.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from r900ssl.io import atomic_write_json, atomic_write_text, to_plain
from r900ssl.spec import ACTION_NAMES, WORKSPACE_HALF

OK_COLOUR, FAIL_COLOUR = "#2ca02c", "#d62728"


def _fmt_rate(r: dict | None) -> str:
    if r is None:
        return "n/a"
    return f"{r['rate']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}] ({r['successes']}/{r['trials']})"


def markdown_table(results: dict[str, Any]) -> str:
    """One Markdown page: PE (env units, per dimension) and success rates with 95 % Wilson intervals."""
    lines = [f"# Evaluation: {results.get('policy', 'policy')}", ""]
    pe = results.get("pe")
    if pe:
        dims = list(pe["per_dim"]) or list(ACTION_NAMES)  # the simulator's x..gripper, or a0, a1, ... of other data
        lines += ["## Prediction error (held-out demonstrations)", "",
                  f"PE = mean |predicted - demonstrated action| over {pe['n']} steps, in {pe['units']}.", "",
                  "| PE | " + " | ".join(dims) + (" | PE (normalised) |" if "pe_normalized" in pe else " |"),
                  "|---" * (len(dims) + 1 + ("pe_normalized" in pe)) + "|",
                  f"| {pe['pe']:.4f} | " + " | ".join(f"{pe['per_dim'][n]:.4f}" for n in dims)
                  + (f" | {pe['pe_normalized']:.4f} |" if "pe_normalized" in pe else " |"), ""]
    succ = results.get("success")
    if succ:
        names = list(succ["metrics"])
        lines += [
            f"## Success ({succ['task']}, {succ['n_completed']} rollouts, seed {succ.get('seed')})",
            "",
            "Rate [95 % Wilson interval] (successes/trials).",
            "",
            "| " + " | ".join(names) + " |",
            "|---" * len(names) + "|",
            "| " + " | ".join(_fmt_rate(succ["metrics"][n]) for n in names) + " |",
            "",
        ]
        if succ["crashed"]:
            lines += [f"{succ['n_crashed']} rollout(s) crashed and are excluded from the rates:", ""]
            lines += [f"- seed {c['seed']}: {c['error']}" for c in succ["crashed"]] + [""]
        if succ.get("success_map"):
            lines += [f"![success map]({os.path.basename(succ['success_map'])})", ""]
    return "\n".join(lines)


def plot_success_map(success: dict[str, Any], path: str | os.PathLike) -> Path:
    """Start positions of every rollout (circle: green cube, square: red cube, joined by a line),
    green where the metric succeeded and red where it failed; one panel per metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(success["metrics"])
    fig, axes = plt.subplots(1, len(names), figsize=(3.4 * len(names), 3.6), squeeze=False)
    cm = 100.0  # plot in centimetres
    for ax, name in zip(axes[0], names):
        for r in success["rollouts"]:
            colour = OK_COLOUR if r[name] else FAIL_COLOUR
            (gx, gy), (rx, ry) = r["green_start"], r["red_start"]
            ax.plot([gx * cm, rx * cm], [gy * cm, ry * cm], color=colour, alpha=0.35, lw=0.8)
            ax.scatter([gx * cm], [gy * cm], marker="o", s=30, color=colour, edgecolor="k", lw=0.4)
            ax.scatter([rx * cm], [ry * cm], marker="s", s=26, color=colour, edgecolor="k", lw=0.4)
        half = WORKSPACE_HALF * cm
        ax.add_patch(matplotlib.patches.Rectangle((-half, -half), 2 * half, 2 * half, fill=False, lw=1.0))
        ax.plot([0], [0], marker="+", color="k", ms=8)
        rate = success["metrics"][name]
        title = name if rate is None else f"{name}: {rate['successes']}/{rate['trials']}"
        ax.set(
            title=title,
            xlim=(-half * 1.08, half * 1.08),
            ylim=(-half * 1.08, half * 1.08),
            aspect="equal",
            xlabel="x (cm)",
            ylabel="y (cm)",
        )
    fig.suptitle(
        f"{success['task']}: starts (o green cube, \u25a1 red cube); green = success, red = failure",
        fontsize=8,
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_results(run_dir: str | os.PathLike, results: dict[str, Any]) -> dict[str, Path]:
    """Write ``results.json`` and ``results.md`` (and ``success_map.png`` if rollouts ran) into ``run_dir``."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    if results.get("success") and results["success"]["rollouts"]:
        paths["success_map"] = plot_success_map(results["success"], run_dir / "success_map.png")
        results["success"]["success_map"] = str(paths["success_map"])
    paths["json"] = run_dir / "results.json"
    atomic_write_json(paths["json"], to_plain(results, finite=True), sort_keys=False)
    paths["markdown"] = run_dir / "results.md"
    atomic_write_text(paths["markdown"], markdown_table(results))
    return paths
