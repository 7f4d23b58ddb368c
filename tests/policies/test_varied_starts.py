"""End to end from varied starts: a frozen random-init encoder's BC-GMM grasps more often than chance.

The whole toolkit path at the smallest size measured to learn (docs/resolving_power.md, "The
demonstrator's yaw"): 150 scripted demonstrations of stack_two_layer from the environment's full start
distribution, rendered at 64 px (the policy sees the bottom camera), the demonstrator grasping at its own yaw with the
hand opened to 26 mm (``expert.grasp_yaw=keep``, ``expert.hold_gap=0.026``); a frozen random-init
``vit_tiny`` read by a spatial softmax trained with the BC-GMM head (``policy.readout=spatial_softmax``),
relative actions, 8,000 steps; then 30 rollouts from unseen varied starts.

What is asserted: the Wilson 95 % lower bound of the grasp rate exceeds the random grasp actor's rate
over the same square (3.9 %, 117/3000: docs/sim.md), so the policy's grasps are not luck.

Not yet met at this size, so the test runs only when asked (``R900SSL_RESEARCH_TESTS=1``): on these
demonstrations the toolkit's policy grasped 2/30 [0.02, 0.21], and the in-session harness 8/30 with one
random encoder and 3/30 with another (docs/resolving_power.md): the spread between random encoders and
training seeds is as large as the effect at 150 demonstrations. It needs a larger size than a
suite of under 15 minutes can afford, or a stronger recipe.
"""

import os

import pytest

from r900ssl.sim.gl import preload_triton

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(os.environ.get("R900SSL_RESEARCH_TESTS") != "1",
                       reason="grasp rate not yet above chance at this size (docstring); R900SSL_RESEARCH_TESTS=1 runs it"),
]

preload_triton()  # triton must load before any MuJoCo EGL context (r900ssl.sim.gl)

RANDOM_GRASP_RATE = 0.039  # the random grasp actor over the full cube start square (docs/sim.md)
N_DEMOS, STEPS, N_ROLLOUTS = 150, 8000, 30


def test_frozen_encoder_bc_gmm_grasps_from_varied_starts_above_the_random_rate(tmp_path):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf  # compose() leaves Hydra's own node out

    from r900ssl.cli import CONFIG_DIR
    from r900ssl.eval.metrics import wilson_interval
    from r900ssl.eval.runner import SimRunner
    from r900ssl.policies.train import train
    from r900ssl.sim.generate import generate

    with initialize_config_dir(CONFIG_DIR, version_base=None):
        gen = compose("generate", overrides=[
            "actor=expert", f"episodes={N_DEMOS}", "image_size=64", "cameras=[top,bottom]", f"out={tmp_path / 'demos'}",
            "workers=2", "seed=0", "progress=false", "expert.grasp_yaw=keep", "expert.hold_gap=0.026", "expert.pace=[1.0,1.0]",
        ])  # fmt: skip
        made = generate(OmegaConf.to_container(gen, resolve=True))
        cfg = compose("train_policy", overrides=[
            "policy=bc_gmm_tiny", "policy.encoder.name=vit_tiny", "policy.encoder.freeze=true",
            "policy.readout=spatial_softmax", "policy.action_frame=relative", "policy.mean_activation=none",
            "policy.eval_sampling=mode", "policy.feature_norm=true", "data.until_success=true", "data.camera=bottom", f"data.episodes={tmp_path / 'demos'}",
            "data.val_fraction=0", f"run_dir={tmp_path / 'run'}", f"features.cache_dir={tmp_path / 'cache'}",
            f"trainer.max_steps={STEPS}", "trainer.log_every=1000", "trainer.progress=false", "trainer.device=cpu",
        ])  # fmt: skip
    summary = train(cfg)
    assert summary["data"]["cached_features"], "a frozen encoder's token grid is cached once"
    out = SimRunner("stack_two_layer", n_rollouts=N_ROLLOUTS, seed=7, workers=2, image_size=64,
                    camera="bottom").run(summary["policy_path"])
    grasps = sum(bool(r["grasp"]) for r in out["rollouts"])
    low, high = wilson_interval(grasps, out["n_completed"])
    print(f"varied starts: {grasps}/{out['n_completed']} grasps [{low:.2f}, {high:.2f}]; demos {made}")
    assert out["n_completed"] == N_ROLLOUTS
    assert low > RANDOM_GRASP_RATE, (grasps, low)
