"""``rtcompare report --compare-profile``: the "tuned vs defaults" section, on the synthetic renderer and store."""

import json

import scoring_fakes as F
from rtcompare import cli
from rtcompare.report import SceneSpec, build_report
from rtcompare.settings import RenderSettings

SIZE = 32


def test_compare_section_rescores_only_what_the_profile_changes(tmp_path):
    scenes = {"alpha": F.make_scene("alpha"), "beta": F.make_scene("beta")}
    store = F.FakeStore((SIZE, SIZE))
    other = RenderSettings().replace(**{"shadows.technique": "hard"})  # worse than the default pcss in the fakes
    F.FakeRenderer.instances.clear()
    out = tmp_path / "r"
    data = build_report([SceneSpec("alpha"), SceneSpec("beta")], out, store=store, load_scene=scenes.__getitem__,
                        renderer_factory=F.FakeRenderer, progress=False, compare_profile=other, compare_source="hard.toml")
    # one extra renderer per scene, rendering only the settings that differ: the "default" rows (and
    # ssao_blur / blinn_phong, the same settings), ao none / ssao / gtao and shading ggx (now with
    # hard shadows); no shadow technique
    extra = F.FakeRenderer.instances[2:]
    assert [r.scene.name for r in extra] == ["alpha", "beta"] and all(len(r.renders) == 5 for r in extra)
    doc = json.loads((out / "report.json").read_text())["compare_profile"]
    assert doc["source"] == "hard.toml" and doc["digest"] == other.digest()
    rows = {(r["scene"], r["effect"], r["technique"]): r for r in doc["rows"]}
    assert len(rows) == len(data.scores)
    for scene in scenes:
        for eff in ("direct", "full"):
            r = rows[(scene, eff, "default")]
            assert r["rendered"] and r["verdict"] == "worse" and r["d_ssim"] < 0
            hard = rows[(scene, eff, "hard")]
            assert r["compare_ssim"] == hard["ssim"]  # the default rows now render hard shadows
        assert not rows[(scene, "shadows", "pcss")]["rendered"] and rows[(scene, "shadows", "pcss")]["d_ssim"] == 0
        assert rows[(scene, "ao", "ssao")]["rendered"] and rows[(scene, "ao", "ssao")]["verdict"] == "same"
    # direct and full of default, blinn_phong (the default render) and ggx: 2 scenes x 2 x 3
    worse = [k for k, r in rows.items() if r["verdict"] == "worse"]
    assert sorted({(e, t) for _, e, t in worse}) == [(e, t) for e in ("direct", "full") for t in ("blinn_phong", "default", "ggx")]
    assert doc["worse"] == 12 and doc["better"] == 0 and doc["same"] == len(rows) - 12
    html = (out / "index.html").read_text()
    assert 'id="compare"' in html and "Tuned vs defaults" in html and "hard.toml" in html and 'class="worse"' in html
    assert "## Tuned vs defaults: hard.toml against defaults" in (out / "summary.md").read_text()


def test_without_compare_profile_there_is_no_section(tmp_path):
    scenes = {"alpha": F.make_scene("alpha")}
    build_report([SceneSpec("alpha")], tmp_path / "r", store=F.FakeStore((SIZE, SIZE)), load_scene=scenes.__getitem__,
                 renderer_factory=F.FakeRenderer, progress=False)
    assert 'id="compare"' not in (tmp_path / "r" / "index.html").read_text()
    assert "compare_profile" not in json.loads((tmp_path / "r" / "report.json").read_text())


def test_a_missing_compare_profile_is_one_line(tmp_path, capsys):
    assert cli.main(["report", "box_on_plane", "--out", str(tmp_path / "r"), "--compare-profile", str(tmp_path / "nope.toml"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.toml" in err[0] and "no such settings file" in err[0]
