"""USD loader: UsdPreviewSurface materials and UsdUVTexture textures."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from rtcompare.color import srgb_decode
from rtcompare.scene import Texture
from rtcompare.scene.textures import TextureCache
from functools import partial

from rtcompare.scene.usd import load_scene as _load_scene

# These tests check the USD -> Scene conversion itself, without the evaluation rig
# (a stage without lights would get one; tests/test_rig.py covers the rig).
load_scene = partial(_load_scene, rig="none")

from usd_helpers import write_stage

QUAD_PTS = "[(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]"


def quad(name: str, material: str | None, st_name: str = "st", extra: str = "") -> str:
    binding = f"    rel material:binding = <{material}>\n" if material else ""
    return f"""
def Mesh "{name}" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = {QUAD_PTS}
    texCoord2f[] primvars:{st_name} = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
{binding}{extra}
}}
"""


def material(name: str, surface_inputs: str, textures: str = "", varname: str = "st", interface: str = "") -> str:
    return f"""
def Material "{name}"
{{
{interface}
    token outputs:surface.connect = </{name}/PS.outputs:surface>
    def Shader "PS"
    {{
        uniform token info:id = "UsdPreviewSurface"
{surface_inputs}
        token outputs:surface
    }}
    def Shader "Reader"
    {{
        uniform token info:id = "UsdPrimvarReader_float2"
        token inputs:varname = "{varname}"
        float2 outputs:result
    }}
{textures}
}}
"""


def texture_node(mat: str, name: str, file: str, extra: str = "") -> str:
    return f"""
    def Shader "{name}"
    {{
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @{file}@
        float2 inputs:st.connect = </{mat}/Reader.outputs:result>
{extra}
        float outputs:r
        float outputs:g
        float outputs:b
        float outputs:a
        float3 outputs:rgb
    }}
"""


def _png(path, array_u8):
    Image.fromarray(np.asarray(array_u8, dtype=np.uint8)).save(path)
    return path


@pytest.fixture
def rgba_png(tmp_path):
    """2×2 RGBA image with distinct channels: R = 0/64/128/255, G = 255 - R, B = 32, A = 0/255."""
    r = np.array([[0, 64], [128, 255]])
    a = np.array([[0, 255], [255, 0]])
    img = np.stack([r, 255 - r, np.full_like(r, 32), a], -1)
    return _png(tmp_path / "rgba.png", img), img / 255.0


def _mat(scene, name):
    return next(m for m in scene.materials if m.name == name)


# --------------------------------------------------------------------------- texture decoding


def test_normal_map_scale_and_bias_are_applied(tmp_path, rgba_png):
    _, img = rgba_png
    tex = texture_node("Mat", "NormalTex", "./rgba.png", """        float4 inputs:scale = (2, -2, 2, 2)
        float4 inputs:bias = (-1, 1, -1, -1)
        token inputs:sourceColorSpace = "raw" """)
    body = material("Mat", "        normal3f inputs:normal.connect = </Mat/NormalTex.outputs:rgb>", tex) + quad("Q", "/Mat")
    scene = load_scene(write_stage(tmp_path, body))
    n = _mat(scene, "/Mat").normal
    assert isinstance(n, Texture) and n.shape == (2, 2, 3) and n.color_space == "raw"
    expect = img[:, :, :3] * np.array([2, -2, 2]) + np.array([-1, 1, -1])
    assert np.allclose(n.data, expect, atol=1e-6)


@pytest.mark.parametrize("space, expect", [
    ("raw", "raw"),
    ("sRGB", "sRGB"),
    ("auto", "sRGB"),  # 8-bit RGB(A): sRGB
    (None, "sRGB"),    # unauthored = auto
])
def test_source_color_space(tmp_path, rgba_png, space, expect):
    _, img = rgba_png
    extra = f'        token inputs:sourceColorSpace = "{space}"' if space else ""
    tex = texture_node("Mat", "T", "./rgba.png", extra)
    body = material("Mat", "        color3f inputs:diffuseColor.connect = </Mat/T.outputs:rgb>", tex) + quad("Q", "/Mat")
    d = _mat(load_scene(write_stage(tmp_path, body)), "/Mat").diffuse_color
    assert d.color_space == expect
    want = srgb_decode(img[:, :, :3]) if expect == "sRGB" else img[:, :, :3]
    assert np.allclose(d.data, want, atol=1e-6)


def test_auto_color_space_of_a_single_channel_image_is_raw(tmp_path):
    _png(tmp_path / "grey.png", np.array([[0, 128], [200, 255]]))
    tex = texture_node("Mat", "T", "./grey.png")
    body = material("Mat", "        float inputs:roughness.connect = </Mat/T.outputs:r>", tex) + quad("Q", "/Mat")
    r = _mat(load_scene(write_stage(tmp_path, body)), "/Mat").roughness
    assert r.color_space == "raw" and r.shape == (2, 2, 1)
    assert np.allclose(r.data[:, :, 0], np.array([[0, 128], [200, 255]]) / 255.0, atol=1e-6)


def test_channel_outputs_select_r_g_b_a_rgb(tmp_path, rgba_png):
    _, img = rgba_png
    tex = texture_node("Mat", "T", "./rgba.png", '        token inputs:sourceColorSpace = "raw"')
    inputs = """        color3f inputs:diffuseColor.connect = </Mat/T.outputs:rgb>
        float inputs:metallic.connect = </Mat/T.outputs:b>
        float inputs:roughness.connect = </Mat/T.outputs:g>
        float inputs:opacity.connect = </Mat/T.outputs:a>
        float inputs:opacityThreshold = 0.5
        color3f inputs:emissiveColor.connect = </Mat/T.outputs:r>"""
    m = _mat(load_scene(write_stage(tmp_path, material("Mat", inputs, tex) + quad("Q", "/Mat"))), "/Mat")
    assert np.allclose(m.diffuse_color.data, img[:, :, :3], atol=1e-6)
    assert m.metallic.channels == "b" and np.allclose(m.metallic.data[:, :, 0], img[:, :, 2], atol=1e-6)
    assert m.roughness.channels == "g" and np.allclose(m.roughness.data[:, :, 0], img[:, :, 1], atol=1e-6)
    assert m.opacity.channels == "a" and np.allclose(m.opacity.data[:, :, 0], img[:, :, 3], atol=1e-6)
    # A single channel feeding a colour input is replicated to RGB.
    assert m.emissive_color.shape == (2, 2, 3) and np.allclose(m.emissive_color.data, img[:, :, :1], atol=1e-6)
    assert m.has_cutout and m.opacity_threshold == 0.5
    assert set(m.textures) == {"diffuse_color", "metallic", "roughness", "opacity", "emissive_color"}


def test_alpha_of_an_rgb_image_is_one(tmp_path):
    _png(tmp_path / "rgb.png", np.zeros((2, 2, 3)))
    tex = texture_node("Mat", "T", "./rgb.png")
    body = material("Mat", "        float inputs:opacity.connect = </Mat/T.outputs:a>", tex) + quad("Q", "/Mat")
    o = _mat(load_scene(write_stage(tmp_path, body)), "/Mat").opacity
    assert np.allclose(o.data, 1.0)


def test_float_exr_texture_is_read_raw(tmp_path):
    from rtcompare.imageio import write_exr

    data = np.array([[[0.5, 2.0, 4.0], [0.0, 0.25, 8.0]]], dtype=np.float32)
    write_exr(tmp_path / "hdr.exr", data)
    tex = texture_node("Mat", "T", "./hdr.exr")
    body = material("Mat", "        color3f inputs:emissiveColor.connect = </Mat/T.outputs:rgb>", tex) + quad("Q", "/Mat")
    e = _mat(load_scene(write_stage(tmp_path, body)), "/Mat").emissive_color
    assert e.color_space == "raw" and np.allclose(e.data, data)


def test_wrap_modes_and_uv_set(tmp_path, rgba_png):
    tex = texture_node("Mat", "T", "./rgba.png", """        token inputs:wrapS = "clamp"
        token inputs:wrapT = "mirror" """)
    tex2 = texture_node("Mat", "T2", "./rgba.png", """        token inputs:wrapS = "black"
        token inputs:wrapT = "useMetadata" """)
    inputs = """        color3f inputs:diffuseColor.connect = </Mat/T.outputs:rgb>
        float inputs:roughness.connect = </Mat/T2.outputs:r>"""
    body = material("Mat", inputs, tex + tex2, varname="uvmap") + quad("Q", "/Mat", st_name="uvmap")
    scene = load_scene(write_stage(tmp_path, body))
    m = _mat(scene, "/Mat")
    assert (m.diffuse_color.wrap_s, m.diffuse_color.wrap_t) == ("clamp", "mirror")
    assert (m.roughness.wrap_s, m.roughness.wrap_t) == ("black", "repeat")
    assert m.diffuse_color.uv_set == "uvmap"
    # The mesh's texture coordinates come from the primvar the material reads.
    assert scene.meshes[0].uvs is not None


def test_each_image_is_decoded_once(tmp_path, rgba_png):
    tex = texture_node("A", "T", "./rgba.png", '        token inputs:sourceColorSpace = "sRGB"')
    a = material("A", """        color3f inputs:diffuseColor.connect = </A/T.outputs:rgb>
        float inputs:opacity.connect = </A/T.outputs:a>""", tex)
    b = material("B", "        color3f inputs:diffuseColor.connect = </B/T.outputs:rgb>",
                 texture_node("B", "T", "./rgba.png", '        token inputs:sourceColorSpace = "sRGB"'))
    body = a + b + quad("Q1", "/A") + quad("Q2", "/B")
    cache = TextureCache()
    scene = load_scene(write_stage(tmp_path, body), texture_cache=cache)
    assert cache.decode_count == 1
    # The same request (file, colour space, output, scale, bias, wrap) is one shared Texture.
    assert _mat(scene, "/A").diffuse_color is _mat(scene, "/B").diffuse_color
    # Loading again with the same cache decodes nothing new.
    load_scene(write_stage(tmp_path, body), texture_cache=cache)
    assert cache.decode_count == 1


# --------------------------------------------------------------------------- fallbacks


def test_missing_texture_warns_and_uses_the_fallback(tmp_path):
    tex = texture_node("Mat", "T", "./nope.png", "        float4 inputs:fallback = (0.25, 0.5, 0.75, 1)")
    tex += texture_node("Mat", "N", "./nope_n.png")
    inputs = """        color3f inputs:diffuseColor.connect = </Mat/T.outputs:rgb>
        float inputs:roughness = 0.3
        float inputs:roughness.connect = </Mat/N.outputs:r>
        normal3f inputs:normal.connect = </Mat/N.outputs:rgb>"""
    scene = load_scene(write_stage(tmp_path, material("Mat", inputs, tex) + quad("Q", "/Mat")))
    m = _mat(scene, "/Mat")
    assert m.diffuse_color == (0.25, 0.5, 0.75)  # the texture's authored fallback
    assert m.roughness == pytest.approx(0.3)  # no texture fallback: the surface input's own value
    assert m.normal is None  # a missing normal map is no normal map
    assert any("nope.png" in w and "fallback" in w for w in scene.warnings)
    assert any("nope_n.png" in w for w in scene.warnings)


def test_texture_that_is_not_an_image_warns_and_uses_the_fallback(tmp_path):
    (tmp_path / "fake.png").write_text("this is not a png")
    tex = texture_node("Mat", "T", "./fake.png")
    inputs = """        color3f inputs:diffuseColor = (0.1, 0.2, 0.3)
        color3f inputs:diffuseColor.connect = </Mat/T.outputs:rgb>"""
    scene = load_scene(write_stage(tmp_path, material("Mat", inputs, tex) + quad("Q", "/Mat")))
    assert _mat(scene, "/Mat").diffuse_color == pytest.approx((0.1, 0.2, 0.3))
    assert any("fake.png" in w and "not a readable image" in w for w in scene.warnings)


# --------------------------------------------------------------------------- constants, bindings


def test_constant_inputs_and_defaults(tmp_path):
    inputs = """        color3f inputs:diffuseColor = (0.8, 0.1, 0.2)
        float inputs:metallic = 1
        float inputs:roughness = 0.25
        float inputs:ior = 1.3
        int inputs:useSpecularWorkflow = 1
        color3f inputs:specularColor = (0.9, 0.8, 0.7)
        color3f inputs:emissiveColor = (2, 3, 4)"""
    m = _mat(load_scene(write_stage(tmp_path, material("Mat", inputs) + quad("Q", "/Mat"))), "/Mat")
    assert m.diffuse_color == pytest.approx((0.8, 0.1, 0.2))
    assert (m.metallic, m.roughness, m.ior) == pytest.approx((1.0, 0.25, 1.3))
    assert m.use_specular_workflow and m.specular_color == pytest.approx((0.9, 0.8, 0.7))
    assert m.emissive_color == pytest.approx((2, 3, 4))
    assert m.opacity == 1.0 and m.opacity_threshold == 0.0 and m.normal is None
    assert not m.textures


def test_interface_inputs_are_followed(tmp_path):
    interface = "    color3f inputs:tint = (0.1, 0.2, 0.3)"
    inputs = "        color3f inputs:diffuseColor.connect = </Mat.inputs:tint>"
    m = _mat(load_scene(write_stage(tmp_path, material("Mat", inputs, interface=interface) + quad("Q", "/Mat"))), "/Mat")
    assert m.diffuse_color == pytest.approx((0.1, 0.2, 0.3))


def test_unbound_meshes_use_display_color_or_the_default(tmp_path):
    body = quad("Plain", None) + quad("Coloured", None, extra='    color3f[] primvars:displayColor = [(0.9, 0.2, 0.1)] (interpolation = "constant")')
    scene = load_scene(write_stage(tmp_path, body))
    mats = {m.name: scene.materials[m.material] for m in scene.meshes}
    assert mats["/Plain"].diffuse_color == pytest.approx((0.18, 0.18, 0.18))
    assert mats["/Coloured"].diffuse_color == pytest.approx((0.9, 0.2, 0.1))


def test_translucency_without_threshold_warns(tmp_path):
    m = material("Mat", "        float inputs:opacity = 0.5")
    scene = load_scene(write_stage(tmp_path, m + quad("Q", "/Mat")))
    assert any("translucency" in w for w in scene.warnings)
    assert not _mat(scene, "/Mat").has_cutout


def test_non_preview_surface_warns(tmp_path):
    body = """
def Material "Mdl"
{
    token outputs:surface.connect = </Mdl/S.outputs:out>
    def Shader "S"
    {
        uniform token info:id = "OmniPBR"
        token outputs:out
    }
}
""" + quad("Q", "/Mdl")
    scene = load_scene(write_stage(tmp_path, body))
    assert any("/Mdl" in w and "not UsdPreviewSurface" in w for w in scene.warnings)


def test_geom_subsets_split_a_mesh_by_material(tmp_path):
    body = material("Red", "        color3f inputs:diffuseColor = (1, 0, 0)") + material("Blue", "        color3f inputs:diffuseColor = (0, 0, 1)")
    body += """
def Mesh "Two" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    int[] faceVertexCounts = [4, 3]
    int[] faceVertexIndices = [0, 1, 2, 3, 1, 4, 2]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0)]
    uniform token subdivisionScheme = "none"
    rel material:binding = </Red>
    uniform token subsetFamily:materialBind:familyType = "partition"
    def GeomSubset "Tip" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        uniform token elementType = "face"
        uniform token familyName = "materialBind"
        int[] indices = [1]
        rel material:binding = </Blue>
    }
}
"""
    scene = load_scene(write_stage(tmp_path, body))
    by_mat = {scene.materials[m.material].name: m for m in scene.meshes}
    assert set(by_mat) == {"/Red", "/Blue"}
    assert by_mat["/Red"].triangle_count == 2 and by_mat["/Blue"].triangle_count == 1
    assert scene.triangle_count == 3


def test_double_sided_meshes_mark_their_material(tmp_path):
    body = material("Mat", "") + quad("Q", "/Mat", extra="    uniform bool doubleSided = 1")
    scene = load_scene(write_stage(tmp_path, body))
    assert scene.meshes[0].double_sided and _mat(scene, "/Mat").double_sided


def test_auto_and_explicit_srgb_read_the_file_once(tmp_path, rgba_png):
    a = material("A", "        color3f inputs:diffuseColor.connect = </A/T.outputs:rgb>",
                 texture_node("A", "T", "./rgba.png", '        token inputs:sourceColorSpace = "auto"'))
    b = material("B", "        color3f inputs:diffuseColor.connect = </B/T.outputs:rgb>",
                 texture_node("B", "T", "./rgba.png", '        token inputs:sourceColorSpace = "raw"'))
    cache = TextureCache()
    scene = load_scene(write_stage(tmp_path, a + b + quad("Q1", "/A") + quad("Q2", "/B")), texture_cache=cache)
    assert cache.decode_count == 1
    assert _mat(scene, "/A").diffuse_color.color_space == "sRGB"
    assert _mat(scene, "/B").diffuse_color.color_space == "raw"


def test_textures_inside_a_usdz_package(tmp_path, rgba_png):
    from pxr import UsdUtils

    _, img = rgba_png
    tex = texture_node("Mat", "T", "./rgba.png", '        token inputs:sourceColorSpace = "raw"')
    body = material("Mat", "        color3f inputs:diffuseColor.connect = </Mat/T.outputs:rgb>", tex) + quad("Q", "/Mat")
    src = write_stage(tmp_path, body, name="packed")
    usdz = tmp_path / "out" / "packed.usdz"
    usdz.parent.mkdir()
    assert UsdUtils.CreateNewUsdzPackage(str(src), str(usdz))
    (tmp_path / "rgba.png").unlink()  # only the packaged copy is left
    scene = load_scene(usdz)
    d = _mat(scene, "/Mat").diffuse_color
    assert "[" in d.source and np.allclose(d.data, img[:, :, :3], atol=1e-6)
    assert scene.warnings == ()


def test_materialx_preview_surface_in_usdshade_reads_like_usd_preview_surface(tmp_path):
    """usdMtlx's encoding (flattened stages): outputs:mtlx:surface -> ND_UsdPreviewSurface_surfaceshader,
    its inputs connected to the Material's interface inputs."""
    body = """
def Material "Plastic"
{
    color3f inputs:diffuseColor = (0.1, 0.25, 0.8)
    float inputs:roughness = 0.325
    float inputs:metallic
    token outputs:mtlx:surface.connect = </Plastic/ND_UsdPreviewSurface_surfaceshader.outputs:surface>
    def Shader "ND_UsdPreviewSurface_surfaceshader"
    {
        uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"
        color3f inputs:diffuseColor.connect = </Plastic.inputs:diffuseColor>
        float inputs:roughness.connect = </Plastic.inputs:roughness>
        float inputs:metallic.connect = </Plastic.inputs:metallic>
        token outputs:surface
    }
}
""" + quad("Q", "/Plastic")
    scene = load_scene(write_stage(tmp_path, body))
    m = _mat(scene, "/Plastic")
    assert m.diffuse_color == pytest.approx((0.1, 0.25, 0.8)) and m.roughness == pytest.approx(0.325) and m.metallic == 0.0
    assert not [w for w in scene.warnings if "/Plastic" in w]


def test_material_without_any_surface_says_so(tmp_path):
    scene = load_scene(write_stage(tmp_path, 'def Material "Empty"\n{\n}\n' + quad("Q", "/Empty")))
    assert "material /Empty: has no surface shader; using default inputs" in scene.warnings


def test_flattened_materialx_test_asset_loads_the_same_look_as_its_mtlx(shared_scenes):
    """usd-wg-test-assets MaterialXTest: basic.usda references a .mtlx; basic_flatten.usda holds usdMtlx's UsdShade encoding of it."""
    folder = shared_scenes / "usd-wg-test-assets" / "MaterialXTest"
    looks = {}
    for name in ("basic", "basic_flatten"):
        scene = _load_scene(folder / f"{name}.usda")
        looks[name] = next(m for m in scene.materials if m.name.endswith("USD_Plastic"))
        assert not [w for w in scene.warnings if "USD_Plastic" in w], scene.warnings
    a, b = looks["basic"], looks["basic_flatten"]
    assert b.diffuse_color == pytest.approx(a.diffuse_color) and b.roughness == pytest.approx(a.roughness) and b.metallic == a.metallic


def test_materialx_standard_surface_in_usdshade_maps_like_a_mtlx_document(tmp_path):
    """ND_standard_surface_surfaceshader with a tiledimage base colour (through a NodeGraph) and interface inputs."""
    img = np.zeros((4, 4, 3), np.uint8)
    img[..., 0] = 200
    _png(tmp_path / "base.png", img)
    body = """
def Material "Brass"
{
    float inputs:metalness = 1
    float inputs:specular_roughness = 0.25
    float inputs:sheen = 0.5
    token outputs:mtlx:surface.connect = </Brass/ND_standard_surface_surfaceshader.outputs:surface>
    def Shader "ND_standard_surface_surfaceshader"
    {
        uniform token info:id = "ND_standard_surface_surfaceshader"
        float inputs:base = 0.5
        color3f inputs:base_color.connect = </Brass/NG.outputs:out_color>
        float inputs:metalness.connect = </Brass.inputs:metalness>
        float inputs:specular_roughness.connect = </Brass.inputs:specular_roughness>
        float inputs:sheen.connect = </Brass.inputs:sheen>
        float inputs:coat_rotation.connect = </Brass.inputs:coat_rotation>
        token outputs:surface
    }
    float inputs:coat_rotation
    def NodeGraph "NG"
    {
        color3f outputs:out_color.connect = </Brass/NG/tiled.outputs:out>
        def Shader "tiled"
        {
            uniform token info:id = "ND_tiledimage_color3"
            asset inputs:file = @base.png@ (colorSpace = "srgb_texture")
            float2 inputs:uvtiling = (4, 2)
            color3f outputs:out
        }
    }
}
""" + quad("Q", "/Brass")
    scene = load_scene(write_stage(tmp_path, body))
    m = _mat(scene, "/Brass")
    assert isinstance(m.diffuse_color, Texture)
    # base 0.5 x the sRGB-decoded texel, as standard_surface in a .mtlx document maps it
    assert m.diffuse_color.data[0, 0, 0] == pytest.approx(0.5 * srgb_decode(np.float64(200 / 255)), rel=1e-4)
    assert np.allclose(m.diffuse_color.st_transform, [[4, 0, 0], [0, 2, 0]])
    assert m.metallic == 1.0 and m.roughness == pytest.approx(0.25)
    warned = [w for w in scene.warnings if "/Brass" in w]
    assert warned == ["material /Brass: MaterialX input standard_surface.sheen is not supported; ignored"]  # coat_rotation has no value


def test_flattened_textured_materialx_asset_maps_like_its_mtlx(shared_scenes):
    """MaterialXTest/basicTextured(_flatten).usda: the standard_surface brass reads the same either way."""
    folder = shared_scenes / "usd-wg-test-assets" / "MaterialXTest"
    looks = {n: next(m for m in _load_scene(folder / f"{n}.usda").materials if m.name.endswith("Tiled_Brass"))
             for n in ("basicTextured", "basicTextured_flatten")}
    a, b = looks["basicTextured"], looks["basicTextured_flatten"]
    assert (a.metallic, a.roughness) == (b.metallic, b.roughness) == (1.0, pytest.approx(0.2))
    assert np.allclose(a.diffuse_color, b.diffuse_color)
