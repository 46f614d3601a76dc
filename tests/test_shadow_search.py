"""Property tests of the cheaper shadow-map paths in shaders/shadow_lookup.glsl.

- a kernel that stays in its receiver's cube face maps its taps to that face
  linearly (``FACE_TAPS``): the same visibility as choosing a face per tap;
- a face whose area light's centre is just behind its plane (the light
  straddles its horizon) and that nothing else occludes is fully lit: what a
  tap meets behind the receiver's plane cannot hide the part of the light
  above it (``plane_tap()`` in shadow_lookup.glsl);
- the blocker search that gathers 2x2 texels per tap (``BLOCKER_GATHER``)
  agrees with the one-texel search in the lit region, and both find the
  umbra of a Mitsuba reference of the same scene.
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.scene import SphereLight
from rtcompare.settings import RenderSettings

from gl_helpers import box, camera, ground, lambert, require_gl, scene, world_positions


@pytest.fixture(scope="module")
def ctx():
    return require_gl()


def _settings(technique, **kw):
    return RenderSettings().replace(**{"shadows.technique": technique, "ao.technique": "none", **kw})


def _visibility(sc, settings, monkeypatch, size=128, **flags):
    from rtcompare.gl import Renderer
    from rtcompare.gl.passes import lighting

    with monkeypatch.context() as m:
        for name, value in flags.items():
            assert hasattr(lighting, name)
            m.setattr(lighting, name, value)
        with Renderer(sc) as r:
            res = r.render(settings, size, size)
    return res


def _boxes_scene():
    # three boxes on a ground under a sphere light: contact shadows, wide
    # penumbrae, receivers on several cube faces of the light
    meshes = [ground(4.0, segments=4),
              box("/a", 0.6, (-0.7, 0.3, 0.0), 1),
              box("/b", 0.3, (0.6, 0.5, 0.4), 1),
              box("/c", 0.4, (0.2, 0.2, -0.7), 1)]
    light = SphereLight("/l", (0.3, 1.6, 0.4), 0.3, (60.0, 60.0, 60.0))
    return scene(meshes, [lambert(), lambert("/b", 0.5)], [light], camera((0.0, 2.6, 2.6), (0.0, 0.2, 0.0), fov=55.0))


@pytest.mark.parametrize("technique", ["pcf", "pcss"])
def test_face_taps_give_the_per_tap_face_selection_visibility(ctx, monkeypatch, technique):
    sc = _boxes_scene()
    s = _settings(technique, **{"shadows.denoise_radius": 0, "pcf.radius": 6.0})
    fast = _visibility(sc, s, monkeypatch, FACE_TAPS=True)
    slow = _visibility(sc, s, monkeypatch, FACE_TAPS=False)
    mask = slow.aovs["mask"][:, :, 0] > 0
    a, b = fast.aovs["visibility"][:, :, 0][mask], slow.aovs["visibility"][:, :, 0][mask]
    assert ((b > 0.0) & (b < 1.0)).sum() > 200, "the scene must have penumbrae"
    # The two compute the same texel and comparison in a different order: a
    # tap may flip only where rounding puts it on a texel's edge.
    diff = np.abs(a - b)
    assert np.mean(diff > 1e-6) < 1e-3, f"{np.mean(diff > 1e-6):.3%} of the pixels differ"


@pytest.mark.parametrize("technique", ["hard", "pcf", "pcss"])
def test_face_an_area_light_straddles_is_not_shadowed_by_its_own_solid(ctx, monkeypatch, technique):
    # The light's centre is 0.2 m behind the box's -x face (x = -0.5), 2.5 m
    # up: 4.6° below that face's horizon, its 0.3 m disk (6.9°) partly above
    # it. Only the box itself, all
    # behind the face's plane, lies near the rays from the face to the part
    # of the light it sees. Reference visibility = shadowed / unshadowed = 1.
    cube = box("/box", 1.0, (0.0, 0.5, 0.0), 1)
    light = SphereLight("/l", (-0.3, 3.0, 0.0), 0.3, (60.0, 60.0, 60.0))
    sc = scene([ground(6.0, segments=4), cube], [lambert(), lambert("/b", 0.5)], [light],
               camera((-3.0, 0.6, 0.8), (0.0, 0.5, 0.0), fov=40.0))
    res = _visibility(sc, _settings(technique), monkeypatch)
    p = world_positions(sc.camera, res.aovs["depth"])
    mask = res.aovs["mask"][:, :, 0] > 0
    face = mask & (np.abs(p[:, :, 0] + 0.5) < 2e-3) & (p[:, :, 1] > 0.05) & (p[:, :, 1] < 0.95) & (np.abs(p[:, :, 2]) < 0.45)
    assert face.sum() > 500
    v = res.aovs["visibility"][:, :, 0][face]
    assert np.mean(v < 0.999) < 0.01, f"{np.mean(v < 0.999):.1%} of the face shadowed (mean {v.mean():.3f})"


def test_gathered_blocker_search_agrees_with_the_one_texel_search(ctx, monkeypatch):
    sc = _boxes_scene()
    s = _settings("pcss", **{"shadows.denoise_radius": 0})
    g = _visibility(sc, s, monkeypatch, BLOCKER_GATHER=True)
    one = _visibility(sc, s.replace(**{"pcss.blocker_taps": 48}), monkeypatch, BLOCKER_GATHER=False)
    mask = one.aovs["mask"][:, :, 0] > 0
    a, b = g.aovs["visibility"][:, :, 0][mask], one.aovs["visibility"][:, :, 0][mask]
    lit, umbra = b == 1.0, b == 0.0
    assert lit.sum() > 2000 and umbra.sum() > 100
    # Both searches decide the lit region; elsewhere they are two estimates
    # of the same shadow (test_both_blocker_searches_find_the_references_umbra
    # holds each to the reference there): the filter's kernel is the nearest
    # blocker's cone, and the 48 single texels find a nearer one than the 32
    # gathered ones more often (the one-texel search's umbra is the larger).
    assert np.mean(a[lit] == 1.0) > 0.99
    assert np.mean(a[umbra] <= 1.0 / 16.0) > 0.9
    pen = ~lit & ~umbra
    assert np.abs(a[pen] - b[pen]).mean() < 0.1


@pytest.mark.mitsuba
def test_both_blocker_searches_find_the_references_umbra(ctx, monkeypatch):
    from rtcompare.reference import render_reference

    sc = _boxes_scene()
    s = _settings("pcss", **{"shadows.denoise_radius": 0})
    ref = render_reference(sc, "visibility", 128, 128, s, spp=1024).image[:, :, 0]
    g = _visibility(sc, s, monkeypatch, BLOCKER_GATHER=True)
    one = _visibility(sc, s.replace(**{"pcss.blocker_taps": 48}), monkeypatch, BLOCKER_GATHER=False)
    mask = one.aovs["mask"][:, :, 0] > 0
    umbra = mask & (ref < 0.01)
    assert umbra.sum() > 200
    # measured (2026-12-15): mean |GL - reference| 0.0068 gathered, 0.0048
    # one-texel; in the reference's umbra GL is 0 on 78 % and 87 % of the
    # pixels. With the average blocker's kernel (before the nearest
    # blocker's) they were 0.0082 and 0.0073, 68 % and 66 %.
    for name, res in (("gathered", g), ("one-texel", one)):
        v = res.aovs["visibility"][:, :, 0]
        err = np.abs(v - ref)[mask].mean()
        assert err < 0.0075, f"{name} search: mean |GL - reference| {err:.4f}"
        assert np.mean(v[umbra] == 0.0) > 0.75, f"{name} search: {np.mean(v[umbra] == 0.0):.0%} of the reference's umbra is 0"


def test_pcss_slope_cap_keeps_a_low_ridges_shadow_under_grazing_light(ctx, monkeypatch):
    # A 1.5 cm ridge on the ground, a sphere light 8° above the horizon: the
    # ground 1-5 cm behind the ridge is in its umbra (the ridge hides every
    # elevation up to 20° there). The slope bias at that incidence (tan 7)
    # reaches past the ridge unless capped (pcss.max_slope).
    import math

    el = math.radians(8.0)
    ridge = box("/ridge", 1.0, (0.0, 0.0075, 0.0), 0, sx=0.02, sy=0.015, sz=1.5)
    light = SphereLight("/l", (-3.0 * math.cos(el), 3.0 * math.sin(el), 0.0), 0.1, (300.0, 300.0, 300.0))
    sc = scene([ground(3.0, segments=4), ridge], [lambert()], [light], camera((0.1, 1.2, 0.0001), (0.1, 0.0, 0.0), fov=20.0))

    def band(cap):
        res = _visibility(sc, _settings("pcss", **{"pcss.max_slope": cap}), monkeypatch)
        p = world_positions(sc.camera, res.aovs["depth"])
        v = res.aovs["visibility"][:, :, 0]
        m = (res.aovs["mask"][:, :, 0] > 0) & (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 2]) < 0.1)
        near = m & (p[:, :, 0] > 0.02) & (p[:, :, 0] < 0.06)
        far = m & (p[:, :, 0] > 0.2)
        assert near.sum() > 300 and far.sum() > 1000
        assert np.all(v[far] == 1.0), "the open ground beyond the shadow is lit"
        return float(v[near].mean())

    # measured: 0.605 capped at 3 (the default), 1.0 uncapped (the umbra is
    # 0: the cap recovers part of it, not all)
    capped, uncapped = band(3.0), band(50.0)
    assert uncapped > 0.95
    assert capped < 0.7, f"the ridge's umbra reads {capped:.3f}"
