"""Colour transfer functions (pure numpy).

The display transform both renderers share is: linear radiance × 2^exposure,
then the sRGB encoding (IEC 61966-2-1, the piecewise curve) or, as a documented
option, a plain power-law gamma, then clipping to [0, 1]. Colour metrics run on
these display values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# IEC 61966-2-1 constants of the piecewise sRGB curve.
SRGB_LINEAR_THRESHOLD = 0.0031308
SRGB_ENCODED_THRESHOLD = 0.04045


#: Linear ACEScg (AP1 primaries, ACES white ≈ D60) → linear Rec.709 / sRGB primaries (D65),
#: with a Bradford chromatic adaptation; acts on column vectors (``rgb709 = M @ rgb_ap1``).
#: Derived from the AP1 chromaticities of SMPTE ST 2065-1 / ACES S-2014-004 (ACEScg) and the
#: ITU-R BT.709 primaries; the same numbers as colour-science's
#: ``RGB_to_RGB(..., "ACEScg", "sRGB", "Bradford")`` and OCIO's ACES configs (rows sum to 1:
#: white stays white). tests/test_color_spaces.py re-derives it from the chromaticities.
ACESCG_TO_REC709 = (
    (1.7050509927, -0.6217921207, -0.0832588720),
    (-0.1302564175, 1.1408047366, -0.0105483191),
    (-0.0240033568, -0.1289689761, 1.1529723329),
)


def acescg_to_rec709(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) linear ACEScg → (..., 3) linear Rec.709 (float64; out-of-gamut values may be negative)."""
    return np.asarray(rgb, dtype=np.float64) @ np.asarray(ACESCG_TO_REC709).T


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] → sRGB-encoded [0, 1] (values are clipped to [0, 1] first)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= SRGB_LINEAR_THRESHOLD, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded [0, 1] → linear [0, 1]."""
    x = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= SRGB_ENCODED_THRESHOLD, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


#: Elements per thread below which :func:`to_display` runs on one thread (a thread's start
#: costs ~0.1 ms; a 512² RGB frame is 786,432 elements, ~8 ms on one core).
PARALLEL_MIN_ELEMENTS = 1 << 17


def _workers() -> int:
    import os

    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(n, 8))


def to_display(linear: np.ndarray, exposure: float = 0.0, transfer: str = "srgb", gamma: float = 2.2) -> np.ndarray:
    """Linear radiance → display values in [0, 1].

    Parameters
    ----------
    linear : (..., C) float
        Linear RGB radiance.
    exposure : float
        Stops; the image is scaled by 2**exposure before encoding.
    transfer : {"srgb", "gamma"}
        The sRGB curve, or a plain ``x ** (1 / gamma)``.
    gamma : float
        Exponent of the ``"gamma"`` transfer.

    Returns
    -------
    (..., C) float32 in [0, 1]

    Notes
    -----
    Every operation is element-wise, so a large image is encoded in bands
    along its first axis on as many threads as the process may use (numpy
    releases the GIL in its loops); the values are the same as on one thread.
    """
    if transfer not in ("srgb", "gamma"):
        raise ValueError(f"unknown transfer {transfer!r} (expected 'srgb' or 'gamma')")
    linear = np.asarray(linear)
    scale = np.float32(2.0 ** float(exposure))
    bands = min(_workers(), linear.shape[0] if linear.ndim else 1, linear.size // PARALLEL_MIN_ELEMENTS)
    if bands < 2:
        return _encode(linear, scale, transfer, gamma)
    from concurrent.futures import ThreadPoolExecutor

    out = np.empty(linear.shape, np.float32)
    edges = np.linspace(0, linear.shape[0], bands + 1).astype(int)

    def band(i: int) -> None:
        a, b = edges[i], edges[i + 1]
        out[a:b] = _encode(linear[a:b], scale, transfer, gamma)

    # a pool per call: nothing outlives it (and nothing breaks in a forked child)
    with ThreadPoolExecutor(max_workers=bands - 1, thread_name_prefix="rtcompare-display") as pool:
        futures = [pool.submit(band, i) for i in range(1, bands)]
        band(0)
        for f in futures:
            f.result()
    return out


def _encode(linear: np.ndarray, scale: np.float32, transfer: str, gamma: float) -> np.ndarray:
    """:func:`to_display` of one band: (..., C) → float32."""
    # float32 throughout: display values are float32 anyway, and this runs for
    # every render and every score (3x faster than float64; differs from
    # srgb_encode by < 2e-7).
    # In place after the first product: this runs on every GL frame's display (a 512²
    # frame: 3 ms, from 8 with temporaries), with the same float32 operations as before.
    x = np.multiply(linear, scale, dtype=np.float32)
    np.clip(x, 0.0, 1.0, out=x)
    if transfer == "gamma":
        return np.power(x, np.float32(1.0 / gamma), out=x)
    p = np.power(x, np.float32(1.0 / 2.4))
    hi = np.subtract(p, np.float32(1.0))
    hi *= np.float32(0.055)
    hi += p  # = 1.055 p - 0.055, exactly 1 at p = 1
    low = x <= np.float32(SRGB_LINEAR_THRESHOLD)
    x *= np.float32(12.92)
    np.copyto(hi, x, where=low)
    return hi


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 relative luminance of linear RGB, shape (..., 3) → (...)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    return rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722


@dataclass(frozen=True)
class DisplayParams:
    """The one display transform: GL's ``display`` AOV, the reference's colour floors and
    both sides of every colour effect go through it.

    Attributes
    ----------
    exposure : float, stops
        Scene camera exposure + ``settings.shading.exposure``.
    transfer : {"srgb", "gamma"}
    gamma : float
    """

    exposure: float = 0.0
    transfer: str = "srgb"
    gamma: float = 2.2

    @classmethod
    def for_scene(cls, scene: Any, settings: Any) -> "DisplayParams":
        """Camera exposure + profile exposure, the profile's transfer (DEVELOPERS.md)."""
        return cls(
            exposure=float(scene.camera.exposure) + float(settings.shading.exposure),
            transfer=settings.shading.transfer,
            gamma=float(settings.shading.gamma),
        )

    def apply(self, linear: np.ndarray) -> np.ndarray:
        """Linear RGB ``(H, W, 3)`` → display values in [0, 1], float32."""
        return to_display(linear, exposure=self.exposure, transfer=self.transfer, gamma=self.gamma)
