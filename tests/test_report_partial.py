"""Partial results: ``rtcompare report`` / ``rtcompare score`` skip what cannot be scored, say why, exit 1.

The report tests run on a temporary copy of the committed references of two
built-in scenes, read through the real ``ReferenceStore`` (``--references``),
with the real scene loader; only the GL renderer is the synthetic one of
``scoring_fakes`` (its images are analytic, so a run takes seconds). In the
copy one AOV is made stale (its manifest key edited), one EXR is truncated (and
its checksum updated, so that only reading it fails) and one checksum is
changed. The folder's name holds markup, which every page must escape.
"""

import hashlib
import re
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import scoring_fakes as F
from rtcompare import cli, scoring
from rtcompare.errors import ReferenceStoreError
from rtcompare.report import build_report
from rtcompare.scene import Camera, Material, Scene, shapes
from rtcompare.scoring import EMPTY_MASK, EMPTY_MASK_REASON, Skipped, check_reference

REPO = Path(__file__).resolve().parents[1]
SCENES = ("box_on_plane", "crevices")
AO_TECHS = ("none", "ssao", "ssao_blur", "gtao")
SHADOW_TECHS = ("default", "none", "hard", "pcf", "pcss", "pcss_contact", "raytraced")
MODELS = ("blinn_phong", "ggx")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _copy_store(dst: Path) -> Path:
    dst.mkdir(parents=True)
    for name in SCENES:
        shutil.copytree(REPO / "references" / name, dst / name)
    return dst


def _edit_manifest(root: Path, scene: str, edit) -> None:
    path = root / scene / "manifest.json"
    man = json.loads(path.read_text(encoding="utf-8"))
    edit(man)
    path.write_text(json.dumps(man, indent=1) + "\n", encoding="utf-8")


@pytest.fixture(scope="module")
def clean_store(tmp_path_factory):
    from rtcompare.reference.store import ReferenceStore
    from rtcompare.scene import load_scene

    root = _copy_store(tmp_path_factory.mktemp("refs") / "refs <&'>")
    store = ReferenceStore(root)
    for name in SCENES:  # the test is about partial reports: the copy must start out whole
        status, reason = store.check(load_scene(name), None, None)
        assert status == "ok", f"committed references of {name} read {status} here ({reason}); the partial-report test needs them ok"
    return root


@pytest.fixture
def fake_gl(monkeypatch):
    monkeypatch.setattr(scoring, "default_renderer_factory", lambda: F.FakeRenderer)
    F.FakeRenderer.instances.clear()


@pytest.fixture
def broken_store(clean_store, tmp_path):
    root = _copy_store(tmp_path / "refs <&'>")

    def stale_shading(man):
        man["aovs"]["shading"]["key"]["scene_hash"] = "0" * 64

    _edit_manifest(root, "box_on_plane", stale_shading)
    direct = root / "crevices" / "direct.exr"
    direct.write_bytes(direct.read_bytes()[: direct.stat().st_size // 3])
    digest = _sha(direct)

    def corrupt_files(man):
        man["aovs"]["direct"]["files"]["direct.exr"] = digest  # the checksum passes: reading the file fails
        man["aovs"]["ao"]["files"]["ao.exr"] = "f" * 64  # the file is fine: its checksum is not

    _edit_manifest(root, "crevices", corrupt_files)
    return root


def _run_report(root: Path, out: Path, capsys, *extra):
    code = cli.main(["report", *SCENES, *extra, "--references", str(root), "--out", str(out), "--no-progress"])
    cap = capsys.readouterr()
    return code, cap


def test_clean_report_exits_0_with_gl_and_reference_backend(clean_store, fake_gl, tmp_path, capsys):
    code, cap = _run_report(clean_store, tmp_path / "r", capsys)
    assert code == 0, cap.err
    d = json.loads((tmp_path / "r" / "report.json").read_text(encoding="utf-8"))
    assert d["skipped"] == [] and d["partial"] is False
    assert len(d["scores"]) == 2 * F.PAIRS_PER_SCENE
    assert d["gl"] == F.FakeRenderer.gl_info
    manifests = [json.loads((clean_store / n / "manifest.json").read_text(encoding="utf-8")) for n in SCENES]
    want = {(m["variant"], m["mitsuba_version"]) for m in manifests}
    assert {(b["variant"], b["mitsuba_version"]) for b in d["reference_backend"]} == want
    index = (tmp_path / "r" / "index.html").read_text(encoding="utf-8")
    assert "fakepipe &lt;analytic&gt; · 4.5 (Core Profile) Fake 1.0 · Fake &amp; Sons" in index
    assert "<analytic>" not in index
    assert all(f"Mitsuba {v} ({var})" in index for var, v in want)
    assert 'id="skipped"' not in index
    assert "skipped" not in cap.err


def test_partial_report(broken_store, fake_gl, tmp_path, capsys):
    out = tmp_path / "r"
    code, cap = _run_report(broken_store, out, capsys)
    assert code == 1
    d = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert d["partial"] is True
    got = [(x["scene"], x["effect"], x["technique"], x["status"]) for x in d["skipped"]]
    assert got == (
        [("box_on_plane", "shading", t, "stale") for t in ("default",) + MODELS]
        + [("crevices", "direct", t, "corrupt") for t in SHADOW_TECHS + MODELS]
        + [("crevices", "ao", t, got[10 + i][3]) for i, t in enumerate(AO_TECHS)]
    )
    root = str(broken_store)
    quoted = "'" + root.replace("'", "'\"'\"'") + "'"  # shlex.quote of a path with a quote in it
    by = {(x["scene"], x["effect"], x["technique"]): x for x in d["skipped"]}
    sh = by[("box_on_plane", "shading", "default")]
    assert sh["reason"].startswith(f"{root}/box_on_plane/shading.exr") and "stale" in sh["reason"]
    assert sh["command"] == f"rtcompare references build box_on_plane --aov shading --root {quoted}"
    dr = by[("crevices", "direct", "pcss")]
    assert "direct.exr" in dr["reason"]
    assert dr["command"] == f"rtcompare references build crevices --aov direct --force --root {quoted}"
    ao = by[("crevices", "ao", "ssao")]
    assert ao["status"] in ("stale", "corrupt")  # a checksum mismatch: "corrupt" once the store says so
    assert "ao.exr" in ao["reason"]
    force = " --force" if ao["status"] == "corrupt" else ""
    assert ao["command"] == f"rtcompare references build crevices --aov ao{force} --root {quoted}"
    assert all("rebuild" not in x["reason"] for x in d["skipped"])  # the command is its own field

    # everything else was scored, and only the renders something still needed were made
    scored = {(s["scene"], s["effect"], s["technique"]) for s in d["scores"]}
    assert len(scored) == 2 * F.PAIRS_PER_SCENE - 16 and not scored & set(by)
    assert [len(r.renders) for r in F.FakeRenderer.instances] == [F.RENDERS_PER_SCENE, F.RENDERS_PER_SCENE - 3]
    for name in SCENES:
        assert (out / "scenes" / f"{name}.html").is_file()
    assert not (out / "img" / "crevices" / "ref_direct.png").exists()
    assert (out / "img" / "crevices" / "ref_visibility.png").is_file()

    # the page lists each item with its reason and command, escaped
    index = (out / "index.html").read_text(encoding="utf-8")
    esc = root.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace("'", "&#39;")
    assert "<&'>" not in index and f"{esc}/box_on_plane/shading.exr" in index
    assert "Skipped (16)" in index
    assert index.count('<td class="skip"') == 16  # the summary cells say skipped
    # Commands are split into <span> words (so a line breaks between words only).
    text = re.sub(r"</?span>", "", index)
    assert "rtcompare references build crevices --aov direct --force" in text
    page = (out / "scenes" / "crevices.html").read_text(encoding="utf-8")
    assert page.count('<tr class="skip">') == 13 and "<&'>" not in page

    # stderr: one line per (scene, reason), then the count
    err = [ln for ln in cap.err.splitlines() if ln.startswith("rtcompare: ")]
    assert len(err) == 4, cap.err
    assert err[0].startswith("rtcompare: skipped box_on_plane shading/default, shading/blinn_phong, shading/ggx: ") and err[0].endswith(sh["command"])
    assert err[1].startswith("rtcompare: skipped crevices direct/default, direct/none, direct/hard, direct/pcf, direct/pcss, direct/pcss_contact, direct/raytraced, direct/blinn_phong, direct/ggx: ")
    assert err[3] == f"rtcompare: 16 (scene, effect, technique) skipped, {2 * F.PAIRS_PER_SCENE - 16} scored: the report is partial (exit status 1)"
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert "## Skipped (16): this report is partial" in md


def test_scene_file_that_does_not_load_is_skipped_others_kept(clean_store, fake_gl, tmp_path, capsys):
    broken = tmp_path / "broken.usda"
    broken.write_text("#usda 1.0\n(\n  this is not usd\n", encoding="utf-8")
    out = tmp_path / "r"
    code = cli.main(["report", "box_on_plane", str(broken), "--references", str(clean_store), "--out", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert code == 1
    d = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert [(x["scene"], x["effect"], x["technique"], x["status"], x["command"]) for x in d["skipped"]] == [("broken", None, None, "scene_error", "")]
    assert str(broken) in d["skipped"][0]["reason"]
    assert len(d["scores"]) == F.PAIRS_PER_SCENE and {s["scene"] for s in d["scores"]} == {"box_on_plane"}
    assert "rtcompare: skipped broken all effects: " in cap.err
    assert f"0 (scene, effect, technique) skipped, 1 whole scene(s) skipped, {F.PAIRS_PER_SCENE} scored" in cap.err
    # a name that is neither a built-in scene nor a file is bad input: exit 2, nothing written
    code = cli.main(["report", "box_on_plane", "no_such_scene", "--references", str(clean_store), "--out", str(tmp_path / "r2"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "no_such_scene" in err
    assert not (tmp_path / "r2").exists()


# --------------------------------------------------------------------------- a stage with no light


def _dark_scene(name: str = "dark") -> Scene:
    mesh = shapes.make_mesh("/plane", shapes.tessellate_plane(2, 2, "Y"))
    cam = Camera("/cam", shapes.look_at((0, 2, 3), (0, 0, 0)), 40.0, 40.0)
    return Scene(name=name, meshes=(mesh,), materials=(Material("/m"),), lights=(), camera=cam)


class DarkStore(F.FakeStore):
    """A stage with no light: nothing is lit, so the ``shadows`` mask (geometry ∧ lit) is empty."""

    def load(self, scene_name, aov):
        ref = super().load(scene_name, aov)
        ref.lit = np.zeros_like(ref.lit)
        return ref


def test_score_on_a_stage_with_no_light_skips_the_empty_effects(monkeypatch, capsys):
    monkeypatch.setattr(scoring, "default_store", lambda: DarkStore((40, 40)))
    monkeypatch.setattr(scoring, "default_renderer_factory", lambda: F.FakeRenderer)
    monkeypatch.setattr(scoring, "default_scene_loader", lambda: (lambda name: _dark_scene(name)))
    assert cli.main(["score", "dark", "--json"]) == 1
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert [(x["effect"], x["technique"], x["status"], x["reason"], x["command"]) for x in d["skipped"]] == [
        ("shadows", t, EMPTY_MASK, EMPTY_MASK_REASON, "") for t in ("none", "hard", "pcf", "pcss", "pcss_contact", "raytraced")
    ]
    assert len(d["scores"]) == F.PAIRS_PER_SCENE - 6 and "shadows" not in {s["effect"] for s in d["scores"]}
    assert d["gl"] == F.FakeRenderer.gl_info
    assert f"rtcompare: skipped dark shadows/none, shadows/hard, shadows/pcf, shadows/pcss, shadows/pcss_contact, shadows/raytraced: {EMPTY_MASK_REASON}\n" in cap.err
    assert "rebuild" not in cap.err  # no reference to rebuild for an empty mask
    # the table says so too
    assert cli.main(["score", "dark", "--effect", "shadows"]) == 1
    rows = capsys.readouterr().out.splitlines()[2:]
    assert [r.split()[1:4] for r in rows] == [[t, "skipped", "–"] for t in ("none", "hard", "pcf", "pcss", "pcss_contact", "raytraced")]


def test_report_on_a_stage_with_no_light(tmp_path):
    data = build_report(["dark"], tmp_path / "r", store=DarkStore((40, 40)), load_scene=_dark_scene, renderer_factory=F.FakeRenderer, progress=False)
    assert [(sk.effect, sk.technique, sk.status) for sk in data.skipped] == [("shadows", t, EMPTY_MASK) for t in ("none", "hard", "pcf", "pcss", "pcss_contact", "raytraced")]
    assert len(data.scores) == F.PAIRS_PER_SCENE - 6
    page = (tmp_path / "r" / "scenes" / "dark.html").read_text(encoding="utf-8")
    assert page.count(f"skipped: {EMPTY_MASK_REASON}") == 6


# --------------------------------------------------------------------------- the store's error attributes


@pytest.mark.parametrize("status, force", [("missing", False), ("stale", False), ("corrupt", True)])
def test_check_reference_fills_status_path_and_command(status, force):
    class Store:
        root = "references"

        def check(self, scene, settings, aov):
            return status, "why"

    scene = F.make_scene("alpha")
    with pytest.raises(ReferenceStoreError) as e:
        check_reference(Store(), scene, None, "ao")
    exc = e.value
    cmd = "rtcompare references build alpha --aov ao" + (" --force" if force else "")
    assert (exc.status, exc.path, exc.command) == (status, "references/alpha/ao.exr", cmd)
    assert str(exc) == f"references/alpha/ao.exr: reference is {status} (why); rebuild it with: {cmd}"
    sk = Skipped.for_reference("alpha", "ao", "ssao", exc)
    assert (sk.reason, sk.status, sk.command) == ("references/alpha/ao.exr: reference is " + status + " (why)", status, cmd)


def test_a_file_that_fails_to_load_is_corrupt_and_needs_force():
    class Store(F.FakeStore):
        def load(self, scene_name, aov):
            if aov == "color":
                raise ReferenceStoreError(f"references/{scene_name}/color.exr: truncated EXR; rebuild with '...'")
            return super().load(scene_name, aov)

    scene = F.make_scene("alpha")
    with F.FakeRenderer(scene) as r:
        scores, skipped = scoring.SceneScorer(scene, r, Store((40, 40))).score_available(scoring.select(), scoring.RenderSettings())
    assert [(sk.effect, sk.status) for sk in skipped] == [("full", "corrupt")] * 9
    assert skipped[0].command == "rtcompare references build alpha --aov color --force"
    assert skipped[0].reason == "references/alpha/color.exr: truncated EXR"
    assert len(scores) == F.PAIRS_PER_SCENE - 9
