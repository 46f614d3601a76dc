"""Scoring (rtcompare.scoring) with a synthetic renderer and store: masks, spaces, planning, errors."""

import dataclasses
import json
import math

import numpy as np
import pytest

import scoring_fakes as F
from rtcompare import metrics, scoring
from rtcompare.color import to_display
from rtcompare.effects import EFFECTS, EffectError, get_effect
from rtcompare.errors import ReferenceStoreError
from rtcompare.scoring import DisplayParams, Score, SceneScorer, comparison_images, plan, score_images, select
from rtcompare.settings import RenderSettings

H = W = 48


@pytest.fixture
def store():
    return F.FakeStore((H, W))


@pytest.fixture
def scene():
    return F.make_scene("synthetic")


def _gl_from_refs(store, scene_name="synthetic"):
    """GL AOVs equal to the references (display = display of the reference colour)."""
    refs = {a: store.load(scene_name, a) for a in F.AOVS}
    aovs = {a: r.image.copy() for a, r in refs.items()}
    aovs["display"] = to_display(refs["color"].image)
    aovs["mask"] = refs["shading"].mask.copy()
    return aovs, refs


def test_reference_against_itself_is_ssim_one_psnr_inf(store):
    aovs, refs = _gl_from_refs(store)
    for eff in EFFECTS:
        s = score_images(aovs, refs[eff.ref_aov], eff, DisplayParams())
        assert s.ssim == pytest.approx(1.0, abs=1e-12), eff.name
        assert s.psnr == math.inf and s.identical, eff.name


def test_flip_can_be_left_out_and_the_scorer_asks_only_for_the_scored_aovs(store, scene):
    # flip=False (the tuner: SSIM/PSNR objectives) leaves Score.flip None, the rest unchanged.
    aovs, refs = _gl_from_refs(store)
    aovs["display"] = (aovs["display"] * 0.9).astype(np.float32)
    with_flip = score_images(aovs, refs["color"], "full", DisplayParams())
    without = score_images(aovs, refs["color"], "full", DisplayParams(), flip=False)
    assert with_flip.flip > 0 and without.flip is None
    assert (without.ssim, without.psnr) == (with_flip.ssim, with_flip.psnr)

    class Asking(F.FakeRenderer):
        def render(self, settings, width, height, *, aovs=None):
            self.asked.append(tuple(aovs))
            return super().render(settings, width, height)

    r = Asking(scene)
    r.open, r.asked = True, []
    scorer = SceneScorer(scene, r, store)
    scorer.score_pairs([(get_effect("ao"), get_effect("ao").technique("ssao"))], RenderSettings())
    assert r.asked == [("ao", "mask")]


def test_differences_outside_the_mask_do_not_count(store):
    aovs, refs = _gl_from_refs(store)
    ref = refs["visibility"]
    inside = (ref.mask[:, :, 0] > 0.5) & (ref.lit[:, :, 0] > 0.5)
    aovs["visibility"] = np.where(inside[:, :, None], aovs["visibility"], 1.0 - aovs["visibility"]).astype(np.float32)
    s = score_images(aovs, ref, "shadows", DisplayParams())
    assert s.ssim == pytest.approx(1.0, abs=1e-12) and s.psnr == math.inf
    assert s.mask_fraction == pytest.approx(inside.mean())
    # ...but they count for "full", which scores every pixel
    aovs["display"] = aovs["display"] * 0.5
    assert score_images(aovs, refs["color"], "full", DisplayParams()).ssim < 0.99


def test_geometry_mask_is_reference_and_gl_coverage(store):
    aovs, refs = _gl_from_refs(store)
    gl_mask = aovs["mask"].copy()
    gl_mask[:, : W // 2] = 0  # GL misses the left half
    aovs["mask"] = gl_mask
    _, _, mask = comparison_images(aovs, refs["shading"], get_effect("shading"), DisplayParams())
    assert np.array_equal(mask, (refs["shading"].mask[:, :, 0] > 0.5) & (gl_mask[:, :, 0] > 0.5))


def test_colour_effects_compare_display_values(store):
    aovs, refs = _gl_from_refs(store)
    disp = DisplayParams(exposure=1.0, transfer="srgb")
    a, b, _ = comparison_images(aovs, refs["direct"], get_effect("direct"), disp)
    assert np.allclose(b, to_display(refs["direct"].image, exposure=1.0))
    assert np.allclose(a, to_display(aovs["direct"], exposure=1.0))
    # full: the GL side is already display values and is not transformed again
    a, b, mask = comparison_images(aovs, refs["color"], get_effect("full"), disp)
    assert np.array_equal(a, aovs["display"]) and mask.all()
    # scalar effects compare the linear AOV as it is
    a, b, _ = comparison_images(aovs, refs["ao"], get_effect("ao"), disp)
    assert np.array_equal(b, refs["ao"].image)


def test_psnr_of_constant_offset_in_linear_effect(store):
    aovs, refs = _gl_from_refs(store)
    aovs["ao"] = aovs["ao"] - 0.1
    s = score_images(aovs, refs["ao"], "ao", DisplayParams())
    assert s.psnr == pytest.approx(20.0, abs=1e-4)  # 20·log10(1 / 0.1), float32 images


def test_display_params_for_scene_adds_profile_exposure(scene):
    s = RenderSettings().replace(**{"shading.exposure": 1.5, "shading.transfer": "gamma", "shading.gamma": 2.0})
    d = DisplayParams.for_scene(scene, s)
    assert d == DisplayParams(exposure=scene.camera.exposure + 1.5, transfer="gamma", gamma=2.0)


def test_score_json_round_trip_with_inf(store):
    aovs, refs = _gl_from_refs(store)
    s = score_images(aovs, refs["ao"], "ao", DisplayParams(), scene="x", technique="ssao", settings_digest="abc", gl_timings={"total": 3.0})
    text = json.dumps(s.to_dict(), allow_nan=False)
    d = json.loads(text)
    assert d["psnr"] == "inf" and d["scene"] == "x" and d["gl_timings_ms"] == {"total": 3.0}
    assert d["reference_cost"] == {"spp": 256, "render_time_s": 1.5, "variant": "llvm_ad_rgb"}
    back = Score.from_dict(d)
    assert back.psnr == math.inf and back.ssim == s.ssim and back.key == "x/ao/ssao"


def test_keep_maps(store):
    aovs, refs = _gl_from_refs(store)
    aovs["shading"] = aovs["shading"] * 0.8
    s = score_images(aovs, refs["shading"], "shading", DisplayParams(), keep_maps=True)
    m = s.maps
    assert m.image.shape == (H, W, 3) and m.ssim.shape == (H, W) and m.abs_error.shape == (H, W)
    assert s.ssim == pytest.approx(float(m.ssim[m.mask].mean()), abs=1e-6)
    assert score_images(aovs, refs["shading"], "shading", DisplayParams()).maps is None


def test_errors_name_what_is_wrong(store):
    aovs, refs = _gl_from_refs(store)
    with pytest.raises(scoring.ScoringError, match="no 'ao' AOV"):
        score_images({k: v for k, v in aovs.items() if k != "ao"}, refs["ao"], "ao", DisplayParams())
    small = dict(aovs, ao=aovs["ao"][:32])
    with pytest.raises(scoring.ScoringError, match="48×32 but the reference is 48×48"):
        score_images(small, refs["ao"], "ao", DisplayParams())
    refs["visibility"].lit = np.zeros_like(refs["visibility"].lit)
    with pytest.raises(metrics.MetricError, match="empty"):
        score_images(aovs, refs["visibility"], "shadows", DisplayParams(), scene="dark")


def test_low_noise_floor_is_flagged(store):
    low = F.FakeStore((H, W), floor_psnr=38.0)
    aovs, refs = _gl_from_refs(low)
    s = score_images(aovs, refs["ao"], "ao", DisplayParams(), scene="noisy")
    assert s.floor_psnr == 38.0 and any("under its 45 dB target" in w for w in s.warnings)
    refs["ao"].manifest["target_db"] = 35.0  # a reference rendered for a lower target is not flagged
    assert score_images(aovs, refs["ao"], "ao", DisplayParams(), scene="noisy").warnings == ()


def test_select_pairs():
    assert len(select()) == sum(len(e.techniques) for e in EFFECTS) == F.PAIRS_PER_SCENE == 31
    assert [(e.name, t.name) for e, t in select(technique="pcf")] == [("shadows", "pcf"), ("direct", "pcf"), ("full", "pcf")]
    assert [(e.name, t.name) for e, t in select("ao", "ssao")] == [("ao", "ssao")]
    with pytest.raises(EffectError, match="no technique 'pcf'"):
        select("ao", "pcf")
    with pytest.raises(EffectError, match="no effect has technique 'vsm'"):
        select(technique="vsm")


def test_plan_renders_each_distinct_settings_once():
    jobs = plan(select(), RenderSettings())
    # shadows none/hard/pcf/pcss/pcss_contact/raytraced + ao none/ssao/gtao + shading ggx;
    # ao ssao_blur, every "default" and "blinn_phong" are the pcss render
    assert len(jobs) == F.RENDERS_PER_SCENE == 10
    assert len({j.digest for j in jobs}) == F.RENDERS_PER_SCENE
    pcss = next(j for j in jobs if j.settings.shadows.technique == "pcss" and j.settings.ao.technique == "ssao_blur")
    served = {(e.name, t.name) for e, t in pcss.pairs}
    assert {("shadows", "pcss"), ("direct", "pcss"), ("full", "pcss"), ("direct", "default"), ("full", "default"), ("shading", "default"), ("ao", "ssao_blur"),
            ("shading", "blinn_phong"), ("direct", "blinn_phong"), ("full", "blinn_phong")} == served
    ggx = next(j for j in jobs if j.settings.shading.model == "ggx")
    assert {(e.name, t.name) for e, t in ggx.pairs} == {("shading", "ggx"), ("direct", "ggx"), ("full", "ggx")}
    # a profile with hard shadows: "default" is the hard render now
    hard = RenderSettings().replace(**{"shadows.technique": "hard"})
    jobs = plan(select(), hard)
    default_job = next(j for j in jobs if any(t.name == "default" for _, t in j.pairs))
    assert default_job.settings.shadows.technique == "hard"


def test_scene_scorer_renders_once_per_settings_and_orders_techniques(store, scene):
    renderer = F.FakeRenderer(scene)
    with renderer:
        scores = SceneScorer(scene, renderer, store).score_pairs(select(), RenderSettings())
    assert len(renderer.renders) == F.RENDERS_PER_SCENE == len(set(renderer.renders))
    assert len(store.loads) == len(set(store.loads)) == 5  # each reference AOV loaded once
    by = {(s.effect, s.technique): s for s in scores}
    assert [(s.effect, s.technique) for s in scores] == [(e.name, t.name) for e, t in select()]
    # the synthetic techniques approximate the synthetic truth increasingly well
    sh = [by[("shadows", t)].ssim for t in ("none", "hard", "pcf", "pcss")]
    assert sh[0] < sh[1] < sh[2] < sh[3] < 1.0
    ao = [by[("ao", t)].ssim for t in ("none", "ssao", "ssao_blur")]
    assert ao[0] < ao[1] < ao[2]
    assert by[("direct", "default")].ssim == by[("direct", "pcss")].ssim
    assert by[("shadows", "pcss")].settings_digest == RenderSettings().digest()
    assert by[("shadows", "pcss")].gl_timings["total"] == pytest.approx(5.2)


def test_stale_reference_fails_before_rendering_with_the_rebuild_command(monkeypatch, scene):
    stale = F.FakeStore((H, W), statuses={("synthetic", "visibility"): "stale"})
    made = []
    monkeypatch.setattr(scoring, "default_renderer_factory", lambda: (lambda sc: made.append(sc) or F.FakeRenderer(sc)))
    with pytest.raises(ReferenceStoreError, match=r"visibility\.exr: reference is stale.*rtcompare references build synthetic --aov visibility"):
        scoring.score_scene(scene, "shadows", "pcss", store=stale)
    assert made == []
    missing = F.FakeStore((H, W), statuses={("synthetic", "ao"): "missing"})
    with pytest.raises(ReferenceStoreError, match=r"ao\.exr: reference is missing; rebuild it with: rtcompare references build synthetic --aov ao"):
        scoring.score_scene(scene, "ao", "ssao", store=missing)


def test_score_scene_and_public_score(monkeypatch, store, scene, tmp_path):
    monkeypatch.setattr(scoring, "default_renderer_factory", lambda: F.FakeRenderer)
    monkeypatch.setattr(scoring, "default_scene_loader", lambda: (lambda name: F.make_scene(name)))
    monkeypatch.setattr(scoring, "default_store", lambda: store)
    s = scoring.score_scene(scene, "shadows", "hard", store=store)
    assert s.key == "synthetic/shadows/hard" and 0.5 < s.ssim < 1.0
    profile = tmp_path / "p.toml"
    profile.write_text('[pcf]\nradius = 4.0\n')
    s2 = scoring.score("synthetic", "shadows", "pcf", profile, keep_maps=True)
    assert s2.settings_digest == RenderSettings().replace(**{"pcf.radius": 4.0, "shadows.technique": "pcf"}).digest()
    assert s2.maps is not None


def test_scores_carry_the_references_ssim_ceiling(store):
    """Issue 13: each score has the reference's SSIM ceiling; noisier references have lower
    ones, the display transform carries the variance (shading), and a better reference
    moves a noisy-reference score toward its ceiling."""
    aovs, refs = _gl_from_refs(store)
    for eff in EFFECTS:
        s = score_images(aovs, refs[eff.ref_aov], eff, DisplayParams())
        assert s.ceiling_ssim is not None and 0.9 < s.ceiling_ssim < 1.0, eff.name  # σ = 1e-3 linear
        assert Score.from_dict(s.to_dict()).ceiling_ssim == pytest.approx(s.ceiling_ssim)
    ref = refs["shading"]
    ceilings = []
    for var in (1e-6, 1e-4, 1e-3):
        noisy = dataclasses.replace(ref, variance=np.full_like(ref.image, var))
        ceilings.append(score_images(aovs, noisy, "shading", DisplayParams()).ceiling_ssim)
    assert ceilings[0] > ceilings[1] > ceilings[2]
    # no variance stored: no ceiling
    assert score_images(aovs, dataclasses.replace(ref, variance=None), "shading", DisplayParams()).ceiling_ssim is None
