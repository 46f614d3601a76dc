"""Pure maths of the GL renderer (no GL context)."""

import math

import numpy as np
import pytest

from rtcompare.gl import maths


def test_penumbra_width_formula():
    # w = (d_r - d_b) W / d_b
    assert maths.pcss_penumbra_width(2.0, 1.0, 0.2) == pytest.approx(0.2)
    assert maths.pcss_penumbra_width(3.0, 1.0, 0.2) == pytest.approx(0.4)
    assert maths.pcss_penumbra_width(1.0, 1.0, 0.2) == 0.0
    assert maths.pcss_penumbra_width(0.5, 1.0, 0.2) == 0.0  # blocker behind receiver
    # the filter radius in tangent units is the half-width seen from the light
    r = maths.pcss_filter_radius_tangent(2.0, 1.0, 0.1)
    assert r == pytest.approx(0.1 * (2.0 - 1.0) / (1.0 * 2.0))
    assert maths.distant_penumbra_width(1.0, 2.0) == pytest.approx(2 * math.tan(math.radians(1.0)))


def test_penumbra_matches_similar_triangles():
    # Edge of a blocker at d_b, light disk of radius a at the origin: the
    # penumbra on a receiver at d_r spans the rays through the edge from -a..+a.
    a, db, dr = 0.3, 1.2, 3.0
    # ray from light point (s) through the edge (0 at d_b): x(d_r) = s + (0 - s) d_r / d_b
    left = -a + a * dr / db
    right = a - a * dr / db
    assert abs(left - right) == pytest.approx(maths.pcss_penumbra_width(dr, db, 2 * a))


def test_metal_rough_to_spec_gloss():
    base = np.array([0.8, 0.5, 0.2])
    d, s, g = maths.metal_rough_to_spec_gloss(base, 0.0, 0.3)
    np.testing.assert_allclose(s, [0.04] * 3)
    np.testing.assert_allclose(d, base)  # 0.96 / (1 - 0.04) = 1
    assert g == pytest.approx(0.7)
    d, s, g = maths.metal_rough_to_spec_gloss(base, 1.0, 0.3)
    np.testing.assert_allclose(s, base)
    np.testing.assert_allclose(d, 0.0)
    d, s, _ = maths.metal_rough_to_spec_gloss(base, 0.5, 0.3)
    np.testing.assert_allclose(s, 0.5 * 0.04 + 0.5 * base)
    np.testing.assert_allclose(maths.effective_diffuse(d, s), base * 0.96 * 0.5)
    # vectorised over pixels
    d, s, g = maths.metal_rough_to_spec_gloss(np.ones((4, 5, 3)), np.zeros((4, 5)), np.zeros((4, 5)))
    assert d.shape == (4, 5, 3) and s.shape == (4, 5, 3) and g.shape == (4, 5)


def test_exponent_mapping():
    # alpha = r^2, n = 2 / alpha^2 - 2
    assert maths.blinn_phong_exponent(0.5) == pytest.approx(2 / 0.25**2 - 2)
    assert maths.blinn_phong_exponent(1.0) == pytest.approx(1.0)  # n = 0 clamped to the minimum
    assert maths.blinn_phong_exponent(0.0, roughness_floor=0.2) == pytest.approx(2 / 0.04**2 - 2)
    assert maths.blinn_phong_exponent(0.0, roughness_floor=0.02) == pytest.approx(16384.0)  # clamped
    assert maths.blinn_phong_exponent(0.3, exponent_max=50.0) == 50.0
    r = np.linspace(0.05, 1.0, 20)
    n = maths.blinn_phong_exponent(r)
    assert (np.diff(n) <= 0).all()  # rougher = wider lobe


def test_normalised_blinn_phong_conserves_energy_at_normal_incidence():
    # ∫ lobe(N·H) cos(θ) dω over the hemisphere, with V = N (so N·H = cos(θ/2)):
    # the (n + 8) / (8π) normalisation keeps it close to 1.
    for n in (10.0, 50.0, 200.0):
        theta = np.linspace(0, math.pi / 2, 20001)
        f = maths.blinn_phong_lobe(np.cos(theta / 2), n) * np.cos(theta) * np.sin(theta) * 2 * math.pi
        total = np.trapezoid(f, theta)
        assert 0.85 < total < 1.15, (n, total)


def _min_dist(p):
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    d[np.arange(len(p)), np.arange(len(p))] = np.inf
    return d.min()


@pytest.mark.parametrize("n", [8, 16, 32, 64])
def test_poisson_disk_properties(n):
    p = maths.poisson_disk(n)
    assert p.shape == (n, 2) and p.dtype == np.float32
    assert (np.linalg.norm(p, axis=1) <= 1.0 + 1e-6).all()
    np.testing.assert_array_equal(p, maths.poisson_disk(n))  # deterministic
    # well spread: far better than random points (whose minimum distance is ~1/n)
    assert _min_dist(p) > 0.75 / math.sqrt(n)
    rng = np.random.default_rng(1)
    random_min = []
    for _ in range(20):
        r = np.sqrt(rng.random(n)); a = rng.random(n) * 2 * math.pi
        random_min.append(_min_dist(np.stack([r * np.cos(a), r * np.sin(a)], 1)))
    assert _min_dist(p) > 1.5 * np.mean(random_min)
    # covers the disk evenly: centred, mean r^2 close to the uniform 1/2
    assert np.linalg.norm(p.mean(axis=0)) < 0.15
    assert abs((p**2).sum(axis=1).mean() - 0.5) < 0.15


def test_vogel_disk_is_uniform():
    p = maths.vogel_disk(64).astype(np.float64)
    assert (np.linalg.norm(p, axis=1) <= 1.0).all()
    assert abs((p**2).sum(axis=1).mean() - 0.5) < 0.01
    assert np.linalg.norm(p.mean(axis=0)) < 0.05


def test_cosine_hemisphere_kernel():
    k = maths.cosine_hemisphere_kernel(256).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(k, axis=1), 1.0, atol=1e-5)
    assert (k[:, 2] > 0).all()
    # cosine-weighted: E[cos θ] = 2/3, E[cos² θ] = 1/2
    assert k[:, 2].mean() == pytest.approx(2 / 3, abs=0.01)
    assert (k[:, 2] ** 2).mean() == pytest.approx(0.5, abs=0.01)


def test_noise_tile_is_a_permutation():
    for size in (1, 4, 5, 8):
        t = maths.noise_tile(size)
        assert t.shape == (size, size)
        np.testing.assert_allclose(np.sort(t.ravel()), (np.arange(size * size) + 0.5) / size**2, atol=1e-6)


def test_cube_faces_match_their_projection():
    rng = np.random.default_rng(0)
    pos = np.array([0.3, -1.0, 2.0])
    proj = maths.perspective(90.0, 1.0, 0.1, 10.0)
    for d in rng.normal(size=(200, 3)):
        face, uv = maths.cube_face_uv(d)
        assert ((uv >= 0) & (uv <= 1)).all()
        clip = proj @ maths.cube_face_view(pos, face) @ np.append(pos + d, 1.0)
        assert clip[3] > 0
        np.testing.assert_allclose(clip[:2] / clip[3], uv * 2 - 1, atol=1e-9)
    f, r, u = maths.cube_face_bases()
    for i in range(6):
        np.testing.assert_allclose(np.cross(r[i], u[i]), -f[i], atol=1e-6)  # right-handed, looking down -Z


def test_ortho_frame_covers_bounds():
    bounds = np.array([[-2.0, 0.0, -1.0], [3.0, 2.5, 4.0]])
    d = np.array([0.3, -1.0, 0.2])
    view, proj, extent, near, far = maths.ortho_light_frame(d, bounds)
    corners = np.array([[x, y, z] for x in bounds[:, 0] for y in bounds[:, 1] for z in bounds[:, 2]])
    clip = (proj @ view @ np.c_[corners, np.ones(8)].T).T
    assert (np.abs(clip[:, :3]) <= 1.0).all()
    # the view looks along the light
    np.testing.assert_allclose(-view[2, :3], d / np.linalg.norm(d), atol=1e-12)
    assert extent > 0 and 0 < near < far


def test_point_triangle_distance_regions():
    a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    cases = {
        (0.2, 0.2, 2.0): 2.0,          # above the interior
        (-1.0, -1.0, 0.0): math.sqrt(2),  # vertex a
        (2.0, 0.0, 0.0): 1.0,           # vertex b
        (0.5, -1.0, 0.0): 1.0,          # edge ab
        (1.0, 1.0, 0.0): math.sqrt(0.5),  # edge bc
        (-0.5, 0.5, 1.0): math.sqrt(1.25),  # edge ac, off-plane
    }
    for p, want in cases.items():
        assert maths.point_triangle_distance(p, a, b, c)[0] == pytest.approx(want), p
    # brute force on random triangles
    rng = np.random.default_rng(3)
    A, B, C = rng.normal(size=(3, 50, 3))
    p = rng.normal(size=3)
    uv = rng.random((4000, 2))
    uv = np.where(uv.sum(1, keepdims=True) > 1, 1 - uv, uv)
    brute = [np.linalg.norm(A[i] + (B[i] - A[i]) * uv[:, :1] + (C[i] - A[i]) * uv[:, 1:] - p, axis=1).min() for i in range(50)]
    got = maths.point_triangle_distance(p, A, B, C)
    assert (got <= np.array(brute) + 1e-9).all() and np.allclose(got, brute, atol=0.05)


def test_blocker_search_kernel_is_denser_at_the_centre():
    for kind in ("poisson", "rotated_disk"):
        k = maths.blocker_search_kernel(kind, 32).astype(np.float64)
        r = np.linalg.norm(k, axis=1)
        assert (r <= 1.0 + 1e-6).all()
        # taps within radius ρ grow ~linearly: a quarter of the radius holds ~ a quarter of the taps
        assert (r < 0.25).sum() >= 6
        assert (np.linalg.norm(maths.shadow_kernel(kind, 32), axis=1) < 0.25).sum() <= 4


def test_light_size_widening():
    assert maths.widened_alpha(0.5, 0.0) == pytest.approx(0.25)
    assert maths.widened_alpha(0.1, 0.1) == pytest.approx(0.01 + 0.05)
    assert maths.widened_alpha(0.9, 1.0) == 1.0
    # a smooth metal under a light of angular radius 0.1 gets a lobe ~ the reflection's width
    a = maths.widened_alpha(0.0, 0.1, roughness_floor=0.0)
    n = 2 / a**2 - 2
    half_width = math.acos(0.5 ** (1 / n))  # N·H angle where the lobe halves
    assert 0.02 < half_width < 0.1


def test_dielectric_f0_from_ior():
    assert maths.dielectric_f0(1.5) == pytest.approx(0.04)
    assert maths.dielectric_f0(1.0) == 0.0
    assert maths.dielectric_f0(1.33) == pytest.approx((0.33 / 2.33) ** 2)
    d, s, _ = maths.metal_rough_to_spec_gloss(np.array([0.5, 0.5, 0.5]), 0.0, 0.5, f0_dielectric=0.0)
    np.testing.assert_allclose(s, 0.0)
    np.testing.assert_allclose(d, 0.5)


# --------------------------------------------------------------------------- GGX (shading.model = "ggx")


def _hemisphere_grid(n_theta=2000, n_phi=256):
    theta = (np.arange(n_theta) + 0.5) / n_theta * (math.pi / 2)
    phi = (np.arange(n_phi) + 0.5) / n_phi * (2 * math.pi)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    dirs = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
    dw = np.sin(t) * (math.pi / 2 / n_theta) * (2 * math.pi / n_phi)
    return dirs, dw


@pytest.mark.parametrize("alpha", [0.05, 0.2, 0.5, 1.0])
def test_ggx_ndf_projected_area_is_one(alpha):
    # ∫ D(h) (N·h) dω_h = 1: the microfacets' projected area is the macro surface's.
    theta = np.linspace(0.0, math.pi / 2, 400001)
    f = maths.ggx_ndf(np.cos(theta), alpha) * np.cos(theta) * np.sin(theta) * 2 * math.pi
    assert np.trapezoid(f, theta) == pytest.approx(1.0, abs=2e-4)


def test_smith_g1_matches_the_tangent_form():
    c = np.linspace(0.01, 1.0, 50)
    for alpha in (0.1, 0.5, 1.0):
        tan2 = (1.0 - c * c) / (c * c)
        np.testing.assert_allclose(maths.smith_g1(c, alpha), 2.0 / (1.0 + np.sqrt(1.0 + alpha**2 * tan2)), rtol=1e-12)
    assert maths.smith_g1(1.0, 0.7) == pytest.approx(1.0)  # no masking at normal incidence
    assert maths.smith_g1(0.2, 0.01) == pytest.approx(1.0, abs=1e-3)  # a mirror masks nothing


@pytest.mark.parametrize("roughness", [0.2, 0.5, 0.8])
def test_ggx_specular_lobe_conserves_energy(roughness):
    # Directional albedo of the specular lobe with F = 1 (f0 = 1, no diffuse)
    # never exceeds 1. At normal incidence a microfacet tilted by more than 45°
    # reflects below the horizon, so the albedo is at most the share of
    # D(h)(N·h) within 45°, tan²45° / (α² + tan²45°) = 1 / (1 + α²) (GGX's CDF),
    # and masking G1(L) only takes a little more.
    dirs, dw = _hemisphere_grid()
    a = roughness**2
    for theta_v in (0.0, 0.6, 1.2):
        v = np.array([math.sin(theta_v), 0.0, math.cos(theta_v)])
        h = dirs + v
        h /= np.linalg.norm(h, axis=-1, keepdims=True)
        ndl, ndh = dirs[..., 2], h[..., 2]
        ndv = v[2]
        f = maths.ggx_ndf(ndh, a) * maths.smith_g1(ndl, a) * maths.smith_g1(ndv, a) / (4 * ndl * ndv)
        albedo = float((f * ndl * dw).sum())
        assert 0.0 < albedo <= 1.0 + 2e-3, (roughness, theta_v, albedo)
        if theta_v == 0.0:
            bound = 1.0 / (1.0 + a * a)
            assert 0.75 * bound < albedo <= bound + 2e-3, (roughness, albedo, bound)


def test_ggx_brdf_closed_form_and_limits():
    n = np.array([0.0, 0.0, 1.0])
    # A purely diffuse, rough material at normal incidence: Burley's factor at
    # N·L = N·V = 1 is 1 + R_R (R_R - 1) * 0 = 1, so f = kd / π.
    f = maths.ggx_brdf(n, n, n, kd=(0.5, 0.5, 0.5), f0=(0.0, 0.0, 0.0), roughness=1.0)
    np.testing.assert_allclose(f, 0.5 / math.pi, rtol=1e-9)
    # The specular peak (h = n) of a dielectric: F0 D(1) G1 G1 / 4 with D(1) = 1 / (π α²).
    l = np.array([math.sin(0.5), 0.0, math.cos(0.5)])
    v = np.array([-math.sin(0.5), 0.0, math.cos(0.5)])
    r = 0.4
    a = r * r
    expected = 0.04 / (math.pi * a * a) * maths.smith_g1(l[2], a) ** 2 / (4 * l[2] * v[2])
    got = maths.ggx_brdf(n, l, v, kd=(0.0, 0.0, 0.0), f0=(0.04, 0.04, 0.04), roughness=r, fresnel=False)
    np.testing.assert_allclose(got, expected, rtol=1e-9)


# --------------------------------------------------------------------------- GTAO


def test_gtao_open_hemisphere_averages_to_one():
    # Average over slice directions of |n_p| (cos g + g sin g) is the whole
    # cosine-weighted hemisphere, 1, for any normal (view vector along the axis).
    phi = (np.arange(20000) + 0.5) / 20000 * math.pi
    for n in ([0.0, 0.0, 1.0], [0.3, -0.5, 0.8], [0.9, 0.1, 0.2]):
        n = np.asarray(n) / np.linalg.norm(n)
        assert maths.gtao_open_slice(n, [0.0, 0.0, 1.0], phi).mean() == pytest.approx(1.0, abs=1e-6)
    # Off-axis the screen-space slice angles are not uniform about v: a small
    # bias that gtao.glsl's ratio to this weight cancels.
    v = np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0])
    assert maths.gtao_open_slice([0.3, -0.5, 0.8] / np.linalg.norm([0.3, -0.5, 0.8]), v, phi).mean() == pytest.approx(1.0, abs=0.01)


def test_gtao_arc_is_the_slice_integral():
    # arc(h, g) = ∫_0^h cos(t - g) |sin t| dt, on both sides of the view vector.
    for g in (-0.7, 0.0, 0.4):
        for h in (-1.2, -0.3, 0.5, g + math.pi / 2):
            t = np.linspace(0.0, h, 200001)
            num = abs(np.trapezoid(np.cos(t - g) * np.abs(np.sin(t)), t))
            assert maths.gtao_arc(h, g) == pytest.approx(num, abs=1e-8)


def test_crease_ao_closed_form():
    assert maths.crease_ao(0.0, 0.5) == pytest.approx(0.5)
    assert maths.crease_ao(0.5, 0.5) == pytest.approx(1.0)
    assert maths.crease_ao(2.0, 0.5) == 1.0
    # Monte Carlo over cosine-weighted directions
    rng = np.random.default_rng(1)
    u = rng.random((400000, 2))
    r, a = np.sqrt(u[:, 0]), 2 * math.pi * u[:, 1]
    x, z = r * np.cos(a), np.sqrt(1 - r * r)
    for dist in (0.1, 0.25, 0.4):
        # towards the wall (+x) the ray reaches it after dist / x; blocked when < R
        blocked = (x > 0) & (dist / np.maximum(x, 1e-12) < 0.5)
        assert maths.crease_ao(dist, 0.5) == pytest.approx(1.0 - blocked.mean(), abs=3e-3)
    assert z.min() >= 0.0


def test_flip_invalid_normal_mirrors_only_normals_facing_away():
    n = np.array([0.0, 0.0, 1.0])
    eye = np.array([0.0, -1.0, 1.0])  # 45° from the normal, on the -y side
    towards = maths.flip_invalid_normal([0.0, -0.6, 0.8], n, eye)
    np.testing.assert_allclose(towards, [0.0, -0.6, 0.8])  # faces the eye: kept
    away = maths.flip_invalid_normal([0.0, 0.8, 0.6], n, eye)  # dot with the eye direction < 0
    np.testing.assert_allclose(away, [0.0, -0.8, 0.6], atol=1e-12)  # tangential part negated
    assert np.dot(away, eye) > 0.0


def test_normal_map_shadowing_limits():
    z = np.array([0.0, 0.0, 1.0])
    l = np.array([math.sin(1.2), 0.0, math.cos(1.2)])
    # no normal map: exactly 1 whatever the light
    assert maths.normal_map_shadowing(z, z, l) == 1.0
    # the closed form at a known point: tilt 60° (tan² = 3, α² = 3/8), light at 1.2 rad
    ns = np.array([math.sin(math.pi / 3), 0.0, 0.5])
    expect = 2.0 / (1.0 + math.sqrt(1.0 + 0.375 * math.tan(1.2) ** 2))
    assert maths.normal_map_shadowing(ns, z, l) == pytest.approx(expect, rel=1e-12)
    # the light overhead is never shadowed; a light under the smooth horizon lights nothing
    assert maths.normal_map_shadowing(ns, z, z) == pytest.approx(1.0)
    assert maths.normal_map_shadowing(ns, z, [math.sin(1.7), 0.0, math.cos(1.7)]) == 0.0
    # a light disk straddling the horizon: linear share above it
    sin_a = 0.2
    half = maths.normal_map_shadowing(ns, z, [1.0, 0.0, 0.0], sin_a=sin_a)
    assert 0.0 < half < 0.5
    # monotone: the larger the tilt, the darker the grazing light
    tilts = np.radians([5.0, 20.0, 40.0, 60.0, 80.0])
    g = [maths.normal_map_shadowing(np.array([math.sin(t), 0.0, math.cos(t)]), z, l) for t in tilts]
    assert all(a > b for a, b in zip(g, g[1:])) and g[0] > 0.998


def test_disk_share_above_is_the_circular_segment():
    a = 0.05
    assert maths.disk_share_above(0.0, a) == pytest.approx(0.5)
    assert maths.disk_share_above(-a, a) == 1.0 and maths.disk_share_above(-3 * a, a) == 1.0
    assert maths.disk_share_above(a, a) == pytest.approx(0.0, abs=1e-12) and maths.disk_share_above(2 * a, a) == 0.0
    # symmetric: the share above +d is the share below -d
    d = np.linspace(-a, a, 11)
    np.testing.assert_allclose(maths.disk_share_above(d, a) + maths.disk_share_above(-d, a), 1.0, atol=1e-12)
    # against sampling the disk uniformly
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1.0, 1.0, (400_000, 2))
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= 1.0] * a
    for off in (-0.7 * a, -0.2 * a, 0.35 * a, 0.9 * a):
        assert maths.disk_share_above(off, a) == pytest.approx((pts[:, 1] > off).mean(), abs=3e-3)
