"""Open the report in a real headless Chromium: every image loads, no console error, a screenshot.

Chromium is Debian's (``tools/system-deps.sh`` installs it); the tests skip, saying
so, where it is absent. A synthetic report (fake renderer and store) is checked
always; the real pipeline on one built-in scene when the GL renderer and the
committed references are there.
"""

import os
import shutil

import pytest
from PIL import Image

import scoring_fakes as F
from rtcompare.report import SceneSpec, build_report
from rtcompare.report.browser import check_page, find_chromium

CHROMIUM = find_chromium()
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (sh tools/system-deps.sh installs Debian's chromium)")


@pytest.fixture(scope="module")
def synthetic_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("browser-report")
    scenes = {"alpha": F.make_scene("alpha", warnings=("<b>bold?</b> & a warning",)), "beta": F.make_scene("beta")}
    build_report([SceneSpec("alpha"), SceneSpec("beta")], out, store=F.FakeStore((64, 64)), load_scene=scenes.__getitem__, renderer_factory=F.FakeRenderer, progress=False)
    return out


def _assert_page_ok(result, min_images):
    assert len(result.images) >= min_images
    assert result.broken_images == [], result.broken_images
    assert result.console_errors == [], result.console_errors
    assert all(i["naturalWidth"] > 0 and i["naturalHeight"] > 0 for i in result.images)


@needs_chromium
def test_synthetic_report_in_chromium(synthetic_report, tmp_path):
    out = synthetic_report
    index = check_page(out / "index.html", screenshot=tmp_path / "index.png")
    _assert_page_ok(index, min_images=5)  # one bar chart per effect
    assert index.title.startswith("rtcompare report")
    scene = check_page(out / "scenes" / "alpha.html", screenshot=tmp_path / "alpha.png")
    _assert_page_ok(scene, min_images=4 * F.PAIRS_PER_SCENE)
    for shot in (index.screenshot, scene.screenshot):
        with Image.open(shot) as im:
            assert im.width == 1600 and im.height > 1000
            # a real rendering, not a blank page: many distinct colours
            assert len(im.convert("RGB").getcolors(maxcolors=1 << 20) or []) > 100


@needs_chromium
def test_browser_check_detects_a_missing_image(synthetic_report, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(synthetic_report, broken)
    victim = next((broken / "img" / "alpha").glob("err_shadows_pcss.png"))
    victim.unlink()
    result = check_page(broken / "scenes" / "alpha.html")
    assert result.broken_images == ["../img/alpha/err_shadows_pcss.png"]
    assert not result.ok
    assert any("err_shadows_pcss.png" in e or "ERR_FILE_NOT_FOUND" in e for e in result.console_errors)


@needs_chromium
def test_browser_check_reports_script_errors(tmp_path):
    page = tmp_path / "bad.html"
    page.write_text("<!DOCTYPE html><title>t</title><script>console.error('boom'); undefinedFunction();</script>", encoding="utf-8")
    result = check_page(page)
    assert any("boom" in e for e in result.console_errors)
    assert any("undefinedFunction" in e for e in result.console_errors)


@needs_chromium
def test_compare_viewer_keys_zoom_and_readout(synthetic_report, tmp_path):
    """Keys flip the shown layer, zoom keeps the pixel under the pointer in both techniques, the readout is the data's."""
    import numpy as np

    from rtcompare import scoring
    from rtcompare.effects import EFFECTS
    from rtcompare.report.viewer_check import check_viewer
    from rtcompare.settings import RenderSettings

    r = check_viewer(synthetic_report / "scenes" / "alpha.html", screenshot=tmp_path / "viewer.png")
    assert r.ok, r.problems
    assert r.effect == "shading" and r.techniques == ("default", "blinn_phong")
    # the key press changed what is shown (not merely an attribute): GL, then |error|, reference, SSIM, FLIP
    shown = {k: v[0] for k, v in r.details["keys"].items()}
    assert "/err_shading_default.png" in shown["3"] and "/ref_shading.png" in shown["2"] and "/flip_shading_default.png" in shown["5"]
    assert "/gl_shading_" in shown["1"]
    d = r.details
    assert d["zoom"] > 1.5 and d["pixel_after"] == d["pixel_before"] == d["pixel_b"]
    assert d["pixel_after_pan"] == d["pixel_b_after_pan"] != d["pixel_after"]
    # the readout against an independent scoring of the same pair (not the report's files)
    v = d["readout"]
    scene = F.make_scene("alpha")
    eff = next(e for e in EFFECTS if e.name == "shading")
    tech = next(t for t in eff.techniques if t.name == "default")
    with F.FakeRenderer(scene) as gl:
        scores, _ = scoring.SceneScorer(scene, gl, F.FakeStore((64, 64))).score_available([(eff, tech)], RenderSettings(), keep_maps=True)
    m = scores[0].maps
    x, y = v["x"], v["y"]
    assert abs(v["ssim"] - float(m.ssim[y, x])) <= 1.6e-5  # 16-bit quantisation over [-1, 1]
    assert np.allclose(v["gl"], np.rint(np.clip(m.image[y, x], 0, 1) * 255) / 255)
    assert np.allclose(v["ref"], np.rint(np.clip(m.reference[y, x], 0, 1) * 255) / 255)
    assert v["inMask"] == bool(m.mask[y, x])
    assert f"SSIM {v['ssim']:.4f}" in d["readout_text"]


@needs_chromium
def test_compare_viewer_check_catches_a_viewer_that_does_not_flip(synthetic_report, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(synthetic_report, broken)
    js = broken / "assets" / "viewer.js"
    js.write_text(js.read_text(encoding="utf-8").replace("if (k) { targets", "if (false) { targets"), encoding="utf-8")
    from rtcompare.report.viewer_check import check_viewer

    r = check_viewer(broken / "scenes" / "alpha.html")
    assert not r.ok
    assert any(p.startswith("key 3: expected the err layer") for p in r.problems), r.problems


def _real_pipeline_available():
    try:
        from rtcompare.gl import Renderer  # noqa: F401
        from rtcompare.reference.store import ReferenceStore  # noqa: F401
        from rtcompare.scene.builtin import BUILTIN_SCENES  # noqa: F401
    except ImportError as exc:
        return f"GL renderer, reference store or built-in scenes not available ({exc})"
    return ""


@needs_chromium
@pytest.mark.gl
@pytest.mark.slow
def test_real_report_one_scene_in_chromium(tmp_path):
    why = _real_pipeline_available()
    if why:
        pytest.skip(why)
    from rtcompare.reference.store import ReferenceStore
    from rtcompare.scene import load_scene

    store = ReferenceStore()
    name = "box_on_plane"
    scene = load_scene(name)
    from rtcompare.settings import RenderSettings

    missing = [a for a in F.AOVS if store.status(scene, RenderSettings(), aov=a) != "ok"]
    if missing:
        pytest.fail(f"committed references for {name} are not ok: {missing} (rtcompare references build {name})")
    out = tmp_path / "real"
    data = build_report([name], out, progress=False)
    assert len(data.scores) == F.PAIRS_PER_SCENE
    index = check_page(out / "index.html", screenshot=tmp_path / "real-index.png")
    _assert_page_ok(index, min_images=5)
    page = check_page(out / "scenes" / f"{name}.html", screenshot=tmp_path / "real-scene.png")
    _assert_page_ok(page, min_images=4 * F.PAIRS_PER_SCENE)
    from rtcompare.report.viewer_check import check_viewer

    viewer = check_viewer(out / "scenes" / f"{name}.html")
    assert viewer.ok, viewer.problems
    if os.environ.get("RTCOMPARE_KEEP_SCREENSHOTS"):
        keep = os.environ["RTCOMPARE_KEEP_SCREENSHOTS"]
        os.makedirs(keep, exist_ok=True)
        shutil.copy(index.screenshot, keep)
        shutil.copy(page.screenshot, keep)
