"""Camera-based detectors: calibration, colour tracking, and agreement with the simulator's ground truth."""

import numpy as np
import pytest

from r900ssl import spec
from r900ssl.errors import ConfigError, DataError
from r900ssl.sim.actors import RandomGraspActor, RandomStackActor, ScriptedExpert
from r900ssl.sim.detect import CubeTracker, PlaneCamera, SuccessDetector, colour_mask, find_blob
from r900ssl.sim.envs import StackExtendedEnv, StackTwoLayerEnv


def test_plane_camera_round_trip_and_matches_the_model():
    env = StackTwoLayerEnv(cameras=(), image_size=128)
    env.reset(seed=0)
    for name in ("top", "bottom"):
        cam = PlaneCamera.for_cell(name, 128)
        live = PlaneCamera.from_model(env.model, env.data, name, 128)
        np.testing.assert_allclose(cam.pos, live.pos, atol=1e-9)
        np.testing.assert_allclose(cam.rot, live.rot, atol=1e-9)
        pts = np.array([[0.03, -0.02, 0.0], [-0.05, 0.04, 0.01]])
        uv = cam.project(pts)
        np.testing.assert_allclose(cam.to_plane(uv, pts[:, 2]), pts, atol=1e-9)
    with pytest.raises(ConfigError, match="unknown camera 'side'"):
        PlaneCamera.for_cell("side")


def test_bottom_blob_centroid_lands_on_the_cube_through_the_plate():
    env = StackTwoLayerEnv(cameras=("bottom",), image_size=128)
    obs, info = env.reset(seed=4)
    tracker = CubeTracker(128)
    st = tracker.update(obs["bottom_rgb"])
    for colour in ("red", "green"):
        view = st.cubes[colour]
        assert view.bottom is not None and 0.7 < view.bottom.fraction < 1.6
        err = np.abs(view.plate_xy - info[f"{colour}_start"][:2]).max()
        assert err < 0.001, f"{colour}: {err * 1000:.2f} mm"


def test_colour_mask_rejects_bad_input_and_finds_nothing_in_an_empty_frame():
    with pytest.raises(ConfigError, match="unknown cube colour 'blue'"):
        colour_mask(np.zeros((4, 4, 3), np.uint8), "blue")
    with pytest.raises(DataError, match=r"expected an \(H, W, 3\) uint8 frame"):
        colour_mask(np.zeros((4, 4), np.uint8), "red")
    grey = np.full((32, 32, 3), 128, np.uint8)
    assert find_blob(colour_mask(grey, "red"), expected_area=50.0) is None
    with pytest.raises(DataError, match="bottom_rgb has shape"):
        CubeTracker(64).update(np.zeros((32, 32, 3), np.uint8))


def _episode(kind, seed, size=128):
    kw = {"image_size": size, "terminate_on_success": False}
    rng = np.random.default_rng([seed, 1])
    if kind == "expert":
        env, actor = StackTwoLayerEnv(**kw), ScriptedExpert("stack_two_layer", rng=rng, noise=0.002)
    elif kind == "extended":
        env, actor = StackExtendedEnv(**kw), ScriptedExpert("stack_extended", rng=rng)
    elif kind == "grasp":
        env, actor = StackTwoLayerEnv(subtask="grasp", **kw), RandomGraspActor(rng=rng, sample_half=0.02)
    else:
        env, actor = StackTwoLayerEnv(subtask="stack", **kw), RandomStackActor(rng=rng, radius=0.008)
    obs, info = env.reset(seed=seed)
    actor.reset(env)
    det = SuccessDetector(env.task, env.subtask, image_size=size, max_gap=env.cell.gripper_max_gap)
    det.update(obs["bottom_rgb"], obs["top_rgb"], obs["proprio"])
    for _ in range(env.max_steps):
        obs, _, _, trunc, info = env.step(actor.act(obs, info))
        det.update(obs["bottom_rgb"], obs["top_rgb"], obs["proprio"])
        if trunc or actor.done:
            break
    env.close()
    return det.label(), info


@pytest.mark.slow
def test_detector_labels_agree_with_the_simulator_on_random_episodes():
    """Episodes of every kind, with successes and failures of every stage (target: >= 98 %
    label agreement, < 2 mm start error; docs/sim.md reports the figures on 200 episodes)."""
    labels, errors, sim_success = [], [], []
    for i, kind in enumerate(["expert", "extended", "grasp", "stack"] * 2):
        label, info = _episode(kind, seed=900 + i)
        keys = ("grasped", "placed", "stacked", "success")
        labels.append([label[k] == info[k] for k in keys])
        sim_success.append(info["success"])
        for c in ("green", "red"):
            errors.append(np.abs(label[f"{c}_start"][:2] - info[f"{c}_start"][:2]).max())
    assert 0 < sum(sim_success) < len(sim_success)  # both outcomes were exercised
    assert np.mean(labels) >= 0.98 and np.all(labels), labels
    assert max(errors) < 0.002


def test_bottom_camera_alone_labels_an_expert_stack():
    env = StackTwoLayerEnv(image_size=128, cameras=("bottom",), terminate_on_success=False)
    obs, info = env.reset(seed=3)
    expert = ScriptedExpert(rng=np.random.default_rng([3, 1]))
    expert.reset(env)
    frames, proprio = [obs["bottom_rgb"]], [obs["proprio"]]
    while not expert.done and len(frames) < env.max_steps:
        obs, _, _, _, info = env.step(expert.act(obs, info))
        frames.append(obs["bottom_rgb"]), proprio.append(obs["proprio"])
    assert info["success"]
    label = SuccessDetector(max_gap=env.cell.gripper_max_gap).label_episode(
        np.stack(frames), None, np.stack(proprio)
    )
    assert label["grasped"] and label["stacked"] and label["success"]
    assert np.abs(label["green_start"][:2] - info["green_start"][:2]).max() < 0.002
    assert label["green_start"][2] == spec.CUBE_REST_Z


@pytest.mark.parametrize(
    "offset, z, stacked",
    [
        (
            (0.0043, 0.0019),
            0.015,
            True,
        ),  # on red, near the x tolerance (a case that once fooled the bottom check)
        ((-0.002, 0.006), 0.015, True),
        ((0.0, 0.0105), 0.005, False),  # on the plate touching red, behind it (top view would say "on red")
        ((0.0105, 0.0), 0.005, False),  # on the plate touching red, beside it
        ((0.009, 0.0), 0.015, False),  # posed over red's edge, beyond the 5.8 mm tolerance
    ],
)
def test_stacked_decision_on_posed_scenes(offset, z, stacked):
    import mujoco

    env = StackTwoLayerEnv(image_size=128)
    env.reset(seed=11, options={"red_start": (0.02, -0.01), "green_start": (-0.03, 0.03), "red_yaw": 0.0})
    env._set_free_body("green_cube", np.array([0.02, -0.01]) + offset, 0.0, z)
    mujoco.mj_forward(env.model, env.data)
    top, bottom = env.render_camera("top"), env.render_camera("bottom")
    det = SuccessDetector()
    decision = det.frame_decisions(det.tracker.update(bottom, top, env.proprio()))
    assert decision["stacked"] is stacked
    env.close()
