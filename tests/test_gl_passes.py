"""The GL passes' pure helpers, without a GL context."""

import numpy as np
import pytest

from rtcompare.gl.passes import composite, readback, shadow_maps
from rtcompare.scene import DistantLight, SphereLight
from rtcompare.settings import RenderSettings


def test_box_down_averages_blocks():
    a = np.arange(16, dtype=np.float32).reshape(4, 4, 1)
    out = readback.box_down(a, 2)
    assert out.dtype == np.float32 and out.shape == (2, 2, 1)
    np.testing.assert_array_equal(out[:, :, 0], [[2.5, 4.5], [10.5, 12.5]])


def test_visibility_is_the_weighted_ratio_and_unreached_geometry_is_shadowed():
    weight = np.array([[[2.0], [0.0], [0.0]]], np.float32)
    direct = np.array([[[1.0], [0.0], [0.0]]], np.float32)
    mask = np.array([[[1.0], [1.0], [0.0]]], np.float32)
    v = readback.visibility(direct, weight, mask)
    assert v.dtype == np.float32
    np.testing.assert_array_equal(v[0, :, 0], [0.5, 0.0, 1.0])  # lit half, attached shadow, background


def test_shadow_map_kind_key_and_light_radius():
    s = RenderSettings()
    sun = DistantLight("/sun", (0.0, -1.0, 0.0), 1.0, (1.0, 1.0, 1.0))
    bulb = SphereLight("/l", (0.0, 2.0, 0.0), 0.1, (10.0, 10.0, 10.0))
    assert shadow_maps.map_kind(sun, s) == "ortho"
    assert shadow_maps.map_kind(bulb, s) == "cube"
    persp = s.replace(**{"shadows.sphere_map": "perspective"})
    assert shadow_maps.shadow_key(bulb, persp) == ("perspective", s.shadows.resolution, s.shadows.perspective_fov)
    assert shadow_maps.shadow_key(bulb, s)[2] is None
    # a distant light's one map has its own size, a sphere light's cube faces the shared one
    odd = s.replace(**{"shadows.distant_resolution": 640, "shadows.resolution": 512})
    assert shadow_maps.shadow_key(sun, odd)[:2] == ("ortho", 640)
    assert shadow_maps.shadow_key(bulb, odd)[:2] == ("cube", 512)
    assert shadow_maps.light_radius(bulb) == pytest.approx(0.1)
    assert shadow_maps.light_radius(sun) == 0.0


def test_constant_ambient():
    s = RenderSettings().replace(**{"shading.ambient": "constant", "shading.ambient_color": (0.1, 0.2, 0.3)})
    np.testing.assert_allclose(composite.ambient(None, s), [0.1, 0.2, 0.3])
