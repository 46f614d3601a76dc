"""Multi-bounce AO in the composite (``ao.multibounce``; Jimenez et al. 2016, eq. 10).

The fit's maths is tested without GL; the GL composite must add exactly
``La rho (multibounce_ao(ao, rho) - ao)`` to the colour, with the ``ao`` AOV the
same render reads back, and leave the ``ao`` AOV single-bounce.
"""

import numpy as np
import pytest

from rtcompare.errors import SettingsError
from rtcompare.gl import Renderer, maths
from rtcompare.scene import SphereLight
from rtcompare.scene import shapes
from rtcompare.settings import AOSettings, RenderSettings

from gl_helpers import ambient_albedo, camera, ground, lambert, require_gl, scene, world_positions


def test_fit_is_one_when_unoccluded_and_never_darker_than_single_bounce():
    ao = np.linspace(0.0, 1.0, 101)[:, None]
    rho = np.linspace(0.0, 1.0, 11)[None, :]
    mb = maths.multibounce_ao(ao, rho)
    assert mb.shape == (101, 11)
    np.testing.assert_allclose(mb[-1], 1.0, atol=5e-4)  # nothing occluded: nothing to bounce
    assert (mb >= ao).all()
    # brighter the higher the albedo, and a black surrounding gives back single-bounce AO
    assert (np.diff(mb, axis=1) >= -1e-12).all()
    np.testing.assert_allclose(mb[:, 0], ao[:, 0], atol=1e-12)
    # a white crease at half visibility gets four fifths of its occlusion back (0.898)
    assert 0.85 < float(maths.multibounce_ao(0.5, 1.0)) < 0.95


def test_multibounce_is_validated():
    with pytest.raises(SettingsError, match="ao.multibounce"):
        AOSettings(multibounce="yes").validate()


@pytest.mark.gl
def test_composite_adds_exactly_the_bounced_light():
    ctx = require_gl()
    try:
        wall = shapes.make_mesh("/wall", shapes.tessellate_plane(8.0, 8.0, "X"), shapes.translate(0.0, 0.0, 0.0))
        cam = camera((1.6, 1.2, 0.0), (0.4, 0.0, 0.0), fov=60.0)
        albedo = 0.7
        sc = scene([ground(8.0), wall], [lambert(albedo=albedo)], [SphereLight("/l", (2, 2, 0), 0.1, (10, 10, 10))], cam)
        la = np.array([0.5, 0.4, 0.3])
        base = {"ao.technique": "ssao_blur", "shadows.technique": "none", "shading.ambient": "constant", "shading.ambient_color": tuple(la)}
        with Renderer(sc, ctx=ctx) as r:
            on = r.render(RenderSettings().replace(**base, **{"ao.multibounce": True}), 96, 96)
            off = r.render(RenderSettings().replace(**base, **{"ao.multibounce": False}), 96, 96)
    finally:
        ctx.release()
    np.testing.assert_array_equal(on.aovs["ao"], off.aovs["ao"])  # the AO AOV stays single-bounce
    mask = on.aovs["mask"][:, :, 0] > 0.5
    ao = on.aovs["ao"][:, :, 0]
    assert mask.mean() > 0.5 and (ao[mask] < 0.8).sum() > 50  # the crease is in view
    # ρ: the composite's ambient albedo at each pixel's N·V (lambert(): roughness 1, F0 = 0)
    p = world_positions(cam, on.aovs["depth"])
    v = np.asarray(cam.position) - p
    nv = np.sum(on.aovs["normal"] * v, axis=-1) / np.linalg.norm(v, axis=-1)
    rho = ambient_albedo(nv, 1.0, albedo, 0.0)[..., None]
    expected = la * rho * (maths.multibounce_ao(ao[..., None], rho) - ao[..., None])
    diff = on.aovs["color"] - off.aovs["color"]
    np.testing.assert_allclose(diff[mask], expected[mask], atol=2e-4)
    assert diff[mask & (ao < 0.8)].min() > 0.01
