"""Ray-traced shadows: the hierarchy (rtcompare.gl.bvh, no GL) and the technique (shaders/raytrace.glsl).

The layout tests traverse the packed textures in Python (:func:`bvh.any_hit`, the
shader's traversal) against a brute-force loop over every triangle. The GL tests
check what the technique is for: exact visibility up to its rays, where the
shadow maps are not (a ridge under a grazing light, cut-outs, each light kind).
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.gl import bvh, maths
from rtcompare.gl.passes.raytrace import cut_masks, shelf_pack
from rtcompare.scene import DiskLight, DistantLight, Material, RectLight, SphereLight, Texture
from rtcompare.scene import shapes
from rtcompare.settings import RenderSettings, SettingsError

from gl_helpers import camera, ground, lambert, require_gl, scene

RAW = {"shadows.technique": "raytraced", "ao.technique": "none", "raytraced.denoise_radius": 0}


def _soup(n, seed=0):
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-1.0, 1.0, (n, 1, 3))
    # mostly small triangles, a few long ones (a ground's) that widen their boxes
    size = np.where(rng.random((n, 1, 1)) < 0.05, 1.5, 0.08)
    return (centre + rng.normal(0.0, 1.0, (n, 3, 3)) * size).astype(np.float32)


def test_the_tree_holds_every_triangle_once_in_boxes_that_contain_them():
    v = _soup(700)
    tree = bvh.build(v)
    nodes = tree.nodes
    assert sorted(tree.order.tolist()) == list(range(len(v)))
    assert tree.depth <= bvh.STACK_SIZE
    seen = []
    stack = [(0, None)]
    while stack:
        k, parent = stack.pop()
        lo, hi = nodes[k, 0, :3], nodes[k, 1, :3]
        if parent is not None:  # a child's box inside its parent's
            assert (lo >= nodes[parent, 0, :3] - 1e-6).all() and (hi <= nodes[parent, 1, :3] + 1e-6).all()
        count = int(nodes[k, 1, 3])
        if count < 0:
            assert -count - 1 in (0, 1, 2)  # the split axis
            stack += [(k + 1, k), (int(nodes[k, 0, 3]), k)]
            continue
        first = int(nodes[k, 0, 3])
        assert 1 <= count <= bvh.LEAF_SIZE
        for j in range(first, first + count):
            t = v[tree.order[j]]
            assert (t >= lo - 1e-6).all() and (t <= hi + 1e-6).all()
            seen.append(j)
    assert sorted(seen) == list(range(len(v)))


def test_the_packed_traversal_agrees_with_every_triangle_tested():
    v = _soup(400, seed=1)
    tris = bvh.Triangles(v, np.full(len(v), -1, np.int32), np.zeros((len(v), 3, 2), np.float32), ())
    packed = bvh.pack(tris, bvh.build(v))
    rng = np.random.default_rng(2)
    hits = 0
    for _ in range(300):
        o = rng.uniform(-1.5, 1.5, 3)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        tmax = float(rng.uniform(0.1, 3.0))
        brute = any(0.0 < bvh.ray_triangle(o, d, t[0], t[1] - t[0], t[2] - t[0]) < tmax for t in v.astype(np.float64))
        assert bvh.any_hit(packed, o, d, tmax) == brute
        hits += brute
    assert 30 < hits < 270  # both answers were asked about


def test_a_scene_without_triangles_is_one_empty_leaf_that_nothing_hits():
    v = np.zeros((0, 3, 3), np.float32)
    tree = bvh.build(v)
    assert tree.nodes.shape == (1, 2, 4) and tree.nodes[0, 1, 3] == 0.0  # a leaf of no triangle, not an inner node
    packed = bvh.pack(bvh.Triangles(v, np.zeros(0, np.int32), np.zeros((0, 3, 2), np.float32), ()), tree)
    assert not bvh.any_hit(packed, (0.0, 0.0, -1.0), (0.0, 0.0, 1.0), 5.0)  # through the leaf's (zero) box


def test_a_cluster_of_identical_triangles_still_fits_the_shaders_stack():
    # the sweep can peel one triangle a level off identical ones; the median takes over in time
    same = np.repeat(_soup(1, seed=4), 3000, axis=0)
    v = np.concatenate([same, _soup(200, seed=5)])
    tree = bvh.build(v)
    assert tree.depth <= bvh.STACK_SIZE
    tris = bvh.Triangles(v, np.full(len(v), -1, np.int32), np.zeros((len(v), 3, 2), np.float32), ())
    packed = bvh.pack(tris, tree)
    t = v[0].astype(np.float64)
    centre = t.mean(axis=0)
    normal = np.cross(t[1] - t[0], t[2] - t[0])
    normal /= np.linalg.norm(normal)
    assert bvh.any_hit(packed, centre + normal, -normal, 2.0)
    assert not bvh.any_hit(packed, centre + normal, normal, 2.0) or any(
        0.0 < bvh.ray_triangle(centre + normal, normal, x[0], x[1] - x[0], x[2] - x[0]) < 2.0 for x in v.astype(np.float64))


def test_too_many_triangles_to_index_is_a_scene_error(monkeypatch):
    from rtcompare.errors import SceneError

    v = _soup(100)
    tris = bvh.Triangles(v, np.full(len(v), -1, np.int32), np.zeros((len(v), 3, 2), np.float32), ())
    monkeypatch.setattr(bvh, "_MAX_INDEX", 200)
    with pytest.raises(SceneError, match="100 triangles: more than ray-traced shadows can index"):
        bvh.pack(tris, bvh.build(v))


def test_world_triangles_expand_instances_and_number_the_cutouts():
    opacity = Texture(np.array([[[0.0], [1.0]], [[1.0], [1.0]]], np.float32), channels="r")
    mats = [lambert(), Material("/cut", (0.5, 0.5, 0.5), opacity=opacity, opacity_threshold=0.5)]
    quad = shapes.make_mesh("/q", shapes.tessellate_plane(1.0, 1.0, "Y"), np.eye(4), material=1)
    xforms = np.stack([shapes.translate(2.0, 0.0, 0.0), shapes.translate(0.0, 3.0, 0.0)])
    inst = shapes.make_mesh("/i", shapes.tessellate_plane(1.0, 1.0, "Y"), np.eye(4), material=0)
    from dataclasses import replace

    inst = replace(inst, instances=xforms)
    sc = scene([quad, inst], mats, [], camera((0, 5, 5), (0, 0, 0)))
    tris = bvh.world_triangles(sc)
    assert len(tris.vertices) == 2 * 3  # the quad's two triangles and two copies of the other's
    assert tris.materials == (1,)
    assert (tris.slot[:2] == 0).all() and (tris.slot[2:] == -1).all()
    ys = tris.vertices[2:, :, 1]
    np.testing.assert_allclose(np.sort(np.unique(np.round(ys, 6))), [0.0, 3.0])
    xs = tris.vertices[2:4, :, 0]
    assert xs.min() == pytest.approx(1.5) and xs.max() == pytest.approx(2.5)


@pytest.mark.parametrize("m", range(1, 7))
def test_every_power_of_two_prefix_of_the_sobol_points_is_a_net(m):
    # one point in each of the 2^m elementary intervals of every shape 2^-a x 2^-(m-a)
    p = maths.sobol_2d(2**m).astype(np.float64)
    for a in range(m + 1):
        cells = np.floor(p[:, 0] * 2**a).astype(int) * 2 ** (m - a) + np.floor(p[:, 1] * 2 ** (m - a)).astype(int)
        assert sorted(cells.tolist()) == list(range(2**m)), (m, a)


def test_the_cutout_atlas_keeps_each_mask_apart():
    where, (h, w) = shelf_pack([(16, 16), (4, 8000), (2, 2), (300, 5)], width=8192)
    rects = [(x, y, ww, hh) for (x, y), (hh, ww) in zip(where, [(16, 16), (4, 8000), (2, 2), (300, 5)])]
    for i, (x, y, ww, hh) in enumerate(rects):
        assert x + ww <= w and y + hh <= h
        for x2, y2, w2, h2 in rects[i + 1:]:
            assert x + ww <= x2 or x2 + w2 <= x or y + hh <= y2 or y2 + h2 <= y


def test_cut_masks_are_the_references_binary_masks():
    data = np.array([[[0.2], [0.7]], [[0.5], [0.49]]], np.float32)  # row 0 = top
    mats = [lambert(), Material("/cut", (1, 1, 1), opacity=Texture(data, channels="r"), opacity_threshold=0.5),
            Material("/gone", (1, 1, 1), opacity=0.0, opacity_threshold=0.5)]
    sc = scene([], mats, [], camera((0, 5, 5), (0, 0, 0)))
    (m1, t1), (m2, t2) = cut_masks(sc, (1, 2))
    np.testing.assert_array_equal(m1, [[1.0, 0.0], [0.0, 1.0]])  # opacity >= 0.5, row 0 = bottom
    assert t2 is None and m2.shape == (1, 1) and m2[0, 0] == 0.0


def test_a_clamped_timer_query_falls_back_to_the_wall_time():
    # Mesa clamps a query's 64-bit result read as 32 bits: a 6.9 s ray-traced pass read 4295 ms
    from rtcompare.gl.renderer import QUERY_CLAMP_NS, query_ms

    assert query_ms(QUERY_CLAMP_NS, 6883.3) == 6883.3
    assert query_ms(5_000_000, 6.1) == 5.0


@pytest.mark.parametrize("key, value", [("raytraced.rays", 0), ("raytraced.rays", 257), ("raytraced.denoise_radius", -1),
                                        ("raytraced.offset", -0.1), ("raytraced.offset", 0.5)])
def test_bad_ray_settings_are_refused_by_name(key, value):
    with pytest.raises(SettingsError, match=key.replace(".", r"\.")):
        RenderSettings().replace(**{key: value})


# ---------------------------------------------------------------- GL


@pytest.fixture(scope="module")
def ctx():
    c = require_gl()
    c.release()
    return True


def _vis(sc, size=64, **kw):
    from rtcompare.gl import render_gl

    res = render_gl(sc, RenderSettings().replace(**{**RAW, **kw}), size, size)
    return res.aovs["visibility"][:, :, 0].astype(np.float64), res.aovs["mask"][:, :, 0] > 0


def _lights():
    return {
        "sphere": SphereLight("/l", (0.3, 2.0, 0.2), 0.3, (40.0, 40.0, 40.0)),
        "point": SphereLight("/l", (0.3, 2.0, 0.2), 0.3, (40.0, 40.0, 40.0), treat_as_point=True),
        "disk": DiskLight("/l", (0.3, 2.0, 0.2), (0.0, -1.0, 0.0), 0.4, (40.0, 40.0, 40.0)),
        "rect": RectLight("/l", (0.3, 2.0, 0.2), (0.8, 0.0, 0.0), (0.0, 0.0, -0.5), (40.0, 40.0, 40.0)),
        "distant": DistantLight("/l", (0.3, -1.0, 0.1), 5.0, (3.0, 3.0, 3.0)),
    }


@pytest.mark.gl
@pytest.mark.parametrize("kind", sorted(_lights()))
def test_an_open_ground_is_lit_everywhere_under_each_light(ctx, kind):
    # no rays meet the receiver's own triangle, grazing or not, on a finely tessellated plane
    sc = scene([ground(6.0, segments=16)], [lambert()], [_lights()[kind]], camera((0.0, 1.2, 3.0), (0.0, 0.0, -1.0), fov=60.0))
    vis, mask = _vis(sc)
    assert mask.sum() > 1500
    assert vis[mask].min() == 1.0


@pytest.mark.gl
@pytest.mark.parametrize("kind", sorted(_lights()))
def test_a_roof_over_the_ground_leaves_it_in_umbra_under_each_light(ctx, kind):
    roof = shapes.make_mesh("/roof", shapes.tessellate_plane(40.0, 40.0, "Y"), shapes.translate(0.0, 1.0, 0.0))
    sc = scene([ground(6.0), roof], [lambert()], [_lights()[kind]], camera((0.0, 0.6, 2.0), (0.0, 0.0, -1.0), fov=50.0))
    vis, mask = _vis(sc)
    assert mask.sum() > 1000
    assert vis[mask].max() == 0.0


def _ridge():
    from test_contact_shadows import _ridge_exact, _ridge_scene

    return _ridge_scene, _ridge_exact


# mean |GL - exact| on the ground 2-40 cm behind a 2 cm ridge, 96², no denoiser, as
# measured (tests/test_contact_shadows.py's case; PCSS with its horizon: 0.0096 /
# 0.0274 / 0.0272). What is left is the rays' stratification and the ray offset's
# shorter shadow (raytraced.offset).
RIDGE_ERRORS = {3.0: 0.0036, 6.0: 0.0039, 10.0: 0.0013}


@pytest.mark.gl
@pytest.mark.parametrize("elevation", sorted(RIDGE_ERRORS))
def test_a_ridge_shadow_under_a_grazing_light_is_exact_up_to_its_rays(ctx, elevation):
    from gl_helpers import world_positions
    from rtcompare.gl import render_gl

    ridge_scene, ridge_exact = _ridge()
    sc = ridge_scene(elevation)
    res = render_gl(sc, RenderSettings().replace(**RAW), 96, 96)  # visibility, coverage and depth at once
    vis, mask = res.aovs["visibility"][:, :, 0].astype(np.float64), res.aovs["mask"][:, :, 0] > 0
    p = world_positions(sc.camera, res.aovs["depth"])
    behind = mask & (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 2]) < 0.3) & (p[:, :, 0] > 0.021) & (p[:, :, 0] < 0.4)
    assert behind.sum() > 1000
    err = float(np.abs(vis[behind] - ridge_exact(sc, p[:, :, 0])[behind]).mean())
    print(f"{elevation} degrees: mean error {err:.4f} ({behind.sum()} px)")
    assert err < RIDGE_ERRORS[elevation] + 0.002, f"{elevation} degrees: mean error {err:.4f}"


@pytest.mark.gl
def test_cutouts_cast_only_the_shadows_of_what_they_keep(ctx):
    # tests/test_gl_renderer.py's plate whose left half is cut away, under a small light
    from gl_helpers import cutout_plate_scene, cutout_plate_shadows, world_positions
    from rtcompare.gl import render_gl

    sc = cutout_plate_scene()
    res = render_gl(sc, RenderSettings().replace(**RAW), 96, 96)
    p = world_positions(sc.camera, res.aovs["depth"])
    vis = res.aovs["visibility"][:, :, 0]
    shadow_kept, shadow_cut = cutout_plate_shadows(p)
    assert shadow_kept.sum() > 10 and shadow_cut.sum() > 10
    assert vis[shadow_kept].max() == 0.0
    assert vis[shadow_cut].min() == 1.0


@pytest.mark.gl
def test_relief_is_ranked_above_every_shadow_map_against_its_committed_reference(ctx):
    # relief's grazing light is where the maps lose most (pcss_contact 0.9690 SSIM)
    from rtcompare.scoring import score_scene

    s = RenderSettings()
    traced = score_scene("relief", "shadows", "raytraced", s)
    best_map = score_scene("relief", "shadows", "pcss_contact", s)
    print(f"relief shadows: raytraced {traced.ssim:.4f}, pcss_contact {best_map.ssim:.4f}")
    assert traced.ssim >= 0.98
    assert traced.ssim > best_map.ssim + 0.01
