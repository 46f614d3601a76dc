"""Primvar readers feeding the diffuse colour become per-vertex colour (issue 10, item 5).

A ``UsdPrimvarReader_float3`` (float4, float) connected to UsdPreviewSurface
``diffuseColor`` — or a MaterialX ``geompropvalue`` feeding ``base_color`` — replaces the
constant with the primvar's value, in every interpolation; both renderers read it as
``Mesh.colors`` (times the material's white factor).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
import pytest

from rtcompare.scene import fingerprint as fp
from rtcompare.scene.usd import load_scene as _load_scene

load_scene = partial(_load_scene, rig="none")

CORNERS = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)]

STAGE = """#usda 1.0
(
    metersPerUnit = 1
    upAxis = "Y"
)
def Xform "W"
{{
    def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
    {{
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
        uniform token subdivisionScheme = "{scheme}"
        {primvar}
        rel material:binding = </W/M>
    }}
    def Material "M"
    {{
        token outputs:surface.connect = </W/M/S.outputs:surface>
        def Shader "S"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = (0.5, 0.5, 0.5)
            color3f inputs:diffuseColor.connect = </W/M/R.outputs:result>
            float inputs:roughness = 1
            float inputs:ior = 1
            token outputs:surface
        }}
        def Shader "R"
        {{
            uniform token info:id = "{reader}"
            string inputs:varname = "{varname}"
            {fallback}
            float3 outputs:result
        }}
    }}
}}
def SphereLight "Key"
{{
    float inputs:radius = 0.1
    float inputs:intensity = 200
    double3 xformOp:translate = (0, 1.5, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Camera "Cam"
{{
    float focalLength = 40
    float horizontalAperture = 20.955
    float verticalAperture = 20.955
    double3 xformOp:translate = (0, 3.5, 0)
    float3 xformOp:rotateXYZ = (-90, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
}}
"""


def _colors(values) -> str:
    return ", ".join(f"({r}, {g}, {b})" for r, g, b in values)


def stage(tmp_path: Path, *, interp="vertex", values=CORNERS, name="displayColor", varname="displayColor",
          reader="UsdPrimvarReader_float3", scheme="none", fallback="", primvar: str | None = None) -> Path:
    if primvar is None:
        primvar = f'color3f[] primvars:{name} = [{_colors(values)}] (interpolation = "{interp}")'
    path = tmp_path / "vc.usda"
    path.write_text(STAGE.format(primvar=primvar, reader=reader, varname=varname, scheme=scheme, fallback=fallback))
    return path


def _by_position(mesh) -> dict:
    return {tuple(np.round(p, 4)): tuple(np.round(c, 4)) for p, c in zip(mesh.positions, mesh.colors)}


def test_vertex_display_color_replaces_the_constant_diffuse(tmp_path):
    scene = load_scene(stage(tmp_path))
    (mesh,) = scene.meshes
    assert scene.materials[mesh.material].diffuse_color == (1.0, 1.0, 1.0)  # the reader replaces 0.5
    assert mesh.colors.shape == (4, 3) and mesh.colors.dtype == np.float32
    got = _by_position(mesh)
    pts = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
    assert got == {tuple(float(x) for x in p): tuple(float(x) for x in c) for p, c in zip(pts, CORNERS)}
    assert not [w for w in scene.warnings if "primvar" in w]


def test_face_varying_uniform_and_constant_interpolations(tmp_path):
    fv = load_scene(stage(tmp_path, interp="faceVarying")).meshes[0]
    # faceVarying: one vertex per corner, the corners' colours in authored order (fan 0-1-2, 0-2-3)
    assert len(fv.positions) == 6
    assert set(_by_position(fv).values()) == {tuple(map(float, c)) for c in CORNERS}
    uni = load_scene(stage(tmp_path, interp="uniform", values=[(0.25, 0.5, 0.75)])).meshes[0]
    assert np.allclose(uni.colors, [0.25, 0.5, 0.75])
    const = load_scene(stage(tmp_path, interp="constant", values=[(0.1, 0.2, 0.3)])).meshes[0]
    assert np.allclose(const.colors, [0.1, 0.2, 0.3]) and len(const.colors) == len(const.positions)


def test_a_named_primvar_through_a_float4_reader(tmp_path):
    primvar = 'float4[] primvars:tint = [(1, 0, 0, 9), (0, 1, 0, 9), (0, 0, 1, 9), (1, 1, 1, 9)] (interpolation = "vertex")'
    mesh = load_scene(stage(tmp_path, primvar=primvar, varname="tint", reader="UsdPrimvarReader_float4")).meshes[0]
    assert sorted(_by_position(mesh).values()) == sorted(tuple(map(float, c)) for c in CORNERS)  # w dropped


def test_a_missing_primvar_uses_the_fallback_and_names_the_prim(tmp_path):
    scene = load_scene(stage(tmp_path, primvar="", fallback="float3 inputs:fallback = (0.2, 0.3, 0.4)"))
    assert np.allclose(scene.meshes[0].colors, [0.2, 0.3, 0.4])
    (w,) = [w for w in scene.warnings if "fallback" in w]
    assert "/W/Quad" in w and "displayColor" in w and "0.2, 0.3, 0.4" in w


def test_a_subdivided_mesh_refines_its_colours(tmp_path):
    scene = load_scene(stage(tmp_path, scheme="catmullClark"), subdiv_level=2)
    mesh = scene.meshes[0]
    assert mesh.colors.shape == (len(mesh.positions), 3) and len(mesh.positions) > 4
    # vertex data is smoothed like the points: every refined colour is a convex mix of the corners
    assert mesh.colors.min() >= -1e-6 and mesh.colors.max() <= 1 + 1e-6
    centre = np.argmin(np.linalg.norm(mesh.positions - mesh.positions.mean(0), axis=1))
    assert np.allclose(mesh.colors[centre], np.mean(CORNERS, axis=0), atol=1e-5)


def test_a_material_less_mesh_shows_its_varying_display_color(tmp_path):
    path = tmp_path / "bare.usda"
    path.write_text(f"""#usda 1.0
def Mesh "Quad"
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
    uniform token subdivisionScheme = "none"
    color3f[] primvars:displayColor = [{_colors(CORNERS)}] (interpolation = "vertex")
}}
""")
    scene = load_scene(path)
    mesh = scene.meshes[0]
    assert scene.materials[mesh.material].diffuse_color == (1.0, 1.0, 1.0)
    assert sorted(_by_position(mesh).values()) == sorted(tuple(map(float, c)) for c in CORNERS)


def test_materialx_geompropvalue_base_color(tmp_path):
    (tmp_path / "looks.mtlx").write_text("""<?xml version="1.0"?>
<materialx version="1.38">
  <geompropvalue name="vc" type="color3">
    <input name="geomprop" type="string" value="displayColor" />
  </geompropvalue>
  <standard_surface name="S" type="surfaceshader">
    <input name="base" type="float" value="0.5" />
    <input name="base_color" type="color3" nodename="vc" />
  </standard_surface>
  <surfacematerial name="VC" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="S" />
  </surfacematerial>
</materialx>
""")
    path = tmp_path / "mx.usda"
    path.write_text(f"""#usda 1.0
def Scope "MaterialX" (references = [@./looks.mtlx@</MaterialX>])
{{
}}
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
    uniform token subdivisionScheme = "none"
    color3f[] primvars:displayColor = [{_colors(CORNERS)}] (interpolation = "vertex")
    rel material:binding = </MaterialX/Materials/VC>
}}
""")
    scene = load_scene(path)
    mesh = scene.meshes[0]
    assert scene.materials[mesh.material].diffuse_color == pytest.approx((0.5, 0.5, 0.5))  # base × white
    assert sorted(_by_position(mesh).values()) == sorted(tuple(map(float, c)) for c in CORNERS)
    assert not [w for w in scene.warnings if "geompropvalue" in w]


def test_colours_enter_the_fingerprint_and_the_derived_hash(tmp_path):
    a = load_scene(stage(tmp_path))
    b = load_scene(stage(tmp_path, values=[(1, 0, 0), (0, 1, 0), (0, 0, 1), (0.5, 0.5, 0.5)]))
    diff = fp.diff_fingerprints(fp.fingerprint(a), fp.fingerprint(b))
    assert any("color" in d for d in diff), diff
    assert a.derived_hash() != b.derived_hash()
    assert a.content_hash() != b.content_hash()  # the layer's bytes changed


def test_mitsuba_reads_the_colours_as_a_vertex_attribute(tmp_path):
    pytest.importorskip("mitsuba")
    from rtcompare.reference.convert import to_mitsuba

    ms = to_mitsuba(load_scene(stage(tmp_path)), 16, 16)
    (shape,) = [s for s in ms.geometry.shapes()]
    assert shape.has_attribute("vertex_color")
    col = np.asarray(shape.attribute_buffer("vertex_color")).reshape(-1, 3)
    assert sorted(map(tuple, np.round(col, 4))) == sorted(tuple(map(float, c)) for c in CORNERS)


@pytest.mark.gl
@pytest.mark.mitsuba
def test_gl_and_reference_agree_on_a_vertex_coloured_quad(tmp_path):
    from gl_helpers import require_gl

    require_gl()
    from rtcompare.gl import render_gl
    from rtcompare.metrics import masked_psnr
    from rtcompare.reference.render import render_reference
    from rtcompare.settings import RenderSettings

    scene = load_scene(stage(tmp_path))
    settings = RenderSettings().replace(**{"shadows.technique": "none", "ao.technique": "none"})
    size = 48
    out = render_gl(scene, settings, size, size)
    gl = out.aovs["shading"].astype(np.float64)
    ref = render_reference(scene, "shading", size, size, settings, spp=64, seed=5).image.astype(np.float64)
    mask = out.aovs["mask"].reshape(size, size) > 0.5 if "mask" in out.aovs else None
    peak = float(ref.max())
    psnr = masked_psnr(gl, ref, mask, data_range=peak, channel_axis=2)
    assert psnr >= 40.0, f"shading PSNR {psnr:.1f} dB"
    # the quad fills the frame (image right = +x, top = -z): each corner shows its vertex's hue
    assert mask is not None and mask.all()
    n = size // 8
    corner = {"bottom-left red": (gl[-n:, :n], 0), "bottom-right green": (gl[-n:, -n:], 1), "top-right blue": (gl[:n, -n:], 2)}
    for what, (block, channel) in corner.items():
        mean = block.reshape(-1, 3).mean(0)
        assert mean[channel] > 3 * np.delete(mean, channel).max(), (what, mean)
    top_left = gl[:n, :n].reshape(-1, 3).mean(0)  # white
    assert top_left.min() > 0.5 * top_left.max(), top_left


def test_a_non_finite_colour_is_an_error_naming_the_prim(tmp_path):
    from rtcompare.errors import SceneError

    with pytest.raises(SceneError, match=r"/W/Quad: primvar displayColor values contain NaN or inf"):
        load_scene(stage(tmp_path, values=[(1, 0, 0), (0, "nan", 0), (0, 0, 1), (1, 1, 1)]))
