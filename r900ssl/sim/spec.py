"""Facts about the R900 cell that every part of the toolkit shares (paper Sec. III, Fig. 2, Tab. III).

Coordinates: metres, in the workspace frame. The origin is the centre of the base plate's top
surface, x to the right and y away from the robot as seen by the top camera, z up. The workspace is
``[-0.075, 0.075] x [-0.075, 0.075] x [0, 0.03]``. The "centre" of the extended task is (0, 0).

Proprioception and action are both 5-D ``[x, y, z, yaw, gripper]``: the gripper's fingertip centre
(metres), its yaw (radians, about z) and the gripper opening (1 = fully open, 0 = closed). The action
is the commanded target position, executed by the position controller at ``CONTROL_HZ``.
"""

from __future__ import annotations

WORKSPACE_HALF = 0.075  # m: the 15 cm x 15 cm workspace is [-0.075, 0.075]^2
WORKSPACE_HEIGHT = 0.03  # m
CUBE_SIZE = 0.01  # m: both cubes are 1 cm^3
MIN_CUBE_SEPARATION = 0.03  # m: cubes start at least 3 cm apart
RED_EXCLUSION_RADIUS = 0.03  # m: random actions stay 3 cm away from the red cube (Sec. V-B)
GRASP_TOLERANCE = (0.005, 0.005)  # m (x, y): Fig. 2b, grasp succeeds within 5 mm x 5 mm of the centre
STACK_TOLERANCE = (0.0058, 0.0072)  # m (x, y): Fig. 2b, stack succeeds within 5.8 mm x 7.2 mm
CONTROL_HZ = 10  # Hz: the position controller's command rate
ACTION_DIM = 5
PROPRIO_DIM = 5
ACTION_NAMES = ("x", "y", "z", "yaw", "gripper")
DEFAULT_IMAGE_SIZE = 128  # px, both cameras (the real cell: top 1280x720, bottom 640x480)

# Paper Sec. III-A: by chance 5 % of random subtask-i and 2 % of random subtask-ii executions succeed.
PAPER_RANDOM_SUCCESS = {"grasp": 0.05, "stack": 0.02}
