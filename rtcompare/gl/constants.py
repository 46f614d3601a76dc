"""Names and constants shared by the renderer, its passes and every shader.

:data:`SHARED_CONSTANTS` is emitted as ``#define`` into each program (never written
in GLSL), so the enum orders here are the only definition of the shaders' ints.
"""

from __future__ import annotations

import math

from ..settings import SHADING_MODELS, SHADOW_TECHNIQUES
from . import bvh, maths

AOV_NAMES = ("shading", "visibility", "direct", "ao", "color", "display", "depth", "normal", "albedo", "mask")
PASS_NAMES = ("gbuffer", "shadow_maps", "lighting", "shadow_denoise", "back_depth", "ssao", "ao_blur", "composite", "readback")

# Material input slots, in the order of the bits of u_tex_flags.
SLOTS = ("diffuse", "metallic", "roughness", "normal", "opacity", "emissive", "specular")
SLOT_FIELDS = {"diffuse": "diffuse_color", "metallic": "metallic", "roughness": "roughness", "normal": "normal",
               "opacity": "opacity", "emissive": "emissive_color", "specular": "specular_color"}
WRAPS = ("repeat", "clamp", "mirror", "black")
MAP_KINDS = ("cube", "perspective", "ortho")
LIGHT_KINDS = ("sphere", "area", "distant")

#: Constants shared by Python and every shader (emitted as #define, never written in GLSL).
SHARED_CONSTANTS = {
    "PI": math.pi,
    "LUM_R": maths.LUMINANCE_WEIGHTS[0],
    "LUM_G": maths.LUMINANCE_WEIGHTS[1],
    "LUM_B": maths.LUMINANCE_WEIGHTS[2],
    "SPEC_GLOSS_EPS": maths.SPEC_GLOSS_EPS,
    "NUM_SLOTS": len(SLOTS),
    **{f"SLOT_{s.upper()}": i for i, s in enumerate(SLOTS)},
    **{f"WRAP_{w.upper()}": i for i, w in enumerate(WRAPS)},
    **{f"SHADOW_{t.upper()}": i for i, t in enumerate(SHADOW_TECHNIQUES)},
    **{f"SHADING_{m.upper()}": i for i, m in enumerate(SHADING_MODELS)},
    **{f"MAP_{k.upper()}": i for i, k in enumerate(MAP_KINDS)},
    **{f"LIGHT_{k.upper()}": i for i, k in enumerate(LIGHT_KINDS)},
    "BVH_WIDTH": bvh.WIDTH,
    "BVH_STACK": bvh.STACK_SIZE,
    "BVH_NODE_TEXELS": bvh.TEXELS_PER_NODE,
    "BVH_TRI_TEXELS": bvh.TEXELS_PER_TRIANGLE,
    "BVH_UV_TEXELS": bvh.TEXELS_PER_UV,
    **{f"MB_{n}_{part}": v for n, fit in zip("ABC", maths.MULTIBOUNCE_FIT) for part, v in zip(("SLOPE", "OFFSET"), fit)},
}
