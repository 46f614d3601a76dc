"""Reference renders against closed-form answers (small images, seconds each)."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from rtcompare.reference import closed_form as cf
from rtcompare.reference.noise import masked_psnr
from rtcompare.reference.render import display, render_half, render_reference
from rtcompare.scene import model as M
from rtcompare.scene import shapes as S
from rtcompare.settings import RenderSettings

pytestmark = pytest.mark.mitsuba

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _covered(res):
    return res.mask[:, :, 0] > 0.5


def test_open_plane_ao_and_visibility_are_one():
    scene = cf.open_plane_scene()
    for aov in ("ao", "visibility"):
        res = render_reference(scene, aov, 32, 32, spp=32)
        cov = _covered(res)
        assert 0.3 < cov.mean() < 1.0, "the view should show the plane and some sky"
        assert np.all(res.image[cov] == 1.0), aov
        assert np.all(res.image[~cov] == 0.0), aov
        assert res.floor_psnr == math.inf
    assert res.lit is not None and np.all(res.lit[cov] == 1.0)


@pytest.mark.parametrize("aov", ["shading", "direct", "color"])
def test_lambert_plane_under_a_sphere_light(aov):
    r, L, d, albedo = 0.1, 10.0, 1.0, 0.8
    scene, expected = cf.lambert_plane_under_sphere(r, L, d, albedo)
    # 32²: pixel (24, 24) lies on the plane's diagonal edge, where a re-traced ray once slipped
    # through the crack between the two triangles (the native integrators restart the primary ray).
    res = render_reference(scene, aov, 32, 32, spp=32)
    want = expected(32, 32)
    centre = res.image[15:17, 15:17, :].mean()
    assert centre == pytest.approx(albedo * L * (r / d) ** 2, rel=0.01)
    # Every pixel, against the exact sphere irradiance at its own point.
    np.testing.assert_allclose(res.image, np.repeat(want, 3, axis=2), rtol=0.01)


def test_distant_light_irradiance_with_and_without_an_angle():
    mat = cf.lambert_material(0.5)
    plane = S.make_mesh("plane", S.tessellate_plane(4, 4, axis="Y"))
    cam = M.Camera("c", S.look_at((0, 1, 0), (0, 0, 0), up=(0, 0, -1)), 20, 20)
    for angle in (0.0, 2.0):
        sun = M.DistantLight("sun", (0, -1, 0), angle, (3.0, 3.0, 3.0))
        scene = M.Scene("sun", (plane,), (mat,), (sun,), cam)
        res = render_reference(scene, "shading", 8, 8, spp=32)
        np.testing.assert_allclose(res.image, 0.5 / math.pi * 3.0, rtol=0.005, err_msg=f"angle {angle}")
        vis = render_reference(scene, "visibility", 8, 8, spp=32)
        assert np.all(vis.image == 1.0)


def test_disk_and_rect_lights_emit_along_their_normal():
    mat = cf.lambert_material(1.0)
    plane = S.make_mesh("plane", S.tessellate_plane(4, 4, axis="Y"))
    cam = M.Camera("c", S.look_at((0, 0.5, 0), (0, 0, 0), up=(0, 0, -1)), 4, 4)
    R, h, L = 0.3, 1.0, 2.0
    down = M.DiskLight("disk", (0, h, 0), (0, -1, 0), R, (L, L, L))
    up = M.DiskLight("disk", (0, h, 0), (0, 1, 0), R, (L, L, L))
    # Irradiance under the centre of a disk: π L R² / (R² + h²).
    want = L * R * R / (R * R + h * h)
    res = render_reference(M.Scene("d", (plane,), (mat,), (down,), cam), "shading", 8, 8, spp=32)
    assert res.image.mean() == pytest.approx(want, rel=0.01)
    res = render_reference(M.Scene("d", (plane,), (mat,), (up,), cam), "shading", 8, 8, spp=32)
    assert res.image.max() == 0.0
    # A small rect light: E ≈ L·A/h² below it when it faces down, nothing when it faces up.
    a = 0.05
    rect_down = M.RectLight("rect", (0, h, 0), (0, 0, a), (a, 0, 0), (L, L, L))
    rect_up = M.RectLight("rect", (0, h, 0), (a, 0, 0), (0, 0, a), (L, L, L))
    assert rect_down.normal[1] == pytest.approx(-1.0) and rect_up.normal[1] == pytest.approx(1.0)
    res = render_reference(M.Scene("r", (plane,), (mat,), (rect_down,), cam), "shading", 8, 8, spp=32)
    assert res.image.mean() == pytest.approx(L * a * a / (math.pi * h * h), rel=0.01)
    res = render_reference(M.Scene("r", (plane,), (mat,), (rect_up,), cam), "shading", 8, 8, spp=32)
    assert res.image.max() == 0.0


def test_dome_seen_directly_constant_and_latlong_orientation():
    """Sky pixels show the dome; the latlong maps -Z to u = 0 and +X to u = 0.25 (as Storm), +Y to the top row."""
    # Quarter centres: u = 0.125 between -Z and +X, 0.375 between +X and +Z, ...
    cam_dirs = {"+X-Z": (1, 0, -1), "+X+Z": (1, 0, 1), "-X+Z": (-1, 0, 1), "-X-Z": (-1, 0, -1), "+Y": (0, 1, 0)}
    constant = M.DomeLight("dome", (0.4, 0.3, 0.2))
    # Columns coloured by quarter of u; the top rows brighter.
    tex = np.zeros((16, 32, 3), np.float32)
    for q, colour in enumerate([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0)]):
        tex[:, q * 8:(q + 1) * 8] = colour
    tex[:2] = (0.5, 0.5, 0.5)
    latlong = M.DomeLight("dome", (2.0, 2.0, 2.0), texture=M.Texture(tex))
    expect = {"+X-Z": (2, 0, 0), "+X+Z": (0, 2, 0), "-X+Z": (0, 0, 2), "-X-Z": (2, 2, 0), "+Y": (1, 1, 1)}
    nothing = S.make_mesh("far", S.tessellate_plane(0.01, 0.01, axis="Y"), S.translate(0, -50, 0))
    mat = cf.lambert_material()
    for name, d in cam_dirs.items():
        up = (0, 0, -1) if name == "+Y" else (0, 1, 0)
        # The image centre looks along d; the quarter boundaries sit at ±45°, so a 20° view stays inside one.
        cam = M.Camera("c", S.look_at((0, 0, 0), d, up=up), 20, 20)
        for dome, want in ((constant, (0.4, 0.3, 0.2)), (latlong, expect[name])):
            res = render_reference(M.Scene("d", (nothing,), (mat,), (dome,), cam), "color", 12, 12, spp=2)
            assert res.mask.max() == 0.0
            np.testing.assert_allclose(res.image[5:7, 5:7].reshape(-1, 3).mean(0), want, atol=1e-3, err_msg=name)


def test_ao_at_a_crease_matches_the_cosine_weighted_closed_form():
    scene, floor_x = cf.crease_scene(view_width=1.0)
    radius = 0.5
    settings = RenderSettings().replace(**{"ao.radius": radius})
    res = render_reference(scene, "ao", 32, 32, settings, spp=512)
    want = cf.ao_crease_value(floor_x(32, 32), radius)
    err = res.image[:, :, 0] - want
    noise_rms = 10 ** (-res.floor_psnr / 20)
    assert np.sqrt(np.mean(err**2)) < 2 * noise_rms + 2e-3
    # Nearest the crease (x ≪ radius) it is ≈ 0.5; from x ≥ radius on it is 1.
    near = floor_x(32, 32) < 0.02
    assert near.any() and np.allclose(res.image[:, :, 0][near], 0.5, atol=0.03)
    far = floor_x(32, 32) > radius + 0.02
    assert far.any() and np.all(res.image[:, :, 0][far] == 1.0)


def test_ao_at_a_crease_with_a_large_radius_is_one_half():
    scene, floor_x = cf.crease_scene(size=400.0, view_width=0.5)
    settings = RenderSettings().replace(**{"ao.radius": 100.0})
    res = render_reference(scene, "ao", 16, 16, settings, spp=512)
    assert res.image.mean() == pytest.approx(cf.ao_crease_value(floor_x(16, 16), 100.0).mean(), abs=0.01)
    assert res.image.mean() == pytest.approx(0.5, abs=0.01)


def test_ao_inside_a_closed_box_is_zero():
    scene = cf.closed_box_scene(1.0)
    settings = RenderSettings().replace(**{"ao.radius": 2.0})
    res = render_reference(scene, "ao", 16, 16, settings, spp=32)
    assert _covered(res).all()
    assert np.all(res.image == 0.0)


def test_image_orientation_and_fov_match_the_gl_projection():
    """Row 0 is the top; a marker projected with Camera.projection_matrix lands where the rasterizer puts it."""
    mat = cf.lambert_material()
    marker_pos = np.array([0.6, 0.35, 0.0])
    marker = S.make_mesh("marker", S.tessellate_cube(0.08), S.translate(*marker_pos))
    cam = M.Camera("c", S.look_at((0, 0, 3), (0, 0, 0)), 30, 40)
    scene = M.Scene("o", (marker,), (mat,), (M.SphereLight("l", (0, 3, 3), 0.1, (1, 1, 1)),), cam)
    w, h = 48, 32
    res = render_reference(scene, "ao", w, h, spp=2)
    clip = cam.projection_matrix(w, h) @ cam.view_matrix() @ np.append(marker_pos, 1.0)
    ndc = clip[:2] / clip[3]
    col = int((ndc[0] + 1) / 2 * w)
    row = int((1 - ndc[1]) / 2 * h)
    assert ndc[0] > 0 and ndc[1] > 0  # upper right
    assert res.mask[row, col, 0] == 1.0
    assert res.mask.sum() < 12  # only the marker
    ys, xs = np.nonzero(res.mask[:, :, 0])
    assert abs(xs.mean() - col) <= 1.5 and abs(ys.mean() - row) <= 1.5
    # Every pixel-centre ray agrees with the GL projection's directions.
    d = cf.pixel_directions(cam, w, h)
    assert d[0, -1, 0] > 0 and d[0, -1, 1] > 0  # top-right pixel looks right and up


def test_texture_rows_and_normal_map_orientation():
    """Texture row 0 is the top of the image (st t = 1); the normal map tilts towards +u."""
    top_red = np.zeros((4, 4, 3), np.float32)
    top_red[:2] = (1.0, 0.0, 0.0)
    top_red[2:] = (0.0, 0.0, 1.0)
    tilt = np.zeros((4, 4, 3), np.float32)
    tilt[:] = (math.sin(0.5), 0.0, math.cos(0.5))  # tangent-space normal leaning to +u (+x)
    cam = M.Camera("c", S.look_at((0, 0, 2), (0, 0, 0)), 40, 40)
    plane = S.make_mesh("p", S.tessellate_plane(1.0, 1.0, axis="Z"))  # uv u → +x, v → +y
    for light_x, brighter in ((1.0, True), (-1.0, False)):
        mats = (
            M.Material("tex", diffuse_color=M.Texture(top_red), roughness=1.0, ior=1.0),
            M.Material("nrm", diffuse_color=(0.8, 0.8, 0.8), roughness=1.0, ior=1.0, normal=M.Texture(tilt)),
            M.Material("flat", diffuse_color=(0.8, 0.8, 0.8), roughness=1.0, ior=1.0),
        )
        light = M.SphereLight("l", (light_x, 0.0, 1.0), 0.1, (5, 5, 5))
        img = {}
        for i, name in enumerate(("tex", "nrm", "flat")):
            mesh = S.make_mesh("p", S.tessellate_plane(1.0, 1.0, axis="Z"), material=i)
            img[name] = render_reference(M.Scene("t", (mesh,), mats, (light,), cam), "shading", 16, 16, spp=16).image
        top, bottom = img["tex"][5, 8], img["tex"][10, 8]
        assert top[0] > 0 and top[2] == 0 and bottom[2] > 0 and bottom[0] == 0
        assert (img["nrm"][8, 8].mean() > img["flat"][8, 8].mean()) == brighter


def test_cutouts_let_light_and_rays_through():
    """An occluder whose right half is cut out: shadows only where it is opaque (all estimators)."""
    op = np.zeros((8, 8, 1), np.float32)
    op[:, :4] = 1.0
    mats = (cf.lambert_material(), M.Material("cut", diffuse_color=(0.8, 0.8, 0.8), opacity=M.Texture(op, channels="a"), opacity_threshold=0.5))
    ground = S.make_mesh("g", S.tessellate_plane(4, 4, axis="Y"))
    occ = S.make_mesh("o", S.tessellate_plane(1.0, 1.0, axis="Y"), S.translate(0, 0.5, 0), material=1)
    light = M.SphereLight("l", (0, 20, 0), 0.05, (1000, 1000, 1000))
    cam = M.Camera("c", S.look_at((0, 0.2, 1.5), (0, 0, 0)), 60, 60)  # below the occluder
    scene = M.Scene("cut", (ground, occ), mats, (light,), cam)
    w = 32
    d = cf.pixel_directions(cam, w, w)
    t = cam.position[1] / -np.minimum(d[..., 1], -1e-9)
    p = cam.position + d * t[..., None]
    hit_ground = d[..., 1] < 0
    under_opaque = hit_ground & (np.abs(p[..., 2]) < 0.45) & (p[..., 0] > -0.45) & (p[..., 0] < -0.05)
    under_hole = hit_ground & (np.abs(p[..., 2]) < 0.45) & (p[..., 0] > 0.05) & (p[..., 0] < 0.45)
    assert under_opaque.sum() > 5 and under_hole.sum() > 5
    vis = render_reference(scene, "visibility", w, w, spp=8).image[:, :, 0]
    assert np.all(vis[under_opaque] == 0.0) and np.all(vis[under_hole] == 1.0)
    direct = render_reference(scene, "direct", w, w, spp=8).image[:, :, 0]
    assert direct[under_opaque].max() < 1e-3 * direct[under_hole].min()
    # color adds light bounced off the occluder's underside into its shadow, but the
    # difference between hole and shadow is the direct light that the holes let through.
    color = render_reference(scene, "color", w, w, spp=32).image[:, :, 0]
    assert color[under_hole].mean() - color[under_opaque].mean() > 0.8 * direct[under_hole].mean()


def _bench_like_scene(with_dome: bool):
    mats = (
        M.Material("g", diffuse_color=(0.7, 0.7, 0.7), roughness=0.8),
        M.Material("m", diffuse_color=(0.9, 0.6, 0.3), metallic=1.0, roughness=0.4),
    )
    g = S.make_mesh("ground", S.tessellate_plane(8, 8, axis="Y"))
    cube = S.make_mesh("cube", S.tessellate_cube(1.0), S.translate(-0.8, 0.5, 0))
    sph = S.make_mesh("sph", S.tessellate_sphere(0.5, 32, 16), S.translate(0.8, 0.5, 0.3), material=1)
    lights = (M.SphereLight("l", (1.5, 3, 1.5), 0.3, (30, 30, 30)),) + ((M.DomeLight("d", (0.3, 0.4, 0.5)),) if with_dome else ())
    cam = M.Camera("c", S.look_at((0, 2.5, 5), (0, 0.4, 0)), 40, 40)
    return M.Scene("bench", (g, cube, sph), mats, lights, cam)


@pytest.mark.parametrize("aov", ["direct", "color"])
def test_own_estimators_agree_with_mitsubas_native_ones(aov):
    """The cut-out-aware direct/path estimators against Mitsuba's, on a scene without cut-outs."""
    from rtcompare.reference.convert import to_mitsuba

    scene = _bench_like_scene(with_dome=True)
    settings = RenderSettings()
    ms = to_mitsuba(scene, 24, 24)
    spp = 256
    nat1 = render_half(ms, aov, spp, 0, settings, custom=False)["radiance"]
    nat2 = render_half(ms, aov, spp, 1, settings, custom=False)["radiance"]
    own = render_half(ms, aov, spp, 2, settings, custom=True)["radiance"]
    noise = masked_psnr(display(nat1, scene, settings), display(nat2, scene, settings), data_range=1.0)
    diff = masked_psnr(display(nat1, scene, settings), display(own, scene, settings), data_range=1.0)
    assert diff > noise - 1.5, f"own {aov} differs from Mitsuba's by more than the noise ({diff:.1f} vs {noise:.1f} dB)"
    assert own.mean() == pytest.approx(nat1.mean(), rel=0.02)


def test_adaptive_spp_reaches_the_target_and_records_it():
    scene = _bench_like_scene(with_dome=False)
    res = render_reference(scene, "ao", 24, 24, target_db=40.0)
    assert res.floor_psnr >= 40.0 and res.target_met
    assert len(res.history) >= 2 and res.history[0]["spp"] < res.spp == res.history[-1]["spp"]
    assert res.history[-2]["floor_psnr"] < 40.0
    # Batches are independent and all kept: the spp is their sum.
    assert res.spp == sum(h["batch_spp"] for h in res.history)
    # The per-pixel variance predicts the spread of the halves.
    assert res.variance.shape == res.image.shape
    np.testing.assert_allclose(res.image, (res.half1 + res.half2) / 2, atol=1e-6)


def test_no_usable_llvm_is_a_clear_error_not_an_abort(tmp_path):
    code = (
        "import os, sys\n"
        "os.environ.pop('DRJIT_LIBLLVM_PATH', None)\n"
        "import rtcompare.reference.backend as b\n"
        f"b.LIB_DIRS = ({str(tmp_path)!r},)\n"
        "from rtcompare.errors import MitsubaSetupError\n"
        "try:\n"
        "    b.init_mitsuba()\n"
        "except MitsubaSetupError as e:\n"
        "    print('ERR', e); sys.exit(3)\n"
    )
    env = dict(os.environ, PYTHONPATH=REPO, CUDA_VISIBLE_DEVICES="")
    env.pop("DRJIT_LIBLLVM_PATH", None)
    env.pop("RTCOMPARE_MITSUBA_VARIANT", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 3, out.stdout + out.stderr
    assert "libllvm19" in out.stdout


def test_dome_only_scene_has_black_direct_aovs_and_a_warning():
    scene = cf.open_plane_scene()
    dome_only = M.Scene("dome_only", scene.meshes, scene.materials, (M.DomeLight("d", (0.5, 0.5, 0.5)),), scene.camera)
    for aov in ("visibility", "shading", "direct"):
        res = render_reference(dome_only, aov, 12, 12, spp=2)
        assert res.image.max() == 0.0 and res.mask.max() == 1.0
        assert any("no light other than the dome" in w for w in res.warnings)
    color = render_reference(dome_only, "color", 12, 12, spp=8)
    sky = color.mask[:, :, 0] == 0
    assert sky.any() and np.all(color.image[sky] == 0.5)
    assert color.image[~sky].mean() > 0.1
