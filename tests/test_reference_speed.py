"""Speed changes of the colour reference that must not change its samples (issue 12 item 4).

The cut-out traversal of :func:`estimators.first_hit` / :func:`estimators.occluded` runs
as a symbolic loop that a ray leaves at its first opaque hit; it must find exactly the
hits of the layers unrolled (the previous code, kept here as the reference).
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.reference import closed_form as cf
from rtcompare.reference import estimators as est
from rtcompare.scene import model as M
from rtcompare.scene import shapes as S

pytestmark = pytest.mark.mitsuba


def _unrolled_first_hit(scene, ray, active):
    mi, dr = est._mi()
    si = scene.ray_intersect(ray, active)
    for _ in range(est.MAX_CUTOUT_LAYERS):
        through = est._passes(si, mi.Bool(active) & si.is_valid())
        nxt = scene.ray_intersect(si.spawn_ray(ray.d), through)
        si = dr.select(through, nxt, si)
    return si


def _unrolled_occluded(scene, ray, active):
    mi, dr = est._mi()
    blocked = dr.full(mi.Bool, False, dr.width(active))
    pending = mi.Bool(active)
    r = mi.Ray3f(ray)
    for _ in range(est.MAX_CUTOUT_LAYERS):
        si = scene.ray_intersect(r, pending)
        hit = pending & si.is_valid()
        hole = est._passes(si, hit)
        blocked |= hit & ~hole
        pending = hole
        r = si.spawn_ray(ray.d)
        r.maxt = dr.maximum(ray.maxt - dr.norm(si.p - ray.o), 0.0)
    return blocked


def _stacked_cutouts_scene() -> M.Scene:
    """Five stacked sheets, each with holes in a different checker phase: rays cross 0-5 holes."""
    mats = [cf.lambert_material()]
    meshes = [S.make_mesh("g", S.tessellate_plane(6, 6, axis="Y"))]
    for k in range(5):
        op = np.ones((8, 8, 1), np.float32)
        op[(np.add.outer(np.arange(8), np.arange(8)) + k) % 3 == 0] = 0.0
        mats.append(M.Material(f"cut{k}", diffuse_color=(0.8, 0.8, 0.8), opacity=M.Texture(op, channels="a"), opacity_threshold=0.5))
        meshes.append(S.make_mesh(f"o{k}", S.tessellate_plane(2.0, 2.0, axis="Y"), S.translate(0.05 * k, 0.3 + 0.15 * k, 0), material=k + 1))
    light = M.SphereLight("l", (0, 20, 0), 0.05, (1000, 1000, 1000))
    cam = M.Camera("c", S.look_at((0.3, 3.0, 1.2), (0, 0, 0)), 60, 60)
    return M.Scene("stack", tuple(meshes), tuple(mats), (light,), cam)


def test_cutout_loop_finds_the_hits_of_the_unrolled_layers():
    import drjit as dr
    import mitsuba as mi

    from rtcompare.reference.convert import to_mitsuba

    w = 48
    ms = to_mitsuba(_stacked_cutouts_scene(), w, w)
    assert ms.has_cutouts
    pix = dr.arange(mi.UInt32, w * w)
    pos = mi.Point2f((mi.Float(pix % w) + 0.5) / w, (mi.Float(pix // w) + 0.5) / w)
    ray, _ = ms.sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    active = dr.full(mi.Bool, True, w * w)
    new = est.first_hit(ms.geometry, ray, True, active)
    old = _unrolled_first_hit(ms.geometry, ray, active)
    t_new, t_old = np.array(new.t), np.array(old.t)
    np.testing.assert_array_equal(np.isfinite(t_new), np.isfinite(t_old))
    np.testing.assert_array_equal(t_new[np.isfinite(t_new)], t_old[np.isfinite(t_old)])
    # The stack makes rays cross up to five holes: more than MAX_CUTOUT_LAYERS for some.
    shapes = np.unique(np.round(t_old[np.isfinite(t_old)], 2))
    assert len(shapes) >= 4, shapes
    # Shadow rays from the ground straight up through the stack, and towards the light.
    up = mi.Ray3f(old.p + mi.Vector3f(0, 1e-4, 0), mi.Vector3f(0.0, 1.0, 0.0))
    up.maxt = 50.0
    valid = old.is_valid()
    b_new, b_old = np.array(est.occluded(ms.geometry, up, True, valid)), np.array(_unrolled_occluded(ms.geometry, up, valid))
    np.testing.assert_array_equal(b_new, b_old)
    assert 0 < b_old.sum() < b_old.size  # some blocked, some through every layer


def test_nee_weights_follow_brightness_with_a_floor():
    w = est.nee_weights([4.0, 0.5, 0.0])
    np.testing.assert_allclose(w, [1.0, 0.125, est.NEE_MIN_SHARE])
    np.testing.assert_array_equal(est.nee_weights([0.0, 0.0]), [1.0, 1.0])
    np.testing.assert_array_equal(est.nee_weights([np.nan, 2.0]), [est.NEE_MIN_SHARE, 1.0])


def _key_light_and_dome_scene() -> M.Scene:
    mats = (M.Material("g", diffuse_color=(0.7, 0.7, 0.7), roughness=0.8), M.Material("m", diffuse_color=(0.9, 0.6, 0.3), metallic=1.0, roughness=0.4))
    g = S.make_mesh("ground", S.tessellate_plane(8, 8, axis="Y"))
    cube = S.make_mesh("cube", S.tessellate_cube(1.0), S.translate(-0.8, 0.5, 0))
    sph = S.make_mesh("sph", S.tessellate_sphere(0.5, 24, 12), S.translate(0.8, 0.5, 0.3), material=1)
    lights = (M.SphereLight("l", (1.5, 3, 1.5), 0.2, (80, 80, 80)), M.DomeLight("d", (0.1, 0.12, 0.15)))
    cam = M.Camera("c", S.look_at((0, 2.5, 5), (0, 0.4, 0)), 40, 40)
    return M.Scene("keydome", (g, cube, sph), mats, lights, cam)


def test_balanced_emitter_sampling_is_unbiased_and_less_noisy():
    """Same mean as uniform emitter selection (per 4×4 block, within the noise), higher floor at equal spp."""
    from rtcompare.reference.convert import to_mitsuba
    from rtcompare.reference.render import combine_halves, render_half
    from rtcompare.settings import RenderSettings

    import mitsuba as mi

    scene, s, size, spp = _key_light_and_dome_scene(), RenderSettings(), 32, 256
    out = {}
    real = est.balance_emitter_sampling
    try:
        for mode in ("uniform", "balanced"):
            ms = to_mitsuba(scene, size, size)
            est.balance_emitter_sampling = real if mode == "balanced" else (lambda scene: None)
            a = render_half(ms, "color", spp, 30, s)
            b = render_half(ms, "color", spp, 31, s)
            out[mode] = combine_halves("color", a, b, scene, s)
            if mode == "balanced":
                params = mi.traverse(ms.full)
                weights = sorted(float(params[k]) for k in params.keys() if k.endswith("sampling_weight") and "silhouette" not in k)
    finally:
        est.balance_emitter_sampling = real
    assert weights[-1] == 1.0 and weights[0] < 0.5, weights  # the key light outweighs the dome
    u, b = out["uniform"], out["balanced"]
    k = 4
    blocks = lambda x: x.astype(np.float64).reshape(size // k, k, size // k, k, 3).sum(axis=(1, 3))
    z = (blocks(b["image"]) - blocks(u["image"])) / np.sqrt(blocks(b["variance"]) + blocks(u["variance"]) + 1e-30)
    assert np.abs(z).max() < 4.5, np.round(z[..., 1], 1)  # 192 independent block-channels
    assert np.sqrt((z**2).mean()) < 1.6
    assert b["floor_psnr"] > u["floor_psnr"] + 1.0, (b["floor_psnr"], u["floor_psnr"])


def test_colour_schedule_lands_on_the_floor_in_one_step_at_the_monte_carlo_rate():
    """Synthetic halves whose noise falls as 1/√spp (3.01 dB per doubling, colour's best case).

    From the 32-spp first batch, one more batch reaches 42 dB (the stratified 4 dB rate
    fell short and cost a third), with at most ~1.3× the samples the floor needed.
    """
    import types

    from rtcompare.reference.render import TARGETS_DB, render_reference
    from rtcompare.scene import load_scene

    size, sigma = 64, 0.142  # linear σ per sample at 0.2: ~42 dB at 400 spp in display values
    calls = []

    def runner(tasks):
        out = []
        for t in tasks:
            rng = np.random.default_rng(t.seed)
            calls.append(t.spp)
            noise = rng.normal(0.0, sigma / np.sqrt(t.spp), (size, size, 1)).astype(np.float32)
            out.append({"mask": np.ones((size, size, 1), np.float32), "radiance": np.repeat(0.2 + noise, 3, axis=2)})
        return out

    ms = types.SimpleNamespace(width=size, height=size, glossy_spheres=(), has_cutouts=False, warnings=())
    res = render_reference(load_scene("distant_sun"), "color", size, size, mitsuba_scenes=ms, runner=runner)
    first = res.history[0]
    need = first["spp"] * 2.0 ** ((TARGETS_DB["color"] - first["floor_psnr"]) / 3.01)
    assert res.floor_psnr >= TARGETS_DB["color"]
    assert len(res.history) == 2, res.history
    assert res.spp <= 1.3 * need, (res.spp, need)


def test_half_spp_is_a_count_mitsuba_keeps_as_it_is():
    """Every count half_spp returns is one the sampler renders unchanged (the merge weighs by it)."""
    import mitsuba as mi

    from rtcompare.reference.backend import init_mitsuba
    from rtcompare.reference.render import _largest_half_within, half_spp

    init_mitsuba()
    level = mi.log_level()
    mi.set_log_level(mi.LogLevel.Error)  # rounding warnings for the raw requests
    try:
        for sampler in ("multijitter", "stratified", "ldsampler", "independent"):
            for want in (1, 2, 3, 5, 17, 49, 50, 65, 125, 130, 288, 1000):
                n = half_spp(sampler, want)
                assert n >= want
                assert mi.load_dict({"type": sampler, "sample_count": n}).sample_count() == n, (sampler, want, n)
                assert mi.load_dict({"type": sampler, "sample_count": want}).sample_count() == n, (sampler, want, n)
            assert half_spp(sampler, _largest_half_within(sampler, 100)) <= 100
    finally:
        mi.set_log_level(level)
