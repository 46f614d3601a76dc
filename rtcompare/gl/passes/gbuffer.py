"""The G-buffer pass (``shaders/gbuffer.glsl``).

Reads the uploaded vertex groups and their materials (textures bound per group).
Writes ``fbo_g``: the targets of :data:`TARGETS` (``g_depth`` view depth,
``g_normal`` normal-mapped shading normal + coverage in alpha, ``g_kd`` / ``g_f0``
diffuse and F0 (glTF spec/gloss conversion), ``g_vnormal`` / ``g_fnormal`` smooth
and face normals, ``g_albedo`` base colour, ``g_emission``) and the depth buffer
``g_zbuffer``; alpha-tested cut-outs are discarded.
"""

from __future__ import annotations

import numpy as np

#: G-buffer targets: (name, components, dtype); the frame holds them as ``g_<name>``.
TARGETS = (("depth", 1, "f4"), ("normal", 4, "f2"), ("kd", 4, "f2"), ("f0", 4, "f2"),
           ("vnormal", 4, "f2"), ("fnormal", 4, "f2"), ("albedo", 4, "f2"), ("emission", 4, "f2"))


def render(r, w: int, h: int, view: np.ndarray, view_proj: np.ndarray, eye: tuple) -> None:
    """Rasterise every group into the G-buffer.

    Parameters
    ----------
    r : Renderer
    w, h : int
        Frame size in pixels (supersampled).
    view, view_proj : (4, 4) float64
        Camera view and projection × view matrices (row-major).
    eye : (3,) tuple of float
        Camera position, world metres.
    """
    import moderngl

    ctx = r.ctx
    fbo = r._frame["fbo_g"]
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    ctx.enable(moderngl.DEPTH_TEST)
    for g in r._groups:
        mat = r.scene.materials[g.material]
        prog = r.programs.get("gbuffer.glsl", TEX_FLAGS=r._tex_flags(mat), CUTOUT=int(mat.has_cutout), INSTANCED=int(g.inst is not None),
                                VERTEX_COLORS=int(g.colors is not None))
        prog.set("u_view_proj", view_proj)
        prog.set("u_view", view)
        prog["u_eye"] = eye
        r._bind_material(prog, mat)
        r._draw(r._vao(g, prog), g, view_proj)
