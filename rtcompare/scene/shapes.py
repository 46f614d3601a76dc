"""Tessellation of USD's implicit prims, and a helper that turns local geometry into a :class:`Mesh`.

Each ``tessellate_*`` function returns a :class:`LocalGeometry` in the prim's own
frame with USD's conventions (sizes, axis, centring) so the loader only has to
apply the prim's transform. Tests and benchmarks use the same functions to build
scenes in memory without USD.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import geometry
from .model import Mesh


@dataclass(frozen=True, eq=False)
class LocalGeometry:
    """Triangles in a prim's local frame.

    positions, normals : (N, 3) float64
    uvs : (N, 2) float64
    indices : (T, 3) int64, counter-clockwise seen from outside
    """

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    indices: np.ndarray


def _axis_rotation(axis: str) -> np.ndarray:
    """(3, 3) rotation taking the canonical +Z axis onto USD ``axis`` ("X", "Y" or "Z")."""
    if axis == "Z":
        return np.eye(3)
    if axis == "X":  # z -> x, x -> y, y -> z (cyclic, keeps handedness)
        return np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    if axis == "Y":  # z -> y, y -> x, x -> z
        return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    raise ValueError(f"unknown axis {axis!r}")


def _rotate(g: LocalGeometry, r: np.ndarray) -> LocalGeometry:
    return LocalGeometry(g.positions @ r.T, g.normals @ r.T, g.uvs, g.indices)


def _grid(nu: int, nv: int, fn) -> LocalGeometry:
    """Tessellate a parametric patch: ``fn(u, v) -> (positions, normals)`` on a (nv+1)×(nu+1) grid."""
    u, v = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1))
    p, n = fn(u.reshape(-1), v.reshape(-1))
    i = np.arange((nu + 1) * (nv + 1)).reshape(nv + 1, nu + 1)
    a, b, c, d = i[:-1, :-1], i[:-1, 1:], i[1:, 1:], i[1:, :-1]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return LocalGeometry(p, geometry.normalize(n), np.stack([u.reshape(-1), v.reshape(-1)], 1), tris)


def _merge(*parts: LocalGeometry) -> LocalGeometry:
    offset = 0
    idx = []
    for part in parts:
        idx.append(part.indices + offset)
        offset += len(part.positions)
    return LocalGeometry(
        np.concatenate([p.positions for p in parts]),
        np.concatenate([p.normals for p in parts]),
        np.concatenate([p.uvs for p in parts]),
        np.concatenate(idx),
    )


def _fix_winding(g: LocalGeometry) -> LocalGeometry:
    """Flip triangles whose geometric normal disagrees with their vertex normals."""
    fn = geometry.face_normals(g.positions, g.indices)
    vn = g.normals[g.indices].sum(axis=1)
    flip = (fn * vn).sum(axis=1) < 0
    idx = g.indices.copy()
    idx[flip] = idx[flip][:, ::-1]
    return LocalGeometry(g.positions, g.normals, g.uvs, idx)


def tessellate_plane(width: float = 2.0, length: float = 2.0, axis: str = "Z", segments: int = 1) -> LocalGeometry:
    """UsdGeomPlane: a ``width`` × ``length`` rectangle centred at the origin, normal along +``axis``.

    As in UsdGeom, width runs along X for axis Z or Y and along Z for axis X;
    length runs along Y for axis Z or X and along Z for axis Y. uv (0, 0) is at
    the (-width/2, -length/2) corner.
    """
    w_axis, l_axis, n_axis = {"Z": (0, 1, 2), "Y": (0, 2, 1), "X": (2, 1, 0)}[axis]

    def fn(u, v):
        p = np.zeros((len(u), 3))
        p[:, w_axis] = (u - 0.5) * width
        p[:, l_axis] = (v - 0.5) * length
        n = np.zeros((len(u), 3))
        n[:, n_axis] = 1.0
        return p, n

    return _fix_winding(_grid(segments, segments, fn))


def tessellate_cube(size: float = 2.0) -> LocalGeometry:
    """UsdGeomCube: an axis-aligned cube of edge ``size`` centred at the origin, 24 vertices (hard edges)."""
    h = size / 2.0
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            a, b = [(axis + 1) % 3, (axis + 2) % 3]
            if sign < 0:
                a, b = b, a

            def fn(u, v, n=n, a=a, b=b):
                p = np.zeros((len(u), 3))
                p[:, a] = (u - 0.5) * size
                p[:, b] = (v - 0.5) * size
                p[:, np.argmax(np.abs(n))] = n[np.argmax(np.abs(n))] * h
                return p, np.tile(n, (len(u), 1))

            faces.append(_grid(1, 1, fn))
    return _fix_winding(_merge(*faces))


def tessellate_sphere(radius: float = 1.0, slices: int = 48, stacks: int = 24) -> LocalGeometry:
    """UsdGeomSphere: a UV sphere around the Z axis (poles at ±Z, as USD tessellates it)."""

    def fn(u, v):
        phi = u * 2 * math.pi
        theta = (v - 0.5) * math.pi
        n = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], 1)
        return n * radius, n

    return _fix_winding(_grid(slices, stacks, fn))


def _disk(radius: float, z: float, up: bool, slices: int) -> LocalGeometry:
    def fn(u, v):
        phi = u * 2 * math.pi
        r = v * radius
        p = np.stack([r * np.cos(phi), r * np.sin(phi), np.full_like(u, z)], 1)
        return p, np.tile([0.0, 0.0, 1.0 if up else -1.0], (len(u), 1))

    return _grid(slices, 1, fn)


def tessellate_cylinder(radius: float = 1.0, height: float = 2.0, axis: str = "Z", slices: int = 48) -> LocalGeometry:
    """UsdGeomCylinder: capped cylinder centred at the origin along ``axis``."""

    def side(u, v):
        phi = u * 2 * math.pi
        n = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(u)], 1)
        p = n * radius
        p[:, 2] = (v - 0.5) * height
        return p, n

    g = _merge(_grid(slices, 1, side), _disk(radius, height / 2, True, slices), _disk(radius, -height / 2, False, slices))
    return _fix_winding(_rotate(g, _axis_rotation(axis)))


def tessellate_cone(radius: float = 1.0, height: float = 2.0, axis: str = "Z", slices: int = 48) -> LocalGeometry:
    """UsdGeomCone: base of ``radius`` at -height/2, apex at +height/2 along ``axis``, capped."""
    slope = radius / height

    def side(u, v):
        phi = u * 2 * math.pi
        r = (1.0 - v) * radius
        p = np.stack([r * np.cos(phi), r * np.sin(phi), (v - 0.5) * height], 1)
        n = np.stack([np.cos(phi), np.sin(phi), np.full_like(u, slope)], 1)
        return p, n

    g = _merge(_grid(slices, 8, side), _disk(radius, -height / 2, False, slices))
    return _fix_winding(_rotate(g, _axis_rotation(axis)))


def tessellate_capsule(radius: float = 0.5, height: float = 1.0, axis: str = "Z", slices: int = 48, stacks: int = 12) -> LocalGeometry:
    """UsdGeomCapsule: a cylinder of ``height`` with hemispherical caps of ``radius`` (total length height + 2·radius)."""

    def cap(sign):
        def fn(u, v):
            phi = u * 2 * math.pi
            theta = v * math.pi / 2 if sign > 0 else -(1 - v) * math.pi / 2
            n = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], 1)
            p = n * radius
            p[:, 2] += sign * height / 2
            return p, n

        return _grid(slices, stacks, fn)

    def side(u, v):
        phi = u * 2 * math.pi
        n = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(u)], 1)
        p = n * radius
        p[:, 2] = (v - 0.5) * height
        return p, n

    g = _merge(cap(-1.0), _grid(slices, 1, side), cap(1.0))
    return _fix_winding(_rotate(g, _axis_rotation(axis)))


def make_mesh(
    name: str,
    local: LocalGeometry,
    world_from_local: np.ndarray | None = None,
    material: int = 0,
    double_sided: bool = False,
) -> Mesh:
    """Transform local geometry to world space and build a :class:`Mesh` with tangents.

    A negative-determinant transform (a mirror) reverses the winding so that
    triangles stay counter-clockwise around their normals.
    """
    m = np.eye(4) if world_from_local is None else np.asarray(world_from_local, dtype=np.float64)
    pos = geometry.transform_points(m, local.positions)
    nrm = geometry.transform_normals(m, local.normals)
    idx = np.asarray(local.indices, dtype=np.int64)
    if np.linalg.det(m[:3, :3]) < 0:
        idx = idx[:, ::-1]
    tan = geometry.tangents(pos, nrm, local.uvs, idx)
    return Mesh(name, pos, nrm, idx, material=material, uvs=local.uvs, tangents=tan, double_sided=double_sided)


def translate(x: float, y: float, z: float) -> np.ndarray:
    """(4, 4) translation."""
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def scale(sx: float, sy: float | None = None, sz: float | None = None) -> np.ndarray:
    """(4, 4) scale (uniform when only ``sx`` is given)."""
    sy = sx if sy is None else sy
    sz = sx if sz is None else sz
    return np.diag([sx, sy, sz, 1.0])


def rotate(axis: str, degrees: float) -> np.ndarray:
    """(4, 4) right-handed rotation about the X, Y or Z axis."""
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    i = "XYZ".index(axis)
    a, b = (i + 1) % 3, (i + 2) % 3
    m = np.eye(4)
    m[a, a], m[a, b], m[b, a], m[b, b] = c, -s, s, c
    return m


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(4, 4) world-from-camera for a camera at ``eye`` looking at ``target`` (camera looks down -Z)."""
    eye = np.asarray(eye, dtype=np.float64)
    f = geometry.normalize(np.asarray(target, dtype=np.float64) - eye)
    r = geometry.normalize(np.cross(f, np.asarray(up, dtype=np.float64)))
    u = np.cross(r, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = r, u, -f, eye
    return m
