"""Success evaluation: seeded starts, metrics, crashing workers, results files."""

import json

import pytest

from r900ssl.errors import ConfigError
from r900ssl.eval.results import write_results
from r900ssl.eval.runner import SimRunner, rollout_starts
from r900ssl.policies import build_policy

FAKE = "tests._helpers.fake_env:make_env"


@pytest.fixture(scope="module")
def policy():
    return build_policy("bc_gmm", encoder={"name": "resnet_tiny"}, hidden_dims=[8], eval_sampling="mode")


def test_starts_are_deterministic_and_distinct():
    a, b = rollout_starts(20, seed=3), rollout_starts(20, seed=3)
    assert a == b and len({s["seed"] for s in a}) == 20
    assert rollout_starts(20, seed=4) != a
    fixed = rollout_starts(3, seed=0, positions=[{"green_start": (0.01, 0.02), "red_start": (-0.03, 0.0)}])
    assert fixed[0]["green_start"] == [0.01, 0.02] and "green_start" not in fixed[1]
    with pytest.raises(ConfigError, match="n_rollouts must be >= 1; found 0"):
        rollout_starts(0)


def test_inline_run_counts_metrics_from_flags(policy):
    out = SimRunner("stack_two_layer", n_rollouts=6, seed=0, workers=0, image_size=16, env_factory=FAKE).run(policy)
    expected = sum(r["green_start"][0] > 0 for r in out["rollouts"])
    assert out["metrics"]["grasp"]["successes"] == expected and out["metrics"]["grasp"]["trials"] == 6
    assert out["metrics"]["stack"]["successes"] == 0
    assert all(r["steps"] == 3 for r in out["rollouts"])


@pytest.mark.slow
def test_crashing_worker_is_reported_with_its_seed_and_the_rest_completes(policy, monkeypatch, tmp_path):
    starts = rollout_starts(5, seed=1)
    monkeypatch.setenv("R900_TEST_CRASH_SEED", str(starts[1]["seed"]))
    monkeypatch.setenv("R900_TEST_RAISE_SEED", str(starts[3]["seed"]))
    # spawn: the workers must see the variables set just now. A forkserver started by an earlier test in
    # this process keeps the environment it was started with, and forks every later worker from it.
    runner = SimRunner("stack_two_layer", n_rollouts=5, seed=1, workers=2, image_size=16, env_factory=FAKE,
                       work_dir=tmp_path, start_method="spawn")
    out = runner.run(policy)
    assert out["n_completed"] == 3 and out["n_crashed"] == 2
    crashed = {c["seed"]: c["error"] for c in out["crashed"]}
    assert "worker process died (exit code 7)" in crashed[starts[1]["seed"]]
    assert "simulator exploded" in crashed[starts[3]["seed"]]
    assert [r["seed"] for r in out["rollouts"]] == [starts[i]["seed"] for i in (0, 2, 4)]
    assert out["metrics"]["grasp"]["trials"] == 3

    paths = write_results(tmp_path / "run", {"policy": "test", "success": out})
    saved = json.loads(paths["json"].read_text())
    assert saved["success"]["n_crashed"] == 2 and paths["success_map"].stat().st_size > 0
    md = paths["markdown"].read_text()
    assert f"seed {starts[1]['seed']}: worker process died" in md and "| grasp | stack |" in md


def test_unknown_task_is_one_line():
    with pytest.raises(ConfigError, match="unknown task 'stack' for success evaluation; choices: stack_two_layer, stack_extended"):
        SimRunner("stack")


def test_videos_are_readable_mp4s(policy, tmp_path):
    import cv2

    out = SimRunner("stack_two_layer", n_rollouts=2, seed=0, workers=0, image_size=16, env_factory=FAKE,
                    video_dir=tmp_path / "videos", n_videos=1).run(policy)
    assert "video" in out["rollouts"][0] and "video" not in out["rollouts"][1]
    cap = cv2.VideoCapture(out["rollouts"][0]["video"])
    frames = 0
    while cap.read()[0]:
        frames += 1
    cap.release()
    assert frames == out["rollouts"][0]["steps"] + 1  # the first observation and one frame per step


@pytest.mark.parametrize("workers", [0, 2])
def test_each_rollout_is_logged_as_it_ends_and_a_rerun_runs_only_the_missing_ones(policy, tmp_path, workers):
    log = tmp_path / "rollouts.jsonl"
    kw = {"n_rollouts": 4, "seed": 0, "workers": workers, "image_size": 16, "env_factory": FAKE}
    full = SimRunner("stack_two_layer", **kw, log_path=log, log_settings={"policy": "p.pt"}).run(policy)
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert lines[0]["settings"]["policy"] == "p.pt" and sorted(r["index"] for r in lines[1:]) == [0, 1, 2, 3]
    # a kill after two rollouts (and half a line): the rerun keeps those two and runs the other two
    log.write_text("".join(json.dumps(r) + "\n" for r in lines[:3]) + '{"index": 2, "se')
    calls = []
    import r900ssl.eval.runner as runner_module

    original = runner_module.run_rollout

    def counting(*args, **kwargs):
        calls.append(args[3]["seed"])
        return original(*args, **kwargs)

    if workers == 0:
        runner_module.run_rollout = counting
    try:
        again = SimRunner("stack_two_layer", **kw, log_path=log, log_settings={"policy": "p.pt"}).run(policy)
    finally:
        runner_module.run_rollout = original
    if workers == 0:
        assert sorted(calls) == sorted(r["seed"] for r in full["rollouts"] if r["index"] >= 2)
    assert [r["seed"] for r in again["rollouts"]] == [r["seed"] for r in full["rollouts"]]
    assert again["metrics"] == full["metrics"]
    records = []
    for line in log.read_text().splitlines()[1:]:
        if line.endswith("}"):
            records.append(json.loads(line)["index"])
    assert sorted(records) == [0, 1, 2, 3]  # the cut line stays alone; the new records are whole
    with pytest.raises(ConfigError, match=r"another evaluation \(policy: 'p.pt' -> 'q.pt'\)"):
        SimRunner("stack_two_layer", **kw, log_path=log, log_settings={"policy": "q.pt"}).run(policy)


def test_a_policy_trained_on_the_bottom_camera_is_rolled_out_on_bottom_frames():
    """The rollout renders the policy's own camera (its checkpoint's ``camera``) into the image input."""
    import numpy as np

    from r900ssl.eval.rollout import run_rollout
    from r900ssl.sim.envs import StackTwoLayerEnv

    seen = []

    class Recorder:
        n_obs_steps, n_action_steps = 1, 1

        def reset(self, seed=None):
            pass

        def predict_action(self, obs):
            seen.append(obs["top_rgb"][-1].copy())
            return np.array([[0.0, 0.068, 0.045, 0.0, 1.0]], np.float32)

    env = StackTwoLayerEnv(cameras=("bottom",), image_size=32, max_steps=2)
    try:
        run_rollout(Recorder(), env, "stack_two_layer", {"seed": 3}, camera="bottom")
        assert len(seen) == 2
        assert np.array_equal(seen[-1], env.render_camera("bottom"))
        assert not np.array_equal(seen[-1], env.render_camera("top"))
        import pytest

        from r900ssl.errors import ConfigError

        with pytest.raises(ConfigError, match="renders no 'top' camera"):
            run_rollout(Recorder(), env, "stack_two_layer", {"seed": 3}, camera="top")
    finally:
        env.close()
