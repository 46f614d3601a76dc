"""Masked SSIM / PSNR against values known in closed form or published elsewhere."""

import math

import numpy as np
import pytest

from rtcompare import metrics
from rtcompare.errors import RtcompareError

C1 = (0.01 * 1.0) ** 2  # Wang et al. (2004): C1 = (K1·L)², K1 = 0.01, L = data_range


def _rng(seed=0):
    return np.random.default_rng(seed)


def test_identical_images_score_one_and_inf():
    img = _rng().random((32, 40, 3)).astype(np.float32)
    s, smap = metrics.masked_ssim(img, img.copy(), None, data_range=1.0, channel_axis=-1, full=True)
    assert s == 1.0
    assert smap.shape == (32, 40)
    assert np.all(smap == 1.0)
    assert metrics.masked_psnr(img, img.copy(), None, data_range=1.0, channel_axis=-1) == math.inf


@pytest.mark.parametrize("c", [0.5, 0.1, 0.01, 1 / 255])
def test_constant_offset_psnr_closed_form(c):
    # MSE of a constant offset c is c², so PSNR = 20·log10(data_range / c).
    img = np.full((16, 16, 3), 0.25)
    assert metrics.masked_psnr(img + c, img, None, data_range=1.0, channel_axis=-1) == pytest.approx(20 * math.log10(1.0 / c), abs=1e-9)
    assert metrics.masked_psnr((img + c) * 255, img * 255, None, data_range=255.0, channel_axis=-1) == pytest.approx(20 * math.log10(1.0 / c), abs=1e-9)


def test_psnr_counts_only_mask_pixels():
    ref = np.zeros((20, 20, 1))
    img = ref + 0.1
    mask = np.zeros((20, 20), dtype=bool)
    mask[5:15, 5:15] = True
    img[~mask] = 0.9  # large errors outside the mask must not count
    assert metrics.masked_psnr(img, ref, mask, data_range=1.0, channel_axis=None) == pytest.approx(20.0, abs=1e-9)
    # (H, W, 1) masks and 0/1 float masks are accepted too
    assert metrics.masked_psnr(img, ref, mask[:, :, None].astype(np.float32), data_range=1.0, channel_axis=None) == pytest.approx(20.0, abs=1e-9)


@pytest.mark.parametrize("mu_a, mu_b", [(0.5, 0.25), (0.9, 0.1), (0.0, 0.3)])
def test_ssim_of_constant_images_is_the_luminance_term(mu_a, mu_b):
    # Constant images have σ = 0, so Wang et al.'s eq. (13) reduces to
    # (2·μa·μb + C1) / (μa² + μb² + C1) at every pixel.
    a = np.full((24, 24), mu_a)
    b = np.full((24, 24), mu_b)
    expected = (2 * mu_a * mu_b + C1) / (mu_a**2 + mu_b**2 + C1)
    s, smap = metrics.masked_ssim(a, b, None, data_range=1.0, channel_axis=None, full=True)
    assert s == pytest.approx(expected, rel=1e-9)
    assert np.allclose(smap, expected, rtol=1e-9)


def test_colour_ssim_is_mean_of_channels():
    a = np.stack([np.full((16, 16), 0.5), np.full((16, 16), 0.9), np.full((16, 16), 0.2)], axis=2)
    b = np.stack([np.full((16, 16), 0.25), np.full((16, 16), 0.9), np.full((16, 16), 0.4)], axis=2)
    per = [(2 * x * y + C1) / (x * x + y * y + C1) for x, y in [(0.5, 0.25), (0.9, 0.9), (0.2, 0.4)]]
    assert metrics.masked_ssim(a, b, None, data_range=1.0, channel_axis=-1) == pytest.approx(np.mean(per), rel=1e-9)


def test_ssim_matches_published_ipol_value_for_camera():
    # scikit-image's own test (skimage/metrics/tests/test_structural_similarity.py,
    # test_gaussian_structural_similarity_vs_IPOL) pins mean SSIM 0.357959091663361
    # for data.camera() against camera + N(0, 20²) noise (np.random.seed(5)), computed by
    # the independent C implementation of the IPOL article "imdiff"
    # (https://www.ipol.im/pub/art/2011/g_lmii/), value posted in scikit-image PR #4913.
    # scikit-image averages the map without a 5-pixel border (half the 11×11 window):
    # the same mask here.
    from skimage import data

    np.random.seed(5)
    cam = data.camera()
    noisy = np.clip(cam + 20.0 * np.random.randn(*cam.shape), 0, 255).astype(cam.dtype)
    inner = np.zeros(cam.shape, dtype=bool)
    inner[5:-5, 5:-5] = True
    s = metrics.masked_ssim(cam / 255.0, noisy / 255.0, inner, data_range=1.0, channel_axis=None)
    assert s == pytest.approx(0.357959091663361, abs=1e-3)
    # data_range scales with the values: the same pair in 0..255 gives the same SSIM
    s255 = metrics.masked_ssim(cam.astype(np.float64), noisy.astype(np.float64), inner, data_range=255.0, channel_axis=None)
    assert s255 == pytest.approx(s, abs=1e-9)


def test_masked_ssim_averages_the_map_over_the_mask():
    rng = _rng(1)
    a = rng.random((40, 40))
    b = np.clip(a + 0.1 * rng.standard_normal((40, 40)), 0, 1)
    mask = np.zeros((40, 40), dtype=bool)
    mask[10:30, 5:25] = True
    s, smap = metrics.masked_ssim(a, b, mask, data_range=1.0, channel_axis=None, full=True)
    assert s == pytest.approx(smap[mask].mean())
    assert s != pytest.approx(smap.mean(), abs=1e-6)


def test_ssim_is_lower_for_more_noise():
    rng = _rng(2)
    a = rng.random((48, 48))
    scores = [metrics.masked_ssim(np.clip(a + s * rng.standard_normal(a.shape), 0, 1), a, None, data_range=1.0, channel_axis=None) for s in (0.01, 0.05, 0.2)]
    assert scores[0] > scores[1] > scores[2]


def test_abs_error_map():
    a = np.zeros((12, 12, 3))
    b = np.zeros((12, 12, 3))
    b[..., 0] = 0.3
    b[..., 2] = -0.3
    err = metrics.abs_error_map(a, b, channel_axis=-1)
    assert err.shape == (12, 12)
    assert np.allclose(err, 0.2)


def test_empty_mask_is_a_clear_error():
    a = np.zeros((16, 16))
    with pytest.raises(metrics.MetricError, match="empty mask"):
        metrics.masked_psnr(a, a, np.zeros((16, 16), dtype=bool), data_range=1.0, channel_axis=None)
    with pytest.raises(RtcompareError, match="empty mask"):
        metrics.masked_ssim(a, a, np.zeros((16, 16)), data_range=1.0, channel_axis=None)


def test_shape_errors():
    with pytest.raises(metrics.MetricError, match="differ in shape"):
        metrics.masked_psnr(np.zeros((16, 16, 3)), np.zeros((16, 17, 3)), None, data_range=1.0, channel_axis=-1)
    with pytest.raises(metrics.MetricError, match="mask"):
        metrics.masked_psnr(np.zeros((16, 16)), np.zeros((16, 16)), np.ones((8, 8)), data_range=1.0, channel_axis=None)
    with pytest.raises(metrics.MetricError, match="channel_axis=None"):
        metrics.masked_ssim(np.zeros((16, 16, 3)), np.zeros((16, 16, 3)), None, data_range=1.0, channel_axis=None)
    with pytest.raises(metrics.MetricError, match="11"):
        metrics.masked_ssim(np.zeros((8, 8)), np.zeros((8, 8)), None, data_range=1.0, channel_axis=None)


def test_data_range_and_channel_axis_are_keyword_only():
    a = np.zeros((16, 16))
    with pytest.raises(TypeError):
        metrics.masked_ssim(a, a, None, 1.0, None)  # type: ignore[misc]
    with pytest.raises(TypeError):
        metrics.masked_psnr(a, a, None, 1.0, None)  # type: ignore[misc]
    with pytest.raises(TypeError):
        metrics.masked_ssim(a, a, None)  # type: ignore[call-arg]


# ------------------------------------------------------------------ SSIM ceiling (issue 13)


def _truth(h=96, w=96):
    yy, xx = np.mgrid[0:h, 0:w] / h
    return (0.3 + 0.4 * xx + 0.2 * np.sin(12 * yy) + 0.2 * (xx > 0.6))[..., None], xx[..., None]


def test_ssim_ceiling_of_an_exact_reference_is_one():
    z, _ = _truth()
    assert metrics.ssim_ceiling(z, np.zeros_like(z), data_range=1.0, channel_axis=None) == pytest.approx(1.0, abs=1e-12)


def test_ssim_ceiling_of_a_flat_field_is_the_closed_form():
    """σ_z = 0: C2 / (C2 + σ²(1 − Σw²)) times the luminance term (2μ² + C1) / (2μ² + σ²Σw² + C1)."""
    s, mu = 0.01, 0.5
    y = np.full((40, 40, 1), mu)
    v = np.full_like(y, s * s)
    w2 = float((metrics._gaussian_window() ** 2).sum())
    c1, c2 = (metrics.SSIM_K1) ** 2, (metrics.SSIM_K2) ** 2
    mu_z2 = mu * mu - s * s * w2
    want = (2 * mu_z2 + c1) / (2 * mu_z2 + s * s * w2 + c1) * c2 / (c2 + s * s * (1 - w2))
    assert metrics.ssim_ceiling(y, v, data_range=1.0, channel_axis=None) == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("sigma", [0.002, 0.005, 0.01])
def test_ssim_ceiling_matches_the_ssim_of_the_truth_against_noisy_references(sigma):
    """Known truth z, Gaussian noise of known (spatially varying) variance: the ceiling
    estimated from one noisy reference equals the mean SSIM(z, z + n) over many draws."""
    rng = np.random.default_rng(7)
    z, xx = _truth()
    v = sigma**2 * (0.5 + xx)
    draws = [metrics.masked_ssim(z, z + rng.normal(size=z.shape) * np.sqrt(v), None, data_range=1.0, channel_axis=None) for _ in range(12)]
    y = z + rng.normal(size=z.shape) * np.sqrt(v)
    ceiling = metrics.ssim_ceiling(y, v, data_range=1.0, channel_axis=None)
    assert ceiling == pytest.approx(np.mean(draws), abs=max(4 * np.std(draws), 2e-4))
    assert ceiling < 1.0


def test_ssim_ceiling_colour_and_mask():
    rng = np.random.default_rng(1)
    z, xx = _truth(64, 64)
    z3 = np.concatenate([z, 0.8 * z, 0.5 * z], axis=2)
    v = np.full_like(z3, 0.01**2)
    v[:, :32] = 0.0  # exact left half
    mask = np.zeros((64, 64), bool)
    mask[:, :20] = True
    assert metrics.ssim_ceiling(z3, v, mask, data_range=1.0, channel_axis=-1) == pytest.approx(1.0, abs=1e-9)
    mask[:] = False
    mask[:, 44:] = True
    assert metrics.ssim_ceiling(z3, v, mask, data_range=1.0, channel_axis=-1) < 0.99
    with pytest.raises(metrics.MetricError):
        metrics.ssim_ceiling(z3, v[:, :, :1], data_range=1.0, channel_axis=-1)
    with pytest.raises(metrics.MetricError):
        metrics.ssim_ceiling(z3, v, data_range=1.0, channel_axis=None)
    del rng


def test_within_noise_and_ties():
    from rtcompare.report.pipeline import mark_ties

    assert metrics.within_noise(0.960, 0.958, 0.997)  # 0.002 < 0.003
    assert not metrics.within_noise(0.960, 0.950, 0.997)
    assert not metrics.within_noise(0.960, 0.959, None)
    assert mark_ties([0.95, 0.96, 0.958, 0.80], 0.997) == [False, True, True, False]
    assert mark_ties([0.95, 0.96, 0.94], 0.997) == [False, False, False]  # a clear win
    assert mark_ties([0.96], 0.5) == [False]
    assert mark_ties([0.96, float("nan"), 0.9599], 0.999) == [True, False, True]


def test_one_image_scored_twice_is_not_a_tie():
    """``default`` is the same render as ``pcss``: equal scores of one image are no rivals."""
    from rtcompare.report.pipeline import mark_ties

    assert mark_ties([0.96, 0.90, 0.96], 0.997, ["a", "b", "a"]) == [False, False, False]
    assert mark_ties([0.96, 0.959, 0.96], 0.997, ["a", "b", "a"]) == [True, True, True]
