"""The composite's ambient albedo (``maths.ambient_brdf_table``) and GGX's principled diffuse.

Under a uniform dome and nothing else, a plane's reflected radiance is the dome's radiance
times the BSDF's directional albedo, which the references integrate exactly: the table must
be that integral of the GGX / Burley lobes (checked here against brute-force quadrature), and
GL's colour must then match the reference's within a few per cent at every view angle, for a
dielectric and a metal, where the old constant kd + F0 was 7 % dark at grazing views and 10 %
bright on the metal.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.gl import maths


def _brute(nv: float, rough: float, n: int = 900) -> tuple[float, float]:
    """(A, B) of the GGX lobe by midpoint quadrature over the light's hemisphere."""
    v = np.array([math.sqrt(1.0 - nv * nv), 0.0, nv])
    th = (np.arange(n) + 0.5) / n * math.pi / 2
    ph = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * math.pi
    t, p = np.meshgrid(th, ph, indexing="ij")
    l = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)
    dw = np.sin(t) * (math.pi / 2 / n) * (math.pi / n)
    h = l + v
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    a = max(max(rough, 0.02) ** 2, 1e-4)
    ndl = np.maximum(l[..., 2], 1e-4)
    spec = maths.ggx_ndf(h[..., 2], a) * maths.smith_g1(ndl, a) * maths.smith_g1(nv, a) / (4.0 * ndl * nv)
    fw = (1.0 - np.clip(h @ v, 0.0, 1.0)) ** 5
    return float((spec * (1 - fw) * l[..., 2] * dw).sum()), float((spec * fw * l[..., 2] * dw).sum())


# (N·V, roughness) entries; the quadrature resolves lobes from roughness ~0.2 up. At grazing
# views of smooth lobes the table's 32 × 32 samples are worse (2 % low at N·V 0.13, roughness
# 0.4: (2, 6)), still far nearer than the constant F0 it replaced.
@pytest.mark.parametrize("i, j, tol", [(15, 15, 2e-3), (15, 8, 2e-3), (3, 8, 4e-3), (8, 12, 2e-3), (4, 5, 8e-3), (10, 3, 3e-3), (2, 6, 0.02)])
def test_ambient_table_is_the_lobe_integral(i, j, tol):
    table = maths.ambient_brdf_table("ggx")
    k = table.shape[0] - 1
    nv, rough = max(i / k, 1e-3), j / k
    a, b = _brute(nv, rough)
    assert table[i, j, 0] == pytest.approx(a, abs=tol)
    assert table[i, j, 1] == pytest.approx(b, abs=2e-3)


def test_ambient_table_limits():
    g = maths.ambient_brdf_table("ggx")
    # a smooth lobe seen head-on reflects everything (A + B = 1 for F0 = 1), rough lobes lose energy
    assert g[-1, 0, 0] + g[-1, 0, 1] == pytest.approx(1.0, abs=2e-3)
    assert g[-1, -1, 0] + g[-1, -1, 1] < 0.5
    # Fresnel's bias grows towards grazing views; none without Fresnel
    assert g[2, 8, 1] > 10 * g[-1, 8, 1]
    assert np.all(maths.ambient_brdf_table("ggx", fresnel=False)[..., 1] == 0.0)
    # Burley's diffuse albedo: about 1 head-on, down to ½ at grazing views of smooth surfaces
    # ((1 − ½F_V) → ½), above 1 for rough ones (retro-reflection)
    assert np.all(np.abs(g[-1, :, 2] - 1.0) < 0.05)
    assert g[0, 0, 2] == pytest.approx(0.5, abs=0.02) and g[0, -1, 2] > 1.0
    # Lambert's is 1 exactly
    assert np.all(maths.ambient_brdf_table("blinn_phong")[..., 2] == 1.0)
    with pytest.raises(ValueError):
        maths.ambient_brdf_table("phong")


@pytest.mark.gl
@pytest.mark.mitsuba
@pytest.mark.parametrize("metallic, tol", [(0.0, 0.03), (1.0, 0.02)])
def test_dome_lit_plane_matches_the_reference(metallic, tol):
    from rtcompare.gl import render_gl
    from rtcompare.reference import render_reference
    from rtcompare.scene import model as M
    from rtcompare.scene import shapes as S
    from rtcompare.settings import RenderSettings

    g = S.tessellate_plane(4.0, 4.0, axis="Y", segments=2)
    mat = M.Material("m", diffuse_color=(0.5, 0.5, 0.5), roughness=0.5, metallic=metallic, ior=1.5)
    cam = M.Camera("cam", S.look_at((0.0, 1.0, 1.5), (0.0, 0.0, -0.2)), 40.0, 40.0)
    sc = M.Scene("dome", (S.make_mesh("plane", g, np.eye(4)),), (mat,), (M.DomeLight("dome", (1.0, 1.0, 1.0)),), cam)
    s = RenderSettings().replace(**{"shadows.technique": "none", "ao.technique": "none", "shading.model": "ggx"})
    gl = render_gl(sc, s, 32, 32).aovs["color"][..., 0].astype(np.float64)
    ref = render_reference(sc, "color", 32, 32, s, spp=256).image[..., 0].astype(np.float64)
    mask = gl > 0
    assert mask.mean() > 0.9
    ratio = gl[mask].mean() / ref[mask].mean()
    # measured: dielectric 0.988, metal 1.003 (the constant kd + F0 gave 0.930 and 1.095)
    assert abs(ratio - 1.0) < tol, f"metallic {metallic}: GL / reference colour {ratio:.3f}"
    # view by view: the far (grazing) rows and the near ones
    for rows in (slice(4, 10), slice(24, 30)):
        r = gl[rows][mask[rows]].mean() / ref[rows][mask[rows]].mean()
        assert abs(r - 1.0) < tol + 0.01, f"metallic {metallic}, rows {rows}: {r:.3f}"
