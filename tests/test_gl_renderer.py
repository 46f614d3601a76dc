"""GL renderer behaviour on small in-memory scenes (llvmpipe through EGL)."""

import math

import numpy as np
import pytest

from rtcompare.color import to_display
from rtcompare.errors import GLContextError, SettingsError
from rtcompare.gl import AOV_NAMES, Renderer, render_gl
from rtcompare.scene import DistantLight, DomeLight, Material, SphereLight, Texture
from rtcompare.scene import shapes
from rtcompare.settings import RenderSettings

from gl_helpers import ambient_albedo, box, camera, cutout_plate_scene, cutout_plate_shadows, ground, lambert, require_gl, scene, world_positions

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def ctx():
    c = require_gl()
    yield c
    c.release()


def render(ctx, sc, settings=None, size=64, **changes):
    settings = (settings or RenderSettings()).replace(**changes) if changes else (settings or RenderSettings())
    with Renderer(sc, ctx=ctx) as r:
        return r.render(settings, size, size)


def test_aov_subsets_render_the_same_pixels(ctx):
    # Asking for some AOVs renders only the passes they need (shading alone: no shadow
    # pass) and reads back only their textures; every AOV equals the full render's.
    sc = _plane_scene(blockers=[box("/blk", 0.3, (0.0, 0.5, 0.0), 1)])
    for settings in (RenderSettings(), RenderSettings().replace(supersample=2)):
        with Renderer(sc, ctx=ctx) as r:
            full = r.render(settings, 32, 32).aovs
            for names in (("shading",), ("visibility", "mask"), ("direct",), ("ao",), ("display", "mask"), ("depth", "normal", "albedo")):
                part = r.render(settings, 32, 32, aovs=names)
                assert tuple(part.aovs) == names
                for n in names:
                    np.testing.assert_allclose(part.aovs[n], full[n], rtol=1e-6, atol=1e-7, err_msg=n)
            t = r.render(settings, 32, 32, aovs=("ao",)).timings
            assert t["lighting"] == 0 and t["shadow_maps"] == 0 and t["composite"] == 0 and t["ssao"] > 0
    with Renderer(sc, ctx=ctx) as r, pytest.raises(SettingsError, match="aovs: unknown AOV 'colour'"):
        r.render(RenderSettings(), 16, 16, aovs=("colour",))


def test_a_frame_without_pass_timings_is_the_same_frame(ctx):
    # pass_timings=False drops the queries (and on llvmpipe the finish after every pass);
    # the images stay bit for bit the same, with and without cached shadow maps.
    sc = _plane_scene(blockers=[box("/blk", 0.3, (0.0, 0.5, 0.0), 1)])
    for cache in (True, False):
        with Renderer(sc, ctx=ctx, cache_shadow_maps=cache) as r:
            timed = r.render(RenderSettings(), 48, 48)
            plain = r.render(RenderSettings(), 48, 48, pass_timings=False)
            assert set(plain.timings) == {"readback", "total"} and plain.timings["total"] > 0
            assert set(timed.timings) > set(plain.timings)
            for n in AOV_NAMES:
                np.testing.assert_array_equal(plain.aovs[n], timed.aovs[n], err_msg=n)


class _Clock:
    """A perf_counter that moves 1 ms per read: pass times without real timing."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 1e-3
        return self.t


def test_pass_times_on_a_software_rasteriser_are_wall_times(ctx, monkeypatch):
    # llvmpipe: every timed pass ends with a finish and reads the clock around itself, no
    # timer query (Mesa's misread a G-buffer drawn alone as 0.4 ms of 27); a GPU renderer
    # (emulated) times its passes with queries instead.
    import rtcompare.gl.renderer as renderer_module

    sc = _plane_scene(blockers=[box("/blk", 0.3, (0.0, 0.5, 0.0), 1)])
    with Renderer(sc, ctx=ctx) as r:
        r.render(RenderSettings(), 32, 32)  # compile outside the fake clock
        made = []
        real_query = r.ctx.query

        def query(*args, **kwargs):
            made.append(kwargs)
            return real_query(*args, **kwargs)

        monkeypatch.setattr(r.ctx, "query", query, raising=False)
        monkeypatch.setattr(renderer_module.time, "perf_counter", _Clock())
        r._software = True
        t = r.render(RenderSettings(), 32, 32).timings
        assert made == []
        drawn = [p for p in ("gbuffer", "shadow_maps", "lighting", "ssao", "composite") if t[p] > 0]
        assert drawn == ["gbuffer", "lighting", "ssao", "composite"]  # shadow maps cached
        # each a whole number of the fake clock's ticks, together within the frame's
        assert all(t[p] == pytest.approx(round(t[p])) and t[p] >= 1.0 for p in drawn)
        assert sum(t[p] for p in renderer_module.PASS_NAMES) < t["total"]
        r._software = False
        t = r.render(RenderSettings(), 32, 32).timings
        assert len(made) >= 4 and all(k == {"time": True} for k in made)
        assert t["gbuffer"] >= 0.0 and t["total"] > 0


def _plane_scene(light=None, material=None, blockers=(), cam=None):
    light = light or SphereLight("/l", (0.0, 2.0, 0.0), 0.1, (10.0, 10.0, 10.0))
    mats = [material or lambert(albedo=0.8), lambert("/b", 0.5)]
    meshes = [ground(8.0)] + [b for b in blockers]
    cam = cam or camera((0.0, 3.0, 0.01), (0.0, 0.0, 0.0), fov=60.0, up=(0.0, 0.0, -1.0))
    return scene(meshes, mats, [light], cam)


# ---------------------------------------------------------------- conventions


def test_aovs_shapes_dtypes_and_orientation(ctx):
    # A box in the upper part of the image only: row 0 is the top.
    cam = camera((0, 0, 4), (0, 0, 0), fov=40.0)
    sc = scene([box("/b", 0.5, (0, 0.6, 0), 0)], [lambert()], [SphereLight("/l", (0, 2, 3), 0.1, (50, 50, 50))], cam)
    res = render(ctx, sc, size=48)
    assert set(res.aovs) == set(AOV_NAMES)
    for name, a in res.aovs.items():
        assert a.dtype == np.float32 and a.shape[:2] == (48, 48), name
        assert a.shape[2] == (1 if name in ("visibility", "ao", "depth", "mask") else 3), name
    mask = res.aovs["mask"][:, :, 0]
    assert mask[:24].sum() > 0 and mask[30:].sum() == 0
    assert set(np.unique(mask)) <= {0.0, 1.0}
    # no geometry: mask 0, visibility 1, ao 1, no lighting
    bg = mask == 0
    assert (res.aovs["visibility"][bg] == 1).all() and (res.aovs["ao"][bg] == 1).all()
    assert (res.aovs["shading"][bg] == 0).all()
    # depth is the view depth of the box's front face (z = 0.25, camera at z = 4)
    assert np.median(res.aovs["depth"][mask > 0]) == pytest.approx(3.75, abs=0.02)
    # timings per pass and total
    for k in ("gbuffer", "shadow_maps", "lighting", "ssao", "ao_blur", "composite", "total"):
        assert k in res.timings and res.timings[k] >= 0.0
    assert res.timings["total"] > 0


def test_display_is_to_display_of_color(ctx):
    sc = _plane_scene()
    s = RenderSettings().replace(**{"shading.exposure": 1.5})
    res = render(ctx, sc, s)
    np.testing.assert_array_equal(res.aovs["display"], to_display(res.aovs["color"], exposure=sc.camera.exposure + 1.5))


def test_render_is_deterministic(ctx):
    sc = _plane_scene(blockers=[box("/b", 0.4, (0.2, 1.0, 0.0), 1)])
    s = RenderSettings()
    with Renderer(sc, ctx=ctx, cache_shadow_maps=False) as r:
        a = r.render(s, 64, 64)
        b = r.render(s, 64, 64)
    c = render(ctx, sc, s)
    for name in AOV_NAMES:
        np.testing.assert_array_equal(a.aovs[name], b.aovs[name], err_msg=name)
        np.testing.assert_array_equal(a.aovs[name], c.aovs[name], err_msg=name)


def test_renderers_with_their_own_contexts_can_interleave():
    """Two open Renderers, each with its own EGL context, render alternately as if alone."""
    sc1 = _plane_scene(blockers=[box("/b", 0.4, (0.2, 1.0, 0.0), 1)])
    sc2 = _plane_scene()
    s = RenderSettings()
    with Renderer(sc1) as r1:
        alone = r1.render(s, 48, 48)
        with Renderer(sc2) as r2:
            other = r2.render(s, 48, 48)
            again = r1.render(s, 48, 48)
            other_again = r2.render(s, 48, 48)
    for name in AOV_NAMES:
        np.testing.assert_array_equal(alone.aovs[name], again.aovs[name], err_msg=name)
        np.testing.assert_array_equal(other.aovs[name], other_again.aovs[name], err_msg=name)
    assert not np.array_equal(alone.aovs["visibility"], other.aovs["visibility"])


# ---------------------------------------------------------------- radiometry


def test_lambertian_plane_under_sphere_light_matches_closed_form(ctx):
    L, r, h, albedo = 10.0, 0.1, 1.0, 0.8
    sc = _plane_scene(SphereLight("/l", (0.0, h, 0.0), r, (L, L, L)), lambert(albedo=albedo))
    res = render(ctx, sc, **{"shadows.technique": "none", "ao.technique": "none"})
    mask = res.aovs["mask"][:, :, 0] > 0
    p = world_positions(sc.camera, res.aovs["depth"])
    # directly below: radiance = albedo E / π with E = π L (r/d)²
    below = np.unravel_index(np.argmin(np.where(mask, np.linalg.norm(p - [0, 0, 0], axis=2), np.inf)), mask.shape)
    assert res.aovs["shading"][below][0] == pytest.approx(albedo * L * (r / h) ** 2, rel=0.01)
    # everywhere: albedo/π · I cosθ / d² with I = L π r²
    v = np.array([0.0, h, 0.0]) - p
    d = np.linalg.norm(v, axis=2)
    expected = albedo / math.pi * (L * math.pi * r * r) * (v[:, :, 1] / d) / d**2
    got = res.aovs["shading"][:, :, 1]
    np.testing.assert_allclose(got[mask], expected[mask], rtol=0.01)
    # unshadowed: direct == shading, visibility 1
    np.testing.assert_allclose(res.aovs["direct"][mask], res.aovs["shading"][mask], rtol=1e-6)


def test_distant_light_irradiance(ctx):
    d = np.array([0.3, -1.0, 0.2])
    d /= np.linalg.norm(d)
    sc = _plane_scene(DistantLight("/sun", d, 1.0, (3.0, 2.0, 1.0)), lambert(albedo=0.5))
    res = render(ctx, sc, **{"shadows.technique": "none", "ao.technique": "none"})
    mask = res.aovs["mask"][:, :, 0] > 0
    expected = 0.5 / math.pi * np.array([3.0, 2.0, 1.0]) * (-d[1])
    np.testing.assert_allclose(res.aovs["shading"][mask], np.broadcast_to(expected, (mask.sum(), 3)), rtol=1e-3)


def test_dome_ambient_term(ctx):
    # No emitter: color = La ρ AO, ρ = kd·D + F0·A + B at each pixel's N·V (maths.ambient_brdf_table),
    # kd = 0.96 base for a dielectric under Blinn-Phong (the spec/gloss conversion)
    base, rough = 0.5, 0.7
    sc = scene([ground(8.0)], [Material("/m", (base, base, base), roughness=rough)], [DomeLight("/dome", (0.2, 0.4, 0.8))],
               camera((0.0, 3.0, 0.01), (0.0, 0.0, 0.0), fov=60.0, up=(0.0, 0.0, -1.0)))
    res = render(ctx, sc, **{"ao.technique": "none"})
    mask = res.aovs["mask"][:, :, 0] > 0
    p = world_positions(sc.camera, res.aovs["depth"])
    v = np.asarray(sc.camera.position) - p
    nv = v[:, :, 1] / np.linalg.norm(v, axis=-1)
    rho = ambient_albedo(nv, rough, 0.96 * base, 0.04)
    expected = np.array([0.2, 0.4, 0.8]) * rho[mask][:, None]
    np.testing.assert_allclose(res.aovs["color"][mask], expected, rtol=3e-3)
    s = RenderSettings().replace(**{"shading.ambient": "constant", "shading.ambient_color": (1.0, 0.0, 0.0), "ao.technique": "none"})
    res = render(ctx, sc, s)
    np.testing.assert_allclose(res.aovs["color"][mask][:, 0], rho[mask], rtol=3e-3)
    # GGX takes principled's diffuse albedo, base × (1 − metallic)
    s = RenderSettings().replace(**{"ao.technique": "none", "shading.model": "ggx"})
    res = render(ctx, sc, s)
    np.testing.assert_allclose(res.aovs["color"][mask], np.array([0.2, 0.4, 0.8]) * ambient_albedo(nv, rough, base, 0.04)[mask][:, None], rtol=3e-3)


def test_normal_map_tilts_the_shading_normal(ctx):
    a = math.radians(30.0)
    nmap = Texture(np.tile(np.array([math.sin(a), 0.0, math.cos(a)], np.float32), (4, 4, 1)))
    sc = _plane_scene(material=Material("/n", (0.8, 0.8, 0.8), normal=nmap))
    res = render(ctx, sc, **{"ao.technique": "none"})
    mask = res.aovs["mask"][:, :, 0] > 0
    # tessellate_plane("Y"): u runs along +X, the normal is +Y
    np.testing.assert_allclose(res.aovs["normal"][mask], np.broadcast_to([math.sin(a), math.cos(a), 0.0], (mask.sum(), 3)), atol=2e-3)


# ---------------------------------------------------------------- shadows


@pytest.mark.parametrize("technique", ["hard", "pcf", "pcss"])
def test_unoccluded_plane_is_fully_visible_and_open(ctx, technique):
    sc = _plane_scene()
    res = render(ctx, sc, **{"shadows.technique": technique, "ao.technique": "ssao"})
    mask = res.aovs["mask"][:, :, 0] > 0
    assert mask.all()
    assert res.aovs["visibility"][mask].min() == 1.0
    assert res.aovs["ao"][mask].min() > 0.99


@pytest.mark.parametrize("sphere_map", ["cube", "perspective"])
def test_hard_shadow_umbra_is_black(ctx, sphere_map):
    # light (0, 2, 0), 0.4 m square blocker at 1 m around x = 0.5: shadow square of
    # 0.8 m around x = 1 on the ground, seen from above beside the blocker
    cam = camera((1.0, 3.0, 0.01), (1.0, 0.0, 0.0), fov=60.0, up=(0.0, 0.0, -1.0))
    sc = _plane_scene(blockers=[box("/b", 0.4, (0.5, 1.0, 0.0), 1, sy=0.05)], cam=cam)
    res = render(ctx, sc, **{"shadows.technique": "hard", "shadows.sphere_map": sphere_map}, size=96)
    p = world_positions(sc.camera, res.aovs["depth"])
    vis = res.aovs["visibility"][:, :, 0]
    on_ground = np.abs(p[:, :, 1]) < 1e-3
    inner = on_ground & (np.abs(p[:, :, 0] - 1.0) < 0.3) & (np.abs(p[:, :, 2]) < 0.3)
    outer = on_ground & ((np.abs(p[:, :, 0] - 1.0) > 0.55) | (np.abs(p[:, :, 2]) > 0.55))
    assert inner.sum() > 10 and outer.sum() > 100
    assert vis[inner].max() == 0.0
    assert vis[outer].min() == 1.0
    # direct lighting follows the visibility; unshadowed shading does not
    assert res.aovs["direct"][inner].max() == 0.0 and res.aovs["shading"][inner].min() > 0.0


def _crossing(x, v, level):
    """First x where the non-decreasing profile v reaches ``level`` (linear between samples)."""
    i = int(np.argmax(v >= level))
    if i == 0:
        return float(x[0])
    t = (level - v[i - 1]) / max(v[i] - v[i - 1], 1e-12)
    return float(x[i - 1] + t * (x[i] - x[i - 1]))


def _edge_penumbra(ctx, light_radius, plate_height, technique="pcss", size=128):
    """10–90 % width of the penumbra of a plate's straight edge, metres along the ground."""
    H = 3.0
    light = SphereLight("/l", (-1.0, H, 0.0), light_radius, (10.0, 10.0, 10.0))
    plate = box("/plate", 1.0, (-2.5, plate_height, 0.0), 1, sx=5.0, sy=0.01, sz=5.0)  # x in [-5, 0]
    x_edge = -1.0 + 1.0 * H / (H - plate_height)  # where the edge's shadow falls on the ground
    cam = camera((x_edge, 2.0, 0.001), (x_edge, 0.0, 0.0), fov=50.0, up=(0.0, 0.0, -1.0))
    sc = _plane_scene(light, blockers=[plate], cam=cam)
    s = RenderSettings().replace(**{"shadows.technique": technique, "ao.technique": "none", "pcss.filter_taps": 64})
    res = render(ctx, sc, s, size=size)
    p = world_positions(sc.camera, res.aovs["depth"])
    vis = res.aovs["visibility"][:, :, 0]
    rows = slice(size // 2 - 20, size // 2 + 20)
    x = p[rows, :, 0].mean(axis=0)
    v = vis[rows, :].mean(axis=0)
    ground_cols = np.abs(p[rows, :, 1]).max(axis=0) < 1e-3
    x, v = x[ground_cols], v[ground_cols]
    order = np.argsort(x)
    x, v = x[order], np.maximum.accumulate(v[order])
    return _crossing(x, v, 0.9) - _crossing(x, v, 0.1), x_edge


def test_pcss_penumbra_grows_with_blocker_distance_and_light_size(ctx):
    w_low, _ = _edge_penumbra(ctx, 0.2, 0.5)
    w_high, _ = _edge_penumbra(ctx, 0.2, 1.5)
    w_big, _ = _edge_penumbra(ctx, 0.4, 1.5)
    assert w_high > 2.0 * w_low
    assert w_big / w_high == pytest.approx(2.0, rel=0.25)
    # the 10–90 % width of a disk light's edge penumbra is ~0.67 of its full width
    # (w = (d_r − d_b)·2r/d_b along the light's ray, stretched by 1/cos on the ground)
    H, h, r = 3.0, 1.5, 0.2
    d_b = math.hypot(1.0, H - h)
    d_r = d_b * H / (H - h)
    cos_t = H / math.hypot(1.0 + (-1.0 + H / (H - h)), H)
    full = (d_r - d_b) * 2 * r / d_b / cos_t
    assert 0.4 * full < w_high < 1.0 * full
    # hard shadows have (almost) no penumbra
    w_hard, _ = _edge_penumbra(ctx, 0.2, 1.5, technique="hard")
    assert w_hard < 0.25 * w_high


def test_cube_map_shadows_every_wall_of_a_closed_room(ctx):
    room = box("/room", 4.0, (0.0, 0.0, 0.0), 0)
    axes = [np.eye(3)[i] * s for i in range(3) for s in (1.0, -1.0)]
    blockers = [box(f"/b{i}", 0.2, tuple(0.5 * a), 1) for i, a in enumerate(axes)]
    light = SphereLight("/l", (0.0, 0.0, 0.0), 0.02, (100.0, 100.0, 100.0))
    for i, a in enumerate(axes):
        u = np.roll(a, 1) if a.sum() > 0 else np.roll(-a, 1)
        eye = -0.5 * a + 1.2 * u
        target = 2.0 * a
        up = np.roll(u, 1)
        sc = scene([room, *blockers], [lambert(albedo=0.8), lambert("/b", 0.5)], [light], camera(eye, target, fov=70.0, up=up))
        res = render(ctx, sc, **{"shadows.technique": "hard", "ao.technique": "none"}, size=64)
        p = world_positions(sc.camera, res.aovs["depth"])
        vis = res.aovs["visibility"][:, :, 0]
        dist = np.linalg.norm(p - target, axis=2)
        wall = np.abs(p @ a - 2.0) < 1e-3
        centre = wall & (dist < 0.15)
        lit = wall & (dist > 0.8) & (dist < 1.5)
        assert centre.sum() > 0 and lit.sum() > 20, f"wall {a}"
        assert vis[centre].max() == 0.0, f"no shadow on wall {a}"
        assert vis[lit].min() == 1.0, f"spurious shadow on wall {a}"


def test_cutouts_are_alpha_tested_in_both_passes(ctx):
    # A blocker plate whose left half is cut away (opacity 0 < threshold 0.5).
    sc = cutout_plate_scene()
    res = render(ctx, sc, **{"shadows.technique": "hard", "ao.technique": "none"}, size=96)
    p = world_positions(sc.camera, res.aovs["depth"])
    vis = res.aovs["visibility"][:, :, 0]
    # the plate's kept half (x > 0) is seen at y = 1; through the cut half the ground shows
    kept = (np.abs(p[:, :, 1] - 1.0) < 1e-3)
    assert kept.sum() > 50 and (p[kept][:, 0] > -0.02).all()
    # the shadow only behind the kept half
    shadow_kept, shadow_cut = cutout_plate_shadows(p)
    assert shadow_kept.sum() > 10 and shadow_cut.sum() > 10
    assert vis[shadow_kept].max() == 0.0
    assert vis[shadow_cut].min() == 1.0


# ---------------------------------------------------------------- ambient occlusion


def _corner_ao_reference(x, radius, n=20000):
    """Cosine-weighted visibility within ``radius`` of a floor point at distance x from a wall (numpy MC)."""
    rng = np.random.default_rng(0)
    u1, u2 = rng.random(n), rng.random(n)
    rr, phi = np.sqrt(u1), 2 * math.pi * u2
    d = np.stack([rr * np.cos(phi), np.sqrt(1 - u1), rr * np.sin(phi)], 1)  # y up, wall at x = -x0 (normal +x)
    out = []
    for x0 in np.atleast_1d(x):
        t = np.where(d[:, 0] < 0, x0 / np.maximum(-d[:, 0], 1e-12), np.inf)
        out.append(float((t > radius).mean()))
    return np.array(out)


@pytest.mark.parametrize("technique", ["ssao", "ssao_blur"])
def test_corner_ao_darkens_towards_the_crease(ctx, technique):
    R = 0.5
    wall = shapes.make_mesh("/wall", shapes.tessellate_plane(8.0, 8.0, "X"), shapes.translate(0.0, 0.0, 0.0))
    floor = ground(8.0)
    cam = camera((1.6, 1.2, 0.0), (0.4, 0.0, 0.0), fov=60.0)
    sc = scene([floor, wall], [lambert(albedo=0.8)], [SphereLight("/l", (2, 2, 0), 0.1, (10, 10, 10))], cam)
    res = render(ctx, sc, **{"ao.technique": technique, "ao.radius": R}, size=96)
    p = world_positions(cam, res.aovs["depth"])
    ao = res.aovs["ao"][:, :, 0]
    on_floor = (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 2]) < 0.5)
    bins = [(0.02, 0.08), (0.1, 0.2), (0.25, 0.4), (0.6, 1.0)]
    means = []
    for lo, hi in bins:
        sel = on_floor & (p[:, :, 0] > lo) & (p[:, :, 0] < hi)
        assert sel.sum() > 10
        means.append(ao[sel].mean())
    assert all(a < b for a, b in zip(means, means[1:])), means
    assert means[0] < 0.8 and means[-1] > 0.97
    # close to the cosine-weighted visibility within R (a heightfield estimate)
    ref = _corner_ao_reference([(lo + hi) / 2 for lo, hi in bins], R)
    np.testing.assert_allclose(means, ref, atol=0.08)


# ---------------------------------------------------------------- settings and lifetime


def test_bad_settings_are_clear_errors():
    with pytest.raises(SettingsError, match=r"ao\.radius"):
        RenderSettings().replace(**{"ao.radius": -1.0})
    with pytest.raises(SettingsError, match=r"ao\.samples"):
        RenderSettings().replace(**{"ao.samples": 0})
    with pytest.raises(SettingsError, match=r"ao\.steps"):
        RenderSettings().replace(**{"ao.steps": 0})
    with pytest.raises(SettingsError, match=r"shadows\.technique"):
        RenderSettings().replace(**{"shadows.technique": "vsm"})
    with pytest.raises(SettingsError, match=r"pcss\.filter_taps"):
        RenderSettings().replace(**{"pcss.filter_taps": 0})
    with pytest.raises(SettingsError, match=r"shading\.fresnel"):
        RenderSettings().replace(**{"shading.fresnel": "yes"})


def test_bad_image_size_is_a_settings_error(ctx):
    with Renderer(_plane_scene(), ctx=ctx) as r:
        with pytest.raises(SettingsError, match="width"):
            r.render(RenderSettings(), 0, 64)


def test_context_failure_says_what_to_install(monkeypatch):
    import moderngl

    from rtcompare.gl import context

    def boom(**kw):
        raise Exception("eglGetDisplay failed")

    monkeypatch.setattr(moderngl, "create_context", boom)
    with pytest.raises(GLContextError, match="libegl1 libegl-mesa0 libgl1-mesa-dri"):
        context.create_context()


def test_renderer_reuses_programs_and_rebuilds_only_what_changes(ctx):
    sc = _plane_scene(blockers=[box("/b", 0.4, (0.2, 1.0, 0.0), 1)])
    s = RenderSettings()
    with Renderer(sc, ctx=ctx) as r:
        r.render(s, 64, 64)
        compiles = r.programs.compiles
        vbos = [g.vbo for g in r._groups]
        sm = r._shadow_maps[0].texture
        r.render(s.replace(**{"pcss.light_size_scale": 2.0, "ao.radius": 0.3}), 64, 64)
        assert r.programs.compiles == compiles  # uniforms only
        assert r._shadow_maps[0].texture is sm
        t = r.render(s, 64, 64).timings
        assert t["shadow_maps"] == 0.0  # static scene: the map is kept
        r.render(s.replace(**{"shadows.resolution": 512}), 64, 64)
        assert r._shadow_maps[0].texture is not sm and r._shadow_maps[0].resolution == 512
        assert [g.vbo for g in r._groups] == vbos
        r.render(s.replace(**{"ao.samples": 8}), 64, 64)
        assert r.programs.compiles == compiles + 1  # the kernel size is a define
    assert r._released


def test_supersample_box_downsamples(ctx):
    sc = _plane_scene(blockers=[box("/b", 0.4, (0.2, 1.0, 0.0), 1)])
    s = RenderSettings().replace(**{"shadows.technique": "hard", "ao.technique": "none"})
    one = render(ctx, sc, s, size=32)
    two = render(ctx, sc, s.replace(supersample=2), size=32)
    assert two.aovs["color"].shape == one.aovs["color"].shape == (32, 32, 3)
    # supersampled hard shadow edges get fractional visibility
    v = two.aovs["visibility"]
    assert ((v > 0.05) & (v < 0.95)).any() and not ((one.aovs["visibility"] > 0.05) & (one.aovs["visibility"] < 0.95)).any()


def test_render_gl_one_shot():
    require_gl().release()
    res = render_gl(_plane_scene(), RenderSettings(), 16, 16)
    assert res.aovs["color"].shape == (16, 16, 3) and "llvmpipe" in res.renderer or res.renderer


def test_disk_and_rect_lights_are_area_weighted_points(ctx):
    from rtcompare.scene import DiskLight, RectLight

    L, h, albedo = 5.0, 2.0, 0.8
    for light, area in ((DiskLight("/disk", (0.0, h, 0.0), (0.0, -1.0, 0.0), 0.1, (L, L, L)), math.pi * 0.01),
                        (RectLight("/rect", (0.0, h, 0.0), (0.2, 0.0, 0.0), (0.0, 0.0, -0.3), (L, L, L)), 0.06)):
        sc = _plane_scene(light, lambert(albedo=albedo))
        res = render(ctx, sc, **{"shadows.technique": "pcss", "ao.technique": "none"})
        mask = res.aovs["mask"][:, :, 0] > 0
        p = world_positions(sc.camera, res.aovs["depth"])
        v = np.array([0.0, h, 0.0]) - p
        d = np.linalg.norm(v, axis=2)
        cos = v[:, :, 1] / d  # both at the receiver and at the (downward-facing) light
        expected = albedo / math.pi * L * area * cos * cos / d**2
        np.testing.assert_allclose(res.aovs["shading"][:, :, 0][mask], expected[mask], rtol=0.01)
        assert res.aovs["visibility"][mask].min() == 1.0
    # a one-sided light facing away lights nothing
    sc = _plane_scene(DiskLight("/up", (0.0, h, 0.0), (0.0, 1.0, 0.0), 0.1, (L, L, L)))
    assert render(ctx, sc).aovs["shading"].max() == 0.0


def test_visibility_is_weighted_by_each_lights_unshadowed_irradiance(ctx):
    # Two lights; a blocker hides only light A from the ground around x = 1.
    la = SphereLight("/a", (0.0, 2.0, 0.0), 0.02, (10.0, 10.0, 10.0))
    lb = SphereLight("/b", (3.0, 2.0, 0.0), 0.02, (5.0, 5.0, 5.0))
    cam = camera((1.0, 3.0, 0.01), (1.0, 0.0, 0.0), fov=60.0, up=(0.0, 0.0, -1.0))
    sc = _plane_scene(blockers=[box("/blk", 0.4, (0.5, 1.0, 0.0), 1, sy=0.05)], cam=cam)
    sc = scene(sc.meshes, sc.materials, [la, lb], cam)
    res = render(ctx, sc, **{"shadows.technique": "hard", "ao.technique": "none"}, size=96)
    p = world_positions(cam, res.aovs["depth"])
    umbra = (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 0] - 1.0) < 0.25) & (np.abs(p[:, :, 2]) < 0.25)
    assert umbra.sum() > 10
    def irradiance(light):
        v = np.asarray(light.position) - p
        d = np.linalg.norm(v, axis=2)
        return light.intensity[0] * (v[:, :, 1] / d) / d**2
    ea, eb = irradiance(la), irradiance(lb)
    np.testing.assert_allclose(res.aovs["visibility"][:, :, 0][umbra], (eb / (ea + eb))[umbra], rtol=2e-3)
    # direct = light B alone there
    np.testing.assert_allclose(res.aovs["direct"][:, :, 0][umbra], (0.8 / math.pi * eb)[umbra], rtol=0.01)


def test_background_shows_the_dome_latlong(ctx):
    # 8 columns of value = column index; u = 0 at -Z, u = 0.25 at +X (Storm/Mitsuba).
    tex = Texture(np.tile(np.arange(8, dtype=np.float32)[None, :, None], (1, 1, 3)))
    dome = DomeLight("/dome", (1.0, 1.0, 1.0), texture=tex)
    for column in (2, 5):
        phi = 2 * math.pi * (column + 0.5) / 8
        d = np.array([math.sin(phi), 0.0, -math.cos(phi)])
        sc = scene([ground(1.0, y=-50.0)], [lambert()], [dome], camera((0, 0, 0), d, fov=10.0))
        res = render(ctx, sc, **{"ao.technique": "none"}, size=16)
        assert res.aovs["mask"][8, 8, 0] == 0
        assert res.aovs["color"][8, 8, 0] == pytest.approx(column, abs=0.05)


@pytest.mark.parametrize("scale", [1.0, 1e5])
def test_textures_keep_their_values_half_or_float(ctx, scale):
    """LDR textures upload as half floats, HDR ones beyond float16 range stay float32 (renderer.HALF_TEXTURE_MAX).

    An HDR dome with a 1e5 sun column must not turn into inf (float16 tops out at 65504).
    """
    values = (np.arange(8, dtype=np.float32) + 0.3) * np.float32(scale)
    tex = Texture(np.tile(values[None, :, None], (1, 1, 3)))
    dome = DomeLight("/dome", (1.0, 1.0, 1.0), texture=tex)
    for column in (2, 5):
        phi = 2 * math.pi * (column + 0.5) / 8
        d = np.array([math.sin(phi), 0.0, -math.cos(phi)])
        sc = scene([ground(1.0, y=-50.0)], [lambert()], [dome], camera((0, 0, 0), d, fov=10.0))
        c = float(render(ctx, sc, **{"ao.technique": "none"}, size=16).aovs["color"][8, 8, 0])
        # the dome is filtered bilinearly: the view direction sits within 0.01 texel of the column centre
        assert math.isfinite(c) and c == pytest.approx(float(values[column]), abs=0.02 * scale), (scale, column, c)


def _distant_edge_penumbra(ctx, angle, plate_height, size=128):
    d = np.array([0.5, -1.0, 0.0])
    d /= np.linalg.norm(d)
    plate = box("/plate", 1.0, (-2.5, plate_height, 0.0), 1, sx=5.0, sy=0.01, sz=5.0)  # x in [-5, 0]
    x_edge = plate_height * 0.5
    cam = camera((x_edge, 2.0, 0.001), (x_edge, 0.0, 0.0), fov=12.0, up=(0.0, 0.0, -1.0))
    sc = _plane_scene(DistantLight("/sun", d, angle, (5.0, 5.0, 5.0)), blockers=[plate], cam=cam)
    s = RenderSettings().replace(**{"shadows.technique": "pcss", "ao.technique": "none", "pcss.filter_taps": 64})
    res = render(ctx, sc, s, size=size)
    p = world_positions(sc.camera, res.aovs["depth"])
    rows = slice(size // 2 - 20, size // 2 + 20)
    x = p[rows, :, 0].mean(axis=0)
    v = np.maximum.accumulate(res.aovs["visibility"][rows, :, 0].mean(axis=0)[np.argsort(x)])
    x = np.sort(x)
    return _crossing(x, v, 0.9) - _crossing(x, v, 0.1)


def test_distant_light_pcss_penumbra_follows_the_angular_diameter(ctx):
    w1 = _distant_edge_penumbra(ctx, 4.0, 0.5)
    w2 = _distant_edge_penumbra(ctx, 4.0, 1.0)
    w3 = _distant_edge_penumbra(ctx, 8.0, 1.0)
    assert w2 / w1 == pytest.approx(2.0, rel=0.3)
    assert w3 / w2 == pytest.approx(2.0, rel=0.3)
    # full width along the ray Δd·2·tan(θ/2), Δd = h / cos, stretched by 1/cos on the ground
    cos = 1.0 / math.sqrt(1.25)
    full = (1.0 / cos) * 2 * math.tan(math.radians(2.0)) / cos
    assert 0.4 * full < w2 < 1.0 * full


def test_shadow_denoiser_removes_rotation_noise_but_keeps_the_penumbra(ctx):
    light = SphereLight("/l", (-1.0, 3.0, 0.0), 0.3, (10.0, 10.0, 10.0))
    plate = box("/plate", 1.0, (-2.5, 1.5, 0.0), 1, sx=5.0, sy=0.01, sz=5.0)
    x_edge = -1.0 + 3.0 / 1.5
    cam = camera((x_edge, 2.0, 0.001), (x_edge, 0.0, 0.0), fov=50.0, up=(0.0, 0.0, -1.0))
    sc = _plane_scene(light, blockers=[plate], cam=cam)
    out = {}
    for radius in (0, 2):
        s = RenderSettings().replace(**{"shadows.technique": "pcss", "ao.technique": "none", "shadows.denoise_radius": radius})
        v = render(ctx, sc, s, size=128).aovs["visibility"][:, :, 0].astype(np.float64)
        rows = v[30:100]
        mean = rows.mean(axis=0, keepdims=True)  # the edge runs along the rows
        pen = (mean[0] > 0.1) & (mean[0] < 0.9)
        out[radius] = (float((rows - mean)[:, pen].std()), mean[0], v)
    assert out[2][0] < 0.5 * out[0][0]
    np.testing.assert_allclose(out[2][1], out[0][1], atol=0.05)  # same penumbra profile
    assert out[2][2].max() == 1.0 and out[2][2].min() == 0.0


_ATTR_SHADER = """
#if defined(VERTEX_SHADER)
in vec3 {name};
in vec2 in_uv;
out vec2 v_uv;
void main() {{
    v_uv = in_uv;
    gl_Position = vec4({name}, 1.0);
}}
#endif

#if defined(FRAGMENT_SHADER)
in vec2 v_uv;
out vec4 o_color;
void main() {{ o_color = vec4(v_uv, 0.0, 1.0); }}
#endif
"""


def test_vertex_arrays_bind_the_declared_attributes_and_reject_unknown_ones(ctx, tmp_path):
    from rtcompare.gl.renderer import SHARED_CONSTANTS
    from rtcompare.gl.shaders import ProgramCache, ShaderError

    (tmp_path / "good.glsl").write_text(_ATTR_SHADER.format(name="in_position"))
    (tmp_path / "bad.glsl").write_text(_ATTR_SHADER.format(name="in_positon"))
    programs = ProgramCache(ctx, SHARED_CONSTANTS, shader_dir=tmp_path)
    try:
        with Renderer(_plane_scene(), ctx=ctx) as r:
            g = r._groups[0]
            good = programs.get("good.glsl")
            # only in_position and in_uv are bound; in_normal and in_tangent become padding
            assert r._vao(g, good) is r._vao(g, good)
            with pytest.raises(ShaderError, match="in_positon"):
                r._vao(g, programs.get("bad.glsl"))
    finally:
        programs.release()
