"""Subdivision rules against known cases (rtcompare.scene.subdivision; issue 10 item 3).

Expected values are worked out by hand from the published rules:
Catmull & Clark (1978) face/edge/vertex points, the Catmull-Clark limit position of a
regular valence-3 corner (Halstead et al. 1993: (n²·v + 4·Σe + Σf) / (n(n + 5))), Loop
(1987) with β = 3/16 at valence 3, DeRose et al. (1998) crease rules.
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.scene.subdivision import Cage, corner_map, crease_map, refine

# The unit cube as the usd-wg-test-assets subdiv meshes author it, scaled to ±1.
CUBE_POINTS = 2.0 * np.array([(-0.5, -0.5, -0.5), (0.5, -0.5, -0.5), (-0.5, 0.5, -0.5), (0.5, 0.5, -0.5),
                              (-0.5, -0.5, 0.5), (0.5, -0.5, 0.5), (-0.5, 0.5, 0.5), (0.5, 0.5, 0.5)])
CUBE_FACES = [0, 4, 6, 2, 0, 1, 5, 4, 4, 5, 7, 6, 3, 7, 5, 1, 6, 7, 3, 2, 2, 3, 1, 0]
CUBE_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]


def cube(**kw) -> Cage:
    return Cage(CUBE_POINTS, [4] * 6, CUBE_FACES, **kw)


def test_catmull_clark_cube_level_one_points():
    out = refine(cube(), "catmullClark", 1)
    assert len(out.points) == 8 + 12 + 6 and len(out.counts) == 24 and (out.counts == 4).all()
    # vertex points: (Q + 2R + (n - 3)V) / n = (1/3 + 4/3) / 3 = 5/9 per coordinate
    np.testing.assert_allclose(np.abs(out.points[:8]), 5.0 / 9.0, atol=1e-12)
    # edge points: mean of the 2 ends and 2 face points, e.g. (1, 1, 0) → (0.75, 0.75, 0)
    e = np.sort(np.abs(out.points[8:20]), axis=1)
    np.testing.assert_allclose(e, np.tile([0.0, 0.75, 0.75], (12, 1)), atol=1e-12)
    # face points: the face centres (±1 on one axis)
    f = np.sort(np.abs(out.points[20:]), axis=1)
    np.testing.assert_allclose(f, np.tile([0.0, 0.0, 1.0], (6, 1)), atol=1e-12)
    # every child face keeps its parent's orientation: outward normals
    quads = out.indices.reshape(-1, 4)
    p = out.points
    n = np.cross(p[quads[:, 1]] - p[quads[:, 0]], p[quads[:, 3]] - p[quads[:, 0]])
    centre = p[quads].mean(axis=1)
    assert ((n * centre).sum(axis=1) > 0).all() or ((n * centre).sum(axis=1) < 0).all()


def test_catmull_clark_cube_converges_to_the_limit_corner():
    # Limit of the corner from the level-1 mesh: (9·5/9 + 4·1.5 + 1) / 24 = 0.5 per coordinate.
    out = refine(cube(), "catmullClark", 5)
    np.testing.assert_allclose(np.abs(out.points[:8]), 0.5, atol=2e-4)
    r = np.linalg.norm(out.points, axis=1)
    assert 0.8 < r.min() and r.max() < 0.87  # a rounded box, inside the cage


def test_infinitely_sharp_creases_keep_the_cube():
    creases = crease_map([a for e in CUBE_EDGES for a in e], [2] * 12, [10.0] * 12)
    out = refine(cube(creases=creases), "catmullClark", 3)
    # every refined point stays on the cube's surface, the corners stay put
    np.testing.assert_allclose(np.abs(out.points).max(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(out.points[:8], CUBE_POINTS)


def test_one_crease_edge_follows_the_crease_rule():
    # Edge (0, 1) sharp: its edge point is the midpoint; its ends use (E1 + E2 + 6V)/8 only
    # with two sharp edges, so with one they stay smooth (same as without the crease).
    creases = crease_map([0, 1], [2], [5.0])
    sharp = refine(cube(creases=creases), "catmullClark", 1)
    smooth = refine(cube(), "catmullClark", 1)
    e01 = 8 + [tuple(sorted(e)) for e in sorted({tuple(sorted(e)) for e in CUBE_EDGES})].index((0, 1))
    np.testing.assert_allclose(sharp.points[e01], (CUBE_POINTS[0] + CUBE_POINTS[1]) / 2, atol=1e-12)
    np.testing.assert_allclose(sharp.points[:8], smooth.points[:8], atol=1e-12)
    # a chain of two sharp edges through vertex 0: crease rule at 0
    creases = crease_map([1, 0, 2], [3], [5.0])
    out = refine(cube(creases=creases), "catmullClark", 1)
    np.testing.assert_allclose(out.points[0], (CUBE_POINTS[1] + CUBE_POINTS[2] + 6 * CUBE_POINTS[0]) / 8, atol=1e-12)
    # semi-sharp (0.5): halfway between the smooth and the sharp edge point
    half = refine(cube(creases=crease_map([0, 1], [2], [0.5])), "catmullClark", 1)
    np.testing.assert_allclose(half.points[e01], (sharp.points[e01] + smooth.points[e01]) / 2, atol=1e-12)


def test_semi_sharp_crease_decays_per_level():
    sharp2 = refine(cube(creases=crease_map([0, 1], [2], [2.0])), "catmullClark", 1)
    assert sorted(sharp2.creases.values()) == [1.0, 1.0]
    sharp1 = refine(cube(creases=crease_map([0, 1], [2], [1.0])), "catmullClark", 1)
    assert not sharp1.creases


def test_corner_vertex_stays():
    out = refine(cube(corners=corner_map([7], [10.0])), "catmullClark", 2)
    np.testing.assert_allclose(out.points[7], CUBE_POINTS[7])
    assert abs(out.points[6]).max() < 1.0  # the others are smoothed


def test_bilinear_plane_is_split_linearly_with_uvs():
    # A 2×1 quad grid in the z = 0 plane: bilinear keeps it flat and splits uvs linearly.
    pts = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)]
    uv = np.array([(0, 0), (0.5, 0), (0.5, 1), (0, 1), (0.5, 0), (1, 0), (1, 1), (0.5, 1)], float)
    cage = Cage(pts, [4, 4], [0, 1, 4, 3, 1, 2, 5, 4], face_varying=[uv])
    out = refine(cage, "bilinear", 2)
    assert len(out.counts) == 32 and (out.parent[:16] == 0).all() and (out.parent[16:] == 1).all()
    np.testing.assert_allclose(out.points[:, 2], 0.0)
    xs = np.unique(np.round(out.points[:, 0], 12))
    np.testing.assert_allclose(xs, np.arange(9) / 4)
    # uv = (x / 2, y) everywhere: linear in each face
    fv = out.face_varying[0]
    p = out.points[out.indices]
    np.testing.assert_allclose(fv, np.stack([p[:, 0] / 2, p[:, 1]], axis=1), atol=1e-12)


def test_boundary_of_a_catmull_clark_plane_is_a_crease_with_corners():
    # Open 2×2 grid: boundary edges are sharp (edgeAndCorner), its 4 corners stay.
    pts = [(x, y, 0) for y in range(3) for x in range(3)]
    faces = [0, 1, 4, 3, 1, 2, 5, 4, 3, 4, 7, 6, 4, 5, 8, 7]
    out = refine(Cage(pts, [4] * 4, faces), "catmullClark", 1)
    np.testing.assert_allclose(out.points[[0, 2, 6, 8]], np.asarray(pts, float)[[0, 2, 6, 8]])
    # boundary vertex 1 (valence 3): crease rule (p0 + p2 + 6 p1) / 8 = p1 on a straight edge
    np.testing.assert_allclose(out.points[1], pts[1])
    np.testing.assert_allclose(out.points[:, 2], 0.0)
    edge_only = refine(Cage(pts, [4] * 4, faces), "catmullClark", 1, boundary="edgeOnly")
    assert not np.allclose(edge_only.points[0], pts[0])  # corners follow the crease rule


def test_loop_tetrahedron_level_one():
    tet = np.array([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)], float)
    faces = [0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2]
    out = refine(Cage(tet, [3] * 4, faces), "loop", 1)
    assert len(out.points) == 4 + 6 and len(out.counts) == 16 and (out.counts == 3).all()
    # vertex: (1 − 3β) v + β Σ neighbours with β = 3/16: 7/16·1 + 3/16·(−1) = 1/4
    np.testing.assert_allclose(out.points[:4], tet / 4, atol=1e-12)
    # edge (0, 1): 3/8 (a + b) + 1/8 (c + d) = (0.5, 0, 0)
    edge_points = out.points[4:]
    assert any(np.allclose(e, (0.5, 0, 0)) for e in edge_points)
    np.testing.assert_allclose(np.sort(np.abs(edge_points), axis=1), np.tile([0, 0, 0.5], (6, 1)), atol=1e-12)


def test_loop_triangulates_quads_first():
    out = refine(cube(), "loop", 1)
    assert (out.counts == 3).all() and len(out.counts) == 12 * 4
    assert set(out.parent.tolist()) == set(range(6))


def test_crease_attributes_are_validated():
    with pytest.raises(ValueError, match="creaseLengths"):
        crease_map([0, 1, 2], [2], [1.0])
    with pytest.raises(ValueError, match="creaseSharpnesses"):
        crease_map([0, 1, 2], [3], [1.0, 2.0, 3.0])
    # one sharpness per edge is accepted too
    assert crease_map([0, 1, 2], [3], [1.0, 2.0]) == {(0, 1): 1.0, (1, 2): 2.0}
    with pytest.raises(ValueError, match="cornerSharpnesses"):
        corner_map([0, 1], [1.0])
