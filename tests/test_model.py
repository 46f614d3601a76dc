"""Scene model invariants, shapes and settings (no USD, no GL)."""

import math

import numpy as np
import pytest

from rtcompare.errors import SettingsError
from rtcompare.scene import Camera, DistantLight, DomeLight, Material, Scene, SphereLight, Texture
from rtcompare.scene import geometry, shapes
from rtcompare.settings import RenderSettings


def _scene(**kw):
    mesh = shapes.make_mesh("/plane", shapes.tessellate_plane(2, 2, "Y"))
    cam = Camera("/cam", shapes.look_at((0, 2, 3), (0, 0, 0)), 40.0, 40.0)
    args = dict(name="t", meshes=(mesh,), materials=(Material("/m"),), lights=(SphereLight("/l", (0, 1, 0), 0.1, (10, 10, 10)),), camera=cam)
    args.update(kw)
    return Scene(**args)


def test_arrays_are_read_only():
    s = _scene()
    with pytest.raises(ValueError):
        s.meshes[0].positions[0, 0] = 1.0


def test_fan_triangulation_counts():
    corners, faces = geometry.fan_triangulate(np.array([3, 4, 5, 2]))
    assert corners.shape == (1 + 2 + 3, 3)
    assert faces.tolist() == [0, 1, 1, 2, 2, 2]
    assert corners[1].tolist() == [3, 4, 5] and corners[2].tolist() == [3, 5, 6]


@pytest.mark.parametrize("maker", [
    lambda: shapes.tessellate_cube(2.0),
    lambda: shapes.tessellate_sphere(1.0),
    lambda: shapes.tessellate_cylinder(1.0, 2.0, "X"),
    lambda: shapes.tessellate_cone(1.0, 2.0, "Y"),
    lambda: shapes.tessellate_capsule(0.5, 1.0, "Z"),
    lambda: shapes.tessellate_plane(2.0, 3.0, "Y"),
])
def test_shapes_wind_counter_clockwise_around_normals(maker):
    g = maker()
    fn = geometry.face_normals(g.positions, g.indices)
    vn = g.normals[g.indices].sum(axis=1)
    keep = np.linalg.norm(fn, axis=1) > 1e-12
    assert ((fn[keep] * vn[keep]).sum(axis=1) > 0).all()


def test_mirror_transform_keeps_winding_consistent():
    m = shapes.make_mesh("/c", shapes.tessellate_cube(1.0), shapes.scale(-1, 1, 1))
    fn = geometry.face_normals(m.positions, m.indices)
    vn = m.normals[m.indices].sum(axis=1)
    assert ((fn * vn).sum(axis=1) > 0).all()


def test_plane_axes_follow_usd():
    g = shapes.tessellate_plane(4.0, 2.0, "Y")
    ext = g.positions.max(axis=0) - g.positions.min(axis=0)
    assert ext.tolist() == pytest.approx([4.0, 0.0, 2.0])
    assert np.allclose(g.normals, [0, 1, 0])


def test_tangents_follow_u_and_handedness():
    g = shapes.tessellate_plane(2.0, 2.0, "Z")
    m = shapes.make_mesh("/p", g)
    t = m.tangents
    assert np.allclose(t[:, :3], [1, 0, 0], atol=1e-6)
    b = t[:, 3:4] * np.cross(m.normals, t[:, :3])
    assert np.allclose(b, [0, 1, 0], atol=1e-6)


def test_sphere_light_radiometry():
    l = SphereLight("/l", (0, 1, 0), 0.1, (10, 10, 10))
    assert l.intensity[0] == pytest.approx(10 * math.pi * 0.01)
    assert l.irradiance_at(1.0)[0] == pytest.approx(math.pi * 0.1)


def test_distant_light_radiance_from_irradiance():
    l = DistantLight("/sun", (0, -1, 0), 1.0, (5, 5, 5))
    s = math.sin(math.radians(0.5))
    assert l.radiance[0] == pytest.approx(5 / (math.pi * s * s))


def test_dome_average_weights_by_solid_angle():
    tex = np.zeros((4, 8, 3), np.float32)
    tex[:2] = 1.0  # upper hemisphere bright
    d = DomeLight("/d", (2, 2, 2), Texture(tex))
    assert d.average_radiance == pytest.approx([1.0, 1.0, 1.0], rel=1e-6)


def test_camera_fit_policy():
    cam = Camera("/c", np.eye(4), vertical_fov=45.0, horizontal_fov=60.0)
    assert cam.fov_y(1.0) == pytest.approx(60.0)
    assert cam.fov_y(cam.aperture_aspect) == pytest.approx(45.0)


def test_content_hash_tracks_values_not_names():
    a, b = _scene(), _scene(name="other", source="/x.usda")
    assert a.content_hash() == b.content_hash()
    c = _scene(lights=(SphereLight("/l", (0, 1, 0), 0.2, (10, 10, 10)),))
    assert c.content_hash() != a.content_hash()


def test_settings_roundtrip_and_errors(tmp_path):
    s = RenderSettings().replace(**{"ao.radius": 0.25, "shadows.technique": "pcf"})
    p = tmp_path / "p.toml"
    s.save(p)
    assert RenderSettings.load(p) == s
    assert s.digest() != RenderSettings().digest()
    with pytest.raises(SettingsError, match="ao.radius"):
        RenderSettings().replace(**{"ao.radius": -1.0})
    with pytest.raises(SettingsError, match="ao.samples"):
        RenderSettings().replace(**{"ao.samples": 0})
    bad = tmp_path / "bad.toml"
    bad.write_text("[ao]\nradius = 'x'\n")
    with pytest.raises(SettingsError, match=r"bad.toml: ao.radius"):
        RenderSettings.load(bad)
    bad.write_text("[ao]\nradius_m = 1.0\n")
    with pytest.raises(SettingsError, match="unknown setting"):
        RenderSettings.load(bad)
