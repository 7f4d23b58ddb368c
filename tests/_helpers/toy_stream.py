"""A camera-free stream source and detector for testing the services without the simulator."""

import numpy as np

from r900ssl.collect.robot import StreamSource


class ScriptedSource(StreamSource):
    """Proprio follows the commanded action; the 'bottom camera' is a 4x4 image holding the frame index."""

    def reset(self, seed, options=None):
        self.i = 0
        self.prop = np.array([0.0, 0.0, 0.03, 0.0, 1.0], np.float32)
        return self._obs(), {"success": False}

    def step(self, action):
        self.i += 1
        self.prop = np.asarray(action, np.float32)
        return self._obs(), {"success": False}

    def _obs(self):
        return {"bottom_rgb": np.full((4, 4, 3), self.i % 256, np.uint8), "proprio": self.prop.copy()}


class ScriptedGrasp:
    """Lower, close on a cube (opening stops at 0.4), lift; ``close_on_nothing`` closes fully instead."""

    def __init__(self, close_on_nothing=False):
        held = 0.0 if close_on_nothing else 0.4
        low, high = 0.0055, 0.03
        self.plan = [[0, 0, high, 0, 1]] * 2 + [[0, 0, low, 0, 1]] * 3 + [[0, 0, low, 0, held]] * 2
        self.plan += [[0, 0, high, 0, held]] * 6

    def reset(self, env):
        self.t, self.done = 0, False

    def act(self, obs, info):
        if self.t >= len(self.plan):
            self.done = True
            return np.asarray(self.plan[-1], np.float32)
        a = self.plan[self.t]
        self.t += 1
        return np.asarray(a, np.float32)


class ToyDetector:
    """'Green in gripper' when the fingers stopped part-way and the gripper is lifted."""

    def __call__(self, msg):
        p = np.asarray(msg["proprio"])
        frame = int(np.asarray(msg["bottom_rgb"])[0, 0, 0])
        return {
            "green_xy": [float(frame), 0.0],
            "red_xy": None,
            "green_in_gripper": bool(0.2 < p[4] < 0.9 and p[2] > 0.015),
            "green_on_red": False,
        }
