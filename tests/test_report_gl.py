"""Scoring and the report with the real GL renderer (tiny renders, no Mitsuba).

The "references" here are the GL renderer's own AOVs of the same settings,
stored in a fake store: every effect must then score SSIM 1 / PSNR inf. That
checks the whole chain against the real renderer's interface — AOV names and
shapes, the mask, and the display contract (the GL ``display`` AOV equals
``to_display`` of its ``color`` with the camera's + profile's exposure).
"""

import json
import math

import numpy as np
import pytest
from markupsafe import escape

import scoring_fakes as F
from gl_helpers import camera, ground, require_gl
from gl_helpers import scene as make_scene
from rtcompare import cli, scoring
from rtcompare.scene import Material
from rtcompare.report import SceneSpec, build_report
from rtcompare.scoring import SceneScorer, select
from rtcompare.settings import RenderSettings

pytestmark = pytest.mark.gl

SIZE = 48


class SelfStore(F.FakeStore):
    """References taken from a GL render of the given settings (lit = where the light's unshadowed term is non-zero)."""

    def __init__(self, result):
        super().__init__((SIZE, SIZE))
        self.result = result

    def load(self, scene_name, aov):
        a = self.result.aovs
        self.loads.append((scene_name, aov))
        img = a[aov].astype(np.float32)
        lit = (a["shading"].max(axis=2, keepdims=True) > 0).astype(np.float32)
        return F.FakeReference(aov, img, np.zeros_like(img), a["mask"].astype(np.float32), lit, 50.0, 0.999, {"spp": 1})


@pytest.fixture(scope="module")
def scene():
    require_gl()
    from rtcompare.scene import load_scene

    return load_scene("box_on_plane")


def test_gl_against_its_own_aovs_scores_perfectly(scene):
    from rtcompare.gl import Renderer

    profile = RenderSettings().replace(**{"shadows.resolution": 256})
    with Renderer(scene) as r:
        result = r.render(profile, SIZE, SIZE)
        store = SelfStore(result)
        pairs = [(e, t) for e, t in select() if t.apply(profile).digest() == profile.digest()]
        assert {e.name for e, _ in pairs} == {"shading", "shadows", "direct", "ao", "full"}
        scores = SceneScorer(scene, r, store).score_pairs(pairs, profile)
    for s in scores:
        assert s.ssim == pytest.approx(1.0, abs=1e-9), s.key
        assert math.isinf(s.psnr), (s.key, s.psnr)
        assert s.gl_timings.get("total", 0) > 0


def test_report_with_the_real_renderer(scene, tmp_path):
    from rtcompare.gl import Renderer

    profile = RenderSettings().replace(**{"shadows.resolution": 256})
    with Renderer(scene) as r:
        store = SelfStore(r.render(profile, SIZE, SIZE))
        gl_info = r.gl_info
        info = r.ctx.info
    assert gl_info == {"vendor": info["GL_VENDOR"], "renderer": info["GL_RENDERER"], "version": info["GL_VERSION"]}
    assert all(gl_info.values())
    data = build_report([SceneSpec("box_on_plane")], tmp_path / "r", profile, store=store, load_scene=lambda n: scene, renderer_factory=Renderer, progress=False)
    by = {(s.effect, s.technique): s for s in data.scores}
    assert len(by) == F.PAIRS_PER_SCENE
    assert by[("shadows", "pcss")].ssim == pytest.approx(1.0, abs=1e-9)
    # a different technique renders differently from the reference taken with pcss
    assert by[("shadows", "none")].ssim < by[("shadows", "pcss")].ssim
    sc = data.scenes[0]
    assert len(sc.renders) == F.RENDERS_PER_SCENE and all("total" in r.timings for r in sc.renders)
    assert (tmp_path / "r" / "scenes" / "box_on_plane.html").is_file()
    # which GL ran: in report.json and in the index page's header
    d = json.loads((tmp_path / "r" / "report.json").read_text(encoding="utf-8"))
    assert d["gl"] == gl_info and d["skipped"] == []
    index = (tmp_path / "r" / "index.html").read_text(encoding="utf-8")
    header = index[index.index('id="backend"'):index.index("</p>", index.index('id="backend"'))]
    for k in ("vendor", "renderer", "version"):
        assert str(escape(gl_info[k])) in header, k


def test_score_a_stage_with_no_light_with_the_real_renderer(monkeypatch, capsys):
    """No light: the ``shadows`` mask (geometry ∧ lit) is empty, so shadows are skipped; the rest is scored."""
    from rtcompare.gl import Renderer

    require_gl()
    dark = make_scene([ground(4.0)], [Material("/m")], [], camera((0, 2, 3), (0, 0, 0)), name="dark")
    profile = RenderSettings().replace(**{"shadows.resolution": 256})
    with Renderer(dark) as r:
        store = SelfStore(r.render(profile, SIZE, SIZE))
        gl_info = r.gl_info
    assert not store.load("dark", "shading").lit.any()
    monkeypatch.setattr(scoring, "default_store", lambda: store)
    monkeypatch.setattr(scoring, "default_scene_loader", lambda: (lambda name: dark))
    assert cli.main(["score", "dark", "--json"]) == 1
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert [(x["effect"], x["status"], x["command"]) for x in d["skipped"]] == [("shadows", scoring.EMPTY_MASK, "")] * 6
    assert len(d["scores"]) == F.PAIRS_PER_SCENE - 6
    assert d["gl"] == gl_info
    assert "no pixel to score" in cap.err and f"6 (scene, effect, technique) skipped, {F.PAIRS_PER_SCENE - 6} scored" in cap.err
