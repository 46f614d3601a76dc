"""The facet term: a tessellated curved surface shadows itself towards its terminator.

The references weight a light's irradiance by the smooth (interpolated) normal,
but their shadow rays that leave below the flat triangle's plane enter the
surface. ``shadows.facet_strips`` makes the GL side integrate the same thing over
the light's disk, strip by strip (``facet_visibility()`` in shaders/shadow_lookup.glsl,
:func:`rtcompare.gl.maths.facet_visibility` in numpy). Checked here:

- the maths: 1 and 0 when the light is wholly above / below the triangle's
  plane, 1 for a flat-shaded receiver, the dense integral for a tilted one;
- GL against a small Mitsuba ``visibility`` render of a coarse sphere, where the
  shadow map alone is off by 0.17 on average at the terminator;
- the shader against the numpy sum pixel by pixel, with the denoiser on (the
  term is exact and kept out of its blur);
- technique ``none`` and ``facet_strips = 0`` leave it out.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.gl import maths
from rtcompare.scene import SphereLight, shapes
from rtcompare.settings import RenderSettings, SettingsError

from gl_helpers import camera, lambert, require_gl, scene


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _random_unit(rng, n):
    return _unit(rng.normal(size=(n, 3)))


def test_light_wholly_above_or_below_the_triangle_plane_is_one_or_zero():
    rng = np.random.default_rng(1)
    nf = _random_unit(rng, 500)
    ns = _unit(nf + 0.4 * rng.normal(size=(500, 3)))
    sin_a = 0.2
    # a light direction at a chosen height c above the face plane
    t = _unit(np.cross(nf, rng.normal(size=(500, 3))))
    for c, want in ((0.25, 1.0), (-0.25, 0.0)):
        l = _unit(c * nf + math.sqrt(1 - c * c) * t)
        assert np.all(maths.facet_visibility(ns, nf, l, sin_a) == want)


def test_a_flat_shaded_receiver_is_never_darkened():
    rng = np.random.default_rng(2)
    n = _random_unit(rng, 2000)
    l = _random_unit(rng, 2000)
    sin_a = 0.3
    keep = np.sum(n * l, axis=-1) > -sin_a  # some of the light above the plane
    v = maths.facet_visibility(n[keep], n[keep], l[keep], sin_a)
    assert keep.sum() > 500
    np.testing.assert_allclose(v, 1.0, atol=1e-12)


def test_the_strip_integral_matches_the_dense_integral():
    # Light centred on the face plane; the smooth normal tilted towards the
    # light by 20 degrees, then turned about it, so both planes cut the disk.
    sin_a = math.sin(math.radians(8.0))
    nf = np.array([0.0, 1.0, 0.0])
    l = np.array([1.0, 0.0, 0.0])
    grid = np.linspace(-1, 1, 801)
    x, y = np.meshgrid(grid, grid)
    inside = x * x + y * y <= 1.0
    tan_a = sin_a / math.sqrt(1 - sin_a ** 2)
    for turn in (0.0, 40.0, 75.0):
        ns = _unit([math.sin(math.radians(20.0)), math.cos(math.radians(20.0)), 0.0])
        c, s = math.cos(math.radians(turn)), math.sin(math.radians(turn))
        ns = np.array([ns[0], ns[1] * c, ns[1] * s])  # rotated about the light's axis
        # dense: the same frame facet_visibility builds (e1 = l x (0, 1, 0) for l = +x)
        e1 = _unit(np.cross(l, [0.0, 1.0, 0.0]))
        e2 = np.cross(l, e1)
        d = l[None, None] + tan_a * (x[..., None] * e1 + y[..., None] * e2)
        w = np.maximum(d @ ns, 0.0) * inside
        dense = (w * (d @ nf > 0)).sum() / w.sum()
        got = float(maths.facet_visibility(ns, nf, l, sin_a))
        assert 0.05 < dense < 0.95
        # the 801² grid itself is good to about 1e-3
        assert got == pytest.approx(dense, abs=2e-3), f"turn {turn}: {got:.4f} vs dense {dense:.4f}"
        assert float(maths.facet_visibility(ns, nf, l, sin_a, strips=64)) == pytest.approx(got, abs=1e-3)


def test_settings_validate_facet_strips():
    with pytest.raises(SettingsError, match="shadows.facet_strips"):
        RenderSettings().replace(**{"shadows.facet_strips": -1}).validate()


# --------------------------------------------------------------------------- GL


@pytest.fixture(scope="module")
def ctx():
    return require_gl()


def _sphere_scene():
    # A coarse sphere (30° facets) lit from +x, seen from +z: its terminator
    # runs down the middle of the image.
    sph = shapes.make_mesh("/s", shapes.tessellate_sphere(0.5, slices=12, stacks=6), shapes.translate(0, 0, 0), material=0)
    light = SphereLight("/l", (3.0, 0.0, 0.0), 0.4, (60.0, 60.0, 60.0))
    return scene([sph], [lambert()], [light], camera((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), fov=35.0))


def _gl(sc, technique, size=64, **kw):
    from rtcompare.gl import render_gl

    s = RenderSettings().replace(**{"shadows.technique": technique, "ao.technique": "none", **kw})
    return render_gl(sc, s, size, size)


@pytest.mark.gl
@pytest.mark.mitsuba
def test_gl_matches_the_reference_at_a_tessellated_terminator(ctx):
    from scipy import ndimage

    from rtcompare.reference import render_reference

    sc = _sphere_scene()
    size = 64
    ref = render_reference(sc, "visibility", size, size, RenderSettings(), spp=256, seed=1)
    rv = ref.image[:, :, 0].astype(np.float64)
    for technique in ("hard", "pcf", "pcss"):
        on = _gl(sc, technique, size)
        off = _gl(sc, technique, size, **{"shadows.facet_strips": 0})
        # the masks may differ by a pixel where the light sets; compare inside
        mask = ndimage.binary_erosion(on.aovs["mask"][:, :, 0] > 0)
        term = mask & (rv > 0.01) & (rv < 0.99)
        assert term.sum() > 200, "the terminator band must be in view"
        e_on = np.abs(on.aovs["visibility"][:, :, 0] - rv)[term]
        e_off = np.abs(off.aovs["visibility"][:, :, 0] - rv)[term]
        # measured: 0.024 with the term (the reference's noise is 0.001),
        # 0.167 without it, for every technique
        assert e_on.mean() < 0.04, f"{technique}: mean error {e_on.mean():.4f} with the facet term"
        assert e_off.mean() > 3 * e_on.mean(), f"{technique}: {e_off.mean():.4f} without vs {e_on.mean():.4f} with"


@pytest.mark.gl
@pytest.mark.parametrize("technique", ["hard", "pcss"])
def test_shader_and_numpy_agree_pixel_by_pixel(ctx, technique):
    from gl_helpers import world_positions

    sc = _sphere_scene()
    size = 64
    res = _gl(sc, technique, size)  # the denoiser on (pcss): the term must not be blurred
    mask = res.aovs["mask"][:, :, 0] > 0
    p = world_positions(sc.camera, res.aovs["depth"])
    # Each pixel's triangle and its smooth normal there, from the sphere's own data.
    mesh = sc.meshes[0]
    pos, nrm, tri = mesh.positions.astype(np.float64), mesh.normals.astype(np.float64), mesh.indices
    a, b, c = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
    cr = np.cross(b - a, c - a)
    keep = np.linalg.norm(cr, axis=1) > 1e-10  # the poles' degenerate triangles
    pos_tri = np.where(keep)[0]
    fn = np.zeros_like(cr)
    fn[keep] = _unit(cr[keep])
    pts = p[mask]
    best = np.full(len(pts), -1)
    ns = np.zeros_like(pts)
    for t in pos_tri:
        on = np.abs((pts - a[t]) @ fn[t]) < 2e-4  # on the triangle's plane
        if not on.any():
            continue
        v0, v1, v2 = b[t] - a[t], c[t] - a[t], pts[on] - a[t]
        d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
        d20, d21 = v2 @ v0, v2 @ v1
        den = d00 * d11 - d01 * d01
        v = (d11 * d20 - d01 * d21) / den
        w = (d00 * d21 - d01 * d20) / den
        inside = (v >= -1e-4) & (w >= -1e-4) & (v + w <= 1 + 1e-4)
        idx = np.where(on)[0][inside]
        best[idx] = t
        bary = np.stack([1 - v[inside] - w[inside], v[inside], w[inside]], 1)
        ns[idx] = bary @ nrm[tri[t]]
    found = best >= 0
    assert found.mean() > 0.95
    nf = fn[best[found]]
    l = _unit(np.asarray(sc.lights[0].position)[None] - pts[found])
    sin_a = np.minimum(0.4 / np.linalg.norm(np.asarray(sc.lights[0].position)[None] - pts[found], axis=1), 1.0)
    want = maths.facet_visibility(_unit(ns[found]), nf, l, sin_a)
    got = res.aovs["visibility"][:, :, 0][mask][found]
    band = (want > 0.0) & (want < 1.0)
    assert band.sum() > 150
    # The shadow map adds nothing on a convex solid lit from outside; what is
    # left is the G-buffer's precision (the face normal is stored octahedral):
    # measured median 2.2e-3, max 0.034. One strip instead of four is off by
    # more than 0.1 in places.
    err = np.abs(got[band] - want[band])
    assert np.median(err) < 5e-3 and err.max() < 0.05, f"median {np.median(err):.2e}, max {err.max():.2e}"


@pytest.mark.gl
def test_no_facet_term_for_technique_none_or_zero_strips(ctx):
    sc = _sphere_scene()
    vis = lambda res: res.aovs["visibility"][:, :, 0]
    # none shadows nothing, not even the receiver's own triangle
    np.testing.assert_array_equal(vis(_gl(sc, "none")), vis(_gl(sc, "none", **{"shadows.facet_strips": 0})))
    on, off = _gl(sc, "pcss"), _gl(sc, "pcss", **{"shadows.facet_strips": 0})
    mask = on.aovs["mask"][:, :, 0] > 0
    # without the term only the map shadows, and the terminator band stays lit
    assert (vis(on)[mask] < vis(off)[mask] - 0.05).sum() > 100
    assert np.all(vis(on)[mask] <= vis(off)[mask] + 1e-6)
