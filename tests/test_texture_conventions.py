"""GL and reference agree where the technique is exact: texture lookups (issue 13, item 2).

With a material whose principled BSDF *is* Lambert and a light that makes Blinn-Phong's
and principled's differences vanish, the two renderers' ``shading`` AOVs must agree to
≥ 45 dB; what is left to differ is only how each side looks up a texture (texel centre,
V flip, wrap modes, st scale/offset, filtering, minification, tangent frames).

The exact case: ``ior = 1`` (F0 = 0: neither side has a specular lobe), metallic 0, and a
point light at the camera, so that at every pixel the light and view directions coincide
(θ_d = 0). principled's diffuse is then base/π·[(1 − F_L/2)(1 − F_V/2) + R_R·(F_L + F_V +
F_L·F_V·(R_R − 1))] with R_R = 2·roughness·cos²θ_d = 0.5 at roughness 0.25, which is
exactly base/π for every F_L = F_V: Lambert, like GL's diffuse term.

Neither side mipmaps: the reference traces one primary ray through each pixel centre and
Mitsuba's ``bitmap`` has no ray differentials, so GL samples bilinearly without mipmaps
(``LINEAR``/``LINEAR``) and both alias a minified texture in the same way, texel by texel.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rtcompare import metrics
from rtcompare.color import DisplayParams
from rtcompare.gl import maths, render_gl
from rtcompare.reference import render_reference
from rtcompare.scene import load_scene
from rtcompare.scene import model as M
from rtcompare.scene import shapes as S
from rtcompare.settings import RenderSettings

pytestmark = [pytest.mark.gl, pytest.mark.mitsuba]

SIZE = 64
MIN_PSNR = 45.0
SETTINGS = RenderSettings().replace(**{"shadows.technique": "none", "ao.technique": "none"})


def exact_material(mat: M.Material) -> M.Material:
    """``mat`` with its textures and normal map, but a BSDF on which both renderers agree exactly."""
    return dataclasses.replace(
        mat, roughness=0.25, metallic=0.0, ior=1.0, use_specular_workflow=False, emissive_color=(0.0, 0.0, 0.0), opacity=1.0, opacity_threshold=0.0
    )


def headlight_scene(scene: M.Scene, brightness: float = 1.5) -> M.Scene:
    """``scene`` with exact materials, lit only by a point light at its camera."""
    eye = np.asarray(scene.camera.position, dtype=np.float64)
    lo, hi = scene.bounds
    d = float(np.linalg.norm((lo + hi) / 2.0 - eye))
    r = 1e-3 * d
    radiance = brightness * d * d / (math.pi * r * r)  # E = L·π·r²/d² ≈ brightness at the scene
    light = M.SphereLight("headlight", tuple(eye), r, (radiance,) * 3, treat_as_point=True)
    return dataclasses.replace(scene, materials=tuple(exact_material(m) for m in scene.materials), lights=(light,))


def gl_vs_reference(scene: M.Scene, size: int = SIZE) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(PSNR on display values over the covered pixels, GL display, reference display, mask)."""
    gl = render_gl(scene, SETTINGS, size, size).aovs
    ref = render_reference(scene, "shading", size, size, SETTINGS, spp=2)
    dp = DisplayParams.for_scene(scene, SETTINGS)
    a, b = dp.apply(gl["shading"]), dp.apply(ref.image)
    mask = (ref.mask[:, :, 0] > 0.5) & (gl["mask"][:, :, 0] > 0.5)
    assert mask.mean() > 0.2, "the test scene should fill the frame"
    return metrics.masked_psnr(a, b, mask, data_range=1.0, channel_axis=-1), a, b, mask


def checker(n: int, cell: int) -> np.ndarray:
    """(n, n, 3) coloured checker with ``cell``-texel squares and a red top-left corner block."""
    y, x = np.mgrid[0:n, 0:n]
    c = ((x // cell + y // cell) % 2).astype(np.float32)
    img = np.stack([0.1 + 0.8 * c, 0.15 + 0.5 * c, 0.9 - 0.8 * c], axis=-1)
    img[: max(1, n // 8), : max(1, n // 8)] = (1.0, 0.0, 0.0)  # an orientation mark: a V flip shows
    return img


def plane_scene(tex: M.Texture, uv_scale=(1.0, 1.0), uv_offset=(0.0, 0.0), tilt_deg: float = 25.0, normal: M.Texture | None = None, mirror_u: bool = False) -> M.Scene:
    g = S.tessellate_plane(1.0, 1.0, axis="Z", segments=2)
    uv = np.asarray(g.uvs, dtype=np.float64) * np.asarray(uv_scale) + np.asarray(uv_offset)
    if mirror_u:
        uv[:, 0] = uv_scale[0] + 2 * uv_offset[0] - uv[:, 0]
    g = dataclasses.replace(g, uvs=uv)
    mesh = S.make_mesh("plane", g, S.rotate("X", -tilt_deg) @ S.rotate("Y", 15.0))
    mat = M.Material("checker", diffuse_color=tex, roughness=0.25, ior=1.0, normal=normal)
    cam = M.Camera("cam", S.look_at((0.0, 0.0, 1.25), (0.0, 0.0, 0.0)), 40.0, 40.0)
    return headlight_scene(M.Scene("checker", (mesh,), (mat,), (), cam))


CASES = {
    # 16 texels over ~55 pixels: each texel ~3.5 pixels wide (texel centres, V flip, bilinear weights)
    "magnified": dict(tex=dict(n=16, cell=1)),
    # 256 one-texel squares over ~55 pixels: ~5 texels per pixel, aliased the same way on both sides
    "minified": dict(tex=dict(n=256, cell=1)),
    "repeat_scaled_offset": dict(tex=dict(n=32, cell=2, wrap="repeat"), uv_scale=(2.5, 1.75), uv_offset=(-0.7, 0.35)),
    "clamp_scaled_offset": dict(tex=dict(n=32, cell=2, wrap="clamp"), uv_scale=(2.5, 1.75), uv_offset=(-0.7, 0.35)),
    "mirror_scaled_offset": dict(tex=dict(n=32, cell=2, wrap="mirror"), uv_scale=(2.5, 1.75), uv_offset=(-0.7, 0.35)),
    "black_scaled_offset": dict(tex=dict(n=32, cell=2, wrap="black"), uv_scale=(2.5, 1.75), uv_offset=(-0.7, 0.35)),
    "grazing": dict(tex=dict(n=64, cell=1), tilt_deg=70.0),
    # UsdTransform2d: scale 1.5, 30° rotation, offset, then the wrap (Texture.st_transform)
    "st_transform_mirror": dict(tex=dict(n=32, cell=2, wrap="mirror", rot=30.0)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_checker_texture_gl_matches_reference(case):
    spec = dict(CASES[case])
    t = spec.pop("tex")
    wrap = t.get("wrap", "repeat")
    tex = M.Texture(checker(t["n"], t["cell"]), wrap_s=wrap, wrap_t=wrap)
    if "rot" in t:
        c, s = math.cos(math.radians(t["rot"])), math.sin(math.radians(t["rot"]))
        tex = dataclasses.replace(tex, st_transform=((1.5 * c, -1.5 * s, 0.3), (1.5 * s, 1.5 * c, -0.2)))
    psnr, a, b, mask = gl_vs_reference(plane_scene(tex, **spec))
    assert psnr >= MIN_PSNR, f"{case}: GL vs reference shading {psnr:.1f} dB < {MIN_PSNR} dB (max |Δ| {np.abs(a - b)[mask].max():.3f})"


@pytest.mark.shared
def test_usd_transform2d_is_loaded(shared_scenes):
    """UsdTransform2d (scale, then rotation in degrees counter-clockwise, then translation) becomes
    Texture.st_transform; the loader no longer falls back to the bare primvar."""
    path = shared_scenes / "usd-wg-test-assets" / "TextureTransformTest" / "TextureTransformTest.usd"
    if not path.is_file():
        pytest.skip(f"{path} is not there")
    scene = load_scene(path)
    by_name = {m.name.rsplit("/", 1)[-1]: m.diffuse_color for m in scene.materials}
    np.testing.assert_allclose(by_name["Offset_U_53148"].st_transform, ((1, 0, 0.5), (0, 1, 0)), atol=1e-7)
    np.testing.assert_allclose(by_name["Scale_53156"].st_transform, ((1.5, 0, 0), (0, 1.5, -0.5)), atol=1e-7)
    c, s = math.cos(math.radians(22.5)), math.sin(math.radians(22.5))
    np.testing.assert_allclose(by_name["Rotation_53154"].st_transform, ((c, -s, 0.38268343), (s, c, 0.0761205)), atol=1e-6)
    assert not [w for w in scene.warnings if "UsdTransform2d" in w]


def test_black_wrap_is_black_outside_and_blends_over_half_a_texel():
    """``black`` = clamp-to-border with a black border, on both sides (scene.textures.black_border)."""
    from rtcompare.scene.textures import black_border

    data = np.ones((4, 8, 1), np.float32)
    padded, (ss, os_, st, ot) = black_border(data, "black", "clamp")
    assert padded.shape == (4, 10, 1) and padded[:, 0].max() == 0 and padded[:, -1].max() == 0
    # s = 0 lands on the edge between the border texel and the first texel: half black
    assert (0.0 * ss + os_) * 10 == pytest.approx(1.0) and (1.0 * ss + os_) * 10 == pytest.approx(9.0)
    assert (st, ot) == (1.0, 0.0)
    assert black_border(data, "repeat", "mirror")[0] is not None and black_border(data, "repeat", "mirror")[1] == (1.0, 0.0, 1.0, 0.0)


def _bumps(n: int = 64) -> M.Texture:
    """Tangent-space normals tilted along +u in one half of each cell and +v in the other."""
    y, x = np.mgrid[0:n, 0:n]
    t = np.zeros((n, n, 3), np.float32)
    s = math.sin(0.5)
    t[..., 0] = np.where((x // 8) % 2 == 0, s, -s)
    t[..., 1] = np.where((y // 8) % 2 == 0, 0.6 * s, -0.6 * s)
    t[..., 2] = 1.0
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    return M.Texture(t)


@pytest.mark.parametrize("mirror_u", [False, True], ids=["uv", "mirrored_uv"])
def test_normal_map_frames_agree(mirror_u):
    """Mirrored uvs flip the tangent frame's handedness (tangent w = −1): both renderers must
    perturb the normal towards the same side (Mitsuba's normalmap frame is right-handed, so
    the converter negates green on those triangles)."""
    tex = M.Texture(np.full((4, 4, 3), 0.7, np.float32))
    scene = plane_scene(tex, normal=_bumps(), mirror_u=mirror_u, tilt_deg=35.0)
    # light off the view axis, so that a wrong tilt changes the shading: the test is then
    # not exact for the BRDF, but the normal map's structure must agree closely
    assert (np.asarray(scene.meshes[0].tangents)[:, 3] < 0).all() == mirror_u
    psnr, *_ = gl_vs_reference(scene)
    assert psnr >= MIN_PSNR, f"GL vs reference shading with a normal map ({'mirrored' if mirror_u else 'plain'} uvs): {psnr:.1f} dB"


def _steep_normals(n: int = 32, tilt_deg: float = 65.0) -> M.Texture:
    """Tangent-space normals tilted by ``tilt_deg`` towards ±u and ±v in turn, cell by cell."""
    y, x = np.mgrid[0:n, 0:n]
    s, c = math.sin(math.radians(tilt_deg)), math.cos(math.radians(tilt_deg))
    cell = (x // 4 + 2 * (y // 4)) % 4
    t = np.zeros((n, n, 3), np.float32)
    t[..., 0] = np.select([cell == 0, cell == 1], [s, -s], 0.0)
    t[..., 1] = np.select([cell == 2, cell == 3], [s, -s], 0.0)
    t[..., 2] = c
    return M.Texture(t)


def test_steep_normal_map_agrees():
    """Normals tilted 65° on a plane seen at 50°: some face away from the viewer, which both
    sides mirror about the smooth normal, and every tilted one is darkened by the bump-terminator
    shadowing of the references' ``normalmap`` (Mitsuba 3.7.1+; ``maths.flip_invalid_normal``,
    ``maths.normal_map_shadowing``). Before GL did either it scored 18 dB on the usd-wg asset."""
    tex = M.Texture(np.full((4, 4, 3), 0.7, np.float32))
    scene = plane_scene(tex, normal=_steep_normals(), tilt_deg=50.0)
    psnr, a, b, mask = gl_vs_reference(scene)
    assert psnr >= MIN_PSNR, f"steep normal map: GL vs reference shading {psnr:.1f} dB (max |Δ| {np.abs(a - b)[mask].max():.3f})"


@pytest.mark.parametrize("tilt_deg", [30.0, 70.0])
def test_normal_map_maths_match_mitsuba_normalmap(tilt_deg):
    """``maths.flip_invalid_normal`` and ``maths.normal_map_shadowing`` against Mitsuba's own
    ``normalmap`` over a diffuse BSDF, direction by direction: its ``eval`` is
    ρ/π · max(0, ns'·ωo) · G with ns' the (flipped) perturbed normal and G the shadowing term."""
    import drjit as dr

    from rtcompare.reference.backend import init_mitsuba

    init_mitsuba()
    import mitsuba as mi

    rng = np.random.default_rng(3)
    t = math.radians(tilt_deg)
    for phi in (0.0, 2.0, 4.0):
        ns = np.array([math.sin(t) * math.cos(phi), math.sin(t) * math.sin(phi), math.cos(t)])
        enc = np.ascontiguousarray(np.broadcast_to((ns * 0.5 + 0.5).astype(np.float32), (2, 2, 3)))
        bsdf = mi.load_dict({
            "type": "normalmap",
            "normalmap": {"type": "bitmap", "bitmap": mi.Bitmap(enc), "raw": True, "filter_type": "nearest"},
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}},
        })
        k = 256
        wi = rng.normal(size=(k, 3))
        wi[:, 2] = np.abs(wi[:, 2]) + 0.05
        wi /= np.linalg.norm(wi, axis=1, keepdims=True)
        wo = rng.normal(size=(k, 3))
        wo[:, 2] = np.abs(wo[:, 2]) + 0.05
        wo /= np.linalg.norm(wo, axis=1, keepdims=True)
        si = dr.zeros(mi.SurfaceInteraction3f, k)
        si.uv = mi.Point2f(np.full(k, 0.5), np.full(k, 0.5))
        si.sh_frame = mi.Frame3f(mi.Normal3f(np.zeros(k), np.zeros(k), np.ones(k)))
        si.n = mi.Normal3f(np.zeros(k), np.zeros(k), np.ones(k))
        si.wi = mi.Vector3f(*wi.T)
        got = np.asarray(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*wo.T)))[0]
        z = np.broadcast_to([0.0, 0.0, 1.0], (k, 3))
        nsf = maths.flip_invalid_normal(np.broadcast_to(ns, (k, 3)), z, wi)
        want = np.maximum(np.sum(nsf * wo, axis=1), 0.0) / math.pi * maths.normal_map_shadowing(nsf, z, wo)
        assert (np.sum(np.broadcast_to(ns, (k, 3)) * wi, axis=1) < 0).any() or tilt_deg < 45.0  # steep: some flips
        np.testing.assert_allclose(got, want, atol=2e-6, err_msg=f"tilt {tilt_deg}°, azimuth {phi}")


# ------------------------------------------------------------------ usd-wg test assets (by path)

WG = {
    "TextureCoordinateTest": "TextureCoordinateTest/TextureCoordinateTest.usda",
    "TextureTransformTest": "TextureTransformTest/TextureTransformTest.usd",
    "NormalsTextureBiasAndScale": "NormalsTextureBiasAndScale/NormalsTextureBiasAndScale.usda",
}


@pytest.mark.shared
@pytest.mark.parametrize("name", sorted(WG))
def test_usd_wg_texture_assets_gl_matches_reference(shared_scenes, name):
    """The USD working group's texture assets, with their geometry, uvs, textures, wrap
    modes, transforms and normal maps, under the exact BSDF and a headlight."""
    path = shared_scenes / "usd-wg-test-assets" / WG[name]
    if not path.is_file():
        pytest.skip(f"{path} is not there (../shared/scenes/usd-wg-test-assets)")
    loaded = load_scene(path)
    unsupported = [w for w in loaded.warnings if "UsdTransform2d" in w]
    assert not unsupported, unsupported[0]
    scene = headlight_scene(loaded)
    assert any(isinstance(getattr(m, f), M.Texture) for m in scene.materials for f in ("diffuse_color", "normal")), "the asset should be textured"
    psnr, a, b, mask = gl_vs_reference(scene, 128)
    assert psnr >= MIN_PSNR, f"{name}: GL vs reference shading {psnr:.1f} dB < {MIN_PSNR} dB (max |Δ| {np.abs(a - b)[mask].max():.3f})"
