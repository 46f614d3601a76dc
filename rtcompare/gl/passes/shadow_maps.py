"""The shadow-map pass and its cache (``shaders/shadow_depth.glsl``).

Reads the uploaded vertex groups (materials only for alpha-tested cut-outs) and
the renderer's per-light near/far geometry distances. Writes one float-distance
map per emitter into ``Renderer._shadow_maps`` (a :class:`ShadowMap` each):
sphere/disk/rect lights a cube map (six faces in a 3×2 atlas) or one perspective
map, distant lights an orthographic map fitted to the scene bounds; plus the
lighting-pass uniforms of the rendered contents (the ``info`` dict).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...scene.model import DiskLight, DistantLight, RectLight, SphereLight
from ...settings import RenderSettings
from .. import maths
from ..constants import SHARED_CONSTANTS


@dataclass
class ShadowMap:
    """One light's map: its texture, depth buffer and framebuffer."""

    kind: str
    resolution: int
    texture: object
    depth: object
    fbo: object
    key: tuple = ()        # what the contents depend on
    info: dict | None = None  # lighting-pass uniforms of the rendered contents


def map_kind(light, settings: RenderSettings) -> str:
    """``"ortho"`` for distant lights, else the ``shadows.sphere_map`` kind (``"cube"`` / ``"perspective"``)."""
    if isinstance(light, DistantLight):
        return "ortho"
    return "perspective" if settings.shadows.sphere_map == "perspective" else "cube"


def map_resolution(kind: str, settings: RenderSettings) -> int:
    """Texels per side of a map of ``kind``: ``shadows.distant_resolution`` for ortho maps, else ``shadows.resolution``."""
    return settings.shadows.distant_resolution if kind == "ortho" else settings.shadows.resolution


def shadow_key(light, settings: RenderSettings) -> tuple:
    """What a light's map contents depend on: (kind, resolution, field of view or None)."""
    kind = map_kind(light, settings)
    return (kind, map_resolution(kind, settings), settings.shadows.perspective_fov if kind == "perspective" else None)


def light_radius(light) -> float:
    """Radius of the light's disk for PCSS, metres (0 for point lights)."""
    if isinstance(light, SphereLight):
        return 0.0 if light.treat_as_point else light.radius
    if isinstance(light, DiskLight):
        return light.radius
    if isinstance(light, RectLight):
        return math.sqrt(light.area / math.pi)  # disk of the same area
    return 0.0


def cached(r, index: int, light, settings: RenderSettings) -> dict | None:
    """Light ``index``'s lighting-pass uniforms when its cached map is still valid, else None."""
    sm = r._shadow_maps.get(index)
    if r.cache_shadow_maps and sm is not None and sm.info is not None and sm.key == shadow_key(light, settings):
        return sm.info
    return None


def render(r, index: int, light, settings: RenderSettings) -> dict:
    """Render light ``index``'s map and record what its contents depend on.

    The scene is static for a Renderer, so a map depends only on its kind,
    resolution and (perspective maps) field of view; with
    ``cache_shadow_maps=False`` every frame renders its maps, as a real-time
    frame would (the benchmark times it that way).

    Returns
    -------
    dict
        The uniforms the lighting pass needs (``kind, texture, res, origin, texel,
        view_proj, search_near`` and, for ortho maps, ``direction, right, up, extent``).
    """
    key = shadow_key(light, settings)
    info = _render_map(r, index, light, settings)
    sm = r._shadow_maps[index]
    sm.key, sm.info = key, info
    return info


def _ensure(r, index: int, kind: str, res: int) -> ShadowMap:
    sm = r._shadow_maps.get(index)
    if sm is not None and sm.kind == kind and sm.resolution == res:
        return sm
    if sm is not None:
        for o in (sm.fbo, sm.texture, sm.depth):
            o.release()
    size = (3 * res, 2 * res) if kind == "cube" else (res, res)
    import moderngl

    tex = r.ctx.texture(size, 1, dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    tex.repeat_x = tex.repeat_y = False
    depth = r.ctx.depth_renderbuffer(size)
    sm = ShadowMap(kind, res, tex, depth, r.ctx.framebuffer([tex], depth))
    r._shadow_maps[index] = sm
    return sm


def _render_map(r, index: int, light, settings: RenderSettings) -> dict:
    import moderngl

    ctx = r.ctx
    kind = map_kind(light, settings)
    res = map_resolution(kind, settings)
    sm = _ensure(r, index, kind, res)
    fbo = sm.fbo
    fbo.use()
    fbo.viewport = (0, 0, *sm.texture.size)
    fbo.clear(1e30, 1e30, 1e30, 1e30, depth=1.0)
    ctx.enable(moderngl.DEPTH_TEST)
    info: dict = {"kind": kind, "texture": sm.texture, "res": res}
    passes = []  # (viewport, view_proj)
    if kind == "ortho":
        view, proj, extent, near, far = maths.ortho_light_frame(light.direction, r._bounds)
        vp = proj @ view
        wfv = np.linalg.inv(view)
        origin = wfv[:3, 3]
        # depth along the light direction from the view origin
        info.update(origin=origin, direction=np.asarray(light.direction), right=wfv[:3, 0], up=wfv[:3, 1],
                    extent=extent, texel=extent / res, view_proj=vp, search_near=near)
        passes.append(((0, 0, res, res), vp))
        depth_dir = np.asarray(light.direction)
    else:
        pos = np.asarray(light.position, dtype=np.float64)
        dmin, dmax = r._near_geometry[index]
        near = max(min(0.5 * dmin, 0.5 * r._diag), 1e-4 * r._diag, 1e-5)
        far = max(dmax * 1.05, near * 10.0)
        origin = pos
        depth_dir = np.zeros(3)
        radius = light_radius(light)
        info.update(origin=pos, search_near=max(dmin, radius, near))
        if kind == "cube":
            proj = maths.perspective(90.0, 1.0, near, far)
            for face in range(6):
                vp = proj @ maths.cube_face_view(pos, face)
                passes.append(((face % 3 * res, face // 3 * res, res, res), vp))
            info.update(texel=2.0 / res, view_proj=np.eye(4))
        else:
            fov = settings.shadows.perspective_fov
            centre = (r._bounds[0] + r._bounds[1]) / 2.0
            fwd = centre - pos
            if np.linalg.norm(fwd) < 1e-6:
                fwd = np.array([0.0, -1.0, 0.0])
            up = np.array([0.0, 1.0, 0.0]) if abs(fwd[1]) < 0.99 * np.linalg.norm(fwd) else np.array([1.0, 0.0, 0.0])
            vp = maths.perspective(fov, 1.0, near, far) @ maths.view_from_basis(pos, fwd, up)
            passes.append(((0, 0, res, res), vp))
            info.update(texel=2.0 * math.tan(math.radians(fov) / 2.0) / res, view_proj=vp)
    from ..renderer import eye_inside

    flipping = [bool(np.linalg.det(vp) < 0.0) for _, vp in passes]
    eye = None if kind == "ortho" else origin
    for g in r._groups:
        mat = r.scene.materials[g.material]
        cut = mat.has_cutout
        inside = eye_inside(g, eye)
        defines = {"MAP_KIND": SHARED_CONSTANTS[f"MAP_{kind.upper()}"], "CUTOUT": int(cut), "INSTANCED": int(g.inst is not None)}
        if cut:
            defines["TEX_FLAGS"] = r._tex_flags(g.material)
        prog = r.programs.get("shadow_depth.glsl", **defines)
        prog.set("u_origin", np.asarray(origin, dtype=np.float64))
        prog.set("u_direction", np.asarray(depth_dir, dtype=np.float64))
        if cut:
            r._bind_material(prog, g.material)
        vao = r._vao(g, prog)
        for (viewport, vp), flips in zip(passes, flipping):
            fbo.viewport = viewport
            prog.set("u_view_proj", vp)
            r._cull(g, flips, inside)
            r._draw(vao, g, vp)
    ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    return info
