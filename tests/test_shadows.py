"""Property tests of the shadow lookup (shaders/shadow_lookup.glsl) and the shadow denoiser.

- no acne: an unoccluded plane under grazing light is fully lit by every technique;
- small occluders keep most of their shadows: the bias does not erase the
  shadow of a ridge ten shadow-map texels high under grazing light;
- a distant light's PCSS penumbra has the analytic width of a disk light of
  angular radius θ;
- the denoiser leaves a sharp shadow's edge as sharp as it was.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.scene import DistantLight, SphereLight
from rtcompare.settings import RenderSettings

from gl_helpers import box, camera, ground, lambert, require_gl, scene, world_positions


@pytest.fixture(scope="module")
def ctx():
    return require_gl()


def _render(sc, settings, size=96):
    from rtcompare.gl import Renderer

    with Renderer(sc) as r:
        return r.render(settings, size, size)


def _settings(technique, **kw):
    return RenderSettings().replace(**{"shadows.technique": technique, "ao.technique": "none", **kw})


def _top_down(size_m, centre=(0.0, 0.0)):
    # looking straight down, image +x = world +x, image up = world -z
    fov = math.degrees(2 * math.atan(size_m / 2 / 3.0))
    return camera((centre[0], 3.0, centre[1] + 1e-3), (centre[0], 0.0, centre[1]), fov=fov, up=(0.0, 0.0, -1.0))


@pytest.mark.parametrize("technique", ["hard", "pcf", "pcss"])
@pytest.mark.parametrize("elevation", [10.0, 4.0])
def test_unoccluded_plane_under_grazing_distant_light_is_fully_lit(ctx, technique, elevation):
    e = math.radians(elevation)
    d = np.array([math.cos(e), -math.sin(e), 0.3])
    sc = scene([ground(6.0, segments=4)], [lambert()], [DistantLight("/sun", d / np.linalg.norm(d), 0.5, (3.0, 3.0, 3.0))], _top_down(4.0))
    res = _render(sc, _settings(technique))
    mask = res.aovs["mask"][:, :, 0] > 0
    assert mask.mean() > 0.9
    v = res.aovs["visibility"][:, :, 0][mask]
    assert v.min() == pytest.approx(1.0, abs=1e-6), f"acne: {np.mean(v < 1.0):.3%} of the plane shadowed"


@pytest.mark.parametrize("technique", ["hard", "pcf", "pcss"])
def test_unoccluded_plane_under_grazing_sphere_light_is_fully_lit(ctx, technique):
    # the light 0.3 m above a plane it lights out to 4 m: incidence up to ~86°
    sc = scene([ground(8.0, segments=4)], [lambert()], [SphereLight("/l", (-2.0, 0.3, 0.0), 0.05, (50.0, 50.0, 50.0))], _top_down(4.0))
    res = _render(sc, _settings(technique))
    mask = res.aovs["mask"][:, :, 0] > 0
    p = world_positions(sc.camera, res.aovs["depth"])
    # further than 0.5 m from the light's foot (below it the cube map's
    # texels are tiny and nothing is grazing)
    far = mask & (np.hypot(p[:, :, 0] + 2.0, p[:, :, 2]) > 0.5)
    v = res.aovs["visibility"][:, :, 0][far]
    assert far.sum() > 1000
    assert np.mean(v < 0.999) < 0.002, f"acne: {np.mean(v < 0.999):.3%} of the plane shadowed"


def test_small_occluder_shadow_survives_the_bias_under_grazing_light(ctx):
    # A ridge 4 cm high under light 12° above the plane casts a shadow
    # h / tan(12°) = 19 cm long; at 78° incidence the slope bias is ~10 texels
    # of depth (4 cm here), so the first centimetres behind the ridge leak
    # (shadow_lookup.glsl: the bias covers creases), but most of the shadow
    # must survive and none may appear beyond it.
    h, elev = 0.04, math.radians(12.0)
    dist = 2.0
    light = SphereLight("/l", (-dist * math.cos(elev), dist * math.sin(elev), 0.0), 0.005, (1e5, 1e5, 1e5))
    ridge = box("/ridge", 1.0, (0.0, h / 2, 0.0), 1, sx=0.02, sy=h, sz=0.6)
    sc = scene([ground(4.0, segments=4), ridge], [lambert(), lambert("/b", 0.5)], [light], _top_down(0.6, centre=(0.15, 0.0)))
    res = _render(sc, _settings("hard"), size=128)
    p = world_positions(sc.camera, res.aovs["depth"])
    mask = res.aovs["mask"][:, :, 0] > 0
    v = res.aovs["visibility"][:, :, 0]
    on_ground = mask & (p[:, :, 1] < 1e-3) & (np.abs(p[:, :, 2]) < 0.2)
    expected = h / math.tan(elev)
    behind = on_ground & (p[:, :, 0] > 0.01) & (p[:, :, 0] < 0.01 + expected)
    beyond = on_ground & (p[:, :, 0] > 0.01 + 1.3 * expected)
    assert behind.sum() > 100 and beyond.sum() > 100
    assert v[behind].mean() < 0.35, f"the ridge's shadow is {v[behind].mean():.2f} lit"
    assert v[beyond].mean() > 0.99


def _disk_edge_fraction(x):
    """Visible fraction of a unit disk whose part beyond x (in radii) is covered."""
    x = np.clip(x, -1.0, 1.0)
    return (np.arccos(-x) + x * np.sqrt(1.0 - x * x)) / math.pi


def _width_10_90(x, v):
    order = np.argsort(x)
    x, v = x[order], np.maximum.accumulate(v[order])
    return float(np.interp(0.9, v, x) - np.interp(0.1, v, x))


def _edge_scene(h, angle):
    """A plate edge at x = 0, h above a 2 m ground, under a sun travelling along (0.5, -1, 0) of angular diameter ``angle``°.

    Returns the scene and the x of the shadow's edge on the ground.
    """
    d = np.array([0.5, -1.0, 0.0]) / math.sqrt(1.25)
    plate = box("/plate", 1.0, (-0.5, h, 0.0), 1, sx=1.0, sy=0.01, sz=1.0)  # x in [-1, 0]
    x_edge = h * 0.5
    cam = camera((x_edge, 2.0, 1e-3), (x_edge, 0.0, 0.0), fov=12.0, up=(0.0, 0.0, -1.0))
    sc = scene([ground(2.0, segments=4), plate], [lambert(), lambert("/b", 0.5)], [DistantLight("/sun", d, angle, (5.0, 5.0, 5.0))], cam)
    return sc, x_edge


def _edge_width(sc, settings, size=128):
    res = _render(sc, settings, size=size)
    p = world_positions(sc.camera, res.aovs["depth"])
    rows = slice(size // 2 - 24, size // 2 + 24)
    return _width_10_90(p[rows, :, 0].mean(axis=0), res.aovs["visibility"][rows, :, 0].mean(axis=0))


def test_pcss_penumbra_width_matches_a_distant_disk_light(ctx):
    # Along the light's ray the ground lies h / cos(beta) behind the edge, so a
    # disk light of angular radius theta casts the profile of a disk of radius
    # R = h tan(theta) / cos(beta) swept over the edge, stretched by 1 / cos(beta)
    # on the ground.
    h, angle = 1.0, 6.0
    sc, _ = _edge_scene(h, angle)
    cos_b = 1.0 / math.sqrt(1.25)
    r = h / cos_b * math.tan(math.radians(angle / 2)) / cos_b
    xs = np.linspace(-1.0, 1.0, 2001)
    analytic = _width_10_90(xs * r, _disk_edge_fraction(xs))
    assert _edge_width(sc, _settings("pcss", **{"pcss.filter_taps": 64})) == pytest.approx(analytic, rel=0.2)


def test_denoiser_keeps_a_sharp_shadow_edge_sharp(ctx):
    # A 0.5° sun: the penumbra of an edge 0.5 m up is ~5 mm, about 3 pixels
    # here; the depth-aware blur (5 pixels wide) must not widen it.
    sc, _ = _edge_scene(0.5, 0.5)
    w = {radius: _edge_width(sc, _settings("pcss", **{"shadows.denoise_radius": radius})) for radius in (0, 2)}
    pixel = 2 * math.tan(math.radians(6.0)) * 2.0 / 128
    assert w[2] <= w[0] + 0.5 * pixel, f"the denoiser widened the edge from {w[0] / pixel:.1f} to {w[2] / pixel:.1f} pixels"
