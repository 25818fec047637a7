"""Smooth rigid motions of the camera and of the objects, as functions of time.

All poses are 4x4 ``T_room_x`` (x's frame -> the room frame), float64. The room frame has
OpenCV-like axes like the cameras: x right, y down (gravity is +y), z forward. Cameras use
OpenCV axes (x right, y down, z along the optical axis).

Every motion is a pure function of time ``t_s`` (seconds from the first frame), so a frame can
be rendered on its own and the same ``t_s`` always gives the same pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from edge.transforms import invert_T, make_T, so3_exp

Matrix = NDArray[np.float64]
Vec3 = NDArray[np.float64]

RAMP_S = 0.6
"""Time over which a still object accelerates to its full motion (smoothstep speed ramp)."""


class Motion(Protocol):
    """A rigid motion: ``pose(t_s)`` is ``T_room_body``; ``moving(t_s)`` its world velocity != 0."""

    def pose(self, t_s: float) -> Matrix: ...

    def moving(self, t_s: float) -> bool: ...


def so3_log(R: Matrix) -> Vec3:
    """Rotation vector of a rotation matrix (inverse of :func:`so3_exp`, angle below pi)."""
    cos_theta = min(1.0, max(-1.0, (float(np.trace(R)) - 1.0) / 2.0))
    theta = math.acos(cos_theta)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-9:
        return 0.5 * w
    return np.asarray(theta / (2.0 * math.sin(theta)) * w, dtype=np.float64)


def interpolate_pose(T0: Matrix, T1: Matrix, s: float) -> Matrix:
    """The pose a fraction ``s`` of the way from ``T0`` to ``T1`` (slerp + linear translation)."""
    R = T0[:3, :3] @ so3_exp(s * so3_log(T0[:3, :3].T @ T1[:3, :3]))
    return make_T(R, (1.0 - s) * T0[:3, 3] + s * T1[:3, 3])


def smoothstep(x: float) -> float:
    """0 below 0, 1 above 1, ``3x^2 - 2x^3`` between (zero slope at both ends)."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


def ramp_phase(tau_s: float, ramp_s: float = RAMP_S) -> float:
    """Integral of a smoothstep speed ramp: 0 for ``tau <= 0``, then ``tau - ramp/2`` after it.

    Feeding a motion law with this "phase" instead of time gives zero velocity and finite
    acceleration at the start: the object is taken up smoothly, as by a hand.
    """
    if tau_s <= 0.0:
        return 0.0
    x = tau_s / ramp_s
    if x < 1.0:
        return ramp_s * (x**3 - 0.5 * x**4)
    return 0.5 * ramp_s + (tau_s - ramp_s)


def look_at(position: Vec3, target: Vec3, up: Vec3 | None = None) -> Matrix:
    """``T_room_cam`` of a camera at ``position`` looking at ``target``, its x axis level.

    ``up`` is the room's up direction (default ``-y``, gravity being ``+y``).
    """
    up_dir = np.array([0.0, -1.0, 0.0]) if up is None else np.asarray(up, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - position
    z /= np.linalg.norm(z)
    x = np.cross(-up_dir, z)  # camera y (down) x camera z (forward) = camera x (right)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.column_stack([x, y, z]), position)


@dataclass(frozen=True)
class StillMotion:
    """A body that never moves."""

    T_room_body: Matrix

    def pose(self, t_s: float) -> Matrix:
        return self.T_room_body.copy()

    def moving(self, t_s: float) -> bool:
        return False


@dataclass(frozen=True)
class HandheldPath:
    """A hand-held camera: sinusoidal sway around ``center`` while looking near ``target``.

    Position ``center + amp * sin(2 pi f t + phase)`` per axis (metres, Hz, rad), look-at
    target ``target + target_amp * sin(2 pi target_f t + target_phase)``, plus a slow roll
    ``roll_amp * sin(2 pi roll_f t)`` (rad) about the optical axis.
    """

    center: Vec3
    amp: Vec3
    freq: Vec3
    phase: Vec3
    target: Vec3
    target_amp: Vec3 = field(default_factory=lambda: np.zeros(3))
    target_freq: Vec3 = field(default_factory=lambda: np.full(3, 0.1))
    target_phase: Vec3 = field(default_factory=lambda: np.zeros(3))
    roll_amp: float = 0.0
    roll_freq: float = 0.1

    def pose(self, t_s: float) -> Matrix:
        p = self.center + self.amp * np.sin(2 * np.pi * self.freq * t_s + self.phase)
        q = self.target + self.target_amp * np.sin(
            2 * np.pi * self.target_freq * t_s + self.target_phase
        )
        T = look_at(p, q)
        roll = self.roll_amp * math.sin(2 * math.pi * self.roll_freq * t_s)
        T[:3, :3] = T[:3, :3] @ so3_exp(np.array([0.0, 0.0, roll]))
        return T

    def moving(self, t_s: float) -> bool:
        return bool(np.any(self.amp != 0))


@dataclass(frozen=True)
class TakenUpMotion:
    """An object still at ``rest`` until ``moves_from_s``, then moved smoothly, as by a hand.

    With the ramped phase ``p`` (:func:`ramp_phase`) the offset in the room frame is
    ``amp * sin(2 pi freq p)`` per axis, except that y (down) follows ``-lift * (1 - cos)``
    (the object is lifted, never pushed through its support), and the body turns by
    ``yaw_amp * sin(2 pi yaw_freq p)`` about the room's vertical axis and
    ``pitch_amp * sin(...)`` about its own x axis.
    """

    rest: Matrix
    moves_from_s: float
    amp: Vec3
    freq: Vec3
    lift_m: float = 0.03
    yaw_amp: float = 0.3
    yaw_freq: float = 0.2
    pitch_amp: float = 0.1

    def pose(self, t_s: float) -> Matrix:
        p = ramp_phase(t_s - self.moves_from_s)
        if p == 0.0:
            return self.rest.copy()
        off = self.amp * np.sin(2 * np.pi * self.freq * p)
        off[1] = -self.lift_m * (1.0 - math.cos(2 * math.pi * self.freq[1] * p))
        yaw = self.yaw_amp * math.sin(2 * math.pi * self.yaw_freq * p)
        pitch = self.pitch_amp * math.sin(2 * math.pi * 0.7 * self.yaw_freq * p)
        R_yaw = so3_exp(np.array([0.0, yaw, 0.0]))
        R = R_yaw @ self.rest[:3, :3] @ so3_exp(np.array([pitch, 0.0, 0.0]))
        return make_T(R, self.rest[:3, 3] + off)

    def moving(self, t_s: float) -> bool:
        return t_s > self.moves_from_s


@dataclass(frozen=True)
class CarriedMotion:
    """An object still at ``rest`` that is taken up by the camera from ``moves_from_s`` on.

    After a :data:`RAMP_S` blend it moves rigidly with the camera, keeping the pose relative to
    the camera it had at ``moves_from_s`` (the "very hard" case: it looks static to the camera).
    """

    rest: Matrix
    camera: Motion
    moves_from_s: float

    def pose(self, t_s: float) -> Matrix:
        if t_s <= self.moves_from_s:
            return self.rest.copy()
        T_cam_obj = invert_T(self.camera.pose(self.moves_from_s)) @ self.rest
        carried = self.camera.pose(t_s) @ T_cam_obj
        s = smoothstep((t_s - self.moves_from_s) / RAMP_S)
        return interpolate_pose(self.rest, carried, s)

    def moving(self, t_s: float) -> bool:
        return t_s > self.moves_from_s

    def rigid_with_camera(self, t_s: float) -> bool:
        """True once the blend is over and the object is fixed relative to the camera."""
        return t_s >= self.moves_from_s + RAMP_S
