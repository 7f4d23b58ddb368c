"""The simulated R900 cell as MJCF, built in Python so sizes come from :mod:`r900ssl.spec`.

The paper's cell (Sec. III, Fig. 2): a 15 x 15 x 3 cm workspace on a transparent base plate, two 1 cm
cubes, a fixed top camera and a custom bottom camera that looks up through the plate. The UR10e arm
is replaced by a floating parallel-jaw gripper: slide joints x, y, z and a yaw hinge, all under
position control, and two fingers coupled by an equality constraint. The physics settings are the
ones measured to hold 1 cm cubes (``shared/sim-probe.md``): 2 ms steps, implicitfast, elliptic
cones with ``impratio=10``, ``condim=4``, 10 g cubes, gravity-compensated gripper.

>>> import mujoco
>>> model = mujoco.MjModel.from_xml_string(cell_xml(CellConfig()))
>>> model.ncam
2
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from r900ssl import spec
from r900ssl.errors import ConfigError

TIMESTEP = 0.002  # s: physics step; 50 steps per 10 Hz control step
PLATE_THICKNESS = 0.006  # m
WALL_THICKNESS = 0.005  # m
FINGER_THICKNESS = 0.003  # m: along the closing axis
FINGER_WIDTH = 0.010  # m: across the closing axis (pad width)
FINGER_BELOW = 0.0045  # m: finger bottoms sit this far below the fingertip centre (0.5 mm above the plate
#                         when a resting cube is gripped at z = CUBE_REST_Z)
FINGER_LENGTH = 0.045  # m: from the finger bottom to the palm, so the palm clears the 3 cm walls
TOP_CAMERA_POS = (0.0, -0.20, 0.30)  # m: in front of and above the cell, looking at the plate centre
TOP_CAMERA_FOVY = 33.0  # deg: the whole workspace and its walls fill the view
BOTTOM_CAMERA_DEPTH = 0.25  # m below the plate
CAMERA_VIEW = 0.17  # m: width of the plate region each camera sees (walls included)

CUBE_COLOURS = {"red": (0.85, 0.1, 0.1, 1.0), "green": (0.1, 0.75, 0.15, 1.0)}
PUSH_COLOURS = {
    "red": (0.85, 0.1, 0.1, 1.0),
    "green": (0.1, 0.75, 0.15, 1.0),
    "blue": (0.1, 0.25, 0.9, 1.0),
    "yellow": (0.95, 0.85, 0.1, 1.0),
    "orange": (0.95, 0.5, 0.05, 1.0),
    "purple": (0.6, 0.15, 0.75, 1.0),
}
_CONTACT = 'condim="4" friction="1 0.01 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"'


@dataclass(frozen=True)
class PushObject:
    """One object of the planar-pushing scene: a ``cube`` or a ``ball`` of a colour in PUSH_COLOURS."""

    shape: str
    colour: str
    size: float = spec.CUBE_SIZE  # m: cube edge or ball diameter


@dataclass(frozen=True)
class CellConfig:
    """What varies between builds of the cell.

    ``gripper_max_gap`` is the finger gap when fully open (gripper = 1). A wider gap makes the region
    from which a blind, random grasp captures the cube larger: see docs/sim.md for how the default
    follows from the paper's 5 % chance rate.
    """

    image_size: int = spec.DEFAULT_IMAGE_SIZE
    gripper_max_gap: float = 0.05  # m
    offsamples: int = 4  # MSAA samples of the off-screen buffer
    push_objects: tuple[PushObject, ...] | None = None  # None: the stacking scene (red + green cube)
    colours: dict = field(default_factory=lambda: dict(CUBE_COLOURS))

    def __post_init__(self):
        if not (16 <= int(self.image_size) <= 2048):
            raise ConfigError(f"image_size {self.image_size!r} out of range; expected 16..2048 px")
        if not (0.015 <= self.gripper_max_gap <= 0.12):
            raise ConfigError(
                f"gripper_max_gap {self.gripper_max_gap!r} out of range; expected 0.015..0.12 m"
            )
        for obj in self.push_objects or ():
            if obj.shape not in ("cube", "ball"):
                raise ConfigError(f"unknown push object shape {obj.shape!r}; choices: ball, cube")
            if obj.colour not in PUSH_COLOURS:
                raise ConfigError(
                    f"unknown push object colour {obj.colour!r}; choices: {', '.join(sorted(PUSH_COLOURS))}"
                )

    @property
    def object_names(self) -> tuple[str, ...]:
        """Body names of the free objects, in the order of their joints in qpos."""
        if self.push_objects is None:
            return ("red_cube", "green_cube")
        return tuple(f"obj{i}_{o.colour}_{o.shape}" for i, o in enumerate(self.push_objects))


def _rgba(c) -> str:
    return " ".join(f"{v:g}" for v in c)


def _objects_xml(cfg: CellConfig) -> str:
    h = spec.CUBE_SIZE / 2
    parts = []
    if cfg.push_objects is None:
        for i, colour in enumerate(("red", "green")):
            parts.append(
                f'<body name="{colour}_cube" pos="{0.03 * (2 * i - 1)} 0 {h}">'
                f'<freejoint name="{colour}_cube_joint"/>'
                f'<geom name="{colour}_cube" type="box" size="{h} {h} {h}" mass="0.01" '
                f'rgba="{_rgba(cfg.colours[colour])}" {_CONTACT}/></body>'
            )
        return "\n".join(parts)
    for i, obj in enumerate(cfg.push_objects):
        name = cfg.object_names[i]
        r = obj.size / 2
        shape = f'type="box" size="{r} {r} {r}"' if obj.shape == "cube" else f'type="sphere" size="{r}"'
        # Balls roll: a little rolling friction so they stop within the workspace.
        friction = "1 0.01 0.0001" if obj.shape == "cube" else "1 0.005 0.002"
        parts.append(
            f'<body name="{name}" pos="{-0.06 + 0.02 * i} 0.06 {r}"><freejoint name="{name}_joint"/>'
            f'<geom name="{name}" {shape} mass="0.01" rgba="{_rgba(PUSH_COLOURS[obj.colour])}" '
            f'condim="4" friction="{friction}" solref="0.01 1" solimp="0.95 0.99 0.001"/></body>'
        )
    return "\n".join(parts)


def cell_xml(cfg: CellConfig) -> str:
    """Return the MJCF of the cell for ``cfg``."""
    half = spec.WORKSPACE_HALF
    wall_h = spec.WORKSPACE_HEIGHT
    wt = WALL_THICKNESS
    half_gap = cfg.gripper_max_gap / 2
    fz = -FINGER_BELOW + FINGER_LENGTH / 2  # finger box centre (z) relative to the fingertip centre
    palm_z = -FINGER_BELOW + FINGER_LENGTH + 0.004
    palm_half_x = half_gap + FINGER_THICKNESS + 0.002
    cy, cz = TOP_CAMERA_POS[1], TOP_CAMERA_POS[2]
    fovy_bottom = math.degrees(2 * math.atan(CAMERA_VIEW / 2 / (BOTTOM_CAMERA_DEPTH + PLATE_THICKNESS)))
    off = max(640, int(cfg.image_size))
    walls = []
    for name, pos, size in (
        ("wall_px", (half + wt / 2, 0, wall_h / 2), (wt / 2, half + wt, wall_h / 2)),
        ("wall_nx", (-half - wt / 2, 0, wall_h / 2), (wt / 2, half + wt, wall_h / 2)),
        ("wall_py", (0, half + wt / 2, wall_h / 2), (half, wt / 2, wall_h / 2)),
        ("wall_ny", (0, -half - wt / 2, wall_h / 2), (half, wt / 2, wall_h / 2)),
    ):
        walls.append(
            f'<geom name="{name}" type="box" pos="{_rgba(pos)}" size="{_rgba(size)}" material="wall" {_CONTACT}/>'
        )
    return f"""
<mujoco model="r900_cell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="{off}" offheight="{off}"/>
    <quality offsamples="{int(cfg.offsamples)}"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.05 0.05 0.05"/>
    <rgba haze="0.15 0.15 0.17 1"/>
  </visual>
  <asset>
    <material name="plate" rgba="0.85 0.88 0.92 0.2" specular="0.2" shininess="0.5"/>
    <material name="wall" rgba="0.72 0.74 0.78 1" specular="0.1"/>
    <material name="floor" rgba="0.22 0.22 0.24 1"/>
    <material name="ceiling" rgba="0.9 0.9 0.88 1"/>
    <material name="gripper" rgba="0.25 0.27 0.3 1" specular="0.3"/>
    <material name="finger" rgba="0.55 0.57 0.6 1" specular="0.3"/>
  </asset>
  <default>
    <joint armature="0.02" damping="10"/>
    <geom {_CONTACT}/>
  </default>
  <worldbody>
    <light name="key" pos="0.1 -0.15 0.6" dir="-0.15 0.25 -1" diffuse="0.55 0.55 0.55" castshadow="false"/>
    <light name="under" pos="0 0 -0.2" dir="0 0 1" diffuse="0.35 0.35 0.35" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.40" size="0.6 0.6 0.01" material="floor" contype="0" conaffinity="0"/>
    <geom name="ceiling" type="box" pos="0 0 0.9" size="0.8 0.8 0.01" material="ceiling" contype="0" conaffinity="0"/>
    <geom name="plate" type="box" pos="0 0 {-PLATE_THICKNESS / 2}" size="{half + 0.02} {half + 0.02} {PLATE_THICKNESS / 2}" material="plate"/>
    {"".join(walls)}
    <camera name="top" pos="{_rgba(TOP_CAMERA_POS)}" xyaxes="1 0 0 0 {cz:g} {-cy:g}" fovy="{TOP_CAMERA_FOVY}"/>
    <camera name="bottom" pos="0 0 {-PLATE_THICKNESS - BOTTOM_CAMERA_DEPTH}" xyaxes="1 0 0 0 -1 0" fovy="{fovy_bottom:.6f}"/>
    {_objects_xml(cfg)}
    <body name="gripper" pos="0 0 0" gravcomp="1">
      <inertial pos="0 0 {palm_z}" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>
      <joint name="x" type="slide" axis="1 0 0" range="-0.09 0.09"/>
      <joint name="y" type="slide" axis="0 1 0" range="-0.09 0.09"/>
      <joint name="z" type="slide" axis="0 0 1" range="-0.01 0.1"/>
      <joint name="yaw" type="hinge" axis="0 0 1" range="-1.6 1.6" armature="0.001" damping="0.045"/>
      <geom name="palm" type="box" pos="0 0 {palm_z}" size="{palm_half_x} 0.008 0.004" material="gripper"/>
      <geom name="mast" type="cylinder" pos="0 0 {palm_z + 0.02}" size="0.005 0.016" material="gripper" contype="0" conaffinity="0"/>
      <body name="finger_l" gravcomp="1">
        <joint name="finger_l" type="slide" axis="1 0 0" range="0 {half_gap}" armature="0.001" damping="15"/>
        <geom name="finger_l" type="box" pos="{FINGER_THICKNESS / 2} 0 {fz}" size="{FINGER_THICKNESS / 2} {FINGER_WIDTH / 2} {FINGER_LENGTH / 2}" mass="0.005" material="finger"/>
      </body>
      <body name="finger_r" gravcomp="1">
        <joint name="finger_r" type="slide" axis="-1 0 0" range="0 {half_gap}" armature="0.001" damping="15"/>
        <geom name="finger_r" type="box" pos="{-FINGER_THICKNESS / 2} 0 {fz}" size="{FINGER_THICKNESS / 2} {FINGER_WIDTH / 2} {FINGER_LENGTH / 2}" mass="0.005" material="finger"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="finger_l" body2="finger_r"/>
  </contact>
  <equality>
    <joint joint1="finger_r" joint2="finger_l" polycoef="0 1 0 0 0"/>
  </equality>
  <actuator>
    <position name="x" joint="x" kp="300" forcerange="-5 5"/>
    <position name="y" joint="y" kp="300" forcerange="-5 5"/>
    <position name="z" joint="z" kp="300" forcerange="-5 5"/>
    <position name="yaw" joint="yaw" kp="0.5" forcerange="-1 1"/>
    <position name="fingers" joint="finger_l" kp="200" forcerange="-2 2" ctrlrange="0 {half_gap}"/>
  </actuator>
</mujoco>
"""
