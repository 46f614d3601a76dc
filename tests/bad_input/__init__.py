"""The bad-input corpus: inputs every ``rtcompare`` command must refuse cleanly.

Each :class:`Case` writes its input files into an empty folder at test time (nothing
here is committed but this table) and returns the command line to run. The test
(``tests/test_bad_input_corpus.py``) runs ``python -m rtcompare ARGS`` in a subprocess
for every case and asserts the house rule for bad input (DEVELOPERS.md):

- exit status 2;
- stderr is exactly one line, ``rtcompare: error: ...``, with no ``Traceback``, and it
  contains every string of ``needles`` (the file, prim or option at fault and what to
  do about it; ``{d}`` in a needle is the case's folder);
- nothing already written is lost or half-written: before the run the folder holds a
  previous render's outputs in ``out/`` (:data:`PREVIOUS_OUTPUT`), and afterwards every
  file in the folder is byte-for-byte what it was, with no new file (no temporary file,
  no partial output) and no new folder.

Adding a case
-------------
Append a ``Case(id, build, needles)`` to :data:`CASES` (or to the list one of the
``_section`` functions returns). ``build(d)`` gets the case's folder (a ``Path``), writes
what the command needs there and returns the arguments after ``rtcompare``; the helpers
:func:`stage` (a ``.usda`` scene from prim text, with a camera and a light unless told
otherwise), :func:`render` (``rtcompare render SCENE --out d/out`` at 16×16) and
:func:`profile` (a settings TOML) cover most cases. ``env`` adds environment variables
(the environment-failure cases); ``skip(d)`` returns a reason to skip on machines where
the case cannot be staged (e.g. Mesa is not installed). Inputs that are odd but must
*succeed* (a million triangles, a 16k texture, a camera inside a mesh) belong in the
other tests of ``test_bad_input_corpus.py``, not here.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from usd_helpers import CAMERA, HEADER, LIGHT, TRIANGLE, mesh

#: Files a previous, successful ``rtcompare render --out d/out`` left behind; every case
#: starts with them and must leave them untouched.
PREVIOUS_OUTPUT = {
    "out/display.png": b"\x89PNG previous render, must survive\n",
    "out/timings.json": b'{"previous": true}\n',
    "out/settings.toml": b"supersample = 1\n",
}

#: The Debian packages a missing EGL / GL stack needs, and the one for LLVM.
EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri"
LLVM_PACKAGE = "libllvm19"


@dataclass(frozen=True)
class Case:
    """One bad input.

    Attributes
    ----------
    id : str
        pytest id (``area_thing``).
    build : callable (Path) -> list of str
        Writes the inputs into the case folder; returns the arguments after ``rtcompare``.
    needles : tuple of str
        Substrings the error line must contain (``{d}`` = the case folder).
    env : dict
        Extra environment variables.
    skip : callable (Path) -> str or None
        A reason to skip here, or None.
    """

    id: str
    build: Callable[[Path], list[str]]
    needles: tuple[str, ...]
    env: dict[str, str] = field(default_factory=dict)
    skip: Callable[[Path], str | None] | None = None


# ------------------------------------------------------------------ helpers


def stage(d: Path, body: str, *, name: str = "scene", camera: str | None = CAMERA, light: str | None = LIGHT,
          up: str = "Y", mpu: float = 1.0, extra: str = "") -> Path:
    """Write ``d/<name>.usda``: the header, a camera and a light (unless None) and ``body``."""
    text = HEADER.format(up=up, mpu=mpu, extra=extra) + (camera or "") + (light or "") + body
    path = d / f"{name}.usda"
    path.write_text(text)
    return path


def render(scene, *more: str) -> list[str]:
    """``render SCENE --out d/out`` at 16×16 without the warm-up frame (``d`` = the scene's folder)."""
    scene = Path(scene)
    return ["render", str(scene), "--out", str(scene.parent / "out"), "--width", "16", "--height", "16", "--no-warmup", *more]


def render_builtin(d: Path, *more: str) -> list[str]:
    return ["render", "box_on_plane", "--out", str(d / "out"), "--width", "16", "--height", "16", "--no-warmup", *more]


def profile(d: Path, text: str | bytes, name: str = "profile.toml") -> list[str]:
    """``render box_on_plane --profile d/<name>`` with the given TOML."""
    p = d / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return render_builtin(d, "--profile", str(p))


def light(kind: str, attrs: str, name: str = "Lamp") -> str:
    return f'\ndef {kind} "{name}"\n{{\n{attrs}\n    double3 xformOp:translate = (0, 3, 0)\n    uniform token[] xformOpOrder = ["xformOp:translate"]\n}}\n'


def camera(attrs: str, name: str = "Shot", translate: str = "(0, 0, 10)") -> str:
    return f'\ndef Camera "{name}"\n{{\n{attrs}\n    double3 xformOp:translate = {translate}\n    uniform token[] xformOpOrder = ["xformOp:translate"]\n}}\n'


def lit_triangle(d: Path, light_prim: str) -> list[str]:
    """A triangle lit only by ``light_prim``, rendered."""
    return render(stage(d, TRIANGLE + light_prim, light=None))


def material(inputs: str) -> str:
    """The triangle bound to a UsdPreviewSurface with the given input lines."""
    return f"""
def Material "Mat"
{{
    token outputs:surface.connect = </Mat/Surface.outputs:surface>
    def Shader "Surface"
    {{
        uniform token info:id = "UsdPreviewSurface"
{inputs}
        token outputs:surface
    }}
}}

def Mesh "Tri" (
    prepend apiSchemas = ["MaterialBindingAPI"]
)
{{
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 2]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    uniform token subdivisionScheme = "none"
    rel material:binding = </Mat>
}}
"""


def _truncated_usdc(d: Path) -> Path:
    from pxr import Sdf

    src = stage(d, TRIANGLE, name="src")
    target = d / "cut.usdc"
    layer = Sdf.Layer.FindOrOpen(str(src))
    assert layer.Export(str(target))
    data = target.read_bytes()
    target.write_bytes(data[: len(data) // 2])
    src.unlink()
    return target


def _garbage_usdz(d: Path) -> Path:
    p = d / "broken.usdz"
    p.write_bytes(b"PK\x03\x04" + b"\x00" * 64 + b"not a zip archive")
    return p


def _regular_file(d: Path, name: str = "a_file") -> Path:
    p = d / name
    p.write_text("a regular file, not a folder\n")
    return p


def _mesa_vendor_json() -> str | None:
    for p in ("/usr/share/glvnd/egl_vendor.d/50_mesa.json", "/etc/glvnd/egl_vendor.d/50_mesa.json"):
        if Path(p).is_file():
            return p
    return None


def _need_mesa(d: Path) -> str | None:
    return None if _mesa_vendor_json() else "Mesa's EGL vendor file (libegl-mesa0) is not installed"


def png_solid(path: Path, width: int, height: int, rgb=(200, 80, 40)) -> Path:
    """Write a solid-colour 8-bit RGB PNG of any size in a fraction of a second.

    The rows are identical, so a band of rows is deflated once, ending on a full
    flush (which resets the compressor's history), and that block is repeated: the
    file is a valid zlib stream of about ``width·height·3 / 1000`` bytes (0.8 MB for
    16384²) whose pixels were never held in memory.
    """
    import struct

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    row = b"\x00" + bytes(rgb) * width  # filter type 0, then the pixels
    band_rows = max(1, min(height, (4 << 20) // len(row)))
    bands, rest = divmod(height, band_rows)
    raw = zlib.compressobj(9, zlib.DEFLATED, -15)
    band = raw.compress(row * band_rows) + raw.flush(zlib.Z_FULL_FLUSH)
    tail = raw.compress(row * rest) + raw.flush(zlib.Z_FINISH)
    adler = 1
    for _ in range(bands):
        adler = zlib.adler32(row * band_rows, adler)
    adler = zlib.adler32(row * rest, adler)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", b"\x78\xda" + band * bands + tail + struct.pack(">I", adler & 0xFFFFFFFF)))
        f.write(chunk(b"IEND", b""))
    return path


# ------------------------------------------------------------------ the corpus


def _scene_files() -> list[Case]:
    return [
        Case("file_missing", lambda d: render(d / "absent.usda"), ("{d}/absent.usda", "no such file")),
        Case("file_is_a_directory", lambda d: (d / "dir.usda").mkdir() or render(d / "dir.usda"), ("{d}/dir.usda", "is a directory")),
        Case("file_is_a_device", lambda d: render(Path("/dev/null"))[:3] + [str(d / "out")] + render(Path("/dev/null"))[4:],
             ("/dev/null", "not a regular file")),
        Case("file_wrong_extension", lambda d: (d / "notes.txt").write_text("hello") and render(d / "notes.txt"),
             ("{d}/notes.txt", "not a USD file", ".usda")),
        Case("file_garbage_usd", lambda d: (d / "garbage.usd").write_bytes(b"\x00\x01 not usd") and render(d / "garbage.usd"),
             ("{d}/garbage.usd", "cannot open as USD")),
        Case("file_garbage_usdz", lambda d: render(_garbage_usdz(d)), ("{d}/broken.usdz", "cannot open as USD")),
        Case("file_truncated_usdc", lambda d: render(_truncated_usdc(d)), ("{d}/cut.usdc", "cannot open as USD")),
        Case("file_usda_syntax_error",
             lambda d: (d / "broken.usda").write_text('#usda 1.0\ndef Xform "A"\n{\n    float x = \n}\n') and render(d / "broken.usda"),
             ("{d}/broken.usda", "cannot open as USD")),
        Case("file_unknown_builtin_name", lambda d: render_builtin(d)[:1] + ["no_such_scene"] + render_builtin(d)[2:],
             ("no_such_scene", "not a built-in scene", "box_on_plane")),
        Case("stage_empty", lambda d: render(stage(d, "")), ("{d}/scene.usda", "no renderable geometry")),
        Case("stage_only_invisible",
             lambda d: render(stage(d, mesh("Hidden", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2], extra='    token visibility = "invisible"'))),
             ("{d}/scene.usda", "no renderable geometry")),
        Case("stage_meters_per_unit_zero", lambda d: render(stage(d, TRIANGLE, mpu=0.0)), ("{d}/scene.usda", "metersPerUnit")),
        Case("stage_up_axis_x", lambda d: render(stage(d, TRIANGLE, up="X")), ("{d}/scene.usda", "upAxis")),
    ]


def _meshes() -> list[Case]:
    tri = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    return [
        Case("mesh_face_index_out_of_range", lambda d: render(stage(d, mesh("Bad", tri, [3], [0, 1, 7]))),
             ("{d}/scene.usda", "prim /Bad", "faceVertexIndices", "out of range", "3 points")),
        Case("mesh_face_index_negative", lambda d: render(stage(d, mesh("Bad", tri, [3], [0, -1, 2]))),
             ("{d}/scene.usda", "prim /Bad", "faceVertexIndices", "out of range")),
        Case("mesh_face_counts_mismatch", lambda d: render(stage(d, mesh("Bad", tri, [4], [0, 1, 2]))),
             ("{d}/scene.usda", "prim /Bad", "faceVertexCounts")),
        Case("mesh_face_count_negative", lambda d: render(stage(d, mesh("Bad", tri, [-1, 4], [0, 1, 2]))),
             ("{d}/scene.usda", "prim /Bad", "faceVertexCounts", "negative")),
        Case("mesh_nan_points", lambda d: render(stage(d, mesh("Bad", [(0, 0, 0), (1, "nan", 0), (0, 1, 0)], [3], [0, 1, 2]))),
             ("{d}/scene.usda", "prim /Bad", "points contain NaN")),
        Case("mesh_inf_points", lambda d: render(stage(d, mesh("Bad", [(0, 0, 0), (1, "inf", 0), (0, 1, 0)], [3], [0, 1, 2]))),
             ("{d}/scene.usda", "prim /Bad", "points contain NaN or inf")),
        Case("mesh_nan_normals",
             lambda d: render(stage(d, mesh("BadN", tri, [3], [0, 1, 2],
                                           extra='    normal3f[] primvars:normals = [(0, 0, 1), (0, 0, nan), (0, 0, 1)] (interpolation = "vertex")'))),
             ("{d}/scene.usda", "prim /BadN", "normals contain NaN")),
        Case("mesh_zero_area_faces_only",
             lambda d: render(stage(d, mesh("Flat", [(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)], [3, 3], [0, 1, 2, 1, 2, 3]))),
             ("{d}/scene.usda", "no renderable geometry", "prim /Flat", "zero area")),
        Case("mesh_crease_lengths_mismatch",
             lambda d: render(stage(d, mesh("Creased", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [4], [0, 1, 2, 3],
                                           extra="    int[] creaseIndices = [0, 1, 2]\n    int[] creaseLengths = [2]\n    float[] creaseSharpnesses = [10]",
                                           ).replace('uniform token subdivisionScheme = "none"', 'uniform token subdivisionScheme = "catmullClark"'))),
             ("{d}/scene.usda", "prim /Creased", "creaseLengths")),
        Case("instancer_proto_index_out_of_range", lambda d: render(stage(d, _instancer("[0, 2]"))),
             ("{d}/scene.usda", "prim /Inst", "protoIndices out of range", "1 prototype")),
        Case("instancer_positions_mismatch", lambda d: render(stage(d, _instancer("[0, 0]", positions="[(0, 0, 0)]"))),
             ("{d}/scene.usda", "prim /Inst", "1 positions for 2 protoIndices")),
        Case("mesh_nan_transform",
             lambda d: render(stage(d, mesh("Moved", tri, [3], [0, 1, 2],
                                           extra='    double3 xformOp:translate = (nan, 0, 0)\n    uniform token[] xformOpOrder = ["xformOp:translate"]'))),
             ("{d}/scene.usda", "prim /Moved", "transform contains NaN")),
        Case("material_nan_diffuse", lambda d: render(stage(d, material("        color3f inputs:diffuseColor = (nan, 0.5, 0.5)"))),
             ("{d}/scene.usda", "material /Mat", "inputs:diffuseColor", "nan", "must be finite")),
    ]


def _lights() -> list[Case]:
    sphere = "    float inputs:radius = 0.1\n"
    return [
        Case("light_negative_intensity", lambda d: lit_triangle(d, light("SphereLight", sphere + "    float inputs:intensity = -5")),
             ("{d}/scene.usda", "light /Lamp", "inputs:intensity", "-5", ">= 0")),
        Case("light_nan_intensity", lambda d: lit_triangle(d, light("SphereLight", sphere + "    float inputs:intensity = nan")),
             ("{d}/scene.usda", "light /Lamp", "inputs:intensity", "nan")),
        Case("light_inf_exposure", lambda d: lit_triangle(d, light("DistantLight", "    float inputs:exposure = inf")),
             ("{d}/scene.usda", "light /Lamp", "inputs:exposure", "finite")),
        Case("light_negative_color", lambda d: lit_triangle(d, light("DomeLight", "    color3f inputs:color = (1, -1, 1)")),
             ("{d}/scene.usda", "light /Lamp", "inputs:color", ">= 0")),
        Case("sphere_light_zero_radius", lambda d: lit_triangle(d, light("SphereLight", "    float inputs:radius = 0\n    float inputs:intensity = 10")),
             ("{d}/scene.usda", "light /Lamp", "inputs:radius", "> 0", "treatAsPoint")),
        Case("sphere_light_negative_radius", lambda d: lit_triangle(d, light("SphereLight", "    float inputs:radius = -0.5")),
             ("{d}/scene.usda", "light /Lamp", "inputs:radius", "> 0")),
        Case("disk_light_negative_radius", lambda d: lit_triangle(d, light("DiskLight", "    float inputs:radius = -1")),
             ("{d}/scene.usda", "light /Lamp", "inputs:radius", "> 0")),
        Case("rect_light_zero_width", lambda d: lit_triangle(d, light("RectLight", "    float inputs:width = 0")),
             ("{d}/scene.usda", "light /Lamp", "inputs:width", "> 0")),
        Case("distant_light_nan_angle", lambda d: lit_triangle(d, light("DistantLight", "    float inputs:angle = nan")),
             ("{d}/scene.usda", "light /Lamp", "inputs:angle")),
        Case("distant_light_angle_over_180", lambda d: lit_triangle(d, light("DistantLight", "    float inputs:angle = 270")),
             ("{d}/scene.usda", "light /Lamp", "inputs:angle", "180")),
    ]


def _cameras() -> list[Case]:
    return [
        Case("camera_zero_focal_length", lambda d: render(stage(d, TRIANGLE, camera=camera("    float focalLength = 0"))),
             ("{d}/scene.usda", "camera /Shot", "focalLength 0", "must be positive")),
        Case("camera_near_beyond_far", lambda d: render(stage(d, TRIANGLE, camera=camera("    float2 clippingRange = (100, 1)"))),
             ("{d}/scene.usda", "camera /Shot", "clippingRange", "near")),
        Case("camera_near_zero", lambda d: render(stage(d, TRIANGLE, camera=camera("    float2 clippingRange = (0, 100)"))),
             ("{d}/scene.usda", "camera /Shot", "clippingRange")),
        Case("camera_nan_transform", lambda d: render(stage(d, TRIANGLE, camera=camera("    float focalLength = 50", translate="(0, nan, 10)"))),
             ("{d}/scene.usda", "/Shot", "transform contains NaN")),
    ]


def _instancer(proto_indices: str, positions: str = "[(0, 0, 0), (1, 0, 0)]") -> str:
    return f"""
def PointInstancer "Inst"
{{
    point3f[] positions = {positions}
    int[] protoIndices = {proto_indices}
    rel prototypes = [</Inst/Box>]
    def Cube "Box"
    {{
        double size = 0.5
    }}
}}
"""


def _profiles() -> list[Case]:
    return [
        Case("profile_missing", lambda d: render_builtin(d, "--profile", str(d / "absent.toml")), ("{d}/absent.toml", "no such")),
        Case("profile_is_a_directory", lambda d: (d / "prof.toml").mkdir() or render_builtin(d, "--profile", str(d / "prof.toml")),
             ("{d}/prof.toml", "is a directory")),
        Case("profile_not_toml", lambda d: profile(d, "[shadows\ntechnique = pcss\n"), ("{d}/profile.toml", "not valid TOML")),
        Case("profile_not_utf8", lambda d: profile(d, b"\xff\xfe[\x00s\x00"), ("{d}/profile.toml", "not a text file")),
        Case("profile_unknown_group", lambda d: profile(d, "[shadowz]\ntechnique = \"pcss\"\n"),
             ("{d}/profile.toml", "shadowz", "unknown settings group", "shadows")),
        Case("profile_unknown_key", lambda d: profile(d, "[ao]\nradiuss = 0.3\n"), ("{d}/profile.toml", "ao.radiuss", "unknown setting", "radius")),
        Case("profile_unknown_top_level_key", lambda d: profile(d, "supersampling = 2\n"), ("{d}/profile.toml", "supersampling", "unknown setting")),
        Case("profile_wrong_type_string", lambda d: profile(d, "[ao]\nsamples = \"many\"\n"), ("{d}/profile.toml", "ao.samples", "expected an integer")),
        Case("profile_wrong_type_bool", lambda d: profile(d, "[pcf]\ntaps = true\n"), ("{d}/profile.toml", "pcf.taps", "expected an integer")),
        Case("profile_wrong_type_table", lambda d: profile(d, "shadows = 3\n"), ("{d}/profile.toml", "shadows", "expected a table")),
        Case("profile_wrong_length_colour", lambda d: profile(d, "[shading]\nambient_color = [1, 2]\n"),
             ("{d}/profile.toml", "shading.ambient_color", "3 numbers")),
        Case("profile_out_of_range", lambda d: profile(d, "[ao]\nradius = -1.0\n"), ("{d}/profile.toml", "ao.radius", "positive")),
        Case("profile_nan", lambda d: profile(d, "[pcf]\nradius = nan\n"), ("{d}/profile.toml", "pcf.radius", "finite")),
        Case("profile_inf", lambda d: profile(d, "[pcss]\nmax_radius = inf\n"), ("{d}/profile.toml", "pcss.max_radius", "finite")),
        Case("profile_unknown_technique", lambda d: profile(d, "[shadows]\ntechnique = \"vsm\"\n"),
             ("{d}/profile.toml", "shadows.technique", "pcss")),
    ]


def _build_args(d: Path, *more: str) -> list[str]:
    return ["references", "build", "box_on_plane", "--root", str(d / "refs"), "--aov", "visibility", "--force", *more]


def _options() -> list[Case]:
    return [
        Case("option_subdiv_level_negative", lambda d: render_builtin(d) + ["--subdiv-level", "-1"], ("--subdiv-level", "-1", "0 to 5")),
        Case("option_subdiv_level_huge", lambda d: render_builtin(d) + ["--subdiv-level", "9"], ("--subdiv-level", "9", "0 to 5")),
        Case("option_width_huge", lambda d: render_builtin(d) + ["--width", "100000"], ("--width", "100000", "8192")),
        Case("option_height_zero", lambda d: render_builtin(d) + ["--height", "0"], ("--height", "0", "[1, 8192]")),
        Case("option_too_many_pixels", lambda d: render_builtin(d) + ["--width", "8192", "--height", "8192"],
             ("--width", "--height", "8192x8192", "pixels")),
        Case("option_supersample_too_many_pixels", lambda d: render_builtin(d) + ["--width", "4096", "--height", "4096", "--supersample", "2"],
             ("--supersample", "pixels")),
        Case("option_width_not_a_number", lambda d: render_builtin(d) + ["--width", "wide"], ("--width", "invalid int value", "'wide'", "rtcompare render --help")),
        Case("option_supersample_zero", lambda d: render_builtin(d) + ["--supersample", "0"], ("--supersample", "[1, 8]")),
        Case("option_unknown_choice", lambda d: render_builtin(d) + ["--shadows", "vsm"], ("--shadows", "vsm", "pcss")),
        Case("option_unknown", lambda d: render_builtin(d) + ["--frobnicate"], ("--frobnicate", "unrecognized")),
        Case("option_missing_out", lambda d: ["render", "box_on_plane"], ("--out", "required")),
        Case("option_unknown_command", lambda d: ["paint", "box_on_plane"], ("paint", "invalid choice")),
        Case("option_references_width_huge", lambda d: _build_args(d, "--width", "100000"), ("--width", "100000", "8192")),
        Case("option_references_spp_zero", lambda d: _build_args(d, "--spp", "0"), ("--spp", ">= 2")),
        Case("option_references_negative_seed", lambda d: _build_args(d, "--seed", "-1"), ("--seed", "-1")),
        Case("option_references_unknown_sampler", lambda d: _build_args(d, "--sampler", "sobol"), ("--sampler", "sobol", "multijitter")),
        Case("option_thresholds_negative_margin", lambda d: ["thresholds", "update", "--file", str(d / "t.toml"), "--margin-ssim", "-1"],
             ("--margin-ssim", "-1", ">= 0")),
        Case("option_thresholds_nan_margin", lambda d: ["thresholds", "update", "--file", str(d / "t.toml"), "--margin-psnr", "nan"],
             ("--margin-psnr", "nan", "finite")),
        Case("option_references_unknown_aov",
             lambda d: ["references", "build", "box_on_plane", "--root", str(d / "refs"), "--aov", "bogus"], ("--aov", "bogus", "visibility")),
    ]


def _tune_args(d: Path, *more: str) -> list[str]:
    return ["tune", "--effect", "shadows", "--technique", "pcss", "--scenes", "box_on_plane", "--quiet",
            "--references", str(d / "refs"), "--out", str(d / "tuned.toml"), *more]


def _tune() -> list[Case]:
    def swap(d: Path, option: str, value: str) -> list[str]:
        args = _tune_args(d)
        args[args.index(option) + 1] = value
        return args

    return [
        Case("tune_unknown_effect", lambda d: swap(d, "--effect", "glow"), ("--effect", "glow", "shadows")),
        Case("tune_unknown_technique", lambda d: swap(d, "--technique", "vsm"), ("--technique", "vsm", "pcss")),
        Case("tune_no_search_space", lambda d: swap(d, "--effect", "full"), ("--effect full --technique pcss", "no search space", "shadows/pcss")),
        Case("tune_unknown_scene", lambda d: swap(d, "--scenes", "box_on_plan"), ("--scenes", "box_on_plan", "built-in")),
        Case("tune_holdout_is_a_tuning_scene", lambda d: _tune_args(d, "--holdout", "box_on_plane"), ("--scenes/--holdout", "box_on_plane", "twice")),
        Case("tune_trials_zero", lambda d: _tune_args(d, "--trials", "0"), ("--trials 0", ">= 1")),
        Case("tune_trials_not_a_number", lambda d: _tune_args(d, "--trials", "many"), ("--trials", "invalid int value", "'many'")),
        Case("tune_workers_more_than_trials", lambda d: _tune_args(d, "--trials", "2", "--workers", "3"), ("--workers 3", "--trials 2")),
        Case("tune_metric_unknown", lambda d: _tune_args(d, "--metric", "lpips"), ("--metric", "lpips", "ssim, psnr, both")),
        Case("tune_storage_malformed", lambda d: _tune_args(d, "--storage", "not a url"), ("--storage", "not a url", "sqlite:///")),
        Case("tune_storage_unknown_database", lambda d: _tune_args(d, "--storage", "nosuchdb://u:secret@host/db"), ("--storage", "nosuchdb", "no database driver")),
        Case("tune_storage_sqlite_folder_missing", lambda d: _tune_args(d, "--storage", f"sqlite:///{d}/nowhere/s.db"), ("--storage", "{d}/nowhere", "does not exist")),
        Case("tune_out_not_toml", lambda d: swap(d, "--out", str(d / "tuned.txt")), ("--out", "{d}/tuned.txt", ".toml")),
        Case("thresholds_profile_missing", lambda d: ["thresholds", "check", "box_on_plane", "--file", str(d / "t.toml"), "--profile", str(d / "p.toml")],
             ("{d}/p.toml", "no such settings file")),
        Case("tune_profile_missing", lambda d: _tune_args(d, "--profile", str(d / "base.toml")), ("{d}/base.toml", "no such settings file")),
    ]


def _outputs() -> list[Case]:
    return [
        Case("out_under_a_regular_file", lambda d: render_builtin(d)[:3] + [str(_regular_file(d) / "sub")] + render_builtin(d)[4:],
             ("{d}/a_file", "not a folder", "--out")),
        Case("out_is_a_regular_file", lambda d: render_builtin(d)[:3] + [str(_regular_file(d))] + render_builtin(d)[4:],
             ("{d}/a_file", "not a folder", "--out")),
        Case("out_under_proc", lambda d: render_builtin(d)[:3] + ["/proc/rtcompare-cannot-write-here"] + render_builtin(d)[4:],
             ("/proc/rtcompare-cannot-write-here", "--out")),
        Case("out_previous_file_where_a_folder_goes", lambda d: render_builtin(d)[:3] + [str(d / "out" / "display.png")] + render_builtin(d)[4:],
             ("{d}/out/display.png", "not a folder", "--out")),
        Case("report_out_under_a_regular_file",
             lambda d: ["report", "box_on_plane", "--out", str(_regular_file(d) / "report"), "--no-progress"],
             ("{d}/a_file", "not a folder", "--out")),
        Case("references_root_under_a_regular_file",
             lambda d: ["references", "build", "box_on_plane", "--root", str(_regular_file(d) / "refs"), "--aov", "visibility"],
             ("{d}/a_file", "not a folder", "--root")),
    ]


def _names() -> list[Case]:
    def dotdot(d: Path) -> list[str]:
        p = stage(d, TRIANGLE, name="..")  # the file "...usda", whose stem is ".."
        return ["references", "build", str(p), "--root", str(d / "refs"), "--aov", "visibility", "--spp", "4"]

    return [
        Case("name_dotdot_as_reference_folder", dotdot, ("{d}/...usda", "'..'", "rename")),
    ]


def _environment() -> list[Case]:
    egl = ("cannot create an OpenGL", EGL_PACKAGES)
    llvm_build = lambda d: ["references", "build", "box_on_plane", "--root", str(d / "refs"), "--aov", "visibility",  # noqa: E731
                            "--spp", "4", "--width", "8", "--height", "8", "--force"]
    force_llvm = {"RTCOMPARE_MITSUBA_VARIANT": "llvm_ad_rgb"}

    def fake_llvm(d: Path) -> list[str]:
        (d / "libLLVM-19.so").write_bytes(b"\x7fELF but not really a library\n")
        return llvm_build(d)

    def other_library(d: Path) -> list[str]:
        import shutil

        import _ctypes  # a real shared library that is not LLVM, under LLVM's name

        shutil.copyfile(_ctypes.__file__, d / "libLLVM-19.so.1")
        return llvm_build(d)

    def no_llvm_dir(d: Path) -> list[str]:
        (d / "libs").mkdir()
        (d / "libs" / "libLLVM-15.so.1").write_bytes(b"too old\n")
        return llvm_build(d)

    def mesa_env(**extra):
        env = dict(extra)
        if _mesa_vendor_json():
            env["__EGL_VENDOR_LIBRARY_FILENAMES"] = _mesa_vendor_json()
        return env

    return [
        Case("env_no_libegl", render_builtin, egl + ("/nonexistent/libEGL.so.1",), env={"GLCONTEXT_LINUX_LIBEGL": "/nonexistent/libEGL.so.1"}),
        Case("env_no_libgl", render_builtin, egl, env={"GLCONTEXT_LINUX_LIBGL": "/nonexistent/libGL.so.1"}),
        Case("env_no_egl_vendor", render_builtin, egl, env={"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"}),
        # Mesa up to 23 loads its software driver from LIBGL_DRIVERS_PATH/swrast_dri.so; from 24
        # (bookworm-backports' 25.0, which tools/system-deps.sh installs) it is linked into
        # libEGL_mesa's libgallium, whose driver cannot be found when GALLIUM_DRIVER names none it has.
        Case("env_no_mesa_dri_driver", render_builtin, egl, env=mesa_env(LIBGL_DRIVERS_PATH="/nonexistent/dri", GALLIUM_DRIVER="nonexistent"), skip=_need_mesa),
        Case("env_gl_too_old", render_builtin, ("OpenGL 4.0",) + (EGL_PACKAGES,), env=mesa_env(MESA_GL_VERSION_OVERRIDE="3.2"), skip=_need_mesa),
        # 3.3 was enough before the lighting pass's textureGather (#version 400 core)
        Case("env_gl_33", render_builtin, ("OpenGL 4.0",) + (EGL_PACKAGES,), env=mesa_env(MESA_GL_VERSION_OVERRIDE="3.3"), skip=_need_mesa),
        Case("env_llvm_path_missing", llvm_build, ("DRJIT_LIBLLVM_PATH", "/nonexistent/libLLVM-19.so", LLVM_PACKAGE),
             env={"DRJIT_LIBLLVM_PATH": "/nonexistent/libLLVM-19.so", **force_llvm}),
        Case("env_llvm_path_too_old", llvm_build, ("DRJIT_LIBLLVM_PATH", "LLVM 15", LLVM_PACKAGE),
             env={"DRJIT_LIBLLVM_PATH": "/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1", **force_llvm}),
        Case("env_llvm_path_not_a_library", fake_llvm, ("DRJIT_LIBLLVM_PATH", "{d}/libLLVM-19.so", LLVM_PACKAGE),
             env={"DRJIT_LIBLLVM_PATH": "{d}/libLLVM-19.so", **force_llvm}),
        Case("env_llvm_path_wrong_library", other_library, ("DRJIT_LIBLLVM_PATH", "{d}/libLLVM-19.so.1", "not libLLVM", LLVM_PACKAGE),
             env={"DRJIT_LIBLLVM_PATH": "{d}/libLLVM-19.so.1", **force_llvm}),
        Case("env_no_llvm_installed", no_llvm_dir, ("libLLVM >= 16", "{d}/libs", LLVM_PACKAGE),
             env={"RTCOMPARE_LLVM_DIRS": "{d}/libs", **force_llvm}),
        Case("env_unknown_mitsuba_variant", llvm_build, ("RTCOMPARE_MITSUBA_VARIANT", "scalar_bogus"), env={"RTCOMPARE_MITSUBA_VARIANT": "scalar_bogus"}),
    ]


CASES: list[Case] = [*_scene_files(), *_meshes(), *_lights(), *_cameras(), *_profiles(), *_options(), *_tune(), *_outputs(), *_names(), *_environment()]

assert len({c.id for c in CASES}) == len(CASES), "duplicate case ids"
