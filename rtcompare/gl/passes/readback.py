"""Reading the AOVs back (CPU; no shader).

Reads ``g_depth, g_normal, g_albedo``, ``l_shading, l_direct``, ``color`` and the AO
texture, each only when an AOV the caller asked for needs it; returns those AOVs
of :data:`~rtcompare.gl.constants.AOV_NAMES` as float32 (H, W, C) arrays, row 0 at
the top, box-downsampled by the supersampling factor, with ``display`` from the one
display transform (:mod:`rtcompare.color`). ``mask`` (coverage) is view depth > 0:
the G-buffer clears depth to 0 and every fragment lies beyond the near plane.
"""

from __future__ import annotations

import numpy as np

from ... import color as _color
from ...settings import RenderSettings
from ..constants import AOV_NAMES


def box_down(a: np.ndarray, k: int) -> np.ndarray:
    """(H, W, C) → (H/k, W/k, C) float32: the mean of each k × k block (H, W multiples of k)."""
    h, w, c = a.shape
    return a.reshape(h // k, k, w // k, k, c).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)


def visibility(direct_weight: np.ndarray, weight: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, 1) float32 light-weighted shadow visibility in [0, 1].

    ``direct_weight`` is the sum of weight × visibility over the lights, ``weight``
    the sum of light weights, ``mask`` the coverage. Geometry that no light
    reaches (facing away: an attached shadow) has visibility 0, as in the
    reference (shadowed / unshadowed := 0 there); pixels without geometry keep 1.
    """
    # float32 throughout: the same values as a float64 where/clip (division and clip are exact in both)
    out = np.where(mask > 0.5, np.float32(0.0), np.float32(1.0))
    np.divide(direct_weight, np.maximum(weight, np.float32(1e-30)), out=out, where=weight > 1e-12)
    return np.clip(out, np.float32(0.0), np.float32(1.0), out=out)


def read_aovs(r, settings: RenderSettings, ao_tex, k: int, names=AOV_NAMES) -> dict:
    """The AOVs ``names`` of the frame just rendered (float32 (H, W, C), row 0 at the top).

    Parameters
    ----------
    r : Renderer
    settings : RenderSettings
    ao_tex : moderngl.Texture
        The AO texture, or ``r._white`` without AO (AO = 1).
    k : int
        The supersampling factor: each AOV is the mean of k × k frame pixels.
    names : sequence of str
        Which AOVs (a subset of :data:`AOV_NAMES`): only their textures are read.
    """
    f = r._frame
    w, h = r._frame_size
    raw: dict = {}

    def texture(name):
        # One transfer per texture, flipped and converted on demand (one copy per AOV).
        if name not in raw:
            tex = ao_tex if name == "ao" else f[name]
            raw[name] = np.frombuffer(tex.read(), dtype=tex.dtype).reshape(h, w, tex.components)[::-1]
        return raw[name]

    def channels(name, sl):
        return np.ascontiguousarray(texture(name)[:, :, sl], dtype=np.float32)

    def mask():
        return (texture("g_depth")[:, :, 0:1] > 0.0).astype(np.float32)

    want = set(names)
    if k > 1 and "visibility" in want:
        want.add("mask")  # downsampled visibility needs the downsampled coverage
    aovs: dict = {}
    for n in want:
        if n == "shading":
            aovs[n] = channels("l_shading", slice(0, 3))
        elif n == "direct":
            aovs[n] = channels("l_direct", slice(0, 3))
        elif n == "visibility" and k == 1:
            aovs[n] = visibility(channels("l_direct", slice(3, 4)), channels("l_shading", slice(3, 4)), mask())
        elif n == "ao":
            aovs[n] = np.ones((h, w, 1), np.float32) if ao_tex is r._white else channels("ao", slice(0, 1))
        elif n in ("color", "display") and "color" not in aovs:
            # display alone goes through the transform, which copies anyway: no contiguous copy first
            aovs["color"] = channels("color", slice(0, 3)) if "color" in want or k > 1 else texture("color")[:, :, 0:3]
        elif n == "depth":
            aovs[n] = channels("g_depth", slice(0, 1))
        elif n == "normal":
            aovs[n] = channels("g_normal", slice(0, 3))
        elif n == "albedo":
            aovs[n] = channels("g_albedo", slice(0, 3))
        elif n == "mask":
            aovs[n] = mask()
    if k > 1:
        aovs = {n: box_down(a, k) for n, a in aovs.items()}
        if "visibility" in want:
            # Visibility is the ratio of the downsampled sums, as a light-weighted mean.
            wsum = box_down(channels("l_shading", slice(3, 4)), k)
            vsum = box_down(channels("l_direct", slice(3, 4)), k)
            aovs["visibility"] = visibility(vsum, wsum, aovs["mask"])
    if "display" in want:
        aovs["display"] = _color.DisplayParams.for_scene(r.scene, settings).apply(aovs["color"])
    return {n: aovs[n] for n in AOV_NAMES if n in names}
