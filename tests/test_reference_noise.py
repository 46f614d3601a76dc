"""Noise-floor maths and the libLLVM detection (pure Python, no Mitsuba)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.errors import MitsubaSetupError
from rtcompare.reference import backend
from rtcompare.reference.noise import (
    HALVES_GAIN_DB,
    convergence_rate,
    masked_psnr,
    masked_ssim,
    noise_floor,
    spp_for_target,
    variance_of_mean,
)
from rtcompare.reference.render import half_spp


def test_floor_predicts_the_error_of_the_mean_of_two_halves():
    rng = np.random.default_rng(1)
    truth = rng.uniform(0.2, 0.8, (128, 128, 1))
    sigma = 0.01
    h1 = truth + rng.normal(0, sigma, truth.shape)
    h2 = truth + rng.normal(0, sigma, truth.shape)
    floor, ssim = noise_floor(h1, h2, mask=None, data_range=1.0)
    actual = masked_psnr((h1 + h2) / 2, truth, data_range=1.0)
    assert abs(floor - actual) < 0.1
    assert abs(HALVES_GAIN_DB - 6.0206) < 1e-4
    assert 0.0 < ssim < 1.0


def test_variance_of_mean_is_unbiased():
    rng = np.random.default_rng(2)
    h1 = rng.normal(0, 0.1, (256, 256, 3))
    h2 = rng.normal(0, 0.1, (256, 256, 3))
    # Var((h1 + h2) / 2) = 0.01 / 2.
    assert variance_of_mean(h1, h2).mean() == pytest.approx(0.005, rel=0.02)


def test_psnr_and_ssim_respect_the_mask_and_identical_images():
    a = np.zeros((32, 32, 1))
    b = a.copy()
    b[:, :16] = 1.0
    mask = np.zeros((32, 32, 1))
    mask[:, 16:] = 1
    assert masked_psnr(a, b, mask=mask, data_range=1.0) == math.inf
    assert masked_psnr(a, b, data_range=1.0) == pytest.approx(10 * math.log10(2.0))
    assert masked_ssim(a, a, data_range=1.0) == pytest.approx(1.0)
    assert math.isnan(masked_psnr(a, b, mask=np.zeros_like(mask), data_range=1.0))


def test_spp_prediction():
    # 10 dB short at the Monte Carlo rate: 10× the samples, at least doubled, capped.
    assert spp_for_target(32, 35.0, 45.0, cap=10**6) == pytest.approx(320, abs=1)
    assert spp_for_target(32, 44.9, 45.0, cap=10**6) == 64
    assert spp_for_target(32, 20.0, 45.0, cap=1000) == 1000
    assert spp_for_target(100, 35.0, 45.0, cap=10**6, db_per_doubling=5.0) == 400
    hist = [{"spp": 32, "floor_psnr": 35.0}, {"spp": 128, "floor_psnr": 44.0}]
    assert convergence_rate(hist, default=3.0) == pytest.approx(4.5)
    assert convergence_rate(hist[:1], default=3.5) == 3.5
    assert convergence_rate([{"spp": 32, "floor_psnr": 35.0}, {"spp": 64, "floor_psnr": 50.0}], default=3.0) == 6.0


def test_half_spp_matches_what_the_samplers_accept():
    assert half_spp("multijitter", 16) == 16
    assert half_spp("multijitter", 17) == 20  # a 4×5 grid, as Mitsuba rounds it
    assert half_spp("multijitter", 125) == 132  # 11×12 (a square grid took 144)
    assert half_spp("stratified", 17) == 25  # 5×5
    assert half_spp("multijitter", 1) == 1
    assert half_spp("ldsampler", 100) == 256  # powers of four only (Mitsuba 3.9)
    assert half_spp("ldsampler", 1) == 4
    assert half_spp("independent", 37) == 37


# --------------------------------------------------------------------------- libLLVM


def _touch(d, *names):
    for n in names:
        (d / n).write_bytes(b"")


def test_llvm_version_from_file_names():
    assert backend.llvm_version("/usr/lib/libLLVM-15.so.1") == 15
    assert backend.llvm_version("libLLVM.so.19.1") == 19
    assert backend.llvm_version("libLLVM-19.so") == 19
    assert backend.llvm_version("libfoo.so") is None


def test_find_libllvm_picks_the_newest_version_16_or_later(tmp_path):
    _touch(tmp_path, "libLLVM-14.so.1", "libLLVM-15.so.1", "libLLVM.so.19.1", "libLLVM-17.so.1")
    assert backend.find_libllvm([tmp_path]) == tmp_path / "libLLVM.so.19.1"


def test_only_old_llvm_is_not_usable(tmp_path):
    _touch(tmp_path, "libLLVM-14.so.1", "libLLVM-15.so.1")
    assert backend.find_libllvm([tmp_path]) is None
    env = {}
    assert backend.configure_llvm(env, dirs=[tmp_path]) is None
    assert "DRJIT_LIBLLVM_PATH" not in env


def test_configure_sets_the_path_and_rejects_an_old_explicit_one(tmp_path):
    _touch(tmp_path, "libLLVM.so.19.1", "libLLVM-15.so.1")
    env = {}
    # Empty stand-ins: the search by name is tested here, opening a real library in test_environment.py.
    assert backend.configure_llvm(env, dirs=[tmp_path], probe=lambda path: 19) == tmp_path / "libLLVM.so.19.1"
    assert env["DRJIT_LIBLLVM_PATH"] == str(tmp_path / "libLLVM.so.19.1")
    with pytest.raises(MitsubaSetupError, match="libllvm19"):
        backend.configure_llvm({"DRJIT_LIBLLVM_PATH": str(tmp_path / "libLLVM-15.so.1")}, dirs=[tmp_path])
    with pytest.raises(MitsubaSetupError, match="no such file"):
        backend.configure_llvm({"DRJIT_LIBLLVM_PATH": str(tmp_path / "libLLVM-18.so")}, dirs=[tmp_path])
