"""A tolerance fingerprint of a derived :class:`~rtcompare.scene.model.Scene`.

The reference key (:meth:`Scene.content_hash`) says *whether* the inputs changed; this
says *what* changed in the scene both renderers see, in words a person can act on
("mesh /World/Geom/Cube: moved by 3.0e-03 m"), and it catches a loader change that
alters the scene without a ``LOADER_VERSION`` bump. It is a small JSON-able summary —
per mesh its counts, bounds, area-weighted centroid, area and mean normal; per material
its constants and per texture its shape and mean; every light and camera field — compared
with a tolerance (:data:`RTOL`, :data:`ATOL` scaled by the scene's size), so the last-bit
differences between BLAS kernels, SIMD paths and library versions never register.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np

from .model import Mesh, Scene, Texture

FINGERPRINT_VERSION = 1
#: Relative tolerance of every compared number (float32 geometry carries ~6e-8).
RTOL = 1e-5
#: Absolute tolerance, as a fraction of the scene's bounding-box diagonal for lengths and
#: as an absolute value for dimensionless numbers (colours, angles in degrees, ...).
ATOL = 1e-6
_DIGITS = 9  # significant digits kept in the JSON


def _num(x: float) -> float | str:
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return float(f"{x:.{_DIGITS}g}")


def _nums(a) -> list:
    return [_num(v) for v in np.asarray(a, dtype=np.float64).ravel()]


def _mesh_summary(mesh: Mesh) -> dict[str, Any]:
    p = np.asarray(mesh.positions, dtype=np.float64)
    tri = p[np.asarray(mesh.indices, dtype=np.int64)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    area = float(area2.sum()) / 2.0
    centroid = (tri.mean(axis=1) * area2[:, None]).sum(axis=0) / max(area2.sum(), 1e-30)
    n = np.asarray(mesh.normals, dtype=np.float64).mean(axis=0)
    out: dict[str, Any] = {
        "triangles": int(mesh.triangle_count),
        "vertices": int(len(mesh.positions)),
        "material": int(mesh.material),
        "bounds": _nums(mesh.bounds),
        "centroid": _nums(centroid),
        "area": _num(area),
        "mean_normal": _nums(n),
        "double_sided": bool(mesh.double_sided),
    }
    if mesh.uvs is not None:
        uv = np.asarray(mesh.uvs, dtype=np.float64)
        out["uv_mean"] = _nums(uv.mean(axis=0))
    if mesh.colors is not None:  # (absent without vertex colours: older fingerprints stay as they were)
        col = np.asarray(mesh.colors, dtype=np.float64)
        out["color_mean"] = _nums(col.mean(axis=0))
        out["color_range"] = _nums(np.stack([col.min(axis=0), col.max(axis=0)]))
    if mesh.instances is not None:  # (absent for plain meshes: their fingerprints stay as they were)
        out["instances"] = int(mesh.instance_count)
        if mesh.instance_count:
            out["instance_translation_mean"] = _nums(mesh.instances[:, :3, 3].mean(axis=0))
    return out


def _texture_summary(tex: Texture) -> dict[str, Any]:
    out = {
        "shape": list(tex.shape),
        "mean": _nums(tex.mean),
        "channels": tex.channels,
        "color_space": tex.color_space,
        "wrap": [tex.wrap_s, tex.wrap_t],
        "uv_set": tex.uv_set,
    }
    if tex.has_st_transform:  # only then: fingerprints of untransformed textures stay as they were
        out["st_transform"] = [_nums(row) for row in tex.st_transform]
    return out


def _value(v) -> Any:
    if isinstance(v, Texture):
        return {"texture": _texture_summary(v)}
    if isinstance(v, (bool, str)) or v is None:
        return v
    if isinstance(v, (int, float, np.floating, np.integer)):
        return _num(v)
    return _nums(v)


def _fields(obj, skip=("name",)) -> dict[str, Any]:
    return {f.name: _value(getattr(obj, f.name)) for f in fields(obj) if f.name not in skip}


def _unique(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for n in names:
        k = seen.get(n, 0)
        seen[n] = k + 1
        out.append(n if k == 0 else f"{n}#{k}")
    return out


def fingerprint(scene: Scene) -> dict[str, Any]:
    """The scene's fingerprint: a JSON-able dict (see the module docstring)."""
    meshes = dict(zip(_unique([m.name for m in scene.meshes]), (_mesh_summary(m) for m in scene.meshes)))
    materials = dict(zip(_unique([m.name for m in scene.materials]), (_fields(m) for m in scene.materials)))
    lights = {}
    for name, light in zip(_unique([l.name for l in scene.lights]), scene.lights):
        lights[name] = {"type": type(light).__name__, **_fields(light)}
    b = scene.bounds
    return {
        "version": FINGERPRINT_VERSION,
        "scale": _num(float(np.linalg.norm(b[1] - b[0]))),
        "meshes": meshes,
        "materials": materials,
        "lights": lights,
        "camera": {"name": scene.camera.name, **_fields(scene.camera)},
    }


# --------------------------------------------------------------------------- comparison

_LENGTHS = {"bounds", "centroid", "position", "radius", "world_from_camera", "near", "far", "size", "width", "height"}


def _as_float(x) -> float:
    return float(x) if not isinstance(x, str) else float(x)


def _close(a, b, atol: float) -> tuple[bool, float]:
    """(equal within tolerance, the largest absolute difference)."""
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return False, math.inf
        worst, ok = 0.0, True
        for x, y in zip(a, b):
            o, d = _close(x, y, atol)
            ok &= o
            worst = max(worst, d)
        return ok, worst
    if isinstance(a, dict) or isinstance(b, dict):
        return a == b, (0.0 if a == b else math.inf)
    if isinstance(a, (bool, str)) or a is None or isinstance(b, (bool, str)) or b is None:
        if isinstance(a, str) and isinstance(b, str) and a == b:
            return True, 0.0
        try:
            fa, fb = _as_float(a), _as_float(b)
        except (TypeError, ValueError):
            return a == b, (0.0 if a == b else math.inf)
        if isinstance(a, bool) or isinstance(b, bool):
            return a == b, (0.0 if a == b else math.inf)
        a, b = fa, fb
    fa, fb = float(a), float(b)
    if math.isnan(fa) and math.isnan(fb):
        return True, 0.0
    d = abs(fa - fb)
    return d <= atol + RTOL * max(abs(fa), abs(fb)), d


def _describe(kind: str, name: str, key: str, a, b, diff: float) -> str:
    what = f"{kind} {name}: "
    if key in ("bounds", "centroid", "position") and math.isfinite(diff):
        return what + f"moved by {diff:.1e} m ({key})"
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return what + f"{key} {a:g} -> {b:g}"
    if key == "area" or not math.isfinite(diff):
        return what + f"{key} changed"
    size = max((abs(_as_float(x)) for x in a), default=0.0) if isinstance(a, list) else 0.0
    rel = f" ({100.0 * diff / size:.2g} %)" if size > 0 else ""
    return what + f"{key} changed by up to {diff:.2g}{rel}"


def diff_fingerprints(old: dict, new: dict, *, limit: int = 4) -> list[str]:
    """What differs beyond tolerance between two fingerprints, one phrase per difference.

    Parameters
    ----------
    old, new : dict
        Fingerprints from :func:`fingerprint` (``old`` usually read back from a manifest).
    limit : int
        At most this many phrases, then one "... and N more".

    Returns
    -------
    list of str
        Empty when the two scenes agree within tolerance.
    """
    if not old or not new:
        return [] if old == new else ["no fingerprint to compare with"]
    if old.get("version") != new.get("version"):
        return [f"fingerprint version {old.get('version')} -> {new.get('version')}"]
    scale = max(_as_float(old.get("scale", 1.0)), _as_float(new.get("scale", 1.0)), 1e-9)
    out: list[str] = []
    for section, kind in (("meshes", "mesh"), ("materials", "material"), ("lights", "light")):
        a, b = old.get(section, {}), new.get(section, {})
        for name in a:
            if name not in b:
                out.append(f"{kind} {name} removed")
        for name in b:
            if name not in a:
                out.append(f"{kind} {name} added")
        for name in a:
            if name in b:
                out.extend(_diff_entry(kind, name, a[name], b[name], scale))
    out.extend(_diff_entry("camera", str(new.get("camera", {}).get("name", "")), old.get("camera", {}), new.get("camera", {}), scale))
    if len(out) > limit:
        out = out[:limit] + [f"... and {len(out) - limit} more"]
    return out


def _diff_entry(kind: str, name: str, a: dict, b: dict, scale: float) -> list[str]:
    out = []
    for key in sorted(set(a) | set(b)):
        if key == "name":
            continue
        if key not in a or key not in b:
            out.append(f"{kind} {name}: {key} {'added' if key in b else 'removed'}")
            continue
        va, vb = a[key], b[key]
        if isinstance(va, dict) and isinstance(vb, dict):
            if "texture" in va and "texture" in vb:
                ta, tb = va["texture"], vb["texture"]
                if ta.get("shape") != tb.get("shape"):
                    out.append(f"{kind} {name}: {key} texture {ta.get('shape')} -> {tb.get('shape')}")
                    continue
                ok, d = _close(ta.get("mean"), tb.get("mean"), ATOL)
                rest_a = {k: v for k, v in ta.items() if k != "mean"}
                rest_b = {k: v for k, v in tb.items() if k != "mean"}
                if not ok:
                    out.append(f"{kind} {name}: {key} texture mean changed by up to {d:.2g}")
                elif rest_a != rest_b:
                    out.append(f"{kind} {name}: {key} texture settings changed")
                continue
            if va != vb:
                out.append(f"{kind} {name}: {key} changed (constant <-> texture)")
            continue
        if isinstance(va, dict) != isinstance(vb, dict):
            out.append(f"{kind} {name}: {key} changed (constant <-> texture)")
            continue
        atol = ATOL * (scale if key in _LENGTHS else scale * scale if key == "area" else 1.0)
        ok, d = _close(va, vb, atol)
        if not ok:
            out.append(_describe(kind, name, key, va, vb, d))
    return out
