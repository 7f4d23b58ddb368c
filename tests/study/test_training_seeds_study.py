"""A study with ``training_seeds``, end to end at the tiniest size: each row is trained once per seed (another
random-init encoder and head per seed), every training is rolled out from the same starts, and the report
shows the per-seed counts and says that its tests count training seeds."""

import json

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from r900ssl.cli import CONFIG_DIR
from r900ssl.study.report.ranking import SEEDS_INTRO
from r900ssl.study.run import run_study

ROW = "untrained_vit_tiny_bc_gmm"
OVERRIDES = [
    "+study=micro", "device=cpu", "~encoders.moco_vit_tiny", "~policies.moco_vit_tiny_bc_gmm",
    "+encoders.untrained_vit_tiny={arch: vit_tiny, data: untrained}",
    f"+policies.{ROW}={{policy: bc_gmm, config: bc_gmm_tiny, encoder: untrained_vit_tiny, steps: 5}}",
    "saliency.enabled=false", "training_seeds=[0,1]",
]  # fmt: skip


# A micro study of a dozen child processes: about 100 s inside make test, so it carries a timeout three times that.
@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_row_trained_with_two_seeds_is_reported_per_seed(tmp_path):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose(config_name="study", overrides=[*OVERRIDES, f"run_dir={tmp_path}"])
    run_study(OmegaConf.create(OmegaConf.to_container(cfg, resolve=False)))

    steps = tmp_path / "steps"
    weights = [torch.load(steps / f"policy_{ROW}_seed{s}/train/policy.pt", weights_only=True)["state_dict"]
               for s in (0, 1)]  # fmt: skip
    encoder = [{k: v for k, v in w.items() if k.startswith("encoder.")} for w in weights]
    assert encoder[0] and not all(torch.equal(encoder[0][k], encoder[1][k]) for k in encoder[0])  # two draws
    results = [json.loads((steps / f"eval_{ROW}_seed{s}/results.json").read_text()) for s in (0, 1)]
    starts = [[(r["seed"], r["green_start"]) for r in res["success"]["rollouts"]] for res in results]
    assert starts[0] == starts[1] and len(starts[0]) == 2  # both trainings rolled out from the same starts
    counts = [(res["success"]["metrics"]["grasp"]["successes"],) for res in results]
    md = (tmp_path / "report.md").read_text()
    pooled = f"({counts[0][0] + counts[1][0]}/4); per training seed {counts[0][0]}, {counts[1][0]} of 2"
    assert pooled in md, md
    assert SEEDS_INTRO in md
    successful = json.loads((steps / "demos" / "done.json").read_text())["result"]["successful"]
    assert f"({successful} successful, which the policies train on; " in md
