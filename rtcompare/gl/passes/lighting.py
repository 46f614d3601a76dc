"""The per-light lighting pass (``shaders/lighting.glsl``, ``shadow_lookup.glsl``, ``light_accumulate.glsl``).

Reads the G-buffer (``g_depth, g_normal, g_kd, g_f0, g_vnormal``) and
each light's shadow map (:mod:`.shadow_maps`). One full-screen pass per emitter:
normalised Blinn-Phong or GGX in the units of DESIGN.md × the shadow technique
(hard, PCF, PCSS from the maps; ray-traced through :mod:`.raytrace`'s hierarchy), blended additively into ``fbo_l`` = ``l_shading`` (unshadowed
radiance, light weight) and ``l_direct`` (shadowed radiance, weighted visibility).
With the shadow denoiser a light is rendered split into ``fbo_ls`` (``ls_light``,
``ls_vis``), the penumbra of its visibility blurred (:func:`denoise`, the
``shadow_denoise`` pass, ``shaders/ao_blur.glsl``) and added back by
:func:`accumulate`.
"""

from __future__ import annotations

import math

import numpy as np

from ...scene.model import DistantLight, SphereLight
from ...settings import RenderSettings
from .. import maths
from ..constants import SHARED_CONSTANTS
from . import raytrace
from .shadow_maps import light_radius, map_kind


#: Cube-map kernels that stay in one face map their taps to it linearly
#: (``FACE_TAPS`` in shadow_lookup.glsl); False selects a face per tap, the
#: general path the tests compare the fast one with.
FACE_TAPS = True
#: The PCSS blocker search gathers 2x2 texels per tap (``BLOCKER_GATHER``); False reads
#: one texel per tap, the search tests/test_shadow_search.py compares it with.
BLOCKER_GATHER = True


def contact_shadows(settings: RenderSettings) -> bool:
    """Whether PCSS marches the depth buffer (``pcss.contact_rays`` or ``pcss.horizon_steps`` > 0), which reads ``back_depth_h``."""
    return settings.shadows.technique == "pcss" and (settings.pcss.contact_rays > 0 or settings.pcss.horizon_steps > 0)


def denoised(settings: RenderSettings) -> bool:
    """Whether shadowed lights go through the split / denoise / accumulate path."""
    return denoise_radius(settings) > 0


def denoise_radius(settings: RenderSettings) -> int:
    """The shadow denoiser's radius for the technique: ``shadows.denoise_radius`` (PCF, PCSS) or ``raytraced.denoise_radius``; 0 = none."""
    t = settings.shadows.technique
    if t == "raytraced":
        return settings.raytraced.denoise_radius
    return settings.shadows.denoise_radius if t in ("pcf", "pcss") else 0


def begin(r, w: int, h: int) -> None:
    """Clear ``fbo_l`` and set additive blending for the light passes."""
    import moderngl

    ctx = r.ctx
    fbo = r._frame["fbo_l"]
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    ctx.disable(moderngl.DEPTH_TEST)
    ctx.enable(moderngl.BLEND)
    ctx.blend_func = moderngl.ONE, moderngl.ONE
    ctx.blend_equation = moderngl.FUNC_ADD


def end(r) -> None:
    """Turn blending off again."""
    import moderngl

    r.ctx.disable(moderngl.BLEND)


def begin_split(r, w: int, h: int) -> None:
    """Clear ``fbo_ls`` for one light rendered split (radiance, visibility) for the denoiser."""
    fbo = r._frame["fbo_ls"]
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    fbo.clear(0.0, 0.0, 0.0, 0.0)


def denoise(r, settings: RenderSettings, w: int, h: int) -> None:
    """Blur the penumbra of ``ls_vis`` into ``ls_vis_blur`` (horizontal, then vertical, via ``ls_vis_tmp``).

    The AO passes' separable depth-aware box (``ao_blur.glsl``) of
    :func:`denoise_radius` pixels; it leaves the pixels the lighting pass
    marked exact (negative depth in ``ls_vis``) as they are.
    """
    from .ao import separable_blur

    separable_blur(r, denoise_radius(settings), settings.shadows.denoise_depth_sigma, "ls_vis", "ls_vis_tmp", "ls_vis_blur", w, h)


def accumulate(r, w: int, h: int) -> None:
    """Add ``ls_light`` × the denoised ``ls_vis_blur`` into ``fbo_l`` (``light_accumulate.glsl``)."""
    import moderngl

    ctx = r.ctx
    f = r._frame
    fbo = f["fbo_l"]
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    ctx.enable(moderngl.BLEND)
    ctx.blend_func = moderngl.ONE, moderngl.ONE
    prog = r.programs.get("light_accumulate.glsl")
    prog.bind_sampler("u_light", f["ls_light"], 0)
    prog.bind_sampler("u_visibility", f["ls_vis_blur"], 1)
    prog.bind_sampler("u_facet", f["ls_vis"], 2)
    r._fullscreen(prog)
    ctx.disable(moderngl.BLEND)


def light_pass(r, index: int, light, settings: RenderSettings, smap: dict | None, eye, split: bool = False) -> None:
    """Draw one emitter's full-screen pass into the bound framebuffer.

    Parameters
    ----------
    r : Renderer
    index : int
        The emitter's index in ``scene.emitters``.
    light : SphereLight, DiskLight, RectLight or DistantLight
    settings : RenderSettings
    smap : dict or None
        The light's shadow-map uniforms (:func:`.shadow_maps.render`); None = unshadowed.
    eye : (3,) tuple of float
        Camera position, world metres.
    split : bool
        Write (radiance, weight) and (visibility, depth) separately, for the denoiser.
    """
    f = r._frame
    sh = settings.shadows
    technique = sh.technique if smap is not None else "none"
    if isinstance(light, DistantLight):
        lk = "distant"
        kind = "ortho"
    else:
        lk = "sphere" if isinstance(light, SphereLight) else "area"
        kind = map_kind(light, settings)
    traced = technique == "raytraced"
    if technique == "pcf":
        blocker_taps, filter_taps = 1, settings.pcf.taps
    elif technique == "pcss":
        blocker_taps, filter_taps = settings.pcss.blocker_taps, settings.pcss.filter_taps
    else:
        blocker_taps, filter_taps = 1, 1
    prog = r.programs.get(
        "lighting.glsl",
        LIGHT_KIND=SHARED_CONSTANTS[f"LIGHT_{lk.upper()}"],
        MAP_KIND=SHARED_CONSTANTS[f"MAP_{kind.upper()}"],
        TECHNIQUE=SHARED_CONSTANTS[f"SHADOW_{technique.upper()}"],
        BLOCKER_TAPS=blocker_taps,
        FILTER_TAPS=filter_taps,
        FRESNEL=int(settings.shading.fresnel),
        SHADING_MODEL=SHARED_CONSTANTS[f"SHADING_{settings.shading.model.upper()}"],
        SPLIT=int(split),
        FACE_TAPS=int(FACE_TAPS),
        BLOCKER_GATHER=int(BLOCKER_GATHER),
        FACET_STRIPS=sh.facet_strips,
        CONTACT_RAYS=settings.pcss.contact_rays if technique == "pcss" else 0,
        CONTACT_STEPS=settings.pcss.contact_steps,
        HORIZON_STEPS=settings.pcss.horizon_steps if technique == "pcss" else 0,
        **(raytrace.defines(r, light, settings) if traced else {}),
    )
    r._set_camera(prog, r._cam_uniforms)
    for unit, name in enumerate(("depth", "normal", "kd", "f0", "vnormal")):
        prog.bind_sampler("g_" + name, f["g_" + name], unit)
    prog["u_eye"] = eye
    sd = settings.shading
    if sd.model == "blinn_phong":
        prog["u_exponent_min"] = sd.exponent_min
        prog["u_exponent_max"] = sd.exponent_max
    prog["u_roughness_floor"] = sd.roughness_floor
    # Widening is Blinn-Phong's: GGX's long-tailed lobe matches the
    # principled references better without it (settings.ShadingSettings).
    prog["u_widen"] = int(sd.light_size_widening and sd.model == "blinn_phong")
    prog["u_light_radius"] = float(light_radius(light))
    prog["u_light_tan_half"] = math.tan(light.half_angle) if isinstance(light, DistantLight) else 0.0
    if isinstance(light, DistantLight):
        prog["u_light_dir"] = light.direction
        prog["u_light_power"] = light.irradiance
        prog["u_light_pos"] = (0.0, 0.0, 0.0)
    else:
        prog["u_light_pos"] = light.position
        if isinstance(light, SphereLight):
            power = light.intensity
            prog["u_light_dir"] = (0.0, 0.0, 1.0)
        else:
            power = np.asarray(light.radiance) * light.area
            prog["u_light_dir"] = tuple(float(x) for x in light.normal)
        prog["u_light_power"] = tuple(float(x) for x in power)
    if traced:
        raytrace.bind(r, prog, light, settings, 6)
    elif technique != "none":
        prog.bind_sampler("u_shadow_map", smap["texture"], 6)
        prog["u_map_res"] = smap["res"]
        fwd, right, up = maths.cube_face_bases()
        prog.set_array("u_face_fwd", fwd)
        prog.set_array("u_face_right", right)
        prog.set_array("u_face_up", up)
        prog.set("u_shadow_view_proj", smap["view_proj"])
        prog.set("u_shadow_inv_view_proj", np.linalg.inv(np.asarray(smap["view_proj"], dtype=np.float64)))
        prog.set("u_map_origin", np.asarray(smap["origin"], dtype=np.float64))
        if kind == "ortho":
            prog.set("u_map_dir", np.asarray(smap["direction"], dtype=np.float64))
            prog.set("u_map_right", np.asarray(smap["right"], dtype=np.float64))
            prog.set("u_map_up", np.asarray(smap["up"], dtype=np.float64))
            prog["u_map_extent"] = float(smap["extent"])
            light_size = math.tan(light.half_angle) * settings.pcss.light_size_scale
        else:
            light_size = light_radius(light) * settings.pcss.light_size_scale
        prog["u_texel"] = float(smap["texel"])
        prog["u_depth_bias"] = sh.depth_bias
        prog["u_slope_bias"] = sh.slope_bias
        prog["u_max_slope"] = settings.pcss.max_slope if technique == "pcss" else sh.max_slope
        prog["u_normal_offset"] = settings.pcss.normal_offset if technique == "pcss" else sh.normal_offset
        prog["u_light_size"] = float(light_size)
        prog["u_search_near"] = float(smap["search_near"])
        prog["u_radius_min"] = settings.pcss.min_radius
        prog["u_radius_max"] = settings.pcss.max_radius
        prog["u_pcf_radius"] = settings.pcf.radius
        prog["u_denoise_min_radius"] = sh.denoise_min_radius
        prog["u_denoise_sharp_pixels"] = sh.denoise_sharp_pixels
        if technique in ("pcf", "pcss"):
            prog.set_array("u_filter_taps", r._kernel(sh.kernel, filter_taps))
        if technique == "pcss":
            prog.set_array("u_blocker_taps", r._kernel("blocker:" + sh.kernel, blocker_taps))
            pc = settings.pcss
            if pc.contact_rays > 0 or pc.horizon_steps > 0:
                prog.set("u_view_from_world", np.asarray(r._view, dtype=np.float64))
                prog["u_contact_length"] = pc.contact_length
                prog["u_contact_thickness"] = pc.contact_thickness
                prog.bind_sampler("g_back", r._frame["back_depth_h"], 7)
            if pc.contact_rays > 0:
                prog.set_array("u_contact_taps", r._kernel("rotated_disk", pc.contact_rays))
            if pc.horizon_steps > 0:
                prog["u_horizon_length"] = pc.horizon_length
                prog["u_horizon_cos"] = math.cos(math.radians(pc.horizon_incidence))
    r._fullscreen(prog)
