"""The cell's gymnasium environments: API conformance, determinism, flags, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import r900ssl.sim
from r900ssl import spec
from r900ssl.errors import ConfigError
from r900ssl.sim.envs import PlanarPushEnv, StackExtendedEnv, StackTwoLayerEnv


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized")  # our actions are metres and radians
@pytest.mark.parametrize("env_id", sorted(r900ssl.sim.ENV_IDS.values()))
def test_env_checker_passes(env_id):
    env = gym.make(env_id, image_size=32)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_observation_layout_and_camera_selection():
    env = StackTwoLayerEnv(image_size=24, cameras=("top",))
    obs, info = env.reset(seed=3)
    assert set(obs) == {"top_rgb", "proprio"}
    assert obs["top_rgb"].shape == (24, 24, 3) and obs["top_rgb"].dtype == np.uint8
    assert obs["proprio"].shape == (spec.PROPRIO_DIM,) and obs["proprio"].dtype == np.float32
    assert {"grasped", "placed", "stacked", "success", "green_start", "red_start"} <= set(info)
    assert obs["top_rgb"].std() > 5  # a real image, not a blank buffer
    env.close()


def test_reset_is_deterministic_under_a_seed_and_starts_are_valid():
    a, b = (
        StackTwoLayerEnv(cameras=("bottom",), image_size=32),
        StackTwoLayerEnv(cameras=("bottom",), image_size=32),
    )
    rng = np.random.default_rng(0)
    actions = [rng.uniform(spec.ACTION_LOW, spec.ACTION_HIGH).astype(np.float32) for _ in range(4)]
    for seed in (0, 7):
        oa, ia = a.reset(seed=seed)
        ob, ib = b.reset(seed=seed)
        np.testing.assert_array_equal(oa["bottom_rgb"], ob["bottom_rgb"])
        np.testing.assert_array_equal(ia["green_start"], ib["green_start"])
        for act in actions:
            oa, *_ = a.step(act)
            ob, *_ = b.step(act)
        np.testing.assert_array_equal(oa["proprio"], ob["proprio"])
        np.testing.assert_array_equal(oa["bottom_rgb"], ob["bottom_rgb"])
    lim = spec.WORKSPACE_HALF - spec.WALL_MARGIN
    for seed in range(30):
        _, info = a.reset(seed=seed)
        g, r = info["green_start"][:2], info["red_start"][:2]
        assert np.linalg.norm(g - r) >= spec.MIN_CUBE_SEPARATION
        assert np.all(np.abs(g) <= lim) and np.all(np.abs(r) <= lim)
    a.close(), b.close()


def test_reset_options_place_cubes_and_reject_bad_values():
    env = StackExtendedEnv(cameras=())
    _, info = env.reset(seed=0, options={"green_start": (0.03, -0.04), "red_start": (-0.04, 0.02)})
    np.testing.assert_allclose(info["green_start"][:2], (0.03, -0.04), atol=5e-4)
    np.testing.assert_allclose(info["red_start"][:2], (-0.04, 0.02), atol=5e-4)
    with pytest.raises(ConfigError, match="green_start"):
        env.reset(seed=0, options={"green_start": (0.2, 0.0)})
    with pytest.raises(ConfigError, match="unknown reset option"):
        env.reset(seed=0, options={"blue_start": (0.0, 0.0)})
    with pytest.raises(ConfigError, match="unknown camera 'side'"):
        StackTwoLayerEnv(cameras=("side",))
    with pytest.raises(ConfigError, match="unknown subtask 'lift'; choices: full, grasp, stack"):
        StackTwoLayerEnv(subtask="lift")
    with pytest.raises(ConfigError, match="action must be 5"):
        env.step(np.zeros(3))


def test_position_control_reaches_the_commanded_target():
    env = StackTwoLayerEnv(cameras=())
    env.reset(seed=0, options={"green_start": (0.04, 0.04), "red_start": (-0.04, -0.04)})
    target = np.array([0.01, -0.02, 0.025, 0.4, 0.5], dtype=np.float32)
    for _ in range(8):
        obs, *_ = env.step(target)
    np.testing.assert_allclose(obs["proprio"][:4], target[:4], atol=1e-3)
    assert abs(obs["proprio"][4] - 0.5) < 0.02


def test_flags_follow_the_sim_state_when_a_cube_is_lifted_and_dropped_on_the_other():
    """Teleoperate a grasp and a stack by hand: grasped latches when lifted, stacked after release."""
    env = StackTwoLayerEnv(cameras=())
    env.reset(
        seed=0,
        options={"green_start": (0.02, 0.0), "red_start": (-0.02, 0.0), "green_yaw": 0.0, "red_yaw": 0.0},
    )
    opened = 0.018 / env.cell.gripper_max_gap
    plan = (
        [(0.02, 0.0, 0.03, 0.0, opened)] * 6
        + [(0.02, 0.0, spec.GRASP_Z, 0.0, opened)] * 4
        + [(0.02, 0.0, spec.GRASP_Z, 0.0, 0.0)] * 4
        + [(0.02, 0.0, 0.03, 0.0, 0.0)] * 4
    )
    for a in plan:
        _, _, term, _, info = env.step(np.array(a, dtype=np.float32))
    assert info["grasped"] and info["holding"] and not info["stacked"]
    plan = (
        [(-0.02, 0.0, 0.03, 0.0, 0.0)] * 6
        + [(-0.02, 0.0, 0.0158, 0.0, 0.0)] * 5
        + [(-0.02, 0.0, 0.0158, 0.0, opened)] * 4
        + [(-0.02, 0.0, 0.03, 0.0, opened)] * 4
    )
    for a in plan:
        _, _, term, _, info = env.step(np.array(a, dtype=np.float32))
        if term:
            break
    assert info["stacked"] and info["success"] and term


def test_no_flag_without_contact_and_truncation_at_max_steps():
    env = StackExtendedEnv(cameras=(), max_steps=3)
    env.reset(seed=1)
    for _ in range(3):
        _, _, term, trunc, info = env.step(
            env.action_space.sample() * 0 + np.array([0, 0, 0.05, 0, 1], np.float32)
        )
    assert not (info["grasped"] or info["placed"] or info["stacked"] or term)
    assert trunc


def test_segmentation_mask_covers_cubes_and_gripper_only():
    env = StackTwoLayerEnv(image_size=64, cameras=("top",))
    obs, _ = env.reset(seed=2)
    mask = env.render_segmentation("top")
    assert mask.shape == (64, 64) and mask.dtype == bool
    assert 0.005 < mask.mean() < 0.3  # cubes + gripper: a small part of the view
    # Masked pixels are where the cubes' colours are: red and green pixels of the frame lie inside it.
    img = obs["top_rgb"].astype(int)
    coloured = (np.abs(img[..., 0] - img[..., 1]) > 80) & (img.max(-1) > 120)
    assert coloured.sum() > 0 and mask[coloured].mean() > 0.9
    np.testing.assert_array_equal(mask, env.render_segmentation("top"))  # deterministic
    env.close()


def test_planar_push_env_has_several_objects_and_moves_them():
    env = PlanarPushEnv(cameras=(), objects=[("cube", "red"), ("ball", "blue", 0.012), ("cube", "yellow")])
    _, info = env.reset(seed=0)
    start = {k: v.copy() for k, v in info["objects"].items()}
    assert len(start) == 3
    name, pos = next(iter(start.items()))
    # Push the first object: come down beside it and sweep through it.
    for a in [(pos[0] - 0.02, pos[1], 0.03), (pos[0] - 0.02, pos[1], 0.008)] + [
        (pos[0] + 0.01 * k, pos[1], 0.008) for k in range(-1, 3)
    ]:
        for _ in range(3):
            _, _, term, _trunc, info = env.step(np.array([*a, 0.0, 0.0], dtype=np.float32))
    assert not term
    assert np.linalg.norm(info["objects"][name][:2] - start[name][:2]) > 0.005
    with pytest.raises(ConfigError, match="unknown push object colour 'pink'"):
        PlanarPushEnv(objects=[("cube", "pink")])
