import os
import subprocess
import sys

import pytest

CODE = """
import gymnasium as gym
import r900ssl.sim
env = gym.make("r900ssl/StackTwoLayer-v0", image_size=32)
env.reset(seed=0)
import timm  # pulls in triton lazily: segfaulted when a Mesa EGL context already existed
timm.create_model("resnet18", pretrained=False, num_classes=0)
print("ok")
"""


@pytest.mark.slow
def test_models_can_be_imported_after_the_simulator_has_rendered():
    proc = subprocess.run(
        [sys.executable, "-c", CODE],
        check=False,
        capture_output=True,
        text=True,
        timeout=240,
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("ok")
