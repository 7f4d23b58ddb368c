"""Turn a study config (``r900ssl/configs/study.yaml`` + ``r900ssl/configs/study/<name>.yaml``) into a step graph.

The steps, in order (each one's fingerprint covers only the config it reads, so changing, say,
``eval.rollouts`` reruns the evaluations and the report, nothing else)::

    frames                    simulate planar-pushing video into frame shards, or shard / adopt user data
    pretrain_<encoder>        pre-train each encoder the study names on the frames   (data: random)
    import_<encoder>          load a local ImageNet checkpoint as an encoder          (data: imagenet)
                              (data: untrained needs no step: random init, frozen, seeded by ``seed``)
    demos                     scripted-expert demonstrations (training + held-out)
    policy_<policy>           train each policy head (on a frozen encoder, or end to end)
    eval_<policy>             PE on held-out demonstrations + success over N simulator rollouts
                              (with ``training_seeds: [0, 1, ...]``: policy_<policy>_seed<k> and
                              eval_<policy>_seed<k> per training seed, every seed on the same rollout starts)
    saliency_<policy>         FullGrad saliency grid of the policy's encoder
    collect                   Paradigm I random-action bootstrapping (optional)
    report                    report.md + report.html in the run folder
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from r900ssl import spec
from r900ssl.cli import load_plugins
from r900ssl.errors import ConfigError, DataError, unknown_choice
from r900ssl.io import to_plain
from r900ssl.study import steps
from r900ssl.study.graph import Step, StepGraph

DATA = ("random", "imagenet", "untrained")  # untrained: the architecture at random init, frozen
UNTRAINED = "untrained"
TASKS = ("stack_extended", "stack_two_layer")
END_TO_END = "end_to_end"


def objective_names() -> list[str]:
    """The objectives an encoder may name: the ``r900ssl.objectives`` registry (``mae``, ``moco_v3``,
    ``dino``, and any objective registered there)."""
    from r900ssl.objectives import load_all

    return load_all().names()


def policy_heads() -> list[str]:
    """The heads a policy may name: the ``r900ssl.policies`` registry (``bc_gmm``, ``diffusion``, ...)."""
    from r900ssl.policies import load_all

    return load_all().names()


@dataclass
class Runtime:
    """Settings that change how a step runs but not what it produces (left out of fingerprints)."""

    python: str | None = None
    echo: bool = True
    plugins: list[str] = field(default_factory=list)  # ``plugins`` every entry point the steps start imports
    searchpath: list[str] = field(default_factory=list)  # the study's ``hydra.searchpath``, passed on likewise
    device_kind: str = "cpu"
    devices: int = 1
    #: When a list, a step's entry-point runs are appended to it as ``(module, overrides)`` and not
    #: started: how ``dry_run=true`` learns each step's command.
    record: list | None = None


@dataclass
class StudyPlan:
    graph: StepGraph
    not_run: list[str] = field(default_factory=list)  # cells skipped on purpose, with the reason


def _device_kind(device: str) -> str:
    if device == "auto":
        import torch

        return "gpu" if torch.cuda.is_available() else "cpu"
    if device not in ("cpu", "cuda"):
        raise unknown_choice("device", device, ("auto", "cpu", "cuda"))
    return "gpu" if device == "cuda" else "cpu"


def hydra_searchpath() -> list[str]:
    """The running Hydra app's ``hydra.searchpath`` (the user's extra config folders); [] outside Hydra."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return []
    return [str(p) for p in (HydraConfig.get().searchpath or [])]


def source_signature(source: str) -> dict[str, Any]:
    """Count, total size and newest mtime of the files under ``source``: cheap, and changes with the data."""
    root = Path(source).expanduser()
    if not root.exists():
        raise DataError(
            f"frames.source {str(root)!r} does not exist; expected a folder of videos, images, "
            "episode files or frame shards"
        )
    files = [root] if root.is_file() else [p for p in root.rglob("*") if p.is_file()]
    stats = [p.stat() for p in files]
    return {
        "files": len(stats),
        "bytes": sum(s.st_size for s in stats),
        "newest_mtime_ns": max((s.st_mtime_ns for s in stats), default=0),
    }


def training_seeds(value: Any) -> list[int | None]:
    """The training seeds every policy row is trained with: ``[None]`` (one run with the study's seed)
    for ``null``, else the given distinct integers, in order."""
    if value is None:
        return [None]
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f"training_seeds={value!r}, expected null or a non-empty list of integers, e.g. [0,1,2]")
    bad = [v for v in value if isinstance(v, bool) or not isinstance(v, int) or v < 0]
    if bad:
        raise ConfigError(f"training_seeds={list(value)!r}: {bad[0]!r} is not a non-negative integer")
    if len(set(value)) != len(value):
        raise ConfigError(f"training_seeds={list(value)!r} repeats a seed")
    return list(value)


def build_plan(cfg: Any, *, echo: bool = True, stream=None) -> StudyPlan:
    """The study's step graph from its (Hydra) config."""
    c = to_plain(cfg)
    if c.get("target_task") not in TASKS:
        raise unknown_choice("target_task", c.get("target_task"), TASKS)
    kind = _device_kind(c["device"])
    device = "cuda" if kind == "gpu" else "cpu"
    # The registries are filled by import: the plugins first, then the names below are checked against them.
    plugins = load_plugins(c.get("plugins"))
    rt = Runtime(python=c.get("python"), echo=echo, device_kind=kind, devices=int(c["devices"]),
                 plugins=plugins, searchpath=hydra_searchpath())  # fmt: skip
    common = {"task": c["target_task"], "image_size": int(c["image_size"]), "seed": int(c["seed"])}
    camera = c.get("policy_camera") or "top"
    if camera not in spec.CAMERAS:
        raise unknown_choice("policy_camera", camera, spec.CAMERAS)
    if camera != "top":  # the paper's camera adds no key, so existing studies keep their step fingerprints
        common["camera"] = camera
    graph = StepGraph(c["run_dir"], stream=stream)
    plan = StudyPlan(graph)

    def add(name, fn, deps=(), config=None, outputs=(), heavy=False):
        graph.add(
            Step(
                name,
                functools.partial(fn, rt=rt),
                deps=tuple(deps),
                config=config or {},
                outputs=tuple(outputs),
                devices=rt.devices if heavy else 1,
                device_kind=kind if heavy else "cpu",
            )
        )

    encoders = c.get("encoders") or {}
    policies = c.get("policies") or {}
    need_frames = any((e or {}).get("data", "random") == "random" for e in encoders.values())
    if need_frames:
        fcfg = {"frames": c["frames"], "seed": c["seed"], "workers": c["workers"]}
        if c["frames"].get("source"):  # new or changed user files must redo the frames (and what follows)
            fcfg["source_signature"] = source_signature(c["frames"]["source"])
        add("frames", steps.frames, config=fcfg, outputs=("frames.json",))

    usable_encoders: dict[str, dict] = {}
    objectives = objective_names() if encoders else []
    for name, e in encoders.items():
        e = dict(e or {})
        e.setdefault("data", "random")
        if e["data"] not in DATA:
            raise unknown_choice(f"data of encoder {name!r}:", e["data"], DATA)
        if not e.get("arch"):
            raise ConfigError(f"encoder {name!r} needs 'arch' (e.g. objective: moco_v3, arch: vit_small)")
        e.setdefault("stands_for", e["arch"])
        if e["data"] == UNTRAINED:
            # The architecture at random initialisation, frozen: no objective, no frames, no step of its
            # own; the policy step builds it from the study's seed (the baseline every objective must beat).
            if e.get("objective"):
                raise ConfigError(
                    f"encoder {name!r} is untrained (random init) and takes no objective; found objective: "
                    f"{e['objective']} (drop it, or set data: random to pre-train with it)"
                )
            e["objective"] = None
            usable_encoders[name] = e
            continue
        if not e.get("objective"):
            raise ConfigError(f"encoder {name!r} needs 'objective' (e.g. objective: moco_v3, arch: vit_small)")
        if e["objective"] not in objectives:
            raise unknown_choice(f"objective of encoder {name!r}:", e["objective"], objectives)
        if e["data"] == "imagenet":
            weights = e.get("weights") or (c.get("imagenet_weights") or {}).get(e["objective"])
            if not weights:
                plan.not_run.append(
                    f"{name}: ImageNet weights not given (set imagenet_weights.{e['objective']}=/path/to/checkpoint)"
                )
                continue
            add(f"import_{name}", steps.import_encoder,
                config={"encoder": name, "objective": e["objective"], "arch": e["arch"], "weights": str(weights),
                        "image_size": e.get("image_size"), "kwargs": e.get("kwargs") or {}},
                outputs=("encoder.pt",))  # fmt: skip
        else:
            add(f"pretrain_{name}", steps.pretrain, deps=("frames",),
                config={"encoder": name, **e, "device": device, "pretrain": c["pretrain"], "seed": c["seed"]},
                outputs=("encoder.pt",), heavy=True)  # fmt: skip
        usable_encoders[name] = e

    if policies:
        add("demos", steps.demos, config={**common, "demos": c["demos"], "workers": c["workers"]},
            outputs=("train", "heldout"))  # fmt: skip

    report_inputs: dict[str, dict] = {}
    heads = policy_heads() if policies else []
    seeds = training_seeds(c.get("training_seeds"))
    for name, p in policies.items():
        p = dict(p or {})
        head = p.get("policy")
        if head not in heads:
            raise unknown_choice(f"policy head of {name!r}:", head, heads)
        enc_name = p.get("encoder", END_TO_END)
        deps = ["demos"]
        if enc_name == END_TO_END:
            enc = {"arch": p.get("arch", "resnet18"), "objective": None, "data": "scratch",
                   "stands_for": p.get("stands_for", p.get("arch", "resnet18"))}  # fmt: skip
        elif enc_name in usable_encoders:
            enc = usable_encoders[enc_name]
            if enc["data"] != UNTRAINED:
                deps.append(f"{'import' if enc['data'] == 'imagenet' else 'pretrain'}_{enc_name}")
        elif enc_name in encoders:  # an ImageNet encoder without weights: the policy cannot run either
            plan.not_run.append(f"{name}: needs encoder {enc_name!r}, which is not run")
            continue
        else:
            raise unknown_choice(f"encoder of policy {name!r}:", enc_name, [*encoders, END_TO_END])
        config_name = p.get("config") or (
            "bc_gmm_e2e" if head == "bc_gmm" and enc_name == END_TO_END else head
        )
        pcfg = {**common, "policy": head, "config": config_name, "encoder": enc_name, "arch": enc["arch"],
                "steps": p.get("steps"),
                "overrides": p.get("overrides", []), "global_overrides": c["policy_train"]["overrides"],
                "device": device}  # fmt: skip
        if enc["data"] == UNTRAINED:  # only then: the other policies' fingerprints stay what they were
            pcfg["untrained"] = {"kwargs": enc.get("kwargs") or {}}
        runs = []
        for seed in seeds:  # None: the one run with the study's seed, under the step names of old
            suffix = "" if seed is None else f"_seed{seed}"
            add(
                f"policy_{name}{suffix}",
                steps.train_policy,
                deps=deps,
                config=pcfg if seed is None else {**pcfg, "seed": seed},
                outputs=("train/policy.pt",),
                heavy=True,
            )
            # The evaluation keeps the study's seed: every training seed is rolled out from the same starts.
            add(f"eval_{name}{suffix}", steps.evaluate, deps=(f"policy_{name}{suffix}", "demos"),
                config={**common, "eval": c["eval"], "workers": c["workers"], "policy": head},
                outputs=("results.json",))  # fmt: skip
            runs.append({"seed": seed, "policy_step": f"policy_{name}{suffix}", "eval_step": f"eval_{name}{suffix}"})
        report_inputs[name] = {
            "policy": head,
            "encoder": enc["arch"],
            "stands_for": enc["stands_for"],
            "objective": enc["objective"],
            "data": enc["data"],
            "end_to_end": enc_name == END_TO_END,
            "encoder_kwargs": dict(enc.get("kwargs") or {}) if enc["data"] == UNTRAINED else {},
            "task": c["target_task"],
            "encoder_step": deps[1] if len(deps) > 1 else None,
            "runs": runs,
            "saliency_step": None,
        }
        if c["saliency"]["enabled"] and enc_name != END_TO_END:  # drawn for the first training seed
            add(f"saliency_{name}", steps.saliency, deps=(runs[0]["policy_step"], "demos"),
                config={**common, "saliency": c["saliency"]}, outputs=("saliency.png",))  # fmt: skip
            report_inputs[name]["saliency_step"] = f"saliency_{name}"

    if c["collect"]["enabled"]:
        add("collect", steps.collect, config={**common, "collect": c["collect"], "cost": c["cost"]},
            outputs=("collection.json",))  # fmt: skip

    report_cfg = {
        "name": c["name"],
        "title": c["report"]["title"] or f"R900 study: {c['name']}",
        "policies": report_inputs,
        "not_run": plan.not_run,
        "prices": {"gpu_usd_per_h": c["cost"]["gpu_usd_per_h"], "cpu_core_usd_per_h": c["cpu_core_usd_per_h"]},
        "scale": {"frames": c["frames"], "demos": c["demos"], "rollouts": c["eval"]["rollouts"],
                  **({"camera": camera} if camera != "top" else {}),
                  "image_size": c["image_size"], "task": c["target_task"]},
    }  # fmt: skip
    add("report", steps.report, deps=[n for n in graph.steps], config=report_cfg,
        outputs=("report.md", "report.html"))  # fmt: skip
    return plan
