"""Half-size SSAO (``ao.ssao_downsample = 2``, the default) against full-size SSAO and known answers.

Half-size SSAO marches its rays once per 2x2 block, blurs there and brings the
result back with ``ao_upsample.glsl``: on an open plane it must still be exactly
1, on a crease it must follow the same curve as the full-size estimate, and a
resize (odd sizes too) must rebuild the half-size targets.
"""

import numpy as np
import pytest

from rtcompare.errors import SettingsError
from rtcompare.gl import Renderer
from rtcompare.scene import SphereLight
from rtcompare.scene import shapes
from rtcompare.settings import AOSettings, RenderSettings

from gl_helpers import camera, ground, lambert, require_gl, scene, world_positions

pytestmark = pytest.mark.gl

R = 0.5
LIGHT = [SphereLight("/l", (0, 2, 0), 0.1, (10, 10, 10))]


@pytest.fixture(scope="module")
def ctx():
    c = require_gl()
    yield c
    c.release()


def _ao(ctx, sc, size=128, **changes):
    settings = RenderSettings().replace(**{"ao.radius": R, "shadows.technique": "none", **changes})
    with Renderer(sc, ctx=ctx) as r:
        res = r.render(settings, size, size, aovs=("ao", "depth", "mask"))
    return res.aovs


@pytest.mark.parametrize("technique", ["ssao", "ssao_blur"])
@pytest.mark.parametrize("eye,cut", [((0.0, 3.0, 0.01), np.inf), ((0.0, 1.0, 3.0), 2.5)])
def test_open_plane_is_exactly_unoccluded_at_half_size(ctx, technique, eye, cut):
    """An open plane's half-size SSAO is 1 wherever the full-size one is (both sizes, odd sizes too).

    Seen obliquely, both sizes darken the plane a little beyond ~3.5 m: a ray
    sample a few millimetres above a grazing plane falls in a pixel whose depth
    (the plane at the pixel centre) lies in front of it. That is the depth
    buffer's resolution, not the half-size grid, so the test takes the pixels
    nearer than 2.5 m there.
    """
    up = (0.0, 0.0, -1.0) if eye[1] > 2.0 else (0.0, 1.0, 0.0)
    sc = scene([ground(40.0)], [lambert()], LIGHT, camera(eye, (0.0, 0.0, 0.0), fov=60.0, up=up))
    for size in (128, 97):
        for downsample in (1, 2):
            aovs = _ao(ctx, sc, size, **{"ao.technique": technique, "ao.ssao_downsample": downsample})
            near = (aovs["mask"][:, :, 0] > 0.5) & (aovs["depth"][:, :, 0] < cut)
            assert near.mean() > 0.2
            assert aovs["ao"][:, :, 0][near].min() == 1.0, (technique, eye, size, downsample)


def test_half_size_follows_the_full_size_crease_curve(ctx):
    """A floor meeting a wall: the half-size ssao_blur curve is within 0.03 of the full-size one in every band."""
    wall = shapes.make_mesh("/wall", shapes.tessellate_plane(8.0, 8.0, "X"), shapes.translate(0.0, 0.0, 0.0))
    cam = camera((1.6, 1.2, 0.0), (0.4, 0.0, 0.0), fov=60.0)
    sc = scene([ground(8.0), wall], [lambert(albedo=0.8)], [SphereLight("/l", (2, 2, 0), 0.1, (10, 10, 10))], cam)
    curves = []
    for downsample in (1, 2):
        aovs = _ao(ctx, sc, 192, **{"ao.technique": "ssao_blur", "ao.ssao_downsample": downsample})
        p = world_positions(cam, aovs["depth"])
        ao = aovs["ao"][:, :, 0]
        on_floor = (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 2]) < 0.5)
        bands = []
        for lo, hi in [(0.02, 0.08), (0.1, 0.2), (0.25, 0.4), (0.6, 1.0)]:
            sel = on_floor & (p[:, :, 0] > lo) & (p[:, :, 0] < hi)
            assert sel.sum() > 20
            bands.append(float(ao[sel].mean()))
        curves.append(bands)
    full, half = curves
    assert all(a < b for a, b in zip(half, half[1:])), half
    np.testing.assert_allclose(half, full, atol=0.03, err_msg=f"full {full} half {half}")


def test_ssao_downsample_is_validated():
    with pytest.raises(SettingsError, match="ao.ssao_downsample"):
        AOSettings(ssao_downsample=3).validate()


def test_raw_ssao_uses_its_own_kernel_size():
    # raw ssao marches ao.raw_samples directions, ssao_blur ao.samples
    from gl_helpers import box

    require_gl()
    sc = scene([ground(4.0), box("/b", 0.6, (0.0, 0.3, 0.0))], [lambert()], [], camera((0.0, 2.0, 2.0), (0.0, 0.0, 0.0)))
    with Renderer(sc) as r:
        def ao(technique, **kw):
            s = RenderSettings().replace(**{"ao.technique": technique, **kw})
            return r.render(s, 64, 64, aovs=["ao"]).aovs["ao"]
        assert not np.array_equal(ao("ssao", **{"ao.raw_samples": 8}), ao("ssao", **{"ao.raw_samples": 96}))
        np.testing.assert_array_equal(ao("ssao", **{"ao.samples": 8}), ao("ssao", **{"ao.samples": 96}))
        np.testing.assert_array_equal(ao("ssao_blur", **{"ao.raw_samples": 8}), ao("ssao_blur", **{"ao.raw_samples": 96}))
        assert not np.array_equal(ao("ssao_blur", **{"ao.samples": 8}), ao("ssao_blur", **{"ao.samples": 96}))
