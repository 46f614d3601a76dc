"""Subdivision surfaces through the USD loader (issue 10 item 3): levels, creases, uvs, keys."""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.errors import SettingsError
from rtcompare.scene import load_scene
from rtcompare.scene.builtin import BUILTIN_SCENES, builtin_path
from usd_helpers import write_stage

CUBE = """
def Mesh "Cube" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4, 4, 4, 4, 4, 4]
    int[] faceVertexIndices = [0, 4, 6, 2, 0, 1, 5, 4, 4, 5, 7, 6, 3, 7, 5, 1, 6, 7, 3, 2, 2, 3, 1, 0]
    point3f[] points = [(-1, -1, -1), (1, -1, -1), (-1, 1, -1), (1, 1, -1), (-1, -1, 1), (1, -1, 1), (-1, 1, 1), (1, 1, 1)]
{extra}
}}
"""

ALL_EDGES = "0, 1, 2, 3, 4, 5, 6, 7, 0, 2, 1, 3, 4, 6, 5, 7, 0, 4, 1, 5, 2, 6, 3, 7"


def cube(extra: str = "") -> str:
    return CUBE.format(extra=extra)


def test_unauthored_scheme_is_catmull_clark_refined_once(tmp_path):
    scene = load_scene(write_stage(tmp_path, cube()))
    m = scene.meshes[0]
    assert m.triangle_count == 48  # 24 quads
    r = np.linalg.norm(m.positions, axis=1)
    assert r.max() < np.sqrt(3) - 0.5  # corners pulled in (5/9 per coordinate at level 1)
    np.testing.assert_allclose(np.abs(m.positions).max(axis=1).min(), 5 / 9, atol=1e-6)
    # smooth normals computed on the refined mesh point outwards
    assert ((m.normals * m.positions).sum(axis=1) > 0).all()


def test_levels_and_the_cage(tmp_path):
    path = write_stage(tmp_path, cube())
    counts = [load_scene(path, subdiv_level=lvl).triangle_count for lvl in (0, 1, 2, 3)]
    assert counts == [12, 48, 192, 768]
    cage = load_scene(path, subdiv_level=0)
    assert any("subdivision scheme" in w and "cage" in w for w in cage.warnings)
    with pytest.raises(SettingsError, match="--subdiv-level"):
        load_scene(path, subdiv_level=-1)
    with pytest.raises(SettingsError, match="--subdiv-level"):
        load_scene(path, subdiv_level=True)


@pytest.mark.parametrize("scheme,tris", [("catmullClark", 48), ("loop", 48), ("bilinear", 48), ("none", 12)])
def test_schemes(tmp_path, scheme, tris):
    scene = load_scene(write_stage(tmp_path, cube(f'    uniform token subdivisionScheme = "{scheme}"')))
    m = scene.meshes[0]
    assert m.triangle_count == tris
    if scheme in ("bilinear", "none"):
        np.testing.assert_allclose(np.abs(m.positions).max(axis=1), 1.0, atol=1e-6)  # still the box
    else:
        assert np.abs(m.positions).max(axis=1).min() < 0.9
    assert not any("warn" in w.lower() and scheme in w for w in scene.warnings)


def test_sharp_creases_keep_the_box_and_corners(tmp_path):
    extra = f"""    int[] creaseIndices = [{ALL_EDGES}]
    int[] creaseLengths = [2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2]
    float[] creaseSharpnesses = [10]
""".replace("[10]", "[" + ", ".join(["10"] * 12) + "]")
    m = load_scene(write_stage(tmp_path, cube(extra)), subdiv_level=2).meshes[0]
    np.testing.assert_allclose(np.abs(m.positions).max(axis=1), 1.0, atol=1e-6)
    corner = load_scene(write_stage(tmp_path, cube("    int[] cornerIndices = [7]\n    float[] cornerSharpnesses = [10]"), name="corner")).meshes[0]
    assert np.isclose(corner.positions, [1, 1, 1], atol=1e-6).all(axis=1).any()
    assert not np.isclose(corner.positions, [-1, -1, -1], atol=1e-6).all(axis=1).any()


def test_face_varying_uvs_holes_and_subsets_follow_the_refinement(tmp_path):
    body = """
def Mesh "Grid" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    int[] faceVertexCounts = [4, 4]
    int[] faceVertexIndices = [0, 1, 4, 3, 1, 2, 5, 4]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)]
    texCoord2f[] primvars:st = [(0, 0), (0.5, 0), (0.5, 1), (0, 1), (0.5, 0), (1, 0), (1, 1), (0.5, 1)] (interpolation = "faceVarying")
    uniform token subdivisionScheme = "bilinear"
    def GeomSubset "Right" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        uniform token elementType = "face"
        uniform token familyName = "materialBind"
        int[] indices = [1]
        rel material:binding = </Looks/Blue>
    }
}
def Scope "Looks"
{
    def Material "Blue"
    {
        token outputs:surface.connect = </Looks/Blue/S.outputs:surface>
        def Shader "S"
        {
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = (0.1, 0.1, 0.8)
            token outputs:surface
        }
    }
}
"""
    scene = load_scene(write_stage(tmp_path, body), subdiv_level=2)
    assert len(scene.meshes) == 2
    for m in scene.meshes:
        assert m.triangle_count == 32  # 16 quads of each cage face
        np.testing.assert_allclose(m.uvs, np.stack([m.positions[:, 0] / 2, m.positions[:, 1]], axis=1), atol=1e-6)
    blue = next(m for m in scene.meshes if scene.materials[m.material].name == "/Looks/Blue")
    assert blue.positions[:, 0].min() >= 1.0 - 1e-6  # the subset's children only
    holed = load_scene(write_stage(tmp_path, body.replace('uniform token subdivisionScheme = "bilinear"',
                                                          'uniform token subdivisionScheme = "bilinear"\n    int[] holeIndices = [0]'),
                                   name="holed"), subdiv_level=2)
    assert sum(m.triangle_count for m in holed.meshes) == 32


def test_authored_normals_are_ignored_with_one_warning(tmp_path):
    normals = '    normal3f[] normals = [(0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1)] (interpolation = "vertex")'
    scene = load_scene(write_stage(tmp_path, cube(normals)))
    assert sum("normals ignored on subdivision surfaces" in w for w in scene.warnings) == 1
    m = scene.meshes[0]
    assert ((m.normals * m.positions).sum(axis=1) > 0).all()  # computed, not the authored +Z


def test_level_is_part_of_the_key_only_with_a_subdivided_mesh(tmp_path):
    sub = write_stage(tmp_path, cube(), name="sub")
    keys = {lvl: load_scene(sub, subdiv_level=lvl).content_hash() for lvl in (0, 1, 2)}
    assert len(set(keys.values())) == 3
    assert ("option", "subdiv_level", "1") in load_scene(sub).provenance
    flat = write_stage(tmp_path, cube('    uniform token subdivisionScheme = "none"'), name="flat")
    assert load_scene(flat, subdiv_level=0).content_hash() == load_scene(flat, subdiv_level=3).content_hash()
    assert not any(kind == "option" for kind, _, _ in load_scene(flat).provenance)


def test_builtin_scenes_have_no_subdivision_surfaces():
    # Their committed references' keys must not move with --subdiv-level.
    for name in BUILTIN_SCENES:
        text = builtin_path(name).read_text()
        assert text.count('subdivisionScheme = "none"') == text.count('def Mesh "'), name
        scene = load_scene(name)
        # (instanced_looks has a PointInstancer: its key carries the point_instancer option, not a level)
        assert not any(kind == "option" and opt == "subdiv_level" for kind, opt, _ in scene.provenance), name
        assert scene.content_hash() == load_scene(name, subdiv_level=0).content_hash()
