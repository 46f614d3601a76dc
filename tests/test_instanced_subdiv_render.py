"""Instanced and subdivided meshes in both renderers (issue 10 items 2, 3 and 7).

Done-when: the GL coverage mask and the Mitsuba reference's coverage mask agree, IoU >=
0.995, on instancers (rotations, scales, invisibleIds, nested) and subdivision surfaces
(authored here and the usd-wg-test-assets meshes). Tiny 64² renders with 8 spp: the mask
is decided by primary rays through pixel centres, not by the spp.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rtcompare.scene import load_scene
from rtcompare.scene.geometry import transform_normals
from rtcompare.scene.model import Camera, Mesh, Scene
from rtcompare.scene.shapes import look_at
from rtcompare.settings import RenderSettings
from test_point_instancer import INSTANCER, NESTED
from test_usd_subdivision import cube
from usd_helpers import write_stage

MIN_IOU = 0.995
SIZE = 64
MESHES = "usd-wg-test-assets/schemaTests/usdGeom/meshes"
SHARED_SUBDIV = [
    "subdiv_catmullClark/subdiv_catmullClark.usda",
    "subdiv_loop_triangles/subdiv_loop_triangles.usda",
    "subdiv_loop_quads/subdiv_loop_quads.usda",
    "subdiv_bilinear/subdiv_bilinear.usda",
]


def baked(scene: Scene) -> Scene:
    """The same scene with every instanced copy written out as a plain world-space mesh."""
    meshes = []
    for m in scene.meshes:
        if m.instances is None:
            meshes.append(m)
            continue
        for k, xf in enumerate(m.instances):
            det = np.linalg.det(xf[:3, :3])
            idx = m.indices if det > 0 else m.indices[:, [0, 2, 1]]
            tan = None
            if m.tangents is not None:
                t = m.tangents[:, :3].astype(np.float64) @ xf[:3, :3].T
                tan = np.concatenate([t / np.linalg.norm(t, axis=1, keepdims=True), m.tangents[:, 3:] * np.sign(det)], axis=1)
            meshes.append(Mesh(f"{m.name}#{k}", m.world_positions(k), transform_normals(xf, m.normals), idx,
                               material=m.material, uvs=m.uvs, tangents=tan, double_sided=m.double_sided))
    return replace(scene, meshes=tuple(meshes))


def close_up(scene: Scene, fov: float = 30.0) -> Scene:
    """``scene`` seen by a camera whose field of view its bounding sphere just fills.

    At 64² a mask IoU is only meaningful over several hundred covered pixels (one
    silhouette pixel of 100 is 1 %).
    """
    lo, hi = scene.bounds
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2
    d = radius / np.sin(np.radians(fov) / 2)
    eye = centre + d * np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    cam = Camera("<close-up>", look_at(eye, centre), fov, fov, near=d - radius * 1.5 if d > radius * 1.5 else d * 0.1, far=d + radius * 2)
    return replace(scene, camera=cam)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a[..., 0] > 0.5, b[..., 0] > 0.5
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def masks(scene: Scene, size: int = SIZE):
    from rtcompare.gl import render_gl
    from rtcompare.reference.render import render_reference

    settings = RenderSettings()
    gl = render_gl(scene, settings, size, size).aovs["mask"]
    ref = render_reference(scene, "visibility", size, size, settings, spp=8).mask
    return np.asarray(gl), np.asarray(ref)


def _assert_masks_agree(scene: Scene, min_pixels: int = 400, size: int = SIZE) -> float:
    gl, ref = masks(scene, size)
    assert gl.sum() >= min_pixels, f"{scene.name}: only {int(gl.sum())} covered pixels"
    score = iou(gl, ref)
    assert score >= MIN_IOU, f"{scene.name}: GL vs reference mask IoU {score:.4f} < {MIN_IOU}"
    return score


@pytest.mark.gl
def test_instanced_gl_matches_the_baked_scene(tmp_path):
    from rtcompare.gl import render_gl

    scene = load_scene(write_stage(tmp_path, INSTANCER))
    assert any(m.instances is not None for m in scene.meshes)
    settings = RenderSettings()
    a = render_gl(scene, settings, SIZE, SIZE).aovs
    b = render_gl(baked(scene), settings, SIZE, SIZE).aovs
    np.testing.assert_array_equal(a["mask"], b["mask"])
    for name in ("depth", "normal", "visibility", "shading"):
        # same triangles, transformed in the vertex shader instead of on the CPU: float32 rounding only
        assert np.abs(a[name] - b[name]).max() < 2e-3, name
    # GTAO: instanced and baked copies give the same AO, and its back-depth pass (thickness of
    # each occluder) sees the copies: it once drew every copy at the prototype's place, leaving
    # no back surface at all here (0 pixels against 72; at full size, ao.gtao_downsample = 1,
    # where the pass draws every pixel).
    from rtcompare.gl import Renderer

    gtao = settings.replace(**{"ao.technique": "gtao", "ao.gtao_downsample": 1})
    ga = render_gl(scene, gtao, SIZE, SIZE).aovs["ao"]
    gb = render_gl(baked(scene), gtao, SIZE, SIZE).aovs["ao"]
    assert np.abs(ga - gb).max() < 2e-2 and np.abs(ga - gb).mean() < 1e-3

    def back_depth(s):
        with Renderer(s) as r:
            r.render(gtao, SIZE, SIZE)
            inv = np.frombuffer(r._frame["back_depth"].read(), np.float32).reshape(-1, 2)[:, 0]
            return np.where(inv > 0, 1.0 / np.where(inv > 0, inv, 1.0), 0.0)  # view depth, 0 = none

    ba, bb = back_depth(scene), back_depth(baked(scene))
    assert (bb > 0).sum() > 0 and (ba > 0).sum() == (bb > 0).sum() and np.abs(ba - bb).max() < 1e-4


def test_bake_instances_matches_per_copy_transforms(tmp_path):
    from rtcompare.scene.geometry import bake_instances

    scene = load_scene(write_stage(tmp_path, INSTANCER))
    ref = baked(scene)
    for m in scene.meshes:
        p, n, idx = bake_instances(m.positions, m.normals, m.indices, m.instances)
        copies = [r for r in ref.meshes if r.name.startswith(m.name + "#")]
        np.testing.assert_allclose(p, np.concatenate([c.positions for c in copies]), atol=1e-6)
        np.testing.assert_allclose(n, np.concatenate([c.normals for c in copies]), atol=1e-6)
        offsets = np.cumsum([0] + [len(c.positions) for c in copies[:-1]])
        np.testing.assert_array_equal(idx, np.concatenate([c.indices.astype(np.int64) + o for c, o in zip(copies, offsets)]))


@pytest.mark.gl
@pytest.mark.mitsuba
@pytest.mark.parametrize("mitsuba_instances", [False, True], ids=["merged", "shapegroup"])
@pytest.mark.parametrize("body", [INSTANCER, NESTED], ids=["instancer", "nested"])
def test_instancer_masks_match(tmp_path, monkeypatch, body, mitsuba_instances):
    if mitsuba_instances:  # Mitsuba's shapegroup + instance path (used above INSTANCE_BAKE_LIMIT triangles)
        monkeypatch.setattr("rtcompare.reference.convert.INSTANCE_BAKE_LIMIT", 0)
    scene = close_up(load_scene(write_stage(tmp_path, body)))
    assert sum(m.instance_count for m in scene.meshes) >= 4
    _assert_masks_agree(scene, size=2 * SIZE)  # sparse copies: 128² for enough covered pixels


@pytest.mark.gl
@pytest.mark.mitsuba
def test_subdivided_cube_masks_match(tmp_path):
    body = cube('    double3 xformOp:rotateXYZ = (30, 40, 0)\n    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]')
    scene = close_up(load_scene(write_stage(tmp_path, body), subdiv_level=2))
    assert scene.triangle_count == 192
    _assert_masks_agree(scene)


@pytest.mark.gl
@pytest.mark.mitsuba
@pytest.mark.shared
@pytest.mark.parametrize("rel", SHARED_SUBDIV, ids=[p.split("/")[0] for p in SHARED_SUBDIV])
def test_usd_wg_subdivision_meshes_masks_match(shared_scenes, rel):
    path = shared_scenes / MESHES / rel
    if not path.is_file():
        pytest.skip(f"{path} not found")
    # rig none: the asset alone (the evaluation rig would add a ground plane to the mask)
    scene = load_scene(path, rig="none")
    cage = load_scene(path, rig="none", subdiv_level=0)
    # each level splits a quad into 4 quads (8 triangles for 2) and a triangle into 4
    assert scene.triangle_count == 4 * cage.triangle_count
    _assert_masks_agree(close_up(scene))


@pytest.mark.shared
def test_usd_wg_normals_types_load_as_subdivision_surfaces(shared_scenes):
    # 17 cubes with no subdivisionScheme (catmullClark) and normals of every type, some
    # mistyped (int normals = 7): each is refined, authored normals dropped with one warning.
    path = shared_scenes / MESHES / "normals_types/normalsTypes.usda"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    scene = load_scene(path, rig="none")
    cage = load_scene(path, rig="none", subdiv_level=0)
    assert scene.triangle_count == 4 * cage.triangle_count
    assert sum("normals ignored on subdivision surfaces" in w for w in scene.warnings) == 1
    assert any("/World/int:" in w and "not an array of 3-vectors" in w for w in cage.warnings)
