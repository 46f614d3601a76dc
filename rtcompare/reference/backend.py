"""Choosing and initialising Mitsuba's variant without ever letting LLVM abort the process.

Dr.Jit's LLVM backend needs libLLVM >= 16. With Debian 12's default LLVM 14/15 it
loads, then aborts the whole process the first time it compiles a kernel
("Cannot select fminimum"), which no ``try`` can catch. So before Mitsuba is
imported we look for a libLLVM >= 16 ourselves and point ``DRJIT_LIBLLVM_PATH``
at it; when there is none (and no CUDA GPU) we raise a
:class:`~rtcompare.errors.MitsubaSetupError` saying what to install.

A library is trusted only after it has been opened (``ctypes``, which runs no LLVM
code) and asked for its version: ``LLVMGetVersion`` exists from LLVM 16 on, so a
library without it is too old, and one without ``LLVMContextCreate`` is not LLVM at
all (a stray file named ``libLLVM-19.so``). The file name's version is only used to
skip libraries known to be too old without opening them.

Variant: ``cuda_ad_rgb`` when a CUDA device is usable, else ``llvm_ad_rgb``;
``$RTCOMPARE_MITSUBA_VARIANT`` overrides the choice. ``$RTCOMPARE_LLVM_DIRS``
(``:``-separated folders) replaces the folders searched for libLLVM, which is how the
tests stage a machine without LLVM >= 16.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..errors import MitsubaSetupError

MIN_LLVM = 16
LIB_DIRS = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
)
_INSTALL_HINT = "install Debian's libllvm19 (apt-get install libllvm19) or set DRJIT_LIBLLVM_PATH to a libLLVM >= 16"


def search_dirs(environ=None) -> tuple[str, ...]:
    """Folders searched for libLLVM: ``$RTCOMPARE_LLVM_DIRS`` when set, else :data:`LIB_DIRS`."""
    environ = os.environ if environ is None else environ
    env = environ.get("RTCOMPARE_LLVM_DIRS")
    return tuple(d for d in env.split(os.pathsep) if d) if env is not None else LIB_DIRS


def probe_libllvm(path: str | os.PathLike) -> int:
    """Open ``path`` without running LLVM code and return its major version.

    Raises
    ------
    MitsubaSetupError
        The file cannot be loaded as a shared library, is not libLLVM, or is older than 16.
    """
    import ctypes

    try:
        lib = ctypes.CDLL(str(path), mode=ctypes.RTLD_LOCAL)
    except OSError as exc:
        raise MitsubaSetupError(f"{path}: cannot be loaded as a shared library ({exc}); {_INSTALL_HINT}") from None
    if not hasattr(lib, "LLVMContextCreate"):
        raise MitsubaSetupError(f"{path}: not libLLVM (it has no LLVMContextCreate); {_INSTALL_HINT}")
    if not hasattr(lib, "LLVMGetVersion"):  # added in LLVM 16
        raise MitsubaSetupError(f"{path}: LLVM older than {MIN_LLVM} (no LLVMGetVersion), which makes Dr.Jit abort; {_INSTALL_HINT}")
    major, minor, patch = ctypes.c_uint(), ctypes.c_uint(), ctypes.c_uint()
    lib.LLVMGetVersion(ctypes.byref(major), ctypes.byref(minor), ctypes.byref(patch))
    if major.value < MIN_LLVM:
        raise MitsubaSetupError(f"{path}: LLVM {major.value} makes Dr.Jit abort; {_INSTALL_HINT}")
    return int(major.value)
_VERSION_RE = re.compile(r"^libLLVM(?:-|\.so\.)(\d+)")

_state: dict[str, str] = {}


def llvm_version(path: str | os.PathLike) -> int | None:
    """Major version encoded in a libLLVM file name (``libLLVM-15.so.1`` → 15, ``libLLVM.so.19.1`` → 19)."""
    m = _VERSION_RE.match(Path(path).name)
    return int(m.group(1)) if m else None


def find_libllvm(dirs=None, minimum: int = MIN_LLVM) -> Path | None:
    """The newest libLLVM shared library with major version >= ``minimum`` in ``dirs``, or None.

    ``dirs`` defaults to :func:`search_dirs`. Versions are read from the file names.
    """
    best: tuple[int, Path] | None = None
    for d in search_dirs() if dirs is None else dirs:
        d = Path(d)
        if not d.is_dir():
            continue
        for f in d.glob("libLLVM*.so*"):
            v = llvm_version(f)
            if v is not None and v >= minimum and f.is_file() and (best is None or v > best[0]):
                best = (v, f)
    return None if best is None else best[1]


def configure_llvm(environ=None, dirs=None, probe=None) -> Path | None:
    """Make sure Dr.Jit will load a libLLVM >= 16; return its path (None if there is none).

    An explicit ``DRJIT_LIBLLVM_PATH`` is respected when it names a new enough
    library and rejected (MitsubaSetupError) when it names an older one, a missing
    file or one that :func:`probe_libllvm` refuses; so is a library found in
    ``dirs`` (default :func:`search_dirs`). ``probe`` replaces :func:`probe_libllvm`
    (tests of the search that use empty stand-in files).
    """
    probe = probe_libllvm if probe is None else probe
    environ = os.environ if environ is None else environ
    explicit = environ.get("DRJIT_LIBLLVM_PATH")
    if explicit:
        v = llvm_version(explicit)
        if v is not None and v < MIN_LLVM:
            raise MitsubaSetupError(f"DRJIT_LIBLLVM_PATH={explicit}: LLVM {v} makes Dr.Jit abort; {_INSTALL_HINT}")
        if not Path(explicit).is_file():
            raise MitsubaSetupError(f"DRJIT_LIBLLVM_PATH={explicit}: no such file; {_INSTALL_HINT}")
        try:
            probe(explicit)
        except MitsubaSetupError as exc:
            raise MitsubaSetupError(f"DRJIT_LIBLLVM_PATH={exc}") from None
        return Path(explicit)
    found = find_libllvm(search_dirs(environ) if dirs is None else dirs)
    if found is not None:
        probe(found)
        environ["DRJIT_LIBLLVM_PATH"] = str(found)
    return found


def init_mitsuba() -> str:
    """Import Mitsuba, select the variant and return its name (idempotent).

    Raises
    ------
    MitsubaSetupError
        No usable backend: no CUDA device and no libLLVM >= 16.
    """
    if "variant" in _state:
        return _state["variant"]
    llvm = configure_llvm()
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError as exc:
        raise MitsubaSetupError(f"cannot import Mitsuba ({exc}); run 'make setup'") from None
    wanted = os.environ.get("RTCOMPARE_MITSUBA_VARIANT")
    if wanted:
        variant = wanted
    elif dr.has_backend(dr.JitBackend.CUDA):
        variant = "cuda_ad_rgb"
    elif llvm is not None:
        variant = "llvm_ad_rgb"
    else:
        raise MitsubaSetupError(f"no libLLVM >= {MIN_LLVM} found in {', '.join(search_dirs())} and no CUDA GPU: {_INSTALL_HINT}")
    if variant.startswith("llvm") and llvm is None:
        raise MitsubaSetupError(f"variant {variant} needs libLLVM >= {MIN_LLVM}, none found in {', '.join(search_dirs())}: {_INSTALL_HINT}")
    if variant not in mi.variants():
        raise MitsubaSetupError(f"RTCOMPARE_MITSUBA_VARIANT={variant}: not a variant of this Mitsuba build ({', '.join(mi.variants())})")
    try:
        mi.set_variant(variant)
    except ImportError as exc:  # Dr.Jit could not start the backend (its message names what it looked for)
        hint = _INSTALL_HINT if variant.startswith("llvm") else "check the NVIDIA driver and CUDA runtime"
        raise MitsubaSetupError(f"Mitsuba variant {variant}: {' '.join(str(exc).split())}; {hint}") from None
    _state["variant"] = variant
    return variant


def mitsuba_version() -> str:
    import mitsuba as mi

    return str(mi.__version__)
