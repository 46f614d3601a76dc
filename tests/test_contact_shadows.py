"""PCSS's screen-space contact shadows (``pcss.contact_rays``; the ``pcss_contact`` technique).

Beside the foot of an upright blocker the shadow map holds only the blocker's
lit far side, PCSS's average blocker is its rim and the wide filter reads the
lit ground past the outline: a light leak where the reference has an umbra.
The contact rays march from the receiver towards the light's disk through the
depth buffer, counting a step as blocked between a visible surface and its
back (the back-depth pass GTAO uses). Checked here:

- against the committed references of box_on_plane and contact_shadows: the
  pixels the rays change get nearer the reference, and SSIM rises;
- nothing changes where PCSS is sure (lit or umbra): only penumbrae march;
- a thin pole does not cast a solid screen-space slab (its back is near);
- the settings are validated.
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.effects import CONTACT_RAYS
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
    off = score_scene(scene_name, "shadows", "pcss", s, keep_maps=True)
    a, b, ref = (np.asarray(x, dtype=np.float64)[..., 0] for x in (on.maps.image, off.maps.image, on.maps.reference))
    mask = on.maps.mask
    changed = mask & (np.abs(a - b) > 1e-6)
    assert changed.sum() > 500, f"{changed.sum()} pixels changed"
    e_on, e_off = np.abs(a - ref)[changed].mean(), np.abs(b - ref)[changed].mean()
    # measured: box_on_plane 0.0433 vs 0.0714 (4751 pixels), contact_shadows
    # 0.0801 vs 0.1258 (7890 pixels)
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
    raw_on, _ = _vis(sc, **{"shadows.denoise_radius": 0})
    raw_off, _ = _vis(sc, **{"shadows.denoise_radius": 0, "pcss.contact_rays": 0})
    assert np.all(raw_on[mask] <= raw_off[mask] + 1e-6)
    assert (raw_on[mask] < raw_off[mask] - 1e-3).sum() >= 5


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


def test_contact_settings_are_validated():
    for key, bad in (("pcss.contact_rays", -1), ("pcss.contact_steps", 0), ("pcss.contact_length", 0.0), ("pcss.contact_thickness", -0.1)):
        with pytest.raises(SettingsError, match=key.replace(".", r"\.")):
            RenderSettings().replace(**{key: bad}).validate()
