"""The paper's scene categories, camera presets, and the scene a name and a seed stand for.

Names are ``<category>_<object>``: ``static_book``, and ``easy_``, ``hard_``, ``veryhard_``,
``staticcam_`` followed by ``dragon``, ``dromedary``, ``car`` or ``robot`` (held out: in no
committed sample).

* ``static``: a static book close to the camera, the camera moves (ground-truth mask all zero);
* ``easy``: the object moves but covers a small part of the image;
* ``hard``: the object is close, covers most of the image and its features, and moves
  (consensus inversion: a SLAM without masks follows the object);
* ``veryhard``: the object is taken up by the camera and moves rigidly with it, very close;
* ``staticcam``: the camera never moves; a close object starts moving.

Every dynamic object is still for the first ``still_fraction`` of the sequence (so that a SLAM
maps it) and moves after. The room frame has y down (see :mod:`bench.scenes.geometry`); the
recording's world frame is the left camera at the first frame.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from bench.scenes import objects
from bench.scenes.geometry import (
    CarriedMotion,
    HandheldPath,
    Motion,
    StillMotion,
    TakenUpMotion,
)
from bench.scenes.shapes import Body
from edge.errors import InputError
from edge.transforms import make_T, so3_exp
from edge.types import RectifiedCamera

Matrix = NDArray[np.float64]

CATEGORIES = ("static", "easy", "hard", "veryhard", "staticcam")
DYNAMIC_OBJECTS = ("dragon", "dromedary", "car")
#: Objects of no committed sample (so no shipped model learnt them): rendered on demand to check
#: the trainer and the runtime on an object they were not developed on.
HELD_OUT_OBJECTS = ("robot",)
SCENE_NAMES: tuple[str, ...] = (
    "static_book",
    *(f"{c}_{o}" for c in CATEGORIES[1:] for o in (*DYNAMIC_OBJECTS, *HELD_OUT_OBJECTS)),
)


@dataclass(frozen=True)
class Preset:
    """Image size and pinhole intrinsics of a rectified camera (pixel centres at integers)."""

    width: int
    height: int
    fx: float
    note: str

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0


PRESETS: dict[str, Preset] = {
    # MYNT EYE D1000-50: f = 3.9 mm, 3.75 um pixels -> 1040 px at 1280x720 (one half of 2560x720).
    "1280x720": Preset(1280, 720, 1040.0, "MYNT EYE D1000-50 half-frame (f 3.9 mm / 3.75 um)"),
    "752x480": Preset(752, 480, 458.0, "EuRoC-like (MT9V034, fx about 458)"),
    "640x360": Preset(640, 360, 520.0, "D1000-50 half-frame scaled by 1/2"),
}


@dataclass(frozen=True)
class SceneParams:
    """Everything a rendered sequence depends on (what ``samples.yaml`` stores per sample)."""

    name: str
    preset: str = "752x480"
    frames: int = 160
    rate_hz: float = 20.0
    seed: int = 0
    baseline_m: float = 0.12
    fx: float | None = None
    noise_sigma: float = 1.5
    psf_sigma: float = 0.8
    still_fraction: float = 0.35

    def check(self) -> None:
        """Raise :class:`InputError` (naming the option) for an unusable parameter."""
        if self.name not in SCENE_NAMES:
            raise InputError(None, f"unknown scene {self.name!r}; known: {', '.join(SCENE_NAMES)}")
        if self.preset not in PRESETS:
            raise InputError(None, f"unknown --preset {self.preset!r}; known: {', '.join(PRESETS)}")
        if self.frames < 2:
            raise InputError(None, f"--frames must be at least 2, got {self.frames}")
        if not 0 < self.rate_hz <= 1000:
            raise InputError(None, f"--rate must be in (0, 1000] Hz, got {self.rate_hz}")
        if not 0 < self.baseline_m <= 2:
            raise InputError(None, f"--baseline must be in (0, 2] m, got {self.baseline_m}")
        if self.fx is not None and not 10 <= self.fx <= 10000:
            raise InputError(None, f"--fx must be in [10, 10000] px, got {self.fx}")
        if not 0 <= self.noise_sigma <= 50:
            raise InputError(None, f"noise sigma must be in [0, 50], got {self.noise_sigma}")
        if not 0 <= self.psf_sigma <= 10:
            raise InputError(None, f"blur sigma must be in [0, 10] px, got {self.psf_sigma}")
        if not 0 < self.still_fraction < 1:
            raise InputError(None, f"still fraction must be in (0, 1), got {self.still_fraction}")
        if not 0 <= self.seed < 2**63:
            raise InputError(None, f"--seed must be a non-negative integer, got {self.seed}")

    @property
    def category(self) -> str:
        return self.name.split("_", 1)[0]

    @property
    def object_name(self) -> str:
        return self.name.split("_", 1)[1]

    def camera(self) -> RectifiedCamera:
        p = PRESETS[self.preset]
        fx = p.fx if self.fx is None else float(self.fx)
        return RectifiedCamera(p.width, p.height, fx, fx, p.cx, p.cy, self.baseline_m)

    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)

    def t_ns(self, index: int) -> int:
        """Timestamp of frame ``index``: ``index * period``, the first frame at 0."""
        return index * self.period_ns()


@dataclass(frozen=True)
class Scene:
    """Bodies with their motions, the camera and its motion: what the renderer needs."""

    params: SceneParams
    camera: RectifiedCamera
    bodies: tuple[tuple[Body, Motion], ...]
    camera_motion: Motion
    dynamic: Motion | None
    moves_from_s: float | None
    light_room: NDArray[np.float64] = field(
        default_factory=lambda: np.array([0.3, 1.0, 0.45]) / np.linalg.norm([0.3, 1.0, 0.45])
    )

    def t_s(self, index: int) -> float:
        return self.params.t_ns(index) * 1e-9

    def T_room_cam(self, index: int) -> Matrix:
        return self.camera_motion.pose(self.t_s(index))

    def placed(self, index: int) -> list[tuple[Body, Matrix]]:
        """Every body with its ``T_room_body`` at frame ``index``."""
        t = self.t_s(index)
        return [(b, m.pose(t)) for b, m in self.bodies]


# Room and furniture (room frame, metres). The floor is at y = 1.1 (camera about 1.1 m high).
_ROOM = ((-2.6, 2.6), (-1.5, 1.1), (-1.5, 3.6))
_TABLE_TOP_Y = 0.25
_FURNITURE = [
    ((1.3, 0.5, 3.25), (1.2, 1.2, 0.6)),  # cabinet against the far wall
    ((-1.5, 0.8, 2.4), (0.6, 0.6, 0.6)),  # crate on the floor
    ((-2.35, -0.2, 1.2), (0.4, 0.05, 1.4)),  # shelf on the left wall
    ((2.3, 0.65, 1.6), (0.5, 0.9, 0.8)),  # chest on the right
]


def _table(x: float, z: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    height = _ROOM[1][1] - _TABLE_TOP_Y
    return ((x, _TABLE_TOP_Y + height / 2, z), (0.9, height, 0.7))


def _rng(params: SceneParams, stream: str) -> np.random.Generator:
    """An independent generator per purpose, so changing one part leaves the others as they are."""
    return np.random.default_rng([params.seed, zlib.crc32(stream.encode()), 2024])


def _object_rest(x: float, z: float, yaw: float) -> Matrix:
    return make_T(so3_exp(np.array([0.0, yaw, 0.0])), np.array([x, _TABLE_TOP_Y, z]))


def build_scene(params: SceneParams) -> Scene:
    """The scene ``params.name`` stands for; the same params always give the same scene."""
    params.check()
    rng_geo = _rng(params, "geometry")
    cat, obj = params.category, params.object_name
    # The object is still up to and including frame k (its last still frame) and moves after.
    k = math.ceil(params.still_fraction * (params.frames - 1))
    moves_from = params.t_ns(k) * 1e-9  # the same float as Scene.t_s(k): exact comparisons
    ph = rng_geo.uniform(0, 2 * np.pi, size=3)
    tph = rng_geo.uniform(0, 2 * np.pi, size=3)

    # Per category: object position on its table, scale, and the camera's sway.
    if cat == "static":
        x, z, scale, yaw = 0.05, 0.75, 1.2, 0.15
        cam_amp, target = np.array([0.25, 0.05, 0.10]), np.array([0.1, 0.1, 2.2])
    elif cat == "easy":
        x, z, scale, yaw = 0.45, 2.3, 1.0, 0.6
        cam_amp, target = np.array([0.25, 0.05, 0.12]), np.array([0.2, 0.1, 2.5])
    elif cat == "hard":
        x, z, scale, yaw = 0.0, 0.5, 1.5, 0.5
        cam_amp, target = np.array([0.15, 0.04, 0.06]), np.array([0.0, 0.1, 1.6])
    elif cat == "veryhard":
        x, z, scale, yaw = 0.0, 0.45, 1.4, 0.45
        cam_amp, target = np.array([0.20, 0.04, 0.08]), np.array([0.0, 0.0, 1.4])
    else:  # staticcam
        x, z, scale, yaw = 0.0, 0.5, 1.5, 0.5
        cam_amp, target = np.zeros(3), np.array([0.0, 0.1, 1.6])
    yaw += float(rng_geo.uniform(-0.1, 0.1))

    freq = np.array([0.16, 0.23, 0.12])
    # The sideways sway passes its centre when the object starts moving, so that a close object
    # is in the middle of the view then (and, in "veryhard", stays there).
    ph[0] = -2 * np.pi * freq[0] * moves_from
    camera_motion: Motion = HandheldPath(
        center=np.zeros(3),
        amp=cam_amp,
        freq=freq,
        phase=ph,
        target=target,
        target_amp=np.array([0.08, 0.04, 0.0]) * (cam_amp[0] > 0),
        target_freq=np.array([0.13, 0.19, 0.1]),
        target_phase=tph,
        roll_amp=0.03 * float(cam_amp[0] > 0),
        roll_freq=0.09,
    )
    if cat == "staticcam":
        camera_motion = StillMotion(camera_motion.pose(0.0))

    rest = _object_rest(x, z, yaw)
    rng_tex = _rng(params, "textures")
    room = objects.room(_ROOM[0], _ROOM[1], _ROOM[2], rng_tex)
    furniture = objects.props([*_FURNITURE, _table(x, z)], rng_tex)
    bodies: list[tuple[Body, Motion]] = [
        (room, StillMotion(np.eye(4))),
        (furniture, StillMotion(np.eye(4))),
    ]
    object_id = objects.STATIC_ID if obj == "book" else objects.DYNAMIC_ID
    body = objects.OBJECT_MAKERS[obj](scale, _rng(params, "object"), object_id)

    dynamic: Motion | None
    if cat == "static":
        dynamic = None
        bodies.append((body, StillMotion(rest)))
    elif cat == "veryhard":
        dynamic = CarriedMotion(rest, camera_motion, moves_from)
    else:
        amp = (0.25, 0.0, 0.12) if cat == "easy" else (0.08, 0.0, 0.06)
        dynamic = TakenUpMotion(
            rest=rest,
            moves_from_s=moves_from,
            amp=np.array(amp),
            freq=np.array([0.22, 0.3, 0.17]) * float(rng_geo.uniform(0.9, 1.1)),
            lift_m=0.04,
            yaw_amp=0.35,
            yaw_freq=0.18,
            pitch_amp=0.12,
        )
    if dynamic is not None:
        bodies.append((body, dynamic))
    return Scene(
        params=params,
        camera=params.camera(),
        bodies=tuple(bodies),
        camera_motion=camera_motion,
        dynamic=dynamic,
        moves_from_s=None if dynamic is None else moves_from,
    )
