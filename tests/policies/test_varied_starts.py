"""End to end from varied starts: a frozen random-init encoder's BC-GMM grasps more often than chance.

The whole toolkit path at a size the test suite can afford: N_DEMOS grasp-only scripted demonstrations
(``expert.stop_after_grasp``: the same demonstrations as the full task's up to the grasp) from the
environment's full start distribution, rendered at 64 px, the policy seeing the bottom camera; the
demonstrator grasps at its own yaw, opened to 26 mm, at one pace (``expert.grasp_yaw=keep``,
``expert.hold_gap=0.026``, ``expert.pace=[1,1]``: docs/findings.md, "The demonstrator's yaw").
A frozen random-init ``vit_tiny`` is read by a spatial softmax trained with the BC-GMM head
(``policy.readout=spatial_softmax``), relative actions, up to each demonstration's grasp
(``data.until_success``), with 2 mm of proprio noise in training; trained twice (training seeds 0 and
1), each rolled out N_ROLLOUTS times from the same unseen varied starts of the grasp subtask (subtask i,
as the random grasp actor is measured).

What is asserted: the Wilson 95 % lower bound of the pooled grasp rate exceeds the random grasp actor's
rate over the same start square (3.9 %, 117/3000: docs/sim.md), so the policies' grasps are not luck;
that needs 6 of 60. A first training that grasps 6 or more decides it alone, so the second is trained
only when the first falls short. Per training the policies grasped 16 to 25 of 30 over seeds 0-7, and 0 to 25 of 30
when retrained on a perturbed float path over seeds 0-5 (one training of 14 learned a readout that misses the cube:
docs/findings.md, "Closed-loop tests over training seeds"). Smaller sizes did not clear the bar
reliably: 300 grasp-only demonstrations and 8,000 steps grasped 2/30 and 6/30, 150 full demonstrations
2/30 (docs/findings.md, "Resolving power from varied starts").

It costs about 2 minutes of demonstrations (two workers), 3 minutes of training and half a minute of
rollouts per training alone, and up to twice that beside the rest of the suite: hence its own
timeout, over three times the longest it took inside ``make test``.
"""

import pytest

from r900ssl.sim.gl import preload_triton

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3600)]  # 6-9 minutes alone, up to twice that inside make test

preload_triton()  # triton must load before any MuJoCo EGL context (r900ssl.sim.gl)

RANDOM_GRASP_RATE = 0.039  # the random grasp actor over the full cube start square (docs/sim.md)
N_DEMOS, STEPS, N_ROLLOUTS = 600, 12000, 30
PROPRIO_NOISE = "[0.002,0.002,0.002,0.0,0.02]"  # metres on x, y, z, none on yaw, 0.02 of the opening
# Two trainings, their rollouts pooled: one training in 14 learned a readout that misses the cube
# (0/30 with the noise, 1/30 in 14 without), and the pooled rate stays above the bar unless both do.
TRAINING_SEEDS = (0, 1)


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
            "expert.stop_after_grasp=true",
        ])  # fmt: skip
        made = generate(OmegaConf.to_container(gen, resolve=True))
    per_seed = {}
    trials = N_ROLLOUTS * len(TRAINING_SEEDS)
    for seed in TRAINING_SEEDS:
        if wilson_interval(sum(per_seed.values()), trials)[0] > RANDOM_GRASP_RATE:
            break  # the pooled bar is met whatever the remaining trainings grasp: they cannot change the verdict
        with initialize_config_dir(CONFIG_DIR, version_base=None):
            cfg = compose("train_policy", overrides=[
                "policy=bc_gmm_tiny", "policy.encoder.name=vit_tiny", "policy.encoder.freeze=true",
                "policy.readout=spatial_softmax", "policy.action_frame=relative", "policy.mean_activation=none",
                "policy.eval_sampling=mode", "policy.feature_norm=true", f"policy.proprio_noise={PROPRIO_NOISE}",
                "data.until_success=true", "data.camera=bottom", f"data.episodes={tmp_path / 'demos'}",
                "data.val_fraction=0", f"run_dir={tmp_path / f'run{seed}'}", f"features.cache_dir={tmp_path / 'cache'}",
                f"trainer.max_steps={STEPS}", "trainer.log_every=1000", "trainer.progress=false", "trainer.device=cpu",
                f"seed={seed}",
            ])  # fmt: skip
        summary = train(cfg)
        assert summary["data"]["cached_features"], "a frozen encoder's token grid is cached once"
        out = SimRunner("stack_two_layer", n_rollouts=N_ROLLOUTS, seed=7, workers=2, image_size=64, camera="bottom",
                        env_options={"subtask": "grasp"}).run(summary["policy_path"])
        assert out["n_completed"] == N_ROLLOUTS
        per_seed[seed] = sum(bool(r["grasp"]) for r in out["rollouts"])
    grasps = sum(per_seed.values())
    low = wilson_interval(grasps, trials)[0]  # the rollouts of a training not run count as misses
    print(f"varied starts: grasps of {N_ROLLOUTS} per training seed {per_seed} (a seed left out was not needed), "
          f"pooled lower bound {low:.2f} of {grasps}/{trials}; demos {made}")
    assert low > RANDOM_GRASP_RATE, (per_seed, low)
