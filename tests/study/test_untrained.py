"""A random-init frozen encoder under a policy, run for real: ``encoder=<arch>`` with no checkpoint and
``encoder.freeze=true`` (even from the end-to-end config), features cached once, weights from ``seed``."""

import json

import pytest
import torch
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR
from r900ssl.study.plan import build_plan

POLICY = "policy_untrained_vit_tiny_bc_gmm"
OVERRIDES = [
    "+study=micro", "device=cpu", "~encoders.moco_vit_tiny", "~policies.moco_vit_tiny_bc_gmm",
    "+encoders.untrained_vit_tiny={arch: vit_tiny, data: untrained}",
    "+policies.untrained_vit_tiny_bc_gmm={policy: bc_gmm, config: bc_gmm_e2e, encoder: untrained_vit_tiny, steps: 5}",
]  # fmt: skip


def _graph(run_dir, *extra):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose(config_name="study", overrides=[*OVERRIDES, f"run_dir={run_dir}", *extra])
    return build_plan(cfg, echo=False).graph


def _encoder_weights(run_dir):
    ckpt = torch.load(run_dir / "steps" / POLICY / "train" / "policy.pt", weights_only=True)
    weights = {k: v for k, v in ckpt["state_dict"].items() if k.startswith("encoder.")}
    assert weights, "the policy checkpoint holds its encoder's weights"
    return ckpt["config"]["encoder"], weights


def _same(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_random_init_encoder_is_frozen_built_from_the_seed_and_the_same_on_a_rerun(tmp_path):
    run = tmp_path / "seed0"
    graph = _graph(run)
    rec = graph.run(targets=[POLICY])[POLICY]
    command = (run / "steps" / POLICY / "logs" / "train_policy.log").read_text().splitlines()[0]
    args = command.split()
    assert {"policy=bc_gmm_e2e", "encoder=vit_tiny", "encoder.freeze=true", "++policy.encoder.checkpoint=null",
            "seed=0"} <= set(args)  # fmt: skip
    assert not any(a.startswith("encoder.checkpoint=") and a != "encoder.checkpoint=null" for a in args)
    spec, weights = _encoder_weights(run)
    assert spec["name"] == "vit_tiny" and spec["checkpoint"] is None and spec["freeze"] is True
    assert list((run / "feature_cache").iterdir()), "a frozen encoder's features are cached once"
    assert (rec["result"]["readout"], rec["result"]["input_size"]) == ("pooled", 64)
    summary = json.loads((run / "steps" / POLICY / "train" / "train_summary.json").read_text())
    assert summary["encoder"]["freeze"] is True

    # The same study again: the same random encoder.
    graph.run(targets=[POLICY], redo=[POLICY])
    assert _same(_encoder_weights(run)[1], weights)
    # Another seed: another random encoder.
    other = tmp_path / "seed1"
    _graph(other, "seed=1").run(targets=[POLICY])
    assert not _same(_encoder_weights(other)[1], weights)


def test_policy_camera_reaches_the_demos_and_the_policy_and_top_adds_no_key(tmp_path):
    """``policy_camera=bottom`` renders the demonstrations from that camera and trains on it; the default
    (the paper's top camera) leaves every step's config as it was."""
    from r900ssl.errors import ConfigError

    top = _graph(tmp_path)
    assert "camera" not in top.steps["demos"].config
    bottom = _graph(tmp_path, "policy_camera=bottom")
    assert bottom.steps["demos"].config["camera"] == "bottom"
    assert bottom.steps[POLICY].config["camera"] == "bottom"
    assert all(s.config.get("camera") == "bottom" for name, s in bottom.steps.items() if name.startswith("saliency_"))
    with pytest.raises(ConfigError, match="unknown policy_camera .side.; choices: bottom, top"):
        _graph(tmp_path, "policy_camera=side")


def test_demos_overrides_reach_the_generator(tmp_path):
    """``demos.overrides`` are r900ssl.generate overrides for both demonstration sets (the demonstrator's
    settings), and they are part of the step's config, so changing them remakes the demonstrations."""
    plain = _graph(tmp_path)
    graph = _graph(tmp_path, "demos.overrides=['expert.grasp_yaw=keep','expert.hold_gap=0.026']")
    assert graph.steps["demos"].config["demos"]["overrides"] == ["expert.grasp_yaw=keep", "expert.hold_gap=0.026"]
    assert graph.fingerprints()["demos"] != plain.fingerprints()["demos"]
    graph.run(targets=["demos"])
    from r900ssl.data.episodes import EpisodeReader

    reader = EpisodeReader(tmp_path / "steps" / "demos" / "train")
    made = json.loads((tmp_path / "steps" / "demos" / "done.json").read_text())["result"]
    assert made["successful"] == sum(bool(reader.attrs(n)["success"]) for n in reader.names()) <= made["episodes"]
    for split in ("train", "heldout"):
        settings = json.loads((tmp_path / "steps" / "demos" / split / "settings.json").read_text())
        assert (settings["expert"]["grasp_yaw"], settings["expert"]["hold_gap"]) == ("keep", 0.026)
