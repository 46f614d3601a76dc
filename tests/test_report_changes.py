"""What changed since the last report: baseline Δ, the changes list, --fail-on-regression, history.jsonl."""

import json
import re

import numpy as np
import pytest

import scoring_fakes as F
from rtcompare import cli, scoring
from rtcompare.report import changes as ch
from rtcompare.scoring import Score

SIZE = 32
SCENES = ("alpha", "beta")


class WorseGTAO(F.FakeRenderer):
    """The fake renderer with GTAO made deliberately worse on one scene (alpha) only."""

    def render(self, settings, width, height):
        res = super().render(settings, width, height)
        if settings.ao.technique == "gtao" and self.scene.name == "alpha":
            rng = np.random.default_rng(7)
            res.aovs["ao"] = np.clip(res.aovs["ao"] + 0.2 * rng.standard_normal(res.aovs["ao"].shape), 0, 1).astype(np.float32)
        return res


@pytest.fixture
def fakes(monkeypatch):
    scenes = {n: F.make_scene(n) for n in SCENES}
    monkeypatch.setattr(scoring, "default_store", lambda: F.FakeStore((SIZE, SIZE)))
    monkeypatch.setattr(scoring, "default_scene_loader", lambda: scenes.__getitem__)
    monkeypatch.setattr(scoring, "default_renderer_factory", lambda: F.FakeRenderer)
    F.FakeRenderer.instances.clear()
    return monkeypatch


def _report(out, capsys, *extra):
    code = cli.main(["report", *SCENES, "--out", str(out), "--no-progress", *extra])
    return code, capsys.readouterr()


def test_a_worse_technique_is_the_one_change_listed(fakes, tmp_path, capsys):
    latest = tmp_path / "reports" / "latest"
    code, cap = _report(latest, capsys)
    assert code == 0, cap.err
    first = json.loads((latest / "report.json").read_text(encoding="utf-8"))
    assert "baseline" not in first
    assert 'id="changes"' not in (latest / "index.html").read_text(encoding="utf-8")
    (tmp_path / "first.json").write_text(json.dumps(first), encoding="utf-8")

    # second run: GTAO worse on alpha; the baseline is the report it replaces (reports/latest/report.json)
    fakes.setattr(scoring, "default_renderer_factory", lambda: WorseGTAO)
    code, cap = _report(latest, capsys, "--fail-on-regression", "0.01")
    assert code == 1
    doc = json.loads((latest / "report.json").read_text(encoding="utf-8"))
    base = doc["baseline"]
    assert base["path"] == str(latest / "report.json")
    assert [(c["scene"], c["effect"], c["technique"], c["verdict"]) for c in base["changes"]] == [("alpha", "ao", "gtao", "down")]
    old = next(s["ssim"] for s in first["scores"] if (s["scene"], s["effect"], s["technique"]) == ("alpha", "ao", "gtao"))
    new = next(s["ssim"] for s in doc["scores"] if (s["scene"], s["effect"], s["technique"]) == ("alpha", "ao", "gtao"))
    assert new < old - 0.01 and base["changes"][0]["d_ssim"] == pytest.approx(new - old)
    assert base["added"] == [] and base["removed"] == []
    # CI: exit 1 naming the cell, and only it
    assert [ln for ln in cap.err.splitlines() if ln.startswith("regression:")] == [
        f"regression: alpha/ao/gtao: SSIM {old:.4f} -> {new:.4f} (dropped {old - new:.4f} > 0.01)"]
    assert "changes since" in cap.out and "alpha/ao/gtao" in cap.out
    # the page: one item in the changes list, red; that cell's Δ red, every other Δ "same"
    index = (latest / "index.html").read_text(encoding="utf-8")
    box = index[index.index('id="changes"'):index.index("</div>", index.index('id="changes"'))]
    assert re.findall(r'<li class="(\w+)">', box) == ["down"]
    assert "alpha</a> / ao / gtao" in box
    deltas = re.findall(r'<span class="delta (\w+)"', index[index.index("</div>", index.index('id="changes"')):])
    assert deltas.count("down") == 1 and set(deltas) == {"down", "same"} and len(deltas) == len(doc["scores"])
    md = (latest / "summary.md").read_text(encoding="utf-8")
    top = md[: md.index("\n## shading")]
    ceilings = [next(s["ceiling_ssim"] for s in d["scores"] if (s["scene"], s["effect"], s["technique"]) == ("alpha", "ao", "gtao")) for d in (first, doc)]
    noise = max(1 - c for c in ceilings)  # the rule: the larger 1 − SSIM ceiling of the two reports
    assert base["changes"][0]["noise"] == pytest.approx(noise) and 0 < noise < 0.01
    assert [ln for ln in top.splitlines() if ln.startswith("- ")] == [f"- ▼ alpha/ao/gtao: SSIM {old:.4f} → {new:.4f} ({new - old:+.4f}; noise ±{noise:.4f})"]
    # history: one line per run, the index plots it
    hist = [json.loads(ln) for ln in (tmp_path / "reports" / "history.jsonl").read_text(encoding="utf-8").splitlines()]
    assert len(hist) == 2
    assert hist[0]["best"]["ao"]["alpha"][0] == "gtao" and hist[1]["best"]["ao"]["alpha"][0] != "gtao"
    assert index.count('<svg class="history"') == 5

    # an explicit --baseline (the first run), one scene: the same one change; beta is "no longer scored"
    # (not a change), and nothing dropped by more than 0.9
    code = cli.main(["report", "alpha", "--out", str(tmp_path / "other"), "--no-progress", "--baseline", str(tmp_path / "first.json"),
                     "--history", str(tmp_path / "h.jsonl"), "--fail-on-regression", "0.9"])
    assert code == 0, capsys.readouterr().err
    other = json.loads((tmp_path / "other" / "report.json").read_text(encoding="utf-8"))["baseline"]
    assert [(c["scene"], c["technique"]) for c in other["changes"]] == [("alpha", "gtao")]
    assert other["removed"] and all(k.startswith("beta/") for k in other["removed"])
    assert len((tmp_path / "h.jsonl").read_text(encoding="utf-8").splitlines()) == 1


def _score(scene, tech, ssim, ceiling=0.999, floor=0.99):
    return Score(scene, "shadows", tech, ssim, 30.0, floor_ssim=floor, ceiling_ssim=ceiling)


def test_default_history_and_baseline_stay_inside_reports_or_the_folder(tmp_path):
    latest = tmp_path / "reports" / "latest"
    assert ch.default_history(latest) == tmp_path / "reports" / "history.jsonl"
    assert ch.default_history(tmp_path / "x") == tmp_path / "x" / "history.jsonl"  # never tmp_path/history.jsonl
    older = tmp_path / "reports" / "2026-12-14" / "report.json"
    older.parent.mkdir(parents=True)
    older.write_text("{}", encoding="utf-8")
    assert ch.default_baseline(latest) == older
    (tmp_path / "y").mkdir()
    (tmp_path / "y" / "report.json").write_text("{}", encoding="utf-8")
    assert ch.default_baseline(tmp_path / "x") is None  # a sibling outside reports/ is not a baseline
    assert ch.default_baseline(tmp_path / "y") == tmp_path / "y" / "report.json"


def test_within_noise_rule_uses_the_references_ceiling_then_floor():
    base = ch.Baseline("b.json", "then", "", {
        ("s", "shadows", "a"): ch.BaselineCell(0.95, 0.999, 0.99),
        ("s", "shadows", "b"): ch.BaselineCell(0.95, 0.999, 0.99),
        ("s", "shadows", "c"): ch.BaselineCell(0.95, None, 0.99),
        ("s", "shadows", "d"): ch.BaselineCell(0.95, 0.999, 0.99),
        ("s", "shadows", "gone"): ch.BaselineCell(0.5, None, None),
    })
    cs = ch.compare_to_baseline([
        _score("s", "a", 0.9505),  # |Δ| 5e-4 < 1 − 0.999: noise
        _score("s", "b", 0.948),  # 2e-3: down
        _score("s", "c", 0.945, ceiling=None),  # no ceiling on either side: 1 − floor = 0.01 band: noise
        _score("s", "d", 0.95),  # same
        _score("s", "new", 0.9),
    ], base)
    assert {k[2]: d.verdict for k, d in cs.deltas.items()} == {"a": "noise", "b": "down", "c": "noise", "d": "same"}
    assert [d.technique for d in cs.changes] == ["b"]
    assert cs.added == [("s", "shadows", "new")] and cs.removed == [("s", "shadows", "gone")]
    # --fail-on-regression's DELTA is the caller's tolerance: a drop within noise still counts, worst first
    assert [d.technique for d in cs.regressions(0.001)] == ["c", "b"]
    assert [d.technique for d in cs.regressions(0.003)] == ["c"]
    assert cs.regressions(0.01) == []
    assert ch.noise_band(None, None) == 0.0


@pytest.mark.parametrize("value", ["abc", "-0.1", "nan", "inf"])
def test_bad_fail_on_regression_is_one_line_exit_2(value, fakes, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["report", "alpha", "--out", str(tmp_path / "r"), "--fail-on-regression", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--fail-on-regression" in err and "Traceback" not in err
    assert F.FakeRenderer.instances == []


@pytest.mark.parametrize("content, why", [(None, "no such file"), ("{not json", "not a readable report.json"), ('{"format": "x"}', "not an rtcompare report.json")])
def test_bad_baseline_is_one_line_exit_2_before_rendering(content, why, fakes, tmp_path, capsys):
    path = tmp_path / "old.json"
    if content is not None:
        path.write_text(content, encoding="utf-8")
    code = cli.main(["report", "alpha", "--out", str(tmp_path / "r"), "--baseline", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert err == f"rtcompare: error: --baseline {path}: {why}" + err.split(why, 1)[1] and len(err.strip().splitlines()) == 1
    assert F.FakeRenderer.instances == []


def test_history_is_capped_and_skips_torn_lines(tmp_path):
    path = tmp_path / "history.jsonl"
    for i in range(ch.HISTORY_CAP + 5):
        ch.append_history(path, {"created": f"run {i}", "profile": "p", "best": {"ao": {"s": ["gtao", 0.9 + i / 1000]}}})
    with path.open("a", encoding="utf-8") as f:
        f.write('{"created": "torn", "be')
    runs = ch.read_history(path)
    assert len(runs) == ch.HISTORY_CAP and runs[-1]["created"] == f"run {ch.HISTORY_CAP + 4}" and runs[0]["created"] == "run 5"
    svg = ch.history_svg("ao", runs)
    assert svg.startswith('<svg class="history"') and svg.count("<circle") == ch.HISTORY_CAP
    assert ch.history_svg("shadows", runs) == "" and ch.history_svg("ao", runs[:1]) == ""
