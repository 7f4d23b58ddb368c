"""Did bootstrapping help: a policy stage against its random stage's rate, and the start region."""

import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from r900ssl.collect.gain import gain_text, stage_gains, start_region, start_region_text
from r900ssl.collect.report import write_report
from r900ssl.eval.metrics import wilson_interval
from tests._helpers.stage_files import fake_stage_episode


def test_a_policy_stage_above_the_random_rate():
    (g,) = stage_gains({"S1": [50, 1652], "S2": [12, 60]})
    lo, hi = wilson_interval(12, 60)
    assert (g["stage"], g["baseline"]) == ("S2", "S1")
    assert g["interval"] == [lo, hi] and g["baseline_rate"] == pytest.approx(50 / 1652)
    assert g["above_rate"] and g["disjoint"] and g["fisher_p"] < 1e-4
    assert gain_text(g) == (
        f"S2 12/60 = 0.20 [{lo:.2f}, {hi:.2f}] vs S1's random rate 50/1652 = 0.030: its interval lies "
        "above that rate (intervals disjoint); Fisher p < 0.0001."
    )


def test_above_the_rate_is_weaker_than_disjoint_intervals():
    # 3/40: Wilson lower bound 0.026 > 0.02, but S1's own interval reaches above it
    (g,) = stage_gains({"S1": [10, 500], "S2": [3, 40]})
    assert g["above_rate"] and not g["disjoint"]
    assert "the random rate's own interval overlaps it" in gain_text(g)


def test_a_policy_stage_below_the_random_rate_is_said_so():
    (g,) = stage_gains({"S1": [12, 63], "S2": [2, 20]})
    assert not g["above_rate"] and not g["disjoint"]
    assert "does not lie above" in gain_text(g)


def test_only_stages_with_their_random_stage_and_episodes_are_compared():
    assert stage_gains({"S2": [5, 20]}) == []
    assert stage_gains({"S1": [0, 0], "S2": [5, 20]}) == []
    assert [g["stage"] for g in stage_gains({"S1": [5, 100], "S2": [5, 20], "S4": [2, 100], "S5": [1, 10]})] == [
        "S2", "S5",
    ]


def test_start_region_names_every_narrowing_setting():
    assert start_region({"image_size": 64, "green_region": None}) == {"full": True, "narrowed_by": {}}
    region = start_region({"green_region": [0, 0, 0.003], "random_sample_half": 0.02, "red_start": None})
    assert region == {"full": False, "narrowed_by": {"green_region": [0, 0, 0.003], "random_sample_half": 0.02}}
    text = start_region_text(region)
    assert "**narrowed**" in text and "`sim.green_region=[0, 0, 0.003]`" in text and "sim.random_sample_half" in text
    assert "full workspace" in start_region_text(start_region({}))


def test_the_collection_report_states_the_start_region_and_the_gain(tmp_path):
    rng = np.random.default_rng(0)
    for k in range(40):  # S1: 2 of 40
        fake_stage_episode(tmp_path, "S1", k, rng.uniform(-0.05, 0.05, 2), success=k in (3, 30))
    for k in range(10):  # S2: 6 of 10
        fake_stage_episode(tmp_path, "S2", k, rng.uniform(-0.05, 0.05, 2), success=k < 6)
    cfg = OmegaConf.create({"sim": {"image_size": 64, "green_region": [0, 0, 0.003]}})
    md = write_report(tmp_path, cfg, figures=False).read_text()
    assert "**narrowed** by `sim.green_region=[0, 0, 0.003]`" in md
    assert "- S2 6/10 = 0.60" in md and "vs S1's random rate 2/40 = 0.050: its interval lies above" in md
    coll = json.loads((tmp_path / "collection.json").read_text())
    assert coll["start_region"]["full"] is False
    assert coll["gains"][0]["successes"] == [6, 10] and coll["gains"][0]["above_rate"]


def test_the_study_report_section_says_where_episodes_started_and_whether_s2_helped():
    from r900ssl.study.steps import paradigm_i_section

    collection = {"table_ii": {"S1": [50, 1652], "S2": [2, 60]}, "settings": ["sim.image_size=64"],
                  "start_region": {"full": True, "narrowed_by": {}}}  # fmt: skip
    body = paradigm_i_section(collection)
    assert body.splitlines()[0].startswith("Start region: the full workspace")
    assert "Collector settings: `sim.image_size=64`." in body
    assert "- S2 2/60 = 0.03" in body and "does not lie above" in body
    assert "not recorded" in paradigm_i_section({"table_ii": {"S1": [1, 10]}})
    assert "No policy stage ran beside its random stage." in paradigm_i_section({"table_ii": {"S1": [1, 10]}})
