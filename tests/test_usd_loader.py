"""USD loader: geometry, primvars, transforms, units, visibility and purpose on small authored stages."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.errors import SceneError
from rtcompare.scene import geometry
from functools import partial

from rtcompare.scene.usd import load_scene as _load_scene

# These tests check the USD -> Scene conversion itself, without the evaluation rig
# (a stage without lights would get one; tests/test_rig.py covers the rig).
load_scene = partial(_load_scene, rig="none")

from usd_helpers import TRIANGLE, mesh, write_stage

QUAD = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]


def _winding_agrees(m) -> bool:
    """Every (non-degenerate) triangle's geometric normal points the way its shading normals do."""
    fn = geometry.face_normals(m.positions, m.indices)
    vn = m.normals[m.indices].sum(axis=1)
    keep = np.linalg.norm(fn, axis=1) > 1e-10
    return bool(keep.any() and ((fn[keep] * vn[keep]).sum(axis=1) > 0).all())


def _only_mesh(scene):
    assert len(scene.meshes) == 1, [m.name for m in scene.meshes]
    return scene.meshes[0]


# --------------------------------------------------------------------------- topology


def test_ngons_are_fan_triangulated(tmp_path):
    # A triangle, a quad, a pentagon and a degenerate 2-gon: 1 + 2 + 3 + 0 triangles.
    pts = [(0, 0, 0), (1, 0, 0), (0, 1, 0),
           (2, 0, 0), (3, 0, 0), (3, 1, 0), (2, 1, 0),
           (4, 0, 0), (5, 0, 0), (5.5, 0.5, 0), (5, 1, 0), (4, 1, 0)]
    body = mesh("Poly", pts, [3, 4, 5, 2], [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 0, 1])
    scene = load_scene(write_stage(tmp_path, body))
    m = _only_mesh(scene)
    assert m.triangle_count == 6
    assert scene.triangle_count == 6
    # Fan triangles of the pentagon all share its first corner.
    pent = m.positions[m.indices[3:6]]
    assert np.allclose(pent[:, 0], [4, 0, 0])
    assert _winding_agrees(m)


def test_computed_normals_follow_right_handed_winding(tmp_path):
    scene = load_scene(write_stage(tmp_path, mesh("Q", QUAD, [4], [0, 1, 2, 3])))
    m = _only_mesh(scene)
    assert np.allclose(m.normals, [0, 0, 1], atol=1e-6)
    assert (geometry.face_normals(m.positions, m.indices)[:, 2] > 0).all()


@pytest.mark.parametrize("orientation, sx, expect_z", [
    ("rightHanded", 1, +1),
    ("leftHanded", 1, -1),      # left-handed: the front face is the clockwise one
    ("rightHanded", -1, +1),    # a mirror keeps the authored normal's world direction
    ("leftHanded", -1, -1),     # both flips cancel in the winding; the normal still rules
])
def test_winding_follows_normals_for_left_handed_and_mirrored_prims(tmp_path, orientation, sx, expect_z):
    normal_z = 1 if orientation == "rightHanded" else -1
    extra = f"""    normal3f[] normals = [(0, 0, {normal_z}), (0, 0, {normal_z}), (0, 0, {normal_z}), (0, 0, {normal_z})] (interpolation = "vertex")
    float3 xformOp:scale = ({sx}, 1, 1)
    uniform token[] xformOpOrder = ["xformOp:scale"]"""
    scene = load_scene(write_stage(tmp_path, mesh("Q", QUAD, [4], [0, 1, 2, 3], extra=extra, orientation=orientation)))
    m = _only_mesh(scene)
    assert np.allclose(m.normals[:, 2], expect_z, atol=1e-6)
    assert _winding_agrees(m)


def test_left_handed_without_normals_faces_the_clockwise_side(tmp_path):
    scene = load_scene(write_stage(tmp_path, mesh("Q", QUAD, [4], [0, 1, 2, 3], orientation="leftHanded")))
    m = _only_mesh(scene)
    assert np.allclose(m.normals, [0, 0, -1], atol=1e-6)


# --------------------------------------------------------------------------- primvars


def _two_quads(extra: str) -> str:
    pts = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0)]
    return mesh("M", pts, [4, 4], [0, 1, 2, 3, 1, 4, 5, 2], extra=extra)


@pytest.mark.parametrize("interp, values, expected_per_face", [
    ("constant", "[(0, 0.6, 0.8)]", [(0, 0.6, 0.8), (0, 0.6, 0.8)]),
    ("uniform", "[(0, 0, 1), (0, 0.6, 0.8)]", [(0, 0, 1), (0, 0.6, 0.8)]),
])
def test_normals_constant_and_uniform(tmp_path, interp, values, expected_per_face):
    body = _two_quads(f'    normal3f[] primvars:normals = {values} (interpolation = "{interp}")')
    m = _only_mesh(load_scene(write_stage(tmp_path, body)))
    tri_normals = m.normals[m.indices]  # (T, 3, 3)
    # Fan triangulation: triangles 0-1 come from face 0, 2-3 from face 1.
    for tri, face in enumerate([0, 0, 1, 1]):
        assert np.allclose(tri_normals[tri], expected_per_face[face], atol=1e-6)


@pytest.mark.parametrize("interp", ["vertex", "varying"])
def test_st_per_point(tmp_path, interp):
    st = "[(0, 0), (1, 0), (1, 1), (0, 1), (2, 0), (2, 1)]"
    body = _two_quads(f'    texCoord2f[] primvars:st = {st} (interpolation = "{interp}")')
    m = _only_mesh(load_scene(write_stage(tmp_path, body)))
    # Per-point primvars keep the points shared.
    assert m.positions.shape[0] == 6
    assert np.allclose(m.uvs, m.positions[:, :2])
    assert m.tangents is not None and np.allclose(m.tangents[:, :3], [1, 0, 0], atol=1e-5)
    assert np.allclose(m.tangents[:, 3], 1)


def test_st_face_varying_expands_corners(tmp_path):
    # Each face maps the full [0,1]² square: corners of the shared edge get different st.
    st = "[(0, 0), (1, 0), (1, 1), (0, 1), (0, 0), (1, 0), (1, 1), (0, 1)]"
    body = _two_quads(f'    texCoord2f[] primvars:st = {st} (interpolation = "faceVarying")')
    m = _only_mesh(load_scene(write_stage(tmp_path, body)))
    assert m.triangle_count == 4
    corner_uv = m.uvs[m.indices]
    corner_pos = m.positions[m.indices]
    face1 = corner_pos[2:].reshape(-1, 3)
    uv1 = corner_uv[2:].reshape(-1, 2)
    assert np.allclose(uv1, face1[:, :2] - [1, 0])
    assert np.allclose(corner_uv[:2].reshape(-1, 2), corner_pos[:2].reshape(-1, 3)[:, :2])


def test_indexed_primvar_is_flattened(tmp_path):
    extra = """    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "faceVarying")
    int[] primvars:st:indices = [0, 1, 2, 3, 1, 0, 3, 2]
    normal3f[] primvars:normals = [(0, 0, 1)] (interpolation = "faceVarying")
    int[] primvars:normals:indices = [0, 0, 0, 0, 0, 0, 0, 0]"""
    m = _only_mesh(load_scene(write_stage(tmp_path, _two_quads(extra))))
    corner_uv = m.uvs[m.indices][2:].reshape(-1, 2)  # face 1 corners in fan order (0, 1, 2), (0, 2, 3)
    assert np.allclose(corner_uv, [(1, 0), (0, 0), (0, 1), (1, 0), (0, 1), (1, 1)])
    assert np.allclose(m.normals, [0, 0, 1])


def test_primvar_with_too_few_values_warns_and_is_ignored(tmp_path):
    body = _two_quads('    normal3f[] primvars:normals = [(1, 0, 0)] (interpolation = "vertex")')
    scene = load_scene(write_stage(tmp_path, body))
    m = _only_mesh(scene)
    assert np.allclose(m.normals, [0, 0, 1], atol=1e-6)
    assert any("primvars" in w or "normals" in w for w in scene.warnings)


# --------------------------------------------------------------------------- transforms and units


def test_z_up_centimetre_stage_becomes_y_up_metres(tmp_path):
    body = mesh("Q", [(0, 0, 0), (100, 0, 0), (100, 0, 200), (0, 0, 200)], [4], [0, 1, 2, 3]) + """
def SphereLight "Lamp"
{
    float inputs:radius = 10
    double3 xformOp:translate = (0, 0, 300)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    scene = load_scene(write_stage(tmp_path, body, up="Z", mpu=0.01, light=False))
    m = _only_mesh(scene)
    lo, hi = m.bounds
    # Stage +Z (up) -> world +Y; stage +Y -> world -Z; 100 cm -> 1 m.
    assert np.allclose(lo, [0, 0, 0], atol=1e-6) and np.allclose(hi, [1, 2, 0], atol=1e-6)
    lamp = next(l for l in scene.lights if l.name == "/Lamp")
    assert np.allclose(lamp.position, [0, 3, 0]) and lamp.radius == pytest.approx(0.1)
    # The camera at stage (0, 0, 10) cm with clipping (0.1, 100) cm.
    assert np.allclose(scene.camera.position, [0, 0.1, 0])
    assert scene.camera.near == pytest.approx(0.001) and scene.camera.far == pytest.approx(1.0)
    assert scene.up_axis == "Z" and scene.meters_per_unit == pytest.approx(0.01)


def test_rotate_zxy_matches_its_definition(tmp_path):
    extra = """    float3 xformOp:rotateZXY = (30, 40, 50)
    uniform token[] xformOpOrder = ["xformOp:rotateZXY"]"""
    scene = load_scene(write_stage(tmp_path, mesh("T", [(1, 0, 0), (0, 1, 0), (0, 0, 1)], [3], [0, 1, 2], extra=extra)))

    def rot(axis, deg):
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        i = "XYZ".index(axis)
        a, b = (i + 1) % 3, (i + 2) % 3
        m = np.eye(3)
        m[a, a], m[a, b], m[b, a], m[b, b] = c, -s, s, c
        return m

    # The value is (x, y, z) angles; rotateZXY turns about Z first, then X, then Y
    # (column vectors: Ry · Rx · Rz).
    r = rot("Y", 40) @ rot("X", 30) @ rot("Z", 50)
    m = _only_mesh(scene)
    expect = (r @ np.eye(3)).T  # images of the unit axes, one per row
    for p in expect:
        assert np.min(np.linalg.norm(m.positions - p, axis=1)) < 1e-5


def test_reset_xform_stack_ignores_parent_transforms(tmp_path):
    body = """
def Xform "Parent"
{
    double3 xformOp:translate = (10, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
"""
    body += mesh("Inherits", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2], extra="""    double3 xformOp:translate = (0, 1, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]""")
    body += mesh("Resets", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2], extra="""    double3 xformOp:translate = (0, 2, 0)
    uniform token[] xformOpOrder = ["!resetXformStack!", "xformOp:translate"]""")
    body += "}\n"
    scene = load_scene(write_stage(tmp_path, body))
    by_name = {m.name: m for m in scene.meshes}
    assert np.allclose(by_name["/Parent/Inherits"].bounds[0], [10, 1, 0])
    assert np.allclose(by_name["/Parent/Resets"].bounds[0], [0, 2, 0])


def test_every_xform_op_kind_composes_like_usd(tmp_path):
    """translate, scale, rotateX/Y/Z, rotateXYZ...ZYX, orient and transform against pxr's own matrix."""
    from pxr import Gf, Usd, UsdGeom

    ops = """    double3 xformOp:translate = (1, 2, 3)
    float xformOp:rotateX = 10
    float xformOp:rotateY = 20
    float xformOp:rotateZ = 30
    float3 xformOp:rotateXYZ = (5, 6, 7)
    float3 xformOp:rotateXZY = (8, 9, 10)
    float3 xformOp:rotateYXZ = (11, 12, 13)
    float3 xformOp:rotateYZX = (14, 15, 16)
    float3 xformOp:rotateZXY = (17, 18, 19)
    float3 xformOp:rotateZYX = (20, 21, 22)
    quatf xformOp:orient = (0.9238795, 0, 0.3826834, 0)
    float3 xformOp:scale = (1, 2, 0.5)
    matrix4d xformOp:transform = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0.5, 0, 0, 1))
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateX", "xformOp:rotateY", "xformOp:rotateZ", "xformOp:rotateXYZ", "xformOp:rotateXZY", "xformOp:rotateYXZ", "xformOp:rotateYZX", "xformOp:rotateZXY", "xformOp:rotateZYX", "xformOp:orient", "xformOp:scale", "xformOp:transform"]"""
    pts = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    path = write_stage(tmp_path, mesh("M", pts, [3, 3], [0, 1, 2, 0, 2, 3], extra=ops))
    stage = Usd.Stage.Open(str(path))
    mat = UsdGeom.Xformable(stage.GetPrimAtPath("/M")).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    expect = np.array([list(mat.Transform(Gf.Vec3d(*p))) for p in pts])
    m = _only_mesh(load_scene(path))
    for p in expect:
        assert np.min(np.linalg.norm(m.positions - p, axis=1)) < 1e-5


def test_nan_points_are_an_error_naming_the_prim(tmp_path):
    body = mesh("Broken", [(0, 0, 0), (1, 0, 0), (0, "nan", 0)], [3], [0, 1, 2])
    with pytest.raises(SceneError, match=r"/Broken.*NaN or inf"):
        load_scene(write_stage(tmp_path, body))


def test_inf_points_are_an_error_naming_the_prim(tmp_path):
    body = mesh("Broken", [(0, 0, 0), (1, 0, 0), (0, "inf", 0)], [3], [0, 1, 2])
    with pytest.raises(SceneError, match=r"/Broken"):
        load_scene(write_stage(tmp_path, body))


# --------------------------------------------------------------------------- visibility and purpose


def test_visibility_and_purpose(tmp_path):
    tri = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    body = ""
    for name, extra in (
        ("Default", ""),
        ("Render", '    uniform token purpose = "render"'),
        ("Proxy", '    uniform token purpose = "proxy"'),
        ("Guide", '    uniform token purpose = "guide"'),
        ("Hidden", '    token visibility = "invisible"'),
    ):
        body += mesh(name, tri, [3], [0, 1, 2], extra=extra)
    body += """
def Xform "HiddenGroup"
{
    token visibility = "invisible"
""" + mesh("Child", tri, [3], [0, 1, 2]) + "}\n"
    body += """
def Xform "GuideGroup"
{
    uniform token purpose = "guide"
""" + mesh("Child", tri, [3], [0, 1, 2]) + "}\n"
    scene = load_scene(write_stage(tmp_path, body))
    assert sorted(m.name for m in scene.meshes) == ["/Default", "/Render"]


# --------------------------------------------------------------------------- implicit prims


@pytest.mark.parametrize("prim, attrs, expect_lo, expect_hi", [
    ("Cube", ["double size = 3"], (-1.5, -1.5, -1.5), (1.5, 1.5, 1.5)),
    ("Sphere", ["double radius = 2"], (-2, -2, -2), (2, 2, 2)),
    ("Cylinder", ["double radius = 0.5", "double height = 4", 'uniform token axis = "Y"'], (-0.5, -2, -0.5), (0.5, 2, 0.5)),
    ("Cone", ["double radius = 1", "double height = 2", 'uniform token axis = "X"'], (-1, -1, -1), (1, 1, 1)),
    ("Capsule", ["double radius = 0.5", "double height = 1", 'uniform token axis = "Z"'], (-0.5, -0.5, -1), (0.5, 0.5, 1)),
    ("Plane", ["double width = 4", "double length = 2", 'uniform token axis = "Y"'], (-2, 0, -1), (2, 0, 1)),
])
def test_implicit_prims_are_tessellated_with_usd_dimensions(tmp_path, prim, attrs, expect_lo, expect_hi):
    body = f'def {prim} "S"\n{{\n' + "".join(f"    {a}\n" for a in attrs) + "}\n"
    scene = load_scene(write_stage(tmp_path, body))
    m = _only_mesh(scene)
    assert m.triangle_count > 0
    lo, hi = m.bounds
    assert np.allclose(lo, expect_lo, atol=2e-3) and np.allclose(hi, expect_hi, atol=2e-3)
    assert _winding_agrees(m)
    assert m.uvs is not None and m.tangents is not None


def test_implicit_prim_transform_is_applied(tmp_path):
    body = """
def Sphere "S"
{
    double radius = 1
    double3 xformOp:translate = (0, 3, 0)
    float3 xformOp:scale = (2, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:scale"]
}
"""
    m = _only_mesh(load_scene(write_stage(tmp_path, body)))
    assert np.allclose(m.bounds, [[-2, 1, -2], [2, 5, 2]], atol=1e-3)


def test_unsupported_gprim_warns(tmp_path):
    body = TRIANGLE + """
def BasisCurves "Hair"
{
    int[] curveVertexCounts = [2]
    point3f[] points = [(0, 0, 0), (0, 1, 0)]
}
"""
    scene = load_scene(write_stage(tmp_path, body))
    assert len(scene.meshes) == 1
    assert any("/Hair" in w and "unsupported" in w for w in scene.warnings)


def test_subdivision_meshes_warn_once(tmp_path):
    body = """
def Mesh "Sub"
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
}
"""
    scene = load_scene(write_stage(tmp_path, body))
    assert sum("subdivision" in w for w in scene.warnings) == 1
    assert scene.triangle_count == 2


def test_instances_are_traversed(tmp_path):
    body = """
class Xform "_Src"
{
""" + mesh("Tri", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2]) + """
}
def Xform "A" (instanceable = true
    inherits = </_Src>)
{
    double3 xformOp:translate = (5, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Xform "B" (instanceable = true
    inherits = </_Src>)
{
    double3 xformOp:translate = (-5, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    scene = load_scene(write_stage(tmp_path, body))
    xs = sorted(float(m.bounds[0][0]) for m in scene.meshes)
    assert xs == pytest.approx([-5, 5])


def test_scene_name_is_the_file_stem(tmp_path):
    scene = load_scene(write_stage(tmp_path, TRIANGLE, name="my_scene"))
    assert scene.name == "my_scene"
    assert scene.source.endswith("my_scene.usda")


def test_time_sampled_points_use_the_earliest_sample(tmp_path):
    body = """
def Mesh "Anim"
{
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 2]
    point3f[] points.timeSamples = {
        1: [(0, 0, 0), (1, 0, 0), (0, 1, 0)],
        2: [(0, 0, 5), (1, 0, 5), (0, 1, 5)],
    }
    uniform token subdivisionScheme = "none"
}
"""
    m = _only_mesh(load_scene(write_stage(tmp_path, body)))
    assert np.allclose(m.positions[:, 2], 0)


def test_mesh_lights_load_as_geometry_with_a_warning(tmp_path):
    body = mesh("Glow", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2]).replace('def Mesh "Glow"', 'def Mesh "Glow" (prepend apiSchemas = ["MeshLightAPI"])')
    scene = load_scene(write_stage(tmp_path, body))
    assert _only_mesh(scene).name == "/Glow"
    assert any("/Glow" in w and "mesh lights" in w for w in scene.warnings)


def test_usd_warnings_become_scene_warnings_not_stderr(tmp_path, capfd):
    body = 'def Xform "Ref" (references = @./not_there.usda@)\n{\n}\n' + TRIANGLE
    scene = load_scene(write_stage(tmp_path, body))
    assert any(w.startswith("USD: ") and "not_there.usda" in w for w in scene.warnings)
    assert "not_there" not in capfd.readouterr().err


def test_point_instancers_are_skipped_with_their_prototypes(tmp_path):
    body = TRIANGLE + """
def PointInstancer "Scatter"
{
    point3f[] positions = [(0, 0, 0), (5, 0, 0)]
    int[] protoIndices = [0, 0]
    rel prototypes = </Scatter/Protos/Tri>
    def Scope "Protos"
    {
""" + mesh("Tri", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2]) + """
    }
}
"""
    scene = load_scene(write_stage(tmp_path, body))
    assert [m.name for m in scene.meshes] == ["/Tri"]
    assert any("/Scatter" in w and "PointInstancer" in w for w in scene.warnings)


def test_hole_faces_are_dropped(tmp_path):
    body = _two_quads("    int[] holeIndices = [0]")
    m = _only_mesh(load_scene(write_stage(tmp_path, body)))
    assert m.triangle_count == 2
    assert m.bounds[0][0] == pytest.approx(1.0)


def test_loading_is_deterministic():
    a, b = load_scene("box_on_plane"), load_scene("box_on_plane")
    assert a is not b and a.content_hash() == b.content_hash()
