"""Reading the AOVs back (CPU; no shader).

Reads ``g_depth, g_normal, g_albedo``, ``l_shading, l_direct``, ``color`` and the AO
texture; returns the AOVs of :data:`~rtcompare.gl.constants.AOV_NAMES` as float32
(H, W, C) arrays, row 0 at the top, box-downsampled by the supersampling factor,
with ``display`` from the one display transform (:mod:`rtcompare.color`).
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
    unreached = np.where(mask > 0.5, 0.0, 1.0)
    return np.clip(np.where(weight > 1e-12, direct_weight / np.maximum(weight, 1e-30), unreached), 0.0, 1.0).astype(np.float32)


def read_aovs(r, settings: RenderSettings, ao_tex, k: int) -> dict:
    """Every AOV of the frame just rendered; ``ao_tex`` is the AO texture or ``r._white``, ``k`` the supersampling factor."""
    f = r._frame
    w, h = r._frame_size

    def read(tex, comps):
        a = np.frombuffer(tex.read(), dtype=tex.dtype).reshape(h, w, comps)
        return a[::-1].astype(np.float32)

    depth = read(f["g_depth"], 1)
    nrm = read(f["g_normal"], 4)
    alb = read(f["g_albedo"], 4)
    sh = read(f["l_shading"], 4)
    di = read(f["l_direct"], 4)
    col = read(f["color"], 4)
    mask = nrm[:, :, 3:4]
    if ao_tex is r._white:
        ao = np.ones((h, w, 1), np.float32)
    else:
        ao = read(ao_tex, 2)[:, :, :1]
    weight = sh[:, :, 3:4]
    aovs = {
        "shading": sh[:, :, :3],
        "visibility": visibility(di[:, :, 3:4], weight, mask),
        "direct": di[:, :, :3],
        "ao": ao,
        "color": col[:, :, :3],
        "depth": depth,
        "normal": nrm[:, :, :3],
        "albedo": alb[:, :, :3],
        "mask": mask,
    }
    if k > 1:
        # Visibility is the ratio of the downsampled sums, as a light-weighted mean.
        wsum = box_down(weight, k)
        vsum = box_down(di[:, :, 3:4], k)
        aovs = {n: box_down(a, k) for n, a in aovs.items()}
        aovs["visibility"] = visibility(vsum, wsum, aovs["mask"])
    aovs["display"] = _color.DisplayParams.for_scene(r.scene, settings).apply(aovs["color"])
    return {n: np.ascontiguousarray(aovs[n], dtype=np.float32) for n in AOV_NAMES}
