"""The evaluation rig (``--rig auto|none|PATH``): production assets without lights, camera or ground."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rtcompare.color import srgb_encode
from rtcompare.errors import SettingsError
from rtcompare.scene import load_scene
from rtcompare.scene import rig as R
from rtcompare.scene.builtin import BUILTIN_SCENES

REPO = Path(__file__).resolve().parents[1]

# A lone cube: no light, no camera, nothing under it (what asset libraries ship).
ASSET = """#usda 1.0
(
    metersPerUnit = 1
    upAxis = "Y"
)
def Xform "Asset"
{
    def Cube "Box"
    {
        double size = 0.5
        double3 xformOp:translate = (0.2, 0.25, -0.1)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
}
"""

GROUNDED = ASSET.replace('def Xform "Asset"\n{', '''def Xform "Asset"
{
    def Mesh "Floor"
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)]
    }''')

RIG_LAYER = """#usda 1.0
def Xform "MyRig"
{
    def SphereLight "Key"
    {
        float inputs:intensity = 30
        float inputs:radius = 0.1
        double3 xformOp:translate = (1, 2, 1)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
    def Camera "Cam"
    {
        float focalLength = 35
        float horizontalAperture = 20.955
        float verticalAperture = 20.955
        double3 xformOp:translate = (0, 0.8, 3)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
}
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_auto_adds_a_key_light_and_a_ground_and_says_so(tmp_path):
    scene = load_scene(_write(tmp_path / "asset.usda", ASSET))
    lights = {l.name: l for l in scene.emitters}
    assert set(lights) == {R.KEY_LIGHT}
    key = lights[R.KEY_LIGHT]
    names = [m.name for m in scene.meshes]
    assert R.GROUND in names
    ground = scene.meshes[names.index(R.GROUND)]
    box = scene.meshes[names.index("/Asset/Box")]
    # The ground touches the asset's lowest point and is much larger than the asset.
    assert ground.bounds[0][1] == pytest.approx(box.bounds[0][1], abs=1e-6)
    assert np.ptp(ground.bounds[:, 0]) > 10 * np.ptp(box.bounds[:, 0])
    # The light is above the asset, off to the side, with a physical size.
    assert key.position[1] > box.bounds[1][1] and key.radius > 0
    assert scene.rig[:2] == ("key light /Rig/KeyLight", "ground plane /Rig/Ground")
    assert any("evaluation rig added key light /Rig/KeyLight" in w for w in scene.warnings)
    assert any("evaluation rig added ground plane /Rig/Ground" in w for w in scene.warnings)
    assert "no lights in the stage" not in scene.warnings
    # Part of the key: the rig's version and parts are in the provenance.
    assert any(k == "option" and n == "rig" and v.startswith(f"auto v{R.RIG_VERSION}") for k, n, v in scene.provenance)
    bare = load_scene(tmp_path / "asset.usda", rig="none")
    assert bare.content_hash() != scene.content_hash()
    assert not bare.emitters and R.GROUND not in [m.name for m in bare.meshes] and bare.rig == ()
    assert "no lights in the stage" in bare.warnings


def test_the_key_light_makes_white_facing_the_light_read_0_8():
    d, r = 3.0, 0.2
    L = R.key_light_radiance(d, r)
    E = np.pi * L * (r / d) ** 2  # irradiance facing a sphere light, exact
    assert float(srgb_encode(np.array([E / np.pi]))[0]) == pytest.approx(R.TARGET_DISPLAY, abs=1e-6)
    # An exposure of +1 stop halves the radiance needed.
    assert R.key_light_radiance(d, r, exposure=1.0) == pytest.approx(L / 2)


def test_a_stage_with_a_floor_gets_a_light_but_no_second_ground(tmp_path):
    scene = load_scene(_write(tmp_path / "grounded.usda", GROUNDED))
    assert [l.name for l in scene.emitters] == [R.KEY_LIGHT]
    assert R.GROUND not in [m.name for m in scene.meshes]
    assert scene.rig[0] == "key light /Rig/KeyLight"


def test_has_ground_needs_a_flat_mesh_at_the_bottom_covering_the_footprint(tmp_path):
    scene = load_scene(_write(tmp_path / "grounded.usda", GROUNDED), rig="none")
    floor = [m for m in scene.meshes if m.name == "/Asset/Floor"]
    box = [m for m in scene.meshes if m.name == "/Asset/Box"]
    assert R.has_ground(scene.meshes, scene.bounds)
    assert not R.has_ground(box, box[0].bounds)
    # A floor that covers only a corner of the footprint does not count.
    small = np.array([[-3.0, 0.0, -3.0], [6.0, 0.5, 6.0]])
    assert not R.has_ground(floor + box, small)


def test_a_lit_stage_without_ground_gets_nothing(tmp_path):
    lit = ASSET.replace('def Xform "Asset"\n{', '''def Xform "Asset"
{
    def SphereLight "Sun"
    {
        float inputs:radius = 0.1
        double3 xformOp:translate = (0, 3, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }''')
    scene = load_scene(_write(tmp_path / "lit.usda", lit))
    assert [l.name for l in scene.emitters] == ["/Asset/Sun"]
    assert R.GROUND not in [m.name for m in scene.meshes] and scene.rig == ()
    assert scene.content_hash() == load_scene(tmp_path / "lit.usda", rig="none").content_hash()


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_builtin_scenes_are_unchanged_by_the_auto_rig(name):
    auto, none = load_scene(name), load_scene(name, rig="none")
    assert auto.content_hash() == none.content_hash() and auto.rig == ()
    assert len(auto.meshes) == len(none.meshes) and len(auto.lights) == len(none.lights)


def test_a_rig_layer_is_composed_over_the_asset_and_its_camera_wins(tmp_path):
    asset = _write(tmp_path / "asset.usda", ASSET)
    rig = _write(tmp_path / "myrig.usda", RIG_LAYER)
    scene = load_scene(asset, rig=str(rig))
    assert [l.name for l in scene.emitters] == ["/MyRig/Key"]
    assert scene.camera.name == "/MyRig/Cam"
    assert R.GROUND not in [m.name for m in scene.meshes]  # a user rig is taken as it is
    assert "light /MyRig/Key (from myrig.usda)" in scene.rig and "camera /MyRig/Cam (from myrig.usda)" in scene.rig
    assert ("option", "rig", "'layer'") in scene.provenance
    assert any(k == "layer" and n == "myrig.usda" for k, n, _ in scene.provenance)
    key = scene.content_hash()
    _write(rig, RIG_LAYER.replace("inputs:intensity = 30", "inputs:intensity = 31"))
    assert load_scene(asset, rig=str(rig)).content_hash() != key


def test_bad_rig_values_are_one_line_exit_2(tmp_path):
    asset = _write(tmp_path / "asset.usda", ASSET)
    with pytest.raises(SettingsError, match="--rig 'bogus'"):
        load_scene(asset, rig="bogus")
    for value, needle in (("bogus", "expected auto, none or a USD layer"), (str(tmp_path / "absent.usda"), "no such file")):
        res = subprocess.run([sys.executable, "-m", "rtcompare", "scenes", "info", str(asset), "--rig", value],
                             capture_output=True, text=True, cwd=REPO)
        assert res.returncode == 2 and res.stderr.count("\n") == 1 and needle in res.stderr and "--rig" in res.stderr


def test_scenes_info_says_what_came_from_the_rig(tmp_path, capsys):
    from rtcompare.cli import main

    asset = _write(tmp_path / "asset.usda", ASSET)
    assert main(["scenes", "info", str(asset)]) == 0
    out = capsys.readouterr().out
    assert "from the evaluation rig: 3" in out and "key light /Rig/KeyLight" in out and "camera <framing>" in out
    assert main(["scenes", "info", str(asset), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["rig"][:2] == ["key light /Rig/KeyLight", "ground plane /Rig/Ground"]


@pytest.mark.gl
@pytest.mark.mitsuba
@pytest.mark.slow
def test_a_stage_without_lights_or_camera_scores_every_effect_with_the_auto_rig(tmp_path):
    """Done-when of the rig: tiny references (32²), then ``score`` scores every pair."""
    asset = _write(tmp_path / "asset.usda", ASSET)
    refs = tmp_path / "refs"
    run = lambda *a: subprocess.run([sys.executable, "-m", "rtcompare", *a], capture_output=True, text=True, cwd=REPO, timeout=600)
    built = run("references", "build", str(asset), "--root", str(refs), "--width", "32", "--height", "32", "--spp", "16")
    assert built.returncode == 0, built.stderr
    res = run("score", str(asset), "--references", str(refs), "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert not data["skipped"]
    effects = {s["effect"] for s in data["scores"]}
    assert effects == {"shading", "shadows", "direct", "ao", "full"}
    for s in data["scores"]:
        assert s["ssim"] is not None and np.isfinite(s["ssim"]), s
    # Without the rig the same stage cannot be scored (its references are another scene's).
    bare = run("score", str(asset), "--references", str(refs), "--rig", "none")
    assert bare.returncode == 1 and "stale" in bare.stderr


def test_the_rebuild_command_carries_a_non_default_rig_and_subdivision_level(tmp_path):
    """A reference keyed on --rig none / a rig layer / --subdiv-level 2 is rebuilt by a command that says so."""
    import shlex

    from rtcompare.scoring import rebuild_command

    asset = _write(tmp_path / "asset.usda", ASSET)
    layer = _write(tmp_path / "my rig.usda", RIG_LAYER)
    assert rebuild_command(load_scene(asset), "ao") == f"rtcompare references build {shlex.quote(str(asset))} --aov ao"
    assert rebuild_command(load_scene(asset, rig="none"), "ao").endswith(" --aov ao --rig none")
    cmd = shlex.split(rebuild_command(load_scene(asset, rig=str(layer), subdiv_level=2)))
    assert cmd[-4:] == ["--rig", str(layer.resolve()), "--subdiv-level", "2"]
    assert rebuild_command(load_scene(asset, subdiv_level=2)).endswith(" --subdiv-level 2")  # the auto rig keeps it
    # the options do not change the key: only what they load does
    assert load_scene(asset, subdiv_level=2).content_hash() == load_scene(asset).content_hash()  # no subdivision surface here


def test_a_small_asset_is_told_that_the_default_ao_radius_is_too_large(tmp_path):
    small = ASSET.replace("metersPerUnit = 1", "metersPerUnit = 0.01")  # a 0.5 cm cube: a real asset's scale in cm
    scene = load_scene(_write(tmp_path / "small.usda", small))
    notes = [w for w in scene.warnings if "ao.radius" in w]
    assert notes == ["the asset is 0.005 m across, smaller than the default ao.radius (0.5 m): "
                     "AO techniques will score alike; score it with a profile holding [ao] radius = 0.0005"]
    # a 0.5 m asset is not smaller than the radius, and a stage that needs no rig is not second-guessed
    assert not [w for w in load_scene(_write(tmp_path / "asset.usda", ASSET)).warnings if "ao.radius" in w]
    assert R.ao_radius_notes(np.array([[0.0, 0.0, 0.0], [3.0, 1.0, 1.0]])) == ()
