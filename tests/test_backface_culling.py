"""Back-face culling of closed meshes in the shadow-map pass.

``maths.closed_orientation`` decides which meshes are closed and which way
they wind; the renderer culls their back faces (``Renderer._cull``) in the
shadow maps only while the light is outside their bounds. Checked here: the classification on closed, reversed, open, seamed
and broken meshes; that culling changes no AOV of a scene of closed meshes
(either winding) lit from outside; and that a lamp inside a closed room
(and a camera) still light and see it as without culling.
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.gl import maths
from rtcompare.scene import SphereLight
from rtcompare.scene import shapes

from gl_helpers import box, camera, ground, lambert, require_gl, scene


def _cube():
    g = shapes.tessellate_cube(1.0)
    return g.positions, g.indices


def test_a_closed_mesh_and_its_winding():
    p, t = _cube()
    assert maths.closed_orientation(p, t) == 1  # 24 split vertices, welded by position
    assert maths.closed_orientation(p, t[:, ::-1]) == -1
    s = shapes.tessellate_sphere(0.5)
    # a UV sphere: a seam of split vertices and degenerate triangles at the poles
    assert maths.closed_orientation(s.positions, s.indices) == 1
    # a world transform that mirrors (negative determinant) reverses the winding seen from outside
    assert maths.closed_orientation(p * np.array([-1.0, 1.0, 1.0]), t) == -1


def test_open_or_inconsistent_meshes_are_not_closed():
    p, t = _cube()
    assert maths.closed_orientation(p, t[1:]) == 0  # a triangle missing: a hole
    flipped = t.copy()
    flipped[0] = flipped[0, ::-1]
    assert maths.closed_orientation(p, flipped) == 0  # one triangle wound the other way
    # two closed pieces in one mesh, wound opposite ways: neither side may be culled
    two = np.concatenate([p, p + 3.0]), np.concatenate([t, t[:, ::-1] + len(p)])
    assert maths.closed_orientation(*two) == 0
    assert maths.closed_orientation(np.concatenate([p, p + 3.0]), np.concatenate([t, t + len(p)])) == 1
    plane = shapes.tessellate_plane(2.0, 2.0, "Y", segments=2)
    assert maths.closed_orientation(plane.positions, plane.indices) == 0
    assert maths.closed_orientation(p, t[:0]) == 0


@pytest.fixture(scope="module")
def ctx():
    return require_gl()


def _render(sc, cull: bool, settings=None, size=96):
    import moderngl

    from rtcompare.gl import Renderer
    from rtcompare.settings import RenderSettings

    with Renderer(sc) as r:
        if not cull:
            r._cull = lambda group, *view_and_eye: r.ctx.disable(moderngl.CULL_FACE)
        assert any(g.closed for g in r._groups) or not cull
        return r.render(settings or RenderSettings(), size, size).aovs


@pytest.mark.gl
@pytest.mark.parametrize("mirrored", [False, True])
def test_culling_changes_no_aov_seen_from_outside(ctx, mirrored):
    # Boxes and a sphere on a ground under a sphere light (cube shadow map);
    # mirrored: the same meshes wound the other way (the renderer culls their front side).
    def flip(m):
        if not mirrored:
            return m
        from dataclasses import replace

        return replace(m, indices=np.ascontiguousarray(m.indices[:, ::-1]))

    sphere = shapes.make_mesh("/ball", shapes.tessellate_sphere(0.3), shapes.translate(0.6, 0.3, 0.2))
    meshes = [ground(4.0, segments=4), flip(box("/a", 0.6, (-0.5, 0.3, 0.0))), flip(box("/b", 0.3, (0.2, 0.5, -0.5))), flip(sphere)]
    light = SphereLight("/l", (-1.0, 2.5, 1.0), 0.2, (60.0, 60.0, 60.0))
    sc = scene(meshes, [lambert()], [light], camera((1.5, 2.0, 2.5), (0.0, 0.3, 0.0), fov=45.0))
    on, off = _render(sc, True), _render(sc, False)
    assert (on["mask"] > 0).mean() > 0.5 and 0.05 < (on["visibility"] < 0.5).mean() < 0.9
    for name in on:
        np.testing.assert_array_equal(on[name], off[name], err_msg=name)


@pytest.mark.gl
def test_a_lamp_inside_a_closed_room_lights_it_as_without_culling(ctx):
    # the camera inside a 4 m closed room (its faces wound outwards), a lamp inside too
    room = box("/room", 4.0, (0.0, 2.0, 0.0))
    assert maths.closed_orientation(room.positions, room.indices) == 1
    light = SphereLight("/l", (0.5, 3.0, 0.5), 0.2, (30.0, 30.0, 30.0))
    sc = scene([room, box("/crate", 0.5, (0.0, 0.25, -1.0))], [lambert()], [light], camera((0.0, 1.5, 1.5), (0.0, 0.5, -1.0), fov=60.0))
    on, off = _render(sc, True), _render(sc, False)
    assert (on["mask"] > 0).all(), "every pixel sees a wall, the floor or the crate"
    for name in on:
        np.testing.assert_array_equal(on[name], off[name], err_msg=name)


def _instanced_cubes(signs):
    from dataclasses import replace

    cube = box("/proto", 0.3, (0.0, 0.0, 0.0))
    inst = []
    for k, sx in enumerate(signs):
        m = shapes.translate(-0.8 + 0.6 * k, 0.3, 0.0) @ shapes.scale(sx, 1.0, 1.0)
        inst.append(m)
    return replace(cube, instances=np.stack(inst))


def test_instanced_copies_are_closed_only_when_none_or_all_mirror():
    from rtcompare.gl.renderer import _instanced_closed

    sc = scene([_instanced_cubes([1.0, 1.0])], [lambert()], [], camera((0.0, 1.0, 3.0), (0.0, 0.3, 0.0)))
    assert _instanced_closed(sc.meshes[0], sc) == 1
    sc = scene([_instanced_cubes([-1.0, -1.0])], [lambert()], [], camera((0.0, 1.0, 3.0), (0.0, 0.3, 0.0)))
    assert _instanced_closed(sc.meshes[0], sc) == -1
    sc = scene([_instanced_cubes([1.0, -1.0])], [lambert()], [], camera((0.0, 1.0, 3.0), (0.0, 0.3, 0.0)))
    assert _instanced_closed(sc.meshes[0], sc) == 0


@pytest.mark.gl
@pytest.mark.parametrize("signs", [(1.0, 1.0, 1.0), (-1.0, -1.0, -1.0)])
def test_culling_instanced_copies_changes_no_aov(ctx, signs):
    light = SphereLight("/l", (-1.0, 2.5, 1.0), 0.2, (60.0, 60.0, 60.0))
    sc = scene([ground(4.0, segments=4), _instanced_cubes(signs)], [lambert()], [light], camera((1.5, 2.0, 2.5), (0.0, 0.3, 0.0), fov=45.0))
    on, off = _render(sc, True), _render(sc, False)
    assert 0.02 < (on["visibility"] < 0.5).mean() < 0.9
    for name in on:
        np.testing.assert_array_equal(on[name], off[name], err_msg=name)
