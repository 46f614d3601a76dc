"""Pictures for the report: display PNGs, error and SSIM heatmaps, colour bars.

Heatmaps use matplotlib's colour maps as 256-entry lookup tables applied with
numpy (no figure per image), and PNGs are written with Pillow at zlib level 1:
the report writes hundreds of 512² images and level 6 (Pillow's default) costs
several times the time for a few per cent of size.
"""

from __future__ import annotations

import math
import os
from functools import lru_cache

import numpy as np

from ..fsutil import atomic_path

ERROR_CMAP = "inferno"
SSIM_CMAP = "viridis"
#: ꟻLIP maps over [0, 1] in magma, the colour map NVIDIA's ꟻLIP tool writes its error maps in.
FLIP_CMAP = "magma"
#: SSIM maps are drawn over [SSIM_MIN, 1]: negative local SSIM is rare and as bad as 0 for the eye.
SSIM_MIN = 0.0
PNG_COMPRESS_LEVEL = 1

# Pixels outside the scored mask: two greys in diagonal stripes, unlike any colour-map entry.
_HATCH = (np.array([0.42, 0.42, 0.45]), np.array([0.55, 0.55, 0.58]))


@lru_cache(maxsize=None)
def colormap_lut(name: str) -> np.ndarray:
    """(256, 3) float32 RGB of a matplotlib colour map."""
    import matplotlib

    cmap = matplotlib.colormaps[name]
    return np.asarray(cmap(np.linspace(0.0, 1.0, 256))[:, :3], dtype=np.float32)


def apply_colormap(values: np.ndarray, vmin: float, vmax: float, name: str, mask: np.ndarray | None = None) -> np.ndarray:
    """Scalar ``(H, W)`` → ``(H, W, 3)`` colours in [0, 1]; pixels outside ``mask`` hatched grey."""
    lut = colormap_lut(name)
    span = max(vmax - vmin, 1e-12)
    idx = np.clip(np.rint((np.asarray(values, dtype=np.float32) - vmin) / span * 255.0), 0, 255).astype(np.uint8)
    rgb = lut[idx]
    if mask is not None:
        h, w = rgb.shape[:2]
        stripes = ((np.arange(h)[:, None] + np.arange(w)[None, :]) // 6) % 2 == 0
        outside = ~np.asarray(mask, dtype=bool)
        rgb[outside & stripes] = _HATCH[0]
        rgb[outside & ~stripes] = _HATCH[1]
    return rgb


def nice_ceil(x: float) -> float:
    """Smallest of 1, 2, 2.5, 5 × 10^k that is ≥ x (a colour bar's round top value)."""
    if not math.isfinite(x) or x <= 0:
        return 1.0
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        v = m * 10.0**k
        if v >= x * (1 - 1e-9):
            return float(v)
    return float(10.0 ** (k + 1))


def error_scale(errors: list[np.ndarray], masks: list[np.ndarray], *, percentile: float = 99.5, floor: float = 0.01) -> float:
    """Top of the error colour bar shared by the techniques of one scene and effect.

    The ``percentile`` of the masked errors of all techniques, rounded up by
    :func:`nice_ceil`, at least ``floor``: one shared scale lets the eye compare
    techniques, and a percentile keeps a few silhouette pixels from washing out
    everything else.
    """
    vals = [e[m] for e, m in zip(errors, masks) if m.any()]
    if not vals:
        return floor
    top = float(np.percentile(np.concatenate(vals), percentile))
    return nice_ceil(max(top, floor))


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Display values in [0, 1] ``(H, W)``/``(H, W, 1|3)`` → uint8 ``(H, W)`` or ``(H, W, 3)``."""
    arr = np.asarray(image, dtype=np.float32)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    return np.rint(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)


def write_png_fast(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write display values as an 8-bit PNG (grey for one channel), atomically, zlib level 1."""
    from PIL import Image

    u8 = to_uint8(image)
    with atomic_path(path) as tmp:
        Image.fromarray(u8).save(tmp, format="PNG", compress_level=PNG_COMPRESS_LEVEL)


def colorbar_strip(name: str, width: int = 256, height: int = 14) -> np.ndarray:
    """A horizontal colour-bar image, low values on the left."""
    lut = colormap_lut(name)
    idx = np.linspace(0, 255, width).round().astype(int)
    return np.repeat(lut[idx][None, :, :], height, axis=0)
