"""Gymnasium environments of the simulated R900 cell (paper Sec. III; docs/CONTRACTS.md "Simulator").

Observation: ``{"top_rgb": (H,W,3) uint8, "bottom_rgb": (H,W,3) uint8, "proprio": (5,) float32}`` (only the
cameras named in ``cameras`` are rendered and present). Action: the 5-D absolute target
``[x, y, z, yaw, gripper]`` (:mod:`r900ssl.spec`), held by the position controller for one 10 Hz step.
``info`` carries the stage flags judged from the simulator state with the paper's tolerances; they latch
once their condition has held for ``spec.SETTLE_STEPS`` control steps.

>>> import gymnasium as gym, r900ssl.sim
>>> env = gym.make("r900ssl/StackTwoLayer-v0", cameras=())
>>> obs, info = env.reset(seed=0)
>>> obs["proprio"].shape, info["success"]
((5,), False)
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from r900ssl import spec
from r900ssl.errors import ConfigError
from r900ssl.sim.cell import PUSH_COLOURS, CellConfig, PushObject, cell_xml

CAMERAS = spec.CAMERAS
SUBSTEPS = round(1.0 / spec.CONTROL_HZ / 0.002)  # physics steps per control step
HOME = np.array(
    [0.0, 0.068, 0.045, 0.0, 1.0]
)  # start pose: above the back wall, hiding no cube from the top camera
ON_PLATE_TOL = 0.002  # m: a cube's centre within this of CUBE_REST_Z rests on the plate
ON_CUBE_TOL = 0.002  # m: a cube's centre within this of one cube height above another rests on it


def _wrap_quarter(angle: float) -> float:
    """A cube's yaw is defined mod 90 deg: map to [-45, 45) deg."""
    q = math.pi / 2
    return (angle + q / 2) % q - q / 2


def _yaw_of_quat(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class CellEnv(gym.Env):
    """What every task in the cell shares: the model, the controller, cameras, proprioception.

    Subclasses place their objects in :meth:`_place_objects` and judge their stages in :meth:`_judge`.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": spec.CONTROL_HZ}
    default_max_steps = 100

    def __init__(
        self,
        image_size: int = spec.DEFAULT_IMAGE_SIZE,
        cameras=CAMERAS,
        max_steps: int | None = None,
        render_mode: str | None = None,
        cell: CellConfig | None = None,
        gripper_max_gap: float | None = None,
        offsamples: int = 4,
        terminate_on_success: bool = True,
    ):
        self.terminate_on_success = bool(terminate_on_success)
        cameras = (cameras,) if isinstance(cameras, str) else tuple(cameras)
        for cam in cameras:
            if cam not in CAMERAS:
                raise ConfigError(f"unknown camera {cam!r}; choices: {', '.join(CAMERAS)}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode {render_mode!r}; choices: rgb_array")
        if max_steps is not None and int(max_steps) < 1:
            raise ConfigError(f"max_steps {max_steps!r} must be a positive integer")
        cell = cell or self._default_cell()
        overrides = {"image_size": int(image_size), "offsamples": int(offsamples)}
        if gripper_max_gap is not None:
            overrides["gripper_max_gap"] = float(gripper_max_gap)
        self.cell = CellConfig(**{**cell.__dict__, **overrides})
        self.cameras = cameras
        self.image_size = self.cell.image_size
        self.max_steps = int(max_steps) if max_steps is not None else self.default_max_steps
        self.render_mode = render_mode
        self.model = mujoco.MjModel.from_xml_string(cell_xml(self.cell))
        self.data = mujoco.MjData(self.model)
        self._renderer: mujoco.Renderer | None = None
        self._half_gap = self.cell.gripper_max_gap / 2
        self._gripper_joints = [self.model.joint(n).qposadr[0] for n in ("x", "y", "z", "yaw")]
        self._finger_adr = self.model.joint("finger_l").qposadr[0]
        self._finger_geoms = {self.model.geom("finger_l").id, self.model.geom("finger_r").id}
        self._gripper_bodies = {self.model.body(n).id for n in ("gripper", "finger_l", "finger_r")}
        self._objects = {n: self.model.body(n).id for n in self.cell.object_names}
        self._object_geom = {n: self.model.geom(n).id for n in self.cell.object_names}

        lo = np.array(spec.ACTION_LOW, dtype=np.float32)
        hi = np.array(spec.ACTION_HIGH, dtype=np.float32)
        self.action_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self._proprio_low = np.array([-0.09, -0.09, -0.01, -1.6, 0.0], dtype=np.float32)
        self._proprio_high = np.array([0.09, 0.09, 0.1, 1.6, 1.0], dtype=np.float32)
        spaces = {
            f"{cam}_rgb": gym.spaces.Box(0, 255, (self.image_size, self.image_size, 3), dtype=np.uint8)
            for cam in cameras
        }
        spaces["proprio"] = gym.spaces.Box(self._proprio_low, self._proprio_high, dtype=np.float32)
        self.observation_space = gym.spaces.Dict(spaces)
        self._steps = 0
        self._last_action = HOME.astype(np.float32)

    # --- subclass hooks -------------------------------------------------------------------------
    def _default_cell(self) -> CellConfig:
        return CellConfig()

    def _place_objects(self, options: dict) -> None:
        raise NotImplementedError

    def _judge(self) -> dict[str, Any]:
        return {"success": False}

    def _reset_task(self) -> None:
        pass

    # --- gymnasium API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        mujoco.mj_resetData(self.model, self.data)
        home = np.array(options.get("gripper_start", HOME[:3]), dtype=float)
        for adr, v in zip(self._gripper_joints, [*home, HOME[3]]):
            self.data.qpos[adr] = v
        self.data.qpos[self._finger_adr] = self._half_gap
        self.data.qpos[self.model.joint("finger_r").qposadr[0]] = self._half_gap
        self._place_objects(options)
        self._set_ctrl(np.array([*home, HOME[3], HOME[4]]))
        self._last_action = np.array([*home, HOME[3], HOME[4]], dtype=np.float32)
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_step(self.model, self.data, nstep=25)  # let contacts settle before the first frame
        self._steps = 0
        self._reset_task()
        info = self._judge()
        return self._observation(), info

    def step(self, action):
        action = np.asarray(action, dtype=np.float32).reshape(-1)
        if action.shape != (spec.ACTION_DIM,) or not np.all(np.isfinite(action)):
            raise ConfigError(f"action must be {spec.ACTION_DIM} finite floats; got {action!r}")
        action = np.clip(action, self.action_space.low, self.action_space.high)
        self._last_action = action
        self._set_ctrl(action.astype(float))
        mujoco.mj_step(self.model, self.data, nstep=SUBSTEPS)
        self._steps += 1
        info = self._judge()
        terminated = bool(info["success"]) and self._terminate_on_success()
        truncated = self._steps >= self.max_steps and not terminated
        return self._observation(), 0.0 if not info["success"] else 1.0, terminated, truncated, info

    def _terminate_on_success(self) -> bool:
        return self.terminate_on_success

    def render(self):
        if self.render_mode == "rgb_array":
            return self.render_camera("top")
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- control and sensing --------------------------------------------------------------------
    def _set_ctrl(self, a: np.ndarray) -> None:
        g = float(np.clip(a[4], 0.0, 1.0))
        self.data.ctrl[:4] = a[:4]
        self.data.ctrl[4] = g * self._half_gap

    def proprio(self) -> np.ndarray:
        """``[x, y, z, yaw, opening]``: fingertip centre (m), yaw (rad), finger gap / max gap."""
        q = self.data.qpos
        p = [q[a] for a in self._gripper_joints] + [q[self._finger_adr] / self._half_gap]
        return np.clip(np.array(p, dtype=np.float32), self._proprio_low, self._proprio_high)

    def _renderer_for_use(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.image_size, self.image_size)
        return self._renderer

    def render_camera(self, camera: str) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 from ``camera`` ("top" or "bottom"), whether observed or not."""
        if camera not in CAMERAS:
            raise ConfigError(f"unknown camera {camera!r}; choices: {', '.join(CAMERAS)}")
        r = self._renderer_for_use()
        r.update_scene(self.data, camera=camera)
        return r.render().copy()

    def render_segmentation(self, camera: str = "top") -> np.ndarray:
        """(H, W) bool mask of the task area: the objects and the gripper, seen from ``camera``."""
        if camera not in CAMERAS:
            raise ConfigError(f"unknown camera {camera!r}; choices: {', '.join(CAMERAS)}")
        task_geoms = np.array(sorted(self._task_geom_ids()))
        # Segmentation shows the nearest geom of a pixel whatever its alpha: the bottom camera would see
        # only the transparent plate it looks through. See-through geoms are hidden while it renders.
        m = self.model
        rgba = m.geom_rgba  # a geom whose own alpha is 0 is not drawn, whatever its material
        shown_alpha = np.where(m.geom_matid >= 0, m.mat_rgba[np.maximum(m.geom_matid, 0), 3], rgba[:, 3])
        see_through = [g for g in range(m.ngeom) if shown_alpha[g] < 1.0 and g not in set(task_geoms)]
        alpha = rgba[see_through, 3].copy()
        r = self._renderer_for_use()
        r.enable_segmentation_rendering()
        try:
            rgba[see_through, 3] = 0.0
            r.update_scene(self.data, camera=camera)
            seg = r.render()
        finally:
            rgba[see_through, 3] = alpha
            r.disable_segmentation_rendering()
        ids, types = seg[..., 0], seg[..., 1]
        return (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(ids, task_geoms)

    def _task_geom_ids(self) -> set[int]:
        bodies = self._gripper_bodies | set(self._objects.values())
        return {g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] in bodies}

    def _observation(self) -> dict[str, np.ndarray]:
        obs = {f"{cam}_rgb": self.render_camera(cam) for cam in self.cameras}
        obs["proprio"] = self.proprio()
        return obs

    # --- state for scripted actors and judges ---------------------------------------------------
    def object_pos(self, name: str) -> np.ndarray:
        return self.data.xpos[self._objects[name]].copy()

    def object_yaw(self, name: str) -> float:
        return _wrap_quarter(_yaw_of_quat(self.data.xquat[self._objects[name]]))

    def finger_contacts(self, name: str) -> tuple[bool, bool]:
        """Whether the left / right finger touches object ``name``."""
        geom = self._object_geom[name]
        fl, fr = self.model.geom("finger_l").id, self.model.geom("finger_r").id
        left = right = False
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            pair = {int(c.geom1), int(c.geom2)}
            if geom in pair:
                left |= fl in pair
                right |= fr in pair
        return left, right

    def _set_free_body(self, name: str, xy, yaw: float, z: float) -> None:
        adr = self.model.jnt_qposadr[self.model.body_jntadr[self._objects[name]]]
        self.data.qpos[adr : adr + 3] = (xy[0], xy[1], z)
        self.data.qpos[adr + 3 : adr + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))

    def state(self) -> dict[str, Any]:
        """True poses for scripted actors: each object's ``pos`` (3,) and ``yaw`` (mod 90 deg), the
        ``gripper`` proprio (5,), the finger gap in metres and which fingers touch which object."""
        objects = {
            n: {
                "pos": self.object_pos(n),
                "yaw": self.object_yaw(n),
                "contacts": self.finger_contacts(n),
            }
            for n in self.cell.object_names
        }
        return {
            "objects": objects,
            **{k.removesuffix("_cube"): v["pos"] for k, v in objects.items()},
            "gripper": self.proprio(),
            "finger_gap": 2 * float(self.data.qpos[self._finger_adr]),
            "max_gap": self.cell.gripper_max_gap,
            "step": self._steps,
            "time": float(self.data.time),
        }


def _sample_starts(rng: np.random.Generator, n: int, keep_away=(), tries: int = 10000) -> list[np.ndarray]:
    """``n`` (x, y) starts >= WALL_MARGIN from the walls, >= MIN_CUBE_SEPARATION apart and from ``keep_away``."""
    lim = spec.WORKSPACE_HALF - spec.WALL_MARGIN
    out: list[np.ndarray] = []
    for _ in range(tries):
        p = rng.uniform(-lim, lim, size=2)
        others = [*out, *(np.asarray(k, dtype=float) for k in keep_away)]
        if all(np.linalg.norm(p - o) >= spec.MIN_CUBE_SEPARATION for o in others):
            out.append(p)
            if len(out) == n:
                return out
    raise ConfigError(f"could not place {n} objects {spec.MIN_CUBE_SEPARATION} m apart in the workspace")


def _check_start(name: str, xy) -> np.ndarray:
    xy = np.asarray(xy, dtype=float).reshape(-1)
    lim = spec.WORKSPACE_HALF - spec.WALL_MARGIN
    if xy.shape != (2,) or not np.all(np.abs(xy) <= lim + 1e-9):
        raise ConfigError(f"{name} {tuple(xy)!r} must be (x, y) with |x|, |y| <= {lim:.3f} m")
    return xy


class StackEnv(CellEnv):
    """Two-cube stacking in the R900 cell.

    ``task="stack_two_layer"`` (Paradigm I, Sec. III-A): grasp green, stack on red. ``subtask`` selects
    what counts as success: ``full`` (stacked), ``grasp`` (subtask i: green grasped) or ``stack``
    (subtask ii: stacked; the episode starts with green on the plate and the actor grasps it first).
    ``task="stack_extended"`` (Paradigm II, Sec. III-B): grasp red, place it at the centre, grasp green,
    stack on red; success needs both.
    """

    TASKS = ("stack_two_layer", "stack_extended")
    SUBTASKS = ("full", "grasp", "stack")

    def __init__(self, task: str = "stack_two_layer", subtask: str = "full", **kw):
        if task not in self.TASKS:
            raise ConfigError(f"unknown task {task!r}; choices: {', '.join(self.TASKS)}")
        if subtask not in self.SUBTASKS:
            raise ConfigError(f"unknown subtask {subtask!r}; choices: {', '.join(self.SUBTASKS)}")
        if task == "stack_extended" and subtask != "full":
            raise ConfigError(
                f"subtask {subtask!r} exists only for stack_two_layer; stack_extended has: full"
            )
        self.task = task
        self.subtask = subtask
        self.default_max_steps = (
            {"full": 150, "grasp": 60, "stack": 150}[subtask] if task == "stack_two_layer" else 300
        )
        super().__init__(**kw)

    @property
    def grasp_cube(self) -> str:
        """The cube whose grasp is the first stage ("grasped" flag; S_grasping of the extended task)."""
        return "red" if self.task == "stack_extended" else "green"

    def _place_objects(self, options: dict) -> None:
        rng = self.np_random
        unknown = set(options) - {"green_start", "red_start", "green_yaw", "red_yaw", "gripper_start"}
        if unknown:
            raise ConfigError(
                f"unknown reset option(s) {sorted(unknown)}; choices: green_start, gripper_start, "
                "green_yaw, red_start, red_yaw"
            )
        # Extended task: both cubes start away from the centre so that placing red there is a real move.
        keep = [np.zeros(2)] if self.task == "stack_extended" else []
        red = _check_start("red_start", options["red_start"]) if "red_start" in options else None
        green = _check_start("green_start", options["green_start"]) if "green_start" in options else None
        if red is None:
            red = _sample_starts(rng, 1, keep + ([green] if green is not None else []))[0]
        if green is None:
            green = _sample_starts(rng, 1, keep + [red])[0]
        # Cube yaws are drawn even when starts are given, so the RNG stream does not depend on options.
        yaws = rng.uniform(-math.pi / 4, math.pi / 4, size=2)
        red_yaw = float(options.get("red_yaw", yaws[0]))
        green_yaw = float(options.get("green_yaw", yaws[1]))
        self._set_free_body("red_cube", red, red_yaw, spec.CUBE_REST_Z)
        self._set_free_body("green_cube", green, green_yaw, spec.CUBE_REST_Z)

    def _reset_task(self) -> None:
        self._latched = {"grasped": False, "placed": False, "stacked": False}
        self._streak = {"grasped": 0, "placed": 0, "stacked": 0}
        self._red_start = self.object_pos("red_cube")
        self._green_start = self.object_pos("green_cube")

    def _held(self, cube: str) -> bool:
        """The cube is between both fingers, lifted, its centre within GRASP_TOLERANCE of the fingertips."""
        pos = self.object_pos(cube)
        left, right = self.finger_contacts(cube)
        tip = self.proprio()[:2]
        dx, dy = np.abs(pos[:2] - tip)
        return (
            left
            and right
            and pos[2] >= spec.CUBE_REST_Z + spec.LIFT_MIN
            and dx <= spec.GRASP_TOLERANCE[0]
            and dy <= spec.GRASP_TOLERANCE[1]
        )

    def _free(self, cube: str) -> bool:
        return not any(self.finger_contacts(cube))

    def _on_plate(self, cube: str) -> bool:
        return abs(self.object_pos(cube)[2] - spec.CUBE_REST_Z) <= ON_PLATE_TOL

    def _stacked_now(self) -> bool:
        g, r = self.object_pos("green_cube"), self.object_pos("red_cube")
        dx, dy = np.abs(g[:2] - r[:2])
        return (
            dx <= spec.STACK_TOLERANCE[0]
            and dy <= spec.STACK_TOLERANCE[1]
            and abs(g[2] - r[2] - spec.CUBE_SIZE) <= ON_CUBE_TOL
            and self._on_plate("red_cube")
            and self._free("green_cube")
        )

    def _placed_now(self) -> bool:
        r = self.object_pos("red_cube")
        dx, dy = np.abs(r[:2] - np.asarray(spec.CENTRE))
        return (
            dx <= spec.PLACE_TOLERANCE[0]
            and dy <= spec.PLACE_TOLERANCE[1]
            and self._on_plate("red_cube")
            and self._free("red_cube")
        )

    def _latch(self, key: str, now: bool) -> None:
        self._streak[key] = self._streak[key] + 1 if now else 0
        if self._streak[key] >= spec.SETTLE_STEPS:
            self._latched[key] = True

    def _judge(self) -> dict[str, Any]:
        holding = self._held(f"{self.grasp_cube}_cube")
        if self._steps > 0:  # the first frame is never a success
            self._latch("grasped", holding)
            if self.task == "stack_extended":
                self._latch("placed", self._latched["grasped"] and self._placed_now())
                self._latch("stacked", self._latched["placed"] and self._placed_now() and self._stacked_now())
            else:
                self._latch("stacked", self._stacked_now())
        flags = dict(self._latched)
        if self.task == "stack_extended":
            success = flags["placed"] and flags["stacked"]
        elif self.subtask == "grasp":
            success = flags["grasped"]
        else:
            success = flags["stacked"]
        return {
            **flags,
            "success": bool(success),
            "is_success": bool(success),
            "holding": bool(holding),
            "green_start": self._green_start.copy(),
            "red_start": self._red_start.copy(),
        }


class StackTwoLayerEnv(StackEnv):
    """``r900ssl/StackTwoLayer-v0``: grasp the green cube and stack it on the red one (Paradigm I)."""

    def __init__(self, subtask: str = "full", **kw):
        super().__init__(task="stack_two_layer", subtask=subtask, **kw)


class StackExtendedEnv(StackEnv):
    """``r900ssl/StackExtended-v0``: red to the centre, then green on red (Paradigm II target task)."""

    def __init__(self, **kw):
        super().__init__(task="stack_extended", **kw)


DEFAULT_PUSH_OBJECTS = (
    PushObject("cube", "red"),
    PushObject("cube", "green"),
    PushObject("cube", "blue"),
    PushObject("ball", "yellow", 0.012),
    PushObject("ball", "orange", 0.012),
    PushObject("ball", "purple", 0.012),
)


class PlanarPushEnv(CellEnv):
    """``r900ssl/PlanarPush-v0``: balls and cubes of several colours pushed by the gripper (Sec. III-B).

    The source of the random-exploration video. Never succeeds or terminates; ``info["objects"]`` gives
    each object's position. ``objects`` is a list of ``(shape, colour[, size])``.
    """

    default_max_steps = 600

    def __init__(self, objects=None, **kw):
        objs = DEFAULT_PUSH_OBJECTS if objects is None else tuple(PushObject(*o) for o in objects)
        if not objs:
            raise ConfigError("objects must name at least one (shape, colour) pair")
        self._push_objects = objs
        super().__init__(**kw)

    def _default_cell(self) -> CellConfig:
        return CellConfig(push_objects=self._push_objects)

    def _place_objects(self, options: dict) -> None:
        if set(options) - {"gripper_start"}:
            raise ConfigError(
                f"unknown reset option(s) {sorted(set(options) - {'gripper_start'})}; choices: gripper_start"
            )
        starts = _sample_starts(self.np_random, len(self._push_objects))
        for (name, obj), xy in zip(zip(self.cell.object_names, self._push_objects), starts):
            yaw = float(self.np_random.uniform(-math.pi / 4, math.pi / 4))
            self._set_free_body(name, xy, yaw, obj.size / 2)

    def _judge(self) -> dict[str, Any]:
        return {"success": False, "objects": {n: self.object_pos(n) for n in self.cell.object_names}}

    def _terminate_on_success(self) -> bool:
        return False


__all__ = [
    "HOME",
    "PUSH_COLOURS",
    "CellEnv",
    "PlanarPushEnv",
    "StackEnv",
    "StackExtendedEnv",
    "StackTwoLayerEnv",
]
