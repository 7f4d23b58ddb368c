"""Reports of a bootstrapping run (paper Tab. I, II, VI and Fig. 5, 6), as Markdown + PNG.

``python -m r900ssl.collect_report run_dir=runs/boot`` (also written after every collect run) writes
``run_dir/report/collect.md``, ``fig5_<stage>.png``, ``fig6_composition.png`` and ``run_dir/collection.json``
(the numbers, in the layout ``r900ssl.study.report.tables`` reads for the study report):

- Tab. II: successful / total episodes per stage, with a 95 % Wilson interval, and how often the
  services' camera-based label agreed with the simulator's ground truth;
- Tab. VI: L1_avg of each composed policy's training set and its subtask-i success rate;
- Tab. I: robot hours per 100 successful episodes (the collection's own clock) and their cost;
- Fig. 5: per stage, trajectories of successful episodes (gripper open/closed), green start positions of
  successful and failed episodes (with L1_avg), and predicted-minus-true pick-up offsets (arrows from
  the true green start to where the policy closed the gripper);
- Fig. 6: start positions of the composed training sets, coloured by source stage.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from r900ssl.collect import balance
from r900ssl.collect.cost import CostRates, collection_cost, cost_table_markdown
from r900ssl.collect.gain import gain_text, stage_gains, start_region, start_region_text
from r900ssl.collect.stages import RunState
from r900ssl.collect.store import StageStore, read_json
from r900ssl.errors import R900Error
from r900ssl.eval.metrics import wilson_interval
from r900ssl.io import atomic_write_json, atomic_write_text, to_plain
from r900ssl.spec import WORKSPACE_HALF

STAGE_ORDER = ("S1", "S2", "S3_12", "S3_12E", "S3_1", "S4", "S5", "S6_45", "S6_45E", "S6_4")
COMPOSED = {
    "S3_12": "pi3_12",
    "S3_12E": "pi3_12E",
    "S3_1": "pi3_1",
    "S6_45": "pi6_45",
    "S6_45E": "pi6_45E",
    "S6_4": "pi6_4",
}
TABLE_I_KEYS = {"S4": "pi4", "S5": "pi5", "S6_4": "pi6_4"}
PAPER_HUMAN_HOURS = 3.8  # Tab. I: a proficient human with keyboard control, per 100 demonstrations
POLICY_COLLECTORS = ("policy", "policy_then_random_drop")
OFFSET_GAIN = 5.0  # Fig. 5 row 3: arrows from the true start show 5x the pick-up offset


def _stages(run_dir: Path) -> list[str]:
    root = run_dir / "stages"
    found = [p.name for p in root.iterdir() if p.is_dir()] if root.is_dir() else []
    return sorted(found, key=lambda s: (STAGE_ORDER.index(s) if s in STAGE_ORDER else 99, s))


def _wilson(k: int, n: int) -> tuple[float, float]:
    return wilson_interval(k, n) if n else (math.nan, math.nan)


def gather(run_dir: str | Path, rates: CostRates | None = None) -> dict[str, Any]:
    """Every number of the report, from the episode files and state.json of ``run_dir``."""
    run_dir = Path(run_dir)
    if not (run_dir / "state.json").exists() and not (run_dir / "stages").is_dir():
        raise R900Error(f"{str(run_dir)!r} is not a collection run folder (no state.json, no stages/)")
    rates = rates or CostRates()
    state = RunState(run_dir)
    stages = {}
    for name in _stages(run_dir):
        store = StageStore(run_dir, name)
        eps = store.summaries()
        n, ok = len(eps), sum(e["success"] for e in eps)
        truth = [e["truth_success"] for e in eps if e["truth_success"] is not None]
        agree = sum(bool(e["truth_success"]) == e["success"] for e in eps if e["truth_success"] is not None)
        seconds = sum(e["robot_seconds"] for e in eps)
        st = state.stage(name)
        train_set = (
            read_json(store.root / "train_set.json") if (store.root / "train_set.json").exists() else None
        )
        collector = _collector(eps)
        hours = seconds / ok * 100 / 3600 if ok else math.inf
        row = collection_cost(name, hours, rates, policy_inference=collector in POLICY_COLLECTORS)
        stages[name] = {
            "episodes": n,
            "successes": ok,
            "rate": ok / n if n else math.nan,
            "wilson": _wilson(ok, n),
            "grasped": sum(e["grasped"] for e in eps),
            "label_agreement": [agree, len(truth)],
            "robot_hours": seconds / 3600,
            "hours_per_100": hours,
            "cost": {
                "hardware": row.hardware,
                "inference": row.inference,
                "labour": row.labour,
                "total": row.total,
            },
            "collector": collector,
            "phase": st.get("phase"),
            "restarts": st.get("restarts", 0),
            "train_l1_avg": train_set["l1_avg"] if train_set else None,
            "train_count": train_set["count"] if train_set else None,
            "dataset_l1_avg": st.get("l1_avg"),
        }
    return {"run_dir": str(run_dir), "stages": stages, "rates": rates.__dict__}


def _collector(eps: list[dict]) -> str | None:
    if not eps:
        return None
    from r900ssl.data.episodes import EpisodeReader

    reader = EpisodeReader(eps[0]["path"])
    return (reader.attrs(reader.names()[0]).get("meta") or {}).get("collector")


def collection_json(numbers: dict[str, Any]) -> dict[str, Any]:
    """The ``collection.json`` layout of ``r900ssl.study.report.tables`` (Tab. I, II, VI of the study report)."""
    st = numbers["stages"]
    table_i = {}
    for stage, key in TABLE_I_KEYS.items():
        if stage in st and st[stage]["successes"]:
            c = st[stage]["cost"]
            table_i[key] = {
                "time_h": st[stage]["hours_per_100"],
                "hardware_usd": c["hardware"],
                "inference_usd": c["inference"],
                "labor_usd": c["labour"],
                "total_usd": c["total"],
            }
    table_ii = {s: [v["successes"], v["episodes"]] for s, v in st.items()}
    extra = {"gains": stage_gains(table_ii)}
    if numbers.get("start_region") is not None:
        extra["start_region"] = numbers["start_region"]
    table_vi = {}
    for stage, key in COMPOSED.items():
        if stage in st:
            v = st[stage]
            k = v["successes"] if stage.startswith("S3") else v["grasped"]  # Tab. VI: subtask-i success
            table_vi[key] = {"l1_avg": v["train_l1_avg"], "success": [k, v["episodes"]]}
    return {"table_i": table_i, "table_ii": table_ii, "table_vi": table_vi, "stages": st, **extra}


def _fmt(x, spec=".2f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def markdown(numbers: dict[str, Any], figures: list[str]) -> str:
    st = numbers["stages"]
    lines = [f"# Paradigm I bootstrapping report: `{numbers['run_dir']}`", ""]
    if numbers.get("start_region") is not None:
        lines += [start_region_text(numbers["start_region"]), ""]
    lines += [
        "## Tab. II: episodes per stage",
        "",
        "| Stage | Success / Total | Rate (95 % CI) | Camera label = sim truth | Service restarts |",
        "|---|---|---|---|---|",
    ]
    for s, v in st.items():
        lo, hi = v["wilson"]
        agree, of = v["label_agreement"]
        lines.append(
            f"| {s} | {v['successes']} / {v['episodes']} | {_fmt(v['rate'], '.3f')} "
            f"[{_fmt(lo, '.3f')}, {_fmt(hi, '.3f')}] | {agree} / {of} | {v['restarts']} |"
        )
    gains = stage_gains({k: (v["successes"], v["episodes"]) for k, v in st.items()})
    if gains:
        lines += ["", *[f"- {gain_text(g)}" for g in gains]]
    lines += [
        "",
        "## Tab. VI: L1_avg of the training set vs subtask-i success rate",
        "",
        "| Policy | Training episodes | L1_avg (m) | Subtask-i success |",
        "|---|---|---|---|",
    ]
    for s, v in st.items():
        if v["train_l1_avg"] is None:
            continue
        k = v["successes"] if v.get("collector") == "policy" and s.startswith(("S2", "S3")) else v["grasped"]
        lines.append(
            f"| pi_{s[1:]} | {v['train_count']} | {_fmt(v['train_l1_avg'], '.4f')} | "
            f"{k} / {v['episodes']} ({_fmt(k / v['episodes'] if v['episodes'] else math.nan, '.3f')}) |"
        )
    from r900ssl.collect.cost import CostRow

    rates = CostRates(**numbers["rates"])
    rows = [
        CostRow(
            f"pi_{s[1:]} ({v['collector']})",
            v["hours_per_100"],
            v["cost"]["hardware"],
            v["cost"]["inference"],
            v["cost"]["labour"],
        )
        for s, v in st.items()
    ]
    rows.append(collection_cost("Human (paper's 3.8 h)", PAPER_HUMAN_HOURS, rates, human_labour=True))
    lines += [
        "",
        "## Tab. I: robot time and cost per 100 successful episodes",
        "",
        (
            "Robot time from the collection's own clock (r900ssl/configs/collect.yaml `clock`: seconds per 10 Hz "
            "step + reset per episode), not wall-clock simulation time. Rates: "
            f"hardware ${rates.hardware_usd_per_h}/h, inference ${rates.inference_usd_per_h}/h (policy "
            f"stages), labour ${rates.labour_usd_per_h}/h."
        ),
        "",
        cost_table_markdown(rows),
    ]
    if figures:
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


# ---- figures ----------------------------------------------------------------------------------------
def _episode_arrays(path: str):
    from r900ssl.data.episodes import EpisodeReader

    r = EpisodeReader(path)
    name = r.names()[0]
    ep = r.load(name, fields=("proprio", "actions"))
    return np.asarray(ep.proprio), r.attrs(name)


def fig5(run_dir: Path, stage: str, out_png: Path, max_traj: int = 50) -> Path:
    """Fig. 5-style panel for one stage: trajectories, start positions, predicted-minus-true offsets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eps = StageStore(run_dir, stage).summaries()
    ok = [e for e in eps if e["success"]]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2))
    lim = (-WORKSPACE_HALF, WORKSPACE_HALF)
    ax = axes[0]
    for e in ok[:max_traj]:
        prop, _ = _episode_arrays(e["path"])
        ax.plot(prop[:, 0], prop[:, 1], lw=0.7, alpha=0.7)
        closed = prop[:, 4] < 0.5
        ax.scatter(prop[~closed, 0], prop[~closed, 1], s=6, facecolors="none", edgecolors="k", lw=0.3)
        ax.scatter(prop[closed, 0], prop[closed, 1], s=6, c="purple")
    ax.set_title(f"{stage}: successful trajectories (o open, • closed)")
    ax = axes[1]
    starts = np.asarray([e["green_start"][:2] for e in eps], float).reshape(-1, 2)
    succ = np.asarray([e["success"] for e in eps], bool)
    ax.scatter(starts[~succ, 0], starts[~succ, 1], s=8, c="0.6", label="failed")
    ax.scatter(starts[succ, 0], starts[succ, 1], s=14, c="tab:green", label="successful")
    l1 = balance.l1_avg(starts) if len(starts) > 1 else 0.0
    ax.set_title(f"green start positions, L1_avg={l1:.4f} m")
    ax.legend(loc="upper right", fontsize=7)
    ax = axes[2]
    for e in ok:
        if e.get("grasp_xy") is None:
            continue
        t, p = np.asarray(e["green_start"][:2]), np.asarray(e["grasp_xy"])
        tip = t + OFFSET_GAIN * (p - t)  # millimetre offsets are invisible at workspace scale
        ax.annotate("", xy=tip, xytext=t, arrowprops={"arrowstyle": "->", "lw": 0.8, "color": "tab:red"})
        ax.scatter(*t, s=6, c="k")
    ax.set_title(f"pick-up minus true start (x{OFFSET_GAIN:g}), successful", fontsize=9)
    for ax in axes:
        ax.set_xlim(lim)
        ax.set_ylim(lim)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def fig6(run_dir: Path, out_png: Path) -> Path | None:
    """Fig. 6-style: the composed training sets of the composed policies, coloured by source stage."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = [
        (s, read_json(StageStore(run_dir, s).root / "train_set.json"))
        for s in _stages(run_dir)
        if (StageStore(run_dir, s).root / "train_set.json").exists()
    ]
    if not sets:
        return None
    fig, axes = plt.subplots(1, len(sets), figsize=(3.6 * len(sets), 3.6), squeeze=False)
    for ax, (stage, rec) in zip(axes[0], sets):
        by_src: dict[str, list] = {}
        for e in rec["episodes"]:
            src = Path(e["path"]).parent.parent.name
            p = e.get("green_start_est") or e["green_start"]
            by_src.setdefault(src, []).append(p[:2])
        for src, pts in sorted(by_src.items()):
            pts = np.asarray(pts, float)
            ax.scatter(pts[:, 0], pts[:, 1], s=10, label=src)
        ax.set_title(f"pi_{stage[1:]}: L1_avg={rec['l1_avg']:.4f}", fontsize=9)
        ax.set_xlim(-WORKSPACE_HALF, WORKSPACE_HALF)
        ax.set_ylim(-WORKSPACE_HALF, WORKSPACE_HALF)
        ax.set_aspect("equal")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def write_report(run_dir: str | Path, cfg=None, figures: bool = True) -> Path:
    """Write report/collect.md (+ PNGs) and collection.json; -> the Markdown path."""
    run_dir = Path(run_dir)
    cost_cfg = None if cfg is None else cfg.get("cost")
    rates = CostRates.from_config(dict(cost_cfg) if cost_cfg is not None else None)
    numbers = gather(run_dir, rates)
    if cfg is not None:
        numbers["start_region"] = start_region(to_plain(cfg.get("sim") or {}))
    out = run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    names = []
    if figures:
        for stage, v in numbers["stages"].items():
            if v["episodes"]:
                names.append(fig5(run_dir, stage, out / f"fig5_{stage}.png").name)
        f6 = fig6(run_dir, out / "fig6_composition.png")
        if f6 is not None:
            names.append(f6.name)
    md = out / "collect.md"
    atomic_write_text(md, markdown(numbers, names))
    atomic_write_json(run_dir / "collection.json", to_plain(collection_json(numbers), finite=True))
    return md


def report_run(run_dir: str | Path, figures: bool = True) -> Path:
    """:func:`write_report` with the cost rates recorded in the run's own ``config.yaml`` (defaults
    when the run has none); -> the Markdown path."""
    cfg_path = Path(run_dir) / "config.yaml"
    cfg = None
    if cfg_path.exists():
        from omegaconf import OmegaConf

        cfg = OmegaConf.load(cfg_path)
    return write_report(run_dir, cfg, figures=figures)
