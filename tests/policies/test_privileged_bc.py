"""scripts/privileged_bc.py: the privileged-state control runs end to end and reports what it measured."""

import json

from tests._helpers.scripts import load_script


def _load():
    return load_script("privileged_bc")


def test_cube_state_is_the_simulators_pose():
    import numpy as np

    from r900ssl.sim.envs import StackTwoLayerEnv

    mod = _load()
    env = StackTwoLayerEnv(cameras=())
    env.reset(seed=2)
    s = mod.cube_state(env)
    assert s.shape == (10,)
    assert np.allclose(s[:3], env.object_pos("green_cube"), atol=1e-6)
    assert np.allclose(s[5:8], env.object_pos("red_cube"), atol=1e-6)


def test_a_tiny_run_writes_one_row_per_setting(tmp_path):
    mod = _load()
    out = tmp_path / "rows.json"
    rows = mod.main(["--demos", "2", "--steps", "5", "--rollouts", "1", "--frame", "absolute", "relative",
                     "--json", str(out)])
    assert [r["frame"] for r in rows] == ["absolute", "relative"]
    assert json.loads(out.read_text()) == rows
    for r in rows:
        assert 0 <= r["grasp"] <= r["rollouts"] == 1
