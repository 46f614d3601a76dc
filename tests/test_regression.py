"""Regression thresholds and property tests (issue 6).

``test_threshold``: one test per (scene, effect, technique) the report scores.
It renders with the committed default settings, scores against the committed
reference and asserts the minimum SSIM and PSNR of ``references/thresholds.toml``;
on failure the GL image, the reference and the error map are written to
``tests/failures/<scene-effect-technique>/`` and the message gives score,
threshold, margin and noise floor. No reference is rendered here.

The property tests hold for any correct implementation, whatever the
thresholds say: technique ordering (in ``test_report_techniques.py``),
monotonicity in sample counts, consistency, determinism.

Each distinct (scene, settings) is rendered once per session (``_Session``),
so the ~120 threshold tests cost about as many GL renders as the report.

The threshold tests run on Mesa llvmpipe only, where the thresholds were derived;
on any other GL renderer (a GPU) they skip saying so, unless ``RTCOMPARE_ANY_GL=1``
(fixture ``thresholds_renderer`` in ``conftest.py``). The property tests run anywhere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare import thresholds as th
from rtcompare.scene.builtin import BUILTIN_SCENES, shared_scene_paths
from rtcompare.settings import RenderSettings

pytestmark = pytest.mark.gl


def _scene_ids() -> list[str]:
    return [*BUILTIN_SCENES, *shared_scene_paths()]


def _pairs():
    from rtcompare.scoring import select

    return [(e.name, t.name) for e, t in select()]


class _Session:
    """Scenes, open renderers and GL results shared by the tests of one session."""

    def __init__(self) -> None:
        from rtcompare.reference.store import ReferenceStore, repository_references

        self.store = ReferenceStore(repository_references())
        self.scenes: dict[str, object] = {}
        self.renderers: dict[str, object] = {}
        self.results: dict[tuple[str, str, int, int], object] = {}

    def scene(self, name: str):
        if name not in self.scenes:
            from rtcompare.scene import load_scene

            self.scenes[name] = load_scene(shared_scene_paths().get(name, name))
        return self.scenes[name]

    def renderer(self, name: str):
        if name not in self.renderers:
            from rtcompare.gl import Renderer

            r = Renderer(self.scene(name))
            r.__enter__()
            self.renderers[name] = r
        return self.renderers[name]

    def render(self, name: str, settings: RenderSettings, width: int = 512, height: int = 512):
        key = (name, settings.digest(), width, height)
        if key not in self.results:
            self.results[key] = self.renderer(name).render(settings, width, height)
        return self.results[key]

    def close(self) -> None:
        for r in self.renderers.values():
            r.__exit__(None, None, None)


class _CachingRenderer:
    """``Renderer``-like view of :class:`_Session` for one scene (``SceneScorer`` calls ``render``)."""

    def __init__(self, session: _Session, name: str) -> None:
        self.session, self.name = session, name

    def render(self, settings, width, height):
        return self.session.render(self.name, settings, width, height)


@pytest.fixture(scope="module")
def session():
    s = _Session()
    yield s
    s.close()


@pytest.fixture(scope="module")
def table():
    return th.load()


@pytest.mark.parametrize("scene_name", _scene_ids())
@pytest.mark.parametrize("effect,technique", _pairs())
def test_threshold(thresholds_renderer, session, table, profile, scene_name, effect, technique, tmp_path_factory):
    from rtcompare.testing import assert_effect

    scene = session.scene(scene_name)
    # `pytest --profile P.toml` holds a profile (a tuned one) to the same thresholds
    assert_effect(scene, effect, technique, settings=profile, thresholds=table, store=session.store,
                  renderer=_CachingRenderer(session, scene_name))


def test_every_scored_key_has_a_threshold_and_no_stale_entries(table):
    """The file covers exactly what the report scores on the built-in scenes (McUsd when present)."""
    scored = {(s, e, t) for s in _scene_ids() for e, t in _pairs()}
    missing = sorted(scored - set(table))
    assert not missing, f"no threshold for {['/'.join(k) for k in missing][:5]}...: run rtcompare thresholds update"
    builtin_keys = {k for k in table if k[0] in BUILTIN_SCENES}
    unknown = sorted(builtin_keys - scored)
    assert not unknown, f"thresholds for keys the report no longer scores: {unknown}"
    for key, t in table.items():
        assert t.min_ssim <= t.derived_ssim and t.min_psnr <= t.derived_psnr, key
        assert t.date and t.commit, f"{key}: threshold without provenance"


# ----------------------------------------------------------------- properties


def _score(session, scene_name, effect, technique, settings):
    from rtcompare.effects import get_effect
    from rtcompare.scoring import SceneScorer

    eff = get_effect(effect)
    scorer = SceneScorer(session.scene(scene_name), _CachingRenderer(session, scene_name), session.store)
    return scorer.score_pairs([(eff, eff.technique(technique))], settings)[0]


def test_more_pcss_filter_taps_never_lower_ssim_beyond_noise(session):
    """contact_shadows: 8 -> 16 -> 32 -> 64 filter taps; each step may lose at most the reference's own noise."""
    scores = [
        _score(session, "contact_shadows", "shadows", "pcss", RenderSettings().replace(**{"pcss.filter_taps": n}))
        for n in (8, 16, 32, 64)
    ]
    noise = max(1.0 - (scores[0].floor_ssim or 1.0), 1e-3)
    text = ", ".join(f"{n} taps {s.ssim:.4f}" for n, s in zip((8, 16, 32, 64), scores))
    for a, b in zip(scores, scores[1:]):
        assert b.ssim >= a.ssim - noise, f"more PCSS filter taps lowered SSIM by more than {noise:.4f}: {text}"
    assert scores[-1].ssim > scores[0].ssim, f"64 taps should beat 8: {text}"


@pytest.mark.parametrize("scene_name", ["crevices", "relief"])
def test_ssao_more_samples_and_blur_help(session, scene_name):
    """64 SSAO samples score at least as well as 8; at 8 samples the blur beats raw SSAO."""
    s8 = _score(session, scene_name, "ao", "ssao", RenderSettings().replace(**{"ao.raw_samples": 8}))
    s64 = _score(session, scene_name, "ao", "ssao", RenderSettings().replace(**{"ao.raw_samples": 64}))
    b8 = _score(session, scene_name, "ao", "ssao_blur", RenderSettings().replace(**{"ao.samples": 8}))
    assert s64.ssim >= s8.ssim, f"{scene_name}: ssao 64 samples SSIM {s64.ssim:.4f} < 8 samples {s8.ssim:.4f}"
    assert b8.ssim > s8.ssim, f"{scene_name}: at 8 samples ssao_blur {b8.ssim:.4f} should beat ssao {s8.ssim:.4f}"


@pytest.mark.parametrize("scene_name", BUILTIN_SCENES)
def test_no_shadows_means_visibility_one_where_light_reaches(session, scene_name):
    """Shadows 'none': direct is exactly the unshadowed shading, visibility exactly 1 where light reaches.

    Where no light reaches at all (the interpolated normal faces away), GL, like
    the reference, says 0; those pixels must be a sliver of the reference's lit
    mask (grazing pixels where the two disagree on the horizon).
    """
    res = session.render(scene_name, RenderSettings().replace(**{"shadows.technique": "none"}))
    m = res.aovs["mask"][:, :, 0] > 0.5
    np.testing.assert_array_equal(res.aovs["direct"], res.aovs["shading"], err_msg=f"{scene_name}: direct != shading")
    vis = res.aovs["visibility"][:, :, 0]
    assert set(np.unique(vis[m]).tolist()) <= {0.0, 1.0}, f"{scene_name}: visibility not 0/1 without shadows"
    lit = m & (session.store.load(scene_name, "visibility").lit[:, :, 0] > 0.5)
    share = float((vis[lit] == 1.0).mean())
    assert share > 0.99, f"{scene_name}: only {share:.4f} of the reference's lit pixels have visibility 1"


@pytest.mark.parametrize("scene_name", BUILTIN_SCENES)
def test_reference_against_itself_scores_one_and_inf(session, scene_name):
    from rtcompare.effects import EFFECTS
    from rtcompare.scoring import DisplayParams, score_images

    scene = session.scene(scene_name)
    display = DisplayParams.for_scene(scene, RenderSettings())
    for eff in EFFECTS:
        ref = session.store.load(scene_name, eff.ref_aov)
        img = display.apply(ref.image) if eff.gl_is_display else ref.image
        sc = score_images({eff.gl_aov: img, "mask": ref.mask}, ref, eff, display, scene=scene_name)
        assert sc.ssim == 1.0 and math.isinf(sc.psnr), f"{scene_name}/{eff.name}: SSIM {sc.ssim}, PSNR {sc.psnr}"


def test_gl_renders_are_bit_identical(session):
    """Same settings, twice in one renderer and once in a fresh one: every AOV bit for bit."""
    from rtcompare.gl import Renderer

    settings = RenderSettings().replace(**{"pcss.filter_taps": 24})  # a render nothing else caches
    scene = session.scene("box_on_plane")
    a = session.renderer("box_on_plane").render(settings, 128, 128)
    b = session.renderer("box_on_plane").render(settings, 128, 128)
    with Renderer(scene) as fresh:
        c = fresh.render(settings, 128, 128)
    for name in a.aovs:
        assert np.array_equal(a.aovs[name], b.aovs[name]), f"{name} differs between two renders"
        assert np.array_equal(a.aovs[name], c.aovs[name]), f"{name} differs between two renderers"
