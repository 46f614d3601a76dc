"""Image metrics over a mask: SSIM (Wang et al.), PSNR, error maps.

Pure numpy / scikit-image functions, no GL and no Mitsuba, so that they can be
tested on synthetic arrays. Images follow the project's convention: float
arrays ``(H, W, C)`` (or ``(H, W)``), row 0 at the top. Masks are boolean (or
0/1) ``(H, W)`` or ``(H, W, 1)``.

``data_range`` and ``channel_axis`` are explicit keyword-only arguments on
purpose: scikit-image guesses ``data_range`` from the dtype (2.0 for float
images in [-1, 1]), and a silently wrong range shifts SSIM's stabilising
constants and every PSNR.

Notes
-----
SSIM follows Wang, Bovik, Sheikh and Simoncelli, "Image quality assessment:
from error visibility to structural similarity", IEEE TIP 13(4), 2004: an
11×11 circular-symmetric Gaussian window with σ = 1.5, population (not sample)
covariances, K1 = 0.01, K2 = 0.03, L = ``data_range``. It is computed by
:func:`skimage.metrics.structural_similarity` with ``gaussian_weights=True,
sigma=1.5, use_sample_covariance=False, full=True``; the per-pixel SSIM map of
a multi-channel image is the mean of the per-channel maps (as scikit-image
averages channels), and the score is the mean of that map over the mask
pixels. Windows near the mask's edge still see the pixels just outside it:
callers that want those pixels not to count fill them with equal values in
both images first (:mod:`rtcompare.scoring` does).

ꟻLIP is LDR-ꟻLIP of Andersson, Nilsson, Akenine-Möller, Oskarsson, Åström and
Fairchild, "FLIP: A Difference Evaluator for Alternating Images", Proc. ACM
Comput. Graph. Interact. Tech. 3(2), 2020 (HPG 2020), computed by NVIDIA's
``flip-evaluator`` package (:func:`flip_evaluator.evaluate` with ``"LDR"``, sRGB
inputs in [0, 1], its default 67 pixels per degree). 0 for identical images, at
most 1; lower is better (unlike SSIM and PSNR).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import RtcompareError

#: Wang et al. (2004) settings, shared by every SSIM in rtcompare.
SSIM_SIGMA = 1.5
SSIM_K1 = 0.01
SSIM_K2 = 0.03


class MetricError(RtcompareError):
    """Images and mask do not fit together (shape mismatch, empty mask)."""


class EmptyMaskError(MetricError):
    """The mask selects no pixel: the score is undefined (e.g. ``shadows`` on a stage with no light)."""


def _as_hwc(image: np.ndarray, name: str) -> np.ndarray:
    # float32 stays float32 (half the time of SSIM's Gaussian filters on 512² AOVs,
    # errors ~1e-6); everything else is computed in float64.
    arr = np.asarray(image)
    arr = arr if arr.dtype == np.float32 else arr.astype(np.float64)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3:
        raise MetricError(f"{name}: expected an (H, W) or (H, W, C) image, got shape {arr.shape}")
    return arr


def _as_mask(mask: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    m = np.asarray(mask)
    if m.ndim == 3 and m.shape[2] == 1:
        m = m[:, :, 0]
    if m.shape != shape:
        raise MetricError(f"mask: expected shape {shape} (or {shape + (1,)}), got {np.asarray(mask).shape}")
    m = m > 0.5 if m.dtype != bool else m
    if not m.any():
        raise EmptyMaskError("mask: no pixel is selected, so the score is undefined (empty mask)")
    return m


def _check_pair(a: np.ndarray, b: np.ndarray, channel_axis: int | None) -> tuple[np.ndarray, np.ndarray]:
    if channel_axis not in (None, -1, 2):
        raise MetricError(f"channel_axis must be None (single-channel) or -1/2 (last axis), got {channel_axis!r}")
    a = _as_hwc(a, "image")
    b = _as_hwc(b, "reference")
    if a.dtype != b.dtype:
        a, b = a.astype(np.float64), b.astype(np.float64)
    if a.shape != b.shape:
        raise MetricError(f"image and reference differ in shape: {a.shape} vs {b.shape}")
    if channel_axis is None and a.shape[2] != 1:
        raise MetricError(f"channel_axis=None needs a single-channel image, got {a.shape[2]} channels")
    return a, b


def ssim_map(image: np.ndarray, reference: np.ndarray, *, data_range: float, channel_axis: int | None) -> np.ndarray:
    """Per-pixel SSIM map (Wang et al. 2004).

    Parameters
    ----------
    image, reference : (H, W) or (H, W, C) float
        H and W at least 11 (the Gaussian window).
    data_range : float
        Dynamic range of the values (1 for display values and for visibility/AO).
    channel_axis : {None, -1}
        -1 for colour images (the channel maps are averaged); None for a
        single-channel image.

    Returns
    -------
    (H, W) float64
        Local SSIM in [-1, 1]; 1 where the two images agree.

    Notes
    -----
    See the module docstring: Gaussian window σ = 1.5, population covariance,
    K1 = 0.01, K2 = 0.03, computed by scikit-image.
    """
    from skimage.metrics import structural_similarity

    a, b = _check_pair(image, reference, channel_axis)
    if min(a.shape[:2]) < 11:
        raise MetricError(f"SSIM needs images of at least 11×11 pixels (the Gaussian window), got {a.shape[1]}×{a.shape[0]}")
    _, full = structural_similarity(
        a,
        b,
        data_range=float(data_range),
        channel_axis=2,
        gaussian_weights=True,
        sigma=SSIM_SIGMA,
        use_sample_covariance=False,
        K1=SSIM_K1,
        K2=SSIM_K2,
        full=True,
    )
    return np.asarray(full, dtype=np.float64).mean(axis=2)


def masked_ssim(
    image: np.ndarray,
    reference: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    data_range: float,
    channel_axis: int | None,
    full: bool = False,
) -> float | tuple[float, np.ndarray]:
    """SSIM averaged over the pixels of a mask.

    Parameters
    ----------
    image, reference : (H, W) or (H, W, C) float
    mask : (H, W) or (H, W, 1) bool, optional
        Pixels that count; all pixels when omitted.
    data_range : float
    channel_axis : {None, -1}
    full : bool
        Also return the SSIM map.

    Returns
    -------
    ssim : float
        Mean of the SSIM map over the mask; exactly 1.0 for identical images.
    map : (H, W) float64
        Only when ``full`` is true.

    Raises
    ------
    MetricError
        Shapes disagree, or the mask selects no pixel.

    Notes
    -----
    Wang et al. (2004) SSIM as in the module docstring.
    """
    smap = ssim_map(image, reference, data_range=data_range, channel_axis=channel_axis)
    m = _as_mask(mask, smap.shape)
    value = float(smap[m].mean())
    return (value, smap) if full else value


def masked_mse(image: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None, *, channel_axis: int | None) -> float:
    """Mean squared error over the mask pixels and all channels.

    Parameters
    ----------
    image, reference : (H, W) or (H, W, C) float
    mask : (H, W) or (H, W, 1) bool, optional
    channel_axis : {None, -1}

    Returns
    -------
    float
        In squared units of the images.
    """
    a, b = _check_pair(image, reference, channel_axis)
    m = _as_mask(mask, a.shape[:2])
    d = a[m].astype(np.float64) - b[m]
    return float(np.mean(d * d))


def masked_psnr(image: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None, *, data_range: float, channel_axis: int | None) -> float:
    """Peak signal-to-noise ratio over the mask, in dB.

    Parameters
    ----------
    image, reference : (H, W) or (H, W, C) float
    mask : (H, W) or (H, W, 1) bool, optional
    data_range : float
        The peak value (1 for display values and for visibility/AO).
    channel_axis : {None, -1}

    Returns
    -------
    float
        ``10·log10(data_range² / MSE)``; ``math.inf`` when the masked pixels
        are identical (MSE = 0), never an error.

    Raises
    ------
    MetricError
        Shapes disagree, or the mask selects no pixel.

    Notes
    -----
    MSE is the mean over mask pixels and channels (one number for a colour
    image, as scikit-image's ``peak_signal_noise_ratio`` does for a whole image).
    """
    mse = masked_mse(image, reference, mask, channel_axis=channel_axis)
    return psnr_from_mse(mse, data_range=data_range)


def psnr_from_mse(mse: float, *, data_range: float) -> float:
    """``10·log10(data_range² / mse)`` dB; ``inf`` for ``mse == 0``."""
    if mse <= 0.0:
        return math.inf
    return 10.0 * math.log10(float(data_range) ** 2 / mse)


def abs_error_map(image: np.ndarray, reference: np.ndarray, *, channel_axis: int | None) -> np.ndarray:
    """Per-pixel absolute error, averaged over channels.

    Parameters
    ----------
    image, reference : (H, W) or (H, W, C) float
    channel_axis : {None, -1}

    Returns
    -------
    (H, W) float64
        ``mean_c |image - reference|``, in the units of the images.
    """
    a, b = _check_pair(image, reference, channel_axis)
    return np.abs(a - b).mean(axis=2)


def flip_map(image: np.ndarray, reference: np.ndarray, *, data_range: float, channel_axis: int | None) -> np.ndarray:
    """Per-pixel LDR-ꟻLIP error map (Andersson et al. 2020).

    Parameters
    ----------
    image, reference : (H, W, 3) float
        sRGB-encoded display values in [0, 1] (values outside are clipped, as a
        display would).
    data_range : float
        Must be 1: LDR-ꟻLIP is defined on display values in [0, 1].
    channel_axis : {-1, 2}
        Colour images only.

    Returns
    -------
    (H, W) float32
        ꟻLIP error in [0, 1]; 0 where the images agree.

    Raises
    ------
    MetricError
        Not a 3-channel image, shapes disagree, or ``data_range`` is not 1.

    Notes
    -----
    ``flip_evaluator.evaluate(reference, test, "LDR", inputsRGB=True,
    applyMagma=False)`` (flip-evaluator 1.7) returns ``(error_map (H, W, 1)
    float32, mean, parameters)``; the parameters are the package defaults
    (67 PPD: a 0.7 m viewing distance from a 0.7 m wide 3840-pixel monitor).
    The reference is the first argument (the metric is not symmetric in
    general: its feature term looks at the reference's edges and points).
    """
    if channel_axis not in (-1, 2):
        raise MetricError(f"ꟻLIP needs a colour image (channel_axis=-1), got channel_axis={channel_axis!r}")
    if float(data_range) != 1.0:
        raise MetricError(f"ꟻLIP (LDR) is defined on display values in [0, 1]: data_range must be 1, got {data_range!r}")
    a, b = _check_pair(image, reference, channel_axis)
    if a.shape[2] != 3:
        raise MetricError(f"ꟻLIP needs a 3-channel image, got {a.shape[2]} channels")
    import flip_evaluator

    a = np.ascontiguousarray(np.clip(a, 0.0, 1.0), dtype=np.float32)
    b = np.ascontiguousarray(np.clip(b, 0.0, 1.0), dtype=np.float32)
    err, _mean, _params = flip_evaluator.evaluate(b, a, "LDR", inputsRGB=True, applyMagma=False, computeMeanError=False)
    return np.asarray(err, dtype=np.float32).reshape(a.shape[:2])


def masked_flip(
    image: np.ndarray,
    reference: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    data_range: float,
    channel_axis: int | None,
    full: bool = False,
) -> float | tuple[float, np.ndarray]:
    """LDR-ꟻLIP averaged over the pixels of a mask.

    Parameters
    ----------
    image, reference : (H, W, 3) float
        sRGB display values in [0, 1].
    mask : (H, W) or (H, W, 1) bool, optional
        Pixels that count; all pixels when omitted.
    data_range : float
        Must be 1.
    channel_axis : {-1}
    full : bool
        Also return the ꟻLIP map.

    Returns
    -------
    flip : float
        Mean of the ꟻLIP map over the mask; 0.0 for identical images.
    map : (H, W) float32
        Only when ``full`` is true.

    Raises
    ------
    MetricError
        As :func:`flip_map`, or the mask selects no pixel.

    Notes
    -----
    LDR-ꟻLIP (Andersson et al. 2020) as in the module docstring. Its filters
    see the pixels just outside the mask, as SSIM's window does: callers fill
    them with equal values in both images first.
    """
    fmap = flip_map(image, reference, data_range=data_range, channel_axis=channel_axis)
    m = _as_mask(mask, fmap.shape)
    value = float(fmap[m].astype(np.float64).mean())
    return (value, fmap) if full else value


def _gaussian_window() -> np.ndarray:
    """(11, 11) float64 normalised Gaussian weights of the SSIM window (σ = 1.5, truncate 3.5, as scikit-image)."""
    radius = int(3.5 * SSIM_SIGMA + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / SSIM_SIGMA) ** 2)
    g /= g.sum()
    return np.outer(g, g)


def ssim_ceiling_map(reference: np.ndarray, variance: np.ndarray, *, data_range: float, channel_axis: int | None) -> np.ndarray:
    """Per-pixel expected SSIM of the noise-free image against a noisy reference.

    Parameters
    ----------
    reference : (H, W) or (H, W, C) float
        The reference y = z + n in metric space (display values or the scalar AOV).
    variance : same shape as ``reference``, float
        Per-pixel variance of its noise n, in the same space (0 where exact).
    data_range : float
    channel_axis : {None, -1}

    Returns
    -------
    (H, W) float64
        Local SSIM the converged image z is expected to score (channel maps averaged).

    Notes
    -----
    Wang et al. (2004) SSIM with the window of :func:`ssim_map` (normalised Gaussian
    weights wᵢ, σ = 1.5, population statistics, C1 = (K1·L)², C2 = (K2·L)²). Let the
    reference be y = z + n with independent zero-mean noise of variance vᵢ, and
    write a = Σ wᵢ vᵢ and b = Σ wᵢ² vᵢ. Over the noise,

        E[μ_y] = μ_z,   E[μ_y²] = μ_z² + b,
        E[σ_zy] = σ_z²,  E[σ_y²] = σ_z² + a − b,

    so, taking the ratio of expectations (first order in the noise),

        SSIM(z, y) ≈ (2μ_z² + C1) / (2μ_z² + b + C1) · (2σ_z² + C2) / (2σ_z² + (a − b) + C2).

    z is unknown; its local moments are estimated from the reference itself,
    μ_z² = max(μ_y² − b, 0) and σ_z² = max(σ_y² − (a − b), 0). In a flat region
    (σ_z = 0) the ceiling is C2 / (C2 + a − b) ≈ C2 / (C2 + σ²): a reference with
    σ = 0.005 caps SSIM near 0.97 however good the image.

    This is the score of the converged image. An image that does not know the
    reference's noise cannot do better in expectation, except by a second-order
    amount (a slightly contrast-stretched z trades structure for the noise term);
    the reference itself would score 1, and a denoised copy of it could exceed the
    ceiling, which is why the ceiling bounds renderers, not post-processed references.
    """
    from scipy.ndimage import correlate

    y = _as_hwc(reference, "reference").astype(np.float64)
    v = _as_hwc(variance, "variance").astype(np.float64)
    if y.shape != v.shape:
        raise MetricError(f"reference and variance differ in shape: {y.shape} vs {v.shape}")
    if channel_axis is None and y.shape[2] != 1:
        raise MetricError(f"channel_axis=None needs a single-channel image, got {y.shape[2]} channels")
    if min(y.shape[:2]) < 11:
        raise MetricError(f"SSIM needs images of at least 11×11 pixels (the Gaussian window), got {y.shape[1]}×{y.shape[0]}")
    w = _gaussian_window()
    c1 = (SSIM_K1 * data_range) ** 2
    c2 = (SSIM_K2 * data_range) ** 2
    out = np.zeros(y.shape[:2], dtype=np.float64)
    v = np.maximum(v, 0.0)
    for c in range(y.shape[2]):
        yc, vc = y[:, :, c], v[:, :, c]
        # scikit-image filters with mode="reflect" (scipy's gaussian_filter); so do we.
        mu = correlate(yc, w, mode="reflect")
        var_y = correlate(yc * yc, w, mode="reflect") - mu * mu
        a = correlate(vc, w, mode="reflect")
        b = correlate(vc, w * w, mode="reflect")
        mu_z2 = np.maximum(mu * mu - b, 0.0)
        noise = np.maximum(a - b, 0.0)
        var_z = np.maximum(var_y - noise, 0.0)
        out += (2 * mu_z2 + c1) / (2 * mu_z2 + b + c1) * (2 * var_z + c2) / (2 * var_z + noise + c2)
    return out / y.shape[2]


def ssim_ceiling(reference: np.ndarray, variance: np.ndarray, mask: np.ndarray | None = None, *, data_range: float, channel_axis: int | None) -> float:
    """The best SSIM an image can be expected to reach against a noisy reference, over the mask.

    Parameters
    ----------
    reference : (H, W) or (H, W, C) float
        In metric space.
    variance : same shape, float
        Per-pixel noise variance of ``reference`` in metric space. Pixels whose
        values the scorer copies into both images (outside the mask) carry 0.
    mask : (H, W) or (H, W, 1) bool, optional
    data_range : float
    channel_axis : {None, -1}

    Returns
    -------
    float
        Mean of :func:`ssim_ceiling_map` over the mask, in (0, 1].

    Notes
    -----
    See :func:`ssim_ceiling_map` for the derivation (Wang et al. 2004 SSIM, the
    expected score of the converged image). Two scores closer than ``1 − ceiling``
    cannot be ranked by this reference: that is the amount its noise takes from a
    perfect image, and images with errors of their own lose less of it.
    """
    cmap = ssim_ceiling_map(reference, variance, data_range=data_range, channel_axis=channel_axis)
    m = _as_mask(mask, cmap.shape)
    return float(cmap[m].mean())


def within_noise(a: float, b: float, ceiling: float | None) -> bool:
    """Whether two SSIM scores against one reference are closer than its noise allows ranking.

    ``|a − b| < 1 − ceiling`` (see :func:`ssim_ceiling`); False without a ceiling.
    """
    if ceiling is None or not all(math.isfinite(x) for x in (a, b, ceiling)):
        return False
    return abs(a - b) < (1.0 - ceiling)
