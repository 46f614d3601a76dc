"""Small in-memory scenes and pixel helpers for the GL tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.scene import Camera, Material, Scene, SphereLight, Texture
from rtcompare.scene import shapes


def require_gl():
    """A moderngl context through EGL, or skip saying why."""
    from rtcompare.errors import GLContextError
    from rtcompare.gl.context import create_context

    try:
        return create_context()
    except GLContextError as exc:
        pytest.skip(str(exc))


def camera(eye, target, fov=50.0, up=(0.0, 1.0, 0.0), near=0.05, far=100.0) -> Camera:
    return Camera("/cam", shapes.look_at(eye, target, up), fov, fov, near=near, far=far)


def scene(meshes, materials, lights, cam, name="test") -> Scene:
    return Scene(name, tuple(meshes), tuple(materials), tuple(lights), cam)


def ground(size=8.0, y=0.0, material=0, segments=1):
    return shapes.make_mesh("/ground", shapes.tessellate_plane(size, size, "Y", segments=segments), shapes.translate(0, y, 0), material=material)


def box(name, size, centre, material=0, sx=1.0, sy=1.0, sz=1.0):
    m = shapes.translate(*centre) @ shapes.scale(sx, sy, sz)
    return shapes.make_mesh(name, shapes.tessellate_cube(size), m, material=material)


def lambert(name="/white", albedo=1.0) -> Material:
    """A purely diffuse material: specular workflow with F0 = 0, diffuse = albedo."""
    return Material(name, (albedo, albedo, albedo), roughness=1.0, use_specular_workflow=True, specular_color=(0.0, 0.0, 0.0))


def world_positions(cam: Camera, depth: np.ndarray) -> np.ndarray:
    """(H, W, 3) world positions of pixel centres from the view-depth AOV (row 0 = top)."""
    h, w = depth.shape[:2]
    t = math.tan(math.radians(cam.fov_y(w / h)) / 2.0)
    xs = ((np.arange(w) + 0.5) / w * 2.0 - 1.0) * t * (w / h)
    ys = (1.0 - (np.arange(h) + 0.5) / h * 2.0) * t
    x, y = np.meshgrid(xs, ys)
    d = depth[:, :, 0].astype(np.float64)
    pc = np.stack([x * d, y * d, -d, np.ones_like(d)], axis=-1)
    return (pc @ cam.world_from_camera.T)[:, :, :3]


def ambient_albedo(nv, rough, kd, f0):
    """kd·D + F0·A + B of ``maths.ambient_brdf_table`` (the composite's ambient albedo) at N·V
    ``nv`` (array) and roughness ``rough`` (scalar), bilinear between the table's entries as the
    composite's texture reads it."""
    from rtcompare.gl import maths

    t = maths.ambient_brdf_table("ggx").astype(np.float64)
    k = t.shape[0] - 1
    x, y = np.clip(np.asarray(nv, dtype=np.float64), 0.0, 1.0) * k, float(rough) * k
    i0, j0 = np.minimum(np.floor(x).astype(int), k - 1), min(int(math.floor(y)), k - 1)
    fx, fy = (x - i0)[..., None], y - j0

    def row(j):
        return t[i0, j] * (1.0 - fx) + t[i0 + 1, j] * fx

    a = row(j0) * (1.0 - fy) + row(j0 + 1) * fy
    return kd * a[..., 2] + f0 * a[..., 0] + a[..., 1]


def cutout_plate_scene() -> Scene:
    """A plate 1 m above the ground whose left half (x < 0) is cut away (opacity 0 < threshold 0.5), lit from above."""
    opacity = Texture(np.concatenate([np.zeros((8, 4, 1)), np.ones((8, 4, 1))], axis=1).astype(np.float32), channels="r", wrap_s="clamp", wrap_t="clamp")
    plate = shapes.make_mesh("/plate", shapes.tessellate_plane(1.0, 1.0, "Y"), shapes.translate(0.0, 1.0, 0.0), material=1)
    mats = [lambert(albedo=0.8), Material("/cut", (0.5, 0.5, 0.5), opacity=opacity, opacity_threshold=0.5)]
    return scene([ground(8.0), plate], mats, [SphereLight("/l", (0.0, 2.0, 0.0), 0.02, (10.0, 10.0, 10.0))],
                 camera((0.0, 3.0, 0.01), (0.0, 0.0, 0.0), fov=60.0, up=(0.0, 0.0, -1.0)))


def cutout_plate_shadows(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(behind the kept half, behind the cut half): ground pixels of :func:`cutout_plate_scene` at world positions ``p``.

    The plate's shadow is scaled ×2 on the ground.
    """
    on_ground = np.abs(p[:, :, 1]) < 1e-3
    kept = on_ground & (p[:, :, 0] > 0.1) & (p[:, :, 0] < 0.9) & (np.abs(p[:, :, 2]) < 0.9)
    cut = on_ground & (p[:, :, 0] < -0.1) & (p[:, :, 0] > -0.9) & (np.abs(p[:, :, 2]) < 0.9)
    return kept, cut
