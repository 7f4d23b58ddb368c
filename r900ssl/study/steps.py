"""The study's steps. Each is ``fn(ctx: StepContext, rt: Runtime) -> dict`` writing under ``ctx.out``.

Steps call the other parts of the toolkit through their entry points (``python -m r900ssl.<name>``,
see :mod:`r900ssl.study.entry`) or, where a small Python API exists (encoder import, report), directly.
The dict a step returns is kept in its ``done.json``; paths in it are relative to the step folder, so a
run folder can be moved.
"""

from __future__ import annotations

import json
import os
import platform
import socket
import sys
from pathlib import Path
from typing import Any

import yaml

from r900ssl.errors import DataError
from r900ssl.io import atomic_write_json
from r900ssl.study.entry import run_module
from r900ssl.study.graph import DONE_FILE, StepContext

SHARD_SUFFIXES = (".tar",)


def _log(ctx: StepContext, module: str) -> Path:
    return ctx.out / "logs" / f"{module.rsplit('.', 1)[-1]}.log"


def _run(ctx: StepContext, rt, module: str, overrides: list[str], nproc: int = 1) -> None:
    # The study's plugins and config search path reach every entry point it starts, so that a child
    # composes and builds the same user-registered objectives and heads the plan was checked against.
    extension = []
    if getattr(rt, "plugins", None):
        extension.append("plugins=[" + ",".join(_q(p) for p in rt.plugins) + "]")
    if getattr(rt, "searchpath", None):
        extension.append("hydra.searchpath=[" + ",".join(_q(p) for p in rt.searchpath) + "]")
    # Hydra's own output of the child goes inside the step folder, never into ./outputs.
    overrides = [*extension, *overrides, f"hydra.run.dir={_q(ctx.out / 'hydra' / module.rsplit('.', 1)[-1])}"]
    if getattr(rt, "record", None) is not None:
        rt.record.append((module, overrides))
        return
    run_module(
        module, overrides, _log(ctx, module), python=rt.python, echo=rt.echo, step=ctx.name, nproc=nproc
    )


def _tty() -> str:
    """``true`` when the study's console shows progress bars (the child's output is piped through it)."""
    return str(sys.stderr.isatty()).lower()


def _q(value: Any) -> str:
    """A value as a Hydra override right-hand side (paths with odd characters quoted)."""
    text = str(value)
    return f"'{text}'" if any(ch in text for ch in " ,=[]{}()'\"") else text


# ---- frames ---------------------------------------------------------------------------------------
def shard_list(shard_dir: Path) -> list[Path]:
    shards = sorted(p for p in shard_dir.glob("frames-*.tar"))
    if not shards:
        raise DataError(f"no frames-*.tar shards in {shard_dir}")
    return shards


def _count_frames(shard_dir: Path) -> int | None:
    try:
        index = json.loads((shard_dir / "index.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    for key in ("num_frames", "total_frames", "frames"):
        if isinstance(index.get(key), int):
            return index[key]
    shards = index.get("shards")
    if isinstance(shards, list) and shards and isinstance(shards[0], dict):
        return sum(int(s.get("frames", s.get("num_frames", 0))) for s in shards)
    return None


def frames(ctx: StepContext, rt) -> dict:
    """Random-exploration frames as shards: simulated planar pushing, or the user's own data."""
    f = ctx.config["frames"]
    shard_dir = ctx.out / "shards"
    source = f.get("source")
    if source is None:
        _run(ctx, rt, "r900ssl.generate", [
            "task=push", "actor=pusher", f"episodes={f['episodes']}", f"task.steps_per_episode={f['max_steps']}",
            f"image_size={f['image_size']}", f"cameras=[{f.get('camera') or 'top'}]",
            f"task.shard_cameras=[{f.get('camera') or 'top'}]", f"out={_q(shard_dir)}",
            f"workers={ctx.config['workers']}", f"seed={ctx.config['seed']}",
            f"task.frames_per_shard={f['frames_per_shard']}", f"progress={_tty()}",
        ])  # fmt: skip
        origin = "simulated planar pushing"
    else:
        src = Path(source).expanduser().resolve()
        if not src.exists():
            raise DataError(
                f"frames.source {str(src)!r} does not exist; expected a folder of videos, images, "
                "episode files or frame shards"
            )
        if src.is_dir() and (src / "index.json").exists() and list(src.glob("frames-*.tar")):
            # Already sharded: use the user's shards where they are (no copy of a possibly huge set).
            shard_dir.mkdir(parents=True, exist_ok=True)
            (shard_dir / "index.json").write_text((src / "index.json").read_text())
            atomic_write_json(ctx.out / "frames.json", {"shard_dir": str(src), "origin": f"user shards {src}"})
            return {"shard_dir": str(src), "num_frames": _count_frames(src), "origin": f"user shards {src}"}
        _run(ctx, rt, "r900ssl.shard", [
            f"input={_q(src)}", f"output={_q(shard_dir)}", f"stride={f['stride']}", f"resize={f['resize']}",
            f"camera={f['camera']}", f"frames_per_shard={f['frames_per_shard']}", f"workers={ctx.config['workers']}",
            f"progress={_tty()}",
        ])  # fmt: skip
        origin = f"user data {src}"
    shard_list(shard_dir)
    atomic_write_json(ctx.out / "frames.json", {"shard_dir": "shards", "origin": origin})
    return {"shard_dir": "shards", "num_frames": _count_frames(shard_dir), "origin": origin}


def select_shards(shard_dir: Path, max_frames: int | None) -> str:
    """The shard directory, or, with ``max_frames``, a Hydra list of the first shards holding that many
    frames (paper Tab. V pre-trains each architecture on a different amount of the same video)."""
    if not max_frames:
        return _q(shard_dir)
    index = json.loads((shard_dir / "index.json").read_text())
    chosen, total = [], 0
    for shard in index["shards"]:
        if total >= max_frames:
            break
        chosen.append(_q(shard_dir / shard["name"]))
        total += int(shard["frames"])
    if total < max_frames:
        raise DataError(f"max_frames={max_frames} but the shards in {shard_dir} hold only {total} frames")
    return "[" + ",".join(chosen) + "]"


def resolve_shard_dir(ctx: StepContext) -> Path:
    rec = ctx.result("frames")
    path = Path(rec["shard_dir"])
    return path if path.is_absolute() else ctx.input("frames") / path


# ---- encoders -------------------------------------------------------------------------------------
def pretrain(ctx: StepContext, rt) -> dict:
    """Pre-train one encoder with ``python -m r900ssl.pretrain`` on the study's frames, export it."""
    e = ctx.config
    shards = select_shards(resolve_shard_dir(ctx), e.get("max_frames"))
    # The cell (``experiment``) gives the recipe and objective settings; the study's ``objective`` and
    # ``recipe`` keys choose those groups explicitly (a cell is optional when both are given).
    overrides = [f"+experiment={e['experiment']}"] if e.get("experiment") else []
    overrides += [f"objective={e['objective']}"] + ([f"recipe={e['recipe']}"] if e.get("recipe") else [])
    overrides += [
        f"trainer={e['pretrain']['trainer']}", f"encoder={e['arch']}", f"frames.shards={shards}",
        "frames.synthetic=false", f"run_dir={_q(ctx.out / 'train')}",
        f"export={_q(ctx.out / 'encoder.pt')}", f"seed={e['seed']}", f"device={e['device']}",
    ]  # fmt: skip
    if e.get("max_frames"):
        overrides.append(f"frames.num_frames={e['max_frames']}")
    if e.get("steps"):
        overrides.append(f"trainer.max_steps={e['steps']}")
    overrides += [*e["pretrain"].get("overrides", []), *e.get("overrides", [])]
    nproc = rt.devices if rt.device_kind == "gpu" else 1
    _run(ctx, rt, "r900ssl.pretrain", overrides, nproc=nproc)
    return _encoder_result(ctx, metrics="train/metrics.csv")


def _successful_demos(ctx: StepContext) -> str:
    """"N successful, which the policies train on; " for the report's summary ("" for an older demos step)."""
    n = ctx.result("demos").get("successful") if "demos" in ctx.inputs else None
    return "" if n is None else f"{n} successful, which the policies train on; "


def _encoder_result(ctx: StepContext, metrics: str | None) -> dict:
    meta_file = ctx.out / "encoder.pt.json"
    meta = json.loads(meta_file.read_text()) if meta_file.exists() else {}
    out = {"encoder": "encoder.pt", "num_params": meta.get("num_params"), "arch": meta.get("encoder")}
    if metrics and (ctx.out / metrics).exists():
        out["metrics_csv"] = metrics
    collapse = (meta.get("meta") or {}).get("collapse")
    if collapse:  # r900ssl.pretrain judged the objective collapsed: the report must not rank it as trained
        out["collapse"] = collapse
    knn = ctx.out / "train" / "knn.json"
    if knn.exists():  # r900ssl.pretrain's k-NN check (knn.enabled=true): did pre-training learn anything?
        out["knn"] = json.loads(knn.read_text())
    return out


def import_encoder(ctx: StepContext, rt) -> dict:
    """Load a local ImageNet checkpoint (timm / MAE / MoCo v3 / DINO format) and export it as an encoder."""
    from r900ssl.encoders import build_encoder, save_encoder

    c = ctx.config
    weights = Path(c["weights"]).expanduser()
    if not weights.exists():
        raise DataError(f"imagenet_weights.{c['objective']} {str(weights)!r} does not exist")
    kwargs = dict(c.get("kwargs") or {})
    if c.get("image_size"):
        kwargs["image_size"] = c["image_size"]
    enc = build_encoder(c["arch"], pretrained=str(weights), **kwargs)
    save_encoder(ctx.out / "encoder.pt", enc, meta={"objective": c["objective"], "data": "imagenet",
                                                    "steps": None, "config_hash": None, "source": str(weights)})  # fmt: skip
    return _encoder_result(ctx, metrics=None)


# ---- demonstrations -------------------------------------------------------------------------------
def demos(ctx: StepContext, rt) -> dict:
    """Scripted-expert demonstrations: a training set and a held-out set (other seeds) for PE."""
    c, d = ctx.config, ctx.config["demos"]
    for split, n, seed in (
        ("train", d["episodes"], c["seed"]),
        ("heldout", d["heldout"], c["seed"] + 1_000_000),
    ):
        overrides = [
            f"task={c['task']}", "actor=expert", f"episodes={n}", f"image_size={c['image_size']}",
            f"cameras=[{','.join(dict.fromkeys(['top', c.get('camera', 'top')]))}]", f"out={_q(ctx.out / split)}",
            f"workers={c['workers']}",
            f"seed={seed}",
            f"progress={_tty()}",
        ]  # fmt: skip
        if d.get("max_steps"):
            overrides.append(f"max_steps={d['max_steps']}")
        overrides += [str(o) for o in d.get("overrides") or []]
        _run(ctx, rt, "r900ssl.generate", overrides)
    from r900ssl.data.episodes import EpisodeReader

    # The policies train on the successful demonstrations only (train_policy's data.only_success), so the
    # report says how many those are: a disturbed or noisy demonstrator fails some.
    reader = EpisodeReader(ctx.out / "train")
    return {
        "train": "train",
        "heldout": "heldout",
        "episodes": d["episodes"],
        "heldout_episodes": d["heldout"],
        "successful": sum(bool(reader.attrs(name)["success"]) for name in reader.names()),
    }


# ---- policies ---------------------------------------------------------------------------------------
def _override_value(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_override_value(x) for x in v) + "]"
    return "null" if v is None else _q(v)


def train_policy(ctx: StepContext, rt) -> dict:
    """Train one policy head with ``python -m r900ssl.train_policy`` on the training demonstrations."""
    c = ctx.config
    overrides = [
        f"policy={c['config']}", f"data.episodes={_q(ctx.input('demos') / 'train')}", "data.val_fraction=0.0",
        f"run_dir={_q(ctx.out / 'train')}", f"seed={c['seed']}", f"device={c['device']}",
        f"features.cache_dir={_q(ctx.run_dir / 'feature_cache')}",
    ]  # fmt: skip
    enc_steps = [d for d in ctx.inputs if d.startswith(("pretrain_", "import_"))]
    if enc_steps:
        export = ctx.input(enc_steps[0]) / "encoder.pt"
        meta = json.loads((ctx.input(enc_steps[0]) / "encoder.pt.json").read_text())
        overrides += [f"encoder={meta['encoder']}", f"encoder.checkpoint={_q(export)}"]
        # The export's build arguments (e.g. MoCo v3's 12 heads) must be rebuilt exactly: same weights,
        # other head count would load without error and compute something else.
        overrides += [
            f"++encoder.{k}={_override_value(v)}" for k, v in (meta.get("encoder_kwargs") or {}).items()
        ]
    elif c.get("untrained") is not None:
        # Random init, frozen, whatever the policy config says (bc_gmm_e2e trains its encoder): the
        # weights come from ``seed`` (train_policy seeds every generator before it builds the encoder).
        overrides += [f"encoder={c['arch']}", "++policy.encoder.checkpoint=null", "encoder.freeze=true"]
        overrides += [f"++encoder.{k}={_override_value(v)}" for k, v in c["untrained"]["kwargs"].items()]
    elif c["policy"] == "bc_gmm" and c.get("arch"):
        overrides.append(f"encoder={c['arch']}")
    if c.get("camera"):
        overrides.append(f"data.camera={c['camera']}")
    if c.get("steps"):
        overrides.append(f"trainer.max_steps={c['steps']}")
    overrides += [*c.get("global_overrides", []), *c.get("overrides", [])]
    _run(ctx, rt, "r900ssl.train_policy", overrides)
    summary = json.loads((ctx.out / "train" / "train_summary.json").read_text())
    out = {"policy": "train/policy.pt", "steps": summary.get("steps"), "train_s": summary.get("train_s"),
           **policy_readout(ctx.out / "train")}  # fmt: skip
    if (ctx.out / "train" / "metrics.csv").exists():
        out["metrics_csv"] = "train/metrics.csv"
    return out


def policy_readout(train_dir: Path) -> dict[str, Any]:
    """How a trained policy reads its encoder, from its run folder: ``readout`` (the policy config's
    ``readout`` key; ``pooled`` for a config without one, whose head reads the pooled vector) and
    ``input_size`` (the encoder's input side in px, None when the run does not record it)."""
    readout, input_size = "pooled", None
    config = train_dir / "config.yaml"
    if config.exists():
        policy = (yaml.safe_load(config.read_text()) or {}).get("policy") or {}
        readout = str(policy.get("readout") or "pooled")
    summary = train_dir / "train_summary.json"
    if summary.exists():
        encoder = json.loads(summary.read_text()).get("encoder") or {}
        size = (encoder.get("kwargs") or {}).get("image_size") if isinstance(encoder, dict) else None
        input_size = None if size is None else int(size)
    return {"readout": readout, "input_size": input_size}


def _policy_file(ctx: StepContext) -> Path:
    step = next(d for d in ctx.inputs if d.startswith("policy_"))
    return ctx.input(step) / ctx.result(step)["policy"]


def evaluate(ctx: StepContext, rt) -> dict:
    """PE on the held-out demonstrations and success over seeded rollouts (``python -m r900ssl.evaluate``)."""
    c = ctx.config
    overrides = [
        f"policy_checkpoint={_q(_policy_file(ctx))}", f"n_rollouts={c['eval']['rollouts']}",
        f"workers={c['workers']}", f"seed={c['seed'] + 2_000_000}", f"run_dir={_q(ctx.out)}",
        f"pe.episodes={_q(ctx.input('demos') / 'heldout')}",
    ]  # fmt: skip
    # evaluate.yaml's `task` key shares its name with the r900ssl/configs/task/ group, so Hydra refuses `task=...`
    # on the command line; stack_two_layer is its default, so pass the task only when it differs.
    if c["task"] != "stack_two_layer":
        overrides.append(f"task={c['task']}")
    overrides += c["eval"].get("overrides", [])
    _run(ctx, rt, "r900ssl.evaluate", overrides)
    raw = json.loads((ctx.out / "results.json").read_text())
    out = summarise_eval(raw)
    if (ctx.out / "success_map.png").exists():
        out["success_map"] = "success_map.png"
    return out


# r900ssl.evaluate's metric names per task -> the paper's rows (S_one does not exist in two-layer stacking).
METRIC_ROWS = {
    "grasp": "s_grasping",
    "stack": "s_two",
    "S_grasping": "s_grasping",
    "S_one": "s_one",
    "S_two": "s_two",
}


def summarise_eval(raw: dict) -> dict:
    """PE and success counts from ``r900ssl.evaluate``'s ``results.json``, in the report's row names."""
    pe = raw.get("pe")
    pe_value = pe.get("pe") if isinstance(pe, dict) else pe
    success, rollouts = {}, []
    succ = raw.get("success") or {}
    for metric, rate in (succ.get("metrics") or {}).items():
        if rate is not None and metric in METRIC_ROWS:
            success[METRIC_ROWS[metric]] = [int(rate["successes"]), int(rate["trials"])]
    for r in succ.get("rollouts") or []:
        row = {"green_start": r.get("green_start"), "red_start": r.get("red_start")}
        row.update({METRIC_ROWS[m]: bool(r[m]) for m in METRIC_ROWS if m in r})
        rollouts.append(row)
    return {
        "pe": pe_value,
        "pe_normalized": pe.get("pe_normalized") if isinstance(pe, dict) else None,
        "success": success,
        "rollouts": rollouts,
        "crashed": int(succ.get("n_crashed", 0)),
    }


def saliency(ctx: StepContext, rt) -> dict:
    """FullGrad saliency grid of the policy on a held-out demonstration (``python -m r900ssl.saliency``)."""
    c = ctx.config
    _run(ctx, rt, "r900ssl.saliency", [
        f"policy_path={_q(_policy_file(ctx))}", f"demos={_q(ctx.input('demos') / 'heldout')}",
        f"frames={c['saliency']['frames']}", f"output={_q(ctx.out / 'saliency.png')}",
        *([f"camera={c['camera']}"] if c.get("camera") else []),  # explain the frames the policy saw
        *c["saliency"].get("overrides", []),
    ])  # fmt: skip
    out = {"grid": "saliency.png"}
    share = ctx.out / "saliency.json"
    if share.exists():
        data = json.loads(share.read_text())
        for key in ("task_area_share", "area_fraction"):
            if isinstance(data.get(key), (int, float)):
                out[key] = data[key]
    return out


def collect(ctx: StepContext, rt) -> dict:
    """Paradigm I: staged random-action bootstrapping (``python -m r900ssl.collect``), Tab. I / II / VI.

    ``collect.stages`` lists invocations ``{stage, overrides}`` run in order into the same folder (each
    resumes what exists); empty, one invocation runs the collector's whole ``sequence``.
    """
    c = ctx.config
    common = [f"output={_q(ctx.out)}", f"seed={c['seed']}", *[f"cost.{k}={v}" for k, v in c["cost"].items()],
              *c["collect"]["overrides"]]  # fmt: skip
    runs = c["collect"].get("stages") or [{"stage": None, "overrides": []}]
    for run in runs:
        stage = [f"+stage={run['stage']}"] if run.get("stage") else []
        _run(ctx, rt, "r900ssl.collect", [*common, *stage, *run.get("overrides", [])])
    figures = sorted(str(p.relative_to(ctx.out)) for p in (ctx.out / "report").glob("*.png"))
    settings = [*c["collect"]["overrides"], *[o for r in runs for o in r.get("overrides", [])]]
    return {"collection": "collection.json", "figures": figures, "settings": settings}


# ---- report ---------------------------------------------------------------------------------------
def _headline(rankings, collection: dict | None) -> str:
    """The report's first sentence: from the ranking, or for a Paradigm-I-only study from S2 against S1."""
    from r900ssl.study.report.ranking import headline

    stages = (collection or {}).get("table_ii") or {}
    if not rankings and "S1" in stages and "S2" in stages:
        (k1, n1), (k2, n2) = stages["S1"], stages["S2"]
        return f"Paradigm I: the S2 policy succeeded {k2}/{n2} ({k2 / n2:.2f}) against S1's random {k1}/{n1} ({k1 / n1:.2f})."
    return headline(rankings)


PARADIGM_I_TABLES = ("I", "II", "VI")  # the collection's tables (a study without policies shows only these)
RANDOM_STAGES = ("S1", "S4")  # random actions: nothing is trained
SPREAD_DOC = "docs/findings.md, \"Closed-loop tests over training seeds\""


def paradigm_i_section(collection: dict) -> str:
    """Markdown: where the collection's episodes started, its settings, and each policy stage against
    the random stage of its subtask (:mod:`r900ssl.collect.gain`)."""
    from r900ssl.collect.gain import gain_text, stage_gains, start_region_text

    region = collection.get("start_region")
    lines = [start_region_text(region) if region is not None else "Start region: not recorded by the collector."]
    if collection.get("settings"):
        lines.append("Collector settings: " + " ".join(f"`{o}`" for o in collection["settings"]) + ".")
    gains = stage_gains(collection.get("table_ii") or {})
    lines += ["", *([f"- {gain_text(g)}" for g in gains] or ["No policy stage ran beside its random stage."])]
    return "\n".join(lines)


def _record(ctx: StepContext, step: str) -> dict:
    return json.loads((ctx.input(step) / DONE_FILE).read_text())


def _compute(ctx: StepContext, step: str, prices: dict) -> Any:
    from r900ssl.collect.cost import gpu_cost
    from r900ssl.study.report.tables import Compute

    rec = _record(ctx, step)
    hours = float(rec["elapsed_s"]) * int(rec.get("devices", 1)) / 3600.0
    kind = rec.get("device_kind", "cpu")
    rate = prices["gpu_usd_per_h"] if kind == "gpu" else prices["cpu_core_usd_per_h"]
    return Compute(step, hours, kind, gpu_cost(hours, rate), rec.get("cpu_s"))


def _mean_compute(computes: list) -> Any:
    """One training's compute when a row was trained once per seed: the mean over its trainings."""
    if len(computes) == 1:
        return computes[0]
    from r900ssl.study.report.tables import Compute

    cpu = [c.cpu_s for c in computes if c.cpu_s is not None]
    return Compute(
        f"{computes[0].step} (mean of {len(computes)} training seeds)",
        sum(c.hours for c in computes) / len(computes),
        computes[0].device_kind,
        sum(c.usd for c in computes) / len(computes),
        sum(cpu) / len(cpu) if cpu else None,
    )


def _machine() -> str:
    cpus = os.cpu_count()
    try:
        import torch

        gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    except Exception:  # noqa: BLE001 - the report must not fail on a driver probe
        gpu = "no GPU"
    return f"{socket.gethostname()} ({platform.machine()}, {cpus} CPU cores, {gpu})"


def report(ctx: StepContext, rt) -> dict:
    """Gather every result and write report.md / report.html with the paper's numbers beside ours."""
    from r900ssl.study.report.figures import success_map, training_curves
    from r900ssl.study.report.ranking import rank_results
    from r900ssl.study.report.render import Figure, Report, write_report
    from r900ssl.study.report.tables import PolicyResult, format_rate, seed_counts, study_tables

    c = ctx.config
    prices = c["prices"]
    results: list[PolicyResult] = []
    figures: list[Figure] = []
    fig_dir = ctx.out / "plots"  # drawn here; write_report copies what the report shows into figures/
    fig_dir.mkdir(parents=True, exist_ok=True)
    curves_pre, curves_pol = {}, {}
    for name, p in c["policies"].items():
        runs = p["runs"]
        evals = [ctx.result(run["eval_step"]) for run in runs]
        enc_rec = ctx.result(p["encoder_step"]) if p["encoder_step"] else {}
        num_params = enc_rec.get("num_params")
        pol_recs = []
        for run in runs:
            pol_rec = ctx.result(run["policy_step"])
            if "readout" not in pol_rec:  # a policy step finished before it recorded this: its run folder says
                pol_rec = {**pol_rec, **policy_readout(ctx.input(run["policy_step"]) / "train")}
            pol_recs.append(pol_rec)
        per_seed = {m: [tuple(ev["success"][m]) for ev in evals] for m in evals[0].get("success", {})}
        pes = [ev["pe"] for ev in evals if ev.get("pe") is not None]
        results.append(
            PolicyResult(
                name=name, policy=p["policy"], encoder=p["encoder"], stands_for=p["stands_for"],
                objective=p["objective"], data=p["data"], end_to_end=p["end_to_end"], task=p["task"],
                encoder_kwargs=p.get("encoder_kwargs") or {},
                pe=sum(pes) / len(pes) if pes else None,
                success={m: (sum(k for k, _ in v), sum(n for _, n in v)) for m, v in per_seed.items()},
                params_m=None if num_params is None else num_params / 1e6,
                pretrain=_compute(ctx, p["encoder_step"], prices) if p["encoder_step"] else None,
                policy_compute=_mean_compute([_compute(ctx, run["policy_step"], prices) for run in runs]),
                readout=pol_recs[0]["readout"], input_size=pol_recs[0]["input_size"],
                seed_success=per_seed if runs[0]["seed"] is not None else {},
            )
        )  # fmt: skip
        if p["encoder_step"] and enc_rec.get("metrics_csv"):
            curves_pre[p["encoder_step"].split("_", 1)[1]] = (
                ctx.input(p["encoder_step"]) / enc_rec["metrics_csv"]
            )
        for run, pol_rec in zip(runs, pol_recs):
            if pol_rec.get("metrics_csv"):
                label = name if run["seed"] is None else f"{name} seed {run['seed']}"
                curves_pol[label] = ctx.input(run["policy_step"]) / pol_rec["metrics_csv"]
        ev, first = evals[0], runs[0]  # the success map of the first training seed
        rollouts = ev.get("rollouts") or []
        metrics = [m for m in ("s_grasping", "s_one", "s_two") if m in ev.get("success", {})]
        map_title = name if first["seed"] is None else f"{name} (training seed {first['seed']})"
        if ev.get("success_map"):  # r900ssl.evaluate's own map: one panel per metric
            figures.append(
                Figure(
                    f"Success map: {map_title}",
                    ctx.input(first["eval_step"]) / ev["success_map"],
                    "Cube start positions of every rollout; green = success, red = failure.",
                )
            )
        elif rollouts and metrics:
            png = success_map(
                rollouts,
                fig_dir / f"success_map_{name}.png",
                f"Success over start positions: {map_title}",
                metrics,
            )
            if png:
                figures.append(
                    Figure(
                        f"Success map: {map_title}",
                        png,
                        "Each dot: one rollout's cube start, coloured by the last stage reached.",
                    )
                )
        if p["saliency_step"]:
            sal = ctx.result(p["saliency_step"])
            caption = "FullGrad saliency of the frozen encoder on held-out frames."
            if sal.get("task_area_share") is not None:
                caption += (
                    f" Share of saliency on the task area (cubes + gripper): {sal['task_area_share']:.3f}"
                )
                if sal.get("area_fraction") is not None:
                    caption += f" (a uniform map would give {sal['area_fraction']:.3f})"
                caption += "."
            figures.append(Figure(f"Saliency: {name}", ctx.input(p["saliency_step"]) / sal["grid"], caption))
    for label, curves, title in (
        ("pretrain", curves_pre, "Pre-training loss"),
        ("policy", curves_pol, "Policy training loss"),
    ):
        png = training_curves(curves, fig_dir / f"curves_{label}.png", title)
        if png:
            figures.insert(0, Figure(title, png))

    collection = None
    if "collect" in ctx.inputs:
        collection = json.loads((ctx.input("collect") / "collection.json").read_text())
        collection["settings"] = ctx.result("collect").get("settings", [])
        for fig in ctx.result("collect").get("figures", []):
            figures.append(Figure(f"Paradigm I: {Path(fig).stem}", ctx.input("collect") / fig))

    compute = [_compute(ctx, step, prices) for step in ctx.inputs]
    wall = sum(_record(ctx, s)["elapsed_s"] for s in ctx.inputs)
    scale = c["scale"]
    paradigm_ii = bool(c["policies"])
    summary = [
        (
            f"Study `{c['name']}` on task `{scale['task']}`, {scale['image_size']} px cameras, "
            f"{scale['demos']['episodes']} demonstrations ({_successful_demos(ctx)}{scale['demos']['heldout']} held out for PE), "
            f"{scale['rollouts']} rollouts per policy."
        )
        if paradigm_ii
        else f"Study `{c['name']}`: Paradigm I only (random-action collection and bootstrapping; no Paradigm-II policies).",
        *(
            [f"Policies see the `{scale['camera']}` camera (the paper's policies see the top one)."]
            if paradigm_ii and scale.get("camera", "top") != "top" else []
        ),
        *(
            [(f"Demonstrations made with `{' '.join(map(str, scale['demos']['overrides']))}` "
              "(beyond the paper's demonstrations).")]
            if paradigm_ii and scale["demos"].get("overrides") else []
        ),
        f"Machine: {_machine()}. Steps' measured wall-clock: {wall / 60:.1f} min.",
    ]
    summary += [f"Not run: {reason}" for reason in c["not_run"]]
    summary += [
        f"Pre-training of `{s.split('_', 1)[1]}` collapsed ({ctx.result(s)['collapse']}): its rows measure an "
        "encoder that did not learn."
        for s in ctx.inputs
        if s.startswith("pretrain_") and ctx.result(s).get("collapse")
    ]
    sections = []
    knn_rows = [
        (s, ctx.result(s)["knn"])
        for s in ctx.inputs
        if s.startswith("pretrain_") and ctx.result(s).get("knn")
    ]
    if knn_rows:
        intro = (
            "k-NN accuracy of the frozen encoder on simulator frames labelled by cube-position bin "
            "(`python -m r900ssl.pretrain knn.enabled=true`): pre-trained vs the same architecture at random init."
        )
        body = [intro, "", "| Encoder | pre-trained | random init | chance |", "|---|---|---|---|"]
        for step, k in knn_rows:
            body.append(
                f"| {step.split('_', 1)[1]} | {k['knn_trained']:.3f} | {k['knn_random']:.3f} | {k['knn_chance']:.3f} |"
            )
        sections.append(("Pre-training check", "\n".join(body)))
    if collection is not None:
        sections.append(("Paradigm I: did bootstrapping help?", paradigm_i_section(collection)))
    tables = study_tables(results, collection)
    if not paradigm_ii:  # Tables IV, V and VII would only say "not run"
        tables = [t for t in tables if t.number in PARADIGM_I_TABLES]
    rankings = rank_results(results)
    rep = Report(c["title"], summary, tables, compute=compute, figures=figures, sections=sections,
                 rankings=rankings, headline=_headline(rankings, collection))  # fmt: skip
    write_report(rep, ctx.out)
    headline = [rep.headline]
    for r in results:
        rates = ", ".join(f"{k} {format_rate(*v)}{seed_counts(r, k)}" for k, v in r.success.items()) or "no rollouts"
        pe = "PE not run" if r.pe is None else f"PE {r.pe:.4f}"
        seeds = r.training_seeds
        headline.append(f"{r.name} ({seeds} training seed{'s' if seeds > 1 else ''}): {pe}; {rates}")
    for stage, (k, n) in ((collection or {}).get("table_ii") or {}).items():
        trained = "" if stage in RANDOM_STAGES else " (1 training seed)"
        headline.append(f"Paradigm I {stage}{trained}: {format_rate(int(k), int(n))}")
    if any(r.training_seeds == 1 for r in results) or (collection or {}).get("table_ii"):
        headline.append(f"A row from one training seed spreads from run to run: {SPREAD_DOC}.")
    return {"report_md": "report.md", "report_html": "report.html", "headline": headline,
            "tables": {t.number: t.measured_count() for t in rep.tables}}  # fmt: skip
