"""The reference key is the same on every CPU, and changes whenever an authored input does.

Other machines are emulated by running the loader under each OpenBLAS kernel this CPU can
run (``OPENBLAS_CORETYPE``, in subprocesses: the rest of the suite keeps the environment it
was given). The old key hashed the loader's float64 output and differed between Prescott,
Haswell and SkylakeX for contact_shadows, distant_sun and McUsd.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rtcompare.imageio import write_exr
from rtcompare.reference import migrate
from rtcompare.reference.render import AOVS
from rtcompare.reference.store import ReferenceStore, repository_references
from rtcompare.scene import load_scene
from rtcompare.scene.builtin import builtin_path
from rtcompare.scene.fingerprint import diff_fingerprints, fingerprint
from rtcompare.scene.provenance import LOADER_VERSION

REPO = Path(__file__).resolve().parents[1]


def _committed_sources() -> dict[str, Path]:
    """Scene name → scene file of every committed manifest (real scenes only when ../shared is there)."""
    out = {}
    for man in sorted(repository_references().glob("*/manifest.json")):
        data = json.loads(man.read_text(encoding="utf-8"))
        src = (REPO / data["source"]).resolve()
        if src.is_file():
            out[data["scene"]] = src
    return out


_CHECK_ALL = """
import json, sys
from rtcompare.reference.store import ReferenceStore
from rtcompare.scene import load_scene
store = ReferenceStore()
out = {}
for src in sys.argv[1:]:
    s = load_scene(src)
    out[s.name] = {"key": s.content_hash(), "derived": s.derived_hash(),
                   "status": {a: store.check(s, None, a) for a in ("visibility", "ao", "shading", "direct", "color")}}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def keys_by_kernel() -> dict[str, dict]:
    sources = _committed_sources()
    assert {"box_on_plane", "contact_shadows", "crevices", "relief", "material_grid", "distant_sun"} <= set(sources)
    out = {}
    for kernel, why_not in migrate.runnable_coretypes().items():
        if not why_not:
            out[kernel] = json.loads(migrate.run_under(kernel, _CHECK_ALL, *map(str, sources.values())).strip().splitlines()[-1])
    return out


@pytest.mark.parametrize("kernel", sorted(migrate.CORETYPES))
def test_every_committed_reference_is_ok_under_each_blas_kernel(kernel, keys_by_kernel):
    why_not = migrate.runnable_coretypes()[kernel]
    if why_not:
        pytest.skip(f"OPENBLAS_CORETYPE={kernel} {why_not} (it would die with an illegal instruction)")
    got = keys_by_kernel[kernel]
    for name, info in got.items():
        man = json.loads((repository_references() / name / "manifest.json").read_text(encoding="utf-8"))
        for aov in AOVS:
            state, reason = info["status"][aov]
            assert state == "ok", f"OPENBLAS_CORETYPE={kernel}: {name}/{aov}: {state} ({reason})"
            assert man["aovs"][aov]["key"]["scene_hash"] == info["key"]


def test_one_key_across_kernels_even_where_the_derived_floats_differ(keys_by_kernel):
    kernels = sorted(keys_by_kernel)
    if len(kernels) < 2:
        pytest.skip(f"only {kernels} runs on this CPU: nothing to compare")
    names = keys_by_kernel[kernels[0]]
    for name in names:
        keys = {k: keys_by_kernel[k][name]["key"] for k in kernels}
        assert len(set(keys.values())) == 1, f"{name}: the key depends on the BLAS kernel: {keys}"
    # The emulation is real: on this corpus the float bytes do differ between kernels
    # (contact_shadows under Prescott vs Haswell, on every AVX2 CPU seen so far).
    derived = {(name, keys_by_kernel[k][name]["derived"]) for k in kernels for name in names}
    assert len(derived) > len(names), "every kernel produced bit-identical floats: OPENBLAS_CORETYPE had no effect?"


def test_runnable_coretypes_follow_the_cpu_flags():
    assert migrate.runnable_coretypes({"sse3", "avx2"}) == {"Prescott": "", "Haswell": "", "SkylakeX": "needs avx512f, which this CPU lacks"}
    assert all(v == "" for v in migrate.runnable_coretypes({"avx2", "avx512f"}).values())
    assert all(v for v in migrate.runnable_coretypes(set()).values())
    assert migrate.cpu_flags("processor: 0\nflags\t\t: fpu sse avx2\n") == {"fpu", "sse", "avx2"}


# --------------------------------------------------------------------------- sensitivity


def _copy_builtin(tmp_path: Path, name: str) -> Path:
    src = builtin_path(name)
    dst = tmp_path / src.name
    shutil.copy(src, dst)
    if (src.parent / "textures").is_dir():
        shutil.copytree(src.parent / "textures", tmp_path / "textures")
    return dst


def test_a_1e6_change_of_one_authored_point_changes_the_key(tmp_path):
    path = _copy_builtin(tmp_path, "contact_shadows")
    before = load_scene(path)
    text = path.read_text(encoding="utf-8")
    assert "(-6.545338, 0, -6.545338)" in text
    path.write_text(text.replace("(-6.545338, 0, -6.545338)", "(-6.545337, 0, -6.545338)", 1), encoding="utf-8")
    after = load_scene(path)
    assert after.content_hash() != before.content_hash()
    # ...a change far below the fingerprint's tolerance: the store will say the files
    # changed but the derived scene did not (and offer `references rekey`).
    assert diff_fingerprints(fingerprint(before), fingerprint(after)) == []


def test_moving_the_scene_folder_keeps_the_key(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b" / "deeper").mkdir(parents=True)
    a = load_scene(_copy_builtin(tmp_path / "a", "box_on_plane"))
    b = load_scene(_copy_builtin(tmp_path / "b" / "deeper", "box_on_plane"))
    assert a.content_hash() == b.content_hash() == load_scene("box_on_plane").content_hash()
    assert ("loader", "usd", str(LOADER_VERSION)) in a.provenance


TEXTURED_USDA = """#usda 1.0
(
    metersPerUnit = 1
    upAxis = "Y"
)
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    rel material:binding = </Mat>
}
def Material "Mat"
{
    token outputs:surface.connect = </Mat/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </Mat/Tex.outputs:rgb>
        token outputs:surface
    }
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @tex/albedo.exr@
        float2 inputs:st.connect = </Mat/St.outputs:result>
        float3 outputs:rgb
    }
    def Shader "St"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        token inputs:varname = "st"
        float2 outputs:result
    }
}
def SphereLight "Light"
{
    float inputs:radius = 0.2
    double3 xformOp:translate = (0, 2, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


def test_a_1e6_change_of_one_texel_changes_the_key(tmp_path):
    (tmp_path / "tex").mkdir()
    tex = np.full((8, 8, 3), 0.5, np.float32)
    write_exr(tmp_path / "tex" / "albedo.exr", tex, half=False)
    path = tmp_path / "quad.usda"
    path.write_text(TEXTURED_USDA, encoding="utf-8")
    before = load_scene(path)
    assert any(kind == "asset" and name == "tex/albedo.exr" for kind, name, _ in before.provenance), before.provenance
    tex[3, 4, 1] += 1e-6
    assert tex[3, 4, 1] != np.float32(0.5)
    write_exr(tmp_path / "tex" / "albedo.exr", tex, half=False)
    after = load_scene(path)
    assert after.content_hash() != before.content_hash()


def test_a_texture_that_appears_later_changes_the_key(tmp_path):
    path = tmp_path / "quad.usda"
    path.write_text(TEXTURED_USDA, encoding="utf-8")
    missing = load_scene(path)
    assert ("asset", "tex/albedo.exr", "missing") in missing.provenance
    (tmp_path / "tex").mkdir()
    write_exr(tmp_path / "tex" / "albedo.exr", np.full((4, 4, 3), 0.5, np.float32), half=False)
    assert load_scene(path).content_hash() != missing.content_hash()


def test_the_store_says_what_changed_when_a_scene_is_edited(tmp_path):
    """A stale reference names the prim and the amount, not just 'stale'."""
    from test_reference_store import _fake_result, _write_scene

    store = ReferenceStore(tmp_path / "refs")
    path = _write_scene(tmp_path / "tiny.usda", intensity=10)
    scene = load_scene(path)
    store.save(scene, _fake_result("ao"), None)
    assert store.check(scene, None, "ao")[0] == "ok"
    # The light is twice as bright: stale, and the reason says which light and how.
    _write_scene(path, intensity=20)
    state, reason = store.check(load_scene(path), None, "ao")
    assert state == "stale"
    assert "light /World/Light: radiance" in reason and "layer tiny.usda changed" in reason
    # The box moved by 3 mm: stale, "moved by 3.0e-03 m".
    text = path.read_text(encoding="utf-8").replace("inputs:intensity = 20", "inputs:intensity = 10")
    path.write_text(text.replace("(0, 0.25, 0)", "(0, 0.253, 0)"), encoding="utf-8")
    state, reason = store.check(load_scene(path), None, "ao")
    assert state == "stale" and "mesh /World/Box: moved by 3.0e-03 m" in reason, reason
    # Whitespace only: the files changed but the scene did not -> rekey re-keys it.
    path.write_text(_write_scene(path, intensity=10).read_text(encoding="utf-8") + "\n\n", encoding="utf-8")
    scene = load_scene(path)
    state, reason = store.check(scene, None, "ao")
    assert state == "stale" and "rekey" in reason and "within tolerance" in reason
    [(aov, what, done)] = [r for r in store.rekey(scene) if r[0] == "ao"]
    assert done and "fingerprint matches" in what
    assert store.check(scene, None, "ao")[0] == "ok"


def test_a_loader_change_without_a_version_bump_is_caught(tmp_path, monkeypatch):
    """Same files, same key, but the loader now derives another scene: stale, with a hint."""
    from test_reference_store import _fake_result, _write_scene

    from rtcompare.reference import store as store_mod

    store = ReferenceStore(tmp_path / "refs")
    scene = load_scene(_write_scene(tmp_path / "tiny.usda"))
    store.save(scene, _fake_result("ao"), None)
    fp = fingerprint(scene)
    fp["lights"]["/World/Light"]["radius"] = fp["lights"]["/World/Light"]["radius"] * 1.01
    monkeypatch.setattr(store_mod, "fingerprint", lambda s: fp)
    state, reason = store.check(load_scene(tmp_path / "tiny.usda"), None, "ao")
    assert state == "stale" and "LOADER_VERSION" in reason and "light /World/Light: radius" in reason
