"""The ambient-occlusion passes (``shaders/back_depth.glsl``, ``ao_depth.glsl``, ``ssao.glsl``, ``gtao.glsl``, ``ao_blur.glsl``).

``back_depth`` (GTAO only) reads the uploaded vertex groups and ``g_depth``, writes
``back_depth`` in one geometry pass: the nearest back-facing surface behind each
pixel and the nearest camera-facing one (the second layer, used at
``ao.gtao_layers = 2``), on the AO grid (``back_depth_h`` at half size), then packs them with
``g_depth`` / ``g_vnormal`` into ``ao_depth3`` (or ``ao_depth_h``) =
(view depth, occluder thickness, second-layer depth).
``ssao`` reads ``g_depth``, ``g_vnormal``, the noise tile (and ``ao_depth`` for
GTAO) and writes ``ao_raw`` = (AO, view depth): cosine-weighted hemisphere
visibility within ``ao.radius``, as range-checked SSAO rays or GTAO's horizon
slices. ``ao_blur`` (``ssao_blur`` and ``gtao``) blurs ``ao_raw`` through
``ao_tmp`` into ``ao_blur`` with the separable depth-aware blur, which the
shadow denoiser (:mod:`.lighting`) uses too.

GTAO at ``ao.gtao_downsample = 2`` runs on a half-size grid (one texel per
2x2 block): ``ao_depth``, ``ssao`` and ``ao_blur`` work on the half-size
targets ``ao_depth_h``, ``ao_raw_h``, ``ao_tmp_h``, ``ao_blur_h``, made here on
first use (they live in the renderer's per-size frame, so a resize releases
them), and ``ao_upsample.glsl`` brings the result back to ``ao_raw`` (no blur)
or ``ao_blur`` at full size.
"""

from __future__ import annotations

import numpy as np


def separable_blur(r, radius: int, depth_sigma: float, src: str, tmp: str, dst: str, w: int, h: int) -> None:
    """Depth-aware (bilateral) blur of frame texture ``src`` into ``dst``: horizontal, then vertical.

    ``src``, ``tmp``, ``dst`` name two-channel (value, view depth) frame textures,
    each with its framebuffer ``fbo_<name>``; ``radius`` in pixels, ``depth_sigma``
    the relative depth difference at which a tap's weight falls to e^-½.
    """
    f = r._frame
    prog = r.programs.get("ao_blur.glsl", BLUR_RADIUS=radius)
    prog["u_depth_sigma"] = depth_sigma
    for a, b, step in ((src, tmp, (1, 0)), (tmp, dst, (0, 1))):
        fbo = f["fbo_" + b]
        fbo.use()
        fbo.viewport = (0, 0, w, h)
        prog.bind_sampler("u_ao", f[a], 0)
        prog["u_step"] = step
        r._fullscreen(prog)


def _scale(ao) -> int:
    """Pixels per AO texel along each axis (``ao.gtao_downsample`` or ``ao.ssao_downsample``)."""
    return ao.gtao_downsample if ao.technique == "gtao" else ao.ssao_downsample


def _half_size(w: int, h: int) -> tuple[int, int]:
    """Size of the half-size AO grid: texel a covers full pixels 2a and 2a + 1."""
    return (w + 1) // 2, (h + 1) // 2


def _target(r, name: str, size: tuple[int, int], comps: int) -> None:
    """Frame texture ``name`` (float32, nearest, clamped) and its framebuffer ``fbo_<name>``, made on first use.

    They live in the renderer's per-size frame, so a resize releases them.
    """
    import moderngl

    f = r._frame
    if name in f:
        return
    tex = r.ctx.texture(size, comps, dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    tex.repeat_x = tex.repeat_y = False
    f[name] = tex
    f["fbo_" + name] = r.ctx.framebuffer([tex])


def _half_targets(r, w: int, h: int) -> None:
    """Create the half-size GTAO targets in the renderer's frame on first use."""
    size = _half_size(w, h)
    for n in ("ao_depth_h", "ao_raw_h", "ao_tmp_h", "ao_blur_h"):
        _target(r, n, size, 3 if n == "ao_depth_h" else 2)


def half_grid_clip(w: int, h: int) -> np.ndarray:
    """(4, 4) clip-space map that centres half-size texel a on full pixel 2a.

    Rendered at ``_half_size`` with this in front of the view-projection,
    texel a of a pass sees the scene point at the centre of full-resolution
    pixel 2a, the pixel ``ao_depth.glsl`` packs for that texel; without it
    the texel would see the 2x2 block's centre, half a pixel off.
    """
    m = np.eye(4)
    for axis, (full, half) in enumerate(zip((w, h), _half_size(w, h))):
        a = full / (2.0 * half)
        m[axis, axis] = a
        m[axis, 3] = a + 0.5 / half - 1.0
    return m


def _upsample(r, ao, src: str, dst: str, w: int, h: int) -> None:
    """Depth-aware upsample of half-size ``src`` into full-size ``dst`` (both (AO, view depth))."""
    f = r._frame
    fbo = f["fbo_" + dst]
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    prog = r.programs.get("ao_upsample.glsl")
    prog.bind_sampler("u_ao", f[src], 0)
    prog.bind_sampler("g_depth", f["g_depth"], 1)
    prog["u_depth_sigma"] = ao.blur_depth_sigma
    r._fullscreen(prog)


def back_surfaces(r, scale: int, w: int, h: int, view: np.ndarray, view_proj: np.ndarray, eye: tuple) -> str:
    """Draw the back-surface target on the grid of ``scale`` (1 or 2) once per frame; its frame name.

    ``back_depth`` (full size) or ``back_depth_h`` (half size): (1 / depth of
    the nearest back-facing surface behind each pixel's visible one, 1 /
    depth of the nearest camera-facing one), 0 = none. At half size only the
    pixel ``ao_depth.glsl`` packs per 2x2 block is drawn (:func:`half_grid_clip`),
    a quarter of the fragments. GTAO and PCSS's contact shadows share it:
    a second call in the same frame (``r._back_drawn``) draws nothing.
    """
    import moderngl

    ctx = r.ctx
    f = r._frame
    if scale == 2:
        size, suffix = _half_size(w, h), "_h"
        vp = half_grid_clip(w, h) @ np.asarray(view_proj, dtype=np.float64)
    else:
        size, suffix = (w, h), ""
        vp = np.asarray(view_proj, dtype=np.float64)
    name = "back_depth" + suffix
    if name in r._back_drawn:
        return name
    _target(r, name, size, 2)
    fbo = f["fbo_" + name]
    fbo.use()
    fbo.viewport = (0, 0, *size)
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    # One pass, both layers: no culling (the shader sorts the faces by
    # winding and smooth normal), no depth test; MAX blending of 1 / depth
    # keeps each channel's nearest surface.
    ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    ctx.front_face = "ccw"
    ctx.enable(moderngl.BLEND)
    ctx.blend_func = moderngl.ONE, moderngl.ONE
    ctx.blend_equation = moderngl.MAX
    for g in r._groups:
        # Instanced groups need the per-copy transforms in the vertex stage.
        prog = r.programs.get("back_depth.glsl", INSTANCED=int(g.inst is not None), FRONT_SCALE=scale)
        prog.set("u_view_proj", vp)
        prog.set("u_view", view)
        prog["u_eye"] = eye
        prog.bind_sampler("g_depth", f["g_depth"], 0)
        r._draw(r._vao(g, prog), g, view_proj)
    ctx.blend_equation = moderngl.FUNC_ADD
    ctx.disable(moderngl.BLEND)
    r._back_drawn.add(name)
    return name


def back_depth(r, ao, w: int, h: int, view: np.ndarray, view_proj: np.ndarray, eye: tuple) -> None:
    """GTAO's back surfaces (:func:`back_surfaces`) and the packed (depth, thickness) target ``ao_depth``; ``ao`` is ``settings.ao``."""
    f = r._frame
    scale = _scale(ao)
    back = back_surfaces(r, scale, w, h, view, view_proj, eye)
    if scale == 2:
        _half_targets(r, w, h)
        fbo, out = f["fbo_ao_depth_h"], _half_size(w, h)
    else:
        _target(r, "ao_depth3", (w, h), 3)
        fbo, out = f["fbo_ao_depth3"], (w, h)
    fbo.use()
    fbo.viewport = (0, 0, *out)
    prog = r.programs.get("ao_depth.glsl", GTAO_SCALE=scale, LAYERS=ao.gtao_layers)
    textures = [("g_depth", f["g_depth"]), ("g_vnormal", f["g_vnormal"]), ("g_back_depth", f[back])]
    for unit, (name, tex) in enumerate(textures):
        prog.bind_sampler(name, tex, unit)
    prog["u_thickness"] = ao.effective_thickness
    prog["u_bias"] = ao.bias
    r._fullscreen(prog)


def occlusion(r, ao, w: int, h: int, view: np.ndarray) -> None:
    """Raw SSAO or GTAO into ``ao_raw``; ``ao`` is ``settings.ao`` (technique not ``none``)."""
    f = r._frame
    scale = _scale(ao)
    if scale == 2:
        _half_targets(r, w, h)
    if ao.technique == "gtao":
        prog = r.programs.get("gtao.glsl", GTAO_SLICES=ao.gtao_slices, GTAO_STEPS=ao.gtao_steps, GTAO_SCALE=scale, LAYERS=ao.gtao_layers)
        prog.bind_sampler("u_depth_thickness", f["ao_depth_h" if scale == 2 else "ao_depth3"], 3)
    else:
        n = ao.raw_samples if ao.technique == "ssao" else ao.samples
        prog = r.programs.get("ssao.glsl", AO_SAMPLES=n, AO_STEPS=ao.steps, AO_SCALE=scale)
        prog.set_array("u_kernel", r._kernel("hemisphere", n))
    if scale == 2:
        fbo, size = f["fbo_ao_raw_h"], _half_size(w, h)
    else:
        fbo, size = f["fbo_ao_raw"], (w, h)
    fbo.use()
    fbo.viewport = (0, 0, *size)
    prog.bind_sampler("g_depth", f["g_depth"], 0)
    prog.bind_sampler("g_vnormal", f["g_vnormal"], 1)
    # Raw SSAO uses one kernel for every pixel: per-pixel rotation
    # without a blur scored under no AO in SSIM on every built-in
    # scene (crevices 0.807 vs 0.815, relief 0.803 vs 0.875 at 32
    # samples; still under at 128), the banding of one kernel less so.
    prog.bind_sampler("u_noise", r._noise(1 if ao.technique == "ssao" else ao.noise_size), 2)
    prog.set("u_view_rotation", view[:3, :3])
    r._set_camera(prog, r._cam_uniforms)
    prog["u_radius"] = ao.radius
    prog["u_bias"] = ao.bias
    if ao.technique != "gtao" or ao.gtao_layers == 2:
        prog["u_thickness"] = ao.effective_thickness
    r._fullscreen(prog)
    if scale == 2 and not blurred(ao):
        _upsample(r, ao, "ao_raw_h", "ao_raw", w, h)


def blurred(ao) -> bool:
    """Whether ``settings.ao`` asks for the ``ao_blur`` pass."""
    return ao.technique in ("ssao_blur", "gtao") and ao.blur_radius > 0


def blur(r, ao, w: int, h: int) -> None:
    """The ``ao_blur`` pass: ``ao_raw`` → ``ao_blur`` (half-size GTAO: blurred there, then upsampled)."""
    if _scale(ao) == 2:
        # blur_radius is in full-size pixels: half as many texels here.
        separable_blur(r, max(1, ao.blur_radius // 2), ao.blur_depth_sigma, "ao_raw_h", "ao_tmp_h", "ao_blur_h", *_half_size(w, h))
        _upsample(r, ao, "ao_blur_h", "ao_blur", w, h)
        return
    separable_blur(r, ao.blur_radius, ao.blur_depth_sigma, "ao_raw", "ao_tmp", "ao_blur", w, h)
