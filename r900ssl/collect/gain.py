"""Did bootstrapping help? A policy stage's success against its random stage, and where episodes started.

Paradigm I's claim (paper Tab. II) is that pi_2, trained on S1's random successes, grasps more often
than S1's random actions do: :func:`stage_gains` compares each policy stage with the random stage of
the same subtask (S2 with S1; S5 with S4) by its 95 % Wilson interval against the random rate, the
stricter disjoint-interval criterion and a two-sided Fisher exact test. Such a gain only says
something when the cubes start anywhere in the workspace: :func:`start_region` lists the collector's
settings that narrow the starts or the random pick-ups (beyond the paper's protocol).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from r900ssl.eval.metrics import fisher_exact_p, format_p, wilson_interval

BASELINES = {"S2": "S1", "S5": "S4"}  # policy stage -> the random stage of the same subtask
NARROWING = ("green_region", "red_start", "random_sample_half")  # sim keys that narrow the starts or picks


def stage_gains(table_ii: Mapping[str, tuple[int, int] | list[int]]) -> list[dict[str, Any]]:
    """One comparison per policy stage whose random stage was run too (both with episodes)."""
    out = []
    for stage, base in BASELINES.items():
        if stage not in table_ii or base not in table_ii:
            continue
        (k, n), (kb, nb) = (int(v) for v in table_ii[stage]), (int(v) for v in table_ii[base])
        if not n or not nb:
            continue
        lo, hi = wilson_interval(k, n)
        blo, bhi = wilson_interval(kb, nb)
        out.append({
            "stage": stage, "baseline": base, "successes": [k, n], "baseline_successes": [kb, nb],
            "interval": [lo, hi], "baseline_interval": [blo, bhi], "baseline_rate": kb / nb,
            "above_rate": lo > kb / nb, "disjoint": lo > bhi, "fisher_p": fisher_exact_p(k, n, kb, nb),
        })  # fmt: skip
    return out


def gain_text(g: Mapping[str, Any]) -> str:
    """``S2 12/60 = 0.20 [0.12, 0.32] vs S1's random rate 50/1652 = 0.030: its interval lies above that
    rate (intervals disjoint); Fisher p < 0.0001.``"""
    (k, n), (kb, nb) = g["successes"], g["baseline_successes"]
    lo, hi = g["interval"]
    if g["above_rate"]:
        verdict = "its interval lies above that rate" + (
            " (intervals disjoint)" if g["disjoint"] else " (the random rate's own interval overlaps it)"
        )
    else:
        verdict = "its interval does not lie above that rate"
    return (
        f"{g['stage']} {k}/{n} = {k / n:.2f} [{lo:.2f}, {hi:.2f}] vs {g['baseline']}'s random rate "
        f"{kb}/{nb} = {kb / nb:.3f}: {verdict}; Fisher p {format_p(g['fisher_p'])}."
    )


def start_region(sim: Mapping[str, Any] | None) -> dict[str, Any]:
    """``{"full": bool, "narrowed_by": {key: value}}`` from the collector's ``sim`` settings."""
    narrowed = {k: sim[k] for k in NARROWING if sim and sim.get(k) is not None}
    return {"full": not narrowed, "narrowed_by": narrowed}


def start_region_text(region: Mapping[str, Any]) -> str:
    if region["full"]:
        return "Start region: the full workspace (the environment's default starts and random pick-ups)."
    keys = ", ".join(f"`sim.{k}={v}`" for k, v in region["narrowed_by"].items())
    return (
        f"Start region: **narrowed** by {keys} (beyond the paper's protocol: the rates are not the "
        "full workspace's)."
    )
