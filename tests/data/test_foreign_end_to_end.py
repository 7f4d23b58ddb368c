"""A LeRobot v3.0 folder and a robomimic image file with 7-D actions through the whole pipeline:
shard -> pretrain (CPU smoke, on those shards) -> train_policy (tiny BC-GMM on the pre-trained encoder,
through the key map) -> PE of python -m r900ssl.evaluate on the held-out episodes."""

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from tests._helpers.foreign_layouts import CAMERA, episode_arrays, write_lerobot_v30, write_robomimic

CASES = {
    "lerobot_v3": {"camera": CAMERA, "keys": [f"data.keys.top={CAMERA}", "data.keys.proprio=[observation.state]",
                                            "data.keys.actions=action"], "proprio_dim": 6, "n_val": 1},
    "robomimic": {"camera": "agentview_image",
                      "keys": ["data.keys.top=agentview_image",
                            "data.keys.proprio=[robot0_eef_pos,robot0_gripper_qpos]", "data.keys.actions=actions"],
                      "proprio_dim": 5, "n_val": 1},
}


def _source(kind, tmp_path):
    if kind == "lerobot_v3":
        return write_lerobot_v30(tmp_path / "lerobot_ds", episode_arrays([12, 10, 11, 9]), hw=(64, 64))
    return write_robomimic(tmp_path / "image.hdf5", lengths=(12, 10, 11, 9), action_dim=7, hw=(64, 64),
                           valid=("demo_2",))


@pytest.mark.parametrize("kind", list(CASES))
def test_shard_pretrain_train_policy_pe(tmp_path, kind):
    from r900ssl.data.sharding import ShardingRun, ShardSettings
    from r900ssl.eval.evaluate import evaluate
    from r900ssl.policies.base import load_policy
    from r900ssl.policies.train import train
    from r900ssl.pretrain import run as pretrain

    case = CASES[kind]
    src = _source(kind, tmp_path)
    index = ShardingRun(str(src), str(tmp_path / "shards"), ShardSettings(camera=case["camera"], resize=64)).run()
    assert index["total_frames"] == 12 + 10 + 11 + 9

    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose("pretrain", overrides=["+experiment=moco_r18", "trainer=cpu_smoke", "trainer.max_steps=2",
                                             "trainer.batch_size=8", f"frames.shards={tmp_path / 'shards'}",
                                             "frames.synthetic=false", "frames.shuffle=10",
                                             f"run_dir={tmp_path / 'pre'}", "logger.wandb.mode=disabled"])
    assert pretrain(cfg)["step"] == 2
    encoder = tmp_path / "pre" / "encoder.pt"
    assert encoder.is_file()

    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose("train_policy", overrides=[
            "policy=bc_gmm_tiny", f"data.episodes={src}", f"encoder.checkpoint={encoder}", *case["keys"],
            f"run_dir={tmp_path / 'policy'}", f"features.cache_dir={tmp_path / 'cache'}", "device=cpu",
            "trainer.max_steps=3", "trainer.log_every=1", "trainer.progress=false", "data.val_fraction=0.25"])
    summary = train(cfg)
    assert summary["steps"] == 3 and summary["data"]["n_val_episodes"] == case["n_val"]
    policy = load_policy(tmp_path / "policy" / "policy.pt")
    assert (policy.action_dim, policy.proprio_dim) == (7, case["proprio_dim"])
    assert policy.head.mean.out_features == policy.config["num_modes"] * 7
    obs = {"top_rgb": np.zeros((1, 64, 64, 3), np.uint8), "proprio": np.zeros((1, case["proprio_dim"]), np.float32)}
    assert policy.predict_action(obs).shape == (1, 7)

    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose("evaluate", overrides=[f"policy_checkpoint={tmp_path / 'policy' / 'policy.pt'}",
                                             "rollouts=false", f"run_dir={tmp_path / 'eval'}"])
    results = evaluate(cfg)
    held_out = {"lerobot_v3": None, "robomimic": 11}[kind]  # robomimic: mask/valid is demo_2 (11 steps)
    assert np.isfinite(results["pe"]["pe"]) and set(results["pe"]["per_dim"]) == {f"a{i}" for i in range(7)}
    if held_out is not None:
        assert results["pe"]["n"] == held_out
    assert results["pe"]["pe"] == pytest.approx(summary["val_pe"]["pe"])
    assert json.loads((tmp_path / "eval" / "results.json").read_text())["pe"]["n"] == results["pe"]["n"]
