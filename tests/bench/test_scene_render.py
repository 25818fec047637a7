"""The renderer against geometry computed independently: ray casting, stereo disparity, clipping."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from bench.scenes.catalog import SceneParams, build_scene
from bench.scenes.objects import DYNAMIC_ID
from bench.scenes.render import NEAR_M, ViewRenderer
from bench.scenes.sequence import SequenceRenderer
from bench.scenes.shapes import Body, Quad
from bench.scenes.textures import TexturePyramid
from edge.transforms import invert_T
from edge.types import RectifiedCamera


def _raycast(
    scene_placed: list[tuple[Body, NDArray[np.float64]]],
    T_cam_room: NDArray[np.float64],
    camera: RectifiedCamera,
    pixels: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Depth and object id of the nearest quad hit by each pixel's ray (brute force)."""
    rays = np.column_stack(
        [(pixels[:, 0] - camera.cx) / camera.fx, (pixels[:, 1] - camera.cy) / camera.fy,
         np.ones(len(pixels))]
    )
    best_z = np.full(len(pixels), np.inf)
    best_id = np.full(len(pixels), -1)
    for body, T_room_body in scene_placed:
        T = T_cam_room @ T_room_body
        R, t = T[:3, :3], T[:3, 3]
        for q in body.quads:
            o, u, v = R @ q.origin + t, R @ q.edge_u, R @ q.edge_v
            n = np.cross(u, v)
            if n @ o >= 0:  # faces away from the camera (the renderer culls those too)
                continue
            denom = rays @ n
            with np.errstate(divide="ignore", invalid="ignore"):
                z = (n @ o) / denom  # ray point = z * ray (ray has unit z)
            p = z[:, None] * rays - o
            # Solve p = s u + t v in the least-squares sense (exact on the plane).
            A = np.column_stack([u, v])
            st = np.linalg.lstsq(A, p.T, rcond=None)[0].T
            hit = (z > NEAR_M) & (st[:, 0] >= 0) & (st[:, 0] <= 1) & (st[:, 1] >= 0) & (
                st[:, 1] <= 1
            )
            closer = hit & (z < best_z)
            best_z[closer] = z[closer]
            best_id[closer] = body.object_id
    return best_z, best_id


@pytest.mark.parametrize("name,index", [("hard_car", 70), ("easy_dromedary", 100)])
def test_depth_and_ids_match_an_independent_ray_caster(name: str, index: int) -> None:
    scene = build_scene(SceneParams(name))
    renderer = SequenceRenderer(scene)
    left, _ = renderer.views(index)
    rng = np.random.default_rng(5)
    px = np.column_stack([rng.integers(0, 752, 400), rng.integers(0, 480, 400)]).astype(float)
    z, ids = _raycast(scene.placed(index), invert_T(scene.T_room_cam(index)), scene.camera, px)
    r, c = px[:, 1].astype(int), px[:, 0].astype(int)
    rendered_z = 1.0 / left.inv_depth[r, c]
    # Pixels on a silhouette may go either way with the rasteriser's rule; allow a few.
    same_id = left.object_id[r, c] == ids
    assert same_id.mean() > 0.98
    assert ids.min() >= 0  # the room encloses everything: every ray hits something
    same_z = np.abs(rendered_z - z) <= 1e-4 * z
    assert (same_id & same_z).mean() > 0.97
    if name.startswith("hard"):
        assert (ids == DYNAMIC_ID).sum() > 50  # the object was really in the sample


def _disparity_at(left: NDArray[np.float32], right: NDArray[np.float32], uv: tuple[int, int],
                  d_range: tuple[int, int], half: int = 5) -> float:
    """Sub-pixel disparity of the patch at ``uv``: SAD search over the disparities ``d_range``
    along the row, then a parabola through the best cost and its neighbours."""
    u, v = uv
    patch = left[v - half : v + half + 1, u - half : u + half + 1]
    ds = list(range(d_range[0], d_range[1] + 1))
    costs = np.array(
        [np.abs(right[v - half : v + half + 1, u - d - half : u - d + half + 1] - patch).sum()
         for d in ds]
    )
    k = int(np.argmin(costs))
    if 0 < k < len(ds) - 1:
        c0, c1, c2 = costs[k - 1], costs[k], costs[k + 1]
        return ds[k] + 0.5 * float(c0 - c2) / float(c0 - 2 * c1 + c2)
    return float(ds[k])


def _disparity_errors(name: str, index: int) -> list[float]:
    """Measured minus expected disparity at visible, textured, near fronto-parallel points."""
    scene = build_scene(SceneParams(name, noise_sigma=0.0))
    renderer = SequenceRenderer(scene)
    left, right = renderer.views(index)
    cam = scene.camera
    T_cam_world = invert_T(renderer.T_world_cam(index))
    T_cam_room = T_cam_world @ renderer.T_world_room
    rng = np.random.default_rng(3)
    errors: list[float] = []
    for body, T_room_body in scene.placed(index):
        T = T_cam_room @ T_room_body
        for k in range(30 * len(body.quads)):
            s_, t_ = rng.uniform(0.05, 0.95, size=2)
            X = T[:3, :3] @ body.quads[k // 30].point(s_, t_) + T[:3, 3]
            if X[2] <= 0.2:
                continue
            ui = round(cam.fx * X[0] / X[2] + cam.cx)
            vi = round(cam.fy * X[1] / X[2] + cam.cy)
            expected = cam.fx * cam.baseline_m / X[2]
            if not (expected + 12 < ui < cam.width - 8 and 8 < vi < cam.height - 8):
                continue
            # Visible in the left image, on a patch of one plane, with texture to match.
            z_px = 1.0 / left.inv_depth[vi, ui]
            if abs(z_px - X[2]) > 0.03 * X[2]:
                continue
            # Window matching is only exact where the disparity is nearly constant over the
            # window (a fronto-parallel patch): skip steeply slanted ones and depth edges.
            window = cam.bf * left.inv_depth[vi - 5 : vi + 6, ui - 5 : ui + 6]
            if np.ptp(window) > 0.3:
                continue
            if left.image[vi - 5 : vi + 6, ui - 5 : ui + 6].std() < 10:
                continue
            # ...and visible in the right image at the predicted place (not occluded there).
            d_px = cam.fx * cam.baseline_m / z_px
            ur = round(ui - d_px)
            if abs(1.0 / right.inv_depth[vi, ur] - z_px) > 0.03 * z_px:
                continue
            measured = _disparity_at(left.image, right.image, (ui, vi),
                                     (max(0, int(d_px) - 4), int(d_px) + 5))
            errors.append(measured - d_px)
    return errors


def test_stereo_disparity_of_known_points_is_fx_b_over_z() -> None:
    """Points of the scene projected with the GT pose: rendered disparity = fx * b / z."""
    errors = _disparity_errors("hard_dragon", 60) + _disparity_errors("static_book", 60)
    errors_arr = np.abs(np.array(errors))
    assert len(errors_arr) >= 20
    assert np.median(errors_arr) < 0.15
    assert np.quantile(errors_arr, 0.9) < 0.5


def _flat_texture() -> TexturePyramid:
    return TexturePyramid.from_image(np.full((16, 16), 200, np.uint8), 100.0)


def test_quad_crossing_the_camera_plane_is_clipped_not_wrapped() -> None:
    """A floor quad from behind the camera to 2 m ahead: drawn only below the horizon."""
    cam = RectifiedCamera(200, 100, 100.0, 100.0, 99.5, 49.5, 0.1)
    floor = Quad(origin=np.array([-5.0, 0.5, -1.0]), edge_u=np.array([10.0, 0.0, 0.0]),
                 edge_v=np.array([0.0, 0.0, 3.0]), texture=_flat_texture(),
                 tex_rect=(0.0, 0.0, 16.0, 16.0))
    assert floor.normal @ (np.zeros(3) - floor.origin) > 0  # faces the camera (normal -y)
    view = ViewRenderer(cam).render([(Body("floor", (floor,)), np.eye(4))],
                                    np.array([0.0, 1.0, 0.0]))
    drawn = view.inv_depth > 0
    # Far edge at z = 2: rows below cy + fy * 0.5 / 2 are floor; the sky above it is empty.
    horizon = 49.5 + 100.0 * 0.5 / 2.0
    assert not drawn[: int(horizon) - 1].any()
    assert drawn[int(horizon) + 2 :].all()
    # Depth on the bottom row (y = 99): z = fy * 0.5 / (99 - cy).
    np.testing.assert_allclose(1.0 / view.inv_depth[99, 100], 100.0 * 0.5 / (99 - 49.5),
                               rtol=1e-5)


def test_back_faces_are_not_drawn() -> None:
    cam = RectifiedCamera(64, 48, 50.0, 50.0, 31.5, 23.5, 0.1)
    away = Quad(origin=np.array([-1.0, -1.0, 2.0]), edge_u=np.array([2.0, 0.0, 0.0]),
                edge_v=np.array([0.0, 2.0, 0.0]), texture=_flat_texture(),
                tex_rect=(0.0, 0.0, 16.0, 16.0))  # normal +z: seen from behind
    facing = Quad(origin=np.array([-3.0, -3.0, 2.0]), edge_u=np.array([0.0, 6.0, 0.0]),
                  edge_v=np.array([6.0, 0.0, 0.0]), texture=_flat_texture(),
                  tex_rect=(0.0, 0.0, 16.0, 16.0))  # normal -z: towards the camera
    r = ViewRenderer(cam)
    light = np.array([0.0, 0.0, 1.0])
    assert not (r.render([(Body("a", (away,)), np.eye(4))], light).inv_depth > 0).any()
    seen = r.render([(Body("f", (facing,)), np.eye(4))], light)
    assert (seen.inv_depth > 0).all()
    np.testing.assert_allclose(seen.inv_depth, 0.5, rtol=1e-6)
    # Flat 200 grey, lit head-on: gain 1.
    np.testing.assert_allclose(seen.image, 200.0, atol=0.5)
