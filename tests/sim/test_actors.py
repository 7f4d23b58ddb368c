"""Scripted expert and random actors: success rates measured on fixed seeds, without rendering."""

import math

import numpy as np
import pytest

from r900ssl import spec
from r900ssl.errors import ConfigError
from r900ssl.sim.actors import RandomGraspActor, RandomPusher, RandomStackActor, ScriptedExpert
from r900ssl.sim.envs import PlanarPushEnv, StackExtendedEnv, StackTwoLayerEnv


def play(env, actor, seed, until_done=False, options=None):
    obs, info = env.reset(seed=seed, options=options)
    actor.reset(env)
    actions = []
    for _ in range(env.max_steps):
        a = actor.act(obs, info)
        actions.append(a)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc or (until_done and actor.done):
            break
    return info, np.array(actions)


@pytest.mark.parametrize(
    "env_cls, task", [(StackTwoLayerEnv, "stack_two_layer"), (StackExtendedEnv, "stack_extended")]
)
def test_expert_succeeds_on_at_least_19_of_20_seeds(env_cls, task):
    env = env_cls(cameras=())
    wins = sum(
        play(env, ScriptedExpert(task, rng=np.random.default_rng(s)), seed=100 + s)[0]["success"]
        for s in range(20)
    )
    assert wins >= 19, f"{task}: expert succeeded on {wins}/20"


def test_expert_demonstrations_vary_and_are_reproducible():
    env = StackTwoLayerEnv(cameras=())
    start = {"green_start": (0.03, 0.02), "red_start": (-0.03, -0.02), "green_yaw": 0.1, "red_yaw": -0.2}
    runs = []
    for s in (0, 1, 0):
        runs.append(play(env, ScriptedExpert(rng=np.random.default_rng(s)), seed=5, options=start)[1])
    assert runs[0].shape == runs[2].shape and np.array_equal(runs[0], runs[2])
    assert runs[0].shape != runs[1].shape or not np.allclose(runs[0], runs[1])
    # Yaw is aligned with the cube mod 90 deg at the grasp (closing fingers, low z).
    grasp = runs[0][(runs[0][:, 2] < 0.01) & (runs[0][:, 4] < 0.05)][0]
    assert abs(((grasp[3] - 0.1) + math.pi / 4) % (math.pi / 2) - math.pi / 4) < 1e-6


def test_keep_yaw_expert_grasps_at_its_own_yaw_and_opens_to_hold_gap():
    env = StackTwoLayerEnv(cameras=())
    start = {"green_start": (0.03, 0.02), "red_start": (-0.03, -0.02), "green_yaw": 0.6, "red_yaw": -0.2}
    info, actions = play(env, ScriptedExpert(rng=np.random.default_rng(0), grasp_yaw="keep", hold_gap=0.026),
                         seed=5, options=start)
    assert info["success"]
    grasp = np.flatnonzero((actions[:, 2] < 0.01) & (actions[:, 4] < 0.05))[0]
    assert np.allclose(actions[: grasp + 1, 3], actions[0, 3]), "the hand turned before the grasp"
    # it opened to 26 mm (+- the 2 mm per-episode jitter) before descending
    opened = actions[:grasp, 4].min()
    assert abs(opened * env.cell.gripper_max_gap - 0.026) < 0.006
    aligned = play(env, ScriptedExpert(rng=np.random.default_rng(0)), seed=5, options=start)[1]
    assert not np.allclose(aligned[:, 3], aligned[0, 3]), "the default expert aligns to the cube"


def test_one_pace_gives_every_demonstration_the_same_speeds_and_changes_nothing_else():
    env = StackTwoLayerEnv(cameras=())
    speeds = []
    for s in range(3):
        expert = ScriptedExpert(rng=np.random.default_rng(s), pace=(1.0, 1.0))
        expert.reset(env)
        speeds.append((expert.speeds.xy, expert.speeds.z, expert.speeds.yaw))
    assert speeds == [(0.012, 0.008, 0.3)] * 3
    varied = ScriptedExpert(rng=np.random.default_rng(0))
    varied.reset(env)
    assert varied.speeds.xy != 0.012
    # the pace draw is still made, so the waypoint noise after it is the same as with a varied pace
    a = ScriptedExpert(rng=np.random.default_rng(4), pace=(1.0, 1.0))
    b = ScriptedExpert(rng=np.random.default_rng(4))
    a.reset(env), b.reset(env)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state


def test_keep_yaw_expert_succeeds_from_varied_starts():
    env = StackTwoLayerEnv(cameras=())
    wins = sum(
        play(env, ScriptedExpert(rng=np.random.default_rng(s), grasp_yaw="keep", hold_gap=0.026), seed=200 + s)[0]["success"]
        for s in range(10)
    )
    assert wins >= 9, f"keep-yaw expert succeeded on {wins}/10"


# Measured (docs/sim.md): random grasp 3.9 % (117/3000), random stack 1.8 % (22/1200). An actor must never share the env's seed:
# the same stream would draw the pick-up exactly at the cube's start (the generator uses [seed, 1] too). 300 episodes: expected ~10; the bounds are the
# binomial 99.9 % range around the measured rate, far from both the 0.1 % of a 5 x 5 mm capture region
# over the whole plate and from a rigged rate.
RANDOM_GRASP_RATE = 0.039
RANDOM_STACK_RATE = 0.018


def binomial_range(n, p, z=3.29):
    sd = math.sqrt(n * p * (1 - p))
    return max(0, math.floor(n * p - z * sd)), math.ceil(n * p + z * sd)


@pytest.mark.slow
def test_random_grasp_rate_matches_the_measured_figure():
    env = StackTwoLayerEnv(cameras=(), subtask="grasp")
    n, wins, near = 300, 0, 0
    for s in range(n):
        actor = RandomGraspActor(rng=np.random.default_rng([50_000 + s, 1]))
        info, _ = play(env, actor, seed=50_000 + s, until_done=True)
        red = info["red_start"][:2]
        assert np.linalg.norm(actor.target - red) >= spec.RED_EXCLUSION_RADIUS  # exclusion zone respected
        wins += info["success"]
        if info["success"]:
            # Only a pick-up near the cube can succeed: within half the finger gap along x, the pad across.
            d = np.abs(actor.target - info["green_start"][:2])
            near += d[0] <= env.cell.gripper_max_gap / 2 and d[1] <= spec.CUBE_SIZE
    lo, hi = binomial_range(n, RANDOM_GRASP_RATE)
    assert lo <= wins <= hi, f"random grasp: {wins}/{n} outside [{lo}, {hi}]"
    assert near == wins


@pytest.mark.slow
def test_random_stack_rate_matches_the_measured_figure_and_depends_on_the_region():
    env = StackTwoLayerEnv(cameras=(), subtask="stack")
    n, wins, grasped = 200, 0, 0
    for s in range(n):
        actor = RandomStackActor(rng=np.random.default_rng([70_000 + s, 1]))
        info, _ = play(env, actor, seed=70_000 + s, until_done=True)
        wins += info["success"]
        grasped += actor.grasp_ok
    lo, hi = binomial_range(n, RANDOM_STACK_RATE)
    assert grasped >= 0.95 * n  # the episode starts from a grasped green cube
    assert lo <= wins <= hi, f"random stack: {wins}/{n} outside [{lo}, {hi}]"
    # A drop-off drawn within 4 mm of the red cube mostly stacks: the success is physical, not a dice roll.
    close = sum(
        play(
            env,
            RandomStackActor(rng=np.random.default_rng([s, 1]), radius=0.004, z_range=(0.016, 0.017)),
            seed=s,
            until_done=True,
        )[0]["success"]
        for s in range(10)
    )
    assert close >= 7


def test_random_pusher_moves_objects_and_stays_in_the_workspace():
    env = PlanarPushEnv(cameras=(), max_steps=120)
    obs, info = env.reset(seed=0)
    start = {k: v.copy() for k, v in info["objects"].items()}
    pusher = RandomPusher(rng=np.random.default_rng(0))
    pusher.reset(env)
    for _ in range(120):
        a = pusher.act(obs, info)
        assert np.all(np.abs(a[:2]) <= spec.WORKSPACE_HALF)
        obs, _, _term, _trunc, info = env.step(a)
    moved = sum(np.linalg.norm(info["objects"][k][:2] - start[k][:2]) > 0.005 for k in start)
    assert moved >= 2
    assert all(np.all(np.abs(p[:2]) < spec.WORKSPACE_HALF) for p in info["objects"].values())


def test_actor_errors_name_the_bad_value():
    with pytest.raises(ConfigError, match="unknown task 'stack'"):
        ScriptedExpert("stack")
    with pytest.raises(ConfigError, match="unknown yaw mode 'spin'"):
        RandomGraspActor(yaw="spin")
    with pytest.raises(ConfigError, match="unknown drop-off region 'table'"):
        RandomStackActor(region="table")
    with pytest.raises(ConfigError, match="before reset"):
        ScriptedExpert().act()
    with pytest.raises(ConfigError, match="unknown expert grasp_yaw 'spin'; choices: align, keep"):
        ScriptedExpert(grasp_yaw="spin")
    with pytest.raises(ConfigError, match="expert hold_gap 0.005 out of range"):
        ScriptedExpert(hold_gap=0.005)
    with pytest.raises(ConfigError, match=r"expert pace \[1.2, 0.8\] out of range"):
        ScriptedExpert(pace=(1.2, 0.8))


def test_execution_noise_disturbs_the_executed_xy_and_leaves_the_label_and_the_plan_alone():
    env = StackTwoLayerEnv(cameras=())
    start = {"green_start": (0.03, 0.02), "red_start": (-0.03, -0.02), "green_yaw": 0.1, "red_yaw": -0.2}
    clean = ScriptedExpert(rng=np.random.default_rng(3))
    clean.reset(env)
    assert np.array_equal(clean.execute(np.ones(5, np.float32)), np.ones(5, np.float32))
    for rho in (0.0, 0.9):
        expert = ScriptedExpert(rng=np.random.default_rng(3), execution_noise=0.003, execution_corr=rho)
        expert.reset(env)
        # the disturbance has its own stream: the plan's draws are those of the undisturbed expert
        assert expert.rng.bit_generator.state == clean.rng.bit_generator.state
        action = np.array([0.0, 0.0, 0.05, 0.3, 0.5], np.float32)
        d = np.stack([expert.execute(action) - action for _ in range(4000)])
        assert np.all(d[:, 2:] == 0.0), "height, yaw and gripper must not be disturbed"
        assert d[:, :2].std() == pytest.approx(0.003, rel=0.15)
        lag1 = np.corrcoef(d[1:, 0], d[:-1, 0])[0, 1]
        assert lag1 == pytest.approx(rho, abs=0.06)
    # In an episode the arm is moved off the plan, and the recorded commands still lead to a success.
    obs, info = env.reset(seed=5, options=start)
    expert = ScriptedExpert(rng=np.random.default_rng(0), execution_noise=0.003)
    expert.reset(env)
    gaps = []
    for _ in range(env.max_steps):
        a = expert.act(obs, info)
        sent = expert.execute(a)
        gaps.append(np.abs(sent[:2] - a[:2]).max())
        obs, _, term, trunc, info = env.step(sent)
        if term or trunc:
            break
    assert info["success"] and max(gaps) > 0.002


def test_execution_noise_errors_name_the_bad_value():
    with pytest.raises(ConfigError, match="expert execution_noise 0.05 out of range; expected 0..0.01 m"):
        ScriptedExpert(execution_noise=0.05)
    with pytest.raises(ConfigError, match="expert execution_corr 1.0 out of range"):
        ScriptedExpert(execution_corr=1.0)
