"""The built-in scenes: committed files match the author script, and each is a sound test case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.color import srgb_encode
from rtcompare.errors import SceneError
from rtcompare.scene import DistantLight, DomeLight, SphereLight
from rtcompare.scene import builtin
from rtcompare.scene.author import write_scenes
from rtcompare.scene.builtin import BUILTIN_SCENES, builtin_path, resolve_scene_path, shared_scene_paths
from rtcompare.scene.usd import load_scene

_CACHE: dict = {}


def scene(name):
    if name not in _CACHE:
        _CACHE[name] = load_scene(name)
    return _CACHE[name]


def _rays(camera, n=9, size=512):
    """(n·n, 3) unit ray directions through a grid of pixel centres of a size×size image, edges included."""
    t = math.tan(math.radians(camera.fov_y(1.0)) / 2)
    px = (np.linspace(0.5, size - 0.5, n) / size) * 2 - 1
    xs, ys = np.meshgrid(px, -px)
    d = np.stack([xs.reshape(-1) * t, ys.reshape(-1) * t, -np.ones(xs.size)], 1)
    d = d @ camera.world_from_camera[:3, :3].T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _intersect(s, origin, direction, meshes=None):
    """Nearest hit (t, mesh, triangle) of a ray with the scene (Möller–Trumbore, numpy), or None."""
    best = None
    for mesh in s.meshes if meshes is None else meshes:
        p = mesh.positions.astype(np.float64)[mesh.indices.astype(np.int64)]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        h = np.cross(direction, e2)
        a = (e1 * h).sum(1)
        ok = np.abs(a) > 1e-12
        f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
        sv = origin - p[:, 0]
        u = f * (sv * h).sum(1)
        q = np.cross(sv, e1)
        v = f * (q @ direction)
        t = f * (e2 * q).sum(1)
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
        if hit.any():
            i = int(np.argmin(np.where(hit, t, np.inf)))
            if best is None or t[i] < best[0]:
                best = (float(t[i]), mesh, i)
    return best


# --------------------------------------------------------------------------- files


def test_builtin_paths():
    for name in BUILTIN_SCENES:
        assert builtin_path(name) == builtin.SCENES_DIR / f"{name}.usda"
        assert resolve_scene_path(name) == builtin_path(name)
        assert builtin_path(name).is_file()
    with pytest.raises(SceneError, match="not a built-in scene"):
        builtin_path("nope")


def test_committed_scenes_are_what_the_author_script_writes(tmp_path):
    written = write_scenes(BUILTIN_SCENES, tmp_path)
    for path in written:
        committed = builtin.SCENES_DIR / path.relative_to(tmp_path)
        assert committed.is_file(), f"{committed} is missing: run 'python -m rtcompare.scene.author'"
        assert committed.read_bytes() == path.read_bytes(), (
            f"{committed} differs from what the author script writes: run 'python -m rtcompare.scene.author' and commit"
        )


def test_shared_scene_paths_follow_the_environment(tmp_path, monkeypatch):
    (tmp_path / "Foo").mkdir()
    (tmp_path / "Foo" / "Foo.usdc").write_bytes(b"")
    (tmp_path / "NotAScene").mkdir()
    monkeypatch.setenv("RTCOMPARE_SHARED_SCENES", str(tmp_path))
    assert shared_scene_paths() == {"Foo": tmp_path / "Foo" / "Foo.usdc"}
    monkeypatch.setenv("RTCOMPARE_SHARED_SCENES", str(tmp_path / "absent"))
    assert shared_scene_paths() == {}


# --------------------------------------------------------------------------- every scene


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_scene_is_clean_and_modest(name):
    s = scene(name)
    assert s.name == name and s.warnings == ()
    assert s.up_axis == "Y" and s.meters_per_unit == 1.0
    assert 0 < s.triangle_count < 60_000
    for m in s.meshes:
        assert m.uvs is not None and m.tangents is not None, m.name
    assert (s.bounds[1] - s.bounds[0]).max() < 30.0


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_square_camera_and_physical_lights(name):
    s = scene(name)
    c = s.camera
    assert c.horizontal_fov == pytest.approx(c.vertical_fov)
    assert 30 <= c.vertical_fov <= 60
    keys = s.emitters
    assert len(keys) == 1
    key = keys[0]
    if name == "distant_sun":
        assert isinstance(key, DistantLight) and 0.5 <= key.angle <= 2.0
    else:
        assert isinstance(key, SphereLight) and 0.15 <= key.radius <= 0.5 and not key.treat_as_point
    dome = s.dome
    assert isinstance(dome, DomeLight) and dome.texture is None
    assert 0.1 <= dome.radiance[0] <= 0.3


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_geometry_fills_the_view(name):
    """Every sampled pixel (edges and corners included) sees geometry: the full-frame effect has no background."""
    s = scene(name)
    origin = s.camera.position
    misses = [d for d in _rays(s.camera) if _intersect(s, origin, d) is None]
    assert not misses


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_lit_surface_at_the_centre_is_mid_grey_on_display(name):
    """The grey ground (or the relief wall) seen at the centre pixel, unshadowed: 0.5·(E/π + L_dome) reads mid-range."""
    s = scene(name)
    origin = s.camera.position
    receivers = [m for m in s.meshes if m.name.rsplit("/", 1)[-1] in ("Ground", "Relief")]
    t, mesh, tri = _intersect(s, origin, s.camera.forward, receivers)
    p = origin + t * s.camera.forward
    idx = mesh.indices[tri].astype(np.int64)
    n = mesh.normals[idx].mean(0)
    n /= np.linalg.norm(n)
    albedo = 0.5
    key = s.emitters[0]
    if isinstance(key, SphereLight):
        to_l = np.asarray(key.position) - p
        d = np.linalg.norm(to_l)
        e = key.radiance[0] * math.pi * (key.radius / d) ** 2 * max(np.dot(n, to_l / d), 0.0)
    else:
        e = key.irradiance[0] * max(np.dot(n, -np.asarray(key.direction)), 0.0)
    linear = albedo * (e / math.pi + s.dome.radiance[0]) * 2.0 ** s.camera.exposure
    display = srgb_encode(linear)
    assert 0.35 < display < 0.7


# --------------------------------------------------------------------------- per scene


def test_box_on_plane_materials_and_normal_map():
    s = scene("box_on_plane")
    by_name = {m.name.rsplit("/", 1)[-1]: m for m in s.meshes}
    mat = lambda mesh: s.materials[mesh.material]  # noqa: E731
    ground, cube, sphere = mat(by_name["Ground"]), mat(by_name["Cube"]), mat(by_name["Sphere"])
    n = ground.normal
    assert n is not None and n.color_space == "raw" and n.source.endswith("textures/box_on_plane_ground_n.png")
    assert n.data.min() >= -1.0 and n.data.max() <= 1.0
    # Scale 2 / bias -1 decode: unit-length normals leaning around +Z, with visible bumps.
    length = np.linalg.norm(n.data, axis=2)
    assert np.allclose(length, 1.0, atol=0.02)
    assert n.data[:, :, 2].mean() > 0.9 and n.data[:, :, 2].min() < 0.97
    assert sphere.metallic == 1.0 and sphere.roughness <= 0.15
    assert cube.metallic == 0.0 and cube.roughness >= 0.7
    assert np.allclose(cube.diffuse_color, cube.diffuse_color[0])  # grey
    assert s.emitters[0].radius == pytest.approx(0.3)
    assert 2.0 <= s.emitters[0].position[1] <= 3.0


def test_contact_shadows_has_poles_pens_boards_on_the_ground():
    """Blockers that stand on the ground (contact) and rise well above it (widening penumbrae)."""
    s = scene("contact_shadows")
    blockers = [m for m in s.meshes if "Ground" not in m.name]
    names = {m.name.rsplit("/", 1)[-1] for m in blockers}
    assert {"BoardUpright", "PanelLeaning"} <= names
    poles = [m for m in blockers if "Pole" in m.name or "Pen" in m.name]
    assert len(poles) >= 5
    leaning = 0
    for m in poles:
        lo, hi = m.bounds
        height = hi[1] - max(lo[1], 0.0)
        assert 0.4 <= height <= 1.5, m.name
        horizontal = max(hi[0] - lo[0], hi[2] - lo[2])
        if horizontal > 0.15:
            leaning += 1
        else:
            assert 0.02 <= horizontal <= 0.101, m.name  # diameter of a 1-5 cm radius pole
    for m in blockers:
        assert m.bounds[0][1] <= 0.002, f"{m.name} does not touch the ground"
    assert leaning >= 2
    assert s.emitters[0].radius == pytest.approx(0.25)


def test_crevices_has_boxes_corner_steps_and_a_torus_mesh():
    names = {m.name.rsplit("/", 1)[-1] for m in scene("crevices").meshes}
    assert {"BoxBottom", "BoxMiddle", "BoxTop", "WallBack", "WallLeft", "Torus"} <= names
    assert sum(n.startswith("Step") for n in names) >= 3


def test_relief_is_a_fine_height_field_lit_at_a_grazing_angle():
    s = scene("relief")
    relief = next(m for m in s.meshes if m.name.endswith("Relief"))
    assert relief.triangle_count >= 2 * 128 * 128
    depth = relief.bounds[1][2] - relief.bounds[0][2]
    assert 0.02 <= depth <= 0.2
    key = s.emitters[0]
    centre = relief.positions.mean(0)
    to_light = np.asarray(key.position) - centre
    elevation = math.degrees(math.asin(to_light[2] / np.linalg.norm(to_light)))  # above the wall plane
    assert 5 <= elevation <= 25


def test_material_grid_covers_metallic_by_roughness():
    s = scene("material_grid")
    spheres = [m for m in s.meshes if "Sphere" in m.name]
    assert len(spheres) == 16
    pairs = {(round(s.materials[m.material].metallic, 3), round(s.materials[m.material].roughness, 3)) for m in spheres}
    metallic = sorted({p[0] for p in pairs})
    roughness = sorted({p[1] for p in pairs})
    assert len(pairs) == 16 and len(metallic) == 4 and len(roughness) == 4
    assert metallic[0] == 0.0 and metallic[-1] == 1.0
    assert roughness[0] <= 0.2 and roughness[-1] >= 0.85


def test_distant_sun_is_a_normalized_soft_sun_at_a_low_elevation():
    s = scene("distant_sun")
    sun = s.emitters[0]
    elevation = math.degrees(math.asin(-sun.direction[1]))
    assert 20 <= elevation <= 50
    # Normalized in the file: intensity is the irradiance; radiance follows from the angle.
    assert sun.radiance[0] == pytest.approx(sun.irradiance[0] / (math.pi * math.sin(math.radians(sun.angle) / 2) ** 2))


def test_instanced_looks_has_instancer_materialx_and_vertex_colours():
    s = scene("instanced_looks")
    by_name = {m.name.rsplit("/", 1)[-1]: m for m in s.meshes}
    ball, block, ground = by_name["Ball"], by_name["Block"], by_name["Ground"]
    # 9 copies on a ring + 1 in the middle, invisibleIds = [4] (a ball) hidden
    assert (ball.instance_count, block.instance_count) == (4, 5)
    mats = {m.name: m for m in s.materials}
    brass, clay = mats["/MaterialX/Materials/Brass"], mats["/MaterialX/Materials/Clay"]
    assert s.materials[ball.material] is brass and brass.metallic == 1.0 and brass.diffuse_color == pytest.approx((0.91, 0.72, 0.38))
    assert s.materials[block.material] is clay and clay.roughness == pytest.approx(0.8)
    # the ground's colour comes from its displayColor through a primvar reader: white factor × a warm-to-cool gradient
    assert s.materials[ground.material].diffuse_color == (1.0, 1.0, 1.0)
    assert ground.colors is not None and ball.colors is None
    left, right = ground.colors[np.argmin(ground.positions[:, 0])], ground.colors[np.argmax(ground.positions[:, 0])]
    assert left[0] > left[2] and right[2] > right[0]
    assert ground.colors.mean() == pytest.approx(0.5, abs=0.02)  # the usual ground albedo on average
