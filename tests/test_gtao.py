"""GTAO (ao.technique = "gtao") on scenes with a known answer (llvmpipe through EGL).

The reference's AO is cosine-weighted hemisphere visibility within ``ao.radius``;
GTAO's horizon integral estimates exactly that where occluders are planar, so on
an open plane it must say 1 and on a 90° crease the closed form
``rtcompare.gl.maths.crease_ao``.
"""

import numpy as np
import pytest

from rtcompare.gl import Renderer, maths
from rtcompare.scene import SphereLight
from rtcompare.scene import shapes
from rtcompare.settings import RenderSettings

from gl_helpers import box, camera, ground, lambert, require_gl, scene, world_positions

pytestmark = pytest.mark.gl

R = 0.5


@pytest.fixture(scope="module")
def ctx():
    c = require_gl()
    yield c
    c.release()


def _render(ctx, sc, size=128, **changes):
    settings = RenderSettings().replace(**{"ao.technique": "gtao", "ao.radius": R, "shadows.technique": "none", **changes})
    with Renderer(sc, ctx=ctx) as r:
        return r.render(settings, size, size)


@pytest.mark.parametrize("downsample,layers", [(1, 1), (2, 2)])
@pytest.mark.parametrize("eye", [(0.0, 3.0, 0.01), (0.0, 1.0, 3.0), (2.0, 0.4, 1.5)])
def test_open_plane_is_exactly_unoccluded(ctx, eye, downsample, layers):
    """Seen from above, obliquely or at a grazing angle, an open plane's GTAO is 1 in every pixel (full or half size)."""
    up = (0.0, 0.0, -1.0) if eye[1] > 2.0 else (0.0, 1.0, 0.0)
    sc = scene([ground(40.0)], [lambert()], [SphereLight("/l", (0, 2, 0), 0.1, (10, 10, 10))], camera(eye, (0.0, 0.0, 0.0), fov=60.0, up=up))
    for raw in (False, True):
        res = _render(ctx, sc, **{"ao.gtao_downsample": downsample, "ao.gtao_layers": layers, **({"ao.blur_radius": 0} if raw else {})})
        mask = res.aovs["mask"][:, :, 0] > 0.5
        assert mask.mean() > 0.3
        ao = res.aovs["ao"][:, :, 0][mask]
        assert ao.min() == 1.0, f"eye {eye}, {'raw' if raw else 'blurred'}: open plane AO min {ao.min():.6f}"


@pytest.mark.parametrize("thick,downsample,layers", [(False, 1, 2), (True, 1, 2), (True, 2, 2), (True, 2, 1)])
def test_crease_matches_the_closed_form(ctx, thick, downsample, layers):
    """A floor meeting a wall at 90°: AO(x) = 1 − (acos c − c√(1 − c²))/π, c = x / R, on both faces.

    The wall is a bare plane (no back surface: ``ao.thickness`` applies) or a thick box.
    """
    if thick:
        wall = box("/wall", 1.0, (-2.0, 0.0, 0.0), sx=4.0, sy=8.0, sz=8.0)  # its +X face at x = 0
    else:
        wall = shapes.make_mesh("/wall", shapes.tessellate_plane(8.0, 8.0, "X"), shapes.translate(0.0, 0.0, 0.0))
    cam = camera((1.5, 1.5, 0.0), (0.3, 0.3, 0.0), fov=60.0)
    sc = scene([ground(8.0), wall], [lambert()], [SphereLight("/l", (2, 2, 0), 0.1, (10, 10, 10))], cam)
    res = _render(ctx, sc, size=192, **{"ao.gtao_downsample": downsample, "ao.gtao_layers": layers})
    p = world_positions(cam, res.aovs["depth"])
    ao = res.aovs["ao"][:, :, 0]
    central = np.abs(p[:, :, 2]) < 0.4
    errors = []
    for face, dist in ((np.abs(p[:, :, 1]) < 1e-3, p[:, :, 0]), (np.abs(p[:, :, 0]) < 1e-3, p[:, :, 1])):
        for lo, hi in [(0.02, 0.06), (0.08, 0.14), (0.16, 0.24), (0.28, 0.4), (0.55, 0.9)]:
            sel = face & central & (dist > lo) & (dist < hi)
            assert sel.sum() > 20, (lo, hi, sel.sum())
            expected = maths.crease_ao(dist[sel], R).mean()
            errors.append((round((lo + hi) / 2, 2), float(ao[sel].mean()), float(expected)))
    worst = max(abs(a - b) for _, a, b in errors)
    assert worst < 0.03, f"GTAO vs closed form (x, gtao, exact): {errors}"
    # and beyond R nothing is occluded
    far = central & (np.abs(p[:, :, 1]) < 1e-3) & (p[:, :, 0] > R + 0.05) & (p[:, :, 0] < 2.0)
    assert ao[far].min() > 0.999


def test_thin_pole_occludes_less_than_a_thick_block_of_the_same_silhouette(ctx):
    """The back-surface depth tells a thin pole from a deep block: behind a pole GTAO stays light."""
    cam = camera((0.0, 1.2, 2.5), (0.0, 0.2, 0.0), fov=45.0)
    light = [SphereLight("/l", (0, 3, 0), 0.1, (10, 10, 10))]
    pole = box("/pole", 1.0, (0.0, 0.5, 0.0), sx=0.04, sy=1.0, sz=0.04)
    block = box("/block", 1.0, (0.0, 0.5, -0.5), sx=0.04, sy=1.0, sz=1.04)  # same front face, 1 m deep
    aos = []
    for occluder in (pole, block):
        res = _render(ctx, scene([ground(8.0), occluder], [lambert()], light, cam))
        p = world_positions(cam, res.aovs["depth"])
        beside = (np.abs(p[:, :, 1]) < 1e-3) & (np.abs(p[:, :, 0]) > 0.05) & (np.abs(p[:, :, 0]) < 0.2) & (p[:, :, 2] < -0.1) & (p[:, :, 2] > -0.3)
        assert beside.sum() > 20
        aos.append(float(res.aovs["ao"][:, :, 0][beside].mean()))
    # beside the pole's far side the floor sees past it; beside the block it does not
    assert aos[0] > aos[1] + 0.05, f"floor behind a pole {aos[0]:.3f} vs behind a block {aos[1]:.3f}"
    assert aos[0] > 0.85


def test_half_size_targets_follow_a_resize(ctx):
    """Half-size GTAO targets are per frame size: a renderer that changes size (odd sizes too) still gives 1 on an open plane."""
    sc = scene([ground(40.0)], [lambert()], [SphereLight("/l", (0, 2, 0), 0.1, (10, 10, 10))], camera((0.0, 1.0, 3.0), (0.0, 0.0, 0.0), fov=60.0))
    settings = RenderSettings().replace(**{"ao.technique": "gtao", "ao.gtao_downsample": 2, "shadows.technique": "none"})
    with Renderer(sc, ctx=ctx) as r:
        for w, h in ((64, 64), (97, 81)):
            res = r.render(settings, w, h)
            mask = res.aovs["mask"][:, :, 0] > 0.5
            assert res.aovs["ao"].shape[:2] == (h, w)
            assert mask.mean() > 0.3 and res.aovs["ao"][:, :, 0][mask].min() == 1.0, (w, h)


def test_gtao_downsample_is_validated():
    from rtcompare.errors import SettingsError
    from rtcompare.settings import AOSettings

    with pytest.raises(SettingsError, match="ao.gtao_downsample"):
        AOSettings(gtao_downsample=3).validate()
    with pytest.raises(SettingsError, match="ao.gtao_layers"):
        AOSettings(gtao_layers=0).validate()


def test_second_layer_brings_material_grid_closer_to_its_reference(ctx):
    """material_grid's rows of balls hide the floor under the balls behind: with the second layer GTAO's error against the committed reference falls, and no pixel gets lighter."""
    from rtcompare.reference.store import ReferenceStore
    from rtcompare.scene import load_scene

    sc = load_scene("material_grid")
    ref = ReferenceStore().load("material_grid", "ao").image
    ref = ref[:, :, 0] if ref.ndim == 3 else ref
    h, w = ref.shape
    with Renderer(sc, ctx=ctx) as r:
        one, two = (r.render(RenderSettings().replace(**{"ao.technique": "gtao", "ao.gtao_layers": n}), w, h) for n in (1, 2))
    mask = one.aovs["mask"][:, :, 0] > 0.5
    a1, a2 = one.aovs["ao"][:, :, 0], two.aovs["ao"][:, :, 0]
    e1, e2 = np.abs(a1 - ref)[mask].mean(), np.abs(a2 - ref)[mask].mean()
    assert e2 < 0.8 * e1, f"mean |GTAO - reference|: one layer {e1:.4f}, two {e2:.4f}"
    assert (a2[mask] <= a1[mask] + 1e-6).all()


@pytest.mark.parametrize("w,h", [(512, 512), (37, 20)])
def test_half_grid_clip_puts_full_pixel_2a_at_the_centre_of_texel_a(w, h):
    from rtcompare.gl.passes.ao import _half_size, half_grid_clip

    m = half_grid_clip(w, h)
    hw, hh = _half_size(w, h)
    a = np.arange(hw)
    b = np.arange(hh)
    # NDC of full pixel 2a's centre, carried through the map, lands on texel a's centre
    x = (2 * a + 0.5) / w * 2.0 - 1.0
    y = (2 * b + 0.5) / h * 2.0 - 1.0
    clip_x = m[0, 0] * x + m[0, 3]
    clip_y = m[1, 1] * y + m[1, 3]
    np.testing.assert_allclose((clip_x + 1.0) / 2.0 * hw, a + 0.5, atol=1e-9)
    np.testing.assert_allclose((clip_y + 1.0) / 2.0 * hh, b + 0.5, atol=1e-9)
