"""MaterialX looks (.mtlx documents referenced by a stage) become Materials both renderers use."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rtcompare.scene.usd import load_scene as _load_scene

load_scene = partial(_load_scene, rig="none")

STAGE = """#usda 1.0
(
    metersPerUnit = 1
    upAxis = "Y"
)
def Scope "MaterialX" (
    references = [@./looks.mtlx@</MaterialX>, @./other.mtlx@</MaterialX>]
)
{
}
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    rel material:binding = </MaterialX/Materials/MATERIAL>
}
def SphereLight "Light"
{
    float inputs:intensity = 20
    float inputs:radius = 0.2
    double3 xformOp:translate = (0, 2, 0.5)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Camera "Cam"
{
    float focalLength = 20
    float horizontalAperture = 20.955
    float verticalAperture = 20.955
    double3 xformOp:translate = (0, 3, 0)
    float3 xformOp:rotateXYZ = (-90, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
}
"""

LOOKS = """<?xml version="1.0"?>
<materialx version="1.38" colorspace="lin_rec709">
  <nodegraph name="NG">
    <tiledimage name="albedo" type="color3">
      <input name="file" type="filename" value="tex/albedo.png" colorspace="srgb_texture" />
      <input name="uvtiling" type="vector2" value="2.0, 3.0" />
    </tiledimage>
    <image name="nmap_img" type="vector3">
      <input name="file" type="filename" value="tex/normal.png" />
    </image>
    <normalmap name="nmap" type="vector3">
      <input name="in" type="vector3" nodename="nmap_img" />
    </normalmap>
    <output name="out_albedo" type="color3" nodename="albedo" />
    <output name="out_normal" type="vector3" nodename="nmap" />
  </nodegraph>
  <standard_surface name="S_red" type="surfaceshader">
    <input name="base" type="float" value="0.5" />
    <input name="base_color" type="color3" value="0.8, 0.2, 0.1" />
    <input name="metalness" type="float" value="0.25" />
    <input name="specular_roughness" type="float" value="0.4" />
    <input name="specular_IOR" type="float" value="1.4" />
    <input name="emission" type="float" value="2" />
    <input name="emission_color" type="color3" value="0.1, 0.2, 0.3" />
    <input name="sheen" type="float" value="0.5" />
  </standard_surface>
  <surfacematerial name="Red" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="S_red" />
  </surfacematerial>
  <standard_surface name="S_tex" type="surfaceshader">
    <input name="base_color" type="color3" nodegraph="NG" output="out_albedo" />
    <input name="normal" type="vector3" nodegraph="NG" output="out_normal" />
  </standard_surface>
  <surfacematerial name="Textured" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="S_tex" />
  </surfacematerial>
</materialx>
"""

OTHER = """<?xml version="1.0"?>
<materialx version="1.39">
  <open_pbr_surface name="S_pbr" type="surfaceshader">
    <input name="base_weight" type="float" value="0.9" />
    <input name="base_color" type="color3" value="0.1, 0.6, 0.2" />
    <input name="base_metalness" type="float" value="1" />
    <input name="specular_roughness" type="float" value="0.15" />
  </open_pbr_surface>
  <surfacematerial name="Green" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="S_pbr" />
  </surfacematerial>
</materialx>
"""


def _stage(tmp_path: Path, material: str) -> Path:
    (tmp_path / "tex").mkdir(exist_ok=True)
    Image.fromarray(np.full((4, 4, 3), 128, np.uint8)).save(tmp_path / "tex" / "albedo.png")
    Image.fromarray(np.full((4, 4, 3), (128, 128, 255), np.uint8)).save(tmp_path / "tex" / "normal.png")
    (tmp_path / "looks.mtlx").write_text(LOOKS, encoding="utf-8")
    (tmp_path / "other.mtlx").write_text(OTHER, encoding="utf-8")
    path = tmp_path / "stage.usda"
    path.write_text(STAGE.replace("MATERIAL", material), encoding="utf-8")
    return path


def test_standard_surface_constants_map_to_the_material(tmp_path):
    scene = load_scene(_stage(tmp_path, "Red"))
    [m] = scene.materials
    assert m.name == "/MaterialX/Materials/Red"
    assert np.allclose(m.diffuse_color, (0.4, 0.1, 0.05))  # base x base_color
    assert m.metallic == pytest.approx(0.25) and m.roughness == pytest.approx(0.4) and m.ior == pytest.approx(1.4)
    assert np.allclose(m.emissive_color, (0.2, 0.4, 0.6))
    assert any("standard_surface.sheen is not supported" in w for w in scene.warnings)
    # usd-core's own "cannot read .mtlx" composition errors are not repeated once the document was read.
    assert not any("Cannot determine file format" in w for w in scene.warnings)


def test_image_tiledimage_and_normalmap_nodes_become_textures(tmp_path):
    scene = load_scene(_stage(tmp_path, "Textured"))
    [m] = scene.materials
    tex = m.diffuse_color
    assert tex.shape[:2] == (4, 4) and tex.color_space == "sRGB"
    assert np.allclose(tex.data[0, 0], (128 / 255) ** 2.2, atol=0.01)  # sRGB-decoded mid grey
    assert np.allclose(np.asarray(tex.st_transform), [[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    assert m.normal is not None and np.allclose(m.normal.data[0, 0], (0.0039, 0.0039, 1.0), atol=0.01)
    assert m.roughness == pytest.approx(0.2)  # standard_surface's default, not UsdPreviewSurface's
    assert ("asset", "tex/albedo.png") in {(k, n) for k, n, _ in scene.provenance}


def test_open_pbr_surface_from_the_second_document(tmp_path):
    [m] = load_scene(_stage(tmp_path, "Green")).materials
    assert np.allclose(m.diffuse_color, (0.09, 0.54, 0.18)) and m.metallic == 1.0 and m.roughness == pytest.approx(0.15)


def test_a_missing_material_warns_and_uses_the_default(tmp_path):
    scene = load_scene(_stage(tmp_path, "Nope"))
    assert any("no surfacematerial 'Nope'" in w for w in scene.warnings)
    assert scene.materials[0].diffuse_color == pytest.approx((0.18, 0.18, 0.18))


def test_editing_the_document_changes_the_key(tmp_path):
    path = _stage(tmp_path, "Red")
    key = load_scene(path).content_hash()
    (tmp_path / "looks.mtlx").write_text(LOOKS.replace('value="0.4"', 'value="0.41"'), encoding="utf-8")
    assert load_scene(path).content_hash() != key


@pytest.mark.shared
def test_usd_wg_materialx_variant_loads_like_its_preview_surface_twin(shared_scenes):
    folder = shared_scenes / "usd-wg-test-assets" / "TextureCoordinateTest"
    mtlx = load_scene(folder / "TextureCoordinateTestMaterialX.usda")
    usd = load_scene(folder / "TextureCoordinateTest.usda")
    by_name = lambda s: {m.name.rsplit("/", 1)[-1]: m for m in s.materials}
    a, b = by_name(mtlx), by_name(usd)
    assert set(a) == set(b) == {"BackPlaneMat", "BottomLeftMat", "BottomRightMat", "TopLeftMat", "TopRightMat"}
    # The two files are not exact twins (the UsdPreviewSurface one tints each quadrant with
    # inputs:scale), but constants, roughness, metallic and the texture file must agree.
    for name in a:
        ma, mb = a[name], b[name]
        assert ma.roughness == mb.roughness and ma.metallic == mb.metallic
        if hasattr(mb.diffuse_color, "data"):
            assert Path(ma.diffuse_color.source).name == Path(mb.diffuse_color.source).name == "TextureCoordinateTemplate.png"
            assert ma.diffuse_color.color_space == "raw"  # the document's lin_rec709, as MaterialX specifies
        else:
            assert np.allclose(ma.diffuse_color, mb.diffuse_color)


@pytest.mark.gl
@pytest.mark.mitsuba
def test_materialx_colour_shows_in_both_renderers(tmp_path):
    from gl_helpers import require_gl

    require_gl()
    from rtcompare.gl import render_gl
    from rtcompare.reference.render import render_reference
    from rtcompare.settings import RenderSettings

    scene = load_scene(_stage(tmp_path, "Red"))
    gl = render_gl(scene, RenderSettings(), 32, 32).aovs["shading"]
    ref = render_reference(scene, "shading", 32, 32, RenderSettings(), spp=8).image
    for img in (gl, ref):
        mean = img.reshape(-1, 3).mean(axis=0)
        assert mean[0] > 2 * mean[1] > 0 and mean[1] > mean[2], mean  # base_color 0.8, 0.2, 0.1
    assert np.allclose(gl.reshape(-1, 3).mean(0), ref.reshape(-1, 3).mean(0), rtol=0.25)
