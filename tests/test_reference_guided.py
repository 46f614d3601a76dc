"""The colour estimator's guided path tracer: unbiased against Mitsuba's ``path``, and less noisy.

``color`` (estimator 2) samples part of its continuation directions towards the mirror
image of each light on each glossy-metal mesh (``estimators.path_custom`` with
``MitsubaScenes.glossy_spheres``). Its mean must be the native path tracer's: checked on a
scene whose caustic both estimators find often enough to converge in seconds (a rough
metal sphere, a large light), per 4×4 block and over the image, against the combined
noise. The variance reduction is checked where it matters, on box_on_plane's caustic.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rtcompare.reference.convert import glossy_bounding_spheres, to_mitsuba
from rtcompare.reference.render import combine_halves, render_half
from rtcompare.scene import load_scene
from rtcompare.scene import model as M
from rtcompare.scene import shapes as S
from rtcompare.settings import RenderSettings

pytestmark = pytest.mark.mitsuba


def _metal_sphere_scene(roughness: float = 0.2) -> M.Scene:
    ground = M.Material("ground", diffuse_color=(0.7, 0.7, 0.7), roughness=1.0, metallic=0.0)
    metal = M.Material("metal", diffuse_color=(0.95, 0.9, 0.8), roughness=roughness, metallic=1.0)
    plane = S.make_mesh("plane", S.tessellate_plane(8.0, 8.0, axis="Y"), material=0)
    ball = S.make_mesh("ball", S.tessellate_sphere(0.5, 32, 16), S.translate(0.0, 0.5, 0.0), material=1)
    light = M.SphereLight("light", (-1.2, 1.6, 0.0), 0.6, (4.0, 4.0, 4.0))
    cam = M.Camera("camera", S.look_at((1.2, 2.6, 2.2), (0.6, 0.0, 0.0)), 45.0, 45.0, near=0.01, far=100.0)
    return M.Scene("metal_sphere", (plane, ball), (ground, metal), (light,), cam)


def _estimate(ms, spp, seed, custom):
    s = RenderSettings()
    a = render_half(ms, "color", spp, seed, s, custom=custom)["radiance"].astype(np.float64)
    b = render_half(ms, "color", spp, seed + 1, s, custom=custom)["radiance"].astype(np.float64)
    return (a + b) / 2, (a - b) ** 2 / 4  # mean, its per-pixel variance (one degree of freedom)


def _blocks(x, k):
    h, w, c = x.shape
    return x.reshape(h // k, k, w // k, k, c).sum(axis=(1, 3))


def test_glossy_targets_pair_each_glossy_mesh_with_each_light():
    scene = _metal_sphere_scene()
    (target,) = glossy_bounding_spheres(scene)
    centre, radius, alpha, light_centre, light_radius = target
    np.testing.assert_allclose(centre, (0.0, 0.5, 0.0), atol=1e-6)
    assert radius == pytest.approx(0.5, rel=0.01) and alpha == pytest.approx(0.04)
    assert light_centre == (-1.2, 1.6, 0.0) and light_radius == 0.6
    rough = dataclasses.replace(scene, materials=(scene.materials[0], dataclasses.replace(scene.materials[1], roughness=0.5)))
    assert glossy_bounding_spheres(rough) == ()
    (bop,) = glossy_bounding_spheres(load_scene("box_on_plane"))
    assert bop[1] == pytest.approx(0.5, rel=0.01)


def test_guided_path_mean_agrees_with_mitsuba_path():
    size = 24
    ms = to_mitsuba(_metal_sphere_scene(), size, size)
    assert ms.glossy_spheres
    guided, v_g = _estimate(ms, 128, 10, custom=None)  # the default for a scene with glossy metal
    # The native estimator needs many more samples: with few, it has not yet found the
    # caustic in some blocks, and a heavy-tailed estimate that missed it also looks
    # certain (at 128 spp its blocks differ by up to 12 σ; at 512 and 2048, ≤ 3.4 σ).
    native, v_n = _estimate(dataclasses.replace(ms, glossy_spheres=()), 1024, 20, custom=False)
    assert guided.mean() > 0.05, "the view shows the lit ground and the sphere"
    k = 4
    z = (_blocks(guided, k) - _blocks(native, k)) / np.sqrt(_blocks(v_g, k) + _blocks(v_n, k) + 1e-30)
    # 108 block-channel z-scores of independent estimates: |z| > 4.5 would be a bias.
    assert np.abs(z).max() < 4.5, np.round(z[..., 1], 1)
    assert np.sqrt((z**2).mean()) < 1.6  # 1.1–1.3 measured (one-dof variances)
    d = guided.mean() - native.mean()
    se = np.sqrt((v_g.sum() + v_n.sum())) / guided.size
    assert abs(d) < 4 * se, (d, se)


def test_guiding_lowers_the_noise_of_box_on_plane_caustic():
    """At equal spp the floor lit through the metal sphere is far less noisy (+8 dB measured at 128²)."""
    size, spp = 48, 32
    scene = load_scene("box_on_plane")
    s = RenderSettings()
    ms = to_mitsuba(scene, size, size)
    floors = {}
    for name, m, custom in (("guided", ms, None), ("native", dataclasses.replace(ms, glossy_spheres=()), False)):
        a = render_half(m, "color", spp, 0, s, custom=custom)
        b = render_half(m, "color", spp, 1, s, custom=custom)
        floors[name] = combine_halves("color", a, b, scene, s)["floor_psnr"]
    assert floors["guided"] > floors["native"] + 4.0, floors


def test_colour_estimator_version_follows_what_changes_its_samples():
    from rtcompare.reference.render import ESTIMATOR_VERSIONS, GUIDED_COLOR_VERSION, UNGUIDED_COLOR_VERSION, color_emitter_count, estimator_version

    # Two emitters or more (every built-in scene: a key light and a dome): emitters are
    # picked by brightness (version 3), guided or not.
    assert color_emitter_count(load_scene("box_on_plane")) == 2
    assert estimator_version("color", load_scene("box_on_plane")) == ESTIMATOR_VERSIONS["color"] == 3
    assert estimator_version("color", load_scene("distant_sun")) == 3
    # One emitter: the samples of versions 1 (no glossy metal) and 2 (guided), unchanged.
    lone = _metal_sphere_scene()
    assert color_emitter_count(lone) == 1
    assert estimator_version("color", lone) == GUIDED_COLOR_VERSION == 2
    plain = dataclasses.replace(lone, materials=(lone.materials[0], dataclasses.replace(lone.materials[1], roughness=0.5)))
    assert estimator_version("color", plain) == UNGUIDED_COLOR_VERSION == 1
    assert estimator_version("ao", load_scene("box_on_plane")) == ESTIMATOR_VERSIONS["ao"]
