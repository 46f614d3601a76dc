"""The reference store and the ``references`` commands: ok / stale / missing, atomic updates."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rtcompare.cli import main
from rtcompare.errors import ReferenceStoreError
from rtcompare.reference import closed_form as cf
from rtcompare.reference.render import AOVS, ReferenceResult
from rtcompare.reference.store import ReferenceStore
from rtcompare.scene import model as M
from rtcompare.settings import RenderSettings

TINY_USDA = """#usda 1.0
(
    defaultPrim = "World"
    metersPerUnit = 1
    upAxis = "Y"
)

def Xform "World"
{
    def Mesh "Ground"
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(-2, 0, 2), (2, 0, 2), (2, 0, -2), (-2, 0, -2)]
        normal3f[] normals = [(0, 1, 0), (0, 1, 0), (0, 1, 0), (0, 1, 0)] (interpolation = "vertex")
    }

    def Cube "Box"
    {
        double size = 0.5
        double3 xformOp:translate = (0, 0.25, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }

    def SphereLight "Light"
    {
        float inputs:intensity = INTENSITY
        float inputs:radius = 0.2
        double3 xformOp:translate = (1, 2, 1)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }

    def Camera "Camera"
    {
        float focalLength = 24
        float horizontalAperture = 20.955
        float verticalAperture = 20.955
        float2 clippingRange = (0.05, 100)
        double3 xformOp:translate = (0, 1.5, 3)
        float3 xformOp:rotateXYZ = (-25, 0, 0)
        uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
    }
}
"""


def _write_scene(path, intensity=10):
    path.write_text(TINY_USDA.replace("INTENSITY", str(intensity)), encoding="utf-8")
    return path


def _fake_result(aov="ao", w=16, h=16, value=0.5, floor=50.0) -> ReferenceResult:
    c = 1 if aov in ("ao", "visibility") else 3
    img = np.full((h, w, c), value, np.float32)
    return ReferenceResult(
        aov=aov, image=img, variance=np.full_like(img, 1e-6), mask=np.ones((h, w, 1), np.float32),
        lit=np.ones((h, w, 1), np.float32) if aov == "visibility" else None, half1=img, half2=img,
        floor_psnr=floor, floor_ssim=0.999, target_db=45.0, spp=64, seed=0, sampler="multijitter",
        seconds=1.0, width=w, height=h, variant="llvm_ad_rgb", mitsuba_version="3.9.1",
        history=[{"spp": 64, "floor_psnr": floor, "floor_ssim": 0.999, "seconds": 1.0}], integrator={"estimator": "test"},
    )


def test_save_load_status_roundtrip(tmp_path):
    store = ReferenceStore(tmp_path / "references")
    scene = cf.open_plane_scene()
    settings = RenderSettings()
    assert store.status(scene, settings, "ao") == "missing"
    with pytest.raises(ReferenceStoreError, match=r"ao\.exr.*rtcompare references build open_plane --aov ao"):
        store.load("open_plane", "ao")
    assert store.save(scene, _fake_result("ao", value=0.25), settings) == "created"
    assert store.status(scene, settings, "ao") == "ok"
    assert store.status(scene, settings) == "missing"  # the other AOVs
    ref = store.load("open_plane", "ao")
    assert ref.image.shape == (16, 16, 1) and np.all(ref.image == 0.25)
    assert ref.mask.shape == (16, 16, 1) and ref.lit is None
    assert ref.floor_psnr == 50.0 and ref.floor_ssim == pytest.approx(0.999)
    man = ref.manifest
    assert man["scene_hash"] == scene.content_hash() and man["resolution"] == [16, 16]
    assert man["settings"] == {"ao.radius": 0.5} and man["spp"] == 64 and man["seed"] == 0
    assert man["mitsuba_version"] == "3.9.1" and man["variant"] == "llvm_ad_rgb" and man["seconds"] == 1.0
    # An up-to-date reference is never replaced silently.
    with pytest.raises(ReferenceStoreError, match="--force"):
        store.save(scene, _fake_result("ao"), settings)
    assert store.save(scene, _fake_result("ao"), settings, force=True) == "replaced (--force)"
    store.save(scene, _fake_result("visibility"), settings)
    assert store.load("open_plane", "visibility").lit.shape == (16, 16, 1)


def test_stale_when_the_scene_or_the_ao_radius_changes(tmp_path):
    store = ReferenceStore(tmp_path)
    scene = cf.open_plane_scene()
    settings = RenderSettings()
    for aov in AOVS:
        store.save(scene, _fake_result(aov), settings)
    assert store.status(scene, settings) == "ok"
    wider = settings.replace(**{"ao.radius": 1.0})
    assert store.status(scene, wider, "ao") == "stale"
    assert store.status(scene, wider, "visibility") == "ok"  # only AO depends on the radius
    light = scene.lights[0]
    brighter = M.Scene(scene.name, scene.meshes, scene.materials, (M.SphereLight(light.name, light.position, light.radius, (6, 6, 6)),), scene.camera)
    state, reason = store.check(brighter, settings, "shading")
    assert state == "stale" and "scene changed" in reason
    with pytest.raises(ReferenceStoreError, match="stale"):
        store.load(scene.name, "shading", scene=brighter, settings=settings)
    assert "replaced stale" in store.save(brighter, _fake_result("shading"), settings)
    assert store.status(brighter, settings, "shading") == "ok"
    assert store.status(brighter, settings, "ao") == "stale"


def test_a_crash_while_writing_leaves_the_old_reference_intact(tmp_path, monkeypatch):
    from rtcompare.reference import store as store_mod

    store = ReferenceStore(tmp_path)
    scene = cf.open_plane_scene()
    settings = RenderSettings()
    store.save(scene, _fake_result("ao", value=0.25), settings)
    d = tmp_path / "open_plane"
    before = {p.name: p.read_bytes() for p in d.iterdir()}

    real_write = store_mod.write_exr
    calls = []

    def crashing_write(path, img, *, half=False):
        calls.append(path)
        if len(calls) == 2:  # the variance file: crash halfway through writing it
            from rtcompare.fsutil import atomic_path

            with atomic_path(path) as tmp:
                tmp.write_bytes(b"v2/2\x00partial")
                raise OSError("simulated crash mid-write")
        real_write(path, img, half=half)

    monkeypatch.setattr(store_mod, "write_exr", crashing_write)
    with pytest.raises(ReferenceStoreError, match="simulated crash mid-write.*previous one is kept"):
        store.save(scene, _fake_result("ao", value=0.75), settings, force=True)
    after = {p.name: p.read_bytes() for p in d.iterdir()}
    # No temporary or pending file left, and every byte as it was: the files of an update
    # are moved into place only once all of them are complete.
    assert after == before
    assert store.check(scene, settings, "ao")[0] == "ok"

    # A crash while writing the image itself leaves every byte as it was.
    monkeypatch.setattr(store_mod, "write_exr", real_write)
    store.save(scene, _fake_result("ao", value=0.25), settings, force=True)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    calls.clear()

    def crash_first(path, img, *, half=False):
        from rtcompare.fsutil import atomic_path

        with atomic_path(path) as tmp:
            tmp.write_bytes(b"partial")
            raise OSError("simulated crash mid-write")

    monkeypatch.setattr(store_mod, "write_exr", crash_first)
    with pytest.raises(ReferenceStoreError):
        store.save(scene, _fake_result("ao", value=0.75), settings, force=True)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    assert store.status(scene, settings, "ao") == "ok"
    assert np.all(store.load("open_plane", "ao").image == 0.25)


def test_corrupt_manifest_is_a_clear_error(tmp_path):
    store = ReferenceStore(tmp_path)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "manifest.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ReferenceStoreError, match=r"manifest\.json.*--force"):
        store.load("x", "ao")


@pytest.mark.mitsuba
def test_cli_build_check_stale_and_force(tmp_path, capsys):
    usd = _write_scene(tmp_path / "tiny.usda")
    root = tmp_path / "refs"
    args = ["references", "build", str(usd), "--root", str(root), "--width", "16", "--height", "16", "--spp", "8"]
    assert main(["references", "check", str(usd), "--root", str(root)]) == 1
    assert "missing  tiny/ao" in capsys.readouterr().out
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "tiny/ao: created: " in out and "tiny/color: created" in out
    for name in ("visibility.exr", "ao.exr", "shading.exr", "direct.exr", "color.exr", "mask.exr", "lit.exr", "ao.var.exr", "manifest.json"):
        assert (root / "tiny" / name).is_file(), name
    man = json.loads((root / "tiny" / "manifest.json").read_text())
    assert man["aovs"]["ao"]["spp"] >= 8 and man["source"].endswith("tiny.usda")
    assert main(["references", "check", str(usd), "--root", str(root)]) == 0
    out = capsys.readouterr().out
    assert out.count("ok       tiny/") == 5 and "floor" in out
    # Rebuilding keeps up-to-date references unless --force.
    assert main(args + ["--aov", "ao"]) == 0
    assert "tiny/ao: ok, kept" in capsys.readouterr().out
    assert main(args + ["--aov", "ao", "--force"]) == 0
    assert "tiny/ao: replaced (--force)" in capsys.readouterr().out
    # Editing the scene makes every AOV stale; check says so and fails; build replaces and says why.
    _write_scene(usd, intensity=20)
    assert main(["references", "check", str(usd), "--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert out.count("stale    tiny/") == 5 and "rtcompare references build tiny --aov ao" in out
    assert main(args + ["--aov", "shading"]) == 0
    assert "tiny/shading: replaced stale (the scene changed" in capsys.readouterr().out


def test_cli_bad_aov_is_one_line_exit_2(tmp_path, capsys):
    usd = _write_scene(tmp_path / "tiny.usda")
    assert main(["references", "build", str(usd), "--root", str(tmp_path), "--aov", "bogus"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--aov" in err and "bogus" in err


def test_variance_rounding_keeps_small_values_and_relative_precision():
    from rtcompare.reference.store import round_mantissa

    v = np.array([0.0, 1e-12, 3.3e-7, 0.0123, 1.0, 7.77], np.float32)
    r = round_mantissa(v)
    assert r[0] == 0.0 and np.all(r[1:] > 0)
    np.testing.assert_allclose(r, v, rtol=2 ** -8)


@pytest.mark.parametrize("name", ["..", ".", "", "a/b", "../escape", "a\\b"])
def test_scene_names_that_are_not_one_folder_name_are_refused(tmp_path, name):
    store = ReferenceStore(tmp_path)
    with pytest.raises(ReferenceStoreError, match="not usable as a reference folder name"):
        store.scene_dir(name)
    assert ReferenceStore(tmp_path).scene_dir("<script>x") == tmp_path / "<script>x"
