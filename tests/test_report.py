"""The report folder (rtcompare.report) built from a synthetic renderer and store, and the two CLIs."""

import json
import re
from pathlib import Path

import pytest
from PIL import Image

import scoring_fakes as F
from rtcompare import cli, scoring
from rtcompare.report import SceneSpec, build_report

SIZE = 40
EVIL = "<script>alert('x')</script>"


def _loader(scenes):
    def load(name):
        if name not in scenes:
            from rtcompare.errors import SceneError

            raise SceneError(f"{name}: not a built-in scene or a file")
        return scenes[name]

    return load


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    scenes = {
        "alpha": F.make_scene("alpha", warnings=(f"/World/Thing {EVIL}: unsupported prim type",)),
        "b&<c>": F.make_scene("b&<c>"),
        "ghost": F.make_scene("ghost"),
    }
    store = F.FakeStore((SIZE, SIZE), statuses={("ghost", a): "missing" for a in F.AOVS})
    F.FakeRenderer.instances.clear()
    data = build_report(
        [SceneSpec("alpha"), SceneSpec("b&<c>"), SceneSpec("ghost", optional=True)],
        out, store=store, load_scene=_loader(scenes), renderer_factory=F.FakeRenderer, progress=False,
    )
    return out, data, list(F.FakeRenderer.instances)


def test_files_written(report):
    out, data, _ = report
    for name in ("index.html", "report.json", "summary.md", "scenes/alpha.html", "scenes/b_c.html"):
        assert (out / name).is_file(), name
    assert not (out / "scenes" / "ghost.html").exists()
    assert sorted(p.name for p in (out / "charts").iterdir()) == [f"ssim_{e}.png" for e in sorted(["shading", "shadows", "direct", "ao", "full"])]


def test_one_renderer_per_scene_each_settings_rendered_once(report):
    _, data, renderers = report
    assert [r.scene.name for r in renderers] == ["alpha", "b&<c>"]  # not the skipped one
    for r in renderers:
        assert len(r.renders) == F.RENDERS_PER_SCENE == len(set(r.renders))
        assert not r.open


def _img_srcs(html):
    return re.findall(r'<img[^>]*\ssrc="([^"]+)"', html)


@pytest.mark.parametrize("page", ["index.html", "scenes/alpha.html", "scenes/b_c.html"])
def test_every_image_link_is_relative_and_exists(report, page):
    out, _, _ = report
    html = (out / page).read_text(encoding="utf-8")
    srcs = _img_srcs(html)
    assert srcs
    for src in srcs:
        assert not re.match(r"^(/|[a-z]+:)", src), src  # relative, no scheme: opens offline
        assert ((out / page).parent / src).resolve().is_file(), src
    assert "http://" not in html and "https://" not in html


def test_scene_page_images(report):
    out, _, _ = report
    html = (out / "scenes" / "alpha.html").read_text(encoding="utf-8")
    srcs = _img_srcs(html)
    # per scored technique: GL, reference, error map, SSIM map (+ 2 colour bars per effect),
    # and a ꟻLIP map for each technique of the display-space effects (3 + 9 + 9)
    assert len([s for s in srcs if "colorbar" not in s]) == 4 * F.PAIRS_PER_SCENE + 2 * F.RENDERS_PER_SCENE + 1
    assert len([s for s in srcs if "/flip_" in s]) == 21
    assert not any("/flip_shadows" in s or "/flip_ao" in s for s in srcs)
    with Image.open((out / "scenes" / next(s for s in srcs if "colorbar" not in s)).resolve()) as im:
        assert im.size == (SIZE, SIZE)
    for kind in ("gl_visibility_", "ref_visibility", "err_shadows_pcss", "ssim_shadows_pcss", "flip_direct_hard", "flip_full_default", "colorbar_magma"):
        assert any(kind in s for s in srcs), kind


def test_names_and_warnings_are_escaped(report):
    out, _, _ = report
    for page in ("index.html", "scenes/alpha.html", "scenes/b_c.html"):
        html = (out / page).read_text(encoding="utf-8")
        # the only script is the compare viewer's own file (scene pages); none from a scene name or warning
        scripts = re.findall(r"<script[^>]*>", html)
        assert scripts == (['<script src="../assets/viewer.js">'] if page.startswith("scenes/") else []), page
        assert "<c>" not in html
    index = (out / "index.html").read_text(encoding="utf-8")
    assert "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;" in index
    assert "b&amp;&lt;c&gt;" in index
    assert "shadow map resolution clamped" in index  # GL warnings shown too


def test_best_technique_marked(report):
    out, data, _ = report
    sc = data.scenes[0]
    shadows = next(s for s in sc.effects if s.effect.name == "shadows")
    # the fake's raytraced is the truth plus its rays' noise: within the reference's
    # noise of pcss_contact, a tie (≈) between the two, not a win for either
    assert [r.technique for r in shadows.rows if r.best or r.tie] == ["pcss_contact", "raytraced"]
    assert not any(r.best for r in shadows.rows)
    ao = next(s for s in sc.effects if s.effect.name == "ao")
    assert [r.technique for r in ao.rows if r.best] == ["gtao"]
    shading = next(s for s in sc.effects if s.effect.name == "shading")
    # ggx leads; within the reference's noise of blinn_phong it is a tie (≈), not a win.
    ggx = next(r for r in shading.rows if r.technique == "ggx")
    assert ggx.score.ssim == max(r.score.ssim for r in shading.rows if r.score is not None)
    assert [r.technique for r in shading.rows if r.best or r.tie] in (["ggx"], ["blinn_phong", "ggx"], ["default", "blinn_phong", "ggx"])
    assert (ggx.best or ggx.tie) and not (ggx.best and ggx.tie)
    page = (out / "scenes" / "alpha.html").read_text(encoding="utf-8")
    assert re.search(r'<tr class="best"><td><span class="star">★</span> gtao', page)


def test_flip_in_json_tables_and_pages(report):
    out, data, _ = report
    d = json.loads((out / "report.json").read_text(encoding="utf-8"))
    for sc in d["scores"]:
        if sc["effect"] in ("shading", "direct", "full"):
            assert isinstance(sc["flip"], float) and 0.0 <= sc["flip"] <= 1.0, sc
        else:
            assert sc["flip"] is None, sc
    # the fakes' techniques get better in a known order; ꟻLIP agrees for direct (hard > pcss)
    flip = {(s["scene"], s["effect"], s["technique"]): s["flip"] for s in d["scores"]}
    assert flip[("alpha", "direct", "hard")] > flip[("alpha", "direct", "pcss")]
    # "default" is the pcss render: scored once, the same numbers under both names
    assert flip[("alpha", "direct", "default")] == flip[("alpha", "direct", "pcss")]
    index = (out / "index.html").read_text(encoding="utf-8")
    assert f'ꟻLIP {flip[("alpha", "direct", "hard")]:.4f}' in index
    page = (out / "scenes" / "alpha.html").read_text(encoding="utf-8")
    assert f'<td class="flip">{flip[("alpha", "full", "hard")]:.4f}</td>' in page
    assert '<td class="flip">–</td>' in page  # shadows / ao rows
    assert "ꟻLIP map" in page
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert f'ꟻLIP {flip[("alpha", "shading", "ggx")]:.4f}' in md


def test_report_json(report):
    out, data, _ = report
    d = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert d["format"] == "rtcompare-report/1"
    assert len(d["scores"]) == 2 * F.PAIRS_PER_SCENE
    s = next(x for x in d["scores"] if x["scene"] == "alpha" and x["effect"] == "shadows" and x["technique"] == "pcss")
    assert set(s) >= {"ssim", "psnr", "floor_ssim", "floor_psnr", "settings_digest", "gl_timings_ms", "reference_cost"}
    assert s["floor_psnr"] == 48.0 and s["gl_timings_ms"]["total"] == pytest.approx(5.2)
    assert s["ssim"] == pytest.approx(next(x.ssim for x in data.scores if x.key == "alpha/shadows/pcss"))
    ghost = next(x for x in d["scenes"] if x["name"] == "ghost")
    assert "missing" in ghost["skipped"]
    alpha = next(x for x in d["scenes"] if x["name"] == "alpha")
    assert len(alpha["renders"]) == F.RENDERS_PER_SCENE and alpha["references"][0]["cost"]["spp"] == 256
    assert any(EVIL in w for w in alpha["warnings"])


def test_summary_markdown(report):
    out, _, _ = report
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert "## shadows" in md and "| scene | none | hard | pcf | pcss | pcss_contact | raytraced | reference floor | SSIM ceiling |" in md
    row = next(line for line in md.splitlines() if line.startswith("| alpha |") and "**" in line and line.count("|") == 8)
    assert row.split("|")[5].strip().startswith("**")  # pcss column bold
    assert "ghost" in md and "## Skipped (1): this report is partial" in md
    assert "rtcompare references build ghost" in md


def test_stale_reference_skips_its_pairs_and_renders_only_what_is_left(tmp_path):
    scenes = {"alpha": F.make_scene("alpha"), "beta": F.make_scene("beta")}
    store = F.FakeStore((SIZE, SIZE), statuses={("beta", "ao"): "stale"})
    F.FakeRenderer.instances.clear()
    data = build_report(["alpha", "beta"], tmp_path / "r", store=store, load_scene=_loader(scenes), renderer_factory=F.FakeRenderer, progress=False)
    assert [(sk.scene, sk.effect, sk.technique, sk.status) for sk in data.skipped] == [("beta", "ao", t, "stale") for t in ("none", "ssao", "ssao_blur", "gtao")]
    assert {sk.command for sk in data.skipped} == {"rtcompare references build beta --aov ao"}
    assert all("references/beta/ao.exr: reference is stale" in sk.reason and "rebuild" not in sk.reason for sk in data.skipped)
    assert len([s for s in data.scores if s.scene == "alpha"]) == F.PAIRS_PER_SCENE
    assert len([s for s in data.scores if s.scene == "beta"]) == F.PAIRS_PER_SCENE - 4
    alpha, beta = F.FakeRenderer.instances
    assert len(alpha.renders) == F.RENDERS_PER_SCENE
    assert len(beta.renders) == F.RENDERS_PER_SCENE - 3  # the ao/none, ao/ssao and ao/gtao renders serve nothing else: not rendered
    assert (tmp_path / "r" / "scenes" / "beta.html").is_file()
    assert not (tmp_path / "r" / "img" / "beta" / "ref_ao.png").exists()
    assert (tmp_path / "r" / "img" / "alpha" / "ref_ao.png").is_file()


@pytest.fixture
def fake_parts(monkeypatch):
    store = F.FakeStore((SIZE, SIZE), statuses={("stale_one", "visibility"): "stale"})
    monkeypatch.setattr(scoring, "default_store", lambda: store)
    monkeypatch.setattr(scoring, "default_renderer_factory", lambda: F.FakeRenderer)
    scenes = {n: F.make_scene(n) for n in ("alpha", "stale_one")}
    monkeypatch.setattr(scoring, "default_scene_loader", lambda: _loader(scenes))
    return store


def test_report_cli(fake_parts, tmp_path, capsys):
    out = tmp_path / "cli-report"
    assert cli.main(["report", "alpha", "--out", str(out), "--no-progress"]) == 0
    assert (out / "index.html").is_file()
    assert "wrote" in capsys.readouterr().out
    assert cli.main(["report", "nope", "--out", str(out), "--no-progress"]) == 2
    assert "nope: not a built-in scene" in capsys.readouterr().err


def test_score_cli_table_and_json(fake_parts, capsys):
    assert cli.main(["score", "alpha", "--effect", "shadows"]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[1].split()[:4] == ["effect", "technique", "SSIM", "PSNR"]
    assert [ln.split()[1] for ln in lines[2:]] == ["none", "hard", "pcf", "pcss", "pcss_contact", "raytraced"]
    assert "48.00" in lines[2]  # the noise floor beside the score
    assert cli.main(["score", "alpha", "--technique", "ssao", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [(s["effect"], s["technique"]) for s in d["scores"]] == [("ao", "ssao")]
    assert d["scores"][0]["flip"] is None  # linear-space effect


def test_score_cli_shows_flip_for_display_effects(fake_parts, capsys):
    assert cli.main(["score", "alpha", "--effect", "direct", "--technique", "hard", "--json"]) == 0
    flip = json.loads(capsys.readouterr().out)["scores"][0]["flip"]
    assert 0.0 < flip < 1.0
    assert cli.main(["score", "alpha", "--effect", "direct", "--technique", "hard"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:6] == ["effect", "technique", "SSIM", "PSNR", "dB", "FLIP"]
    assert lines[2].split()[4] == f"{flip:.4f}"
    assert cli.main(["score", "alpha", "--effect", "shadows", "--technique", "hard"]) == 0
    assert capsys.readouterr().out.splitlines()[2].split()[4] == "–"


def test_score_cli_errors_are_one_line(fake_parts, capsys):
    assert cli.main(["score", "nope", "--effect", "shadows"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("rtcompare: error: ") and "nope: not a built-in scene" in err
    assert cli.main(["score", "alpha", "--effect", "ao", "--technique", "pcss"]) == 2
    assert "no technique 'pcss'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main(["score", "alpha", "--effect", "bogus"])
    assert e.value.code == 2


def test_score_cli_stale_reference_is_skipped_not_fatal(fake_parts, capsys):
    F.FakeRenderer.instances.clear()
    assert cli.main(["score", "stale_one", "--effect", "shadows"]) == 1
    cap = capsys.readouterr()
    rows = cap.out.splitlines()[2:]
    assert [r.split()[:3] for r in rows] == [["shadows", t, "skipped"] for t in ("none", "hard", "pcf", "pcss", "pcss_contact", "raytraced")]
    err = cap.err.strip().splitlines()
    assert len(err) == 2  # one line for the five pairs sharing the stale reference, then the count
    assert err[0].startswith("rtcompare: skipped stale_one shadows/none, shadows/hard, shadows/pcf, shadows/pcss, shadows/pcss_contact, shadows/raytraced: ")
    assert err[0].endswith("; rebuild it with: rtcompare references build stale_one --aov visibility")
    assert err[1].startswith("rtcompare: 6 (scene, effect, technique) skipped, 0 scored")
    assert F.FakeRenderer.instances == []  # nothing left to score: no GL context made
    # the other effects of the same scene are scored; only the stale one is skipped
    assert cli.main(["score", "stale_one", "--json"]) == 1
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert len(d["scores"]) == F.PAIRS_PER_SCENE - 6 and {s["effect"] for s in d["scores"]} == {"shading", "direct", "ao", "full"}
    assert [(x["effect"], x["technique"], x["status"]) for x in d["skipped"]] == [("shadows", t, "stale") for t in ("none", "hard", "pcf", "pcss", "pcss_contact", "raytraced")]
    assert all(x["command"] == "rtcompare references build stale_one --aov visibility" for x in d["skipped"])
    assert f"rtcompare: 6 (scene, effect, technique) skipped, {F.PAIRS_PER_SCENE - 6} scored" in cap.err


def test_rerun_removes_pictures_of_the_previous_report(tmp_path):
    out = tmp_path / "r"
    scenes = {"alpha": F.make_scene("alpha"), "beta": F.make_scene("beta")}
    kw = dict(store=F.FakeStore((SIZE, SIZE)), load_scene=_loader(scenes), renderer_factory=F.FakeRenderer, progress=False)
    build_report(["alpha", "beta"], out, **kw)
    assert (out / "scenes" / "beta.html").is_file() and (out / "img" / "beta").is_dir()
    (out / "notes.txt").write_text("mine")  # not something the report writes: kept
    build_report(["alpha"], out, **kw)
    assert not (out / "scenes" / "beta.html").exists() and not (out / "img" / "beta").exists()
    assert (out / "notes.txt").read_text() == "mine"
    html = (out / "scenes" / "alpha.html").read_text(encoding="utf-8")
    linked = {(out / "scenes" / s).resolve() for s in _img_srcs(html)}
    linked |= {(out / s).resolve() for s in _img_srcs((out / "index.html").read_text(encoding="utf-8"))}  # the thumbnails
    on_disk = {p.resolve() for p in (out / "img" / "alpha").glob("*.png")}
    assert on_disk <= linked
    # the compare viewer's data scripts: every one on disk is named by the page, every one named is there
    named = {(out / "scenes" / ".." / s).resolve() for s in re.findall(r'data-(?:gl|ref|ssim)="([^"]+)"', html)}
    assert {p.resolve() for p in (out / "img" / "alpha").glob("*.js")} == named
