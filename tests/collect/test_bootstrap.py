"""End-to-end bootstrap in the simulator: S1 random grasps, then S2 with pi_2 trained on S1's successes.

The smallest honest setting that runs in about a minute on one CPU core (docs/collect.md, "Measured"):
48-px cameras, the green cube starting within 3 mm of the plate centre (red fixed at (-4, -4) cm),
random pick-ups over the central 4 cm x 4 cm, 12 S1 successes, BC-GMM on a frozen random-init
ResNet-tiny (cached, standardised features) trained 3000 steps at lr 1e-3, mode evaluation. With so
few demonstrations a policy cannot learn to find a cube anywhere in the workspace; what this checks is
the bootstrapping loop itself. Everything is seeded, so the run is deterministic.
Labels come from the cameras (services); the simulator's truth is only compared against.
"""

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from r900ssl.collect.run import run_collection
from r900ssl.collect.store import StageStore
from r900ssl.data.episodes import EpisodeReader
from r900ssl.eval.metrics import wilson_interval
from r900ssl.spec import GRASP_TOLERANCE

SMALL = [
    "sim.image_size=48",
    "sim.green_region=[0,0,0.003]",
    "sim.red_start=[-0.04,-0.04]",
    "sim.random_sample_half=0.02",
    "budget.random_successes=12",
    "budget.take=12",
    "budget.successes=1000",
    "policy.kwargs.encoder.freeze=true",
    "policy.kwargs.hidden_dims=[128,128]",
    "policy.trainer.max_steps=3000",
    "+policy.kwargs.eval_sampling=mode",
    # tuned with unbounded mixture means; with robomimic's tanh means (the default) this 3000-step,
    # 12-episode setting measured 0/20 closes on the cube
    "+policy.kwargs.mean_activation=none",
    "policy.trainer.lr=1e-3",
    "policy.trainer.progress=false",
    "report=false",
]


def _cfg(overrides):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        return compose("collect", overrides=overrides)


def _closes_on_cube(summaries):
    """Episodes whose gripper first closed within the grasp tolerance (x and y) of the green start."""
    hits = 0
    for e in summaries:
        reader = EpisodeReader(e["path"])
        grasp = reader.attrs(reader.names()[0])["meta"]["grasp_xy"]
        if grasp is not None:
            d = np.abs(np.asarray(grasp) - np.asarray(e["green_start"][:2]))
            hits += bool(d[0] <= GRASP_TOLERANCE[0] and d[1] <= GRASP_TOLERANCE[1])
    return hits


@pytest.mark.slow
def test_s2_policy_beats_random_actions(tmp_path):
    run_collection(_cfg(["+stage=s1", f"output={tmp_path}", *SMALL]))
    run_collection(_cfg(["+stage=s2", f"output={tmp_path}", "stage.max_episodes=20", *SMALL]))
    s1 = StageStore(tmp_path, "S1").summaries()
    s2 = StageStore(tmp_path, "S2").summaries()
    k1, n1 = sum(e["success"] for e in s1), len(s1)
    k2, n2 = sum(e["success"] for e in s2), len(s2)
    assert k1 == 12 and n2 == 20
    # pi_2 learned where the random successes grasped: it closes the gripper on the cube (within the
    # grasp tolerance) far more often than random pick-ups do, beyond the random rate's 95 % bound.
    c1, c2 = _closes_on_cube(s1), _closes_on_cube(s2)
    assert c2 / n2 > wilson_interval(c1, n1)[1], (c1, n1, c2, n2)
    # ... and its episodes succeed more often than random actions (at this scale not significantly:
    # 20 episodes; docs/collect.md lists the measured rates).
    assert k2 / n2 > k1 / n1, (k1, n1, k2, n2)
    # The camera labels agree with the simulator's ground truth on (nearly) every episode.
    agree = [e["success"] == bool(e["truth_success"]) for e in s1 + s2]
    assert np.mean(agree) >= 0.9
    # Every S2 episode, failed ones too, is in the store in order; pi_2 trained on D_1 = S1's successes.
    assert [e["k"] for e in s2] == list(range(20))
    train = json.loads((StageStore(tmp_path, "S2").root / "train_set.json").read_text())
    assert sorted(e["k"] for e in train["episodes"]) == sorted(e["k"] for e in s1 if e["success"])
    assert StageStore(tmp_path, "S2").dataset_path.exists()


def test_an_unknown_policy_camera_fails_before_anything_is_collected(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(ValueError, match="unknown policy.camera 'side'; choices: bottom, top"):
        run_collection(_cfg(["+stage=s1", f"output={run}", "policy.camera=side", *SMALL]))
    assert not run.exists()
