"""The ray-traced shadows' data (``shaders/raytrace.glsl``): the hierarchy's textures and the cut-out atlas.

Reads the scene's meshes and materials once per Renderer (the scene is
static): :mod:`rtcompare.gl.bvh` builds the hierarchy on the CPU, and
:func:`ensure` uploads its three RGBA32F textures and, where the scene has
alpha-tested materials, an atlas of their binary masks. :func:`bind` points
a lighting program at them and sets the light's sampling uniforms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...scene.model import RectLight, Texture
from ...scene.textures import binary_mask
from ...settings import RenderSettings
from .. import bvh
from ..constants import WRAPS

#: Widest row of the cut-out atlas, texels; wider textures start a new shelf.
ATLAS_WIDTH = 8192


@dataclass
class TracedScene:
    """One Renderer's uploaded hierarchy."""

    nodes: object
    triangles: object
    uvs: object
    atlas: object | None
    slots: dict          # uniform name -> (K, C) array, per cut-out slot

    def objects(self) -> list:
        return [o for o in (self.nodes, self.triangles, self.uvs, self.atlas) if o is not None]


def cut_masks(scene, materials) -> list[tuple[np.ndarray, Texture | None]]:
    """Each cut-out slot's binary mask, (H, W) float32 with row 0 = bottom (as uploaded), and its texture.

    The references' mask: opacity >= threshold, nearest-filtered, with a black
    border on ``black`` axes (``rtcompare.reference.convert``); a constant
    opacity is a 1×1 mask.
    """
    out = []
    for m in materials:
        mat = scene.materials[m]
        if isinstance(mat.opacity, Texture):
            data = binary_mask(mat.opacity, mat.opacity_threshold)[:, :, 0]
            out.append((np.ascontiguousarray(data[::-1]), mat.opacity))
        else:
            out.append((np.full((1, 1), float(mat.opacity >= mat.opacity_threshold), np.float32), None))
    return out


def shelf_pack(sizes: list[tuple[int, int]], width: int = ATLAS_WIDTH) -> tuple[list[tuple[int, int]], tuple[int, int]]:
    """Place (height, width) rectangles left to right on shelves; returns their (x, y) and the atlas (height, width)."""
    x = y = shelf = used = 0
    where = []
    for h, w in sizes:
        if x and x + w > width:
            y += shelf
            x = shelf = 0
        where.append((x, y))
        x += w
        shelf = max(shelf, h)
        used = max(used, x)
    return where, (max(y + shelf, 1), max(used, 1))


def _texture(ctx, data: np.ndarray):
    import moderngl

    h, w = data.shape[:2]
    c = 1 if data.ndim == 2 else data.shape[2]
    t = ctx.texture((w, h), c, np.ascontiguousarray(data, np.float32).tobytes(), dtype="f4")
    t.filter = (moderngl.NEAREST, moderngl.NEAREST)
    t.repeat_x = t.repeat_y = False
    return t


def ensure(r) -> TracedScene:
    """The Renderer's hierarchy, built and uploaded on first use."""
    ts = r._traced
    if ts is not None:
        return ts
    from ..renderer import texture_addressing

    tris = bvh.world_triangles(r.scene)
    tree = bvh.build(tris.vertices)
    packed = bvh.pack(tris, tree)
    ctx = r.ctx
    atlas = None
    slots: dict = {}
    if tris.materials:
        masks = cut_masks(r.scene, tris.materials)
        where, (ah, aw) = shelf_pack([m.shape for m, _ in masks])
        img = np.zeros((ah, aw), np.float32)
        rect, wrap, st_s, st_t, border = [], [], [], [], []
        for (mask, tex), (x, y) in zip(masks, where):
            h, w = mask.shape
            img[y:y + h, x:x + w] = mask
            rect.append((x, y, w, h))
            if tex is None:
                wrap.append((WRAPS.index("clamp"),) * 2)
                st_s.append((1.0, 0.0, 0.0))
                st_t.append((0.0, 1.0, 0.0))
                border.append((1.0, 0.0, 1.0, 0.0))
            else:
                for values, a in zip((wrap, st_s, st_t, border), texture_addressing(tex)):
                    values.append(a)
        atlas = _texture(ctx, img)
        slots = {"u_cut_rect": np.asarray(rect, np.float32), "u_cut_wrap": np.asarray(wrap, np.int32),
                 "u_cut_st_s": np.asarray(st_s, np.float32), "u_cut_st_t": np.asarray(st_t, np.float32),
                 "u_cut_border": np.asarray(border, np.float32)}
    ts = TracedScene(_texture(ctx, packed["nodes"]), _texture(ctx, packed["triangles"]), _texture(ctx, packed["uvs"]),
                     atlas, slots)
    r._traced = ts
    return ts


def defines(r, light, settings: RenderSettings) -> dict:
    """The lighting program's ``RT_*`` defines for ``light``."""
    ts = ensure(r)
    return {"RT_RAYS": settings.raytraced.rays, "RT_RECT": int(isinstance(light, RectLight)),
            "RT_CUT_SLOTS": len(ts.slots.get("u_cut_rect", ()))}


def bind(r, prog, light, settings: RenderSettings, first_unit: int) -> None:
    """Bind the hierarchy's textures from ``first_unit`` on and set the ray uniforms."""
    ts = ensure(r)
    prog.bind_sampler("u_bvh_nodes", ts.nodes, first_unit)
    prog.bind_sampler("u_bvh_tris", ts.triangles, first_unit + 1)
    rt = settings.raytraced
    prog.set_array("u_rt_taps", r._kernel("sobol", rt.rays))
    prog["u_rt_offset"] = rt.offset
    prog["u_rt_far"] = 4.0 * max(r._diag, 1.0)
    if isinstance(light, RectLight):
        prog["u_light_u"] = tuple(float(x) for x in light.u_axis)
        prog["u_light_v"] = tuple(float(x) for x in light.v_axis)
    if ts.atlas is not None:
        prog.bind_sampler("u_bvh_uvs", ts.uvs, first_unit + 2)
        prog.bind_sampler("u_cut_atlas", ts.atlas, first_unit + 3)
        for name, values in ts.slots.items():
            prog.set(name, values)
