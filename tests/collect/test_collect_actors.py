"""Collection actors: independent random streams, bounded-speed policy commands, S4's policy grasp +
random drop-off."""

import numpy as np
import pytest

from r900ssl.collect.actors import PolicyActor, _rate_limit, build_actor
from r900ssl.sim import make_env
from r900ssl.sim.actors import ScriptedExpert


def test_random_pickups_do_not_reuse_the_simulators_seed_stream():
    env = make_env("stack_two_layer", subtask="grasp", cameras=())
    for seed in range(5):
        _, info = env.reset(seed=seed)
        actor = build_actor("random_grasp", seed)
        actor.reset(env)
        actor.act()
        assert np.abs(actor.target - info["green_start"][:2]).max() > 1e-6


def test_rate_limit_bounds_each_step_like_the_arms_controller():
    last = np.array([0.0, 0.0, 0.03, 0.0, 1.0])
    out = _rate_limit(last, np.array([0.05, 0.0, 0.0, 1.0, 0.0]), 0.012, 0.008, 0.3)
    np.testing.assert_allclose(out, [0.012, 0.0, 0.022, 0.3, 0.0])
    near = np.array([0.001, 0.002, 0.029, 0.1, 1.0])
    np.testing.assert_allclose(_rate_limit(last, near, 0.012, 0.008, 0.3), near)


class ExpertAsPolicy:
    """A stand-in 'policy' that grasps like the scripted expert (reads the simulator): tests S4's wiring."""

    n_obs_steps = 1

    def __init__(self, env):
        self.env = env
        self.expert = ScriptedExpert(rng=np.random.default_rng(0), stop_after_grasp=True)

    def reset(self, seed=None):
        self.expert.reset(self.env)

    def predict_action(self, obs):
        return self.expert.act()[None]


@pytest.mark.parametrize("seed", [0, 1])
def test_s4_policy_grasp_then_random_drop_off(seed):
    env = make_env("stack_two_layer", subtask="full", cameras=("top",), image_size=32)
    obs, info = env.reset(seed=seed)
    actor = build_actor("policy_then_random_drop", seed, policy=ExpertAsPolicy(env), drop_radius=0.02)
    actor.reset(env)
    for _ in range(150):
        a = actor.act(obs, info)
        if actor.done:
            break
        obs, _, _, _, info = env.step(a)
    assert actor.grasp_ok and info["grasped"]
    red = info["red_start"][:2]
    assert np.linalg.norm(actor.target[:2] - red) <= 0.02 + 1e-9  # drop-off sampled near the red cube
    assert obs["proprio"][4] > 0.3  # released


def test_policy_actor_queues_chunks():
    class Chunky:
        n_obs_steps = 1

        def reset(self, seed=None):
            self.calls = 0

        def predict_action(self, obs):
            self.calls += 1
            return np.tile(obs["proprio"][-1], (3, 1))

    pol = Chunky()
    actor = PolicyActor(pol, seed=0)
    actor.reset()
    obs = {"top_rgb": np.zeros((4, 4, 3), np.uint8), "proprio": np.array([0, 0, 0.03, 0, 1], np.float32)}
    for _ in range(4):
        actor.act(obs)
    assert pol.calls == 2


class FrameRecorder:
    """A stand-in policy that keeps the image it was given and holds the arm still."""

    n_obs_steps = 1

    def reset(self, seed=None):
        self.seen = []

    def predict_action(self, obs):
        self.seen.append(obs["top_rgb"].copy())
        return obs["proprio"][-1][None]


@pytest.mark.parametrize("camera", ["top", "bottom"])
def test_policy_actor_feeds_the_chosen_camera_as_the_policys_image(camera):
    pol = FrameRecorder()
    actor = build_actor("policy", 0, policy=pol, camera=camera)
    actor.reset()
    top, bottom = np.full((4, 4, 3), 1, np.uint8), np.full((4, 4, 3), 2, np.uint8)
    actor.act({"top_rgb": top, "bottom_rgb": bottom, "proprio": np.array([0, 0, 0.03, 0, 1], np.float32)})
    assert int(pol.seen[0][-1, 0, 0, 0]) == (1 if camera == "top" else 2)


def test_policy_actor_rejects_an_unknown_camera_naming_the_choices():
    with pytest.raises(ValueError, match="unknown policy camera 'side'; choices: bottom, top"):
        PolicyActor(FrameRecorder(), camera="side")
