"""shading.model = "ggx" in GL against its CPU twin ``rtcompare.gl.maths.ggx_brdf`` (llvmpipe through EGL)."""

import math

import numpy as np
import pytest

from rtcompare.gl import Renderer, maths
from rtcompare.scene import DistantLight, Material
from rtcompare.settings import RenderSettings

from gl_helpers import camera, ground, require_gl, scene, world_positions

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def ctx():
    c = require_gl()
    yield c
    c.release()


@pytest.mark.parametrize("metallic, roughness", [(0.0, 0.3), (1.0, 0.25), (0.5, 0.6), (0.0, 1.0)])
def test_ggx_plane_matches_the_closed_form(ctx, metallic, roughness):
    base = (0.8, 0.5, 0.3)
    d = np.array([0.4, -1.0, 0.3])
    d /= np.linalg.norm(d)
    E = np.array([3.0, 3.0, 3.0])
    eye = np.array([-0.8, 1.2, -0.6])  # near the mirror direction: the highlight is in view
    cam = camera(tuple(eye), (0.0, 0.0, 0.0), fov=70.0)
    sc = scene([ground(8.0)], [Material("/m", base, metallic=metallic, roughness=roughness)], [DistantLight("/sun", tuple(d), 0.0, tuple(E))], cam)
    settings = RenderSettings().replace(**{"shading.model": "ggx", "shadows.technique": "none", "ao.technique": "none"})
    with Renderer(sc, ctx=ctx) as r:
        res = r.render(settings, 48, 48)
    mask = res.aovs["mask"][:, :, 0] > 0.5
    p = world_positions(cam, res.aovs["depth"])
    _, f0, _ = maths.metal_rough_to_spec_gloss(np.array(base), metallic, roughness)
    kd = np.array(base) * (1.0 - metallic)  # GGX takes principled's diffuse albedo (gbuffer.glsl PRINCIPLED_DIFFUSE)
    n, l = np.array([0.0, 1.0, 0.0]), -d
    got = res.aovs["shading"]
    expected = np.zeros_like(got, dtype=np.float64)
    for i, j in zip(*np.nonzero(mask)):
        v = eye - p[i, j]
        v /= np.linalg.norm(v)
        expected[i, j] = maths.ggx_brdf(n, l, v, kd, f0, roughness) * E * (n @ l)
    # the G-buffer holds kd, F0 and roughness as half floats
    np.testing.assert_allclose(got[mask], expected[mask], rtol=0.01, atol=1e-4)
    peak = expected[mask].max() / expected[mask].min()
    if roughness < 0.5:
        assert peak > 2.0, "the test should see the specular highlight"


def test_ggx_and_blinn_phong_agree_on_a_rough_dielectric_away_from_the_highlight(ctx):
    """Both models share the metal/rough inputs; on a rough dielectric, with light and eye overhead, both are ~ kd/π + a little specular."""
    cam = camera((0.0, 3.0, 0.01), (0.0, 0.0, 0.0), fov=30.0, up=(0.0, 0.0, -1.0))
    sc = scene([ground(8.0)], [Material("/m", (0.6, 0.6, 0.6), metallic=0.0, roughness=1.0)], [DistantLight("/sun", (0.0, -1.0, 0.0), 0.0, (1.0, 1.0, 1.0))], cam)
    out = {}
    with Renderer(sc, ctx=ctx) as r:
        for model in ("blinn_phong", "ggx"):
            res = r.render(RenderSettings().replace(**{"shading.model": model, "shadows.technique": "none", "ao.technique": "none"}), 16, 16)
            out[model] = float(res.aovs["shading"][8, 8, 1])
    kd = 0.6 * 0.96
    for model, value in out.items():
        assert kd / math.pi < value < kd / math.pi * 1.15, (model, value)
