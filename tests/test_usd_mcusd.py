"""McUsd (a real Mineways export, in ../shared/scenes): the numbers issue 2 asks for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.scene import DistantLight, DomeLight
from rtcompare.scene.textures import TextureCache
from rtcompare.scene.usd import load_scene

pytestmark = pytest.mark.shared


@pytest.fixture(scope="module")
def mcusd(mcusd_path):
    cache = TextureCache()
    return load_scene(mcusd_path, texture_cache=cache), cache, mcusd_path


def test_counts(mcusd):
    s, _, _ = mcusd
    assert s.name == "McUsd"
    assert len(s.meshes) == 23
    assert s.triangle_count == 880
    assert len(s.materials) == 23


def test_every_texture_is_resolved(mcusd):
    s, cache, path = mcusd
    tex_dir = path.parent / "McUsd_materials" / "tex"
    assert not [w for w in s.warnings if "texture" in w]
    for m in s.materials:
        assert m.textures, m.name
        assert "diffuse_color" in m.textures and m.diffuse_color.color_space == "sRGB"
        for t in m.textures.values():
            assert t.source.startswith(str(tex_dir)), t.source
    # Each file is decoded once although rgb and a outputs of the same file are used.
    files = {t.source for m in s.materials for t in m.textures.values()}
    assert cache.decode_count == len(files) + 1  # + the dome's latlong image


def test_normal_maps_have_the_authored_scale_and_bias(mcusd):
    from rtcompare.imageio import read_image

    s, _, _ = mcusd
    grass = next(m for m in s.materials if m.name == "/McUsd/Looks/grass_block_top")
    n = grass.normal
    assert n is not None and n.color_space == "raw" and n.channels == "rgb"
    raw = read_image(n.source)[:, :, :3]
    # scale (2, -2, 2, 2), bias (-1, 1, -1, -1): green is flipped.
    assert np.allclose(n.data, raw * np.array([2, -2, 2]) + np.array([-1, 1, -1]), atol=1e-6)
    normals = [m.normal for m in s.materials if m.normal is not None]
    assert len(normals) >= 15
    for t in normals:
        assert t.data.min() >= -1.0 - 1e-6 and t.data.max() <= 1.0 + 1e-6


def test_cutouts_use_the_diffuse_alpha(mcusd):
    s, _, _ = mcusd
    fern = next(m for m in s.materials if m.name == "/McUsd/Looks/fern")
    assert fern.opacity_threshold == 0.5 and fern.opacity.channels == "a" and fern.has_cutout
    assert fern.opacity.source == fern.diffuse_color.source


def test_lights(mcusd):
    s, _, _ = mcusd
    distant = [l for l in s.lights if isinstance(l, DistantLight)]
    domes = [l for l in s.lights if isinstance(l, DomeLight)]
    assert len(distant) == 1 and len(domes) == 1 and len(s.lights) == 2
    sun = distant[0]
    assert sun.angle == pytest.approx(1.0)
    # No authored intensity: UsdLux's fallback 50000, un-normalized.
    assert sun.irradiance[0] == pytest.approx(50000 * math.pi * math.sin(math.radians(0.5)) ** 2)
    assert sun.direction[1] < -0.5  # shining down
    dome = domes[0]
    assert dome.texture is not None and dome.texture.source.endswith("_domelight.png")
    assert dome.average_radiance[2] > dome.average_radiance[0]  # a blue sky


def test_bound_camera(mcusd):
    s, _, _ = mcusd
    c = s.camera
    assert c.name == "/McUsd/Camera"
    assert c.horizontal_fov == pytest.approx(60.0, abs=0.01)
    # Camera at (535, 535, 535) cm, rotateZXY (-35, 45, 0): looking down towards the model.
    assert c.position == pytest.approx((5.35, 5.35, 5.35), abs=1e-6)
    assert c.forward[1] == pytest.approx(-math.sin(math.radians(35)), abs=1e-6)
    assert c.near == pytest.approx(0.01)


def test_bounds_in_metres(mcusd):
    s, _, _ = mcusd
    lo, hi = s.bounds
    assert s.meters_per_unit == pytest.approx(0.01)
    assert np.allclose(lo, [-6, 0, -6], atol=1e-5) and np.allclose(hi, [7, 3, 7], atol=1e-5)
    # 1 m blocks: every iron block is a unit cube.
    iron = next(m for m in s.meshes if m.name.endswith("iron_block"))
    assert np.allclose(iron.bounds[1] - iron.bounds[0], [1, 1, 1], atol=1e-6)
