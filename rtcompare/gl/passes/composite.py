"""The composite pass (``shaders/composite.glsl``).

Reads ``g_depth, g_normal, g_kd, g_f0``, ``g_emission`` (when a material emits), ``l_direct`` (:mod:`.lighting`), the AO
texture (:mod:`.ao`, or the renderer's white texture without AO), the dome and the
ambient table (:func:`ambient_table`).
Writes ``color``: direct + emission + ambient × ρ × AO (× the multi-bounce fit of
:func:`rtcompare.gl.maths.multibounce_ao` at ``ao.multibounce``), ρ = kd·D + F0·A + B
the GGX / Burley lobes integrated over a uniform dome at the pixel's N·V and roughness
(:func:`rtcompare.gl.maths.ambient_brdf_table`), and the dome's radiance behind the geometry.
"""

from __future__ import annotations

import functools

import numpy as np

from ...settings import RenderSettings
from .. import maths
from . import gbuffer


# shared by every renderer of the process (a tuning trial renders several scenes)
_table = functools.lru_cache(maxsize=16)(functools.partial(maths.ambient_brdf_table, "ggx"))


def ambient_table(r, settings: RenderSettings):
    """The (A, B, D) texture of :func:`rtcompare.gl.maths.ambient_brdf_table` for ``settings.shading``, made once per (Fresnel, roughness floor).

    The GGX / Burley lobes (the principled BSDF's) under either shading model: the
    ambient term is the environment BRDF, not the direct lights' model. Blinn-Phong's
    own lobe, normalised for normal incidence, loses most of its reflection at grazing
    views when integrated over a dome (A = 0.11 at N·V 0.2, roughness 0.5, where GGX
    has 0.74), which made a dome-lit plane 10 % darker than the reference, not 4 %.
    """
    import moderngl

    sd = settings.shading
    key = (bool(sd.fresnel), float(sd.roughness_floor))
    tex = r._ambient_tables.get(key)
    if tex is None:
        table = _table(fresnel=key[0], roughness_floor=key[1])
        k = table.shape[0]
        # rows: roughness (t), columns: N·V (s)
        tex = r.ctx.texture((k, k), 3, np.ascontiguousarray(table.transpose(1, 0, 2)).tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        r._ambient_tables[key] = tex
    return tex


def ambient(scene, settings: RenderSettings) -> np.ndarray:
    """(3,) float64 ambient radiance, W m⁻² sr⁻¹: the constant colour or the dome's average."""
    if settings.shading.ambient == "constant":
        return np.asarray(settings.shading.ambient_color, dtype=np.float64)
    dome = scene.dome
    return dome.average_radiance if dome is not None else np.zeros(3)


def render(r, settings: RenderSettings, ao_tex, view_proj: np.ndarray, w: int, h: int) -> None:
    """Composite the frame into ``fbo_color``; ``ao_tex`` is the AO texture or ``r._white``."""
    f = r._frame
    prog = r.programs.get("composite.glsl", EMISSION=int(gbuffer.emissive(r.scene)), DOME_TEXTURE=int(r._dome_tex is not None),
                          HAS_AO=int(ao_tex is not r._white), MULTIBOUNCE=int(settings.ao.multibounce))
    fbo = f["fbo_color"]
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    r._set_camera(prog, r._cam_uniforms)
    samplers = (("g_depth", f["g_depth"]), ("g_kd", f["g_kd"]), ("g_f0", f["g_f0"]), ("g_emission", f["g_emission"]),
                ("u_direct", f["l_direct"]), ("u_ao", ao_tex), ("u_dome", r._dome_tex if r._dome_tex is not None else r._white),
                ("g_normal", f["g_normal"]), ("u_ambient_brdf", ambient_table(r, settings)))
    for unit, (name, tex) in enumerate(samplers):
        prog.bind_sampler(name, tex, unit)
    prog["u_eye"] = tuple(float(x) for x in r.scene.camera.position)
    dome = r.scene.dome
    prog["u_dome_radiance"] = tuple(float(x) for x in (dome.radiance if dome is not None else (0.0, 0.0, 0.0)))
    prog.set("u_light_from_world", (dome.world_from_light.T if dome is not None else np.eye(3)).astype(np.float64))
    prog["u_ambient"] = tuple(float(x) for x in ambient(r.scene, settings))
    prog.set("u_inv_view_proj", np.linalg.inv(view_proj))
    prog["u_size"] = (float(w), float(h))
    r._fullscreen(prog)
