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

# --- Simulator constants (r900ssl.sim). The values above are the paper's; these are the simulated cell's. ---
CENTRE = (0.0, 0.0)  # m: where the extended task places the red cube (Sec. III-B)
CUBE_REST_Z = CUBE_SIZE / 2  # m: height of a cube's centre resting on the plate
WALL_MARGIN = 0.025  # m: cube centres start at least this far from the walls (fingers must fit beside them)
TRAVEL_Z = WORKSPACE_HEIGHT  # m: the "lift to z = 1" travel height of the random actions (Sec. IV-B)
LIFT_MIN = 0.005  # m: a cube counts as lifted once its centre is this far above its resting height
PLACE_TOLERANCE = (
    STACK_TOLERANCE  # m (x, y): red cube "at the centre" (paper gives no figure; stack's reused)
)
SETTLE_STEPS = 2  # control steps a stage condition must hold before its flag latches (no transient counts)
# Action / proprio bounds [x, y, z, yaw, gripper]; z is the height of a held cube's centre (fingertip centre).
ACTION_LOW = (-WORKSPACE_HALF, -WORKSPACE_HALF, 0.0, -1.5707963267948966, 0.0)
ACTION_HIGH = (WORKSPACE_HALF, WORKSPACE_HALF, 0.06, 1.5707963267948966, 1.0)
GRASP_Z = CUBE_REST_Z + 0.0005  # m: the random actions' "z = 0": fingertips 0.5 mm above the plate

CAMERAS = ("top", "bottom")  # the cell's cameras: top (the policy's in R900) and bottom (under the glass plate)
