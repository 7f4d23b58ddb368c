"""A tiny stand-in simulator for runner tests (no MuJoCo): 3 steps, outcome decided by the action.

``R900_TEST_CRASH_SEED``: reset with that seed kills the process (a hard worker crash);
``R900_TEST_RAISE_SEED``: reset with that seed raises (a soft rollout error).
"""

import os

import numpy as np


class FakeEnv:
    def __init__(self, image_size=16, max_steps=3):
        self.size, self.max_steps = image_size, max_steps

    def _obs(self):
        return {"top_rgb": np.zeros((self.size, self.size, 3), np.uint8), "proprio": np.zeros(5, np.float32)}

    def reset(self, seed=None, options=None):
        if str(seed) == os.environ.get("R900_TEST_CRASH_SEED"):
            os._exit(7)
        if str(seed) == os.environ.get("R900_TEST_RAISE_SEED"):
            raise RuntimeError(f"simulator exploded at seed {seed}")
        self.t, self.seed = 0, seed
        rng = np.random.default_rng(seed)
        self.starts = {"green_start": rng.uniform(-0.07, 0.07, 3), "red_start": rng.uniform(-0.07, 0.07, 3)}
        self.starts.update({k: np.array([*v, 0.005]) for k, v in (options or {}).items()})
        return self._obs(), self._info(False)

    def _info(self, grasped):
        return {"grasped": grasped, "placed": False, "stacked": False, "success": False, **self.starts}

    def step(self, action):
        self.t += 1
        # "grasped" when the green start is on the right half of the workspace: a known answer
        info = self._info(bool(self.starts["green_start"][0] > 0))
        return self._obs(), 0.0, False, self.t >= self.max_steps, info

    def close(self):
        pass


def make_env(task, image_size=16, cameras=("top",), max_steps=None, **task_options):
    return FakeEnv(image_size=image_size, max_steps=max_steps or 3)
