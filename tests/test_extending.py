"""Code outside the package extends it the documented way (docs/extending.md), with no file of r900ssl edited.

The example of docs/examples/extending (a BYOL objective and an MLP policy head in ``my_r900.py``, their
configs in ``configs/``) is copied into a temporary folder and run from there through ``python -m
r900ssl.pretrain``, ``python -m r900ssl.train_policy`` and a micro study, using only ``plugins=[my_r900]``
and ``hydra.searchpath=[file://configs]``: the commands docs/extending.md shows.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "docs" / "examples" / "extending"
PLUGIN = ["plugins=[my_r900]", "hydra.searchpath=[file://configs]"]


def _run(cwd: Path, module: str, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
           "OMP_NUM_THREADS": "1", "WANDB_MODE": "disabled"}  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", module, *overrides], cwd=cwd, env=env, capture_output=True,
                          text=True, check=False)  # fmt: skip
    assert proc.returncode == 0, f"{module} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture
def user_dir(tmp_path):
    """The user's own folder: the plugin module and its config files, nothing of r900ssl."""
    shutil.copy(EXAMPLE / "my_r900.py", tmp_path / "my_r900.py")
    shutil.copytree(EXAMPLE / "configs", tmp_path / "configs")
    return tmp_path


def test_byol_loss_is_the_papers_equation(user_dir, monkeypatch):
    """BYOL Eq. 2 written out per sample: || p/||p||_2 - z/||z||_2 ||_2^2, averaged over the batch."""
    monkeypatch.syspath_prepend(str(user_dir))
    from my_r900 import byol_loss

    g = torch.Generator().manual_seed(0)
    p, z = torch.randn(6, 5, generator=g), torch.randn(6, 5, generator=g)
    want = sum(float(((p[i] / p[i].norm() - z[i] / z[i].norm()) ** 2).sum()) for i in range(6)) / 6
    assert float(byol_loss(p, z)) == pytest.approx(want, rel=1e-5)
    assert float(byol_loss(p, 3 * p)) == pytest.approx(0.0, abs=1e-6)  # scale-free: same direction, no loss


def test_a_plugin_that_does_not_import_is_one_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "r900ssl.pretrain", "plugins=[no_such_plugin]", "trainer=cpu_smoke"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith(
        "error: plugin 'no_such_plugin' failed to import: ModuleNotFoundError"
    )


@pytest.mark.slow
@pytest.mark.timeout(1500)  # three entry points and a seven-step study, each a fresh interpreter
def test_plugin_objective_and_head_run_through_pretrain_study_and_train_policy(user_dir):
    # 1. Pre-train the plugin's BYOL on synthetic frames, from the user's experiment cell.
    _run(user_dir, "r900ssl.pretrain", *PLUGIN, "+experiment=my_byol_vitt", "trainer=cpu_smoke",
         "trainer.max_steps=3", "objective.hidden_dim=64", "run_dir=runs/byol")  # fmt: skip
    meta = json.loads((user_dir / "runs/byol/encoder.pt.json").read_text())["meta"]
    assert meta["objective"] == "my_byol" and meta["steps"] == 3 and meta["experiment"] == "my_byol_vitt"
    assert (user_dir / "runs/byol/encoder.pt").stat().st_size > 0

    # 2. The micro study with the plugin's objective and head in place of MoCo v3 and BC-GMM: its children
    #    get the plugins and the search path, so they compose and build the same things.
    run = user_dir / "runs/study"
    _run(user_dir, "r900ssl.study", "+study=micro", *PLUGIN, "~encoders.moco_vit_tiny", "~policies.moco_vit_tiny_bc_gmm",
         "+encoders.byol_vit_tiny={objective:my_byol,arch:vit_tiny,experiment:my_byol_vitt,steps:3,"
         "overrides:['objective.hidden_dim=64']}",
         "+policies.byol_vit_tiny_mlp={policy:my_mlp,config:my_mlp,encoder:byol_vit_tiny,steps:5}",
         "demos.overrides=['expert.pace=[1.0,1.0]']", f"run_dir={run}")  # fmt: skip
    steps = run / "steps"
    enc_meta = json.loads((steps / "pretrain_byol_vit_tiny/encoder.pt.json").read_text())
    assert enc_meta["meta"]["objective"] == "my_byol" and enc_meta["encoder"] == "vit_tiny"
    assert (steps / "policy_byol_vit_tiny_mlp/train/policy.pt").exists()
    policy_ckpt = torch.load(steps / "policy_byol_vit_tiny_mlp/train/policy.pt", weights_only=True)
    assert policy_ckpt["policy"] == "my_mlp"
    results = json.loads((steps / "eval_byol_vit_tiny_mlp/results.json").read_text())
    assert results["policy_name"] == "my_mlp" and results["pe"]["n"] > 0 and results["pe"]["pe"] >= 0
    assert results["success"]["n_completed"] == 2  # the micro study's rollouts, run by the plugin's head
    assert (steps / "saliency_byol_vit_tiny_mlp/saliency.png").exists()
    report = (run / "report.md").read_text()
    assert "Other measured policies" in report and "byol_vit_tiny_mlp: my_byol ViT-tiny + my_mlp" in report
    assert "Demonstrations made with `expert.pace=[1.0,1.0]` (beyond the paper's demonstrations)" in report

    # 3. train_policy by hand on the study's demonstrations, on the encoder pre-trained in 1.
    _run(user_dir, "r900ssl.train_policy", *PLUGIN, "policy=my_mlp", f"data.episodes={steps / 'demos/train'}",
         "data.val_fraction=0.0", "encoder=vit_tiny", "encoder.checkpoint=runs/byol/encoder.pt",
         "trainer.max_steps=4", "run_dir=runs/policy", "features.cache_dir=runs/feature_cache")  # fmt: skip
    summary = json.loads((user_dir / "runs/policy/train_summary.json").read_text())
    assert summary["policy"] == "my_mlp" and summary["steps"] == 4
    assert torch.load(user_dir / "runs/policy/policy.pt", weights_only=True)["policy"] == "my_mlp"


def test_study_steps_pass_plugins_and_search_path_to_the_entry_points(tmp_path, monkeypatch):
    from r900ssl.study import steps
    from r900ssl.study.graph import StepContext
    from r900ssl.study.plan import Runtime

    calls = []
    monkeypatch.setattr(steps, "run_module", lambda module, overrides, *a, **kw: calls.append(list(overrides)))
    ctx = StepContext("pretrain_x", tmp_path, {}, {}, tmp_path)
    steps._run(ctx, Runtime(plugins=["my_r900"], searchpath=["file://configs", "file:///abs dir"]),
               "r900ssl.pretrain", ["seed=0"])  # fmt: skip
    steps._run(ctx, Runtime(), "r900ssl.pretrain", ["seed=0"])
    assert calls[0][:3] == ["plugins=[my_r900]", "hydra.searchpath=[file://configs,'file:///abs dir']", "seed=0"]
    assert calls[1][0] == "seed=0" and not any(o.startswith(("plugins=", "hydra.searchpath=")) for o in calls[1])


def test_report_gives_results_outside_the_papers_tables_a_row():
    from r900ssl.study.report.tables import PolicyResult, study_tables

    paper = PolicyResult("moco", "bc_gmm", "vit_tiny", "vit_small", objective="moco_v3", pe=0.1)
    byol = PolicyResult("byol_mlp", "my_mlp", "vit_tiny", "vit_small", objective="my_byol", pe=0.25,
                        success={"s_grasping": (1, 4)})  # fmt: skip
    assert [t.number for t in study_tables([paper])] == ["IV", "V", "VII", "I", "II", "VI"]
    other = study_tables([paper, byol])[-1]
    assert other.number == "extra" and [label for label, _ in other.rows] == ["byol_mlp: my_byol ViT-tiny + my_mlp"]
    assert [c.measured for c in other.rows[0][1][:2]] == ["0.250", "0.25 [0.05, 0.70] (1/4)"]
