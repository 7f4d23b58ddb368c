"""The paper's tables as measured here: which measured result fills which cell, beside the paper's number.

A :class:`PolicyResult` is what one evaluated policy produced (PE, success counts, measured compute).
The table builders (:func:`table_iv`, :func:`table_v`, :func:`table_vii`, and :func:`table_i`,
:func:`table_ii`, :func:`table_vi` for Paradigm I) pick, for every row and column the paper prints,
the result that measures it, or leave the cell empty (:data:`NOT_RUN`, drawn as a grey "–"). Every cell
carries the paper's own number from :mod:`r900ssl.study.report.paper_numbers`; a table the study measured
nothing of is one line naming the studies that fill it (:data:`FILLED_BY`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from r900ssl.study.report.paper_numbers import paper_number
from r900ssl.study.report.stats import wilson_interval

NOT_RUN = "not run"
NOT_APPLICABLE = "n/a for task"
#: The studies (and commands) whose runs fill each of the paper's tables.
FILLED_BY = {
    "IV": "`python -m r900ssl.study +study=cpu_table4` (2 CPU cores) or `+study=paper_table4` (a GPU cluster)",
    "V": "`python -m r900ssl.study +study=paper_table5` (a GPU cluster)",
    "VII": "`python -m r900ssl.study +study=cpu_table7` (2 CPU cores) or `+study=paper_table7` (a GPU cluster)",
    "I": "the collector's whole sequence, `python -m r900ssl.collect output=runs/boot`",
    "II": "`python -m r900ssl.study +study=cpu_paradigm1` (S1, S2) or `python -m r900ssl.collect output=runs/boot` (every stage)",
    "VI": "the collector's whole sequence, `python -m r900ssl.collect output=runs/boot`",
}
SUCCESS_ROWS = ("s_grasping", "s_one", "s_two")
ROW_LABELS = {
    "pe": "PE ↓",
    "s_grasping": "S_grasping ↑",
    "s_one": "S_one ↑",
    "s_two": "S_two ↑",
    "params_m": "Params (M)",
    "pretrain_usd": "Pre-training ($)",
    "policy_usd": "Policy training ($)",
}
ARCH_LABELS = {
    "vit_small": "ViT-S",
    "vit_base": "ViT-B",
    "resnet18": "ResNet18",
    "resnet50": "ResNet50",
    "vit_tiny": "ViT-tiny",
    "resnet_tiny": "ResNet-tiny",
}
OBJECTIVE_LABELS = {"mae": "MAE", "moco_v3": "MoCo", "dino": "DINO"}  # registry name -> the paper's label
UNTRAINED_LABEL = "random init (frozen)"  # an encoder with data: untrained, in place of an objective label


def objective_label(name: str) -> str:
    """The paper's label of an objective (``moco_v3`` -> ``MoCo``); any other objective: its registry name."""
    return OBJECTIVE_LABELS.get(name, name)


@dataclass
class Compute:
    """Measured compute of one step: wall-clock x devices, priced at the study's $/device-hour."""

    step: str
    hours: float  # device-hours = wall-clock hours x devices
    device_kind: str  # "cpu" (cores) or "gpu"
    usd: float
    cpu_s: float | None = None  # CPU seconds the step used (what it would cost alone on a shared machine)

    def text(self) -> str:
        unit = "GPU-h" if self.device_kind == "gpu" else "CPU-core-h"
        return f"{usd(self.usd)} ({self.hours:.3g} {unit})"


@dataclass
class PolicyResult:
    """One evaluated policy: encoder (and what paper cell it stands for), head, PE, success counts."""

    name: str
    policy: str  # bc_gmm | diffusion
    encoder: str  # architecture actually trained here, e.g. vit_tiny
    stands_for: str  # the paper architecture whose cell this fills, e.g. vit_small
    objective: str | None = None  # r900ssl.objectives registry name (mae, moco_v3, dino); None: end to end or untrained
    data: str = "random"  # random | imagenet | untrained (random init, frozen) | scratch (end to end)
    end_to_end: bool = False
    task: str = "stack_extended"
    pe: float | None = None
    success: dict[str, tuple[int, int]] = field(default_factory=dict)  # metric -> (successes, trials)
    params_m: float | None = None
    pretrain: Compute | None = None
    policy_compute: Compute | None = None
    readout: str = "pooled"  # how the head reads the encoder (the policy config's ``readout``)
    input_size: int | None = None  # the encoder's input side (px), when known
    seed_success: dict[str, list[tuple[int, int]]] = field(default_factory=dict)  # metric -> per-seed counts
    encoder_kwargs: dict[str, Any] = field(default_factory=dict)  # a random-init encoder's build arguments

    @property
    def training_seeds(self) -> int:
        """How many trainings (one per training seed) this row's rollouts pool: 1 unless trained per seed."""
        return max([len(v) for v in self.seed_success.values()] or [1])

    @property
    def untrained(self) -> bool:
        """A frozen encoder at random initialisation: the baseline a pre-trained encoder must beat."""
        return self.data == "untrained" and not self.end_to_end

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicyResult:
        d = dict(d)
        d["success"] = {k: (int(v[0]), int(v[1])) for k, v in (d.get("success") or {}).items()}
        d["seed_success"] = {
            k: [(int(a), int(b)) for a, b in v] for k, v in (d.get("seed_success") or {}).items()
        }
        for key in ("pretrain", "policy_compute"):
            if d.get(key) is not None:
                d[key] = Compute(**d[key])
        return cls(**d)


@dataclass
class Cell:
    measured: str  # rendered measured value or NOT_RUN
    paper: str  # the paper's number as printed, or "" where the paper has none
    note: str = ""  # e.g. "vit_tiny for ViT-S"


@dataclass
class Table:
    number: str  # roman numeral of the paper's table
    title: str
    columns: list[str]  # column headers
    rows: list[tuple[str, list[Cell]]]  # (row label, one cell per column)
    notes: list[str] = field(default_factory=list)

    def measured_count(self) -> int:
        """Cells the study measured (neither not run nor inapplicable to its task)."""
        return sum(c.measured not in (NOT_RUN, NOT_APPLICABLE) for _, cells in self.rows for c in cells)


def usd(x: float) -> str:
    return f"${x:,.2f}" if x >= 0.01 or x == 0 else f"${x:.2g}"


def format_rate(successes: int, trials: int) -> str:
    """``0.25 [0.11, 0.47] (5/20)``: rate, 95 % Wilson interval, counts."""
    lo, hi = wilson_interval(successes, trials)
    return f"{successes / trials:.2f} [{lo:.2f}, {hi:.2f}] ({successes}/{trials})"


def seed_counts(result: PolicyResult, metric: str) -> str:
    """``; per training seed 18, 16, 3 of 50`` for a row trained once per seed, else ``""``."""
    counts = result.seed_success.get(metric) or []
    if len(counts) < 2:
        return ""
    trials = {n for _, n in counts}
    if len(trials) == 1:
        return f"; per training seed {', '.join(str(k) for k, _ in counts)} of {trials.pop()}"
    return "; per training seed " + ", ".join(f"{k}/{n}" for k, n in counts)


def _measured(result: PolicyResult | None, row: str) -> str:
    if result is None:
        return NOT_RUN
    if row == "pe":
        return NOT_RUN if result.pe is None else f"{result.pe:.3f}"
    if row in SUCCESS_ROWS:
        if row not in result.success:
            return NOT_APPLICABLE if result.success else NOT_RUN
        return format_rate(*result.success[row]) + seed_counts(result, row)
    if row == "params_m":
        return NOT_RUN if result.params_m is None else f"{result.params_m:.2g}"
    if row == "pretrain_usd":
        if result.end_to_end or result.objective is None:
            return "$0 (none)"
        return result.pretrain.text() if result.pretrain else NOT_RUN
    if row == "policy_usd":
        return result.policy_compute.text() if result.policy_compute else NOT_RUN
    raise KeyError(row)


def _cell(table: str, row: str, column: str, result: PolicyResult | None, metric: str | None = None) -> Cell:
    """The cell at the paper's ``(row, column)``; ``metric`` (default ``row``) is what is measured."""
    paper = paper_number(table, row, column)
    note = ""
    if result is not None and result.encoder != result.stands_for:
        note = f"{result.encoder} for {ARCH_LABELS.get(result.stands_for, result.stands_for)}"
    return Cell(_measured(result, metric or row), paper.text if paper else "", note)


PAPER_READOUT = "pooled"  # the paper's heads read the encoder's pooled vector


def _pick(results: list[PolicyResult], **want: Any) -> PolicyResult | None:
    """The first result with every wanted attribute; read the paper's way unless ``readout`` is wanted."""
    want.setdefault("readout", PAPER_READOUT)
    for r in results:
        if all(getattr(r, k) == v for k, v in want.items()):
            return r
    return None


def _stand_in_notes(cells_results: list[PolicyResult | None]) -> list[str]:
    seen = sorted({(r.encoder, r.stands_for) for r in cells_results if r and r.encoder != r.stands_for})
    return [
        f"Measured with `{enc}` in place of {ARCH_LABELS.get(sf, sf)} (smaller than the paper's model)."
        for enc, sf in seen
    ]


PE_NOTE = (
    "PE here: mean |predicted - true action| over held-out demonstration steps and the 5 action "
    "dimensions, in env units (m for x, y, z; rad for yaw; 0..1 for the gripper). The paper does not "
    "state its units."
)


def _task_notes(picked: list[PolicyResult | None]) -> list[str]:
    tasks = sorted({r.task for r in picked if r})
    notes = [PE_NOTE] if any(r is not None and r.pe is not None for r in picked) else []
    if "stack_two_layer" in tasks:
        notes.append(
            "Measured on two-layer stacking (grasp green, stack on red): S_grasping = green grasped, "
            "S_two = green stacked; S_one (red placed at the centre) does not exist in that task."
        )
    return notes


def table_iv(results: list[PolicyResult]) -> Table:
    """Table IV: MAE / MoCo / DINO on ViT-S, random-exploration frames vs ImageNet, BC-GMM head."""
    keys = [(o, d) for o in ("mae", "moco_v3", "dino") for d in ("random", "imagenet")]  # the paper's columns
    picked = [
        _pick(results, objective=o, data=d, stands_for="vit_small", policy="bc_gmm", end_to_end=False)
        for o, d in keys
    ]
    columns = [f"{objective_label(o)} ViT-S ({'Random' if d == 'random' else 'ImageNet'})" for o, d in keys]
    rows = [
        (ROW_LABELS[row], [_cell("IV", row, f"{o}/{d}", r) for (o, d), r in zip(keys, picked, strict=True)])
        for row in ("pe", *SUCCESS_ROWS)
    ]
    notes = _stand_in_notes(picked) + _task_notes(picked)
    if any(r is None for (o, d), r in zip(keys, picked, strict=True) if d == "imagenet"):
        notes.append(
            "ImageNet columns need local weight files (`imagenet_weights.<objective>=/path`); nothing is "
            "downloaded, so without them those columns stay empty."
        )
    return Table("IV", "Impact of pre-training objectives (ViT-S, BC-GMM)", columns, rows, notes)


def table_v(results: list[PolicyResult]) -> Table:
    """Table V: MoCo on random-exploration frames with ResNet18 / ResNet50 / ViT-S / ViT-B."""
    archs = ("resnet18", "resnet50", "vit_small", "vit_base")
    picked = [
        _pick(results, objective="moco_v3", data="random", stands_for=a, policy="bc_gmm", end_to_end=False)
        for a in archs
    ]
    columns = [f"MoCo {ARCH_LABELS[a]}" for a in archs]
    rows = [
        (ROW_LABELS[row], [_cell("V", row, a, r) for a, r in zip(archs, picked, strict=True)])
        for row in ("params_m", "pe", *SUCCESS_ROWS)
    ]
    return Table(
        "V",
        "Impact of model size on MoCo (BC-GMM)",
        columns,
        rows,
        _stand_in_notes(picked) + _task_notes(picked),
    )


def table_vii(results: list[PolicyResult]) -> Table:
    """Table VII: MoCo ViT-S + BC-GMM vs end-to-end BC (ResNet18 from scratch) vs Diffusion Policy."""
    picks = {
        "moco_vit_small": _pick(
            results,
            objective="moco_v3",
            data="random",
            stands_for="vit_small",
            policy="bc_gmm",
            end_to_end=False,
        ),
        "bc": _pick(results, policy="bc_gmm", end_to_end=True),
        "dp": _pick(results, policy="diffusion"),
    }
    labels = {"moco_vit_small": "MoCo ViT-S", "bc": "BC (end-to-end ResNet18)", "dp": "Diffusion Policy"}
    cols = ("pe", *SUCCESS_ROWS, "pretrain_usd", "policy_usd")
    # The paper prints models as rows here; we keep that orientation.
    rows = [(labels[k], [_cell("VII", k, c, r, metric=c) for c in cols]) for k, r in picks.items()]
    notes = _stand_in_notes(list(picks.values())) + _task_notes(list(picks.values()))
    notes.append(
        "Cost columns are measured: each step's wall-clock x devices, priced at the study's $/device-hour "
        "(paper: A100-hours at $3)."
    )
    return Table(
        "VII", "Cost-effectiveness of random-exploration frames", [ROW_LABELS[c] for c in cols], rows, notes
    )


# ---- Paradigm I (random-action collection) -------------------------------------------------------
TABLE_I_ROWS = {
    "pi4": "π4 (random)",
    "pi5": "π5 (autonomous)",
    "pi6_4": "π6^{4} (composed)",
    "human": "Human",
}
TABLE_I_COLS = {
    "time_h": "Time (h)",
    "hardware_usd": "Hardware ($)",
    "inference_usd": "Inference ($)",
    "labor_usd": "Human labour ($)",
    "total_usd": "Total ($)",
}
TABLE_II_ROWS = ("S1", "S2", "S3_12", "S3_12E", "S3_1", "S4", "S5", "S6_45", "S6_45E", "S6_4")
TABLE_VI_COLS = ("pi3_12", "pi3_12E", "pi3_1", "pi6_45", "pi6_45E", "pi6_4")


def _num(x: Any, fmt: str) -> str:
    return NOT_RUN if x is None else format(x, fmt)


def table_i(collection: dict[str, Any] | None) -> Table:
    """Table I: time and cost per 100 successful episodes. ``collection["table_i"][row][col]``."""
    measured = (collection or {}).get("table_i", {})
    rows = []
    for key, label in TABLE_I_ROWS.items():
        cells = []
        for col in TABLE_I_COLS:
            p = paper_number("I", key, col)
            cells.append(Cell(_num(measured.get(key, {}).get(col), ".2f"), p.text if p else ""))
        rows.append((label, cells))
    notes = ["Human row: the paper's measurement; the simulator has no human demonstrator."]
    return Table(
        "I", "Cost of 100 successful episodes (Paradigm I)", list(TABLE_I_COLS.values()), rows, notes
    )


def table_ii(collection: dict[str, Any] | None) -> Table:
    """Table II: successful / total episodes per stage. ``collection["table_ii"][stage] = [succ, total]``."""
    measured = (collection or {}).get("table_ii", {})
    rows = []
    for stage in TABLE_II_ROWS:
        m = measured.get(stage)
        ps, pt = paper_number("II", stage, "success"), paper_number("II", stage, "total")
        cells = [
            Cell(NOT_RUN if m is None else f"{m[0]} / {m[1]}", f"{ps.text} / {pt.text}"),
            Cell(NOT_RUN if m is None else format_rate(int(m[0]), int(m[1])), f"{ps.value / pt.value:.3f}"),
        ]
        rows.append((stage, cells))
    return Table(
        "II", "Episodes per collection stage (Paradigm I)", ["Success / Total", "Success rate"], rows
    )


def table_vi(collection: dict[str, Any] | None) -> Table:
    """Table VI: L1_avg and success rate per composed policy. ``collection["table_vi"][policy]``."""
    measured = (collection or {}).get("table_vi", {})
    rows = []
    for row, label in (("l1_avg", "L1_avg"), ("success_rate", "Success rate")):
        cells = []
        for col in TABLE_VI_COLS:
            m = measured.get(col, {})
            p = paper_number("VI", row, col)
            if row == "l1_avg":
                text = _num(m.get("l1_avg"), ".4f")
            else:
                text = NOT_RUN if m.get("success") is None else format_rate(*m["success"])
            cells.append(Cell(text, p.text if p else ""))
        rows.append((label, cells))
    return Table("VI", "L1_avg of training sets vs success (Paradigm I)", list(TABLE_VI_COLS), rows)


def _in_paper_tables(result: PolicyResult) -> bool:
    """Whether ``result`` is of a kind the paper's policy tables (IV, V, VII) have cells for: the paper's
    heads on the paper's objectives, or end to end."""
    heads = ("bc_gmm", "diffusion")
    return (result.policy in heads and result.readout == PAPER_READOUT
            and (result.end_to_end or result.objective in OBJECTIVE_LABELS))


def result_label(result: PolicyResult) -> str:
    """``MoCo ViT-tiny + bc_gmm``: objective label ("random init (frozen)" for an untrained encoder,
    "end to end" for one trained with the head), architecture, head."""
    if result.untrained:
        source = UNTRAINED_LABEL
        if result.encoder_kwargs.get("pos_embed") == "sincos":  # the control of MAE's and MoCo v3's embedding
            source = source[:-1] + ", sin-cos position embedding)"
    elif result.end_to_end or result.objective is None:
        source = "end to end"
    else:
        source = objective_label(result.objective)
    return f"{source} {ARCH_LABELS.get(result.encoder, result.encoder)} + {result.policy}"


def table_other(results: list[PolicyResult]) -> Table | None:
    """Results that no paper table shows (an objective or head added to the registries, a random-init
    encoder, a readout other than the paper's pooled vector): one row each, with the same measured columns as Table VII and no paper number. ``None``
    when there are none."""
    others = [r for r in results if not _in_paper_tables(r)]
    if not others:
        return None
    cols = ("pe", *SUCCESS_ROWS, "params_m", "pretrain_usd", "policy_usd")
    rows = [(f"{r.name}: {result_label(r)}", [Cell(_measured(r, c), "") for c in cols]) for r in others]
    notes = _stand_in_notes(others) + _task_notes(others)
    if any(r.untrained for r in others):
        notes.append(
            f"{UNTRAINED_LABEL}: the same architecture with the weights it is built with from the study's "
            "seed, never trained, frozen under the head: what the encoder contributes before pre-training."
        )
    notes.append("Measured here; the paper has no number for these rows.")
    return Table("extra", "Other measured policies (outside the paper's tables)", [ROW_LABELS[c] for c in cols], rows, notes)


def study_tables(results: list[PolicyResult], collection: dict[str, Any] | None = None) -> list[Table]:
    """Every table the report promises, in the paper's order of importance for this toolkit, then one for
    the results outside the paper's tables (when there are any)."""
    tables = [table_iv(results), table_v(results), table_vii(results), table_i(collection), table_ii(collection),
              table_vi(collection)]  # fmt: skip
    other = table_other(results)
    return tables + ([other] if other is not None else [])
