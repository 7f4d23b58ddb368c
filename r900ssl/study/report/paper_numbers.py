"""The R900 paper's own numbers, transcribed once, each tagged with its table, row and column.

Source: the paper's LaTeX (``tab:cost_effectiveness_paradigm_1`` = Table I, ``tab:data_overview`` =
Table II, ``tab:data_composition`` = Table VI, ``table:architecture`` = Table IV, ``table:size`` =
Table V, ``table:cost_effectiveness_paradigm2`` = Table VII). Success rates are fractions of 20 trials
(Tables IV, V, VII) or 100 trials (Table VI); PE is in the paper's (unstated, normalised) action units;
costs are US dollars; Table VII's GPU hours were A100-40GB hours at $3/h.

The report prints these beside the numbers measured here; nothing in the toolkit computes them.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperNumber:
    table: str  # roman numeral, as the paper numbers its tables
    row: str
    column: str
    value: float
    text: str  # exactly as printed in the paper


def _n(table: str, row: str, column: str, text: str) -> PaperNumber:
    return PaperNumber(table, row, column, float(text), text)


# Table IV: impact of the pre-training objective, ViT-S, on random-exploration frames and ImageNet.
# Columns "<objective>/<data>"; BC-GMM head, extended stacking, 20 trials.
_TABLE_IV = {
    "pe": {"mae/random": "0.158", "mae/imagenet": "0.048", "moco_v3/random": "0.032", "moco_v3/imagenet": "0.037",
           "dino/random": "0.114", "dino/imagenet": "0.253"},
    "s_grasping": {"mae/random": "0", "mae/imagenet": "0.95", "moco_v3/random": "0.8", "moco_v3/imagenet": "0.95",
                   "dino/random": "0", "dino/imagenet": "0"},
    "s_one": {"mae/random": "0", "mae/imagenet": "0.95", "moco_v3/random": "0.8", "moco_v3/imagenet": "0.95",
              "dino/random": "0", "dino/imagenet": "0"},
    "s_two": {"mae/random": "0", "mae/imagenet": "0.45", "moco_v3/random": "0.25", "moco_v3/imagenet": "0.25",
              "dino/random": "0", "dino/imagenet": "0"},
}  # fmt: skip

# Table V: impact of model size on MoCo (random-exploration frames), BC-GMM head. Params in millions.
_TABLE_V = {
    "params_m": {"resnet18": "16", "resnet50": "35", "vit_small": "43", "vit_base": "108"},
    "pe": {"resnet18": "0.033", "resnet50": "0.038", "vit_small": "0.032", "vit_base": "0.029"},
    "s_grasping": {"resnet18": "0.6", "resnet50": "0.25", "vit_small": "0.8", "vit_base": "0.15"},
    "s_one": {"resnet18": "0.5", "resnet50": "0.15", "vit_small": "0.8", "vit_base": "0.05"},
    "s_two": {"resnet18": "0.15", "resnet50": "0", "vit_small": "0.25", "vit_base": "0"},
}

# Table VII: cost-effectiveness of random-exploration frames. Rows: MoCo ViT-S + BC-GMM, end-to-end
# BC-GMM with a ResNet18 trained from scratch, Diffusion Policy. Costs in USD at $3 per A100-hour.
_TABLE_VII = {
    "moco_vit_small": {"pe": "0.032", "s_grasping": "0.8", "s_one": "0.8", "s_two": "0.25",
                       "pretrain_usd": "2250", "policy_usd": "22.3"},
    "bc": {"pe": "0.028", "s_grasping": "0.5", "s_one": "0.5", "s_two": "0.2", "pretrain_usd": "0", "policy_usd": "0.6"},
    "dp": {"pe": "0.020", "s_grasping": "0.9", "s_one": "0.9", "s_two": "0.4", "pretrain_usd": "0", "policy_usd": "36"},
}  # fmt: skip

# Table I: hours of robot time and cost to collect 100 successful two-layer stacking episodes.
_TABLE_I = {
    "pi4": {"time_h": "101.8", "hardware_usd": "6.11", "inference_usd": "4.07", "labor_usd": "0", "total_usd": "10.18"},
    "pi5": {"time_h": "10.7", "hardware_usd": "0.64", "inference_usd": "0.42", "labor_usd": "0", "total_usd": "1.08"},
    "pi6_4": {"time_h": "5.3", "hardware_usd": "0.32", "inference_usd": "0.21", "labor_usd": "0", "total_usd": "0.53"},
    "human": {"time_h": "3.8", "hardware_usd": "0.23", "inference_usd": "0", "labor_usd": "95", "total_usd": "95.23"},
}  # fmt: skip

# Table II: successful / total episodes per collection stage of R900_Action.
_TABLE_II = {
    "S1": {"success": "118", "total": "2365"},
    "S2": {"success": "210", "total": "1750"},
    "S3_12": {"success": "14", "total": "100"},
    "S3_12E": {"success": "18", "total": "100"},
    "S3_1": {"success": "12", "total": "100"},
    "S4": {"success": "100", "total": "6663"},
    "S5": {"success": "81", "total": "571"},
    "S6_45": {"success": "44", "total": "203"},
    "S6_45E": {"success": "45", "total": "204"},
    "S6_4": {"success": "58", "total": "205"},
}

# Table VI: L1_avg of each composed policy's training set and the policy's success rate (100 trials).
_TABLE_VI = {
    "l1_avg": {"pi3_12": "0.0269", "pi3_12E": "0.0273", "pi3_1": "0.0235", "pi6_45": "0.0422",
               "pi6_45E": "0.0434", "pi6_4": "0.0546"},
    "success_rate": {"pi3_12": "0.14", "pi3_12E": "0.18", "pi3_1": "0.12", "pi6_45": "0.27",
                     "pi6_45E": "0.32", "pi6_4": "0.35"},
}  # fmt: skip

PAPER_TRIALS = {"IV": 20, "V": 20, "VII": 20, "VI": 100}  # rollouts behind each success rate

PAPER_NUMBERS: tuple[PaperNumber, ...] = tuple(
    _n(table, row, column, text)
    for table, data in (("I", _TABLE_I), ("II", _TABLE_II), ("IV", _TABLE_IV), ("V", _TABLE_V),
                        ("VI", _TABLE_VI), ("VII", _TABLE_VII))
    for row, cells in data.items()
    for column, text in cells.items()
)  # fmt: skip

_INDEX = {(p.table, p.row, p.column): p for p in PAPER_NUMBERS}


def paper_number(table: str, row: str, column: str) -> PaperNumber | None:
    """The paper's number for one cell, or None when the paper has none there."""
    return _INDEX.get((table, row, column))
