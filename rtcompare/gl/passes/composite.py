"""The composite pass (``shaders/composite.glsl``).

Reads ``g_depth, g_kd, g_f0``, ``g_emission`` (when a material emits), ``l_direct`` (:mod:`.lighting`), the AO
texture (:mod:`.ao`, or the renderer's white texture without AO) and the dome.
Writes ``color``: direct + emission + ambient × (kd + F0) × AO (× the multi-bounce
fit of :func:`rtcompare.gl.maths.multibounce_ao` at ``ao.multibounce``), and the
dome's radiance behind the geometry.
"""

from __future__ import annotations

import numpy as np

from ...settings import RenderSettings
from . import gbuffer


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
    for unit, (name, tex) in enumerate((("g_depth", f["g_depth"]), ("g_kd", f["g_kd"]), ("g_f0", f["g_f0"]),
                                        ("g_emission", f["g_emission"]), ("u_direct", f["l_direct"]), ("u_ao", ao_tex))):
        prog.bind_sampler(name, tex, unit)
    dome = r.scene.dome
    prog.bind_sampler("u_dome", r._dome_tex if r._dome_tex is not None else r._white, 6)
    prog["u_dome_radiance"] = tuple(float(x) for x in (dome.radiance if dome is not None else (0.0, 0.0, 0.0)))
    prog.set("u_light_from_world", (dome.world_from_light.T if dome is not None else np.eye(3)).astype(np.float64))
    prog["u_ambient"] = tuple(float(x) for x in ambient(r.scene, settings))
    prog.set("u_inv_view_proj", np.linalg.inv(view_proj))
    prog["u_size"] = (float(w), float(h))
    r._fullscreen(prog)
