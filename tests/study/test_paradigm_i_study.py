"""A Paradigm-I-only study (`+study=cpu_paradigm1`) end to end at the tiniest size: the collector runs S1 and
S2 as the study's child process with the study's policy settings (bottom camera, frozen ViT, spatial softmax),
and the report shows only the collection's tables, where the episodes started and whether S2 beat S1."""

import json

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from r900ssl.cli import CONFIG_DIR
from r900ssl.policies.base import load_policy
from r900ssl.study.run import run_study

TINY = [  # after the study's own settings: later overrides win
    "sim.image_size=48", "sim.green_region=[0,0,0.003]", "sim.red_start=[-0.04,-0.04]",
    "sim.random_sample_half=0.02", "budget.random_successes=2", "budget.take=2", "policy.trainer.max_steps=20",
]  # fmt: skip


@pytest.mark.slow
def test_paradigm_i_study_runs_s1_and_s2_and_reports_the_gain(tmp_path):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose(config_name="study", overrides=["+study=cpu_paradigm1", "device=cpu", f"run_dir={tmp_path}"])
    cfg.collect.overrides = [*cfg.collect.overrides, *TINY]
    cfg.collect.stages[1].overrides = ["stage.max_episodes=3"]
    run_study(OmegaConf.create(OmegaConf.to_container(cfg, resolve=False)))

    collect = tmp_path / "steps" / "collect"
    state = json.loads((collect / "state.json").read_text())["stages"]
    assert state["S1"]["successes"] == 2 and state["S2"]["episodes"] == 3
    assert load_policy(collect / "stages" / "S2" / "policy.pt").checkpoint_meta["camera"] == "bottom"
    md = (tmp_path / "report.md").read_text()
    assert "Paradigm I only" in md and "Table IV" not in md and "### Table II" in md
    assert "## Paradigm I: did bootstrapping help?" in md and "**narrowed** by `sim.green_region=" in md
    assert f"- S2 {state['S2']['successes']}/3 = " in md and "vs S1's random rate 2/" in md
