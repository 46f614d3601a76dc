"""UsdGeom.PointInstancer loading (issue 10 item 2), checked against USD's own maths.

The reference for every instance transform is ``UsdGeom.PointInstancer
.ComputeInstanceTransformsAtTime`` composed with the prototype gprim's transform
relative to its prototype root and the instancer's world transform, computed here with
Gf (row vectors) independently of the loader; per-instance world boxes are also
compared with ``UsdGeom.BBoxCache.ComputePointInstanceWorldBounds``.
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.errors import SceneError
from rtcompare.scene import load_scene
from usd_helpers import write_stage

INSTANCER = """
def Xform "World"
{
    double3 xformOp:translate = (0.5, 0, -1)
    double3 xformOp:rotateXYZ = (0, 20, 0)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
    def PointInstancer "Inst"
    {
        point3f[] positions = [(0, 0, 0), (2, 0, 0), (0, 2, 0), (-2, 0, 0), (0, -2, 0)]
        quath[] orientations = [(1, 0, 0, 0), (0.7071068, 0, 0.7071068, 0), (0.9238795, 0.3826834, 0, 0), (1, 0, 0, 0), (0.5, 0.5, 0.5, 0.5)]
        float3[] scales = [(1, 1, 1), (0.5, 0.5, 0.5), (1, 2, 1), (1, 1, 1), (1.5, 1, 1)]
        int[] protoIndices = [0, 1, 0, 1, 1]
        int64[] invisibleIds = [3]
        rel prototypes = [</World/Inst/Protos/Box>, </World/Inst/Protos/Arrow>]
        def Scope "Protos"
        {
            def Cube "Box" (prepend apiSchemas = ["MaterialBindingAPI"])
            {
                double size = 0.5
                double3 xformOp:translate = (0, 0.25, 0)
                uniform token[] xformOpOrder = ["xformOp:translate"]
                rel material:binding = </World/Looks/Red>
            }
            def Xform "Arrow"
            {
                double3 xformOp:rotateXYZ = (0, 0, 30)
                double3 xformOp:scale = (1, -1, 1)
                uniform token[] xformOpOrder = ["xformOp:rotateXYZ", "xformOp:scale"]
                def Mesh "Tip"
                {
                    uniform token subdivisionScheme = "none"
                    int[] faceVertexCounts = [3, 3]
                    int[] faceVertexIndices = [0, 1, 2, 0, 2, 3]
                    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
                    double3 xformOp:translate = (0, 0, 0.3)
                    uniform token[] xformOpOrder = ["xformOp:translate"]
                }
            }
        }
    }
    def Scope "Looks"
    {
        def Material "Red"
        {
            token outputs:surface.connect = </World/Looks/Red/Surface.outputs:surface>
            def Shader "Surface"
            {
                uniform token info:id = "UsdPreviewSurface"
                color3f inputs:diffuseColor = (0.8, 0.1, 0.1)
                token outputs:surface
            }
        }
    }
}
"""

NESTED = """
def PointInstancer "Outer"
{
    point3f[] positions = [(0, 0, 0), (0, 0, 3)]
    quath[] orientations = [(1, 0, 0, 0), (0.7071068, 0, 0.7071068, 0)]
    int[] protoIndices = [0, 0]
    rel prototypes = [</Outer/Row>]
    def Xform "Row"
    {
        double3 xformOp:translate = (0, 1, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
        def PointInstancer "Inner"
        {
            point3f[] positions = [(-1, 0, 0), (0, 0, 0), (1, 0, 0)]
            float3[] scales = [(0.5, 0.5, 0.5), (0.25, 0.25, 0.25), (0.5, 1, 0.5)]
            int[] protoIndices = [0, 0, 0]
            rel prototypes = [</Outer/Row/Inner/Ball>]
            def Sphere "Ball"
            {
                double radius = 0.4
            }
        }
    }
}
"""


def _gf_rows(m) -> np.ndarray:
    return np.array(m, dtype=np.float64).reshape(4, 4)


def _expected_world_points(stage, instancer_path: str, gprim_path: str, proto_index: int, local_points: np.ndarray, outer=None):
    """World points (row-vector Gf maths) of every visible instance of a gprim, in instance order."""
    from pxr import Usd, UsdGeom

    time = Usd.TimeCode.EarliestTime()
    pi = UsdGeom.PointInstancer(stage.GetPrimAtPath(instancer_path))
    xforms = pi.ComputeInstanceTransformsAtTime(time, time)  # IncludeProtoXform, ApplyMask
    mask = pi.ComputeMaskAtTime(time)
    ids = np.asarray(pi.GetProtoIndicesAttr().Get(time))
    if len(mask):
        ids = ids[np.asarray(mask, dtype=bool)]
    cache = UsdGeom.XformCache(time)
    proto = stage.GetPrimAtPath(pi.GetPrototypesRel().GetTargets()[proto_index])
    rel = _gf_rows(cache.GetLocalToWorldTransform(stage.GetPrimAtPath(gprim_path))) @ np.linalg.inv(_gf_rows(cache.GetLocalToWorldTransform(proto)))
    world = _gf_rows(cache.GetLocalToWorldTransform(pi.GetPrim())) if outer is None else None
    out = []
    homog = np.concatenate([local_points, np.ones((len(local_points), 1))], axis=1)
    for k, x in zip(ids, xforms):
        if k != proto_index:
            continue
        m = rel @ _gf_rows(x)
        if outer is None:
            out.append((homog @ m @ world)[:, :3])
        else:  # nested: the inner instancer's space → world through every outer copy
            for o in outer:
                out.append((homog @ m @ o)[:, :3])
    return out


def test_instance_transforms_match_usd(tmp_path):
    from pxr import Usd

    path = write_stage(tmp_path, INSTANCER)
    scene = load_scene(path)
    by_name = {m.name: m for m in scene.meshes}
    assert set(by_name) == {"/World/Inst/Protos/Box", "/World/Inst/Protos/Arrow/Tip"}  # not also drawn in place
    box, tip = by_name["/World/Inst/Protos/Box"], by_name["/World/Inst/Protos/Arrow/Tip"]
    assert box.instance_count == 2 and tip.instance_count == 2  # id 3 is invisible
    stage = Usd.Stage.Open(str(path))
    for mesh, pi_index, local in ((box, 0, None), (tip, 1, np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], float))):
        if local is None:  # the Cube: compare its tessellated corners, which the loader keeps in the mesh's space
            local = mesh.positions.astype(np.float64)
        expected = _expected_world_points(stage, "/World/Inst", mesh.name, pi_index, local)
        assert len(expected) == mesh.instance_count
        for k, want in enumerate(expected):
            got = mesh.world_positions(k)  # the Tip keeps its authored vertex order
            np.testing.assert_allclose(got, want, atol=1e-5)
    # materials of the prototypes are their own
    assert scene.materials[box.material].name == "/World/Looks/Red"
    assert scene.materials[tip.material].name == "<default>"
    assert scene.triangle_count == 2 * 12 + 2 * 2


def test_instance_bounds_match_usd_bbox_cache(tmp_path):
    from pxr import Usd, UsdGeom

    path = write_stage(tmp_path, INSTANCER)
    scene = load_scene(path)
    tip = next(m for m in scene.meshes if m.name.endswith("Tip"))
    stage = Usd.Stage.Open(str(path))
    time = Usd.TimeCode.EarliestTime()
    cache = UsdGeom.BBoxCache(time, [UsdGeom.Tokens.default_, UsdGeom.Tokens.render], useExtentsHint=False)
    pi = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Inst"))
    # visible instances of prototype 1 (the Tip): ids 1 and 4 (3 is invisible)
    boxes = cache.ComputePointInstanceWorldBounds(pi, [1, 4])
    for k, bbox in enumerate(boxes):
        r = bbox.ComputeAlignedRange()
        lo, hi = np.array(r.GetMin()), np.array(r.GetMax())
        w = tip.world_positions(k)
        # BBoxCache bounds each copy: it contains the copy's points. It works in single
        # precision (1.4e-4 m apart at ~3 m here, hence 1e-3) and boxes the prototype in its
        # root's parent space before the instance transform, so only copy 0 (rotated by a
        # multiple of 90° there) has a box equal to the copy's transformed local box.
        assert (w >= lo - 1e-3).all() and (w <= hi + 1e-3).all()
        if k == 0:
            lb = tip.local_bounds
            corners = np.array([[lb[i >> 2 & 1, 0], lb[i >> 1 & 1, 1], lb[i & 1, 2]] for i in range(8)])
            m = tip.instances[k]
            cw = corners @ m[:3, :3].T + m[:3, 3]
            np.testing.assert_allclose(lo, cw.min(axis=0), atol=1e-3)
            np.testing.assert_allclose(hi, cw.max(axis=0), atol=1e-3)
    b = scene.bounds
    assert (b[0] <= tip.bounds[0]).all() and (b[1] >= tip.bounds[1]).all()


def test_nested_instancers_multiply(tmp_path):
    from pxr import Usd, UsdGeom

    path = write_stage(tmp_path, NESTED)
    scene = load_scene(path)
    assert len(scene.meshes) == 1
    ball = scene.meshes[0]
    assert ball.name == "/Outer/Row/Inner/Ball" and ball.instance_count == 6
    stage = Usd.Stage.Open(str(path))
    time = Usd.TimeCode.EarliestTime()
    outer_pi = UsdGeom.PointInstancer(stage.GetPrimAtPath("/Outer"))
    cache = UsdGeom.XformCache(time)
    row = stage.GetPrimAtPath("/Outer/Row")
    inner = stage.GetPrimAtPath("/Outer/Row/Inner")
    # inner instancer's space → world, per outer copy: rel(Inner, Row) · T_outer · world(Outer)
    rel_inner = _gf_rows(cache.GetLocalToWorldTransform(inner)) @ np.linalg.inv(_gf_rows(cache.GetLocalToWorldTransform(row)))
    outer = [rel_inner @ _gf_rows(x) @ _gf_rows(cache.GetLocalToWorldTransform(outer_pi.GetPrim()))
             for x in outer_pi.ComputeInstanceTransformsAtTime(time, time)]
    local = ball.positions.astype(np.float64)
    expected = _expected_world_points(stage, "/Outer/Row/Inner", "/Outer/Row/Inner/Ball", 0, local, outer=outer)
    got = [ball.world_positions(k) for k in range(6)]
    # same set of copies (the loader orders outer-major, the helper inner-major)
    want_centres = sorted(tuple(np.round(w.mean(axis=0), 5)) for w in expected)
    got_centres = sorted(tuple(np.round(g.mean(axis=0), 5)) for g in got)
    np.testing.assert_allclose(got_centres, want_centres, atol=1e-5)
    for g in got:
        match = [w for w in expected if np.allclose(w.mean(axis=0), g.mean(axis=0), atol=1e-5)]
        np.testing.assert_allclose(g, match[0], atol=1e-5)


def test_invisible_ids_and_invisible_prototypes(tmp_path):
    body = INSTANCER.replace("int64[] invisibleIds = [3]", "int64[] invisibleIds = [1, 3, 4]")
    scene = load_scene(write_stage(tmp_path, body))
    names = {m.name: m.instance_count for m in scene.meshes}
    assert names == {"/World/Inst/Protos/Box": 2}  # every Tip copy is hidden
    body = INSTANCER.replace('def Cube "Box" (prepend apiSchemas = ["MaterialBindingAPI"])\n            {',
                             'def Cube "Box" (prepend apiSchemas = ["MaterialBindingAPI"])\n            {\n                token visibility = "invisible"')
    scene = load_scene(write_stage(tmp_path, body, name="hidden_proto"))
    assert {m.name for m in scene.meshes} == {"/World/Inst/Protos/Arrow/Tip"}


def test_invisible_instancer_draws_nothing(tmp_path):
    body = INSTANCER.replace('def PointInstancer "Inst"\n    {', 'def PointInstancer "Inst"\n    {\n        token visibility = "invisible"')
    body += '\ndef Cube "Other"\n{\n}\n'
    scene = load_scene(write_stage(tmp_path, body))
    assert [m.name for m in scene.meshes] == ["/Other"]


def test_bad_instancer_names_the_prim(tmp_path):
    body = INSTANCER.replace("int[] protoIndices = [0, 1, 0, 1, 1]", "int[] protoIndices = [0, 1, 0, 1, 5]")
    with pytest.raises(SceneError, match="prim /World/Inst: protoIndices out of range"):
        load_scene(write_stage(tmp_path, body))


def test_instanced_scene_hash_differs_from_the_cage(tmp_path):
    # Derived hash covers instance transforms: moving one instance changes it.
    a = load_scene(write_stage(tmp_path, INSTANCER, name="a"))
    b = load_scene(write_stage(tmp_path, INSTANCER.replace("(0, 2, 0), (-2, 0, 0)", "(0, 2.5, 0), (-2, 0, 0)"), name="b"))
    assert a.derived_hash() != b.derived_hash()
    assert a.content_hash() != b.content_hash()


def test_point_instancer_stage_key_records_it(tmp_path):
    # References of such a stage rendered while instancers were skipped are stale; stages
    # without one keep their keys (no option entry).
    scene = load_scene(write_stage(tmp_path, INSTANCER))
    assert ("option", "point_instancer", "1") in scene.provenance
    plain = load_scene(write_stage(tmp_path, 'def Cube "Box"\n{\n}\n', name="plain"))
    assert not any(kind == "option" for kind, _, _ in plain.provenance)
