"""Scenes with closed-form answers, and the answers (pure numpy).

Used by the reference tests, the benchmarks and, for the GL-vs-reference shading check,
by anyone who needs a scene whose exact image is known. Each builder returns a
:class:`~rtcompare.scene.model.Scene` made with :mod:`rtcompare.scene.shapes`.
"""

from __future__ import annotations

import math

import numpy as np

from ..scene import model as M
from ..scene import shapes as S

# Principled with ior 1 has no specular layer; its diffuse lobe is albedo/π at normal
# incidence (the Disney retro-reflection factor is 1 there).
LAMBERT_IOR = 1.0


def lambert_material(albedo: float = 0.8) -> M.Material:
    """A white-ish material whose reference BSDF is Lambertian near normal incidence."""
    return M.Material("lambert", diffuse_color=(albedo, albedo, albedo), roughness=1.0, metallic=0.0, ior=LAMBERT_IOR)


def pixel_directions(camera: M.Camera, width: int, height: int) -> np.ndarray:
    """(H, W, 3) float64 world-space unit directions of the pixel-centre rays, row 0 = top.

    Built from :meth:`Camera.projection_matrix` / :meth:`Camera.view_matrix` (the GL
    convention), so a reference that agrees with it agrees with the rasterizer.
    """
    x = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    y = 1.0 - (np.arange(height) + 0.5) / height * 2.0
    xx, yy = np.meshgrid(x, y)
    clip = np.stack([xx, yy, np.ones_like(xx), np.ones_like(xx)], axis=-1)
    inv = np.linalg.inv(camera.projection_matrix(width, height) @ camera.view_matrix())
    far = clip @ inv.T
    far = far[..., :3] / far[..., 3:4]
    d = far - camera.position
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def lambert_plane_under_sphere(radius: float = 0.1, radiance: float = 10.0, height: float = 1.0, albedo: float = 0.8, fov: float = 10.0):
    """A white plane (y = 0) straight under a sphere light, seen from straight above.

    Returns
    -------
    scene : Scene
    expected : callable(width, height) -> (H, W, 1) float64
        Reflected radiance per pixel, albedo/π · E, with the exact irradiance of a sphere
        wholly above the horizon, E = π·L·(r/d)²·cosθ (θ from the normal, d to the centre).
        At the centre: albedo·L·(r/d)².
    """
    mat = lambert_material(albedo)
    plane = S.make_mesh("plane", S.tessellate_plane(4.0 * height, 4.0 * height, axis="Y"))
    light = M.SphereLight("light", (0.0, height, 0.0), radius, (radiance,) * 3)
    cam_h = height / 2.0
    cam = M.Camera("camera", S.look_at((0.0, cam_h, 0.0), (0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0)), fov, fov, near=0.01, far=100.0)
    scene = M.Scene("lambert_plane", (plane,), (mat,), (light,), cam)

    def expected(width: int, height_px: int) -> np.ndarray:
        d = pixel_directions(cam, width, height_px)
        t = cam_h / -d[..., 1]
        p = cam.position + d * t[..., None]
        to_l = np.array([0.0, height, 0.0]) - p
        dist = np.linalg.norm(to_l, axis=-1)
        cos = to_l[..., 1] / dist
        e = math.pi * radiance * (radius / dist) ** 2 * cos
        return (albedo / math.pi * e)[..., None]

    return scene, expected


def ao_crease_value(x: np.ndarray, radius: float) -> np.ndarray:
    """Cosine-weighted AO on a floor at distance ``x`` from an infinite perpendicular wall.

    Cosine-weighted directions project to a uniform distribution on the unit disk; a
    direction is blocked when its component towards the wall exceeds a = x / radius, so
    AO = 1 − (acos a − a·√(1 − a²)) / π (0.5 at the crease, 1 from x ≥ radius on).
    """
    a = np.clip(np.asarray(x, dtype=np.float64) / radius, 0.0, 1.0)
    return 1.0 - (np.arccos(a) - a * np.sqrt(1.0 - a * a)) / math.pi


def crease_scene(size: float = 40.0, view_width: float = 1.0, camera_height: float = 3.0):
    """A floor (y = 0) and a wall (x = 0, facing +x), both ``size`` m wide, seen from above.

    The camera looks straight down at x ∈ (0, view_width], z ∈ [−view_width/2, view_width/2].

    Returns
    -------
    scene : Scene
    floor_x : callable(width, height) -> (H, W) float64, the x of each pixel's floor point
    """
    mat = lambert_material()
    floor = S.make_mesh("floor", S.tessellate_plane(size, size, axis="Y"))
    wall = S.make_mesh("wall", S.tessellate_plane(size, size, axis="X"))
    cx = view_width / 2.0 + 1e-3
    fov = math.degrees(2.0 * math.atan(view_width / 2.0 / camera_height))
    cam = M.Camera("camera", S.look_at((cx, camera_height, 0.0), (cx, 0.0, 0.0), up=(0.0, 0.0, -1.0)), fov, fov, near=0.01, far=100.0)
    light = M.SphereLight("light", (5.0, 5.0, 0.0), 0.5, (1.0, 1.0, 1.0))
    scene = M.Scene("crease", (floor, wall), (mat,), (light,), cam)

    def floor_x(width: int, height: int) -> np.ndarray:
        d = pixel_directions(cam, width, height)
        t = camera_height / -d[..., 1]
        return cam.position[0] + d[..., 0] * t

    return scene, floor_x


def closed_box_scene(size: float = 1.0):
    """A closed cube of edge ``size`` with the camera at its centre looking at the floor."""
    mat = lambert_material()
    box = S.make_mesh("box", S.tessellate_cube(size))
    cam = M.Camera("camera", S.look_at((0.0, 0.0, 0.0), (0.0, -1.0, 0.0), up=(0.0, 0.0, -1.0)), 60.0, 60.0, near=0.001, far=10.0)
    light = M.SphereLight("light", (0.0, 0.3 * size, 0.0), 0.05 * size, (1.0, 1.0, 1.0))
    return M.Scene("closed_box", (box,), (mat,), (light,), cam)


def open_plane_scene():
    """A plane under a sphere light with nothing else: AO and visibility are 1 everywhere."""
    mat = lambert_material()
    plane = S.make_mesh("plane", S.tessellate_plane(4.0, 4.0, axis="Y"))
    light = M.SphereLight("light", (0.3, 2.0, 0.2), 0.2, (5.0, 5.0, 5.0))
    cam = M.Camera("camera", S.look_at((0.0, 1.5, 1.5), (0.0, 0.0, 0.0)), 50.0, 50.0)
    return M.Scene("open_plane", (plane,), (mat,), (light,), cam)
