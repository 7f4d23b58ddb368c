"""python -m r900ssl.evaluate: PE on the recorded validation split + rollouts -> results files; --help."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from r900ssl.data.episodes import Episode, EpisodeWriter
from r900ssl.policies import build_policy


def _demos(path, n_eps=4, n=6):
    rng = np.random.default_rng(0)
    with EpisodeWriter(path) as w:
        for i in range(n_eps):
            w.write(Episode(name=f"ep{i}", top_rgb=rng.integers(0, 255, (n, 16, 16, 3), dtype=np.uint8),
                            proprio=rng.random((n, 5), dtype=np.float32), actions=rng.random((n, 5), dtype=np.float32),
                            attrs={"success": True, "task": "stack_two_layer", "subtask": "full", "stage": "demo",
                                   "seed": i, "green_start": (0.0, 0.0, 0.005), "red_start": (0.03, 0.0, 0.005)}))


def test_evaluate_writes_pe_and_success(tmp_path, monkeypatch, compose_as_run):
    from r900ssl.eval.evaluate import evaluate

    _demos(tmp_path / "demos.hdf5")
    policy = build_policy("bc_gmm", encoder={"name": "resnet_tiny"}, hidden_dims=[8])
    ckpt = policy.save(tmp_path / "run" / "policy.pt", meta={
        "episodes": str(tmp_path / "demos.hdf5"), "val_fraction": 0.5, "split_seed": 0, "only_success": True,
        "camera": "top", "data_image_size": 16})
    # the default results folder is Hydra's output directory, <policy folder>/eval_<task>_seed<seed>
    cfg = compose_as_run("evaluate", f"policy_checkpoint={ckpt}", "n_rollouts=3", "workers=0",
                         "env_factory=tests._helpers.fake_env:make_env")
    results = evaluate(cfg)
    assert results["pe"]["n"] == 2 * 6  # the 2 held-out episodes of the recorded split, every step
    assert set(results["pe"]["per_dim"]) == {"x", "y", "z", "yaw", "gripper"}
    out_dir = tmp_path / "run" / "eval_stack_two_layer_seed0"
    saved = json.loads((out_dir / "results.json").read_text())
    assert saved["success"]["metrics"]["grasp"]["trials"] == 3
    assert "Prediction error" in (out_dir / "results.md").read_text() and (out_dir / "success_map.png").exists()


@pytest.mark.slow
def test_evaluate_help_and_missing_checkpoint():
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-m", "r900ssl.evaluate", "--help"], check=False, capture_output=True, text=True,
                         env=env, timeout=120)
    assert out.returncode == 0 and "policy_checkpoint" in out.stdout and "Wilson" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "r900ssl.evaluate", "policy_checkpoint=/nonexistent.pt"],
                         check=False, capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines()[-1] == "error: policy checkpoint '/nonexistent.pt' does not exist"


@pytest.mark.parametrize("field", ["actions", "proprio"])
def test_train_policy_rejects_wrong_sizes_in_one_line(tmp_path, field):
    import h5py

    _demos(tmp_path / "demos.hdf5", n_eps=2)
    with h5py.File(tmp_path / "demos.hdf5", "a") as f:  # corrupt one episode's width on disk
        key = "actions" if field == "actions" else "obs/proprio"
        del f[f"data/ep0/{key}"]
        f[f"data/ep0/{key}"] = np.zeros((6, 4), np.float32)
    from r900ssl.errors import DataError
    from r900ssl.policies.dataset import DemoDataset

    with pytest.raises(DataError, match=rf"{field} has shape \(6, 4\), expected \(6, 5\)"):
        DemoDataset(tmp_path / "demos.hdf5")
