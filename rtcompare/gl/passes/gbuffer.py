"""The G-buffer pass (``shaders/gbuffer.glsl``).

Reads the uploaded vertex groups and their materials (textures bound per group).
Writes the targets of :data:`TARGETS` (``g_depth`` view depth, 0 = no geometry;
``g_normal`` the normal-mapped shading normal; ``g_kd`` / ``g_f0`` diffuse +
roughness and F0 (glTF spec/gloss conversion); ``g_vnormal`` the smooth normal;
the camera-facing face normal octahedral in the w of ``g_normal`` and ``g_f0``),
those of :data:`OPTIONAL_TARGETS` that the frame needs (``g_emission`` when a
material emits, ``g_albedo`` base colour for the ``albedo`` AOV) and the depth
buffer ``g_zbuffer``; alpha-tested cut-outs are discarded. On llvmpipe each target
costs about 3 ms CPU at 512² (box_on_plane: 8 targets 29 ms, 1 target 8 ms), so the
face normal rides in spare channels and the optional targets are left out when unused.
"""

from __future__ import annotations

import numpy as np

from ...scene.model import Texture

#: G-buffer targets always drawn: (name, components, dtype); the frame holds them as ``g_<name>``.
#: Half floats as before the packing: the shading normal's precision moves the sharpest
#: highlights (GGX at the roughness floor) by whole percents.
TARGETS = (("depth", 1, "f4"), ("normal", 4, "f2"), ("kd", 4, "f2"), ("f0", 4, "f2"), ("vnormal", 4, "f2"))
#: Targets drawn only when needed, at the locations after :data:`TARGETS`, in this order.
OPTIONAL_TARGETS = (("emission", 4, "f2"), ("albedo", 4, "f2"))


def emissive(scene) -> bool:
    """Whether any material of ``scene`` emits (an emissive texture or a non-zero colour)."""
    return any(isinstance(m.emissive_color, Texture) or any(float(c) > 0.0 for c in m.emissive_color) for m in scene.materials)


def optional_targets(scene, albedo: bool) -> tuple[str, ...]:
    """The names of :data:`OPTIONAL_TARGETS` a frame draws: emission if the scene emits, albedo if asked for."""
    return tuple(n for n, _, _ in OPTIONAL_TARGETS if (n == "emission" and emissive(scene)) or (n == "albedo" and albedo))


def framebuffer(r, optional: tuple[str, ...]):
    """The G-buffer framebuffer with the ``optional`` targets after :data:`TARGETS` (made once per frame size)."""
    f = r._frame
    key = "fbo_g" + "".join("+" + n for n in optional)
    if key not in f:
        names = [n for n, _, _ in TARGETS] + list(optional)
        f[key] = r.ctx.framebuffer([f["g_" + n] for n in names], f["g_zbuffer"])
    return f[key]


def render(r, w: int, h: int, view: np.ndarray, view_proj: np.ndarray, eye: tuple, optional: tuple[str, ...] = (), principled_diffuse: bool = False) -> None:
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
    optional : tuple of str
        Names of :data:`OPTIONAL_TARGETS` to draw too (:func:`optional_targets`).
    principled_diffuse : bool
        ``g_kd`` holds the principled BSDF's diffuse albedo, base × (1 − metallic)
        (``shading.model = "ggx"``), instead of the spec/gloss conversion's.
    """
    import moderngl

    ctx = r.ctx
    fbo = framebuffer(r, optional)
    locations = {f"{n.upper()}_LOCATION": len(TARGETS) + optional.index(n) if n in optional else -1 for n, _, _ in OPTIONAL_TARGETS}
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    ctx.enable(moderngl.DEPTH_TEST)
    for g in r._groups:
        mat = r.scene.materials[g.material]
        prog = r.programs.get("gbuffer.glsl", TEX_FLAGS=r._tex_flags(g.material), CUTOUT=int(mat.has_cutout), INSTANCED=int(g.inst is not None),
                              VERTEX_COLORS=int(g.colors is not None), PRINCIPLED_DIFFUSE=int(principled_diffuse), **locations)
        prog.set("u_view_proj", view_proj)
        prog.set("u_view", view)
        prog["u_eye"] = eye
        r._bind_material(prog, g.material)
        r._draw(r._vao(g, prog), g, view_proj)
