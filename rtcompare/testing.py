"""Assertions for regression tests of real-time renderers and their settings.

Two entry points, both raising :class:`RegressionFailure` (an ``AssertionError``,
so pytest shows it as a test failure) with a message that gives the score, the
threshold, how far short it fell and the reference's noise floor, after writing
the image, the reference and an error heatmap to a folder the message names
(like Mitsuba's render tests):

- :func:`assert_image_matches` compares any image or AOV you produce with a
  reference image (yours, or a committed rtcompare reference) at a minimum
  SSIM/PSNR and, for display-value colour images, a maximum mean LDR-ꟻLIP;
- :func:`assert_effect` renders a scene with rtcompare's GL renderer, scores
  one (effect, technique) against its committed reference and checks it
  against ``references/thresholds.toml``.

Example (a pytest test of your own)::

    import numpy as np
    from rtcompare.reference.store import ReferenceStore
    from rtcompare.testing import assert_image_matches

    def test_my_ao_matches_ray_traced():
        ref = ReferenceStore().load("crevices", "ao")
        mine = my_renderer.render_ao("references/scenes/crevices.usda", 512, 512)  # (H, W, 1)
        assert_image_matches(mine, ref.image, mask=ref.mask, min_ssim=0.80, min_psnr=20.0,
                             name="crevices-ao", floor_psnr=ref.floor_psnr)

The failures folder is ``$RTCOMPARE_FAILURES`` or ``tests/failures`` under the
current directory, one sub-folder per failing name.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np


class RegressionFailure(AssertionError):
    """A score fell short of its threshold (the message says by how much and where the images are)."""


def failures_dir() -> Path:
    """Where failing comparisons write their images."""
    return Path(os.environ.get("RTCOMPARE_FAILURES", Path.cwd() / "tests" / "failures"))


def _slug(name: str) -> str:
    """A folder name for ``name``: no separators, and never ``.`` or ``..`` (which would leave the failures folder)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.") or "image"


def write_failure_images(name: str, image: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None,
                         *, ssim_map: np.ndarray | None = None, flip_map: np.ndarray | None = None,
                         folder: Path | None = None) -> Path:
    """Write ``image``, ``reference`` and the error heatmap for inspection; return the folder.

    Parameters
    ----------
    name : str
        Names the sub-folder.
    image, reference : (H, W, C) float
        In the space that was compared (display values or a scalar AOV in [0, 1]).
    mask : (H, W) bool, optional
        Scored pixels; the others are hatched in the heatmaps.
    ssim_map : (H, W) float, optional
    flip_map : (H, W) float, optional
        LDR-ꟻLIP error map, written as ``flip.png`` (magma over [0, 1]).

    Notes
    -----
    PNGs are for the eye (clipped to [0, 1]); ``image.exr`` and
    ``reference.exr`` keep the exact float values. The error heatmap's scale
    (``inferno``) tops out at the 99.5th percentile of the masked error, written
    in ``error_scale.txt``.
    """
    from . import metrics
    from .imageio import write_exr
    from .report.images import ERROR_CMAP, FLIP_CMAP, SSIM_CMAP, apply_colormap, error_scale, write_png_fast

    out = (folder or failures_dir()) / _slug(name)
    out.mkdir(parents=True, exist_ok=True)
    img = np.asarray(image, dtype=np.float32)
    ref = np.asarray(reference, dtype=np.float32)
    img3 = img if img.ndim == 3 else img[:, :, None]
    ref3 = ref if ref.ndim == 3 else ref[:, :, None]
    m = np.ones(img3.shape[:2], dtype=bool) if mask is None else _mask2d(mask)
    err = metrics.abs_error_map(img3, ref3, channel_axis=-1)
    top = error_scale([err], [m])
    write_png_fast(out / "image.png", img3)
    write_png_fast(out / "reference.png", ref3)
    write_png_fast(out / "error.png", apply_colormap(err, 0.0, top, ERROR_CMAP, mask=m))
    if ssim_map is not None:
        write_png_fast(out / "ssim.png", apply_colormap(ssim_map, 0.0, 1.0, SSIM_CMAP, mask=m))
    if flip_map is not None:
        write_png_fast(out / "flip.png", apply_colormap(flip_map, 0.0, 1.0, FLIP_CMAP, mask=m))
    write_exr(out / "image.exr", img3)
    write_exr(out / "reference.exr", ref3)
    (out / "error_scale.txt").write_text(f"abs error colour scale: 0 .. {top:g} (inferno)\n")
    return out


def _mask2d(mask: np.ndarray) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim == 3:
        m = m[:, :, 0]
    return m > 0.5


def _floor_text(floor_psnr: float | None, floor_ssim: float | None) -> str:
    if floor_psnr is None and floor_ssim is None:
        return "reference noise floor unknown"
    parts = []
    if floor_psnr is not None:
        parts.append(f"{floor_psnr:.1f} dB")
    if floor_ssim is not None:
        parts.append(f"SSIM {floor_ssim:.4f}")
    return "reference noise floor " + " / ".join(parts)


def _flip_shortfall(flip: float | None, max_flip: float | None, threshold: Any = None) -> list[str]:
    if max_flip is None or (flip is not None and flip <= max_flip):
        return []
    how = f" (max_flip from references/thresholds.toml, {threshold.date} {threshold.commit})" if threshold is not None else ""
    if flip is None:
        return [f"FLIP not scored, threshold max_flip {max_flip:.4f}{how}"]
    # "short by" like the SSIM / PSNR lines (and `rtcompare thresholds check`): FLIP is a maximum, so the
    # shortfall is how far the score is above it.
    return [f"FLIP {flip:.4f} > threshold {max_flip:.4f}: short by {flip - max_flip:.4f}{how}"]


def _shortfalls(ssim: float, psnr: float, min_ssim: float | None, min_psnr: float | None,
                threshold: Any = None) -> list[str]:
    lines = []
    for metric, value, minimum, fmt in (("SSIM", ssim, min_ssim, ".4f"), ("PSNR", psnr, min_psnr, ".2f")):
        if minimum is None or value >= minimum:
            continue
        how = ""
        if threshold is not None:
            key = metric.lower()
            how = (f" (threshold = derived {getattr(threshold, 'derived_' + key):{fmt}}"
                   f" - margin {getattr(threshold, 'margin_' + key):g}, {threshold.date} {threshold.commit})")
        unit = " dB" if metric == "PSNR" else ""
        lines.append(f"{metric} {value:{fmt}}{unit} < threshold {minimum:{fmt}}{unit}: short by {minimum - value:{fmt}}{how}")
    return lines


def assert_image_matches(image: np.ndarray, reference: np.ndarray, *, min_ssim: float, min_psnr: float | None = None,
                         mask: np.ndarray | None = None, data_range: float = 1.0, channel_axis: int = -1,
                         name: str = "image", floor_psnr: float | None = None, floor_ssim: float | None = None,
                         max_flip: float | None = None, folder: Path | None = None) -> tuple[float, float]:
    """Assert that ``image`` matches ``reference`` to at least ``min_ssim`` (and ``min_psnr``, and at most ``max_flip``).

    Parameters
    ----------
    image, reference : (H, W, C) float
        Same shape; compared as given (convert both to display values first
        for colour images, e.g. with :func:`rtcompare.color.to_display`).
    min_ssim : float
        Minimum mean masked SSIM (Wang et al.: Gaussian σ = 1.5, no sample covariance).
    min_psnr : float, dB, optional
    mask : (H, W) or (H, W, 1), optional
        Pixels that count (all by default).
    data_range : float
        Keyword-only, as in scikit-image: the span of possible values (1 for [0, 1] images).
    channel_axis : int
    name : str
        Names the failure folder.
    floor_psnr, floor_ssim : float, optional
        The reference's noise floor, quoted in the message.
    max_flip : float, optional
        Largest mean LDR-ꟻLIP over the mask (lower is better), for colour
        images of display values in [0, 1] (``data_range=1``, 3 channels;
        anything else raises :class:`rtcompare.metrics.MetricError`).

    Returns
    -------
    (ssim, psnr) : tuple of float
        (The ꟻLIP value, when checked, is in the failure message.)

    Raises
    ------
    RegressionFailure
        With the images written to ``failures_dir()/name``.
    """
    from . import metrics

    a = np.asarray(image, dtype=np.float32)
    b = np.asarray(reference, dtype=np.float32)
    if a.ndim == 2:
        a = a[:, :, None]
    if b.ndim == 2:
        b = b[:, :, None]
    if a.shape != b.shape:
        raise RegressionFailure(f"{name}: image shape {a.shape} differs from reference shape {b.shape}")
    m = np.ones(a.shape[:2], dtype=bool) if mask is None else _mask2d(mask)
    filled = np.where(m[:, :, None], a, b)  # outside the mask SSIM sees the reference itself
    ssim, smap = metrics.masked_ssim(filled, b, m, data_range=data_range, channel_axis=channel_axis, full=True)
    psnr = metrics.masked_psnr(a, b, m, data_range=data_range, channel_axis=channel_axis)
    flip = fmap = None
    if max_flip is not None:
        flip, fmap = metrics.masked_flip(filled, b, m, data_range=data_range, channel_axis=channel_axis, full=True)
    short = _shortfalls(ssim, psnr, min_ssim, min_psnr) + _flip_shortfall(flip, max_flip)
    if short:
        where = write_failure_images(name, a, b, m, ssim_map=smap, flip_map=fmap, folder=folder)
        raise RegressionFailure(
            f"{name}: " + "; ".join(short) + f"; {_floor_text(floor_psnr, floor_ssim)}; images in {where}")
    return ssim, psnr


def assert_effect(scene: Any, effect: str, technique: str, *, settings: Any = None,
                  thresholds: Mapping | None = None, store: Any = None, renderer: Any = None,
                  max_flip: float | None = None, folder: Path | None = None):
    """Render ``scene``, score (effect, technique) and assert its committed thresholds.

    Parameters
    ----------
    scene : Scene, built-in name or USD path
    effect, technique : str
        A row of :data:`rtcompare.effects.EFFECTS`.
    settings : RenderSettings, optional
        The profile the technique is applied on (the defaults).
    thresholds : dict, optional
        As from :func:`rtcompare.thresholds.load` (``references/thresholds.toml``).
    store, renderer : optional
        A :class:`~rtcompare.reference.store.ReferenceStore` and an open
        :class:`~rtcompare.gl.Renderer` for this scene, to share between calls.
    max_flip : float, optional
        Largest mean LDR-ꟻLIP the score may have (display-space effects only:
        shading, direct, full); overrides the entry's ``max_flip`` when both are
        given. An entry without ``max_flip`` and no ``max_flip`` here: not checked.

    Returns
    -------
    rtcompare.scoring.Score

    Raises
    ------
    RegressionFailure
        No threshold for the key, or a score under it (images written).
    rtcompare.errors.ReferenceStoreError
        The reference is missing or stale (the message names the build command).
    """
    from . import scoring
    from . import thresholds as th

    from .effects import SPACE_DISPLAY, get_effect

    if max_flip is not None and get_effect(effect).space != SPACE_DISPLAY:
        raise ValueError(f"max_flip: effect {effect!r} is scored in linear space, which has no FLIP (display-space effects: shading, direct, full)")
    sc = scoring.score_scene(scene, effect, technique, settings, store=store, renderer=renderer, keep_maps=True)
    table = th.load() if thresholds is None else thresholds
    key = (sc.scene, sc.effect, sc.technique)
    t = table.get(key)
    if t is None:
        raise RegressionFailure(
            f"{sc.key}: no threshold in references/thresholds.toml (SSIM {sc.ssim:.4f}, PSNR {sc.psnr:.2f} dB); "
            f"add it with: rtcompare thresholds update --only {sc.key}")
    limit = max_flip if max_flip is not None else t.max_flip
    short = _shortfalls(sc.ssim, sc.psnr, t.min_ssim, t.min_psnr, threshold=t)
    short += _flip_shortfall(sc.flip, limit, threshold=t if max_flip is None else None)
    if short:
        mp = sc.maps
        where = write_failure_images(sc.key, mp.image, mp.reference, mp.mask, ssim_map=mp.ssim, flip_map=mp.flip, folder=folder)
        raise RegressionFailure(
            f"{sc.key}: " + "; ".join(short) + f"; {_floor_text(sc.floor_psnr, sc.floor_ssim)}; images in {where}")
    return sc


__all__ = ["RegressionFailure", "assert_image_matches", "assert_effect", "write_failure_images", "failures_dir"]
