"""A bounding-volume hierarchy over the scene's world-space triangles, for ray-traced shadows.

Pure NumPy (no GL): :func:`world_triangles` flattens the scene (instances
included) into one triangle list, :func:`build` sorts it into a binary tree of
axis-aligned boxes, and :func:`pack` lays tree and triangles out as the RGBA32F
texels ``shaders/raytrace.glsl`` reads. :func:`any_hit` traverses the packed
arrays exactly as the shader does, so that the layout is tested without a GL
context.

Layout (one texel = 4 float32; ``TEXELS_PER_NODE`` / ``TEXELS_PER_TRIANGLE``):

node ``k``
    texel 2k: (box min xyz, right child | first triangle);
    texel 2k+1: (box max xyz, triangle count; for an inner node -(split axis + 1)).
    A leaf may hold no triangle: the root of a scene without any.
    An inner node's left child is node k + 1 (depth-first order).
triangle ``j``
    texel 3j: (v0 xyz, cut-out slot, -1 = opaque); texel 3j+1: (v1 - v0, 0);
    texel 3j+2: (v2 - v0, 0).
cut-out uvs (only read where the slot is >= 0)
    texel 2j: (uv0, uv1); texel 2j+1: (uv2, 0, 0).

Indices are stored as floats: exact below 2**24 texels, which :func:`pack` checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError

#: Triangles per leaf at most. 4 keeps the tree shallow enough for the shader's
#: fixed stack (``STACK_SIZE``) on every built-in scene and McUsd.
LEAF_SIZE = 4
#: Depth of the shader's traversal stack; :func:`build` checks the tree fits.
STACK_SIZE = 48
TEXELS_PER_NODE = 2
TEXELS_PER_TRIANGLE = 3
TEXELS_PER_UV = 2
#: Width of the data textures (texel i at (i % WIDTH, i // WIDTH)).
WIDTH = 4096
_MAX_INDEX = 1 << 24
#: Nodes of fewer triangles are split at the median (the sweep's NumPy calls cost more than they save there).
SAH_MIN = 16


@dataclass(frozen=True, eq=False)
class Triangles:
    """World-space triangles with what an alpha-tested shadow ray needs.

    Attributes
    ----------
    vertices : (T, 3, 3) float32, metres
    slot : (T,) int32
        Cut-out slot of the triangle's material (index into ``materials``), -1 = opaque.
    uvs : (T, 3, 2) float32
        Texture coordinates (zeros where the mesh has none).
    materials : tuple of int
        Scene material index of each cut-out slot.
    """

    vertices: np.ndarray
    slot: np.ndarray
    uvs: np.ndarray
    materials: tuple[int, ...]


@dataclass(frozen=True, eq=False)
class Tree:
    """A built hierarchy: ``nodes`` (N, 2, 4) float32 texels and ``order`` (T,) triangle permutation."""

    nodes: np.ndarray
    order: np.ndarray
    depth: int


def world_triangles(scene) -> Triangles:
    """Every drawn triangle of ``scene`` in world space (instances expanded).

    Parameters
    ----------
    scene : rtcompare.scene.model.Scene

    Returns
    -------
    Triangles
    """
    verts, slots, uvs = [], [], []
    cut_materials: list[int] = []
    for m in scene.meshes:
        if not m.triangle_count:
            continue
        uv = (np.asarray(m.uvs, np.float32)[m.indices] if m.uvs is not None
              else np.zeros((m.triangle_count, 3, 2), np.float32))
        slot = -1
        if scene.materials[m.material].has_cutout:
            if m.material not in cut_materials:
                cut_materials.append(m.material)
            slot = cut_materials.index(m.material)
        for k in range(m.instance_count):
            verts.append(m.world_positions(k)[m.indices].astype(np.float32))
            uvs.append(uv)
            slots.append(np.full(m.triangle_count, slot, np.int32))
    if not verts:
        return Triangles(np.zeros((0, 3, 3), np.float32), np.zeros(0, np.int32), np.zeros((0, 3, 2), np.float32), ())
    return Triangles(np.concatenate(verts), np.concatenate(slots), np.concatenate(uvs), tuple(cut_materials))


def _sah_split(lo: np.ndarray, hi: np.ndarray, centre: np.ndarray) -> tuple[int, np.ndarray, float]:
    """The best split of one node's triangles by the surface-area heuristic, swept over every position on each axis.

    Returns (axis, order of the triangles along it, split): the left child is the
    first ``split`` triangles of that order.
    """
    n = len(lo)
    best = (np.inf, 0, None, 0)
    for axis in range(3):
        order = np.argsort(centre[:, axis], kind="stable")
        l, h = lo[order], hi[order]
        # boxes of the first i + 1 and of the last n - i - 1 triangles
        pl_lo, pl_hi = np.minimum.accumulate(l, axis=0), np.maximum.accumulate(h, axis=0)
        sr_lo = np.minimum.accumulate(l[::-1], axis=0)[::-1]
        sr_hi = np.maximum.accumulate(h[::-1], axis=0)[::-1]
        el, er = pl_hi[:-1] - pl_lo[:-1], sr_hi[1:] - sr_lo[1:]
        area_l = el[:, 0] * el[:, 1] + el[:, 1] * el[:, 2] + el[:, 2] * el[:, 0]
        area_r = er[:, 0] * er[:, 1] + er[:, 1] * er[:, 2] + er[:, 2] * er[:, 0]
        counts = np.arange(1, n)
        cost = area_l * counts + area_r * (n - counts)
        i = int(np.argmin(cost))
        if cost[i] < best[0]:
            best = (float(cost[i]), axis, order, i + 1)
    return best[1], best[2], best[3]


def build(vertices: np.ndarray, leaf_size: int = LEAF_SIZE) -> Tree:
    """Top-down build by the surface-area heuristic (full sweep on each axis).

    Parameters
    ----------
    vertices : (T, 3, 3) float
        World-space triangles, metres.
    leaf_size : int
        Most triangles per leaf.

    Returns
    -------
    Tree
        Nodes in depth-first order (left child right after its parent). An
        inner node's count field holds -(split axis + 1), so that the shader
        visits the child nearer the ray's origin first.

    Notes
    -----
    Every node with more than ``leaf_size`` triangles is split where the sum
    of its children's surface areas weighted by their triangle counts is
    least (MacDonald and Booth 1990). A median split (half the triangles
    each side) made the ray-traced lighting pass 3.5 times as slow (16 rays,
    512²: relief 3139 vs 900 ms, box_on_plane 1100 vs 391 ms on llvmpipe):
    the ground's large triangles widened the boxes of the small ones beside
    them. Below ``SAH_MIN`` triangles, and deeper than the shader's stack
    allows (counting the median's levels still to come), the median on the
    widest axis is taken instead, so the tree always fits ``STACK_SIZE``.
    """
    v = np.asarray(vertices, np.float32)
    n = len(v)
    lo, hi = v.min(axis=1).astype(np.float64), v.max(axis=1).astype(np.float64)
    centre = (lo + hi) * 0.5
    order = np.arange(n)
    nodes: list[list] = []
    depth = 0
    # (start, end, parent node whose right-child field this node fills, depth)
    stack = [(0, n, -1, 1)]
    while stack:
        s, e, parent, d = stack.pop()
        k = len(nodes)
        if parent >= 0:
            nodes[parent][0][3] = float(k)
        idx = order[s:e]
        bmin = lo[idx].min(axis=0) if e > s else np.zeros(3)
        bmax = hi[idx].max(axis=0) if e > s else np.zeros(3)
        depth = max(depth, d)
        if e - s <= leaf_size:
            nodes.append([[*bmin, float(s)], [*bmax, float(e - s)]])
            continue
        # the median's levels below here are ceil(log2(n / leaf_size)): switch to it
        # while they still fit the stack (SAH can peel one triangle a level off a
        # cluster of identical ones)
        if e - s >= SAH_MIN and d + 1 + math.ceil(math.log2((e - s) / leaf_size)) < STACK_SIZE:
            axis, part, split = _sah_split(lo[idx], hi[idx], centre[idx])
        else:
            c = centre[idx]
            axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
            split = (e - s) // 2
            part = np.argsort(c[:, axis], kind="stable")
        order[s:e] = idx[part]
        nodes.append([[*bmin, -1.0], [*bmax, -float(axis + 1)]])
        # right first on the stack so that the left child is built next (k + 1)
        stack.append((s + split, e, k, d + 1))
        stack.append((s, s + split, -1, d + 1))
    assert depth <= STACK_SIZE, f"BVH depth {depth} exceeds the shader's stack ({STACK_SIZE})"
    return Tree(np.asarray(nodes, np.float32).reshape(-1, 2, 4), order, depth)


def _texels(rows: np.ndarray) -> np.ndarray:
    """(N, 4) float32 texels -> (H, WIDTH, 4), zero-padded."""
    n = len(rows)
    if n >= _MAX_INDEX:
        raise SceneError(f"{n // TEXELS_PER_TRIANGLE} triangles: more than ray-traced shadows can index "
                         f"({(_MAX_INDEX - 1) // TEXELS_PER_TRIANGLE}, float texel indices); use another shadows.technique")
    h = max(1, -(-n // WIDTH))
    out = np.zeros((h * WIDTH, 4), np.float32)
    out[:n] = rows
    return out.reshape(h, WIDTH, 4)


def pack(tris: Triangles, tree: Tree) -> dict[str, np.ndarray]:
    """The three data textures: ``nodes``, ``triangles`` and ``uvs``, each (H, WIDTH, 4) float32."""
    v = tris.vertices[tree.order]
    t = np.zeros((len(v), TEXELS_PER_TRIANGLE, 4), np.float32)
    t[:, 0, :3] = v[:, 0]
    t[:, 0, 3] = tris.slot[tree.order]
    t[:, 1, :3] = v[:, 1] - v[:, 0]
    t[:, 2, :3] = v[:, 2] - v[:, 0]
    uv = tris.uvs[tree.order]
    u = np.zeros((len(v), TEXELS_PER_UV, 4), np.float32)
    u[:, 0] = uv[:, :2].reshape(-1, 4)
    u[:, 1, :2] = uv[:, 2]
    return {"nodes": _texels(tree.nodes.reshape(-1, 4)), "triangles": _texels(t.reshape(-1, 4)), "uvs": _texels(u.reshape(-1, 4))}


def any_hit(packed: dict[str, np.ndarray], origin, direction, tmax: float) -> bool:
    """Whether the ray ``origin + t direction``, 0 < t < tmax, meets an opaque triangle.

    The shader's traversal (``shaders/raytrace.glsl``), in Python, on the packed
    textures: for tests of the layout. Cut-out triangles count as opaque here.
    """
    nodes = packed["nodes"].reshape(-1, 4)
    tri = packed["triangles"].reshape(-1, 4)
    o = np.asarray(origin, np.float64)
    d = np.asarray(direction, np.float64)
    # 1 / 0 and 0 * inf on an axis the ray runs along: nanmin / nanmax drop the NaN
    with np.errstate(divide="ignore", invalid="ignore"):
        return _walk(nodes, tri, o, d, 1.0 / d, tmax)


def _walk(nodes, tri, o, d, inv, tmax) -> bool:
    stack = [0]
    while stack:
        k = stack.pop()
        bmin, bmax = nodes[2 * k, :3], nodes[2 * k + 1, :3]
        t0, t1 = (bmin - o) * inv, (bmax - o) * inv
        near = np.nanmax(np.minimum(t0, t1))
        far = np.nanmin(np.maximum(t0, t1))
        if near > far or far < 0.0 or near > tmax:
            continue
        count = int(nodes[2 * k + 1, 3])
        if count < 0:
            # the child nearer the origin along the split axis first (popped last-in first-out)
            left, right = k + 1, int(nodes[2 * k, 3])
            stack += [right, left] if d[-count - 1] >= 0.0 else [left, right]
            continue
        first = int(nodes[2 * k, 3])
        for j in range(first, first + count):
            v0, e1, e2 = tri[3 * j, :3], tri[3 * j + 1, :3], tri[3 * j + 2, :3]
            t = ray_triangle(o, d, v0, e1, e2)
            if 0.0 < t < tmax:
                return True
    return False


def ray_triangle(o, d, v0, e1, e2) -> float:
    """Möller–Trumbore: distance along ``d`` to the triangle (v0, v0 + e1, v0 + e2), inf on a miss; both sides."""
    pv = np.cross(d, e2)
    det = float(np.dot(e1, pv))
    if abs(det) < 1e-20:
        return np.inf
    inv = 1.0 / det
    tv = o - v0
    u = float(np.dot(tv, pv)) * inv
    if u < 0.0 or u > 1.0:
        return np.inf
    qv = np.cross(tv, e1)
    w = float(np.dot(d, qv)) * inv
    if w < 0.0 or u + w > 1.0:
        return np.inf
    return float(np.dot(e2, qv)) * inv
