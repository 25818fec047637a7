"""A z-buffered quad rasteriser for rectified stereo pairs.

For each quad: move it into the camera, cull it if it faces away, clip it against the near plane
(``z > NEAR_M``) and a guard band around the image, project it, rasterise its polygon on its
bounding box (``cv2.fillConvexPoly``), compute its inverse depth there (an affine function of the
pixel coordinates, since the quad is planar), texture it with ``cv2.warpPerspective`` of the
plane's texel -> pixel homography from the pyramid level that matches its on-screen density, and
keep the pixels nearer than what is already drawn. The right camera is the left one moved by the
baseline along its x axis (rectified, no distortion), so a point at depth ``z`` has disparity
``fx * baseline / z``.

Pixel convention: integer pixel coordinates are pixel centres (OpenCV), ``K`` as given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from bench.scenes.shapes import Body, Quad
from edge.transforms import invert_T
from edge.types import RectifiedCamera

Matrix = NDArray[np.float64]

NEAR_M = 0.05
"""Near clipping plane, metres."""

GUARD_PX = 64.0
"""Polygons are clipped to the image grown by this margin, so projected coordinates stay small."""

AMBIENT = 0.55
"""Share of the light that does not depend on the face orientation (the rest is Lambertian)."""

_SUBPIXEL_BITS = 4


@dataclass
class View:
    """What one camera sees, before noise.

    ``image``: ``(h, w)`` float32 grey levels (0-255); ``inv_depth``: ``(h, w)`` float32, 1/z in
    1/m, 0 where nothing was drawn; ``object_id``: ``(h, w)`` uint8, the id of the visible body.
    """

    image: NDArray[np.float32]
    inv_depth: NDArray[np.float32]
    object_id: NDArray[np.uint8]


def _clip_polygon(poly: NDArray[np.float64], planes: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sutherland-Hodgman: keep the part of a convex ``(n, 3)`` polygon with ``a.x + d >= 0``.

    ``planes`` is ``(k, 4)`` rows ``(a, d)``. Returns ``(m, 3)``, ``m`` may be 0.
    """
    pts = poly
    for plane in planes:
        if len(pts) == 0:
            break
        dist = pts @ plane[:3] + plane[3]
        out = []
        for i in range(len(pts)):
            j = (i + 1) % len(pts)
            if dist[i] >= 0:
                out.append(pts[i])
            if (dist[i] >= 0) != (dist[j] >= 0):
                f = dist[i] / (dist[i] - dist[j])
                out.append(pts[i] + f * (pts[j] - pts[i]))
        pts = np.array(out, dtype=np.float64).reshape(-1, 3)
    return pts


class ViewRenderer:
    """Renders bodies into one pinhole camera (``width x height``, ``K`` of ``camera``)."""

    def __init__(self, camera: RectifiedCamera) -> None:
        self.camera = camera
        self.K = camera.K
        w, h, fx, cx = camera.width, camera.height, camera.fx, camera.cx
        fy, cy = camera.fy, camera.cy
        g = GUARD_PX
        self._planes = np.array(
            [
                [0.0, 0.0, 1.0, -NEAR_M],
                [fx, 0.0, cx + g, 0.0],  # u >= -g
                [-fx, 0.0, w - 1 + g - cx, 0.0],  # u <= w - 1 + g
                [0.0, fy, cy + g, 0.0],  # v >= -g
                [0.0, -fy, h - 1 + g - cy, 0.0],  # v <= h - 1 + g
            ]
        )

    def render(
        self, placed: Sequence[tuple[Body, Matrix]], light_cam: NDArray[np.float64]
    ) -> View:
        """Draw every ``(body, T_cam_body)``; ``light_cam`` is the unit direction light travels."""
        h, w = self.camera.height, self.camera.width
        view = View(
            image=np.zeros((h, w), np.float32),
            inv_depth=np.zeros((h, w), np.float32),
            object_id=np.zeros((h, w), np.uint8),
        )
        for body, T_cam_body in placed:
            R, t = T_cam_body[:3, :3], T_cam_body[:3, 3]
            for quad in body.quads:
                self._draw(quad, R=R, t=t, object_id=body.object_id, light_cam=light_cam,
                           view=view)
        return view

    def _draw(
        self,
        q: Quad,
        *,
        R: Matrix,
        t: NDArray[np.float64],
        object_id: int,
        light_cam: NDArray[np.float64],
        view: View,
    ) -> None:
        n_c = R @ q.normal
        o_c = R @ q.origin + t
        plane_d = float(n_c @ o_c)  # n_c . X = plane_d on the plane; < 0 when facing the camera
        if plane_d >= -1e-9:
            return
        poly = _clip_polygon(q.corners() @ R.T + t, self._planes)
        if len(poly) < 3:
            return
        cam = self.camera
        uv = (poly[:, :2] / poly[:, 2:3]) * (cam.fx, cam.fy) + (cam.cx, cam.cy)
        x0 = max(0, math.floor(float(uv[:, 0].min())))
        y0 = max(0, math.floor(float(uv[:, 1].min())))
        x1 = min(cam.width - 1, math.ceil(float(uv[:, 0].max())))
        y1 = min(cam.height - 1, math.ceil(float(uv[:, 1].max())))
        if x1 < x0 or y1 < y0:
            return
        rw, rh = x1 - x0 + 1, y1 - y0 + 1
        mask = np.zeros((rh, rw), np.uint8)
        pts = np.round((uv - (x0, y0)) * (1 << _SUBPIXEL_BITS)).astype(np.int32)
        cv2.fillConvexPoly(mask, pts, 1, lineType=cv2.LINE_8, shift=_SUBPIXEL_BITS)
        # Inverse depth: 1/z = n_c . K^-1 [x, y, 1] / plane_d, affine in (x, y).
        a = n_c[0] / (cam.fx * plane_d)
        b = n_c[1] / (cam.fy * plane_d)
        c = (n_c[2] - n_c[0] * cam.cx / cam.fx - n_c[1] * cam.cy / cam.fy) / plane_d
        xs = np.arange(x0, x1 + 1, dtype=np.float64) * a
        ys = np.arange(y0, y1 + 1, dtype=np.float64) * b + c
        inv_z = (ys[:, None] + xs[None, :]).astype(np.float32)
        z_roi = view.inv_depth[y0 : y1 + 1, x0 : x1 + 1]
        keep = (mask != 0) & (inv_z > z_roi)
        if not keep.any():
            return
        texels = self._texture_roi(q, R, t, uv, (x0, y0, rw, rh))
        shade = q.gain * (AMBIENT + (1.0 - AMBIENT) * max(0.0, -float(n_c @ light_cam)))
        np.copyto(view.image[y0 : y1 + 1, x0 : x1 + 1], texels * np.float32(shade), where=keep)
        np.copyto(z_roi, inv_z, where=keep)
        np.copyto(view.object_id[y0 : y1 + 1, x0 : x1 + 1], np.uint8(object_id), where=keep)

    def _texture_roi(
        self,
        q: Quad,
        R: Matrix,
        t: NDArray[np.float64],
        uv: NDArray[np.float64],
        roi: tuple[int, int, int, int],
    ) -> NDArray[np.float32]:
        """The quad's texture warped onto the ROI ``(x0, y0, w, h)``, float32 grey levels."""
        x0, y0, rw, rh = roi
        u0, v0, u1, v1 = q.tex_rect
        du, dv = u1 - u0, v1 - v0
        # Face coordinates (s, t, 1) -> camera point -> pixel.
        M = np.column_stack([R @ q.edge_u, R @ q.edge_v, R @ q.origin + t])
        H_face = self.K @ M
        # Level-0 continuous texel coordinates -> face coordinates.
        A0 = np.array([[1.0 / du, 0.0, -u0 / du], [0.0, 1.0 / dv, -v0 / dv], [0.0, 0.0, 1.0]])
        level = self._pick_level(H_face @ A0, uv, len(q.texture.levels))
        # Level-L texel index x_L has its centre at level-0 continuous x_L * 2**L + 0.5.
        s = float(1 << level)
        A_L = np.array([[s, 0.0, 0.5], [0.0, s, 0.5], [0.0, 0.0, 1.0]])
        T_roi = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        H = T_roi @ H_face @ A0 @ A_L
        warped = cv2.warpPerspective(
            q.texture.levels[level],
            H,
            (rw, rh),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT_101,
        )
        return warped.astype(np.float32)

    @staticmethod
    def _pick_level(H_tex_img: Matrix, uv: NDArray[np.float64], n_levels: int) -> int:
        """Pyramid level whose texels are about one pixel at the polygon's centroid."""
        G = np.linalg.inv(H_tex_img)
        p = uv.mean(axis=0)
        pts = np.array([[p[0], p[1], 1.0], [p[0] + 1, p[1], 1.0], [p[0], p[1] + 1, 1.0]])
        m = pts @ G.T
        tex = m[:, :2] / m[:, 2:3]
        jac = np.column_stack([tex[1] - tex[0], tex[2] - tex[0]])
        texels_per_px = math.sqrt(abs(float(np.linalg.det(jac))))
        if texels_per_px <= 0 or not math.isfinite(texels_per_px):
            return 0
        level = math.floor(math.log2(texels_per_px) + 0.5)
        return min(max(level, 0), n_levels - 1)


class StereoRenderer:
    """Renders the left and right views of a rectified stereo camera."""

    def __init__(self, camera: RectifiedCamera) -> None:
        self.camera = camera
        self._view = ViewRenderer(camera)
        self.T_right_left = np.eye(4)
        self.T_right_left[0, 3] = -camera.baseline_m

    def render(
        self,
        bodies: Sequence[tuple[Body, Matrix]],
        T_world_cam: Matrix,
        light_world: NDArray[np.float64],
    ) -> tuple[View, View]:
        """Left and right views of ``(body, T_world_body)`` from the left pose ``T_world_cam``."""
        T_cam_world = invert_T(T_world_cam)
        light_cam = T_cam_world[:3, :3] @ light_world
        left = [(b, T_cam_world @ T) for b, T in bodies]
        right = [(b, self.T_right_left @ T) for b, T in left]
        return self._view.render(left, light_cam), self._view.render(right, light_cam)


def to_uint8(
    image: NDArray[np.float32],
    noise_sigma: float,
    rng: np.random.Generator,
    psf_sigma: float = 0.0,
) -> NDArray[np.uint8]:
    """The sensor: Gaussian optical blur (``psf_sigma`` px), Gaussian noise (``noise_sigma`` grey
    levels), rounding and clipping to ``uint8``."""
    out: NDArray[np.float32] = image
    if psf_sigma > 0:
        out = np.asarray(
            cv2.GaussianBlur(out, (0, 0), psf_sigma, borderType=cv2.BORDER_REFLECT_101),
            dtype=np.float32,
        )
    if noise_sigma > 0:
        out = out + rng.standard_normal(image.shape, dtype=np.float32) * np.float32(noise_sigma)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
