"""A plain-data description of a :class:`Scene` (``rtcompare scenes info``, the report).

:func:`describe` returns JSON-ready dicts and lists (floats, strings, no numpy);
:func:`format_text` renders the same as readable lines.
"""

from __future__ import annotations

import numpy as np

from .model import Camera, DiskLight, DistantLight, DomeLight, Material, RectLight, Scene, SphereLight, Texture


def _v(x, nd: int = 6) -> list[float]:
    return [round(float(c), nd) for c in np.asarray(x, dtype=np.float64).reshape(-1)]


def _input(value) -> object:
    if isinstance(value, Texture):
        return {
            "texture": value.source,
            "channels": value.channels,
            "color_space": value.color_space,
            "shape": list(value.shape),
            "wrap": [value.wrap_s, value.wrap_t],
            "uv_set": value.uv_set,
            "range": [round(float(value.data.min()), 6), round(float(value.data.max()), 6)],
        }
    if isinstance(value, tuple):
        return _v(value)
    return round(float(value), 6) if isinstance(value, float) else value


def describe_material(m: Material) -> dict:
    return {
        "name": m.name,
        "textured": sorted(m.textures),
        "diffuse_color": _input(m.diffuse_color),
        "metallic": _input(m.metallic),
        "roughness": _input(m.roughness),
        "normal": _input(m.normal) if m.normal is not None else None,
        "opacity": _input(m.opacity),
        "opacity_threshold": m.opacity_threshold,
        "emissive_color": _input(m.emissive_color),
        "use_specular_workflow": m.use_specular_workflow,
        "specular_color": _input(m.specular_color),
        "ior": m.ior,
        "double_sided": m.double_sided,
    }


def describe_light(light) -> dict:
    d: dict = {"type": type(light).__name__, "name": light.name}
    if isinstance(light, SphereLight):
        d.update(radiance=_v(light.radiance), radius=light.radius, position=_v(light.position),
                 intensity=_v(light.intensity), treat_as_point=light.treat_as_point)
    elif isinstance(light, DistantLight):
        d.update(irradiance=_v(light.irradiance), radiance=_v(light.radiance), angle=light.angle, direction=_v(light.direction))
    elif isinstance(light, DiskLight):
        d.update(radiance=_v(light.radiance), radius=light.radius, position=_v(light.position), normal=_v(light.normal))
    elif isinstance(light, RectLight):
        d.update(radiance=_v(light.radiance), width=float(np.linalg.norm(light.u_axis)), height=float(np.linalg.norm(light.v_axis)),
                 position=_v(light.position), normal=_v(light.normal))
    elif isinstance(light, DomeLight):
        d.update(radiance=_v(light.radiance), average_radiance=_v(light.average_radiance),
                 texture=light.texture.source if light.texture is not None else None)
    return d


def describe_camera(c: Camera) -> dict:
    return {
        "name": c.name,
        "vertical_fov": round(c.vertical_fov, 6),
        "horizontal_fov": round(c.horizontal_fov, 6),
        "square_image_vertical_fov": round(c.fov_y(1.0), 6),
        "near": c.near,
        "far": c.far,
        "position": _v(c.position),
        "forward": _v(c.forward),
        "up": _v(c.up),
        "exposure": c.exposure,
    }


def describe(scene: Scene) -> dict:
    """Everything ``rtcompare scenes info`` shows, as JSON-ready data."""
    b = scene.bounds
    return {
        "name": scene.name,
        "source": scene.source,
        "up_axis": scene.up_axis,
        "meters_per_unit": scene.meters_per_unit,
        "triangle_count": scene.triangle_count,
        "mesh_count": len(scene.meshes),
        "bounds": {"min": _v(b[0]), "max": _v(b[1]), "size": _v(b[1] - b[0])},
        "meshes": [
            {
                "name": m.name,
                "triangles": m.triangle_count,
                "vertices": int(m.positions.shape[0]),
                "material": scene.materials[m.material].name,
                "uvs": m.uvs is not None,
                "vertex_colors": m.colors is not None,
                "double_sided": m.double_sided,
                "instances": m.instance_count if m.instances is not None else None,
            }
            for m in scene.meshes
        ],
        "materials": [describe_material(m) for m in scene.materials],
        "lights": [describe_light(l) for l in scene.lights],
        "camera": describe_camera(scene.camera),
        "rig": list(scene.rig),
        "warnings": list(scene.warnings),
        "content_hash": scene.content_hash(),
    }


def _fmt(v) -> str:
    if isinstance(v, list):
        return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_text(d: dict) -> str:
    """Readable lines for :func:`describe`'s output."""
    lines = [f"scene {d['name']}  ({d['source']})"]
    lines.append(f"  stage: upAxis {d['up_axis']}, metersPerUnit {d['meters_per_unit']:g} (converted to Y-up metres)")
    b = d["bounds"]
    lines.append(f"  bounds (m): min {_fmt(b['min'])}  max {_fmt(b['max'])}  size {_fmt(b['size'])}")
    lines.append(f"  meshes: {d['mesh_count']}, triangles: {d['triangle_count']}")
    for m in d["meshes"]:
        extra = ", uvs" if m["uvs"] else ""
        extra += ", vertex colours" if m.get("vertex_colors") else ""
        extra += ", double-sided" if m["double_sided"] else ""
        if m.get("instances") is not None:
            extra += f", instanced x{m['instances']} (vertices stored once)"
        lines.append(f"    {m['name']}: {m['triangles']} triangles, {m['vertices']} vertices, material {m['material']}{extra}")
    lines.append(f"  materials: {len(d['materials'])}")
    for m in d["materials"]:
        consts = []
        for key in ("diffuse_color", "metallic", "roughness", "opacity"):
            if key not in m["textured"]:
                consts.append(f"{key} {_fmt(m[key])}")
        tex = ", ".join(f"{k} <- {m[k]['texture'].rsplit('/', 1)[-1]}:{m[k]['channels']}" for k in m["textured"])
        cut = f", cut-out at opacity < {m['opacity_threshold']:g}" if m["opacity_threshold"] > 0 else ""
        parts = [", ".join(consts)] if consts else []
        if tex:
            parts.append("textured: " + tex)
        lines.append(f"    {m['name']}: {'; '.join(parts)}{cut}")
    lines.append(f"  lights: {len(d['lights'])}")
    for l in d["lights"]:
        t = l["type"]
        if t == "SphereLight":
            s = f"radius {l['radius']:.4g} m, radiance {_fmt(l['radiance'])}, intensity {_fmt(l['intensity'])} W/sr, at {_fmt(l['position'])}"
        elif t == "DistantLight":
            s = f"angle {l['angle']:.4g} deg, irradiance {_fmt(l['irradiance'])} W/m2, radiance {_fmt(l['radiance'])}, direction {_fmt(l['direction'])}"
        elif t == "DiskLight":
            s = f"radius {l['radius']:.4g} m, radiance {_fmt(l['radiance'])}, at {_fmt(l['position'])}"
        elif t == "RectLight":
            s = f"{l['width']:.4g} x {l['height']:.4g} m, radiance {_fmt(l['radiance'])}, at {_fmt(l['position'])}"
        else:
            s = f"radiance {_fmt(l['radiance'])}, average {_fmt(l['average_radiance'])}" + (f", texture {l['texture']}" if l["texture"] else "")
        lines.append(f"    {t} {l['name']}: {s}")
    c = d["camera"]
    lines.append(
        f"  camera {c['name']}: vertical FOV {c['vertical_fov']:.4g} deg (horizontal {c['horizontal_fov']:.4g}, "
        f"{c['square_image_vertical_fov']:.4g} in a square image), clipping {c['near']:.4g}..{c['far']:.4g} m, "
        f"position {_fmt(c['position'])}, exposure {c['exposure']:g}"
    )
    if d.get("rig"):
        lines.append(f"  from the evaluation rig: {len(d['rig'])}")
        lines.extend(f"    {part}" for part in d["rig"])
    lines.append(f"  warnings: {len(d['warnings'])}")
    for w in d["warnings"]:
        lines.append(f"    {w}")
    return "\n".join(lines)


__all__ = ["describe", "describe_camera", "describe_light", "describe_material", "format_text"]
