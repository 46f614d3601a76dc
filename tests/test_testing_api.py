"""rtcompare.testing: the assertion helper users put in their own tests (no rendering)."""

import math

import numpy as np
import pytest

from rtcompare.testing import RegressionFailure, assert_image_matches


def _images():
    rng = np.random.default_rng(0)
    ref = rng.random((32, 32, 1)).astype(np.float32)
    return ref, np.clip(ref + 0.2, 0, 1)


def test_identical_images_pass_with_ssim_one_and_infinite_psnr(tmp_path):
    ref, _ = _images()
    ssim, psnr = assert_image_matches(ref, ref, min_ssim=0.999, min_psnr=60.0, folder=tmp_path)
    assert ssim == 1.0 and math.isinf(psnr)
    assert not any(tmp_path.iterdir())  # nothing written on success


def test_shortfall_raises_with_numbers_and_writes_the_images(tmp_path):
    ref, img = _images()
    with pytest.raises(RegressionFailure) as e:
        assert_image_matches(img, ref, min_ssim=0.99, min_psnr=40.0, name="my ao", folder=tmp_path,
                             floor_psnr=47.0)
    msg = str(e.value)
    assert msg.startswith("my ao: SSIM ") and "< threshold 0.9900" in msg and "PSNR" in msg
    assert "reference noise floor 47.0 dB" in msg and str(tmp_path / "my-ao") in msg
    written = {p.name for p in (tmp_path / "my-ao").iterdir()}
    assert {"image.png", "reference.png", "error.png", "ssim.png", "image.exr", "reference.exr"} <= written


def test_mask_limits_the_comparison(tmp_path):
    ref, img = _images()
    mixed = ref.copy()
    mixed[:, 16:] = img[:, 16:]
    mask = np.zeros((32, 32), bool)
    mask[:, :8] = True  # only pixels far from the altered half (SSIM window radius 5)
    ssim, psnr = assert_image_matches(mixed, ref, mask=mask, min_ssim=0.999, folder=tmp_path)
    assert ssim == pytest.approx(1.0) and math.isinf(psnr)
    with pytest.raises(RegressionFailure, match="shape"):
        assert_image_matches(ref[:16], ref, min_ssim=0.5, folder=tmp_path)
