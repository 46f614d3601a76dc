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
