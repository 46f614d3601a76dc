"""Display transform: the sRGB curve and exposure (pure maths)."""

import numpy as np
import pytest

from rtcompare.color import srgb_decode, srgb_encode, to_display


def test_srgb_curve_known_values_and_round_trip():
    # IEC 61966-2-1: 0.0031308 linear is the knee (12.92 x = 0.04045); 0.5 linear -> 0.735357
    assert srgb_encode(np.array([0.0, 0.0031308, 0.5, 1.0])) == pytest.approx([0.0, 0.04045, 0.735357, 1.0], abs=2e-6)
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(srgb_decode(srgb_encode(x)), x, atol=1e-12)


def test_to_display_matches_the_float64_curve_with_exposure_and_clipping():
    rng = np.random.default_rng(0)
    lin = rng.random((64, 64, 3)).astype(np.float32) * 3.0
    out = to_display(lin, exposure=-1.0)
    assert out.dtype == np.float32 and out.shape == lin.shape
    np.testing.assert_allclose(out, srgb_encode(lin.astype(np.float64) * 0.5), atol=1e-6)
    assert to_display(np.array([[[5.0, -1.0, 0.0]]]))[0, 0].tolist() == [1.0, 0.0, 0.0]
    np.testing.assert_allclose(to_display(lin, transfer="gamma", gamma=2.2),
                               np.clip(lin, 0, 1) ** (1 / 2.2), atol=1e-6)
    with pytest.raises(ValueError, match="transfer"):
        to_display(lin, transfer="log")


@pytest.mark.parametrize("transfer", ["srgb", "gamma"])
def test_to_display_in_bands_on_threads_is_the_one_thread_result(monkeypatch, transfer):
    # A large image is encoded in bands on several threads; every operation is
    # element-wise, so the result is bit for bit the one-thread result, for a
    # strided view (the GL readback's flipped RGB of RGBA) and bands of unequal rows.
    import rtcompare.color as color

    rng = np.random.default_rng(3)
    rgba = (rng.random((301, 77, 4), dtype=np.float32) * 1.6 - 0.1)[::-1]
    rgba[0, 0, 0] = np.float32(color.SRGB_LINEAR_THRESHOLD)  # the curve's seam, in the first band
    view = rgba[:, :, 0:3]
    monkeypatch.setattr(color, "_workers", lambda: 4)
    monkeypatch.setattr(color, "PARALLEL_MIN_ELEMENTS", 1 << 40)
    one = to_display(view, exposure=0.7, transfer=transfer)
    monkeypatch.setattr(color, "PARALLEL_MIN_ELEMENTS", 1000)
    started = []
    import concurrent.futures

    real = concurrent.futures.ThreadPoolExecutor.submit

    def submit(self, fn, *args, **kwargs):
        started.append(fn)
        return real(self, fn, *args, **kwargs)

    monkeypatch.setattr(concurrent.futures.ThreadPoolExecutor, "submit", submit)
    banded = to_display(view, exposure=0.7, transfer=transfer)
    assert len(started) == 3  # four bands: three on the pool, one on the caller's thread
    assert banded.dtype == np.float32 and banded.shape == view.shape and banded.flags.c_contiguous
    np.testing.assert_array_equal(banded, one)
