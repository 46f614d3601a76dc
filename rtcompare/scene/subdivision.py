"""Uniform refinement of USD subdivision surfaces: Catmull-Clark, Loop and bilinear.

Pure numpy, no USD: ``refine(cage, scheme, level)`` returns the polygons of the
surface after ``level`` uniform refinement steps (not the limit surface), which the
loader then triangulates like any other mesh, so that the GL renderer and the Mitsuba
reference see the same triangles.

Why our own: no maintained OpenSubdiv Python binding is installable here (PyPI has
none that builds on CPython 3.11 without a C++ toolchain), and ``usd-core`` ships no
``pxr.PxOsd`` module at all. The rules below are the textbook ones (Catmull & Clark
1978; Loop 1987; DeRose et al. 1998 for semi-sharp creases), the same as OpenSubdiv's
for the cases tested in ``tests/test_subdivision.py``.

Rules and choices
-----------------
- Catmull-Clark works on any polygons (each n-gon becomes n quads); Loop needs
  triangles, and other polygons are fan-triangulated first (the caller warns); bilinear
  splits each n-gon into n quads with linear rules.
- Creases: ``creaseIndices``/``creaseLengths``/``creaseSharpnesses`` give edge
  sharpness s. An edge with s >= 1 uses the sharp rule (midpoint); 0 < s < 1 blends
  the smooth and sharp rules by s; child edges inherit s − 1 (semi-sharp creases
  soften after ⌈s⌉ levels). ``cornerIndices``/``cornerSharpnesses`` likewise; a
  corner vertex keeps its position while its sharpness is >= 1.
- A vertex with one incident sharp edge is smooth, with two it follows the crease
  rule, with more it is a corner. A semi-sharp vertex blends by the mean sharpness of
  its sharp edges.
- Boundaries: ``interpolateBoundary`` ``edgeAndCorner`` (USD's default) makes boundary
  edges infinitely sharp and a boundary vertex of a single face a corner;
  ``edgeOnly`` keeps the crease rule at such vertices; ``none`` is treated as
  ``edgeOnly`` (the boundary faces are drawn, not dropped), with a note in the caller.
- Face-varying data (texture coordinates) is refined linearly inside each face
  (``faceVaryingLinearInterpolation = all``), vertex data with the surface's scheme,
  varying data linearly; uniform data follows each child face's parent.
- Non-manifold edges (more than two faces) are treated as sharp.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SCHEMES = ("catmullClark", "loop", "bilinear")
BOUNDARY_RULES = ("edgeAndCorner", "edgeOnly", "none")


@dataclass
class Cage:
    """A polygon mesh and the data that rides on it.

    Attributes
    ----------
    points : (P, D) float64
        Vertex positions (or any vertex data refined with the scheme; D is usually 3).
    counts : (F,) int64
        Corners per face.
    indices : (C,) int64
        Face-vertex indices into ``points``, C = counts.sum().
    parent : (F,) int64
        The original (level 0) face each face came from.
    creases : dict of (int, int) -> float
        Edge (sorted vertex pair) → sharpness (> 0 only).
    corners : dict of int -> float
        Vertex → sharpness (> 0 only).
    vertex_data : list of (P, K) float64
        Extra per-vertex arrays refined with the scheme.
    varying_data : list of (P, K) float64
        Per-vertex arrays refined linearly.
    face_varying : list of (C, K) float64
        Per-face-corner arrays refined linearly inside each face.
    """

    points: np.ndarray
    counts: np.ndarray
    indices: np.ndarray
    parent: np.ndarray | None = None
    creases: dict = field(default_factory=dict)
    corners: dict = field(default_factory=dict)
    vertex_data: list = field(default_factory=list)
    varying_data: list = field(default_factory=list)
    face_varying: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64)
        self.counts = np.asarray(self.counts, dtype=np.int64).reshape(-1)
        self.indices = np.asarray(self.indices, dtype=np.int64).reshape(-1)
        if self.parent is None:
            self.parent = np.arange(len(self.counts), dtype=np.int64)


def crease_map(crease_indices, crease_lengths, crease_sharpnesses) -> dict:
    """USD crease attributes → {(a, b) sorted: sharpness} (the largest one where edges repeat).

    ``creaseSharpnesses`` holds one value per crease (all its edges) or one per edge.
    """
    idx = np.asarray(crease_indices if crease_indices is not None else [], dtype=np.int64)
    lengths = np.asarray(crease_lengths if crease_lengths is not None else [], dtype=np.int64)
    sharp = np.asarray(crease_sharpnesses if crease_sharpnesses is not None else [], dtype=np.float64)
    if lengths.sum() != len(idx):
        raise ValueError(f"creaseLengths sum to {int(lengths.sum())}, creaseIndices has {len(idx)}")
    n_edges = int(np.maximum(lengths - 1, 0).sum())
    per_edge = len(sharp) == n_edges and len(sharp) != len(lengths)
    if not per_edge and len(sharp) != len(lengths):
        raise ValueError(f"creaseSharpnesses has {len(sharp)} values for {len(lengths)} creases ({n_edges} edges)")
    out: dict = {}
    start, e = 0, 0
    for k, n in enumerate(lengths):
        chain = idx[start : start + n]
        for j in range(len(chain) - 1):
            s = float(sharp[e] if per_edge else sharp[k])
            e += 1
            if s > 0:
                key = (int(min(chain[j], chain[j + 1])), int(max(chain[j], chain[j + 1])))
                out[key] = max(out.get(key, 0.0), s)
        start += n
    return out


def corner_map(corner_indices, corner_sharpnesses) -> dict:
    """USD corner attributes → {vertex: sharpness}."""
    idx = np.asarray(corner_indices if corner_indices is not None else [], dtype=np.int64)
    sharp = np.asarray(corner_sharpnesses if corner_sharpnesses is not None else [], dtype=np.float64)
    if len(idx) != len(sharp):
        raise ValueError(f"cornerSharpnesses has {len(sharp)} values for {len(idx)} cornerIndices")
    return {int(i): float(s) for i, s in zip(idx, sharp) if s > 0}


def triangulate_cage(cage: Cage) -> Cage:
    """Fan-triangulate the non-triangle faces (for Loop); face-varying data follows its corners."""
    from .geometry import fan_triangulate

    if (cage.counts == 3).all():
        return cage
    corners, faces = fan_triangulate(cage.counts)
    flat = corners.reshape(-1)
    return Cage(
        cage.points, np.full(len(corners), 3), cage.indices[flat], cage.parent[faces],
        dict(cage.creases), dict(cage.corners), list(cage.vertex_data), list(cage.varying_data),
        [fv[flat] for fv in cage.face_varying],
    )


def refine(cage: Cage, scheme: str, level: int, boundary: str = "edgeAndCorner") -> Cage:
    """Refine ``cage`` ``level`` times with ``scheme`` (see the module docstring).

    Returns
    -------
    Cage
        Quads (Catmull-Clark, bilinear) or triangles (Loop); ``parent`` maps each
        face to its level-0 face; level 0 returns the cage unchanged.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"unknown subdivision scheme {scheme!r}")
    if scheme == "loop":
        cage = triangulate_cage(cage)
    for _ in range(int(level)):
        cage = _loop_step(cage, boundary) if scheme == "loop" else _quad_step(cage, scheme == "bilinear", boundary)
    return cage


# --------------------------------------------------------------------------- topology


@dataclass
class _Topology:
    edges: np.ndarray  # (E, 2) sorted vertex pairs
    corner_edge: np.ndarray  # (C,) edge of corner i -> i+1 within its face
    edge_faces: np.ndarray  # (E,) number of incident faces
    face_of_corner: np.ndarray  # (C,)
    starts: np.ndarray  # (F,)
    next_corner: np.ndarray  # (C,)
    prev_corner: np.ndarray  # (C,)
    sharp: np.ndarray  # (E,) sharpness (inf for boundary / non-manifold)


def _topology(cage: Cage, boundary: str, vertex_count: int) -> _Topology:
    counts, idx = cage.counts, cage.indices
    nf = len(counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]) if nf else np.zeros(0, np.int64)
    face_of_corner = np.repeat(np.arange(nf), counts)
    local = np.arange(len(idx)) - starts[face_of_corner]
    next_corner = starts[face_of_corner] + (local + 1) % counts[face_of_corner]
    prev_corner = starts[face_of_corner] + (local - 1) % counts[face_of_corner]
    a, b = idx, idx[next_corner]
    pairs = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    edges, corner_edge = np.unique(pairs, axis=0, return_inverse=True)
    corner_edge = corner_edge.reshape(-1)
    edge_faces = np.bincount(corner_edge, minlength=len(edges))
    sharp = np.zeros(len(edges))
    if cage.creases:
        lookup = {(int(x), int(y)): k for k, (x, y) in enumerate(edges)}
        for key, s in cage.creases.items():
            k = lookup.get(key)
            if k is not None:
                sharp[k] = s
    # Boundary and non-manifold edges are infinitely sharp (boundary interpolation on).
    sharp[edge_faces != 2] = np.inf
    return _Topology(edges, corner_edge, edge_faces, face_of_corner, starts, next_corner, prev_corner, sharp)


def _vertex_rule_weights(cage: Cage, topo: _Topology, n_points: int, boundary: str):
    """Per-vertex (sharp-edge count, blend weight toward the sharp rule, is-corner) ."""
    e_sharp = topo.sharp > 0
    count = np.zeros(n_points, dtype=np.int64)
    weight = np.zeros(n_points)
    for c in (0, 1):
        np.add.at(count, topo.edges[e_sharp, c], 1)
        np.add.at(weight, topo.edges[e_sharp, c], np.minimum(topo.sharp[e_sharp], 1.0))
    blend = np.where(count > 0, weight / np.maximum(count, 1), 0.0)
    corner = np.zeros(n_points, dtype=bool)
    corner_w = np.zeros(n_points)
    for v, s in cage.corners.items():
        if 0 <= v < n_points:
            corner[v] = True
            corner_w[v] = min(s, 1.0)
    if boundary == "edgeAndCorner":
        # A boundary vertex of a single face (valence 2 on the boundary) is a corner.
        faces_at = np.bincount(cage.indices, minlength=n_points)
        boundary_edges = topo.edge_faces == 1
        bcount = np.zeros(n_points, dtype=np.int64)
        for c in (0, 1):
            np.add.at(bcount, topo.edges[boundary_edges, c], 1)
        auto = (faces_at == 1) & (bcount == 2)
        corner_w[auto] = 1.0
        corner |= auto
    return count, blend, corner, corner_w


def _child_creases(cage: Cage, topo: _Topology, edge_point_base: int) -> tuple[dict, dict]:
    creases = {}
    for k in np.flatnonzero((topo.sharp > 1.0) & np.isfinite(topo.sharp) & (topo.edge_faces == 2)):
        a, b = topo.edges[k]
        s, e = float(topo.sharp[k]), edge_point_base + int(k)
        # the children (a, e) and (e, b), with sorted keys like every crease entry
        creases[(int(a), e)] = s - 1.0
        creases[(int(b), e)] = s - 1.0
    corners = {v: s - 1.0 for v, s in cage.corners.items() if s > 1.0}
    return creases, corners


# --------------------------------------------------------------------------- Catmull-Clark / bilinear


def _quad_step(cage: Cage, linear: bool, boundary: str) -> Cage:
    n_points = len(cage.points)
    topo = _topology(cage, boundary, n_points)
    nf, ne, nc = len(cage.counts), len(topo.edges), len(cage.indices)
    fc = topo.face_of_corner

    def face_points(data: np.ndarray) -> np.ndarray:
        acc = np.zeros((nf, data.shape[1]))
        np.add.at(acc, fc, data[cage.indices])
        return acc / cage.counts[:, None]

    def refine_vertex(data: np.ndarray, smooth: bool) -> np.ndarray:
        fp = face_points(data)
        mid = (data[topo.edges[:, 0]] + data[topo.edges[:, 1]]) / 2.0
        if not smooth:
            return np.concatenate([data, mid, fp])
        # Edge points: smooth = average of the endpoints and the two face points.
        face_sum = np.zeros((ne, data.shape[1]))
        np.add.at(face_sum, topo.corner_edge, fp[fc])
        interior = topo.edge_faces == 2
        smooth_e = np.where(interior[:, None], (data[topo.edges[:, 0]] + data[topo.edges[:, 1]] + face_sum) / 4.0, mid)
        w = np.clip(topo.sharp, 0.0, 1.0)[:, None]
        ep = (1.0 - w) * smooth_e + w * mid
        # Vertex points.
        valence = np.zeros(n_points)
        for c in (0, 1):
            np.add.at(valence, topo.edges[:, c], 1.0)
        faces_at = np.bincount(cage.indices, minlength=n_points).astype(np.float64)
        q = np.zeros_like(data)
        np.add.at(q, cage.indices, fp[fc])
        q /= np.maximum(faces_at, 1.0)[:, None]
        r = np.zeros_like(data)
        for c in (0, 1):
            np.add.at(r, topo.edges[:, c], mid)
        r /= np.maximum(valence, 1.0)[:, None]
        n = np.maximum(valence, 1.0)[:, None]
        smooth_v = (q + 2.0 * r + (n - 3.0) * data) / n
        count, blend, corner, corner_w = _vertex_rule_weights(cage, topo, n_points, boundary)
        crease_v = data * 0.75
        sharp_e = topo.sharp > 0
        nb = np.zeros_like(data)
        for c, o in ((0, 1), (1, 0)):
            np.add.at(nb, topo.edges[sharp_e, c], data[topo.edges[sharp_e, o]])
        crease_v = crease_v + nb / 8.0
        vp = smooth_v.copy()
        two = count == 2
        vp[two] = (1.0 - blend[two, None]) * smooth_v[two] + blend[two, None] * crease_v[two]
        many = count > 2
        vp[many] = (1.0 - blend[many, None]) * smooth_v[many] + blend[many, None] * data[many]
        vp[corner] = (1.0 - corner_w[corner, None]) * vp[corner] + corner_w[corner, None] * data[corner]
        unused = faces_at == 0
        vp[unused] = data[unused]
        return np.concatenate([vp, ep, fp])

    points = refine_vertex(cage.points, not linear)
    vertex_data = [refine_vertex(d, not linear) for d in cage.vertex_data]
    varying = [refine_vertex(d, False) for d in cage.varying_data]
    # Child quad of corner i: (v_i, e(i, i+1), f, e(i-1, i)).
    e_next = n_points + topo.corner_edge
    e_prev = n_points + topo.corner_edge[topo.prev_corner]
    f_pt = n_points + ne + fc
    quads = np.stack([cage.indices, e_next, f_pt, e_prev], axis=1).reshape(-1)
    fvar = []
    for d in cage.face_varying:
        acc = np.zeros((nf, d.shape[1]))
        np.add.at(acc, fc, d)
        centre = (acc / cage.counts[:, None])[fc]
        fvar.append(np.stack([d, (d + d[topo.next_corner]) / 2.0, centre, (d + d[topo.prev_corner]) / 2.0], axis=1).reshape(-1, d.shape[1]))
    creases, corners = _child_creases(cage, topo, n_points)
    return Cage(points, np.full(nc, 4), quads, cage.parent[fc], creases, corners, vertex_data, varying, fvar)


# --------------------------------------------------------------------------- Loop


def _loop_beta(n: np.ndarray) -> np.ndarray:
    """Loop's (1987) vertex weight for valence n."""
    n = np.maximum(n, 1.0)
    return (5.0 / 8.0 - (3.0 / 8.0 + np.cos(2.0 * np.pi / n) / 4.0) ** 2) / n


def _loop_step(cage: Cage, boundary: str) -> Cage:
    n_points = len(cage.points)
    topo = _topology(cage, boundary, n_points)
    ne, nc = len(topo.edges), len(cage.indices)
    nf = len(cage.counts)

    def refine_vertex(data: np.ndarray, smooth: bool) -> np.ndarray:
        a, b = data[topo.edges[:, 0]], data[topo.edges[:, 1]]
        mid = (a + b) / 2.0
        if not smooth:
            return np.concatenate([data, mid])
        # Opposite vertex of each corner's edge within its triangle.
        opp_sum = np.zeros((ne, data.shape[1]))
        np.add.at(opp_sum, topo.corner_edge, data[cage.indices[topo.prev_corner]])
        interior = (topo.edge_faces == 2)[:, None]
        smooth_e = np.where(interior, 3.0 / 8.0 * (a + b) + opp_sum / 8.0, mid)
        w = np.clip(topo.sharp, 0.0, 1.0)[:, None]
        ep = (1.0 - w) * smooth_e + w * mid
        valence = np.zeros(n_points)
        nb = np.zeros_like(data)
        for c, o in ((0, 1), (1, 0)):
            np.add.at(valence, topo.edges[:, c], 1.0)
            np.add.at(nb, topo.edges[:, c], data[topo.edges[:, o]])
        beta = _loop_beta(valence)[:, None]
        smooth_v = (1.0 - valence[:, None] * beta) * data + beta * nb
        count, blend, corner, corner_w = _vertex_rule_weights(cage, topo, n_points, boundary)
        sharp_e = topo.sharp > 0
        snb = np.zeros_like(data)
        for c, o in ((0, 1), (1, 0)):
            np.add.at(snb, topo.edges[sharp_e, c], data[topo.edges[sharp_e, o]])
        crease_v = 0.75 * data + snb / 8.0
        vp = smooth_v.copy()
        two = count == 2
        vp[two] = (1.0 - blend[two, None]) * smooth_v[two] + blend[two, None] * crease_v[two]
        many = count > 2
        vp[many] = (1.0 - blend[many, None]) * smooth_v[many] + blend[many, None] * data[many]
        vp[corner] = (1.0 - corner_w[corner, None]) * vp[corner] + corner_w[corner, None] * data[corner]
        unused = np.bincount(cage.indices, minlength=n_points) == 0
        vp[unused] = data[unused]
        return np.concatenate([vp, ep])

    points = refine_vertex(cage.points, True)
    vertex_data = [refine_vertex(d, True) for d in cage.vertex_data]
    varying = [refine_vertex(d, False) for d in cage.varying_data]
    tri = cage.indices.reshape(-1, 3)
    e = (n_points + topo.corner_edge).reshape(-1, 3)  # e[:, i] = edge (i, i+1)
    # Children: three corner triangles and the middle one, counter-clockwise like the parent.
    children = np.stack([
        np.stack([tri[:, 0], e[:, 0], e[:, 2]], axis=1),
        np.stack([tri[:, 1], e[:, 1], e[:, 0]], axis=1),
        np.stack([tri[:, 2], e[:, 2], e[:, 1]], axis=1),
        np.stack([e[:, 0], e[:, 1], e[:, 2]], axis=1),
    ], axis=1).reshape(-1)
    fvar = []
    for d in cage.face_varying:
        t = d.reshape(nf, 3, -1)
        m01, m12, m20 = (t[:, 0] + t[:, 1]) / 2, (t[:, 1] + t[:, 2]) / 2, (t[:, 2] + t[:, 0]) / 2
        fvar.append(np.stack([t[:, 0], m01, m20, t[:, 1], m12, m01, t[:, 2], m20, m12, m01, m12, m20], axis=1).reshape(-1, d.shape[1]))
    creases, corners = _child_creases(cage, topo, n_points)
    return Cage(points, np.full(4 * nf, 3), children, np.repeat(cage.parent, 4), creases, corners, vertex_data, varying, fvar)
