"""The bad-input corpus (``tests/bad_input``) through the real command line, and the odd inputs that must succeed.

``test_bad_input_fails_cleanly`` runs ``python -m rtcompare ...`` in a subprocess for every
case of :data:`bad_input.CASES` (how to add one: that package's docstring) and asserts
exit status 2, exactly one stderr line ``rtcompare: error: ...`` naming what is at fault,
no traceback, and a case folder byte-for-byte as it was (a previous render's outputs
intact, no temporary or partial file).

The other tests hold inputs that are odd but valid: a million triangles, a 16384²
texture (loaded downscaled, memory bounded), a camera inside a closed mesh (a warning),
scene names with ``..`` and HTML, and a full disk (a clean error again, on a 64 KiB tmpfs).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from bad_input import CASES, PREVIOUS_OUTPUT, png_solid, render, stage
from usd_helpers import TRIANGLE

REPO = Path(__file__).resolve().parents[1]
# Variables the cases set; a value inherited from the caller's shell must not leak into other cases.
_CASE_VARS = {k for c in CASES for k in c.env} | {"DRJIT_LIBLLVM_PATH", "RTCOMPARE_MITSUBA_VARIANT", "RTCOMPARE_LLVM_DIRS"}


def _env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in _CASE_VARS}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")
    env.update(extra or {})
    return env


#: Address-space cap of a corpus run: a case that tries to allocate a huge image fails
#: (MemoryError, a traceback, so the test fails) instead of taking the machine down. Not
#: on NVIDIA machines, whose driver reserves far more address space than it uses.
MEMORY_GUARD = None if Path("/dev/nvidiactl").exists() else 6 << 30


def _limit_memory(limit: int):
    def apply():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return apply


def run_cli(args: list[str], *, cwd: Path, env: dict[str, str] | None = None, timeout: float = 120, memory_limit: int | None = None):
    """Run ``python -m rtcompare ARGS``; return (returncode, stdout, stderr, peak RSS in MiB).

    The peak resident set size is the child's own (``wait4``), not the test process's.
    ``memory_limit``: an address-space limit in bytes for the child.
    """
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        proc = subprocess.Popen([sys.executable, "-m", "rtcompare", *args], stdout=out, stderr=err, cwd=cwd, env=_env(env),
                                preexec_fn=_limit_memory(memory_limit) if memory_limit else None)
        try:
            _, status, usage = _wait4(proc, timeout)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(errors="replace"), err.read().decode(errors="replace")
    return os.waitstatus_to_exitcode(status), stdout, stderr, usage.ru_maxrss / 1024.0


def _wait4(proc, timeout: float):
    import time

    deadline = time.monotonic() + timeout
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return pid, status, usage
        if time.monotonic() > deadline:
            raise TimeoutError(f"rtcompare did not finish within {timeout} s")
        time.sleep(0.02)


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every file (its bytes) and folder (None) under ``folder``, by relative path."""
    out: dict[str, bytes | None] = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs:
            out[os.path.relpath(os.path.join(root, name), folder)] = None
        for name in files:
            p = os.path.join(root, name)
            out[os.path.relpath(p, folder)] = Path(p).read_bytes()
    return out


def assert_one_error_line(rc: int, stderr: str, needles=()) -> str:
    lines = stderr.strip("\n").splitlines()
    assert rc == 2, f"exit status {rc}, expected 2; stderr:\n{stderr}"
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{stderr}"
    line = lines[0]
    assert line.startswith("rtcompare: error: "), line
    for needle in needles:
        assert needle in line, f"{needle!r} not in: {line}"
    return line


def _fill(template: str, d: Path) -> str:
    return template.replace("{d}", str(d))


# ------------------------------------------------------------------ the corpus


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_fails_cleanly(case, tmp_path):
    d = tmp_path / "case"
    d.mkdir()
    reason = case.skip(d) if case.skip else None
    if reason:
        pytest.skip(reason)
    for rel, data in PREVIOUS_OUTPUT.items():
        (d / rel).parent.mkdir(parents=True, exist_ok=True)
        (d / rel).write_bytes(data)
    args = case.build(d)
    before = snapshot(d)
    rc, stdout, stderr, _ = run_cli(args, cwd=d, env={k: _fill(v, d) for k, v in case.env.items()}, memory_limit=MEMORY_GUARD)
    assert_one_error_line(rc, stderr, [_fill(n, d) for n in case.needles])
    after = snapshot(d)
    assert sorted(set(after) - set(before)) == [], "files or folders left behind"
    assert sorted(set(before) - set(after)) == [], "files removed"
    changed = sorted(k for k in before if before[k] != after[k])
    assert changed == [], f"files changed: {changed}"


def test_corpus_is_big_enough():
    assert len(CASES) >= 40


# ------------------------------------------------------------------ odd but valid inputs


def _grid_mesh_usdc(path: Path, n: int) -> int:
    """A flat n×n-quad grid (2n² triangles) facing +Y, as a binary .usdc; returns the triangle count."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, Vt

    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    u = np.linspace(-2.0, 2.0, n + 1, dtype=np.float32)
    x, z = np.meshgrid(u, u)
    y = 0.05 * np.sin(4 * x) * np.cos(3 * z)
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1).astype(np.float32)
    i = np.arange(n)
    a = (i[:, None] * (n + 1) + i[None, :]).ravel()
    quads = np.stack([a, a + n + 1, a + n + 2, a + 1], axis=1).astype(np.int32)  # CCW seen from +Y
    m = UsdGeom.Mesh.Define(st, "/Grid")
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(n * n, 4, np.int32)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel()))
    m.CreateSubdivisionSchemeAttr("none")
    cam = UsdGeom.Camera.Define(st, "/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 3, 3))
    cam.AddRotateXOp().Set(-45.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    sun = UsdLux.DistantLight.Define(st, "/Sun")
    sun.AddRotateXOp().Set(-60.0)
    sun.CreateIntensityAttr(3.0)
    st.GetRootLayer().Save()
    del st
    Sdf.Layer.FindOrOpen(str(path))  # written
    return 2 * n * n


def test_million_triangle_mesh_renders(tmp_path, record_property):
    """1,002,528 triangles load and render at 64×64 (about 2.5 s here, so not marked slow).

    The peak RSS of the render process is printed (about 0.5 GiB here) and bounded at 1.5 GiB.
    """
    pytest.importorskip("moderngl")
    scene = tmp_path / "million.usdc"
    tris = _grid_mesh_usdc(scene, 708)
    assert tris >= 1_000_000
    rc, stdout, stderr, rss = run_cli(["render", str(scene), "--out", str(tmp_path / "out"), "--width", "64", "--height", "64", "--no-warmup", "--rig", "none"],
                                      cwd=tmp_path, timeout=300)
    assert rc == 0, stderr
    assert f"{tris} triangles" in stdout
    from rtcompare.imageio import read_exr

    mask = read_exr(tmp_path / "out" / "mask.exr")
    shading = read_exr(tmp_path / "out" / "shading.exr")
    assert mask.mean() > 0.5 and np.isfinite(shading).all() and shading.std() > 0  # the lit, rippled grid
    record_property("peak_rss_mib", rss)
    print(f"1M-triangle render: peak RSS {rss:.0f} MiB")
    assert rss < 1536, f"peak RSS {rss:.0f} MiB"


def _textured_quad(d: Path, texture: Path) -> Path:
    body = f"""
def Material "Mat"
{{
    token outputs:surface.connect = </Mat/Surface.outputs:surface>
    def Shader "Surface"
    {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </Mat/Tex.outputs:rgb>
        token outputs:surface
    }}
    def Shader "Tex"
    {{
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @{texture.name}@
        float3 outputs:rgb
    }}
}}

def Mesh "Quad" (
    prepend apiSchemas = ["MaterialBindingAPI"]
)
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
    rel material:binding = </Mat>
}}
"""
    return stage(d, body)


def test_16k_texture_loads_downscaled_with_bounded_memory(tmp_path, record_property):
    """A 16384² PNG (a 0.8 MB file, 805 MB of pixels) is decoded once at 8 bits and reduced to 2048².

    Decoded naively it would be 6 GiB of float64 on the way to float32 RGBA; the peak
    RSS of the whole ``scenes info`` process stays under 1.75 GiB (Pillow's own decode,
    4 bytes a pixel, is 1 GiB of it).
    """
    tex = png_solid(tmp_path / "huge.png", 16384, 16384, rgb=(200, 80, 40))
    assert tex.stat().st_size < 2 << 20
    scene = _textured_quad(tmp_path, tex)
    rc, stdout, stderr, rss = run_cli(["scenes", "info", str(scene), "--json"], cwd=tmp_path, timeout=300)
    assert rc == 0, stderr
    info = json.loads(stdout)
    assert any("huge.png" in w and "16384x16384" in w and "2048x2048" in w for w in info["warnings"]), info["warnings"]
    record_property("peak_rss_mib", rss)
    print(f"16k texture: peak RSS {rss:.0f} MiB")
    assert rss < 1792, f"peak RSS {rss:.0f} MiB"


def test_16k_texture_colour_survives_the_downscale(tmp_path):
    from rtcompare.color import srgb_decode
    from rtcompare.scene import load_scene

    tex = png_solid(tmp_path / "huge.png", 16384, 8192, rgb=(200, 80, 40))
    scene = load_scene(_textured_quad(tmp_path, tex))
    data = scene.materials[0].diffuse_color.data
    assert data.shape == (1024, 2048, 3)
    np.testing.assert_allclose(data[0, 0], srgb_decode(np.array([200, 80, 40]) / 255.0), rtol=1e-5)


def test_camera_inside_a_closed_mesh_is_a_warning(tmp_path):
    """Warn, don't refuse: an interior (a room built as a closed box) is a legitimate scene."""
    body = 'def Cube "Room"\n{\n    double size = 40\n}\n' + TRIANGLE
    scene = stage(tmp_path, body)
    rc, stdout, stderr, _ = run_cli(render(scene), cwd=tmp_path)
    assert rc == 0, stderr
    line = next(l for l in stdout.splitlines() if l.startswith("warning:") and "inside" in l)
    assert "camera /Cam" in line and "/Room" in line


def test_camera_outside_every_mesh_gives_no_warning(tmp_path):
    from rtcompare.scene import load_scene

    s = load_scene(stage(tmp_path, 'def Cube "Box"\n{\n    double size = 1\n}\n'))
    assert not any("inside" in w for w in s.warnings), s.warnings


@pytest.mark.parametrize("stem", ["<script>alert(1)<", "..", "a&b \"c\""])
def test_odd_scene_names_render_inside_the_out_folder(tmp_path, stem):
    d = tmp_path / "case"
    d.mkdir()
    scene = stage(d, TRIANGLE, name=stem)
    rc, stdout, stderr, _ = run_cli(render(scene), cwd=d)
    assert rc == 0, stderr
    written = snapshot(tmp_path)
    assert all(k.startswith("case") for k in written), sorted(written)
    assert json.loads((d / "out" / "timings.json").read_text())["scene"] == stem


def test_odd_scene_names_are_escaped_and_sanitised_in_the_report(tmp_path):
    """The report's pages and image folders of scenes named '../../x' and '<script>' stay inside --out."""
    import scoring_fakes as F
    from rtcompare.report import SceneSpec, build_report

    names = ["../../escape", "<script>alert(1)</script>", ".."]
    scenes = {n: F.make_scene(n) for n in names}
    out = tmp_path / "report"
    build_report([SceneSpec(n) for n in names], out, store=F.FakeStore((24, 24)), load_scene=scenes.__getitem__,
                 renderer_factory=F.FakeRenderer, progress=False)
    assert {p.name for p in tmp_path.iterdir()} == {"report"}
    for p in out.rglob("*"):
        assert p.resolve().is_relative_to(out.resolve()), p
        assert "<" not in p.name and p.name not in (".", "..")
    for page in out.rglob("*.html"):
        html = page.read_text(encoding="utf-8")
        assert "<script>alert" not in html, page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in (out / "index.html").read_text(encoding="utf-8")


def test_failure_folder_of_an_odd_name_stays_inside(tmp_path):
    from rtcompare.testing import write_failure_images

    img = np.zeros((4, 4, 1), np.float32)
    for name in ("..", "../../up", "."):
        folder = write_failure_images(name, img, img, folder=tmp_path / "failures")
        assert folder.resolve().parent == (tmp_path / "failures").resolve(), (name, folder)


# ------------------------------------------------------------------ full disk


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A 64 KiB tmpfs mounted under tmp_path (skips where mounting is not permitted)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip() or proc.returncode}); the full-disk case needs root or CAP_SYS_ADMIN")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def test_full_disk_is_one_line_and_leaves_no_half_written_file(tiny_tmpfs, tmp_path):
    out = tiny_tmpfs / "out"
    out.mkdir()
    previous = {"display.png": b"previous display\n", "timings.json": b'{"previous": true}\n'}
    for name, data in previous.items():
        (out / name).write_bytes(data)
    rc, stdout, stderr, _ = run_cli(["render", "box_on_plane", "--out", str(out), "--width", "96", "--height", "96", "--no-warmup"], cwd=tmp_path)
    line = assert_one_error_line(rc, stderr, [str(out), "No space left on device"])
    assert re.search(r"free (some )?(disk )?space|another --out", line), line
    assert snapshot(tiny_tmpfs) == {"out": None, **{f"out/{k}": v for k, v in previous.items()}}
