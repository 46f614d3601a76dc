"""What the scores must show (issue 5): better techniques score higher against the references.

Renders the built-in scenes with the GL renderer and scores them against the
committed references. A failure here is a bug in the renderer or the reference,
not a threshold to relax.
"""

import pytest

from rtcompare.settings import RenderSettings

pytestmark = pytest.mark.gl


def _parts():
    try:
        from rtcompare.gl import Renderer
        from rtcompare.reference.store import ReferenceStore, repository_references
        from rtcompare.scene import load_scene
    except ImportError as exc:  # before the GL / reference parts are merged
        pytest.skip(f"GL renderer or reference store not available ({exc})")
    return Renderer, ReferenceStore(repository_references()), load_scene


def _scores(scene_name, effect):
    from rtcompare.effects import get_effect
    from rtcompare.scoring import SceneScorer

    Renderer, store, load_scene = _parts()
    scene = load_scene(scene_name)
    eff = get_effect(effect)
    with Renderer(scene) as r:
        scores = SceneScorer(scene, r, store).score_pairs([(eff, t) for t in eff.techniques], RenderSettings())
    return {s.technique: s for s in scores}


def _table(scores):
    return ", ".join(f"{t} SSIM {s.ssim:.4f} / {s.psnr:.2f} dB" for t, s in scores.items())


@pytest.mark.parametrize("scene", ["contact_shadows", "box_on_plane"])
def test_shadow_techniques_ordered(scene):
    s = _scores(scene, "shadows")
    ssim = [s[t].ssim for t in ("none", "hard", "pcf", "pcss")]
    assert ssim[3] > ssim[2] > ssim[1] > ssim[0], f"{scene} shadows: expected pcss > pcf > hard > none: {_table(s)}"


@pytest.mark.parametrize("scene", ["crevices", "relief"])
def test_ao_techniques_ordered(scene):
    s = _scores(scene, "ao")
    assert s["ssao_blur"].ssim >= s["ssao"].ssim > s["none"].ssim, f"{scene} ao: expected ssao_blur >= ssao > none: {_table(s)}"
    # GTAO's horizon integral estimates the reference's quantity itself
    assert s["gtao"].ssim >= s["ssao_blur"].ssim and s["gtao"].psnr >= s["ssao_blur"].psnr, f"{scene} ao: expected gtao >= ssao_blur: {_table(s)}"


@pytest.mark.parametrize("scene", ["material_grid", "box_on_plane"])
def test_ggx_shades_closer_to_principled_than_blinn_phong(scene):
    """The references' principled BSDF is GGX-based: the GGX model must beat Blinn-Phong on shading."""
    s = _scores(scene, "shading")
    assert s["ggx"].ssim > s["blinn_phong"].ssim and s["ggx"].psnr > s["blinn_phong"].psnr, f"{scene} shading: expected ggx > blinn_phong: {_table(s)}"
    assert s["default"].ssim == s["blinn_phong"].ssim  # the default profile shades with Blinn-Phong
