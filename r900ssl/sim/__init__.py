"""The built-in simulator of the R900 stacking cell (MuJoCo): environments, actors, detectors, generators.

Importing this package registers the gymnasium ids ``r900ssl/StackTwoLayer-v0``,
``r900ssl/StackExtended-v0`` and ``r900ssl/PlanarPush-v0`` (see docs/sim.md).
"""

from __future__ import annotations

import os

# Off-screen rendering needs an OpenGL platform chosen before mujoco is imported: EGL (Mesa llvmpipe on a
# CPU, the driver on a GPU) unless the user picked one (osmesa, glfw).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import gymnasium as gym

from r900ssl.sim.gl import preload_triton

preload_triton()  # before any EGL context: see r900ssl.sim.gl

ENV_IDS = {
    "stack_two_layer": "r900ssl/StackTwoLayer-v0",
    "stack_extended": "r900ssl/StackExtended-v0",
    "push": "r900ssl/PlanarPush-v0",
}

_ENTRY_POINTS = {
    "r900ssl/StackTwoLayer-v0": "r900ssl.sim.envs:StackTwoLayerEnv",
    "r900ssl/StackExtended-v0": "r900ssl.sim.envs:StackExtendedEnv",
    "r900ssl/PlanarPush-v0": "r900ssl.sim.envs:PlanarPushEnv",
}
for _id, _entry in _ENTRY_POINTS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_entry)


def make_env(task: str, **kwargs):
    """Build the environment for a task name (``stack_two_layer``, ``stack_extended``, ``push``) unwrapped."""
    from r900ssl.errors import unknown_choice
    from r900ssl.sim import envs

    classes = {
        "stack_two_layer": envs.StackTwoLayerEnv,
        "stack_extended": envs.StackExtendedEnv,
        "push": envs.PlanarPushEnv,
    }
    if task not in classes:
        raise unknown_choice("task", task, classes)
    return classes[task](**kwargs)


__all__ = ["ENV_IDS", "make_env"]
