"""Noise floor of a reference from two independent halves (pure numpy / scikit-image).

A reference is the mean of two independent renders ("halves") of n samples each.
If each half has per-pixel variance σ², the difference of the halves has variance
2σ² while the full estimate has σ²/2, a quarter of it; so the PSNR of the full
reference against the (unknown) converged image is

    floor = PSNR(half₁, half₂) + 10·log10(4) ≈ PSNR(half₁, half₂) + 6.02 dB.

The per-pixel variance of the full estimate is estimated, without bias and
whatever the sampler's stratification, by (half₁ − half₂)² / 4. It has one degree
of freedom per pixel: average it over a window before using it as a per-pixel σ².

Notes
-----
PSNR = 10·log10(data_range² / MSE) over the masked pixels and all channels
(identical images give ``inf``). SSIM follows Wang et al. (2004): gaussian weights,
σ = 1.5, no sample-covariance correction, K1 = 0.01, K2 = 0.03: the same
:mod:`rtcompare.metrics` the scores use, on the whole image, averaged over the mask. Both run on display values for colour AOVs (see :func:`metric_space`).
"""

from __future__ import annotations

import math

import numpy as np

HALVES_GAIN_DB = 10.0 * math.log10(4.0)  # 6.02 dB


def masked_psnr(a: np.ndarray, b: np.ndarray, *, mask: np.ndarray | None = None, data_range: float) -> float:
    """:func:`rtcompare.metrics.masked_psnr` of (H, W, C) images, NaN for an empty mask.

    A noise floor is a measurement, not a score: an AOV with no pixel to measure
    (an all-background view) gets NaN in its manifest instead of an error.
    """
    from .. import metrics

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    sel = _mask2d(mask, a.shape)
    if not sel.any():
        return float("nan")
    return metrics.masked_psnr(a, b, sel, data_range=data_range, channel_axis=-1)


def masked_ssim(a: np.ndarray, b: np.ndarray, *, mask: np.ndarray | None = None, data_range: float) -> float:
    """:func:`rtcompare.metrics.masked_ssim` (Wang et al.) of (H, W, C) images over ``mask``.

    NaN for images smaller than the 11×11 window or an empty mask.
    """
    from .. import metrics

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    sel = _mask2d(mask, a.shape)
    if not sel.any() or min(a.shape[:2]) < 11:  # the 11-tap gaussian window does not fit
        return float("nan")
    return metrics.masked_ssim(a, b, sel, data_range=data_range, channel_axis=-1)


def _mask2d(mask, shape) -> np.ndarray:
    if mask is None:
        return np.ones(shape[:2], dtype=bool)
    m = np.asarray(mask)
    if m.ndim == 3:
        m = m[:, :, 0]
    return m > 0.5


def noise_floor(half1: np.ndarray, half2: np.ndarray, *, mask: np.ndarray | None, data_range: float = 1.0) -> tuple[float, float]:
    """(floor PSNR in dB, SSIM between the halves) for values already in metric space."""
    return (
        masked_psnr(half1, half2, mask=mask, data_range=data_range) + HALVES_GAIN_DB,
        masked_ssim(half1, half2, mask=mask, data_range=data_range),
    )


def variance_of_mean(half1: np.ndarray, half2: np.ndarray) -> np.ndarray:
    """(H, W, C) float32 unbiased per-pixel variance of (half₁ + half₂)/2 (one degree of freedom)."""
    d = np.asarray(half1, dtype=np.float64) - np.asarray(half2, dtype=np.float64)
    return (d * d / 4.0).astype(np.float32)


def spp_for_target(spp: int, floor_db: float, target_db: float, *, cap: int, db_per_doubling: float = 3.01, minimum_step: int = 2) -> int:
    """Samples predicted to reach ``target_db`` from a floor measured at ``spp``.

    The floor is assumed to grow by ``db_per_doubling`` per doubling of spp (3.01 dB is
    the Monte Carlo rate, MSE ∝ 1/spp; stratified samplers do better, see
    :func:`convergence_rate`); the result is at least ``minimum_step``·spp, at most ``cap``.
    """
    if not math.isfinite(floor_db):
        return min(cap, spp * minimum_step)
    want = spp * 2.0 ** ((target_db - floor_db) / max(db_per_doubling, 1e-3))
    want = max(want, spp * minimum_step)
    return int(min(cap, math.ceil(want)))


def convergence_rate(history: list[dict], *, default: float, lo: float = 3.01, hi: float = 6.0) -> float:
    """dB per doubling of spp measured between the last two attempts (clamped to [lo, hi])."""
    pts = [(h["spp"], h["floor_psnr"]) for h in history if isinstance(h.get("floor_psnr"), (int, float)) and math.isfinite(h["floor_psnr"])]
    if len(pts) < 2 or pts[-1][0] == pts[-2][0]:
        return default
    (n0, f0), (n1, f1) = pts[-2], pts[-1]
    rate = (f1 - f0) / math.log2(n1 / n0)
    return float(min(max(rate, lo), hi))
