"""scripts/bootstrap_seeds.py at the tiniest size: S1 once, S2 per training seed, one line each."""

import pytest

from tests._helpers.scripts import load_script


@pytest.mark.slow
def test_the_script_runs_s1_once_and_s2_per_seed(tmp_path, capsys):
    script = load_script("bootstrap_seeds")
    tiny = ["budget.random_successes=1", "budget.take=1", "policy.trainer.max_steps=3", "sim.image_size=32"]
    script.main(["--seeds", "0", "3", "--episodes", "2", "--out", str(tmp_path), *tiny])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("S1 random grasps: 1/") and len(lines) == 3
    assert lines[1].startswith("seed 0: S2 ") and "/2 [" in lines[1] and "S1's rate" in lines[1]
    assert lines[2].startswith("seed 3: S2 ")
    assert (tmp_path / "seed3" / "stages" / "S2" / "policy.pt").exists()
