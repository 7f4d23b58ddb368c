"""Scripted and random actors for the simulated cell (paper Sec. III-A, IV-B, III-B).

Every actor has ``reset(env)`` (call after ``env.reset``) and ``act(obs, info) -> (5,) float32``, the
absolute target ``[x, y, z, yaw, gripper]``. Actors move between waypoints at bounded speed (the real
cell's position controller moves the arm at bounded speed too), so one waypoint spans several 10 Hz steps.

- :class:`ScriptedExpert` stands in for the 200 human keyboard demonstrations: it reads the true cube
  poses, plans each pick and place when it starts it, and adds noise to every waypoint, speed and pause.
- :class:`RandomGraspActor` is subtask i's random action: a blind pick at a random (x, y).
- :class:`RandomStackActor` is subtask ii's random action: after a grasp, a release at a random (x, y, z).
- :class:`RandomPusher` pushes objects around at random for the exploration video.

>>> import numpy as np
>>> from r900ssl.sim.envs import StackTwoLayerEnv
>>> env = StackTwoLayerEnv(cameras=())
>>> obs, info = env.reset(seed=0)
>>> expert = ScriptedExpert("stack_two_layer", rng=np.random.default_rng(0)); expert.reset(env)
>>> expert.act(obs, info).shape
(5,)
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from r900ssl import spec
from r900ssl.errors import ConfigError

Q = math.pi / 2
CLOSE_WAIT = 4  # control steps the random actions wait for the fingers to close (they close at ~13 cm/s)
RETREAT_Y = (
    0.068  # m: where the hand goes after the task: above the back wall, behind the cubes for the top camera
)
RETREAT_Z = 0.045  # m: above the walls
FINAL_WAIT = 4  # control steps at rest at the end, so the camera detector sees the settled scene
HOLD_GAP = 0.018  # m: the expert opens to cube + 8 mm, like a person who opens only as far as needed
PACE = (0.75, 1.15)  # range of the per-demonstration speed factor on Speeds


@dataclass
class Speeds:
    """Largest change of the commanded target per 10 Hz step."""

    xy: float = 0.012  # m
    z: float = 0.008  # m
    yaw: float = 0.3  # rad


def _wrap_half(angle: float) -> float:
    """Map to [-90, 90) deg: a parallel-jaw gripper is symmetric under 180 deg."""
    return (angle + Q) % math.pi - Q


class _WaypointActor:
    """Shared machinery: a generator of targets, interpolated at bounded speed."""

    def __init__(self, rng: np.random.Generator | None = None, speeds: Speeds | None = None):
        self.rng = rng if rng is not None else np.random.default_rng()
        self.speeds = speeds or Speeds()
        self.env = None
        self._cmd = None
        self._plan: Iterator[np.ndarray] | None = None

    def reset(self, env) -> None:
        self.env = getattr(env, "unwrapped", env)
        self._cmd = self.env.proprio().astype(float)
        self._cmd[4] = 1.0
        self._plan = self._script()
        self.done = False

    def act(self, obs=None, info=None) -> np.ndarray:
        if self._plan is None:
            raise ConfigError(f"{type(self).__name__}.act called before reset(env)")
        try:
            return next(self._plan).astype(np.float32)
        except StopIteration:
            self.done = True
            return self._cmd.astype(np.float32)

    def execute(self, action: np.ndarray) -> np.ndarray:
        """The command sent to the arm for the labelled ``action`` (the same, unless disturbed)."""
        return action

    def _script(self) -> Iterator[np.ndarray]:
        raise NotImplementedError

    def _open_fraction(self, gap: float) -> float:
        return float(np.clip(gap / self.env.cell.gripper_max_gap, 0.0, 1.0))

    def _move(self, x=None, y=None, z=None, yaw=None, g=None, scale: float = 1.0) -> Iterator[np.ndarray]:
        """Move the commanded target to the given values (None keeps one) at bounded speed."""
        goal = self._cmd.copy()
        for i, v in enumerate((x, y, z, yaw, g)):
            if v is not None:
                goal[i] = v
        goal = np.clip(goal, spec.ACTION_LOW, spec.ACTION_HIGH)
        s = self.speeds
        delta = goal - self._cmd
        n = max(
            1,
            math.ceil(np.hypot(delta[0], delta[1]) / (s.xy * scale) - 1e-9),
            math.ceil(abs(delta[2]) / (s.z * scale) - 1e-9),
            math.ceil(abs(delta[3]) / (s.yaw * scale) - 1e-9),
        )
        start = self._cmd.copy()
        for k in range(1, n + 1):
            self._cmd = start + delta * (k / n)
            yield self._cmd.copy()

    def _wait(self, n: int) -> Iterator[np.ndarray]:
        for _ in range(int(n)):
            yield self._cmd.copy()


class ScriptedExpert(_WaypointActor):
    """Noisy waypoint expert for ``stack_two_layer`` and ``stack_extended`` (>= 95 % success).

    Grasp: yaw aligned to the cube (mod 90 deg), choosing of the two aligned yaws the one whose closing
    axis is most perpendicular to the neighbouring cube, so no finger lands next to it. The place is
    planned after lifting, from the held cube's actual offset in the hand. ``noise`` (m) is the standard
    deviation of the waypoint error; speeds and pauses also vary per episode. ``max_retries`` re-tries a
    failed grasp as a person would.

    ``grasp_yaw="keep"`` (beyond the paper's demonstrations) never turns the hand to grasp: it keeps its
    current yaw, and the closing fingers square the cube up; with ``hold_gap`` wide enough for the cube's
    diagonal (14 mm) plus the fingers' error (0.026 m) it grasps at any cube yaw. A policy that learns from
    such demonstrations need not read the cube's yaw from a few pixels.
    ``hold_gap`` (m) is how far the hand opens before a grasp and to release. ``pace`` is the range of
    each demonstration's speed factor (uniform); ``(1, 1)`` gives every demonstration the same speed, so
    that a one-step policy, which cannot see a demonstration's pace, is not taught several step lengths
    for one image.

    ``execution_noise`` (m, beyond the paper's demonstrations) disturbs the executed command, DART-style
    (Laskey et al., "DART: Noise Injection for Robust Imitation Learning", CoRL 2017): ``execute`` adds
    to the commanded (x, y) a disturbance that follows an AR(1) process with standard deviation
    ``execution_noise`` and step correlation ``execution_corr``, while ``act`` still returns the expert's
    own command, which is what a demonstration records. The arm then drifts off the plan the way a
    policy's errors move it, and the recorded commands lead back to the plan: corrections a learner
    never sees in clean demonstrations. Height, yaw and gripper are not disturbed. The disturbance has
    its own random stream, so the demonstration's plan draws are those of an undisturbed one.
    """

    GRASP_YAWS = ("align", "keep")

    TASKS = ("stack_two_layer", "stack_extended")

    def __init__(
        self,
        task: str = "stack_two_layer",
        noise: float = 0.0008,
        rng: np.random.Generator | None = None,
        max_retries: int = 2,
        stop_after_grasp: bool = False,
        grasp_yaw: str = "align",
        hold_gap: float = HOLD_GAP,
        pace: tuple[float, float] = PACE,
        execution_noise: float = 0.0,
        execution_corr: float = 0.9,
    ):
        if task not in self.TASKS:
            raise ConfigError(f"unknown task {task!r}; choices: {', '.join(self.TASKS)}")
        if not (0.0 <= noise <= 0.003):
            raise ConfigError(f"expert noise {noise!r} out of range; expected 0..0.003 m")
        if grasp_yaw not in self.GRASP_YAWS:
            raise ConfigError(f"unknown expert grasp_yaw {grasp_yaw!r}; choices: {', '.join(self.GRASP_YAWS)}")
        if not (spec.CUBE_SIZE + 0.002 <= float(hold_gap) <= 0.12):
            raise ConfigError(f"expert hold_gap {hold_gap!r} out of range; expected {spec.CUBE_SIZE + 0.002:g}..0.12 m")
        lo, hi = (float(v) for v in pace)
        if not (0.25 <= lo <= hi <= 2.0):
            raise ConfigError(f"expert pace {list(pace)!r} out of range; expected [low, high] with 0.25 <= low <= high <= 2")
        if not (0.0 <= float(execution_noise) <= 0.01):
            raise ConfigError(f"expert execution_noise {execution_noise!r} out of range; expected 0..0.01 m")
        if not (0.0 <= float(execution_corr) < 1.0):
            raise ConfigError(f"expert execution_corr {execution_corr!r} out of range; expected 0 <= corr < 1")
        super().__init__(rng)
        self.task = task
        self.noise = float(noise)
        self.execution_noise, self.execution_corr = float(execution_noise), float(execution_corr)
        self._disturbance = np.zeros(2)
        self._disturb_rng: np.random.Generator | None = None
        self.max_retries = int(max_retries)
        self.stop_after_grasp = stop_after_grasp
        self.grasp_yaw, self.hold_gap, self.pace = grasp_yaw, float(hold_gap), (lo, hi)

    def reset(self, env) -> None:
        # Each demonstration has its own pace, like a person's (drawn even when the range is one value,
        # so that a fixed pace leaves every other draw of the demonstration as it was).
        f = float(self.rng.uniform(*self.pace))
        self.speeds = Speeds(xy=0.012 * f, z=0.008 * f, yaw=0.3 * f)
        # spawn() derives a child stream without drawing from the parent: the plan's draws stay the same
        self._disturb_rng = self.rng.spawn(1)[0] if self.execution_noise > 0 else None
        self._disturbance = np.zeros(2)
        super().reset(env)

    def execute(self, action: np.ndarray) -> np.ndarray:
        """``action`` with the (x, y) disturbance of this step added (``action`` when execution_noise is 0)."""
        if self._disturb_rng is None:
            return action
        rho = self.execution_corr
        step = self._disturb_rng.normal(0.0, self.execution_noise, size=2)
        self._disturbance = rho * self._disturbance + math.sqrt(1.0 - rho * rho) * step
        out = np.array(action, dtype=np.float64)
        out[:2] += self._disturbance
        return np.clip(out, spec.ACTION_LOW, spec.ACTION_HIGH).astype(np.float32)

    def _jitter(self, sigma: float) -> float:
        return float(self.rng.normal(0.0, sigma))

    def _pause(self, lo: int, hi: int) -> Iterator[np.ndarray]:
        yield from self._wait(int(self.rng.integers(lo, hi + 1)))

    def _grasp_yaw(self, cube: str, neighbour: str | None) -> float:
        if self.grasp_yaw == "keep":
            return float(self._cmd[3])
        st = self.env.state()["objects"]
        base = st[cube]["yaw"]
        candidates = [_wrap_half(base), _wrap_half(base + Q)]
        if neighbour is None:
            away = None
        else:
            d = st[neighbour]["pos"][:2] - st[cube]["pos"][:2]
            away = d / (np.linalg.norm(d) + 1e-12)
        cur = self._cmd[3]

        def cost(yaw):
            along = abs(math.cos(yaw) * away[0] + math.sin(yaw) * away[1]) if away is not None else 0.0
            return (round(along, 2), abs(yaw - cur))

        return min(candidates, key=cost)

    def _pick(self, cube: str, neighbour: str | None) -> Iterator[np.ndarray]:
        """Pick ``cube`` up to the travel height; returns whether it is held."""
        n = self.noise
        g_open = self._open_fraction(self.hold_gap + self._jitter(0.002))
        for _ in range(self.max_retries + 1):
            pos = self.env.state()["objects"][cube]["pos"]
            yaw = self._grasp_yaw(cube, neighbour)
            x, y = pos[0] + self._jitter(n), pos[1] + self._jitter(n)
            travel = spec.TRAVEL_Z + abs(self._jitter(0.003))
            yield from self._move(z=travel, g=g_open)
            yield from self._move(x=x, y=y, yaw=yaw)
            yield from self._pause(0, 2)
            yield from self._move(z=spec.GRASP_Z + 0.006 + abs(self._jitter(0.002)))
            yield from self._move(z=spec.GRASP_Z + abs(self._jitter(0.0003)), scale=0.6)
            yield from self._pause(0, 1)
            yield from self._move(g=0.0)
            yield from self._pause(2, 3)
            yield from self._move(z=travel)
            yield from self._pause(1, 2)
            if self.env.state()["objects"][cube]["contacts"] == (True, True):
                return True
        return False

    def _place(self, cube: str, target_xy, target_z: float, align_to: str | None) -> Iterator[np.ndarray]:
        """Carry the held ``cube`` over ``target_xy`` and release it with its centre at ``target_z``."""
        st = self.env.state()
        held = st["objects"][cube]["pos"]
        tip = st["gripper"]
        offset = held[:2] - tip[:2]  # where the cube sits in the hand, measured after the lift
        yaw = self._cmd[3]
        if align_to is not None:
            # Turn the held cube to the target cube's yaw (mod 90 deg), the smallest turn that does it.
            turn = (st["objects"][align_to]["yaw"] - st["objects"][cube]["yaw"] + Q / 2) % Q - Q / 2
            yaw = float(np.clip(yaw + turn, spec.ACTION_LOW[3], spec.ACTION_HIGH[3]))
            c, s = math.cos(turn), math.sin(turn)
            offset = np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]])
        # Held cube centre sits (held z - tip z) from the fingertip centre; keep that when lowering.
        dz = held[2] - tip[2]
        n = self.noise
        x = target_xy[0] - offset[0] + self._jitter(n)
        y = target_xy[1] - offset[1] + self._jitter(n)
        yield from self._move(x=x, y=y, yaw=yaw)
        yield from self._pause(0, 2)
        yield from self._move(z=target_z - dz + 0.006)
        yield from self._move(z=target_z - dz + 0.0008, scale=0.5)
        yield from self._pause(1, 2)
        yield from self._move(g=self._open_fraction(self.hold_gap))
        yield from self._pause(1, 2)
        yield from self._move(z=spec.TRAVEL_Z + abs(self._jitter(0.003)))

    def _script(self) -> Iterator[np.ndarray]:
        red_z = spec.CUBE_REST_Z
        if self.task == "stack_extended":
            if not (yield from self._pick("red_cube", "green_cube")):
                return
            if self.stop_after_grasp:
                return
            yield from self._place("red_cube", spec.CENTRE, red_z, None)
        if not (yield from self._pick("green_cube", "red_cube")):
            return
        if self.stop_after_grasp:
            return
        red = self.env.state()["objects"]["red_cube"]["pos"]  # planned now, after lifting
        yield from self._place("green_cube", red[:2], red[2] + spec.CUBE_SIZE, "red_cube")
        yield from self._retreat()

    def _retreat(self) -> Iterator[np.ndarray]:
        """Move the hand back towards the front, out of the cameras' view of the stack, and rest."""
        yield from self._move(x=self._cmd[0] * 0.5, y=RETREAT_Y + self._jitter(0.002), z=RETREAT_Z)
        yield from self._wait(FINAL_WAIT)


class RandomGraspActor(_WaypointActor):
    """Subtask i's random action (Sec. IV-B): open, lift to ``TRAVEL_Z`` (z = 1), move to a random
    pick-up (x, y), lower to ``GRASP_Z`` (z = 0), close, lift.

    The pick-up is uniform over the square ``|x|, |y| <= sample_half`` (default: the region where cubes
    start) outside the ``RED_EXCLUSION_RADIUS`` disc around the red cube. The red position is the one the
    pipeline knows (from the bottom camera in the real cell; the true pose here). ``yaw`` is ``fixed``
    (0) or ``random`` (uniform over the 180 deg a parallel gripper can distinguish).
    """

    def __init__(
        self,
        rng: np.random.Generator | None = None,
        sample_half: float = spec.WORKSPACE_HALF - spec.WALL_MARGIN,
        yaw: str = "fixed",
        exclusion_radius: float = spec.RED_EXCLUSION_RADIUS,
    ):
        if yaw not in ("fixed", "random"):
            raise ConfigError(f"unknown yaw mode {yaw!r}; choices: fixed, random")
        if not (0.0 < sample_half <= spec.WORKSPACE_HALF):
            raise ConfigError(
                f"sample_half {sample_half!r} out of range; expected 0 < h <= {spec.WORKSPACE_HALF}"
            )
        super().__init__(rng)
        self.sample_half = float(sample_half)
        self.yaw_mode = yaw
        self.exclusion_radius = float(exclusion_radius)
        self.target = None

    def sample_pickup(self, red_xy) -> np.ndarray:
        red_xy = np.asarray(red_xy, dtype=float)[:2]
        for _ in range(10000):
            p = self.rng.uniform(-self.sample_half, self.sample_half, size=2)
            if np.linalg.norm(p - red_xy) >= self.exclusion_radius:
                return p
        raise ConfigError(f"no pick-up position outside {self.exclusion_radius} m of the red cube")

    def _script(self) -> Iterator[np.ndarray]:
        red = self.env.state()["objects"]["red_cube"]["pos"]
        self.target = self.sample_pickup(red)
        yaw = 0.0 if self.yaw_mode == "fixed" else float(self.rng.uniform(-Q, Q))
        yield from self._move(z=spec.TRAVEL_Z, g=1.0)
        yield from self._move(x=self.target[0], y=self.target[1], yaw=yaw)
        yield from self._move(z=spec.GRASP_Z)
        yield from self._move(g=0.0)
        yield from self._wait(CLOSE_WAIT)  # like the real gripper's blocking close call
        yield from self._move(z=spec.TRAVEL_Z)
        yield from self._wait(2)


class RandomStackActor(_WaypointActor):
    """Subtask ii's random action (Sec. IV-B, stage S4): starting from a grasped green cube, move to a
    random drop-off (x, y, z) and release.

    The grasp itself is done by ``grasper`` (default: the scripted expert's grasp, standing in for the
    subtask-i policy of stage S3). ``region="near_red"`` draws (x, y) uniformly in a disc of
    ``radius`` around the red cube's known position; ``region="workspace"`` uniformly over the cube
    start square. z is uniform in ``z_range`` (height of the held cube's centre at release).
    """

    REGIONS = ("near_red", "workspace")

    def __init__(
        self,
        rng: np.random.Generator | None = None,
        region: str = "near_red",
        radius: float = 0.042,
        z_range: tuple[float, float] = (spec.CUBE_REST_Z + spec.CUBE_SIZE, spec.TRAVEL_Z),
        grasper: ScriptedExpert | None = None,
    ):
        if region not in self.REGIONS:
            raise ConfigError(f"unknown drop-off region {region!r}; choices: {', '.join(self.REGIONS)}")
        if not (0.0 < radius <= 2 * spec.WORKSPACE_HALF):
            raise ConfigError(f"drop-off radius {radius!r} out of range; expected 0 < r <= 0.15 m")
        lo, hi = (float(v) for v in z_range)
        if not (0.0 <= lo <= hi <= spec.ACTION_HIGH[2]):
            raise ConfigError(
                f"z_range {tuple(z_range)!r} must satisfy 0 <= lo <= hi <= {spec.ACTION_HIGH[2]}"
            )
        super().__init__(rng)
        self.region = region
        self.radius = float(radius)
        self.z_range = (lo, hi)
        self.grasper = grasper
        self.target = None
        self.grasp_ok = False

    def sample_dropoff(self, red_xy) -> np.ndarray:
        lim = spec.WORKSPACE_HALF - spec.WALL_MARGIN
        if self.region == "near_red":
            r = self.radius * math.sqrt(self.rng.uniform())
            a = self.rng.uniform(0, 2 * math.pi)
            xy = np.asarray(red_xy, dtype=float)[:2] + r * np.array([math.cos(a), math.sin(a)])
            xy = np.clip(xy, -spec.WORKSPACE_HALF + 0.01, spec.WORKSPACE_HALF - 0.01)
        else:
            xy = self.rng.uniform(-lim, lim, size=2)
        z = self.rng.uniform(*self.z_range)
        return np.array([xy[0], xy[1], z])

    def _script(self) -> Iterator[np.ndarray]:
        grasper = self.grasper or ScriptedExpert("stack_two_layer", rng=self.rng, stop_after_grasp=True)
        grasper.env, grasper._cmd, grasper.speeds = self.env, self._cmd, self.speeds
        self.grasp_ok = yield from grasper._pick("green_cube", "red_cube")
        self._cmd = grasper._cmd
        if not self.grasp_ok:
            return
        red = self.env.state()["objects"]["red_cube"]["pos"]
        self.target = self.sample_dropoff(red)
        st = self.env.state()
        dz = st["objects"]["green_cube"]["pos"][2] - st["gripper"][2]
        yield from self._move(x=self.target[0], y=self.target[1])
        yield from self._move(z=self.target[2] - dz)
        yield from self._move(g=self._open_fraction(HOLD_GAP))
        yield from self._wait(2)
        yield from self._move(z=spec.TRAVEL_Z)
        yield from self._move(y=RETREAT_Y, z=RETREAT_Z)  # the pipeline judges once the hand is out of view
        yield from self._wait(FINAL_WAIT)


class RandomPusher(_WaypointActor):
    """Random planar pushing for the exploration video (Sec. III-B): the closed gripper slides at
    pushing height between random points, now and then lifting over to a new spot and turning."""

    def __init__(self, rng: np.random.Generator | None = None, push_z: float = spec.GRASP_Z + 0.002):
        super().__init__(rng)
        self.push_z = float(push_z)

    def _script(self) -> Iterator[np.ndarray]:
        lim = spec.WORKSPACE_HALF - 0.012
        yield from self._move(g=float(self.rng.uniform(0.0, 0.3)))
        while True:
            if self.rng.uniform() < 0.2:  # hop: lift, move, turn, come down elsewhere
                p = self.rng.uniform(-lim, lim, size=2)
                yield from self._move(z=spec.TRAVEL_Z)
                yield from self._move(x=p[0], y=p[1], yaw=float(self.rng.uniform(-Q, Q)))
                yield from self._move(z=self.push_z)
            p = self.rng.uniform(-lim, lim, size=2)
            yield from self._move(x=p[0], y=p[1], z=self.push_z, scale=float(self.rng.uniform(0.4, 1.0)))
            yield from self._wait(int(self.rng.integers(0, 3)))
