"""The world is made of planar textured rectangles ("quads"), grouped into rigid bodies.

A :class:`Quad` is the rectangle ``origin + s * edge_u + t * edge_v`` for ``s, t`` in ``[0, 1]``
(metres, in its body's frame). It is visible from the side its normal ``edge_u x edge_v`` points
to. Its texture is the rectangle ``tex_rect = (u0, v0, u1, v1)`` of a :class:`TexturePyramid`,
in level-0 continuous texel coordinates (texel edges at integers): ``s = 0`` at ``u0``,
``s = 1`` at ``u1``, ``t = 0`` at ``v0``, ``t = 1`` at ``v1``.

Large faces are cut into tiles (:func:`face`) so that the renderer can pick a texture pyramid
level per tile: a floor seen at a grazing angle is sharp near the camera and not aliased far away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bench.scenes.textures import TexturePyramid, make_texture

Vec3 = NDArray[np.float64]

STATIC_ID = 0
"""Object id of everything that never moves (the room, static boxes, the book)."""


@dataclass(frozen=True)
class Quad:
    """One textured planar rectangle; see the module docstring for the conventions."""

    origin: Vec3
    edge_u: Vec3
    edge_v: Vec3
    texture: TexturePyramid
    tex_rect: tuple[float, float, float, float]
    gain: float = 1.0

    @property
    def normal(self) -> Vec3:
        """Unit normal, pointing to the visible side."""
        n = np.cross(self.edge_u, self.edge_v)
        return np.asarray(n / np.linalg.norm(n), dtype=np.float64)

    def corners(self) -> NDArray[np.float64]:
        """``(4, 3)`` corners in the body frame, in order ``s,t = 00, 10, 11, 01``."""
        o, u, v = self.origin, self.edge_u, self.edge_v
        return np.stack([o, o + u, o + u + v, o + v])

    def point(self, s: float, t: float) -> Vec3:
        """The point at face coordinates ``(s, t)`` (body frame, metres)."""
        return np.asarray(self.origin + s * self.edge_u + t * self.edge_v, dtype=np.float64)


@dataclass(frozen=True)
class Body:
    """A rigid set of quads. ``object_id`` 0 is static background; others are dynamic objects."""

    name: str
    quads: tuple[Quad, ...]
    object_id: int = STATIC_ID


def face(
    origin: Vec3,
    edge_u: Vec3,
    edge_v: Vec3,
    texture: TexturePyramid,
    *,
    tile_m: float = 0.6,
    gain: float = 1.0,
) -> list[Quad]:
    """A face covering its whole ``texture``, cut into tiles of at most ``tile_m`` metres."""
    o = np.asarray(origin, dtype=np.float64)
    u = np.asarray(edge_u, dtype=np.float64)
    v = np.asarray(edge_v, dtype=np.float64)
    nu = max(1, math.ceil(float(np.linalg.norm(u)) / tile_m))
    nv = max(1, math.ceil(float(np.linalg.norm(v)) / tile_m))
    th, tw = texture.shape
    quads = []
    for j in range(nv):
        for i in range(nu):
            quads.append(
                Quad(
                    origin=o + (i / nu) * u + (j / nv) * v,
                    edge_u=u / nu,
                    edge_v=v / nv,
                    texture=texture,
                    tex_rect=(tw * i / nu, th * j / nv, tw * (i + 1) / nu, th * (j + 1) / nv),
                    gain=gain,
                )
            )
    return quads


def box(
    center: Vec3,
    size: Vec3,
    kind: str,
    texels_per_m: float,
    rng: np.random.Generator,
    *,
    inward: bool = False,
    skip: tuple[str, ...] = (),
    gain: float = 1.0,
) -> list[Quad]:
    """The six faces of an axis-aligned box (body frame), each with its own texture.

    ``size`` is ``(sx, sy, sz)`` metres. Faces are named by the axis they face: ``+x -x +y -y +z
    -z``; ``skip`` leaves some out. ``inward`` turns the normals inside (a room seen from within).
    """
    c = np.asarray(center, dtype=np.float64)
    half = 0.5 * np.asarray(size, dtype=np.float64)
    ex, ey, ez = np.eye(3)
    quads: list[Quad] = []
    # For each face: its outward axis, and two edges whose cross product is that axis; on the
    # vertical faces the second edge is +y (down), so textures stand upright.
    spec = {
        "+x": (ex, -ez, ey),
        "-x": (-ex, ez, ey),
        "+y": (ey, ez, ex),
        "-y": (-ey, ex, ez),
        "+z": (ez, ex, ey),
        "-z": (-ez, -ex, ey),
    }
    for name, (axis, a, b) in spec.items():
        if name in skip:
            continue
        if inward:
            a = -a
        # Corner at the face centre minus half of each edge.
        ua, ub = a * (2 * half), b * (2 * half)
        o = c + axis * half - 0.5 * ua - 0.5 * ub
        width_m, height_m = float(np.linalg.norm(ua)), float(np.linalg.norm(ub))
        tex = make_texture(kind, width_m, height_m, texels_per_m, rng)
        quads.extend(face(o, ua, ub, tex, gain=gain))
    return quads


def transform_quads(quads: list[Quad], R: NDArray[np.float64], t: Vec3) -> list[Quad]:
    """The quads moved by the rigid transform ``x -> R x + t`` (to place a part in a body)."""
    return [
        Quad(
            origin=R @ q.origin + t,
            edge_u=R @ q.edge_u,
            edge_v=R @ q.edge_v,
            texture=q.texture,
            tex_rect=q.tex_rect,
            gain=q.gain,
        )
        for q in quads
    ]
