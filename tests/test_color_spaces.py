"""Texture colour spaces: ACEScg converts to linear Rec.709, MaterialX/OCIO names map, unknown ones warn (issue 10, item 5)."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
import pytest

from rtcompare.color import ACESCG_TO_REC709, acescg_to_rec709
from rtcompare.imageio import write_exr
from rtcompare.scene.textures import COLOR_SPACES, TextureCache, canonical_color_space
from rtcompare.scene.usd import load_scene as _load_scene

load_scene = partial(_load_scene, rig="none")


def _npm(primaries, white) -> np.ndarray:
    """RGB → XYZ matrix from xy chromaticities (SMPTE RP 177)."""
    xy = np.asarray(primaries, dtype=np.float64)
    p = np.stack([xy[:, 0] / xy[:, 1], np.ones(3), (1 - xy[:, 0] - xy[:, 1]) / xy[:, 1]])
    w = np.array([white[0] / white[1], 1.0, (1 - white[0] - white[1]) / white[1]])
    return p * np.linalg.solve(p, w)


def test_the_ap1_matrix_follows_from_the_chromaticities():
    # AP1 primaries and the ACES white (S-2014-004); BT.709 primaries and D65; Bradford adaptation.
    ap1 = _npm([(0.713, 0.293), (0.165, 0.830), (0.128, 0.044)], (0.32168, 0.33767))
    rec709 = _npm([(0.64, 0.33), (0.30, 0.60), (0.15, 0.06)], (0.3127, 0.3290))
    bradford = np.array([[0.8951, 0.2664, -0.1614], [-0.7502, 1.7135, 0.0367], [0.0389, -0.0685, 1.0296]])

    def xyz(w):
        return np.array([w[0] / w[1], 1.0, (1 - w[0] - w[1]) / w[1]])

    cat = np.linalg.inv(bradford) @ np.diag((bradford @ xyz((0.3127, 0.3290))) / (bradford @ xyz((0.32168, 0.33767)))) @ bradford
    derived = np.linalg.inv(rec709) @ cat @ ap1
    assert np.allclose(np.asarray(ACESCG_TO_REC709), derived, atol=1e-8)
    assert np.allclose(acescg_to_rec709([1.0, 1.0, 1.0]), 1.0, atol=1e-8)  # white stays white
    # ACEScg pure green is outside Rec.709: its red goes negative
    assert acescg_to_rec709([0.0, 1.0, 0.0])[0] == pytest.approx(-0.6217921207)


@pytest.mark.parametrize("name, want", [
    ("acescg", "ACEScg"), ("ACEScg", "ACEScg"), ("lin_ap1", "ACEScg"), ("ACES - ACEScg", "ACEScg"), ("lin_ap1_scene", "ACEScg"),
    ("lin_rec709", "raw"), ("raw", "raw"), ("Raw", "raw"), ("sRGB", "sRGB"), ("srgb_texture", "sRGB"),
    ("srgb_rec709_scene", "sRGB"), ("", "auto"), (None, "auto"), ("auto", "auto"),
    ("g22_rec709", None), ("lin_adobergb", None),
])
def test_colour_space_names(name, want):
    assert canonical_color_space(name) == want
    assert want is None or want in COLOR_SPACES


def test_an_acescg_float_image_decodes_to_rec709(tmp_path):
    img = np.zeros((2, 2, 3), np.float32)
    img[0, 0] = (1.0, 1.0, 1.0)
    img[0, 1] = (0.5, 0.2, 0.1)
    img[1, 0] = (0.0, 1.0, 0.0)  # out of Rec.709's gamut: red clipped to 0
    path = tmp_path / "ap1.exr"
    write_exr(path, img)
    rgba, cs = TextureCache().decoded(path, "ACEScg")
    assert cs == "ACEScg"
    assert np.allclose(rgba[0, 0, :3], 1.0, atol=1e-5)
    assert np.allclose(rgba[0, 1, :3], acescg_to_rec709([0.5, 0.2, 0.1]), atol=1e-5)
    assert rgba[1, 0, 0] == 0.0 and rgba[1, 0, 1] == pytest.approx(1.1408047, abs=1e-5)


STAGE = """#usda 1.0
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
    rel material:binding = </M>
}}
def Material "M"
{{
    token outputs:surface.connect = </M/S.outputs:surface>
    def Shader "S"
    {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </M/T.outputs:rgb>
        token outputs:surface
    }}
    def Shader "T"
    {{
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./tex.exr@ {meta}
        {source}
        float3 outputs:rgb
    }}
}}
"""


def _stage(tmp_path: Path, meta: str = "", source: str = "") -> Path:
    write_exr(tmp_path / "tex.exr", np.full((2, 2, 3), (0.5, 0.2, 0.1), np.float32))
    path = tmp_path / "cs.usda"
    path.write_text(STAGE.format(meta=meta, source=source))
    return path


@pytest.mark.parametrize("meta, source", [
    ('(colorSpace = "ACEScg")', ""),
    ('(colorSpace = "lin_ap1")', 'token inputs:sourceColorSpace = "auto"'),
    ("", 'token inputs:sourceColorSpace = "ACES - ACEScg"'),
])
def test_usd_textures_in_acescg_convert(tmp_path, meta, source):
    scene = load_scene(_stage(tmp_path, meta, source))
    tex = scene.materials[scene.meshes[0].material].diffuse_color
    assert tex.color_space == "ACEScg"
    assert np.allclose(tex.mean, acescg_to_rec709([0.5, 0.2, 0.1]), atol=1e-5)


def test_an_unknown_colour_space_warns_once_naming_texture_and_space(tmp_path):
    scene = load_scene(_stage(tmp_path, '(colorSpace = "adobergb")'))
    hits = [w for w in scene.warnings if "adobergb" in w]
    assert len(hits) == 1 and "/M/T" in hits[0]
    tex = scene.materials[scene.meshes[0].material].diffuse_color
    assert tex.color_space == "raw" and np.allclose(tex.mean, (0.5, 0.2, 0.1), atol=1e-6)  # auto: a float image is raw


def test_materialx_acescg_and_unknown_colorspaces(tmp_path):
    write_exr(tmp_path / "tex.exr", np.full((2, 2, 3), (0.5, 0.2, 0.1), np.float32))
    (tmp_path / "looks.mtlx").write_text("""<?xml version="1.0"?>
<materialx version="1.38" colorspace="lin_rec709">
  <image name="img" type="color3"><input name="file" type="filename" value="tex.exr" colorspace="acescg" /></image>
  <image name="img2" type="color3"><input name="file" type="filename" value="tex.exr" colorspace="g22_ap1" /></image>
  <standard_surface name="S" type="surfaceshader"><input name="base_color" type="color3" nodename="img" /></standard_surface>
  <standard_surface name="S2" type="surfaceshader"><input name="base_color" type="color3" nodename="img2" /></standard_surface>
  <surfacematerial name="A" type="material"><input name="surfaceshader" type="surfaceshader" nodename="S" /></surfacematerial>
  <surfacematerial name="B" type="material"><input name="surfaceshader" type="surfaceshader" nodename="S2" /></surfacematerial>
</materialx>
""")
    quad = """def Mesh "{n}" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, 0, {z}), (1, 0, {z}), (1, 0, {z2}), (-1, 0, {z2})]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
    rel material:binding = </MaterialX/Materials/{m}>
}}
"""
    path = tmp_path / "mx.usda"
    path.write_text('#usda 1.0\ndef Scope "MaterialX" (references = [@./looks.mtlx@</MaterialX>])\n{\n}\n'
                    + quad.format(n="A", m="A", z=1, z2=0) + quad.format(n="B", m="B", z=3, z2=2))
    scene = load_scene(path)
    mats = {m.name.rsplit("/", 1)[-1]: m for m in scene.materials}
    assert mats["A"].diffuse_color.color_space == "ACEScg"
    assert np.allclose(mats["A"].diffuse_color.mean, acescg_to_rec709([0.5, 0.2, 0.1]), atol=1e-5)
    hits = [w for w in scene.warnings if "g22_ap1" in w]
    assert len(hits) == 1 and "tex.exr" in hits[0]
