"""``rtcompare scenes list`` / ``scenes info``: output, JSON and the one-line error policy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rtcompare.cli import main
from rtcompare.scene.builtin import BUILTIN_SCENES

from usd_helpers import TRIANGLE, write_stage

REPO = Path(__file__).resolve().parents[1]


def test_list_names_every_builtin_with_its_path(capsys):
    assert main(["scenes", "list"]) == 0
    out = capsys.readouterr().out
    for name in BUILTIN_SCENES:
        line = next(l for l in out.splitlines() if l.split() and l.split()[0] == name)
        assert line.split()[1].endswith(f"references/scenes/{name}.usda")


def test_list_json(capsys):
    assert main(["scenes", "list", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert list(data["builtin"]) == list(BUILTIN_SCENES)
    assert all(Path(p).is_file() for p in data["builtin"].values())


def test_info_text_has_every_section(capsys):
    assert main(["scenes", "info", "box_on_plane"]) == 0
    out = capsys.readouterr().out
    for needle in ("meshes: 3", "triangles:", "materials:", "textured: normal", "SphereLight", "radius 0.3 m",
                   "DomeLight", "vertical FOV 40", "clipping", "bounds (m)", "warnings: 0"):
        assert needle in out, needle


def test_info_json_matches_the_scene(capsys):
    from rtcompare.scene.usd import load_scene

    assert main(["scenes", "info", "material_grid", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    scene = load_scene("material_grid")
    assert data["name"] == "material_grid"
    assert data["triangle_count"] == scene.triangle_count
    assert len(data["meshes"]) == len(scene.meshes) == 17
    assert {l["type"] for l in data["lights"]} == {"SphereLight", "DomeLight"}
    assert data["camera"]["vertical_fov"] == pytest.approx(scene.camera.vertical_fov, abs=1e-5)
    assert data["bounds"]["min"] == pytest.approx(scene.bounds[0].tolist(), abs=1e-5)
    assert data["warnings"] == []
    assert data["content_hash"] == scene.content_hash()


def test_info_shows_warnings(tmp_path, capsys):
    body = TRIANGLE + 'def CylinderLight "Tube"\n{\n}\n'
    path = write_stage(tmp_path, body)
    assert main(["scenes", "info", str(path), "--rig", "none"]) == 0
    out = capsys.readouterr().out
    assert "warnings: 1" in out and "unsupported light type CylinderLight" in out


@pytest.mark.parametrize("content, needle", [
    (None, "no such file"),
    ("#usda 1.0\ndef Xform \"A\"\n{\n    float x = \n}\n", "cannot open as USD"),
    ("#usda 1.0\n", "no renderable geometry"),
])
def test_bad_input_is_one_line_and_exit_status_2(tmp_path, content, needle):
    path = tmp_path / "bad.usda"
    if content is not None:
        path.write_text(content)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-m", "rtcompare", "scenes", "info", str(path)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("rtcompare: error: ") and str(path) in lines[0] and needle in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_info_reads_usdc_and_reports_an_unresolved_texture(tmp_path, capsys):
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(REPO / "references" / "scenes" / "box_on_plane.usda"))
    target = tmp_path / "copy.usdc"
    assert layer.Export(str(target))
    assert main(["scenes", "info", str(target), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["name"] == "copy" and data["triangle_count"] == 2828
    # The ground's normal map is relative to the original file: missing here, replaced by no normal map.
    assert any("box_on_plane_ground_n.png" in w and "not found" in w for w in data["warnings"])
    ground = next(m for m in data["materials"] if m["name"].endswith("GroundMat"))
    assert ground["normal"] is None and ground["textured"] == []
