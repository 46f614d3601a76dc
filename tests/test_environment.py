"""Environment detection as pure functions: which GL renderer the thresholds hold for, and finding libLLVM.

The end-to-end failures (no libEGL, no Mesa driver, GL too old, a bad or missing
libLLVM) run through the command line in the bad-input corpus
(``tests/bad_input``, the ``env_*`` cases).
"""

from __future__ import annotations

import inspect
import shutil
from pathlib import Path

import pytest

from rtcompare.errors import MitsubaSetupError
from rtcompare.gl.context import context_info, is_software
from rtcompare.reference import backend
from rtcompare.thresholds import ANY_GL_ENV, renderer_skip_reason

LLVM_DIR = Path("/usr/lib/x86_64-linux-gnu")


@pytest.mark.parametrize("renderer", [
    "NVIDIA H100/PCIe/SSE2",
    "NVIDIA GeForce RTX 4090/PCIe/SSE2",
    "AMD Radeon RX 7900 XTX (radeonsi, navi31, LLVM 15.0.7, DRM 3.54, 6.5.0)",
    "Mesa Intel(R) UHD Graphics 630 (CFL GT2)",
    "softpipe",
    "",
])
def test_thresholds_skip_on_other_renderers_with_the_reason(renderer):
    reason = renderer_skip_reason(renderer, environ={})
    assert reason is not None
    assert repr(renderer) in reason and "llvmpipe" in reason and "software rasterizer" in reason
    assert f"{ANY_GL_ENV}=1" in reason


@pytest.mark.parametrize("renderer", [
    "llvmpipe (LLVM 15.0.6, 256 bits)",
    "llvmpipe (LLVM 19.1.7, 128 bits)",
    "LLVMPIPE (LLVM 12.0.0, 256 bits)",
])
def test_thresholds_run_on_llvmpipe(renderer):
    assert renderer_skip_reason(renderer, environ={}) is None


@pytest.mark.parametrize("value, skips", [("1", False), ("yes", False), ("0", True), ("", True)])
def test_any_gl_override(value, skips):
    reason = renderer_skip_reason("NVIDIA H100/PCIe/SSE2", environ={ANY_GL_ENV: value})
    assert (reason is not None) == skips


def test_threshold_tests_request_the_pinned_renderer():
    """test_threshold takes the fixture that skips off llvmpipe, before any scene is rendered."""
    import test_regression

    params = list(inspect.signature(test_regression.test_threshold).parameters)
    assert params[0] == "thresholds_renderer", params


def test_context_info_and_software_detection():
    class FakeCtx:
        info = {"GL_VENDOR": "Mesa", "GL_RENDERER": "llvmpipe (LLVM 15.0.6, 256 bits)", "GL_VERSION": "4.5 (Core Profile) Mesa 22.3.6"}

    info = context_info(FakeCtx())
    assert info == {"vendor": "Mesa", "renderer": "llvmpipe (LLVM 15.0.6, 256 bits)", "version": "4.5 (Core Profile) Mesa 22.3.6"}
    assert is_software(info["renderer"]) and not is_software("NVIDIA H100/PCIe/SSE2")


# ------------------------------------------------------------------ libLLVM


def test_search_dirs_override():
    assert backend.search_dirs({}) == backend.LIB_DIRS
    assert backend.search_dirs({"RTCOMPARE_LLVM_DIRS": "/a:/b"}) == ("/a", "/b")
    assert backend.search_dirs({"RTCOMPARE_LLVM_DIRS": ""}) == ()


def test_find_libllvm_picks_the_newest_new_enough_by_name(tmp_path):
    for name in ("libLLVM-14.so.1", "libLLVM-15.so", "libLLVM-17.so.1", "libLLVM.so.19.1", "libLLVMfoo.so"):
        (tmp_path / name).write_bytes(b"")
    assert backend.find_libllvm([tmp_path]) == tmp_path / "libLLVM.so.19.1"
    (tmp_path / "libLLVM.so.19.1").unlink()
    (tmp_path / "libLLVM-17.so.1").unlink()
    assert backend.find_libllvm([tmp_path]) is None


def test_configure_llvm_without_a_library_sets_nothing(tmp_path):
    env = {"RTCOMPARE_LLVM_DIRS": str(tmp_path)}
    assert backend.configure_llvm(env) is None
    assert "DRJIT_LIBLLVM_PATH" not in env


def test_a_file_named_like_llvm_is_opened_and_refused(tmp_path):
    import _ctypes

    fake = tmp_path / "libLLVM-19.so.1"
    shutil.copyfile(_ctypes.__file__, fake)  # a real shared library, not LLVM
    with pytest.raises(MitsubaSetupError, match=r"DRJIT_LIBLLVM_PATH=.*libLLVM-19.so.1: not libLLVM.*libllvm19"):
        backend.configure_llvm({"DRJIT_LIBLLVM_PATH": str(fake)})
    (tmp_path / "junk").mkdir()
    junk = tmp_path / "junk" / "libLLVM-19.so"
    junk.write_bytes(b"not an ELF file")
    with pytest.raises(MitsubaSetupError, match="cannot be loaded as a shared library"):
        backend.configure_llvm({"RTCOMPARE_LLVM_DIRS": str(junk.parent)})


@pytest.mark.skipif(not (LLVM_DIR / "libLLVM-15.so.1").is_file(), reason="libLLVM-15 is not installed here")
def test_llvm_15_renamed_is_found_out_by_its_symbols(tmp_path):
    """LLVM 15 under a new-looking name: it has no LLVMGetVersion (LLVM >= 16), so it is refused, unrun."""
    renamed = tmp_path / "libLLVM.so.99"
    renamed.symlink_to(LLVM_DIR / "libLLVM-15.so.1")
    with pytest.raises(MitsubaSetupError, match="older than 16"):
        backend.probe_libllvm(renamed)


@pytest.mark.skipif(not (LLVM_DIR / "libLLVM.so.19.1").is_file(), reason="libLLVM 19 is not installed here")
def test_llvm_19_reports_its_version():
    assert backend.probe_libllvm(LLVM_DIR / "libLLVM.so.19.1") == 19
