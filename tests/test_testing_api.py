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


def _colour_images():
    rng = np.random.default_rng(3)
    ref = rng.random((32, 32, 3)).astype(np.float32)
    return ref, np.clip(ref + 0.15 * rng.standard_normal(ref.shape), 0, 1).astype(np.float32)


def test_max_flip_passes_and_fails_with_the_flip_map(tmp_path):
    from rtcompare import metrics

    ref, img = _colour_images()
    flip = metrics.masked_flip(img, ref, data_range=1.0, channel_axis=-1)
    assert_image_matches(img, ref, min_ssim=-1.0, max_flip=flip + 1e-3, folder=tmp_path)
    assert not any(tmp_path.iterdir())
    with pytest.raises(RegressionFailure) as e:
        assert_image_matches(img, ref, min_ssim=-1.0, max_flip=flip - 0.05, name="col", folder=tmp_path)
    msg = str(e.value)
    assert f"FLIP {flip:.4f} > threshold {flip - 0.05:.4f}: short by 0.0500" in msg
    assert "flip.png" in {p.name for p in (tmp_path / "col").iterdir()}


def test_max_flip_needs_colour_display_values(tmp_path):
    from rtcompare.metrics import MetricError

    ref, _ = _images()  # one channel: a linear scalar AOV
    with pytest.raises(MetricError, match="3-channel"):
        assert_image_matches(ref, ref, min_ssim=0.5, max_flip=0.1, folder=tmp_path)


def test_assert_effect_max_flip(tmp_path):
    import scoring_fakes as F
    from rtcompare import thresholds as th
    from rtcompare.testing import assert_effect

    scene, store = F.make_scene("alpha"), F.FakeStore((32, 32))
    with F.FakeRenderer(scene) as r:
        key = ("alpha", "direct", "hard")
        loose = th.Threshold(min_ssim=-1.0, min_psnr=-math.inf, derived_ssim=0.0, derived_psnr=0.0)
        sc = assert_effect(scene, "direct", "hard", thresholds={key: loose}, store=store, renderer=r, folder=tmp_path)
        assert 0.0 < sc.flip < 1.0
        with pytest.raises(RegressionFailure, match=r"FLIP .* short by"):
            assert_effect(scene, "direct", "hard", thresholds={key: loose}, store=store, renderer=r,
                          max_flip=sc.flip - 0.01, folder=tmp_path)
        # the entry's max_flip holds too, and names where it came from
        strict = th.Threshold(min_ssim=-1.0, min_psnr=-math.inf, derived_ssim=0.0, derived_psnr=0.0,
                              date="2026-12-15", commit="abc", max_flip=sc.flip - 0.01)
        with pytest.raises(RegressionFailure, match=r"max_flip from references/thresholds.toml, 2026-12-15 abc"):
            assert_effect(scene, "direct", "hard", thresholds={key: strict}, store=store, renderer=r, folder=tmp_path)
        assert "flip.png" in {p.name for p in (tmp_path / "alpha-direct-hard").iterdir()}
        with pytest.raises(ValueError, match="linear space"):
            assert_effect(scene, "ao", "ssao", thresholds={}, store=store, renderer=r, max_flip=0.1, folder=tmp_path)
