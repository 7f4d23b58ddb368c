"""The collection's own clock: simulated robot time at the real arm's speed (paper Tab. I).

Tab. I reports hours of robot time per 100 successful episodes. In simulation, wall-clock time says
nothing about the real cell, so every episode is charged what the real UR10e cell would spend on it::

    robot_seconds(episode) = n_steps * step_s + reset_s

``step_s = 0.1 s``: the 10 Hz position controller (``spec.CONTROL_HZ``); the simulated actors move at
the bounded speeds of ``r900ssl.sim.actors.Speeds`` (12 mm and 8 mm per step, 0.12 m/s in xy), a
UR10e's pace for 1 cm cubes. ``reset_s = 50 s``: the automated reset (the arm places the cube at a new
random start, the trackers confirm it) and episode hand-over, calibrated so that a complete-task
episode of about 45 steps costs the ~55 s that Tab. I implies for every policy (pi_4: 101.8 h for the
6663 episodes of S4 per 100 successes = 55.0 s; pi_5: 10.7 h / 705 = 54.6 s; pi_6: 5.3 h / 353 = 54 s).
Both are configurable (``clock.step_s``, ``clock.reset_s`` in r900ssl/configs/collect.yaml).
"""

from __future__ import annotations

from dataclasses import dataclass

from r900ssl.errors import ConfigError
from r900ssl.spec import CONTROL_HZ


@dataclass(frozen=True)
class RobotClock:
    step_s: float = 1.0 / CONTROL_HZ
    reset_s: float = 50.0

    def __post_init__(self):
        for key in ("step_s", "reset_s"):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or v < 0:
                raise ConfigError(f"clock.{key} must be a non-negative number of seconds; found {v!r}")

    def episode_seconds(self, n_steps: int) -> float:
        """Robot seconds one episode of ``n_steps`` control steps costs, reset included."""
        return n_steps * self.step_s + self.reset_s
