"""End to end: expert demonstrations -> train_policy (one Trainer, cached features) -> closed-loop rollouts.

Ten expert demonstrations of stack_two_layer from one fixed start (the expert's pace and waypoint
noise differ per demonstration: the spread around the path is what teaches the policy to get back on
it), a frozen *random* resnet_tiny at 64 px, BC-GMM tiny for 6000 steps (lr 3e-3, cosine),
standardised features, 2 mm of proprio noise in training, the mixture's mode at evaluation, idle steps
skipped (the default for one-step policies: docs/findings.md, "Why it failed and what fixed it").
What is asserted: the head fits the demonstrations (PE in env units), in the simulator the policy,
started where the demonstrations started, stays on their path in closed loop (every state within the
grasp tolerance of a state some demonstration passed through: the policy may move at another pace than
any one of them), and it grasps the green cube (the simulator's latched `grasp` flag). Whether it then stacks is printed, not asserted: over 16
training seeds every policy grasped and stacked, but on a perturbed float path 2 of 8 grasped without
stacking (docs/findings.md, "Closed-loop tests over training seeds"), so a stack from one training
is not a fact about the code.
"""

import numpy as np
import pytest

from r900ssl.sim.gl import preload_triton
from r900ssl.spec import GRASP_TOLERANCE

# Both tests share one module fixture that trains the head for minutes.
pytestmark = pytest.mark.slow

preload_triton()  # triton must load before any MuJoCo EGL context (r900ssl.sim.gl)

ENV_SEED = 0  # every demonstration and rollout starts from env.reset(seed=0): same cubes, same yaws
N_DEMOS = 10  # 3 grasp but do not stack; 10 stack (docs/findings.md, "Why it failed and what fixed it")
STEPS = 6000
# Training seed 0. With this noise every one of 16 training seeds grasped, and 8 of 8 on a perturbed float
# path; without it 7 of 8 (docs/findings.md, "Closed-loop tests over training seeds").
PROPRIO_NOISE = "[0.002,0.002,0.002,0.0,0.02]"
# Closed-loop steps compared with the demonstrated path. Over 16 trainings (seeds 0-7, both float paths) the
# farthest state lay 0.7-3.9 mm from it; the distance to the state a demonstration had at the same step reached
# 8.5 mm (a policy that runs ahead of the demonstrations' pace is still on their path).
TRACKED_STEPS = 8


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from hydra import compose, initialize_config_dir

    from r900ssl.cli import CONFIG_DIR
    from r900ssl.data.episodes import Episode, EpisodeWriter
    from r900ssl.policies.train import train
    from r900ssl.sim import make_env
    from r900ssl.sim.actors import ScriptedExpert

    tmp = tmp_path_factory.mktemp("overfit")
    env = make_env("stack_two_layer", image_size=64, cameras=("top",))
    demos = []
    with EpisodeWriter(tmp / "demos.hdf5") as w:
        for k in range(N_DEMOS):
            obs, info = env.reset(seed=ENV_SEED)
            expert = ScriptedExpert(rng=np.random.default_rng([k, 1]))
            expert.reset(env)
            frames, proprio, actions = [], [], []
            while True:
                frames.append(obs["top_rgb"])
                proprio.append(obs["proprio"])
                actions.append(expert.act(obs, info))
                obs, _, terminated, truncated, info = env.step(actions[-1])
                if terminated or truncated or expert.done:
                    break
            assert info["success"], "the scripted expert should succeed from this start"
            ep = Episode(name=f"demo_{k}", top_rgb=np.stack(frames), proprio=np.stack(proprio).astype(np.float32),
                         actions=np.stack(actions).astype(np.float32),
                         attrs={"success": True, "task": "stack_two_layer", "subtask": "full", "stage": "demo",
                                "seed": ENV_SEED, "green_start": np.asarray(info["green_start"]),
                                "red_start": np.asarray(info["red_start"])})
            w.write(ep)
            demos.append(ep)
    env.close()
    with initialize_config_dir(CONFIG_DIR, version_base=None):
        cfg = compose("train_policy", overrides=[
            "policy=bc_gmm_tiny", f"data.episodes={tmp / 'demos.hdf5'}", f"run_dir={tmp / 'run'}",
            f"features.cache_dir={tmp / 'cache'}", "data.val_fraction=0", f"trainer.max_steps={STEPS}", "trainer.lr=3e-3",
            "trainer.schedule=cosine", "trainer.log_every=250", "trainer.progress=false", "trainer.device=cpu",
            "policy.eval_sampling=mode", "policy.feature_norm=true",
            # The 10-demo / 6000-step stack was measured with unbounded means; with robomimic's tanh means
            # (the default) training seed 0 grasps but does not stack (one seed measured).
            "policy.mean_activation=none", f"policy.proprio_noise={PROPRIO_NOISE}",
        ])
    summary = train(cfg)
    return summary, demos


def test_head_fits_the_demonstrations(trained):
    from r900ssl.policies.base import load_policy
    from r900ssl.policies.pe import evaluate_pe, pe_dataset

    summary, _ = trained
    assert summary["steps"] == STEPS and summary["data"]["cached_features"] and summary["data"]["skip_idle_steps"]
    assert summary["last_train_metrics"]["nll"] < 0  # a sharp density on the demonstrated actions
    policy = load_policy(summary["policy_path"])
    pe = evaluate_pe(policy, pe_dataset(policy, summary["data"]["episodes"]))
    # metres: the mixture's best component reproduces the demonstrated targets to about a millimetre
    assert max(pe["per_dim"][d] for d in ("x", "y", "z")) < 0.002, pe


def test_policy_tracks_the_demonstrations_in_closed_loop_and_is_evaluated_from_their_start(trained):
    from r900ssl.eval.runner import SimRunner
    from r900ssl.policies.base import load_policy
    from r900ssl.sim import make_env

    summary, demos = trained
    policy = load_policy(summary["policy_path"])
    env = make_env("stack_two_layer", image_size=64, cameras=("top",))
    obs, _ = env.reset(seed=ENV_SEED)
    policy.reset(seed=ENV_SEED)
    path = np.concatenate([d.proprio[:, :3] for d in demos])  # every demonstrated (x, y, z), metres
    gaps = []
    for _ in range(TRACKED_STEPS):
        action = policy.predict_action({"top_rgb": obs["top_rgb"][None], "proprio": obs["proprio"][None]})[0]
        obs, *_ = env.step(action)
        gaps.append(float(np.abs(path - obs["proprio"][:3]).max(axis=1).min()))  # to the nearest demonstrated state
    env.close()
    assert max(gaps) < GRASP_TOLERANCE[0], gaps  # within the 5 mm grasp tolerance of the demonstrated path

    out = SimRunner("stack_two_layer", workers=0, image_size=64, max_steps=80,
                    starts=[{"seed": ENV_SEED}]).run(summary["policy_path"])
    assert out["n_completed"] == 1 and set(out["metrics"]) == {"grasp", "stack"}
    rollout = out["rollouts"][0]
    assert rollout["green_start"] == pytest.approx(list(demos[0].attrs["green_start"][:2]))
    print("overfit rollout from the demonstrations' start:", {k: rollout[k] for k in ("grasp", "stack", "steps")})
    assert rollout["grasp"], rollout  # the simulator's latched grasp flag: cube between the fingers, lifted
