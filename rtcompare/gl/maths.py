"""Pure maths of the GL renderer, testable without a GL context.

Everything the shaders compute from settings (the Blinn-Phong exponent, the
metal/rough conversion, the PCSS penumbra, the tap patterns, the light frusta)
is written here once in numpy; the shaders receive the results as uniforms or
defines, and the tests check these functions against closed forms.
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: F0 of a dielectric in the glTF metal/rough model (ior 1.5).
DIELECTRIC_F0 = 0.04


def dielectric_f0(ior: float) -> float:
    """Normal-incidence Fresnel reflectance ((ior − 1)/(ior + 1))² of a dielectric.

    ior 1.5 gives 0.04, glTF's fixed value; KHR_materials_ior generalises the
    metal/rough model this way, and the Mitsuba side derives ``principled``'s
    ``specular`` from the same ior, so both renderers reflect the same F0.
    """
    return ((float(ior) - 1.0) / (float(ior) + 1.0)) ** 2
#: Denominator floor of the glTF spec/gloss conversion.
SPEC_GLOSS_EPS = 1e-6
#: Rec. 709 luminance weights (same as :func:`rtcompare.color.luminance`), used to weight visibility.
LUMINANCE_WEIGHTS = (0.2126, 0.7152, 0.0722)


# --------------------------------------------------------------------------- shading


def blinn_phong_exponent(roughness, *, roughness_floor: float = 0.02, exponent_min: float = 1.0, exponent_max: float = 16384.0):
    """Blinn-Phong exponent n from perceptual roughness.

    α = roughness², n = 2/α² − 2 (Walter et al. 2007's Beckmann ↔ Phong
    correspondence), roughness first raised to ``roughness_floor`` and n clamped to
    [exponent_min, exponent_max].

    Parameters
    ----------
    roughness : float or (...) array, in [0, 1]

    Returns
    -------
    float or (...) float64
    """
    r = np.maximum(np.asarray(roughness, dtype=np.float64), roughness_floor)
    alpha = r * r
    n = 2.0 / np.maximum(alpha * alpha, 1e-30) - 2.0
    out = np.clip(n, exponent_min, exponent_max)
    return float(out) if out.ndim == 0 else out


def blinn_phong_lobe(n_dot_h, exponent):
    """Normalised Blinn-Phong specular lobe (n + 8)/(8π)·(N·H)^n, 1/sr."""
    n = np.asarray(exponent, dtype=np.float64)
    return (n + 8.0) / (8.0 * math.pi) * np.power(np.maximum(np.asarray(n_dot_h, dtype=np.float64), 0.0), n)


def metal_rough_to_spec_gloss(base_color, metallic, roughness, f0_dielectric=DIELECTRIC_F0):
    """glTF metal/rough → spec/gloss conversion (KHR_materials_pbrSpecularGlossiness appendix).

    F0 = mix(0.04, base, metallic);
    diffuse = base·(1 − 0.04)·(1 − metallic) / max(1 − max(F0), ε);
    glossiness = 1 − roughness.

    The spec/gloss model reflects ``diffuse·(1 − max(F0))`` diffusely, so the
    diffuse albedo the shader uses is :func:`effective_diffuse` of these values,
    i.e. ``base·0.96·(1 − metallic)``.

    Parameters
    ----------
    base_color : (..., 3) float, linear RGB
    metallic, roughness : float or (...) float

    Returns
    -------
    diffuse : (..., 3) float64
    specular : (..., 3) float64, F0
    glossiness : (...) float64
    """
    base = np.asarray(base_color, dtype=np.float64)
    m = np.asarray(metallic, dtype=np.float64)[..., None]
    f0 = f0_dielectric * (1.0 - m) + base * m
    diffuse = base * (1.0 - f0_dielectric) * (1.0 - m) / np.maximum(1.0 - f0.max(axis=-1, keepdims=True), SPEC_GLOSS_EPS)
    gloss = 1.0 - np.asarray(roughness, dtype=np.float64)
    return diffuse, f0, gloss


def effective_diffuse(diffuse, specular):
    """Diffuse albedo of the spec/gloss model: diffuse·(1 − max(F0)), (..., 3)."""
    d = np.asarray(diffuse, dtype=np.float64)
    s = np.asarray(specular, dtype=np.float64)
    return d * (1.0 - s.max(axis=-1, keepdims=True))


# --------------------------------------------------------------------------- shadows


def pcss_penumbra_width(d_receiver, d_blocker, light_size):
    """PCSS penumbra width at the receiver, w = (d_r − d_b)·W_light / d_b (Fernando 2005).

    Parameters
    ----------
    d_receiver, d_blocker : float or array, metres from the light (d_b > 0)
    light_size : float, metres — the light's diameter

    Returns
    -------
    float or array, metres (0 where the blocker is at or behind the receiver)
    """
    dr = np.asarray(d_receiver, dtype=np.float64)
    db = np.asarray(d_blocker, dtype=np.float64)
    w = np.maximum(dr - db, 0.0) * light_size / db
    return float(w) if w.ndim == 0 else w


def pcss_filter_radius_tangent(d_receiver, d_blocker, light_radius):
    """Radius of the PCSS filter in tangent units of a perspective/cube shadow map.

    The penumbra half-width w/2 seen from the light at the receiver's distance:
    (w/2)/d_r = r·(d_r − d_b)/(d_b·d_r). Filtering a disk of this radius in the
    map averages exactly the part of the light disk a planar blocker hides.
    """
    return pcss_penumbra_width(d_receiver, d_blocker, 2.0 * light_radius) / 2.0 / np.asarray(d_receiver, dtype=np.float64)


def distant_penumbra_width(depth_difference, angle_degrees):
    """Penumbra width behind a blocker for a light of angular diameter θ: Δd·2·tan(θ/2), metres."""
    return np.maximum(np.asarray(depth_difference, dtype=np.float64), 0.0) * 2.0 * math.tan(math.radians(angle_degrees) / 2.0)


def poisson_disk(n: int, seed: int = 0, candidates: int = 32) -> np.ndarray:
    """``n`` well-spread points in the unit disk (Mitchell's best-candidate sampling).

    Deterministic for a given ``seed``; sorted by radius so that a prefix of
    the taps covers the centre first.

    Returns
    -------
    (n, 2) float32 in the unit disk
    """
    if n < 1:
        raise ValueError("poisson_disk: n must be >= 1")
    rng = np.random.default_rng(seed)
    pts = np.zeros((0, 2))
    for _ in range(n):
        r = np.sqrt(rng.random(candidates))
        a = rng.random(candidates) * 2.0 * math.pi
        cand = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        if len(pts) == 0:
            best = cand[np.argmin(np.linalg.norm(cand, axis=1))]
        else:
            # Distance to the existing points, capped by 3× the distance to the
            # rim: plain best-candidate piles points onto the rim (mean r² ≈ 0.6),
            # this keeps the radial density close to uniform (mean r² ≈ 0.5).
            d = np.linalg.norm(cand[:, None, :] - pts[None, :, :], axis=2).min(axis=1)
            d = np.minimum(d, 3.0 * (1.0 - np.linalg.norm(cand, axis=1)) + 1e-3)
            best = cand[np.argmax(d)]
        pts = np.vstack([pts, best])
    order = np.argsort(np.linalg.norm(pts, axis=1), kind="stable")
    return pts[order].astype(np.float32)


def vogel_disk(n: int) -> np.ndarray:
    """``n`` points of the golden-angle (Vogel) spiral, uniform in the unit disk, (n, 2) float32."""
    if n < 1:
        raise ValueError("vogel_disk: n must be >= 1")
    i = np.arange(n, dtype=np.float64)
    r = np.sqrt((i + 0.5) / n)
    a = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1).astype(np.float32)


def sobol_2d(n: int) -> np.ndarray:
    """(n, 2) float32: the first n points of the two-dimensional Sobol' sequence.

    The ray-traced shadows' samples of the light (``u_rt_taps``), rotated per
    pixel (Cranley-Patterson). Every prefix of 2^m points is a (0, m, 2)-net:
    one point in each of the 2^m elementary intervals of any shape, so the
    first rays of any power-of-two count already cover the light evenly. Dimension 1
    is the base-2 radical inverse; dimension 2 uses the direction numbers of
    the polynomial x + 1 (v_1 = 1/2, v_i = v_{i-1} xor v_{i-1} / 2).
    """
    v = np.zeros(32, dtype=np.uint64)
    v[0] = 1 << 31
    for i in range(1, 32):
        v[i] = v[i - 1] ^ (v[i - 1] >> np.uint64(1))
    out = np.zeros((n, 2), dtype=np.float64)
    for k in range(n):
        x = y = 0
        for bit in range(32):
            if (k >> bit) & 1:
                x ^= 1 << (31 - bit)
                y ^= int(v[bit])
        out[k] = (x / 2.0**32, y / 2.0**32)
    return out.astype(np.float32)


def shadow_kernel(kind: str, n: int) -> np.ndarray:
    """The tap pattern named by ``shadows.kernel``: ``"poisson"`` or ``"rotated_disk"``, (n, 2) float32."""
    if kind == "poisson":
        return poisson_disk(n)
    if kind == "rotated_disk":
        return vogel_disk(n)
    raise ValueError(f"unknown kernel {kind!r}")


# --------------------------------------------------------------------------- SSAO


def cosine_hemisphere_kernel(n: int) -> np.ndarray:
    """``n`` cosine-distributed directions on the +Z hemisphere (Malley's method on a Vogel disk).

    Averaging a binary visibility over these directions estimates the
    cosine-weighted hemisphere visibility (the reference AO).

    Returns
    -------
    (n, 3) float32 unit vectors with z > 0
    """
    d = vogel_disk(n).astype(np.float64)
    z = np.sqrt(np.maximum(1.0 - (d * d).sum(axis=1), 1e-6))
    v = np.concatenate([d, z[:, None]], axis=1)
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def noise_tile(size: int) -> np.ndarray:
    """(size, size) float32 in (0, 1): an interleaved (Bayer-like) ordering of size² values.

    Used for the per-pixel rotation of the SSAO kernel: each value appears once
    per tile, neighbours differ a lot, so a blur of the tile's width averages
    every rotation.
    """
    order = _bayer(size)
    return ((order + 0.5) / (size * size)).astype(np.float32)


def _bayer(size: int) -> np.ndarray:
    if size == 1:
        return np.zeros((1, 1))
    if size & (size - 1) == 0:
        m = np.zeros((1, 1))
        while m.shape[0] < size:
            m = np.block([[4 * m, 4 * m + 2], [4 * m + 3, 4 * m + 1]])
        return m
    # Non power of two: a permutation with a large stride keeps neighbours apart.
    k = np.arange(size * size)
    stride = next(s for s in range(int(size * size * 0.618), size * size * 2) if math.gcd(s, size * size) == 1)
    return ((k * stride) % (size * size)).reshape(size, size).astype(np.float64)


# --------------------------------------------------------------------------- light frusta


def perspective(fov_y_degrees: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL clip-from-view perspective matrix: the camera's, :func:`rtcompare.scene.model.perspective_matrix`."""
    from ..scene.model import perspective_matrix

    return perspective_matrix(fov_y_degrees, aspect, near, far)


def orthographic(left: float, right: float, bottom: float, top: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL clip-from-view orthographic matrix."""
    m = np.eye(4)
    m[0, 0] = 2.0 / (right - left)
    m[1, 1] = 2.0 / (top - bottom)
    m[2, 2] = -2.0 / (far - near)
    m[0, 3] = -(right + left) / (right - left)
    m[1, 3] = -(top + bottom) / (top - bottom)
    m[2, 3] = -(far + near) / (far - near)
    return m


def view_from_basis(eye, forward, up) -> np.ndarray:
    """(4, 4) view-from-world for a camera at ``eye`` looking along ``forward`` (camera -Z)."""
    f = np.asarray(forward, dtype=np.float64)
    f = f / np.linalg.norm(f)
    u0 = np.asarray(up, dtype=np.float64)
    r = np.cross(f, u0)
    r = r / np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = r, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, dtype=np.float64)
    return m


def cube_face_bases() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up vectors of the six cube-map faces, each (6, 3) float32.

    Face index = 2·axis + (1 if the major component is negative else 0). The
    shader selects a face by a direction's major axis and maps it to the
    face's [0, 1]² as uv = (dot(d, right), dot(d, up)) / dot(d, forward) · ½ + ½,
    which is exactly what rendering the face with :func:`cube_face_view` and a
    90° perspective produces; the GLSL receives these arrays as uniforms so the
    convention lives only here.
    """
    return tuple(a.copy() for a in _cube_face_bases())


@functools.lru_cache(maxsize=1)
def _cube_face_bases() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # every light pass and cube face asks: built once (cube_face_bases hands out copies)
    fwd, right, up = [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            f = np.zeros(3)
            f[axis] = sign
            u = np.array([0.0, 1.0, 0.0]) if axis != 1 else np.array([0.0, 0.0, 1.0])
            r = np.cross(f, u)
            u = np.cross(r, f)
            fwd.append(f)
            right.append(r)
            up.append(u)
    return (np.array(fwd, np.float32), np.array(right, np.float32), np.array(up, np.float32))


def cube_face_view(position, face: int) -> np.ndarray:
    """(4, 4) view-from-world of cube face ``face`` for a light at ``position``."""
    f, _, u = cube_face_bases()
    return view_from_basis(position, f[face], u[face])


def cube_face_uv(direction) -> tuple[int, np.ndarray]:
    """Face index and uv in [0, 1]² of a direction, the CPU twin of the shader's lookup."""
    d = np.asarray(direction, dtype=np.float64)
    axis = int(np.argmax(np.abs(d)))
    face = 2 * axis + (1 if d[axis] < 0 else 0)
    f, r, u = cube_face_bases()
    z = float(d @ f[face])
    return face, np.array([d @ r[face] / z, d @ u[face] / z]) * 0.5 + 0.5


def ortho_light_frame(direction, bounds) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """An orthographic light frame for a DistantLight fitted to the scene bounds.

    Parameters
    ----------
    direction : (3,) float — direction the light travels
    bounds : (2, 3) float — scene AABB, metres

    Returns
    -------
    view : (4, 4) view-from-world (camera -Z along ``direction``)
    proj : (4, 4) clip-from-view covering the bounds (square, so texels are square)
    extent : float — side of the square map, metres
    near, far : float — depth range along ``direction`` (metres from the view origin)
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    lo, hi = np.asarray(bounds, dtype=np.float64)
    centre = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-3)
    up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
    eye = centre - d * (radius * 2.0)
    view = view_from_basis(eye, d, up)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    cv = corners @ view[:3, :3].T + view[:3, 3]
    half = float(max(np.abs(cv[:, 0]).max(), np.abs(cv[:, 1]).max())) * 1.01 + 1e-4
    near = max(float((-cv[:, 2]).min()) - 0.01 * radius, 1e-4)
    far = float((-cv[:, 2]).max()) + 0.01 * radius
    proj = orthographic(-half, half, -half, half, near, far)
    return view, proj, 2.0 * half, near, far


def point_triangle_distance(p, a, b, c) -> np.ndarray:
    """Distance from point ``p`` (3,) to each triangle (a, b, c), each (T, 3); (T,) float64.

    Closest-point regions after Ericson, *Real-Time Collision Detection* §5.1.5,
    vectorised over triangles.
    """
    p = np.asarray(p, dtype=np.float64)
    a, b, c = (np.asarray(x, dtype=np.float64) for x in (a, b, c))
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(1), (ac * ap).sum(1)
    bp = p - b
    d3, d4 = (ab * bp).sum(1), (ac * bp).sum(1)
    cp = p - c
    d5, d6 = (ab * cp).sum(1), (ac * cp).sum(1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        closest = a + ab * v[:, None] + ac * w[:, None]  # interior
        # edge regions
        t_ab = np.clip(np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0), 0, 1)
        t_ac = np.clip(np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0), 0, 1)
        t_bc = np.clip(np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    on_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    closest = np.where(on_bc[:, None], b + (c - b) * t_bc[:, None], closest)
    closest = np.where(on_ac[:, None], a + ac * t_ac[:, None], closest)
    closest = np.where(on_ab[:, None], a + ab * t_ab[:, None], closest)
    closest = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, closest)
    closest = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, closest)
    closest = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, closest)
    return np.linalg.norm(closest - p, axis=1)


def blocker_search_kernel(kind: str, n: int) -> np.ndarray:
    """Taps of the PCSS blocker search: the shadow kernel with radii squared, (n, 2) float32.

    A blocker only counts inside the receiver's cone to the light, whose radius
    in the map shrinks as the blocker nears the receiver; the search region is
    sized for the farthest possible blocker. Squaring the radii makes the tap
    count within radius ρ of the centre grow like ρ instead of ρ², so contact
    blockers (small cones) are still found.
    """
    k = shadow_kernel(kind, n).astype(np.float64)
    return (k * np.linalg.norm(k, axis=1, keepdims=True)).astype(np.float32)


def _positive_linear_integral(alpha, beta, v1, v2):
    """∫ max(0, α + β v) dv over [v1, v2] (arrays broadcast)."""
    safe = np.where(beta == 0.0, 1.0, beta)
    v0 = -alpha / safe
    lo = np.where(beta > 0.0, np.maximum(v1, v0), v1)
    hi = np.where(beta < 0.0, np.minimum(v2, v0), v2)
    lin = alpha * (hi - lo) + 0.5 * beta * (hi * hi - lo * lo)
    flat = np.maximum(alpha, 0.0) * (v2 - v1)
    return np.where(beta == 0.0, flat, np.where(hi > lo, lin, 0.0))


def facet_visibility(shading_normal, face_normal, to_light, sin_a, strips: int = 8) -> np.ndarray:
    """Share of a light's irradiance that reaches a receiver from above its own triangle's plane.

    The irradiance is weighted by the smooth (interpolated) normal, as the
    references weight it, while a shadow ray leaving below the flat triangle's
    plane enters the surface: near the terminator of a tessellated curved
    surface the triangle shadows its own pixel. ``facet_visibility()`` in
    shaders/shadow_lookup.glsl computes the same integral.

    Parameters
    ----------
    shading_normal, face_normal, to_light : (..., 3) float
        Unit vectors, world space.
    sin_a : float or (...) float
        Sine of the light's angular radius.
    strips : int
        Strips of the light's disk, each integrated exactly across the
        triangle's horizon.

    Returns
    -------
    (...) float64 in [0, 1]
        1 where the light is wholly above the triangle's plane, 0 where it is
        wholly below, else ∫ max(0, nₛ·d)·[n_f·d > 0] / ∫ max(0, nₛ·d) over
        the light's disk, d = l + tan(a)·(u ê + v f̂) with f̂ along the face
        normal's part across the disk.

    Notes
    -----
    Both cosines are linear on the disk. Along each strip (fixed u) the
    integral is closed-form, up to the triangle's horizon v = −n_f·l / |g|;
    the strips are placed at u = sin θ for θ evenly spaced in (−π/2, π/2), so
    that the sum over u is a smooth midpoint rule. A flat-shaded receiver
    (nₛ = n_f) is exactly 1: both integrals stop at the same v.
    """
    ns = np.asarray(shading_normal, dtype=np.float64)
    nf = np.asarray(face_normal, dtype=np.float64)
    l = np.asarray(to_light, dtype=np.float64)
    sa = np.asarray(sin_a, dtype=np.float64)
    ref = np.where(np.abs(l[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    e1 = np.cross(l, ref)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(l, e1)
    tan_a = sa / np.sqrt(np.maximum(1.0 - sa * sa, 1e-8))
    dot = lambda a, b: np.sum(a * b, axis=-1)
    cg, cs = dot(nf, l), dot(ns, l)
    gx, gy = tan_a * dot(nf, e1), tan_a * dot(nf, e2)
    glen = np.maximum(np.hypot(gx, gy), 1e-12)
    fx, fy = gx / glen, gy / glen  # f: across the disk along the face normal
    sx, sy = tan_a * dot(ns, e1), tan_a * dot(ns, e2)
    a_u = sx * -fy + sy * fx  # the smooth cosine's slope along u (perpendicular to f)
    b_v = sx * fx + sy * fy   # ... and along v (f)
    t = -cg / glen            # the triangle's horizon on v
    all_w = np.zeros(np.broadcast(cg, cs).shape)
    lit_w = np.zeros_like(all_w)
    for k in range(strips):
        th = -0.5 * math.pi + (k + 0.5) * math.pi / strips
        u, h = math.sin(th), math.cos(th)
        alpha = cs + a_u * u
        all_w = all_w + h * _positive_linear_integral(alpha, b_v, -h, h)
        lit_w = lit_w + h * _positive_linear_integral(alpha, b_v, np.clip(t, -h, h), h)
    # no part above the smooth horizon: a whole answer for the sliver that is
    frac = np.where(all_w > 0.0, lit_w / np.where(all_w > 0.0, all_w, 1.0), (cg >= cs).astype(np.float64))
    return np.clip(np.where(cg >= sa, 1.0, np.where(cg <= -sa, 0.0, frac)), 0.0, 1.0)


def flip_invalid_normal(shading_normal, smooth_normal, to_eye) -> np.ndarray:
    """A normal-mapped shading normal, mirrored about the smooth normal where it faces away from the eye.

    The references' ``normalmap`` (Mitsuba 3.7.1 and later,
    ``flip_invalid_normals``, after Schüssler et al. 2017) negates the
    tangential part of a perturbed normal when it and the smooth normal lie on
    different sides of the view direction; ``gbuffer.glsl`` does the same.

    Parameters
    ----------
    shading_normal, smooth_normal : (..., 3) float
        Unit vectors, world space: the normal-mapped and the interpolated normal.
    to_eye : (..., 3) float
        From the surface point towards the eye (any length).

    Returns
    -------
    (..., 3) float64
        The shading normal, unit length.
    """
    ns = np.asarray(shading_normal, dtype=np.float64)
    n = np.asarray(smooth_normal, dtype=np.float64)
    e = np.asarray(to_eye, dtype=np.float64)
    flip = (np.sum(e * n, axis=-1) * np.sum(e * ns, axis=-1) <= 0.0)[..., None]
    mirrored = 2.0 * np.sum(ns * n, axis=-1, keepdims=True) * n - ns
    out = np.where(flip, mirrored, ns)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def normal_map_shadowing(shading_normal, smooth_normal, to_light, sin_a=0.0) -> np.ndarray:
    """The bump-terminator shadowing factor of a normal-mapped surface, in [0, 1].

    Conty Estevez, Lecocq and Stein 2019 ("A Microfacet-Based Shadowing
    Function to Solve the Bump Terminator Problem", Ray Tracing Gems ch. 12),
    as the references' ``normalmap`` applies it (``use_shadowing_function``):
    the tilt θ_p of the shading normal from the smooth one sets a roughness
    α² = min(tan²θ_p / 8, 1), and a light at θ_l from the smooth normal is
    shadowed by G = 2 / (1 + √(1 + α² tan²θ_l)). Times the share of the
    light's disk (angular radius asin(sin_a), linear across it) above the
    smooth normal's horizon: below it the references' normal map lights
    nothing. ``terminator()`` in ``lighting.glsl`` is the same function.

    Parameters
    ----------
    shading_normal, smooth_normal, to_light : (..., 3) float
        Unit vectors, world space.
    sin_a : float or (...) float
        Sine of the light's angular radius (0: a point or a direction).

    Returns
    -------
    (...) float64
        1 where the shading normal is the smooth one (no normal map).
    """
    ns = np.asarray(shading_normal, dtype=np.float64)
    n = np.asarray(smooth_normal, dtype=np.float64)
    l = np.asarray(to_light, dtype=np.float64)
    sin_a = np.asarray(sin_a, dtype=np.float64)
    cp = np.clip(np.sum(ns * n, axis=-1), -1.0, 1.0)
    cl = np.sum(n * l, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        above = np.where(sin_a > 1e-4, np.clip((cl + sin_a) / (2.0 * np.maximum(sin_a, 1e-4)), 0.0, 1.0), (cl > 0.0).astype(np.float64))
    alpha2 = np.minimum(0.125 * (1.0 - cp * cp) / np.maximum(cp * cp, 1e-12), 1.0)
    c2 = np.maximum(cl * cl, 1e-12)
    g = 2.0 / (1.0 + np.sqrt(1.0 + alpha2 * (1.0 - c2) / c2))
    return np.where(np.all(ns == n, axis=-1), 1.0, above * g)


def disk_share_above(offset, radius) -> np.ndarray:
    """Share of a disk above a chord: the visible part of a light behind a straight horizon.

    The light's disk has angular radius ``radius``; the horizon is a straight
    line ``offset`` above its centre (negative: below), both in radians and
    small enough that the disk is flat. ``disk_share_above()`` in
    ``lighting.glsl`` (the screen-space horizon shadows) is the same
    circular-segment area, (acos x − x √(1 − x²)) / π with x = offset / radius.

    Parameters
    ----------
    offset, radius : float or (...) float, radians

    Returns
    -------
    (...) float64 in [0, 1]: 1 with the horizon under the disk, ½ through its centre.
    """
    x = np.clip(np.asarray(offset, dtype=np.float64) / np.asarray(radius, dtype=np.float64), -1.0, 1.0)
    return (np.arccos(x) - x * np.sqrt(1.0 - x * x)) / math.pi


def widened_alpha(roughness, angular_radius, *, roughness_floor: float = 0.02):
    """GGX-style α = roughness² widened by half a light's angular radius, capped at 1.

    Karis 2013 ("Real Shading in Unreal Engine 4"): a normalised lobe of width
    α + θ/2 spreads a point light's energy over roughly the reflection of a
    light of angular radius θ (radius/distance, or tan of a distant light's
    half angle). The shader applies this before :func:`blinn_phong_exponent`'s
    mapping n = 2/α² − 2 when ``shading.light_size_widening`` is on.
    """
    r = np.maximum(np.asarray(roughness, dtype=np.float64), roughness_floor)
    out = np.minimum(r * r + 0.5 * np.asarray(angular_radius, dtype=np.float64), 1.0)
    return float(out) if out.ndim == 0 else out


# --------------------------------------------------------------------------- GGX


def ggx_ndf(n_dot_h, alpha):
    """GGX (Trowbridge-Reitz) normal distribution D(h) = α² / (π ((N·H)² (α² − 1) + 1)²), 1/sr.

    Normalised so that ∫ D(h) (N·H) dω_h = 1 over the hemisphere (Walter et al. 2007).

    Parameters
    ----------
    n_dot_h : float or array, cosine of the half vector's angle to the normal
    alpha : float or array, α = roughness²
    """
    c = np.maximum(np.asarray(n_dot_h, dtype=np.float64), 0.0)
    a2 = np.asarray(alpha, dtype=np.float64) ** 2
    d = c * c * (a2 - 1.0) + 1.0
    return a2 / (math.pi * d * d)


def smith_g1(n_dot_x, alpha):
    """Smith masking of GGX for one direction, 2 (N·X) / (N·X + √(α² + (1 − α²)(N·X)²)).

    The same as 2 / (1 + √(1 + α² tan²θ)); the shader uses this form, and the
    separable G = G1(L) G1(V) that Mitsuba's microfacet BSDFs use.
    """
    c = np.maximum(np.asarray(n_dot_x, dtype=np.float64), 1e-12)
    a2 = np.asarray(alpha, dtype=np.float64) ** 2
    return 2.0 * c / (c + np.sqrt(a2 + (1.0 - a2) * c * c))


def schlick_fresnel(f0, cos_theta):
    """Schlick's Fresnel F0 + (1 − F0)(1 − cosθ)⁵; ``f0`` (..., 3) or scalar."""
    f = np.asarray(f0, dtype=np.float64)
    w = (1.0 - np.clip(np.asarray(cos_theta, dtype=np.float64), 0.0, 1.0)) ** 5
    return f + (1.0 - f) * (w[..., None] if f.ndim and np.ndim(w) else w)


def burley_diffuse(n_dot_l, n_dot_v, l_dot_h, roughness):
    """Burley 2012 ("Physically Based Shading at Disney") diffuse factor, × kd/π for the BRDF.

    (1 − ½F_L)(1 − ½F_V) + R_R (F_L + F_V + F_L F_V (R_R − 1)), F_X = (1 − N·X)⁵,
    R_R = 2 roughness (L·H)²: the diffuse lobe of the principled BSDF (Mitsuba's
    ``principled`` without sheen, subsurface flatness 0).
    """
    fl = (1.0 - np.asarray(n_dot_l, dtype=np.float64)) ** 5
    fv = (1.0 - np.asarray(n_dot_v, dtype=np.float64)) ** 5
    rr = 2.0 * np.asarray(roughness, dtype=np.float64) * np.asarray(l_dot_h, dtype=np.float64) ** 2
    return (1.0 - 0.5 * fl) * (1.0 - 0.5 * fv) + rr * (fl + fv + fl * fv * (rr - 1.0))


def ggx_brdf(n, l, v, kd, f0, roughness, *, roughness_floor: float = 0.02, fresnel: bool = True):
    """The ``shading.model = "ggx"`` BRDF, the CPU twin of lighting.glsl, 1/sr.

    f = kd/π · burley + F · D · G1(L) G1(V) / (4 (N·L)(N·V)), α = max(roughness, floor)².

    Parameters
    ----------
    n, l, v : (3,) unit vectors (normal, to the light, to the eye)
    kd, f0 : (3,) float, the G-buffer's diffuse albedo and F0 (glTF conversion)
    roughness : float

    Returns
    -------
    (3,) float64
    """
    n, l, v = (np.asarray(x, dtype=np.float64) for x in (n, l, v))
    h = l + v
    h = h / np.linalg.norm(h)
    ndl = max(float(n @ l), 1e-4)
    ndv = max(float(n @ v), 1e-4)
    ndh = max(float(n @ h), 0.0)
    r = max(float(roughness), roughness_floor)
    alpha = max(r * r, 1e-4)
    f = schlick_fresnel(f0, float(v @ h)) if fresnel else np.asarray(f0, dtype=np.float64)
    spec = ggx_ndf(ndh, alpha) * smith_g1(ndl, alpha) * smith_g1(ndv, alpha) / (4.0 * ndl * ndv)
    return np.asarray(kd, dtype=np.float64) / math.pi * burley_diffuse(ndl, ndv, max(float(l @ h), 0.0), float(roughness)) + f * spec


# --------------------------------------------------------------------------- ambient

#: Cells of :func:`ambient_brdf_table` per axis (N·V and roughness).
AMBIENT_TABLE_SIZE = 16


def ambient_brdf_table(model: str, *, fresnel: bool = True, roughness_floor: float = 0.02, exponent_min: float = 1.0,
                       exponent_max: float = 16384.0, size: int = AMBIENT_TABLE_SIZE, samples: int = 32) -> np.ndarray:
    """The shading model's BRDF integrated over a uniform dome, per (N·V, roughness).

    Under a uniform environment of radiance L the surface reflects
    L · (kd · D + F0 · A + B): D the diffuse lobe's directional albedo (1 for
    Lambert, Burley's for ``ggx``), A and B the specular lobe's with Schlick's
    Fresnel split into its F0 scale and bias (Karis 2013's split-sum
    environment BRDF; B = 0 without Fresnel). The composite pass reads it for
    the ambient term, so that a grazing view reflects more of the dome, as in
    the references, instead of the constant kd + F0 (the GGX lobes for either
    shading model: see ``passes.composite.ambient_table``).

    Parameters
    ----------
    model : {"blinn_phong", "ggx"}
        ``shading.model``; the lobes are the lighting pass's (same exponent
        mapping, floor and clamps).
    size : int
        Entries per axis: entry (i, j) holds N·V = i / (size − 1) and roughness
        = j / (size − 1) (the composite reads the texture with its texel
        centres on those values, bilinearly between them).
    samples : int
        Stratified samples per axis and entry (the specular lobe importance-sampled,
        the diffuse one cosine-weighted).

    Returns
    -------
    (size, size, 3) float32
        [i_nv, j_roughness] = (A, B, D).
    """
    k = size
    nv = np.maximum(np.linspace(0.0, 1.0, k), 1e-3)[:, None, None, None]
    rough = np.linspace(0.0, 1.0, k)[None, :, None, None]
    u = ((np.arange(samples) + 0.5) / samples)
    u1, u2 = u[None, None, :, None], u[None, None, None, :]
    sv = np.sqrt(1.0 - nv * nv)  # v = (sv, 0, nv)
    r = np.maximum(rough, roughness_floor)
    alpha = r * r
    phi = 2.0 * math.pi * u2
    # specular: half vectors drawn from the lobe's own distribution
    if model == "ggx":
        a2 = np.maximum(alpha, 1e-4) ** 2
        ct = np.sqrt((1.0 - u1) / (1.0 + (a2 - 1.0) * u1))
    elif model == "blinn_phong":
        n = np.clip(2.0 / np.maximum(alpha * alpha, 1e-30) - 2.0, exponent_min, exponent_max)
        ct = u1 ** (1.0 / (n + 1.0))  # pdf (n + 1)/(2π) cos^n θ_h
    else:
        raise ValueError(f"unknown shading model {model!r}")
    st = np.sqrt(np.maximum(1.0 - ct * ct, 0.0))
    hx, hy, hz = st * np.cos(phi), st * np.sin(phi), ct
    vh = sv * hx + nv * hz
    lz = 2.0 * vh * hz - nv  # l = 2 (v·h) h − v, its z
    ok = (lz > 0.0) & (vh > 0.0)
    if model == "ggx":
        a = np.maximum(alpha, 1e-4)
        g = smith_g1(np.maximum(lz, 1e-12), a) * smith_g1(nv, a)
        w = np.where(ok, g * vh / (nv * ct), 0.0)  # f cos / pdf for D-sampled h
    else:
        w = np.where(ok, (n + 8.0) / (n + 1.0) * np.maximum(lz, 0.0) * vh, 0.0)
    fw = (1.0 - np.clip(vh, 0.0, 1.0)) ** 5 if fresnel else np.zeros_like(vh)
    spec_a = (w * (1.0 - fw)).mean(axis=(2, 3))
    spec_b = (w * fw).mean(axis=(2, 3))
    # diffuse: cosine-weighted light directions
    if model == "ggx":
        cl = np.sqrt(u1) * np.ones_like(u2)
        sl = np.sqrt(1.0 - cl * cl)
        lx = sl * np.cos(phi)
        hxx, hzz = lx + sv, cl + nv
        hn = np.sqrt(hxx * hxx + (sl * np.sin(phi)) ** 2 + hzz * hzz)
        ldh = np.maximum((lx * hxx + (sl * np.sin(phi)) ** 2 + cl * hzz) / hn, 0.0)
        diff = burley_diffuse(cl, nv, ldh, rough).mean(axis=(2, 3))  # kd/π · burley · cos / (cos/π)
    else:
        diff = np.ones((k, k))
    return np.stack([spec_a, spec_b, diff], axis=-1).astype(np.float32)


# --------------------------------------------------------------------------- GTAO


def gtao_arc(h, g):
    """Cosine-weighted measure of a GTAO slice's arc from the view vector to angle ``h``.

    (cos g + 2 h sin g − cos(2h − g)) / 4 for a normal at angle ``g`` from the
    view vector in the slice (Jimenez et al. 2016, eq. 10); non-negative on
    either side of the view vector. gtao.glsl evaluates it from cosines.
    """
    h = np.asarray(h, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    return 0.25 * (np.cos(g) + 2.0 * h * np.sin(g) - np.cos(2.0 * h - g))


def gtao_open_slice(normal, view, phi):
    """A slice's weight |n_p| (arc(g − π/2) + arc(g + π/2)) = |n_p| (cos g + g sin g) with nothing occluded.

    ``normal``, ``view`` (3,) unit vectors in view space (view towards the eye),
    ``phi`` the slice's screen-space angle(s). Averaged over φ ∈ [0, π) it is 1:
    gtao.glsl divides the occluded average by it (a ratio estimator, exact on an
    open plane for any slice count).
    """
    n = np.asarray(normal, dtype=np.float64)
    v = np.asarray(view, dtype=np.float64)
    phi = np.atleast_1d(np.asarray(phi, dtype=np.float64))
    d = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    ortho = d - (d @ v)[:, None] * v
    axis = np.cross(ortho, v)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    np_ = n - (axis @ n)[:, None] * axis
    length = np.linalg.norm(np_, axis=1)
    cos_g = np.clip((np_ @ v) / np.maximum(length, 1e-12), 0.0, 1.0)
    g = np.sign(np.einsum("ij,ij->i", ortho, np_)) * np.arccos(cos_g)
    return length * (gtao_arc(g + math.pi / 2, g) + gtao_arc(g - math.pi / 2, g))


def crease_ao(distance, radius):
    """Reference AO on a half-plane at ``distance`` from a perpendicular infinite wall, rays of length ``radius``.

    Cosine-weighted directions project to the unit disk uniformly; a ray hits
    the wall within the radius when its component towards the wall exceeds
    c = distance / radius, a disk segment of area acos c − c √(1 − c²):
    AO = 1 − (acos c − c √(1 − c²)) / π (½ at the crease, 1 from c = 1 on).
    """
    c = np.clip(np.asarray(distance, dtype=np.float64) / radius, 0.0, 1.0)
    out = 1.0 - (np.arccos(c) - c * np.sqrt(1.0 - c * c)) / math.pi
    return float(out) if out.ndim == 0 else out


#: Jimenez et al. 2016 ("Practical Realtime Strategies for Accurate Indirect Occlusion",
#: section 5, eq. 10): the cubic fit of multi-bounce AO against single-bounce AO ``x`` for
#: albedo ``rho``, ``((a x + b) x + c) x`` with each coefficient ``slope * rho + offset``:
#: (slope, offset) of a, b, c. Emitted into composite.glsl as MB_{A,B,C}_{SLOPE,OFFSET}.
MULTIBOUNCE_FIT = ((2.0404, -0.3324), (-4.7951, 0.6417), (2.7552, 0.6903))


def multibounce_ao(ao, albedo):
    """AO with the light that bounces between occluders: Jimenez et al.'s fit, never below ``ao``.

    Parameters
    ----------
    ao : array_like, in [0, 1]
        Single-bounce ambient visibility (what the reference's AO AOV and the GL ``ao`` AOV hold).
    albedo : array_like, in [0, 1]
        The surface's (and, as the fit assumes, its surroundings') albedo; broadcasts against ``ao``
        (e.g. ``ao[..., None]`` with an RGB albedo).

    Returns
    -------
    ndarray, float64
        ``max(ao, ((a ao + b) ao + c) ao)`` with ``a, b, c`` from :data:`MULTIBOUNCE_FIT`:
        1 at ``ao = 1`` (to 5e-4), ``ao`` itself at albedo 0 up to the fit's error, brighter
        the higher the albedo.
    """
    x = np.asarray(ao, dtype=np.float64)
    rho = np.asarray(albedo, dtype=np.float64)
    a, b, c = ((slope * rho + offset) for slope, offset in MULTIBOUNCE_FIT)
    return np.maximum(x, ((a * x + b) * x + c) * x)


def closed_orientation(positions, indices, *, weld: float = 1e-6) -> int:
    """Whether a triangle mesh is a closed, consistently wound surface, and which way it winds.

    Parameters
    ----------
    positions : (N, 3) float, metres (world space)
    indices : (T, 3) int, triangles into ``positions``
    weld : float
        Vertices closer than ``weld`` times the mesh's bounding-box diagonal are one
        vertex (meshes split vertices along UV and normal seams).

    Returns
    -------
    int
        +1: closed and wound counter-clockwise seen from outside (every
        connected piece has a positive signed volume); -1: closed and every
        piece wound the other way; 0: not closed (an edge without exactly one
        opposite twin), a piece enclosing no volume, or pieces wound both ways.

    Notes
    -----
    Seen from outside a closed, consistently wound surface, every back-facing
    triangle lies behind a front-facing one, so back-face culling leaves the
    nearest surface (G-buffer, shadow maps) unchanged: the renderer culls only
    such meshes, and only while the eye is outside their bounds. Degenerate
    triangles (two welded corners) are left out; they cover no pixels.
    """
    p = np.asarray(positions, dtype=np.float64)
    tri = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    if len(tri) == 0 or len(p) == 0:
        return 0
    diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if diag <= 0.0:
        return 0
    q = np.round(p / (weld * diag)).astype(np.int64)
    _, vid = np.unique(q, axis=0, return_inverse=True)
    vid = vid.reshape(-1)
    t = vid[tri]
    keep = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 2] != t[:, 0])
    t = t[keep]
    if len(t) == 0:
        return 0
    a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    n = int(vid.max()) + 1
    directed = a * n + b
    uniq, counts = np.unique(directed, return_counts=True)
    if (counts != 1).any():
        return 0  # an edge walked twice the same way: inconsistent winding or a non-manifold edge
    twins = np.isin(b * n + a, uniq)
    if not twins.all():
        return 0  # a boundary edge: the surface is open
    # The winding per connected piece: a mesh may hold several closed pieces,
    # and one wound the other way would have its front faces culled.
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, piece = connected_components(graph, directed=False)
    pt = p[tri[keep]]
    six_v = np.einsum("ij,ij->i", pt[:, 0], np.cross(pt[:, 1], pt[:, 2]))
    volumes = np.bincount(piece[t[:, 0]], weights=six_v) / 6.0
    volumes = volumes[np.unique(piece[t[:, 0]])]
    if (np.abs(volumes) <= 1e-12 * diag ** 3).any():
        return 0
    if (volumes > 0.0).all():
        return 1
    if (volumes < 0.0).all():
        return -1
    return 0
