"""Per-sample estimators of the reference AOVs (Dr.Jit, vectorised over (pixel, sample) lanes).

Every estimator receives the primary hit of its lane's pixel-centre ray in the
``geometry`` scene (see :mod:`rtcompare.reference.convert`) and returns the values to
accumulate for that lane; :mod:`rtcompare.reference.render` sums them per pixel.

``visibility``
    One light sample (``lights.sample_emitter_direction``, no visibility test) gives the
    unshadowed irradiance contribution E = lum(weight)·max(0, n·ω); a shadow ray in the
    geometry scene gives the shadowed one. The AOV is ΣE_shadowed / ΣE_unshadowed per
    pixel (light-weighted over all lights), ``lit`` is ΣE_unshadowed > ε.
``ao``
    Cosine-weighted direction about the shading normal; occluded when a surface lies
    within ``radius`` (or the direction is below the geometric surface). 1 = open.
``shading``
    Direct lighting with the real BSDF and the shadow test off: one light sample and one
    BSDF sample against the lights alone, combined with the power heuristic (the BSDF
    sample is what finds highlights of near-mirror materials).
``direct`` / ``color``
    Mitsuba's native ``direct`` and ``path`` integrators, called through ``sample()`` on a
    ray that starts just in front of the primary hit (so light geometry between camera and
    surface is skipped, as in the rasterizer); ``color`` of a pixel that hits nothing is
    the dome's radiance in that direction. ``color`` picks the emitter of each light
    sample with probability ∝ its brightness (:func:`balance_emitter_sampling`), not
    uniformly; with cut-outs or glossy-metal guide targets it runs :func:`path_custom`.

Normals: the interpolated shading normal (normal maps are the BSDF's business) turned
to the side the camera sees, so back faces behave like front faces.

Cut-outs (``mask`` BSDFs with a binary opacity) are stepped through by primary, shadow
and AO rays alike (:func:`first_hit`, :func:`occluded`), up to :data:`MAX_CUTOUT_LAYERS`
layers.
"""

from __future__ import annotations

MAX_CUTOUT_LAYERS = 4
# A primary ray handed to a native integrator starts this fraction of the hit distance
# in front of the surface.
NATIVE_START_OFFSET = 1.0e-3


def _mi():
    import drjit as dr
    import mitsuba as mi

    return mi, dr


def _passes(si, active):
    """Lanes whose hit is a hole of a cut-out (null transmission of a ``mask`` BSDF)."""
    mi, dr = _mi()
    bsdf = si.bsdf()
    return active & si.is_valid() & (bsdf.eval_null_transmission(si, active)[0] > 0.5)


def first_hit(scene, ray, has_cutouts: bool, active=True):
    """First surface along ``ray`` that is not a cut-out hole (SurfaceInteraction3f)."""
    mi, dr = _mi()
    si = scene.ray_intersect(ray, active)
    if not has_cutouts:
        return si
    # Up to MAX_CUTOUT_LAYERS holes stepped through, as a symbolic loop: a lane (and, on
    # the LLVM backend, a SIMD packet) whose hit is no hole skips it, instead of paying
    # every layer's intersection and mask lookup. Same hits as the layers unrolled.
    through = _passes(si, mi.Bool(active) & si.is_valid())
    layer = dr.zeros(mi.UInt32, dr.width(through))

    def body(si, through, layer):
        nxt = scene.ray_intersect(si.spawn_ray(ray.d), through)
        si = dr.select(through, nxt, si)
        layer += 1
        through = _passes(si, through & si.is_valid()) & (layer < MAX_CUTOUT_LAYERS)
        return si, through, layer

    si, _, _ = dr.while_loop(state=(si, through, layer), cond=lambda si, through, layer: through, body=body, labels=("si", "through", "layer"))
    return si


def occluded(scene, ray, has_cutouts: bool, active):
    """Bool per lane: something opaque lies along ``ray`` before ``ray.maxt``."""
    mi, dr = _mi()
    if not has_cutouts:
        return scene.ray_test(ray, active)
    pending = mi.Bool(active)
    n = dr.width(pending)
    # Same layers as first_hit, as a symbolic loop (see there).
    def body(r, pending, blocked, layer):
        si = scene.ray_intersect(r, pending)
        hit = pending & si.is_valid()
        hole = _passes(si, hit)
        blocked |= hit & ~hole
        layer += 1
        pending = hole & (layer < MAX_CUTOUT_LAYERS)
        r2 = si.spawn_ray(ray.d)
        r2.maxt = dr.maximum(ray.maxt - dr.norm(si.p - ray.o), 0.0)
        r = dr.select(pending, r2, r)
        return r, pending, blocked, layer

    state = (mi.Ray3f(ray), pending, dr.full(mi.Bool, False, n), dr.zeros(mi.UInt32, n))
    _, _, blocked, _ = dr.while_loop(state=state, cond=lambda r, pending, blocked, layer: pending, body=body, labels=("ray", "pending", "blocked", "layer"))
    return blocked


def oriented_normals(si, ray):
    """(shading normal, geometric normal), both turned towards the camera side."""
    mi, dr = _mi()
    flip = dr.dot(si.n, ray.d) > 0
    n_sh = dr.select(flip, -si.sh_frame.n, si.sh_frame.n)
    n_g = dr.select(flip, -si.n, si.n)
    return n_sh, n_g


def _luminance(c):
    return c[0] * 0.2126 + c[1] * 0.7152 + c[2] * 0.0722


def _shadow_ray(si, ds):
    mi, dr = _mi()
    delta_dir = mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.DeltaDirection)
    r_to = si.spawn_ray_to(ds.p)
    r_dir = si.spawn_ray(ds.d)
    return dr.select(delta_dir, r_dir, r_to)


def visibility(ms, si, ray, sampler, active):
    """Returns {'shadowed': Float, 'unshadowed': Float} irradiance contributions (luminance)."""
    mi, dr = _mi()
    n_sh, _ = oriented_normals(si, ray)
    ds, w = ms.lights.sample_emitter_direction(si, sampler.next_2d(active), False, active)
    cos = dr.maximum(dr.dot(n_sh, ds.d), 0.0)
    e = dr.select(active & (ds.pdf > 0), _luminance(w) * cos, 0.0)
    occ = occluded(ms.geometry, _shadow_ray(si, ds), ms.has_cutouts, active & (e > 0))
    return {"shadowed": dr.select(occ, 0.0, e), "unshadowed": e}


def ao(ms, si, ray, sampler, active, radius: float):
    """Returns {'ao': Float}: 1 when the cosine-sampled ray is open within ``radius``."""
    mi, dr = _mi()
    n_sh, n_g = oriented_normals(si, ray)
    local = mi.warp.square_to_cosine_hemisphere(sampler.next_2d(active))
    d = mi.Frame3f(n_sh).to_world(local)
    below = dr.dot(d, n_g) <= 0.0
    r = si.spawn_ray(d)
    r.maxt = radius
    occ = below | occluded(ms.geometry, r, ms.has_cutouts, active & ~below)
    return {"ao": dr.select(active & ~occ, 1.0, 0.0)}


def _power(a, b):
    mi, dr = _mi()
    a2 = a * a
    return dr.detach(dr.select(a2 > 0, a2 / (a2 + b * b), 0.0))


def shading(ms, si, ray, sampler, active):
    """Returns {'shading': Color3f}: unshadowed direct radiance towards the camera (MIS)."""
    return {"shading": _mis_direct(ms, si, ray, sampler, active, shadows=False)}


def _mis_direct(ms, si, ray, sampler, active, *, shadows: bool):
    """Direct radiance from ``ms.lights``: one light and one BSDF sample, power-heuristic MIS.

    ``shadows`` False: the lights alone, no occluder (``shading``); True: both samples
    are tested against ``ms.geometry``, stepping through cut-outs (``direct_custom``).
    """
    mi, dr = _mi()
    ctx = mi.BSDFContext()
    bsdf = si.bsdf(ray)
    lights = ms.lights

    # Light sample.
    ds, w_em = lights.sample_emitter_direction(si, sampler.next_2d(active), False, active)
    active_e = active & (ds.pdf > 0)
    f, pdf_b = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), active_e)
    mis_e = dr.select(ds.delta, 1.0, _power(ds.pdf, pdf_b))
    if shadows:
        active_e &= ~occluded(ms.geometry, _shadow_ray(si, ds), ms.has_cutouts, active_e)
    result = dr.select(active_e, f * w_em * mis_e, 0.0)

    # BSDF sample, looking for the lights.
    bs, w_b = bsdf.sample(ctx, si, sampler.next_1d(active), sampler.next_2d(active), active)
    active_b = active & (bs.pdf > 0) & dr.any(w_b != 0)
    ray_b = si.spawn_ray(si.to_world(bs.wo))
    si_l = lights.ray_intersect(ray_b, active_b)
    emitter = si_l.emitter(lights, active_b)
    active_l = active_b & (emitter != None)  # noqa: E711 - Dr.Jit pointer comparison
    if shadows:
        ray_b.maxt = si_l.t
        active_l &= ~occluded(ms.geometry, ray_b, ms.has_cutouts, active_l)
    le = emitter.eval(si_l, active_l)
    ds_b = mi.DirectionSample3f(lights, si_l, si)
    delta_b = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
    pdf_e = lights.pdf_emitter_direction(si, ds_b, active_l & ~delta_b)
    mis_b = dr.select(delta_b, 1.0, _power(bs.pdf, pdf_e))
    return result + dr.select(active_l, w_b * le * mis_b, 0.0)


def native_ray(si, ray, native_scene=None):
    """A copy of the primary ray that starts just in front of its hit.

    With ``native_scene``, the shortened ray is checked there: where it does not find the
    same surface again (a ray started on the line shared by two triangles can slip
    through the crack between them), the full camera ray is used instead.
    """
    mi, dr = _mi()
    r = mi.Ray3f(ray)
    back = dr.maximum(si.t * NATIVE_START_OFFSET, 1.0e-5)
    r.o = dr.select(si.is_valid(), si.p - ray.d * back, ray.o)
    if native_scene is None:
        return r
    chk = native_scene.ray_intersect_preliminary(r, si.is_valid())
    same = chk.is_valid() & (dr.abs(chk.t - back) < 0.5 * back + 1.0e-6)
    return dr.select(same | ~si.is_valid(), r, ray)


def native(integrator, scene, si, ray, sampler, active, environment=None, start=None):
    """Returns {'radiance': Color3f} from a native integrator's ``sample()``.

    ``start`` is the ray handed to the integrator (default :func:`native_ray`); pixels
    that hit nothing get the dome's radiance along the camera ray ``ray``.
    """
    mi, dr = _mi()
    r = native_ray(si, ray) if start is None else start
    hit = active & si.is_valid()
    spec, _, _ = integrator.sample(scene, sampler, r, None, hit)
    result = dr.select(hit, mi.Color3f(spec), 0.0)
    if environment is not None:
        miss = active & ~si.is_valid()
        si_env = dr.zeros(mi.SurfaceInteraction3f)
        si_env.wi = -ray.d
        si_env.p = ray.o
        result += dr.select(miss, mi.Color3f(environment.eval(si_env, miss)), 0.0)
    return {"radiance": result}


def direct_custom(ms, si, ray, sampler, active):
    """Returns {'radiance': Color3f}: shadowed direct lighting (light + BSDF sample, MIS).

    Mitsuba's own shadow rays (``ray_test``) treat ``mask`` cut-outs as opaque, so scenes
    with cut-outs use this estimator instead of the native ``direct`` (it is tested to
    agree with it on scenes without cut-outs). Like ``direct``, it sees the scene's
    lights only: no dome, no emissive surfaces.
    """
    return {"radiance": _mis_direct(ms, si, ray, sampler, active, shadows=True)}


# Share of the continuation samples drawn from the BSDF where glossy spheres are in view
# (the rest go towards them, see path_custom).
GUIDE_BSDF_FRACTION = 0.5


# Guide cones around a highlight (see _guide_cones): half-angle = GUIDE_CONE_SCALE × the
# estimated angular radius of the light's image, widened by the lobe (2·α per α of GGX).
GUIDE_CONE_SCALE = 2.0
GUIDE_MIN_ANGLE = 0.002  # radians: a point light's image still gets a cone


def _guide_cones(x, targets):
    """Per (glossy sphere, light) target: (valid, unit axis, cos of the half-angle, solid angle) from ``x``.

    The axis points at the light's mirror image on the sphere: the point p whose normal
    bisects the directions to ``x`` and to the light's centre, found by a few fixed-point
    steps. The image's angular radius seen from ``x`` is the light's, seen from p
    (widened by the GGX lobe), divided by the convex mirror's magnification
    1 + 2·|x − p|·cos i / R. Any cone gives an unbiased estimate (the mixture pdf
    weighs it); a good one finds the caustic. Valid: ``x`` outside the sphere and p
    visible from ``x``. The solid angle is written 4π sin²(θ/2) for precision.
    """
    mi, dr = _mi()
    out = []
    for centre, radius, alpha, light_centre, light_radius in targets:
        c = mi.Point3f(*centre)
        lc = mi.Point3f(*light_centre)
        R = float(radius)
        to_c = c - x
        dist2 = dr.squared_norm(to_c)
        vx = dr.normalize(x - c)
        vl = dr.normalize(lc - c)
        valid = (dist2 > R * R) & (dr.dot(vx, vl) > -0.98)
        n = dr.normalize(vx + vl)
        for _ in range(4):
            p = c + R * n
            n = dr.normalize(dr.normalize(x - p) + dr.normalize(lc - p))
        p = c + R * n
        to = p - x
        dx = dr.norm(to)
        axis = to / dr.maximum(dx, 1e-12)
        cos_i = -dr.dot(n, axis)
        valid &= cos_i > 0
        alpha_l = dr.asin(dr.minimum(float(light_radius) / dr.maximum(dr.norm(lc - p), 1e-12), 1.0))
        spread = (alpha_l + 2.0 * float(alpha)) / (1.0 + 2.0 * dx * dr.maximum(cos_i, 0.0) / R)
        sphere_half = dr.asin(dr.minimum(R * dr.rsqrt(dr.maximum(dist2, 1e-20)), 1.0))
        theta = dr.minimum(dr.maximum(GUIDE_CONE_SCALE * spread, GUIDE_MIN_ANGLE), sphere_half)
        s_half = dr.sin(0.5 * theta)
        out.append((valid, axis, dr.cos(theta), 4.0 * dr.pi * s_half * s_half))
    return out


def _guide_pdf(cones, d):
    """Solid-angle pdf of the guide technique (a valid sphere chosen uniformly, then a uniform direction in its cone)."""
    mi, dr = _mi()
    count = mi.Float(0.0)
    acc = mi.Float(0.0)
    for valid, axis, cos_max, omega in cones:
        count += dr.select(valid, 1.0, 0.0)
        acc += dr.select(valid & (dr.dot(d, axis) >= cos_max), 1.0 / omega, 0.0)
    return dr.select(count > 0, acc / dr.maximum(count, 1.0), 0.0), count


def path_custom(ms, si_geo, ray, sampler, active, max_depth: int, rr_depth: int = 5, spheres: tuple = ()):
    """Returns {'radiance': Color3f}: a unidirectional path tracer like Mitsuba's ``path``.

    Next-event estimation and BSDF sampling with the power heuristic, Russian roulette
    from ``rr_depth`` on, ``max_depth`` as in Mitsuba (1 = emitters seen directly, 2 =
    direct lighting, ...). Its shadow and continuation rays step through cut-outs, which
    Mitsuba's ``path`` does not do for shadow rays; scenes with cut-outs use it (tested
    to agree with the native ``path`` on scenes without cut-outs). Runs in ``ms.full``,
    as one symbolic loop over the bounces (compiled once, whatever ``max_depth``).

    ``spheres`` (glossy sphere × light targets, :attr:`MitsubaScenes.glossy_spheres`)
    adds a second continuation technique at vertices outside all of them: with
    probability 1 − :data:`GUIDE_BSDF_FRACTION` the direction is drawn uniformly in a
    cone around the light's mirror image on one of the spheres (a valid target chosen
    uniformly; :func:`_guide_cones`). The path weight divides by the
    mixture pdf c·p_bsdf + (1 − c)·p_guide, which is what the MIS weights of next-event
    estimation and emitter hits use too, so the estimate stays unbiased; it finds the
    caustics diffuse → glossy metal → light (box_on_plane's floor lit by the light
    reflected in its metal sphere) far more often than cosine-weighted BSDF samples.
    """
    mi, dr = _mi()
    scene = ms.full
    cut = ms.has_cutouts
    ctx = mi.BSDFContext()
    spheres = tuple(spheres)
    r = native_ray(si_geo, ray)
    alive = mi.Bool(active)
    n = dr.width(r.o.x)
    result = dr.zeros(mi.Color3f, n)
    beta = dr.full(mi.Color3f, 1.0, n)
    # The loop carries the ray and the previous vertex as an Interaction3f (position,
    # normal) and intersects at the top of each bounce, as Mitsuba's ``path`` does:
    # two full SurfaceInteraction3f in the loop state made every bounce move ~90 more
    # values through the loop (same samples, same images).
    prev_si = dr.zeros(mi.Interaction3f, n)
    prev_pdf = dr.full(mi.Float, 1.0, n)
    prev_delta = dr.full(mi.Bool, True, n)
    depth = dr.zeros(mi.UInt32, n)

    def cond(sampler, r, result, beta, alive, prev_si, prev_pdf, prev_delta, depth):
        return alive

    def body(sampler, r, result, beta, alive, prev_si, prev_pdf, prev_delta, depth):
        si = first_hit(scene, r, cut, alive)
        # Emission found by the previous BSDF sample (or seen directly at depth 0).
        emitter = si.emitter(scene, alive)
        has_e = alive & (emitter != None)  # noqa: E711 - Dr.Jit pointer comparison
        le = emitter.eval(si, has_e)
        ds = mi.DirectionSample3f(scene, si, prev_si)
        first = depth == 0
        pdf_em = scene.pdf_emitter_direction(prev_si, ds, has_e & ~prev_delta & ~first)
        w_e = dr.select(first | prev_delta, 1.0, _power(prev_pdf, pdf_em))
        result += dr.select(has_e, beta * le * w_e, 0.0)
        alive &= si.is_valid() & (depth + 1 < max_depth)
        bsdf = si.bsdf(r)

        if spheres:
            cones = _guide_cones(si.p, spheres)
            inside_any = mi.Bool(False)
            for valid, _, _, _ in cones:
                inside_any |= ~valid
            _, n_valid = _guide_pdf(cones, si.sh_frame.n)
            # No guiding on (or in) a glossy mesh itself: its own lobe is the better proposal.
            c_bsdf = dr.select((n_valid > 0) & ~inside_any, GUIDE_BSDF_FRACTION, 1.0)
        else:
            c_bsdf = mi.Float(1.0)

        def mixture_pdf(pdf_b, d):
            if not spheres:
                return pdf_b
            p_g, _ = _guide_pdf(cones, d)
            return c_bsdf * pdf_b + (1.0 - c_bsdf) * p_g

        # Next-event estimation.
        ds, w_em = scene.sample_emitter_direction(si, sampler.next_2d(alive), False, alive)
        act_e = alive & (ds.pdf > 0)
        # The BSDF at the light sample and the continuation sample in one call (one
        # dispatch over the BSDFs instead of two, as Mitsuba's path does); the same
        # sampler draws in the same order as separate eval_pdf and sample calls.
        u_lobe, u_dir = sampler.next_1d(alive), sampler.next_2d(alive)
        f, pdf_b, bs, w_b = bsdf.eval_pdf_sample(ctx, si, si.to_local(ds.d), u_lobe, u_dir, alive)
        occ = occluded(scene, _shadow_ray(si, ds), cut, act_e)
        mis = dr.select(ds.delta, 1.0, _power(ds.pdf, mixture_pdf(pdf_b, ds.d)))
        result += dr.select(act_e & ~occ, beta * f * w_em * mis, 0.0)

        # Continue the path.
        delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
        if spheres:
            u_tech = sampler.next_1d(alive)
            u_cone = sampler.next_2d(alive)
            guide = alive & (u_tech >= c_bsdf)
            # The j-th valid sphere, j uniform in [0, n_valid).
            j = mi.Float(dr.floor(sampler.next_1d(alive) * n_valid))
            seen = mi.Float(0.0)
            d_g = mi.Vector3f(0.0, 0.0, 1.0)
            for valid, axis, cos_max, _ in cones:
                pick = valid & (seen == j)
                local = mi.warp.square_to_uniform_cone(u_cone, cos_max)
                d_g = dr.select(pick, mi.Frame3f(axis).to_world(local), d_g)
                seen += dr.select(valid, 1.0, 0.0)
            delta &= ~guide
            wo = dr.select(guide, si.to_local(d_g), bs.wo)
            f_c, pdf_c = bsdf.eval_pdf(ctx, si, wo, alive & ~delta)
            p_mix = mixture_pdf(pdf_c, si.to_world(wo))
            weight = dr.select(delta, w_b / c_bsdf, dr.select(p_mix > 0, f_c / dr.maximum(p_mix, 1e-30), 0.0))
            pdf_next = dr.select(delta, bs.pdf, p_mix)
        else:
            wo, weight, pdf_next = bs.wo, w_b, bs.pdf
        beta = dr.select(alive, beta * weight, beta)
        alive &= (pdf_next > 0) & dr.any(weight != 0)
        prev_si = mi.Interaction3f(si)
        prev_pdf = pdf_next
        prev_delta = delta
        rr = alive & (depth + 1 >= rr_depth)
        q = dr.minimum(dr.max(beta), 0.95)
        survive = sampler.next_1d(rr) < q
        beta = dr.select(rr, dr.select(survive, beta / dr.maximum(q, 1e-8), 0.0), beta)
        alive &= ~rr | survive
        r = si.spawn_ray(si.to_world(wo))
        return sampler, r, result, beta, alive, prev_si, prev_pdf, prev_delta, depth + 1

    state = dr.while_loop(
        state=(sampler, r, result, beta, alive, prev_si, prev_pdf, prev_delta, depth),
        cond=cond,
        body=body,
        labels=("sampler", "ray", "result", "beta", "alive", "prev_si", "prev_pdf", "prev_delta", "depth"),
    )
    return {"radiance": state[2]}


# Next-event estimation picks an emitter with probability ∝ its sampling weight (Mitsuba's
# ``sampling_weight``; 1 each by default, i.e. uniformly). The colour estimators weigh each
# emitter by its brightness seen from the scene's centre (emitter_brightness), every
# emitter keeping at least NEE_MIN_SHARE of the brightest one's weight. Any positive
# weights give the same expectation (the selection pdf enters both the NEE weight and the
# MIS weight of emitter hits); these put the samples where the direct light is: a small
# key light beside a dim dome got half of them before (relief at 128², 128 spp: 36.0 dB
# with uniform selection, 39.3 dB at 16:1; material_grid 36.0 -> 37.0 dB).
NEE_MIN_SHARE = 1.0 / 32.0
# Stratified directions per emitter for its brightness estimate (a k×k grid).
BRIGHTNESS_GRID = 32


def nee_weights(brightness, min_share: float = NEE_MIN_SHARE):
    """Emitter sampling weights from per-emitter brightness (pure numpy).

    Parameters
    ----------
    brightness : (E,) float
        Non-negative brightness of each emitter (any common unit, e.g. W m⁻²).
    min_share : float
        Least weight of an emitter relative to the brightest one.

    Returns
    -------
    (E,) float64 weights, max 1; all ones when no emitter is measurably bright.
    """
    import numpy as np

    b = np.nan_to_num(np.asarray(brightness, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    b = np.maximum(b, 0.0)
    top = b.max() if b.size else 0.0
    if not top > 0.0:
        return np.ones(b.shape)
    return np.maximum(b / top, float(min_share))


def emitter_brightness(scene, grid: int = BRIGHTNESS_GRID):
    """(E,) float64: each emitter's largest irradiance (luminance) at the scene's centre.

    Per emitter of ``scene.emitters()``: ``grid``² stratified ``sample_direction`` calls
    from the centre of the scene's bounding box, unoccluded, give E(n) = ∫ L max(0, n·ω) dω
    for the six axis directions and the emitter's mean direction; the largest is kept
    (a key light faces the surfaces it lights; a uniform dome gives π·L whatever n).
    """
    import numpy as np

    mi, dr = _mi()
    k = int(grid)
    idx = dr.arange(mi.UInt32, k * k)
    u = mi.Point2f((mi.Float(idx % k) + 0.5) / k, (mi.Float(idx // k) + 0.5) / k)
    it = dr.zeros(mi.Interaction3f, k * k)
    it.p = mi.Point3f(*[float(c) for c in scene.bbox().center()])
    it.t = 0.0
    out = []
    for em in scene.emitters():
        ds, w = em.sample_direction(it, u, True)
        lum = np.nan_to_num(np.array(_luminance(w)), nan=0.0, posinf=0.0)
        d = np.array(ds.d).reshape(3, -1).T
        ok = np.array(ds.pdf) > 0
        lum = np.where(ok, lum, 0.0)
        mean_d = (lum[:, None] * d).sum(axis=0)
        normals = [v for v in np.eye(3)] + [-v for v in np.eye(3)]
        if np.linalg.norm(mean_d) > 0:
            normals.append(mean_d / np.linalg.norm(mean_d))
        out.append(max(float((lum * np.maximum(d @ n, 0.0)).mean()) for n in normals))
    return np.asarray(out, dtype=np.float64)


def _weight_key(em) -> str:
    """The scene-level parameter name of an emitter's sampling weight (see mi.traverse)."""
    shape = em.get_shape() if hasattr(em, "get_shape") else None
    if shape is not None:
        return f"{shape.id()}.emitter.sampling_weight"
    return f"{em.id()}.sampling_weight"


def balance_emitter_sampling(scene) -> tuple:
    """Set each emitter's ``sampling_weight`` in ``scene`` to :func:`nee_weights` of its brightness.

    Idempotent (the weights depend on the emitters alone). Returns the weights, in
    ``scene.emitters()`` order; a scene with fewer than two emitters, or whose weights
    cannot be found among its parameters, is left as it is (and gets uniform weights).
    The weights are set through the scene's parameters: an emitter's own
    ``parameters_changed`` would leave the scene's emitter distribution as it was.
    """
    mi, dr = _mi()
    emitters = scene.emitters()
    if len(emitters) < 2:
        return tuple(1.0 for _ in emitters)
    params = mi.traverse(scene)
    keys = [_weight_key(em) for em in emitters]
    if len(set(keys)) != len(keys) or any(k not in params.keys() for k in keys):
        return tuple(1.0 for _ in emitters)
    weights = nee_weights(emitter_brightness(scene))
    changed = False
    for key, wgt in zip(keys, weights):
        if abs(float(params[key][0] if dr.is_array_v(params[key]) else params[key]) - float(wgt)) > 1e-6 * float(wgt):
            params[key] = float(wgt)
            changed = True
    if changed:
        params.update()
    return tuple(float(w) for w in weights)
