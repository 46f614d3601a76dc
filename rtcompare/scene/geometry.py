"""Pure geometry helpers shared by the USD loader, the built-in scenes and the tests.

No USD and no GL here: numpy in, numpy out, so that every rule (winding,
normal transforms, tangent frames) can be tested on its own.
"""

from __future__ import annotations

import numpy as np


def fan_triangulate(face_vertex_counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons given by their vertex counts.

    Parameters
    ----------
    face_vertex_counts : (F,) int
        Number of corners of each polygon; polygons with fewer than 3 corners
        produce no triangles.

    Returns
    -------
    corners : (T, 3) int64
        For each triangle, the indices of its three *face-vertex corners* (into
        the flattened ``faceVertexIndices``), ``(c0, c_k, c_{k+1})`` per fan.
    faces : (T,) int64
        The polygon each triangle came from (for ``uniform`` primvars).
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64).reshape(-1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]) if counts.size else np.zeros(0, np.int64)
    ntri = np.maximum(counts - 2, 0)
    faces = np.repeat(np.arange(counts.size), ntri)
    if faces.size == 0:
        return np.zeros((0, 3), np.int64), faces
    # k runs 1..n-2 within each polygon.
    first_tri = np.concatenate([[0], np.cumsum(ntri)[:-1]])
    k = np.arange(faces.size) - np.repeat(first_tri, ntri) + 1
    base = starts[faces]
    corners = np.stack([base, base + k, base + k + 1], axis=1)
    return corners, faces


def transform_points(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) column-vector transform to (N, 3) points."""
    p = np.asarray(p, dtype=np.float64)
    return p @ m[:3, :3].T + m[:3, 3]


def transform_normals(m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Transform (N, 3) normals by the inverse transpose of ``m``'s linear part and renormalise."""
    lin = np.asarray(m, dtype=np.float64)[:3, :3]
    out = np.asarray(n, dtype=np.float64) @ np.linalg.inv(lin)  # == (inv(lin).T @ n.T).T
    return normalize(out)


def normalize(v: np.ndarray, eps: float = 1e-20) -> np.ndarray:
    """Unit vectors along the last axis; zero vectors stay zero."""
    v = np.asarray(v, dtype=np.float64)
    length = np.sqrt((v * v).sum(axis=-1, keepdims=True))
    return np.where(length > eps, v / np.maximum(length, eps), 0.0)


def face_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(T, 3) unnormalised geometric normals ``cross(p1 - p0, p2 - p0)`` (length = 2·area)."""
    p = np.asarray(positions, dtype=np.float64)
    i = np.asarray(indices, dtype=np.int64)
    return np.cross(p[i[:, 1]] - p[i[:, 0]], p[i[:, 2]] - p[i[:, 0]])


def vertex_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(N, 3) area-weighted smooth vertex normals."""
    fn = face_normals(positions, indices)
    out = np.zeros((len(positions), 3))
    for c in range(3):
        np.add.at(out, np.asarray(indices)[:, c], fn)
    return normalize(out)


def tangents(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Per-vertex tangent frames from texture coordinates.

    The tangent points along +u on the surface; per-triangle tangents and
    bitangents are accumulated (area-weighted, via the unnormalised uv
    derivatives), Gram-Schmidt-orthogonalised against the normal, and the
    handedness stored in w so that ``bitangent = w * cross(n, t)`` points along +v.

    Parameters
    ----------
    positions : (N, 3) float
    normals : (N, 3) float, unit
    uvs : (N, 2) float
    indices : (T, 3) int

    Returns
    -------
    (N, 4) float32
        Where the uv mapping is degenerate, an arbitrary unit tangent
        perpendicular to the normal with w = +1.
    """
    p = np.asarray(positions, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    uv = np.asarray(uvs, dtype=np.float64)
    i = np.asarray(indices, dtype=np.int64)
    e1 = p[i[:, 1]] - p[i[:, 0]]
    e2 = p[i[:, 2]] - p[i[:, 0]]
    d1 = uv[i[:, 1]] - uv[i[:, 0]]
    d2 = uv[i[:, 2]] - uv[i[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    # Multiplying by sign(det)·|cross| instead of dividing by det weights each
    # triangle by its area and keeps degenerate uv triangles from blowing up.
    area = np.linalg.norm(np.cross(e1, e2), axis=1)
    safe = np.where(np.abs(det) > 1e-20, det, 1.0)
    scale = np.where(np.abs(det) > 1e-20, area / np.abs(safe), 0.0) * np.sign(safe)
    t_tri = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * scale[:, None]
    b_tri = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * scale[:, None]
    t_acc = np.zeros_like(p)
    b_acc = np.zeros_like(p)
    for c in range(3):
        np.add.at(t_acc, i[:, c], t_tri)
        np.add.at(b_acc, i[:, c], b_tri)
    t = t_acc - n * (n * t_acc).sum(axis=1, keepdims=True)
    t = normalize(t)
    bad = (t * t).sum(axis=1) < 0.5
    if bad.any():
        t[bad] = any_perpendicular(n[bad])
    w = np.where((np.cross(n, t) * b_acc).sum(axis=1) < 0.0, -1.0, 1.0)
    return np.concatenate([t, w[:, None]], axis=1).astype(np.float32)


#: Which bound (0 = min, 1 = max) each of a box's 8 corners takes per axis: corner i = (i >> 2 & 1, i >> 1 & 1, i & 1).
_CORNER_BITS = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)])


def box_corners(bounds: np.ndarray) -> np.ndarray:
    """(..., 2, 3) axis-aligned boxes (min, max rows) → (..., 8, 3) corners, corner i taking
    the max on x, y, z where bits 2, 1, 0 of i are set."""
    b = np.asarray(bounds)
    return np.stack([b[..., _CORNER_BITS[:, axis], axis] for axis in range(3)], axis=-1)


def any_perpendicular(n: np.ndarray) -> np.ndarray:
    """(N, 3) unit vectors perpendicular to the (N, 3) unit vectors ``n``."""
    n = np.asarray(n, dtype=np.float64)
    helper = np.where(np.abs(n[:, 0:1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    return normalize(np.cross(n, helper))


def unweld(indices: np.ndarray, *attributes: np.ndarray) -> tuple[np.ndarray, ...]:
    """Expand indexed per-vertex attributes to one vertex per triangle corner.

    Returns ``(new_indices, attr0_per_corner, attr1_per_corner, ...)``.
    """
    idx = np.asarray(indices, dtype=np.int64).reshape(-1)
    out = [a[idx] for a in attributes]
    return (np.arange(idx.size, dtype=np.uint32).reshape(-1, 3), *out)


def has_area(positions: np.ndarray, indices: np.ndarray, rel_eps: float = 1e-12, chunk: int = 1 << 16) -> bool:
    """Whether any triangle has non-zero area (relative to the mesh's extent).

    Parameters
    ----------
    positions : (N, 3) float, metres
    indices : (T, 3) int
    rel_eps : float
        A triangle counts as degenerate when twice its area is below
        ``rel_eps · extent²`` (collinear or coincident corners).
    """
    p = np.asarray(positions, dtype=np.float64)
    idx = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    if not len(idx) or not len(p):
        return False
    extent = float(np.ptp(p, axis=0).max())
    limit = (rel_eps * extent * extent) ** 2
    for start in range(0, len(idx), chunk):  # most meshes answer in the first chunk
        tri = p[idx[start : start + chunk]]
        c = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        if ((c * c).sum(axis=1) > limit).any():
            return True
    return False


#: Directions of the rays :func:`encloses` casts: ±(three skew axes), none along a
#: coordinate axis, so that rays do not run along the edges of axis-aligned boxes.
_ENCLOSURE_RAYS = normalize(np.array([
    [0.31, 0.89, 0.33], [-0.31, -0.89, -0.33],
    [0.93, -0.22, 0.29], [-0.93, 0.22, -0.29],
    [-0.19, 0.38, 0.90], [0.19, -0.38, -0.90],
]))


def encloses(positions: np.ndarray, indices: np.ndarray, point, chunk: int = 1 << 16) -> bool:
    """Whether ``point`` is inside the mesh: every test ray from it first hits a back face.

    A back face is one whose counter-clockwise (geometric) normal points away from the
    ray's origin, so the point lies behind the surface in every direction tested, as
    inside a closed solid. An open mesh, or an interior modelled with inward-facing
    faces (a room), answers False.

    Parameters
    ----------
    positions : (N, 3) float, metres
    indices : (T, 3) int, counter-clockwise around the outward normal
    point : (3,) float, metres
    """
    p = np.asarray(positions, dtype=np.float64)
    o = np.asarray(point, dtype=np.float64)
    if not len(p) or not ((p.min(axis=0) < o).all() and (o < p.max(axis=0)).all()):
        return False
    idx = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    dirs = _ENCLOSURE_RAYS
    best_t = np.full(len(dirs), np.inf)
    best_back = np.zeros(len(dirs), dtype=bool)
    for start in range(0, len(idx), chunk):
        tri = p[idx[start : start + chunk]]
        v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        n = np.cross(e1, e2)
        s = o - v0
        q = np.cross(s, e1)
        for k, d in enumerate(dirs):  # Möller–Trumbore against every triangle of the chunk
            pvec = np.cross(d, e2)
            det = (e1 * pvec).sum(axis=1)
            ok = np.abs(det) > 1e-300
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            u = (s * pvec).sum(axis=1) * inv
            v = (q @ d) * inv
            t = (q * e2).sum(axis=1) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
            if hit.any():
                j = np.argmin(np.where(hit, t, np.inf))
                if t[j] < best_t[k]:
                    best_t[k] = t[j]
                    best_back[k] = float(n[j] @ d) > 0.0
    return bool(np.isfinite(best_t).all() and best_back.all())


def bake_instances(positions: np.ndarray, normals: np.ndarray, indices: np.ndarray, instances: np.ndarray):
    """Every copy of an instanced mesh written out in world space, as one mesh.

    Parameters
    ----------
    positions : (N, 3) float, normals : (N, 3) float, indices : (T, 3) int
        The mesh in its own space.
    instances : (K, 4, 4) float
        World-from-mesh transforms (column vectors).

    Returns
    -------
    positions : (K·N, 3) float64
    normals : (K·N, 3) float64, unit (inverse-transpose transformed)
    indices : (K·T, 3) int64
        Copy k's vertices are ``k·N .. k·N + N − 1``; a negative-determinant copy has its
        winding reversed, so every triangle stays counter-clockwise around its normal.
    """
    p = np.asarray(positions, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    idx = np.asarray(indices, dtype=np.int64)
    m = np.asarray(instances, dtype=np.float64)
    lin = m[:, :3, :3]
    wp = np.einsum("kij,nj->kni", lin, p) + m[:, None, :3, 3]
    inv_t = np.transpose(np.linalg.inv(lin), (0, 2, 1))
    wn = normalize(np.einsum("kij,nj->kni", inv_t, n))
    flip = np.linalg.det(lin) < 0
    tri = np.broadcast_to(idx, (len(m),) + idx.shape).copy()
    tri[flip] = tri[flip][:, :, [0, 2, 1]]
    tri += (np.arange(len(m)) * len(p))[:, None, None]
    return wp.reshape(-1, 3), wn.reshape(-1, 3), tri.reshape(-1, 3)
