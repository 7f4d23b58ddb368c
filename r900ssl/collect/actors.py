"""Data-collection actors of the bootstrapping stages (paper Sec. IV-A/IV-B).

- ``random_grasp`` (S1): :class:`r900ssl.sim.actors.RandomGraspActor`, a blind pick at a random (x, y).
- ``policy`` (S2, S3, S5, S6): the stage's BC-GMM policy pi_i drives the arm (:class:`PolicyActor`).
- ``policy_then_random_drop`` (S4): the best S3 policy grasps (subtask i), then a random drop-off
  (x, y, z) releases the cube (subtask ii): :class:`r900ssl.sim.actors.RandomStackActor` with a
  :class:`PolicyGrasper` in place of its scripted grasp.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

import numpy as np

from r900ssl import spec
from r900ssl.errors import unknown_choice

COLLECTORS = ("random_grasp", "policy", "policy_then_random_drop")
ACTOR_STREAM = 0xAC7  # second SeedSequence word: the actor's random stream, independent of the env's


class PolicyActor:
    """A trained policy as an actor: asks for an action chunk, executes it, asks again.

    ``n_obs_steps > 1`` policies get a history of the last observations (the first one repeated at
    the start, as in training's edge padding). The commanded target moves at most ``max_step``
    (x, y, z in m, yaw in rad) per 10 Hz step from the previous command, as the real arm's position
    controller moves at bounded speed; the default is the speed of the simulated actors that made the
    training data (``r900ssl.sim.actors.Speeds``), so a policy's jump never leaves the data's pace.
    ``camera`` is the camera the policy was trained on; its frames fill the policy's image input
    (``top_rgb``, the name every head reads its one camera under)."""

    def __init__(
        self, policy, seed: int = 0, max_step: tuple[float, float, float] | None = None, camera: str = "top"
    ):
        from r900ssl.sim.actors import Speeds
        from r900ssl.spec import CAMERAS

        if camera not in CAMERAS:
            raise unknown_choice("policy camera", camera, CAMERAS)
        self.key = f"{camera}_rgb"

        sp = Speeds()
        self.max_step = tuple(max_step) if max_step is not None else (sp.xy, sp.z, sp.yaw)
        self._last: np.ndarray | None = None
        self.policy = policy
        self.seed = int(seed)
        self.done = False
        self._queue: deque = deque()
        self._history: deque = deque(maxlen=int(policy.n_obs_steps))

    def reset(self, env=None, seed: int | None = None) -> None:
        self.done = False
        self._queue.clear()
        self._history.clear()
        self._last = None
        self.policy.reset(seed=self.seed if seed is None else int(seed))

    def act(self, obs, info=None) -> np.ndarray:
        self._history.append(obs)
        while len(self._history) < self._history.maxlen:
            self._history.appendleft(self._history[0])
        if not self._queue:
            stacked = {
                "top_rgb": np.stack([np.asarray(o[self.key]) for o in self._history]),
                "proprio": np.stack([np.asarray(o["proprio"], np.float32) for o in self._history]),
            }
            chunk = np.asarray(self.policy.predict_action(stacked), np.float32).reshape(-1, spec.ACTION_DIM)
            self._queue.extend(chunk)
        target = np.clip(self._queue.popleft(), spec.ACTION_LOW, spec.ACTION_HIGH).astype(np.float64)
        last = np.asarray(obs["proprio"], np.float64) if self._last is None else self._last
        target = _rate_limit(last, target, *self.max_step)
        self._last = target
        return target.astype(np.float32)


def _rate_limit(last: np.ndarray, target: np.ndarray, xy: float, z: float, yaw: float) -> np.ndarray:
    """Move from ``last`` towards ``target`` by at most ``xy`` (horizontal distance), ``z`` and ``yaw``;
    the gripper command passes unchanged."""
    out = target.copy()
    d = target[:2] - last[:2]
    dist = float(np.hypot(*d))
    if dist > xy:
        out[:2] = last[:2] + d * (xy / dist)
    out[2] = last[2] + np.clip(target[2] - last[2], -z, z)
    out[3] = last[3] + np.clip(target[3] - last[3], -yaw, yaw)
    return out


class PolicyGrasper:
    """Subtask i by a policy inside :class:`RandomStackActor`: runs the policy until it has closed the
    gripper and lifted (``lift_z``) for ``hold_steps`` steps or ``max_steps`` are used; the grasp
    counts as held when the fingers stopped on something cube-wide."""

    def __init__(
        self,
        policy_actor: PolicyActor,
        owner,
        max_steps: int = 60,
        hold_steps: int = 2,
        lift_z: float = spec.GRASP_Z + 0.01,
    ):
        self.policy_actor, self.owner = policy_actor, owner
        self.max_steps, self.hold_steps = int(max_steps), int(hold_steps)
        self.lift_z = float(lift_z)
        self.env = self._cmd = self.speeds = None  # set by RandomStackActor before _pick

    def _pick(self, cube: str, neighbour: str | None) -> Iterator[np.ndarray]:
        held_for, closed_low = 0, False
        for _ in range(self.max_steps):
            obs = self.owner.last_obs
            a = self.policy_actor.act(obs)
            self._cmd = a.astype(float)
            yield a
            z = float(np.asarray(self.owner.last_obs["proprio"])[2])
            closing = a[4] < 0.5
            closed_low = closed_low or (closing and z < self.lift_z)  # closed down at the cube ...
            held_for = held_for + 1 if (closed_low and closing and z >= self.lift_z) else 0  # ... then lifted
            if held_for >= self.hold_steps:
                break
        # Held when the fingers stopped on something cube-wide (the detectors' finger-gap test); the
        # random drop-off only follows a grasp, as in the paper's S4.
        from r900ssl.sim.detect import HOLD_MARGIN

        gap = float(np.asarray(self.owner.last_obs["proprio"])[4]) * self.owner.env.cell.gripper_max_gap
        return bool(self._cmd[4] < 0.5 and abs(gap - spec.CUBE_SIZE) <= HOLD_MARGIN)


def build_actor(
    collector: str,
    seed: int,
    policy=None,
    drop_region: str = "near_red",
    drop_radius: float = 0.042,
    sample_half: float | None = None,
    camera: str = "top",
):
    """The actor for a stage's ``collector``; ``seed`` fixes its random choices (episode k: base + k).
    ``camera``: the camera a policy collector's policy sees."""
    from r900ssl.sim.actors import RandomGraspActor, RandomStackActor

    # Not default_rng(seed): the simulator's reset(seed) draws the cube starts from that very stream, and
    # a random actor sharing it would "sample" the cube's own position (a 100 % random grasp rate).
    rng = np.random.default_rng([int(seed), ACTOR_STREAM])
    if collector == "random_grasp":
        return (
            RandomGraspActor(rng=rng)
            if sample_half is None
            else RandomGraspActor(rng=rng, sample_half=sample_half)
        )
    if collector == "policy":
        return PolicyActor(policy, seed=seed, camera=camera)
    if collector == "policy_then_random_drop":

        class _Composite(RandomStackActor):
            last_obs = None

            def act(self, obs=None, info=None):
                self.last_obs = obs
                return super().act(obs, info)

            def reset(self, env) -> None:
                self.grasper.policy_actor.reset(env)
                super().reset(env)

        actor = _Composite(rng=rng, region=drop_region, radius=drop_radius)
        actor.grasper = PolicyGrasper(PolicyActor(policy, seed=seed, camera=camera), actor)
        return actor
    raise unknown_choice("collector", collector, COLLECTORS)
