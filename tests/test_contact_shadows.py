"""PCSS's screen-space contact shadows (``pcss.contact_rays``; the ``pcss_contact`` technique).

Beside the foot of an upright blocker the shadow map holds only the blocker's
lit far side, PCSS's blockers are its rim and the filter reads the lit ground
past the outline: a light leak where the reference has an umbra (less of one
since PCSS's kernel is the nearest blocker's cone, but still there).
The contact rays march from the receiver towards the light's disk through the
depth buffer, counting a step as blocked between a visible surface and its
back (the back-depth pass GTAO uses). Checked here:

- against the committed references of box_on_plane and contact_shadows: the
  pixels the rays change get nearer the reference, and SSIM rises;
- nothing changes where PCSS is sure (lit or umbra): only penumbrae march;
- a thin pole does not cast a solid screen-space slab (its back is near);
- the settings are validated.

The row's screen-space horizon (``pcss.horizon_steps``) runs only on
receivers the light grazes, where the map's texels stretch along the light:
there a 2 cm ridge's shadow, which the map's bias erases, appears; elsewhere
nothing changes; relief's ripples and grooves get nearer their reference.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from rtcompare.effects import CONTACT_BLOCKER_TAPS, CONTACT_RAYS, HORIZON_STEPS
from rtcompare.scene import SphereLight
from rtcompare.settings import RenderSettings, SettingsError

from gl_helpers import box, camera, ground, lambert, require_gl, scene


@pytest.fixture(scope="module")
def ctx():
    return require_gl()


def _box_scene():
    # box_on_plane's cube and key light, seen from the side its shadow falls on
    cube = box("/cube", 0.9, (-0.2, 0.45, 0.0), 0)
    light = SphereLight("/l", (-1.6, 2.6, -1.0), 0.3, (60.0, 60.0, 60.0))
    return scene([ground(6.0, segments=4), cube], [lambert()], [light], camera((1.6, 2.2, 2.6), (0.0, 0.2, 0.0), fov=45.0))


def _vis(sc, size=64, **kw):
    from rtcompare.gl import render_gl

    s = RenderSettings().replace(**{"shadows.technique": "pcss", "ao.technique": "none", "pcss.contact_rays": CONTACT_RAYS, **kw})
    res = render_gl(sc, s, size, size)
    return res.aovs["visibility"][:, :, 0].astype(np.float64), res.aovs["mask"][:, :, 0] > 0


@pytest.mark.gl
@pytest.mark.parametrize("scene_name", ["box_on_plane", "contact_shadows"])
def test_contact_rays_bring_pcss_nearer_the_committed_reference(ctx, scene_name):
    # Beside the cube's foot (box_on_plane) and the boards' (contact_shadows)
    # the reference has an umbra that PCSS alone lights.
    from rtcompare.scoring import score_scene

    s = RenderSettings()
    on = score_scene(scene_name, "shadows", "pcss_contact", s, keep_maps=True)
    # PCSS with the row's blocker search, without its screen-space shadows
    off = score_scene(scene_name, "shadows", "pcss", s.replace(**{"pcss.blocker_taps": CONTACT_BLOCKER_TAPS}), keep_maps=True)
    a, b, ref = (np.asarray(x, dtype=np.float64)[..., 0] for x in (on.maps.image, off.maps.image, on.maps.reference))
    mask = on.maps.mask
    changed = mask & (np.abs(a - b) > 1e-6)
    assert changed.sum() > 500, f"{changed.sum()} pixels changed"
    e_on, e_off = np.abs(a - ref)[changed].mean(), np.abs(b - ref)[changed].mean()
    # measured: box_on_plane 0.0374 vs 0.0567 (4524 pixels), contact_shadows
    # 0.0571 vs 0.0912 (7479 pixels); SSIM 0.9898 vs 0.9864, 0.9817 vs 0.9774
    assert e_on < 0.75 * e_off, f"{scene_name}: changed pixels' error {e_on:.4f} with the rays, {e_off:.4f} without"
    assert on.ssim > off.ssim, f"{scene_name}: SSIM {on.ssim:.4f} with the rays, {off.ssim:.4f} without"
    print(f"{scene_name}: changed {changed.sum()} px, error {e_on:.4f} vs {e_off:.4f}, SSIM {on.ssim:.4f} vs {off.ssim:.4f}")


@pytest.mark.gl
def test_only_penumbrae_march(ctx):
    sc = _box_scene()
    on, mask = _vis(sc)
    off, _ = _vis(sc, **{"pcss.contact_rays": 0})
    sure = mask & ((off == 0.0) | (off == 1.0))
    assert sure.sum() > 1000
    np.testing.assert_array_equal(on[sure], off[sure])
    # without the denoiser's blur the rays only ever darken: the visibility is
    # the lesser of the filter's and theirs
    # (at 128²: since PCSS's kernel is the nearest blocker's cone the rays
    # darken fewer pixels here, 12 at 128², 4 at 64²)
    raw_on, raw_mask = _vis(sc, 128, **{"shadows.denoise_radius": 0})
    raw_off, _ = _vis(sc, 128, **{"shadows.denoise_radius": 0, "pcss.contact_rays": 0})
    assert np.all(raw_on[raw_mask] <= raw_off[raw_mask] + 1e-6)
    assert (raw_on[raw_mask] < raw_off[raw_mask] - 1e-3).sum() >= 5


@pytest.mark.gl
def test_a_thin_pole_is_not_a_screen_space_wall(ctx):
    # A 2 cm pole in front of the ground, seen from the side: behind it in
    # screen space the depth buffer shows only the pole's front, but its back
    # is 2 cm further, so contact rays passing behind it are free: the
    # ground's penumbra stays as PCSS has it, save near the pole's own shadow.
    from gl_helpers import world_positions

    pole = box("/pole", 1.0, (0.0, 0.6, 0.0), 0, sx=0.02, sy=1.2, sz=0.02)
    light = SphereLight("/l", (-1.5, 3.0, 0.0), 0.3, (60.0, 60.0, 60.0))
    sc = scene([ground(6.0, segments=4), pole], [lambert()], [light], camera((0.0, 0.8, 3.0), (0.0, 0.3, 0.0), fov=40.0))
    on, mask = _vis(sc, 96)
    off, _ = _vis(sc, 96, **{"pcss.contact_rays": 0})
    from rtcompare.gl import render_gl

    depth = render_gl(sc, RenderSettings().replace(**{"ao.technique": "none"}), 96, 96).aovs["depth"]
    p = world_positions(sc.camera, depth)
    # ground in front of the pole (nearer the camera), away from its shadow (which falls to +x)
    front = mask & (np.abs(p[:, :, 1]) < 1e-3) & (p[:, :, 2] > 0.1) & (p[:, :, 0] < -0.05)
    assert front.sum() > 100
    np.testing.assert_allclose(on[front], off[front], atol=1e-6)


@pytest.mark.gl
def test_horizon_brings_relief_nearer_its_committed_reference(ctx):
    # Under relief's 12° light the map misses the shadows of its 8 mm ripples
    # and 1.5 cm grooves; the depth buffer resolves them.
    from rtcompare.scoring import score_scene

    s = RenderSettings()
    on = score_scene("relief", "shadows", "pcss_contact", s, keep_maps=True)
    # the row's contact rays and blocker search without its horizon (the plain pcss row keeps these settings)
    off = score_scene("relief", "shadows", "pcss", s.replace(**{"pcss.contact_rays": CONTACT_RAYS, "pcss.blocker_taps": CONTACT_BLOCKER_TAPS}), keep_maps=True)
    a, b, ref = (np.asarray(x, dtype=np.float64)[..., 0] for x in (on.maps.image, off.maps.image, on.maps.reference))
    changed = on.maps.mask & (np.abs(a - b) > 1e-6)
    assert changed.sum() > 2000, f"{changed.sum()} pixels changed"
    e_on, e_off = np.abs(a - ref)[changed].mean(), np.abs(b - ref)[changed].mean()
    # measured: 0.0605 vs 0.0870 over 28,758 pixels, SSIM 0.9690 vs 0.9494 (before
    # the horizon stood for the map's near blockers: 0.0729 vs 0.0804 over 23,422
    # pixels, SSIM 0.9626)
    # (against the 8-tap search the row had before its 16: 0.0678 vs 0.0820,
    # 0.9622 vs 0.9462; the denser search finds some of the ripples' shadows
    # itself)
    assert e_on < 0.95 * e_off, f"relief: changed pixels' error {e_on:.4f} with the horizon, {e_off:.4f} without"
    assert on.ssim > off.ssim + 0.01, f"relief: SSIM {on.ssim:.4f} with the horizon, {off.ssim:.4f} without"
    print(f"relief: changed {changed.sum()} px, error {e_on:.4f} vs {e_off:.4f}, SSIM {on.ssim:.4f} vs {off.ssim:.4f}")


def _ridge_scene(elevation_deg):
    # a 2 cm high, 1 m long ridge on the ground, lit along +x from `elevation_deg` above the ground
    ridge = box("/ridge", 1.0, (0.0, 0.01, 0.0), 0, sx=0.04, sy=0.02, sz=1.0)
    e = np.radians(elevation_deg)
    d = 4.0
    light = SphereLight("/l", (-d * np.cos(e), d * np.sin(e), 0.0), 0.05, (4000.0, 4000.0, 4000.0))
    return scene([ground(4.0, segments=4), ridge], [lambert()], [light], camera((0.25, 0.7, 0.5), (0.2, 0.0, 0.0), fov=40.0))


@functools.lru_cache(maxsize=None)
def _ridge_renders(elevation_deg, denoise=False):
    """The ridge scene's visibility with and without the horizon, its coverage and world positions.

    (on, off, mask, positions): (96, 96) float64, (96, 96) float64, (96, 96) bool, (96, 96, 3)
    metres; read-only, shared by the ridge tests (each elevation rendered once).
    ``denoise`` False: shadows.denoise_radius 0, the raw visibility.
    """
    from gl_helpers import world_positions
    from rtcompare.gl import render_gl

    sc = _ridge_scene(elevation_deg)
    raw = {} if denoise else {"shadows.denoise_radius": 0}
    on, mask = _vis(sc, 96, **{"pcss.horizon_steps": HORIZON_STEPS, **raw})
    off, _ = _vis(sc, 96, **{"pcss.horizon_steps": 0, **raw})
    depth = render_gl(sc, RenderSettings().replace(**{"ao.technique": "none"}), 96, 96).aovs["depth"]
    p = world_positions(sc.camera, depth)
    for a in (on, off, mask, p):
        a.setflags(write=False)
    return on, off, mask, p


def _ridge_exact(sc, x):
    """Visibility on the ground at x behind the ridge: the light's disk above its back top edge.

    The ridge is long along z, so this is 2-D: the edge (x = 0.02, y = 0.02) is
    seen atan(0.02 / (x - 0.02)) above the ground, the light's centre at its
    elevation from x, and the disk's share above that horizon is
    maths.disk_share_above (the light's disk is 0.7 degrees: cos is the same across it).
    """
    from rtcompare.gl.maths import disk_share_above

    lp, radius = np.asarray(sc.lights[0].position), sc.lights[0].radius
    dx = x - lp[0]
    elevation = np.arctan2(lp[1], dx)
    alpha = np.arcsin(radius / np.hypot(dx, lp[1]))
    horizon = np.arctan2(0.02, np.maximum(x - 0.02, 1e-9))
    return disk_share_above(horizon - elevation, alpha)


# mean |GL - exact| on the ground 2-40 cm behind the ridge, 96², no denoiser
# (measured with / without the horizon; before the horizon stood for the map's
# near blockers and refined its edge: 0.0090 / 0.0256 / 0.0281 with it)
RIDGE_ERRORS = {3.0: (0.0096, 0.0114), 6.0: (0.0274, 0.1419), 10.0: (0.0272, 0.1202)}


@pytest.mark.gl
@pytest.mark.parametrize("elevation", sorted(RIDGE_ERRORS))
def test_horizon_brings_a_ridge_shadow_nearer_the_exact_one(ctx, elevation):
    # A 2 cm ridge under a light grazing the ground: its shadow is 2 cm / tan(elevation)
    # long (38, 19, 11 cm), and right behind the ridge the map's texels and bias lose it.
    on, off, mask, p = _ridge_renders(elevation)
    sc = _ridge_scene(elevation)
    on_ground = mask & (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 2]) < 0.3)
    behind = on_ground & (p[:, :, 0] > 0.021) & (p[:, :, 0] < 0.4)
    assert behind.sum() > 1000
    exact = _ridge_exact(sc, p[:, :, 0])
    e_on, e_off = (float(np.abs(v[behind] - exact[behind]).mean()) for v in (on, off))
    print(f"{elevation} degrees: mean error {e_on:.4f} with the horizon, {e_off:.4f} without ({behind.sum()} px)")
    # never worse than the map alone beyond rasterizer noise; where the map loses the
    # shadow (6 and 10 degrees) at most half its error
    assert e_on < e_off + 0.005, f"{elevation} degrees: the horizon's error {e_on:.4f} against the map's {e_off:.4f}"
    if e_off > 0.05:
        assert e_on < 0.5 * e_off, f"{elevation} degrees: the horizon's error {e_on:.4f} against the map's {e_off:.4f}"
    # the measured error, with room for rasterizer differences but not for a lost shadow
    assert e_on < RIDGE_ERRORS[elevation][0] + 0.01
    # past the shadow's end nothing changes (at 3 degrees it runs out of the frame)
    far = on_ground & (p[:, :, 0] > 0.02 / np.tan(np.radians(elevation)) + 0.1)
    if elevation > 5.0:
        assert far.sum() > 30
    np.testing.assert_allclose(on[far], off[far], atol=1e-6)


@pytest.mark.gl
def test_horizon_finds_a_small_ridge_shadow_under_grazing_light(ctx):
    # 6° above the ground: the ridge's shadow is 2 cm / tan 6° = 19 cm long; well inside it
    # the map alone lights a third of the light, the horizon next to none.
    on, off, mask, p = _ridge_renders(6.0)
    on_ground = mask & (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 2]) < 0.3)
    near = on_ground & (p[:, :, 0] > 0.04) & (p[:, :, 0] < 0.12)  # well inside the shadow
    assert near.sum() > 30
    # measured (96²): 0.003 with the horizon, 0.364 with PCSS alone (971 pixels)
    assert on[near].mean() < 0.25, f"behind the ridge: visibility {on[near].mean():.3f} with the horizon (without: {off[near].mean():.3f})"
    assert on[near].mean() < off[near].mean() - 0.1


@pytest.mark.gl
def test_horizon_leaves_receivers_the_light_does_not_graze(ctx):
    # 40° above the ground: no receiver of the ground is grazed, nothing changes there
    on, off, mask, p = _ridge_renders(40.0, denoise=True)
    on_ground = mask & (np.abs(p[:, :, 1]) < 1e-3)
    assert on_ground.sum() > 1000
    np.testing.assert_array_equal(on[on_ground], off[on_ground])


def test_contact_settings_are_validated():
    for key, bad in (("pcss.contact_rays", -1), ("pcss.contact_steps", 0), ("pcss.contact_length", 0.0), ("pcss.contact_thickness", -0.1),
                     ("pcss.horizon_steps", -1), ("pcss.horizon_steps", 65), ("pcss.horizon_length", 0.0), ("pcss.horizon_incidence", 95.0)):
        with pytest.raises(SettingsError, match=key.replace(".", r"\.")):
            RenderSettings().replace(**{key: bad}).validate()
