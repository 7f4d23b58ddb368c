"""Vision detectors that label episodes from the cameras, as the paper's pipeline does (Sec. III-A, Fig. 2b).

The real cell labels success with a detector on a custom bottom camera under the transparent plate;
the policy never sees that camera. These detectors use only what a real pipeline has: the bottom and
top frames, the proprioception and the cameras' calibration (here read from the MuJoCo model). They
never read the simulator's object state; tests measure how well they agree with it.

- :class:`PlaneCamera`: pinhole model of a camera; maps pixels to a horizontal plane and back.
- :func:`colour_mask`: pixels of a cube colour (tuned for the washed-out colours seen through the plate).
- :class:`CubeTracker`: per frame, where each cube is (``update(bottom_rgb, top_rgb, proprio)``).
- :class:`SuccessDetector`: latched grasped / placed / stacked flags and an episode's label.

>>> det = SuccessDetector("stack_two_layer", image_size=128)   # doctest: +SKIP
>>> for obs in episode: flags = det.update(obs["bottom_rgb"], obs["top_rgb"], obs["proprio"])
>>> det.label()["success"], det.label()["green_start"]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import mujoco
import numpy as np

from r900ssl import spec
from r900ssl.errors import ConfigError, DataError
from r900ssl.sim.cell import CellConfig

COLOURS = ("red", "green")
# A cube pixel's own channel exceeds both others by this much. The bottom view is washed out by the
# plate (red shows as about (243, 128, 129)), so its threshold is lower than the top camera's.
CHROMA_THRESHOLD = {"bottom": 40, "top": 45}
MIN_BLOB_FRACTION = 0.15  # a blob smaller than this share of a full cube face is noise or a sliver
HOLD_MARGIN = 0.003  # m: a finger gap within cube size +- this means a cube is between the fingers
SETTLED_FRAMES = 4  # placed/stacked must show this many frames in a row: a cube that lands tilted on red
# and slides off looks stacked to the cameras for 2-3 frames (the simulator rejects it by its tilt)
TOP_CENTROID_DROP = 0.0045  # m: a cube's top-camera blob (top + front face) centres this far below its top
# face (measured on resting cubes: mean error -2.9 mm in y when mapped to the top face, 0.1 mm with this)
TOP_VISIBLE_MIN = 0.8  # share of a cube's top view that must show before the top camera's position counts
STACKED_HIDDEN = 0.8  # green may be on red when less than this share of its face shows below (a cube on
# the plate shows >= 0.95 of a face, perspective adds its sides; green on red within tolerance <= 0.67)


@dataclass(frozen=True)
class PlaneCamera:
    """A pinhole camera: world position ``pos``, rotation ``rot`` (columns: camera x, y, z axes in the
    world; MuJoCo cameras look along -z with y up), vertical field of view ``fovy`` (deg), square images."""

    pos: np.ndarray
    rot: np.ndarray
    fovy: float
    image_size: int

    @classmethod
    def from_model(
        cls, model: mujoco.MjModel, data: mujoco.MjData, camera: str, image_size: int
    ) -> PlaneCamera:
        cam = model.camera(camera)
        return cls(
            pos=data.cam_xpos[cam.id].copy(),
            rot=data.cam_xmat[cam.id].reshape(3, 3).copy(),
            fovy=float(model.cam_fovy[cam.id]),
            image_size=int(image_size),
        )

    @classmethod
    def for_cell(cls, camera: str, image_size: int = spec.DEFAULT_IMAGE_SIZE) -> PlaneCamera:
        """The calibration of the default cell's camera ``camera`` ("top" or "bottom")."""
        if camera not in ("top", "bottom"):
            raise ConfigError(f"unknown camera {camera!r}; choices: bottom, top")
        pos, rot, fovy = _cell_camera(camera)
        return cls(pos=pos, rot=rot, fovy=fovy, image_size=int(image_size))

    @property
    def focal(self) -> float:
        return self.image_size / 2 / math.tan(math.radians(self.fovy) / 2)

    def project(self, points) -> np.ndarray:
        """World points (N, 3) -> pixel coordinates (N, 2) as (column, row), pixel centres at +0.5."""
        p = (np.atleast_2d(np.asarray(points, dtype=float)) - self.pos) @ self.rot
        depth = -p[:, 2]
        c = self.image_size / 2
        return np.stack([c + self.focal * p[:, 0] / depth, c - self.focal * p[:, 1] / depth], axis=1)

    def to_plane(self, pixels, z) -> np.ndarray:
        """Pixel coordinates (N, 2) -> world points (N, 3) on the horizontal plane at height ``z``."""
        uv = np.atleast_2d(np.asarray(pixels, dtype=float))
        c = self.image_size / 2
        ray_cam = np.stack(
            [(uv[:, 0] - c) / self.focal, -(uv[:, 1] - c) / self.focal, -np.ones(len(uv))], axis=1
        )
        ray = ray_cam @ self.rot.T
        z = np.broadcast_to(np.asarray(z, dtype=float), (len(uv),))
        t = (z - self.pos[2]) / ray[:, 2]
        return self.pos + t[:, None] * ray

    def pixels_per_metre(self, z: float = 0.0) -> float:
        """Image scale of the plane at height ``z`` near the optical axis."""
        return self.focal / abs(self.pos[2] - z) * abs(self.rot[2, 2])


@lru_cache(maxsize=4)
def _cell_camera(camera: str):
    from r900ssl.sim.cell import cell_xml

    model = mujoco.MjModel.from_xml_string(cell_xml(CellConfig()))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    cam = model.camera(camera).id
    return data.cam_xpos[cam].copy(), data.cam_xmat[cam].reshape(3, 3).copy(), float(model.cam_fovy[cam])


def colour_mask(rgb: np.ndarray, colour: str, camera: str = "bottom") -> np.ndarray:
    """(H, W) bool mask of the pixels of cube ``colour`` ("red", "green") in an RGB frame."""
    if colour not in COLOURS:
        raise ConfigError(f"unknown cube colour {colour!r}; choices: {', '.join(COLOURS)}")
    if camera not in CHROMA_THRESHOLD:
        raise ConfigError(f"unknown camera {camera!r}; choices: bottom, top")
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise DataError(f"expected an (H, W, 3) uint8 frame; got shape {img.shape} dtype {img.dtype}")
    img = img.astype(np.int16)
    own = 0 if colour == "red" else 1
    others = [c for c in range(3) if c != own]
    chroma = img[..., own] - np.maximum(img[..., others[0]], img[..., others[1]])
    return chroma > CHROMA_THRESHOLD[camera]


@dataclass
class Blob:
    """The largest connected region of one colour in one frame."""

    centroid: np.ndarray  # (column, row) pixels
    area: float  # pixels
    fraction: float  # area / expected area of one full cube face at plate height


def find_blob(mask: np.ndarray, expected_area: float) -> Blob | None:
    """The largest connected component of ``mask``, or None when none reaches MIN_BLOB_FRACTION."""
    n, _labels, stats, centroids = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = float(stats[k, cv2.CC_STAT_AREA])
    if area < MIN_BLOB_FRACTION * expected_area:
        return None
    # Sub-pixel centroid weighted by colour strength would be marginally better; the plain centroid of
    # the component is within a fraction of a pixel for a face this size. OpenCV centroids index pixel
    # corners at 0, so +0.5 puts them on the pixel-centre convention of PlaneCamera.
    return Blob(centroid=centroids[k] + 0.5, area=area, fraction=area / expected_area)


@dataclass
class CubeView:
    """What the cameras show of one cube in one frame."""

    bottom: Blob | None = None
    top: Blob | None = None
    plate_xy: np.ndarray | None = None  # from the bottom camera, assuming the cube rests on the plate


@dataclass
class TrackState:
    """One frame's tracking result: per colour a :class:`CubeView`, plus the proprio it came with."""

    cubes: dict[str, CubeView]
    proprio: np.ndarray
    step: int

    def holding(self, max_gap: float) -> bool:
        """The finger gap says a cube is between the fingers (neither fully closed nor open)."""
        gap = float(self.proprio[4]) * max_gap
        return abs(gap - spec.CUBE_SIZE) <= HOLD_MARGIN


class CubeTracker:
    """Track the red and green cubes by colour, mainly in the bottom camera (as the paper's pipeline).

    ``update(bottom_rgb, top_rgb, proprio)`` returns a :class:`TrackState`; ``top_rgb`` may be None
    when only the bottom camera was recorded (stacking decisions then use the bottom view alone).
    """

    def __init__(
        self, image_size: int = spec.DEFAULT_IMAGE_SIZE, cameras: dict[str, PlaneCamera] | None = None
    ):
        self.image_size = int(image_size)
        self.cameras = cameras or {c: PlaneCamera.for_cell(c, self.image_size) for c in ("bottom", "top")}
        self.step = 0
        self.has_top = False
        bottom = self.cameras["bottom"]
        self._face_area = {
            "bottom": (spec.CUBE_SIZE * bottom.pixels_per_metre(0.0)) ** 2,
            "top": (spec.CUBE_SIZE * self.cameras["top"].pixels_per_metre(spec.CUBE_SIZE)) ** 2,
        }

    def reset(self) -> None:
        self.step = 0

    def _check(self, name: str, img) -> None:
        if img is None:
            return
        shape = np.shape(img)
        if shape != (self.image_size, self.image_size, 3):
            raise DataError(f"{name} has shape {shape}; expected ({self.image_size}, {self.image_size}, 3)")

    def update(self, bottom_rgb, top_rgb=None, proprio=None) -> TrackState:
        self.has_top = top_rgb is not None
        self._check("bottom_rgb", bottom_rgb)
        self._check("top_rgb", top_rgb)
        proprio = (
            np.zeros(spec.PROPRIO_DIM, np.float32) if proprio is None else np.asarray(proprio, np.float32)
        )
        cubes = {}
        for colour in COLOURS:
            view = CubeView()
            view.bottom = find_blob(colour_mask(bottom_rgb, colour, "bottom"), self._face_area["bottom"])
            if view.bottom is not None:
                view.plate_xy = self.cameras["bottom"].to_plane(view.bottom.centroid, 0.0)[0, :2]
            if top_rgb is not None:
                view.top = find_blob(colour_mask(top_rgb, colour, "top"), self._face_area["top"])
            cubes[colour] = view
        state = TrackState(cubes=cubes, proprio=proprio, step=self.step)
        self.step += 1
        return state

    def bottom_xy_at(self, blob: Blob, z: float) -> np.ndarray:
        """Where a cube whose bottom face is at height ``z`` is, from its bottom-camera blob."""
        return self.cameras["bottom"].to_plane(blob.centroid, z)[0, :2]

    def top_xy_at(self, blob: Blob, z: float) -> np.ndarray:
        """Where a cube whose visible top face is at height ``z`` is, from its top-camera blob."""
        return self.cameras["top"].to_plane(blob.centroid, z)[0, :2]


@dataclass
class _Latch:
    need: int = spec.SETTLE_STEPS
    streak: int = 0
    on: bool = False

    def update(self, now: bool) -> bool:
        self.streak = self.streak + 1 if now else 0
        self.on = self.on or self.streak >= self.need
        return self.on


@dataclass
class SuccessDetector:
    """Stage flags from the cameras and proprioception, latched like the simulator's (SETTLE_STEPS).

    - grasped: the finger gap says a cube is held, the gripper is lifted, and the cube's bottom-camera
      blob (mapped to the held cube's height) lies within GRASP_TOLERANCE of the fingertip centre.
    - placed (stack_extended): the red cube rests on the plate within PLACE_TOLERANCE of the centre and
      the gripper is not holding it (after a grasp).
    - stacked: the gripper has let go, red rests on the plate, green is mostly hidden from the bottom
      camera (red is under it) and, where the top camera sees green, its top face lies within
      STACK_TOLERANCE of red.
    ``label()`` also returns the cubes' start positions measured on the first frame.
    """

    task: str = "stack_two_layer"
    subtask: str = "full"
    image_size: int = spec.DEFAULT_IMAGE_SIZE
    max_gap: float = CellConfig.gripper_max_gap  # m: the cell's open finger gap (proprio opening * this)
    tracker: CubeTracker | None = None
    history: list = field(default_factory=list)

    def __post_init__(self):
        if self.task not in ("stack_two_layer", "stack_extended"):
            raise ConfigError(f"unknown task {self.task!r}; choices: stack_extended, stack_two_layer")
        if self.subtask not in ("full", "grasp", "stack"):
            raise ConfigError(f"unknown subtask {self.subtask!r}; choices: full, grasp, stack")
        self.tracker = self.tracker or CubeTracker(self.image_size)
        self.reset()

    def reset(self) -> None:
        self.tracker.reset()
        self._latches = {
            "grasped": _Latch(),
            "placed": _Latch(need=SETTLED_FRAMES),
            "stacked": _Latch(need=SETTLED_FRAMES),
        }
        self._starts: dict[str, np.ndarray | None] = {"red": None, "green": None}
        self._last_plate = {"red": None, "green": None}
        self.history = []

    @property
    def grasp_colour(self) -> str:
        return "red" if self.task == "stack_extended" else "green"

    def grasped_now(self, st: TrackState) -> bool:
        """Whether this frame shows the grasp cube held: fingers closed on a cube, lifted at least
        ``LIFT_MIN`` above the plate, its bottom-camera centre within ``GRASP_TOLERANCE`` of the fingertips.
        One frame's verdict, not latched (:meth:`update` latches it)."""
        p = st.proprio
        view = st.cubes[self.grasp_colour]
        if not st.holding(self.max_gap) or p[2] < spec.CUBE_REST_Z + spec.LIFT_MIN or view.bottom is None:
            return False
        # The held cube's centre sits at about the fingertip height, so its bottom face is half a cube lower.
        xy = self.tracker.bottom_xy_at(view.bottom, float(p[2]) - spec.CUBE_SIZE / 2)
        dx, dy = np.abs(xy - p[:2])
        return bool(dx <= spec.GRASP_TOLERANCE[0] and dy <= spec.GRASP_TOLERANCE[1])

    def _released(self, st: TrackState) -> bool:
        gap = float(st.proprio[4]) * self.max_gap
        return gap > spec.CUBE_SIZE + HOLD_MARGIN

    def _red_on_plate(self, st: TrackState) -> np.ndarray | None:
        red = st.cubes["red"]
        if red.bottom is None or red.bottom.fraction < 0.7:
            return None
        return red.plate_xy

    def placed_now(self, st: TrackState) -> bool:
        """Whether this frame shows red released on the plate within ``PLACE_TOLERANCE`` of ``CENTRE``
        (the extended task's placing stage). One frame's verdict, not latched."""
        red = self._red_on_plate(st)
        if red is None or not self._released(st):
            return False
        dx, dy = np.abs(red - np.asarray(spec.CENTRE))
        return bool(dx <= spec.PLACE_TOLERANCE[0] and dy <= spec.PLACE_TOLERANCE[1])

    def stacked_now(self, st: TrackState) -> bool:
        """Whether this frame shows green released on top of red: with a top camera, green's top face
        within ``STACK_TOLERANCE`` of red; with the bottom camera only, green hidden behind red or touching
        it. One frame's verdict, not latched."""
        red = self._red_on_plate(st)
        if red is None or not self._released(st):
            return False
        green = st.cubes["green"]
        if green.bottom is not None and green.bottom.fraction >= STACKED_HIDDEN:
            return False  # green lies on the plate in full view: not on red
        if not self.tracker.has_top:
            # Bottom camera only: a green hidden behind red, or showing only a sliver that touches red.
            if green.bottom is None:
                return True
            return bool(np.linalg.norm(green.plate_xy - red) < spec.CUBE_SIZE)
        if green.top is None or green.top.fraction < TOP_VISIBLE_MIN:
            return False  # the gripper hides green from the top camera: decide once it has moved away
        # Green's top face sits one cube above red's top (z = 2 * CUBE_SIZE); the oblique view's blob
        # also covers the front face, so its centroid lies TOP_CENTROID_DROP lower.
        xy = self.tracker.top_xy_at(green.top, 2 * spec.CUBE_SIZE - TOP_CENTROID_DROP)
        dx, dy = np.abs(xy - red)
        return bool(dx <= spec.STACK_TOLERANCE[0] and dy <= spec.STACK_TOLERANCE[1])

    def frame_decisions(self, st: TrackState) -> dict[str, bool]:
        """This frame's own (unlatched) decisions, for services that keep their own history."""
        return {
            "grasped": bool(self.grasped_now(st)),
            "placed": bool(self.placed_now(st)),
            "stacked": bool(self.stacked_now(st)),
        }

    def update(self, bottom_rgb, top_rgb=None, proprio=None) -> dict[str, bool]:
        """Feed one frame; returns the latched flags and ``success`` so far."""
        st = self.tracker.update(bottom_rgb, top_rgb, proprio)
        if st.step == 0:
            for c in COLOURS:
                v = st.cubes[c]
                self._starts[c] = None if v.plate_xy is None else np.array([*v.plate_xy, spec.CUBE_REST_Z])
        else:
            L = self._latches
            L["grasped"].update(self.grasped_now(st))
            if self.task == "stack_extended":
                L["placed"].update(L["grasped"].on and self.placed_now(st))
                L["stacked"].update(L["placed"].on and self.placed_now(st) and self.stacked_now(st))
            else:
                L["stacked"].update(self.stacked_now(st))
        flags = self.flags()
        self.history.append(flags)
        return flags

    def flags(self) -> dict[str, bool]:
        f = {k: v.on for k, v in self._latches.items()}
        if self.task == "stack_extended":
            f["success"] = f["placed"] and f["stacked"]
        elif self.subtask == "grasp":
            f["success"] = f["grasped"]
        else:
            f["success"] = f["stacked"]
        return f

    def label(self) -> dict:
        """The episode's label so far: flags, ``success`` and the measured ``green_start``/``red_start``."""
        out = dict(self.flags())
        out["green_start"] = self._starts["green"]
        out["red_start"] = self._starts["red"]
        return out

    def label_episode(self, bottom_frames, top_frames=None, proprio=None) -> dict:
        """Run over a whole recorded episode (arrays (n, H, W, 3), (n, H, W, 3) or None, (n, 5))."""
        self.reset()
        n = len(bottom_frames)
        if proprio is not None and len(proprio) != n:
            raise DataError(f"proprio has {len(proprio)} rows for {n} bottom frames")
        for i in range(n):
            self.update(
                bottom_frames[i],
                None if top_frames is None else top_frames[i],
                None if proprio is None else proprio[i],
            )
        return self.label()
