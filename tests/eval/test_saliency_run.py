"""python -m r900ssl.saliency end to end: sim episode -> replayed masks -> grid, JSON, video."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from r900ssl.errors import ConfigError
from r900ssl.sim.gl import preload_triton

# timm/torchvision and diffusers pull in triton; importing it after MuJoCo has opened an EGL context
# segfaults, so load it before the fixtures build the simulator.
preload_triton()

SIZE = 64


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    from r900ssl.data.episodes import Episode, EpisodeWriter
    from r900ssl.sim import make_env
    from r900ssl.sim.actors import ScriptedExpert

    path = tmp_path_factory.mktemp("demos") / "demos.hdf5"
    env = make_env("stack_extended", image_size=SIZE, cameras=("top",))
    obs, info = env.reset(seed=3)
    expert = ScriptedExpert("stack_extended", rng=np.random.default_rng(3))
    expert.reset(env)
    frames, proprio, actions = [], [], []
    for _ in range(12):
        a = expert.act(obs, info)
        frames.append(obs["top_rgb"])
        proprio.append(obs["proprio"])
        actions.append(a)
        obs, _, _, _, info = env.step(a)
    env.close()
    attrs = {"success": False, "task": "stack_extended", "subtask": "full", "stage": "demo", "seed": 3,
             "green_start": info["green_start"], "red_start": info["red_start"]}  # fmt: skip
    with EpisodeWriter(path) as w:
        w.write(Episode(name="demo_3", top_rgb=np.stack(frames), proprio=np.stack(proprio),
                        actions=np.stack(actions), attrs=attrs))  # fmt: skip
    return path


@pytest.fixture(scope="module")
def dp_checkpoint(demo_file, tmp_path_factory):
    from r900ssl.policies import build_policy
    from r900ssl.policies.dataset import DemoDataset

    torch.manual_seed(0)
    policy = build_policy("diffusion", encoder={"name": "resnet_tiny"}, image_size=SIZE, down_dims=[16, 32],
                          step_embed_dim=16, n_groups=4, num_kp=8, feature_dim=16)  # fmt: skip
    policy.set_normalizer(DemoDataset(demo_file, n_obs_steps=2, horizon=16).get_normalizer())
    return policy.save(tmp_path_factory.mktemp("policy") / "dp.pt")


def test_diffusion_target_is_the_policys_ddim_action(dp_checkpoint, demo_file):
    from r900ssl.eval.saliency.run import read_episode
    from r900ssl.policies import build_policy
    from r900ssl.policies.base import load_policy, read_checkpoint

    ckpt = read_checkpoint(dp_checkpoint)
    policy = build_policy("diffusion", **{**ckpt["config"], "sampler": "ddim", "num_inference_steps": 4})
    policy.load_weights(ckpt["state_dict"])
    policy.eval()
    _, frames, proprio, _, _ = read_episode(demo_file, 0, "top")
    obs = {"top_rgb": frames[4:6], "proprio": proprio[4:6]}
    setups = [policy.saliency_target(obs, k, ddim_steps=4, seed=7) for k in range(5)]
    noise = torch.randn((1, 16, 5), generator=torch.Generator().manual_seed(7))
    encoder, unet = policy.inference_modules()
    with torch.no_grad():
        cond = policy.global_condition(
            encoder, torch.as_tensor(obs["top_rgb"])[None], torch.as_tensor(obs["proprio"])[None]
        )
        expected = policy.sample_normalized(unet, cond, noise=noise)[0, 1]  # executed step n_obs_steps - 1
        got = torch.stack([s.model(s.pixels)[0] for s in setups])
    # The policy's own configured 4-step DDIM on uint8 frames = the saliency scalar of the crop pixels.
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-4)
    setup = setups[0]
    assert setup.to_frame(torch.ones(1, *setup.pixels.shape[-2:])).shape == (1, SIZE, SIZE)
    assert load_policy(dp_checkpoint).name == "diffusion"


def test_run_saliency_writes_grid_json_video_and_share(dp_checkpoint, demo_file, tmp_path):
    from r900ssl.eval.saliency.run import run_saliency

    out = tmp_path / "sal" / "saliency.png"
    result = run_saliency({"policy_path": str(dp_checkpoint), "demos": str(demo_file), "frames": 3,
                           "component": "x", "ddim_steps": 2, "output": str(out), "video": True,
                           "video_stride": 6})  # fmt: skip
    assert out.is_file() and (out.parent / "saliency.mp4").is_file()
    saved = json.loads((out.parent / "saliency.json").read_text())
    assert saved == json.loads(json.dumps(result))
    assert [f["step"] for f in saved["frames"]] == [0, 6, 11]
    assert saved["replay"]["max_frame_diff"] == 0.0  # the simulator replays the episode exactly
    assert 0.0 < saved["area_fraction"] < 1.0
    assert 0.0 <= saved["task_area_share"] <= 1.0
    assert saved["bias_layers"] > 0 and "DDIM" in saved["explained"]


@pytest.mark.slow
def test_bare_encoder_and_cli(demo_file, tmp_path):
    from r900ssl.eval.saliency.run import run_saliency

    with pytest.raises(ConfigError, match="exactly one of policy_path"):
        run_saliency({"demos": str(demo_file)})
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = tmp_path / "enc.png"
    run = subprocess.run([sys.executable, "-m", "r900ssl.saliency", "encoder_only=resnet_tiny", f"demos={demo_file}",
                          "frames=2", "task_area=false", f"output={out}"],
                         check=False, capture_output=True, text=True, env=env, cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr
    saved = json.loads((tmp_path / "saliency.json").read_text())
    assert saved["task_area_share"] is None and "feature vector" in saved["explained"]
    with pytest.raises(ConfigError, match=r"episode index 5 out of range; the set has 1 episodes \(0..0\)"):
        run_saliency({"encoder_only": "resnet_tiny", "demos": str(demo_file), "episode": 5})


def test_bc_gmm_target_is_the_low_noise_mode_action(demo_file):
    from r900ssl.eval.saliency.run import read_episode
    from r900ssl.policies import build_policy
    from r900ssl.policies.dataset import DemoDataset
    from r900ssl.policies.gmm import gmm_mode

    torch.manual_seed(0)
    policy = build_policy("bc_gmm", encoder={"name": "resnet_tiny"}, hidden_dims=[32]).eval()
    policy.set_normalizer(DemoDataset(demo_file).get_normalizer())
    _, frames, proprio, _, _ = read_episode(demo_file, 0, "top")
    obs = {"top_rgb": frames[5:6], "proprio": proprio[5:6]}
    setups = [policy.saliency_target(obs, k) for k in range(5)]
    with torch.no_grad():
        means, _, logits = policy.mixture({k: torch.as_tensor(v)[None] for k, v in obs.items()})
        expected = gmm_mode(means, logits)[0]
        got = torch.stack([s.model(s.pixels)[0] for s in setups])
        norm = policy.saliency_target(obs, None)
        torch.testing.assert_close(norm.model(norm.pixels)[0], expected.norm())
    torch.testing.assert_close(got, expected)
    setup = setups[0]
    # The map is over the frame, and the encoder's bias layers (not the head's) are drawn.
    assert setup.to_frame(torch.ones(1, 64, 64)).shape == (1, SIZE, SIZE)
    assert setup.layers_from is policy.encoder.encoder


def test_saliency_target_of_a_head_without_one_is_a_one_line_error():
    from r900ssl.policies.base import Policy

    class Plain(Policy):
        name = "plain"

    with pytest.raises(ConfigError, match=r"^policy 'plain' defines no saliency target"):
        Plain({}).saliency_target({}, 0)


def test_the_bottom_cameras_task_area_share_is_not_zero_while_the_gripper_holds_a_cube(tmp_path):
    """The bottom camera looks up through the transparent plate; the task-area mask must see through it
    too, so a bottom-camera saliency map gets a share of its mass on the cube and the gripper."""
    from r900ssl.data.episodes import Episode, EpisodeWriter
    from r900ssl.eval.saliency.run import run_saliency
    from r900ssl.sim import make_env
    from r900ssl.sim.actors import ScriptedExpert

    env = make_env("stack_two_layer", image_size=SIZE, cameras=("bottom",))
    obs, info = env.reset(seed=5)
    expert = ScriptedExpert(rng=np.random.default_rng(5))
    expert.reset(env)
    frames, proprio, actions, held = [], [], [], None
    for _ in range(env.unwrapped.max_steps):
        a = expert.act(obs, info)
        frames.append(obs["bottom_rgb"]), proprio.append(obs["proprio"]), actions.append(a)
        if info["holding"] and obs["proprio"][2] > 0.012:  # the cube between the fingers, lifted
            held = len(frames) - 1
            break
        obs, _, _, _, info = env.step(a)
    assert held is not None, "the scripted expert should lift the cube"
    env.close()
    attrs = {"success": False, "task": "stack_two_layer", "subtask": "full", "stage": "demo", "seed": 5,
             "green_start": info["green_start"], "red_start": info["red_start"]}  # fmt: skip
    path = tmp_path / "bottom.hdf5"
    with EpisodeWriter(path) as w:
        w.write(Episode(name="demo_5", top_rgb=np.stack(frames), bottom_rgb=np.stack(frames), proprio=np.stack(proprio),
                        actions=np.stack(actions), attrs=attrs))  # fmt: skip
    out = run_saliency({"encoder_only": "resnet_tiny", "demos": str(path), "camera": "bottom", "steps": [0, held],
                        "output": str(tmp_path / "sal.png")})  # fmt: skip
    assert out["replay"]["reason"] is None, out["replay"]
    shares = {r["step"]: r for r in out["frames"]}
    assert shares[held]["area_fraction"] > 0 and shares[held]["task_area_share"] > 0, shares
