"""End-to-end bootstrap in the simulator: S1 random grasps, then S2 with pi_2 trained on S1's successes.

At test scale (``+scale=test``, ``r900ssl/configs/scale/test.yaml``, the quickstart's collect step too): 48-px
cameras, the green cube starting within 1 mm of the plate centre (red fixed at (-4, -4) cm), random
pick-ups over the central 4 cm x 4 cm, 30 S1 successes, BC-GMM on a frozen random-init ResNet-tiny
(cached, standardised features, 1 mm of proprio noise in training), 6000 steps at lr 1e-3, mode
evaluation. What this checks is the bootstrapping loop itself, not finding a cube anywhere.
Labels come from the cameras (services); the simulator's truth is only compared against.

What is asserted, for each training the module runs (seed 0 on this machine's float path, and seed 0
again with the float path perturbed as another CPU would, ``tests/_helpers/float_path.py``): the Wilson
95 % lower bound of S2's success rate exceeds S1's random rate, so pi_2 is not luck. Over 8 training
seeds on each path S2 succeeded at least 11 of 20 (docs/findings.md, "Closed-loop tests over
training seeds"; ``scripts/bootstrap_seeds.py`` reproduces it); the bar needs 7 of 20.
"""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from r900ssl.collect.run import run_collection
from r900ssl.collect.store import StageStore
from r900ssl.eval.metrics import wilson_interval
from tests._helpers.float_path import PERTURBED_FLOAT_ENV

SCALE = ["+scale=test", "report=false", "policy.trainer.progress=false"]
S2 = ["+stage=s2", "stage.max_episodes=20", "policy.trainer.seed=0"]


def _cfg(overrides):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        return compose("collect", overrides=overrides)


def _rates(run):
    s1, s2 = StageStore(run, "S1").summaries(), StageStore(run, "S2").summaries()
    return (sum(e["success"] for e in s1), len(s1)), (sum(e["success"] for e in s2), len(s2))


def _assert_s2_beats_random(run):
    (k1, n1), (k2, n2) = _rates(run)
    assert k1 == 30 and n2 == 20
    assert wilson_interval(k2, n2)[0] > k1 / n1, (k1, n1, k2, n2)


@pytest.fixture(scope="module")
def s1_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("boot") / "s1"
    run_collection(_cfg(["+stage=s1", f"output={run}", *SCALE]))
    return run


@pytest.fixture(scope="module")
def s2_run(s1_run):
    run = s1_run.with_name("plain")
    shutil.copytree(s1_run, run)
    run_collection(_cfg([*S2, f"output={run}", *SCALE]))
    return run


def _weights(run):
    return torch.load(StageStore(run, "S2").root / "policy.pt", weights_only=True)["state_dict"]


@pytest.mark.slow
@pytest.mark.timeout(600)  # S1 (~170 episodes) and one S2: about a minute alone, three beside the suite
def test_s2_policy_beats_random_actions(s1_run, s2_run):
    _assert_s2_beats_random(s2_run)
    s1, s2 = StageStore(s2_run, "S1").summaries(), StageStore(s2_run, "S2").summaries()
    # The camera labels agree with the simulator's ground truth on (nearly) every episode.
    agree = [e["success"] == bool(e["truth_success"]) for e in s1 + s2]
    assert np.mean(agree) >= 0.9
    # Every S2 episode, failed ones too, is in the store in order; pi_2 trained on D_1 = S1's successes.
    assert [e["k"] for e in s2] == list(range(20))
    train = json.loads((StageStore(s2_run, "S2").root / "train_set.json").read_text())
    assert sorted(e["k"] for e in train["episodes"]) == sorted(e["k"] for e in s1 if e["success"])
    assert StageStore(s2_run, "S2").dataset_path.exists()


@pytest.mark.slow
@pytest.mark.timeout(600)  # one S2 in a child process: about 40 s alone
def test_s2_policy_beats_random_actions_retrained_on_a_perturbed_float_path(s1_run, s2_run):
    run = s1_run.with_name("perturbed")
    shutil.copytree(s1_run, run)
    cmd = [sys.executable, "-m", "r900ssl.collect", *S2, f"output={run}", *SCALE]
    subprocess.run(cmd, check=True, env={**os.environ, **PERTURBED_FLOAT_ENV}, capture_output=True)
    plain, perturbed = _weights(s2_run), _weights(run)
    # The perturbation reached the training: the same seed gave other weights ...
    assert any(not torch.equal(plain[k], perturbed[k]) for k in plain)
    # ... and the trained policy still beats random actions.
    _assert_s2_beats_random(run)


def test_an_unknown_policy_camera_fails_before_anything_is_collected(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(ValueError, match="unknown policy.camera 'side'; choices: bottom, top"):
        run_collection(_cfg(["+stage=s1", f"output={run}", "policy.camera=side", *SCALE]))
    assert not run.exists()
