"""The two renderers agree where they must: the same units, the same pixels (issue 4).

A Lambertian plane straight under a sphere light, rendered by the GL renderer
and by the Mitsuba reference (``shading`` AOV: direct light, no shadow test),
must agree within the reference's noise, and both with the closed form
albedo·L·(r/d)² at the centre.
"""

import numpy as np
import pytest

from rtcompare.gl import render_gl
from rtcompare.reference import render_reference
from rtcompare.reference.closed_form import lambert_plane_under_sphere
from rtcompare.settings import RenderSettings

pytestmark = [pytest.mark.gl, pytest.mark.mitsuba]


def test_gl_and_reference_shading_agree_on_a_lambertian_plane():
    scene, expected = lambert_plane_under_sphere(radius=0.1, radiance=10.0, height=1.0, albedo=0.8)
    settings = RenderSettings().replace(**{"shadows.technique": "none", "ao.technique": "none"})
    size = 32
    gl = render_gl(scene, settings, size, size).aovs["shading"][:, :, 0].astype(np.float64)
    ref = render_reference(scene, "shading", size, size, settings, spp=64, seed=3)
    ref_img = ref.image[:, :, 0].astype(np.float64)
    truth = expected(size, size)[:, :, 0]
    # both renderers within 1 % of the closed form everywhere, centre value 0.08
    assert np.max(np.abs(gl / truth - 1.0)) < 0.01, f"GL off the closed form by {np.max(np.abs(gl / truth - 1)):.4f}"
    assert np.max(np.abs(ref_img / truth - 1.0)) < 0.01
    # and with each other within the reference's own per-pixel noise (5 sigma) plus 0.5 %
    sigma = np.sqrt(np.asarray(ref.variance)[:, :, 0].astype(np.float64))
    assert np.all(np.abs(gl - ref_img) <= 5 * sigma + 0.005 * truth), (
        f"GL - reference max {np.max(np.abs(gl - ref_img)):.2e} (noise sigma max {sigma.max():.2e})")
    c = size // 2
    assert gl[c - 1:c + 1, c - 1:c + 1].mean() == pytest.approx(0.08, rel=0.01)
