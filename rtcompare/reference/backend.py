"""Choosing and initialising Mitsuba's variant without ever letting LLVM abort the process.

Dr.Jit's LLVM backend needs libLLVM >= 16. With Debian 12's default LLVM 14/15 it
loads, then aborts the whole process the first time it compiles a kernel
("Cannot select fminimum"), which no ``try`` can catch. So before Mitsuba is
imported we look for a libLLVM >= 16 ourselves and point ``DRJIT_LIBLLVM_PATH``
at it; when there is none (and no CUDA GPU) we raise a
:class:`~rtcompare.errors.MitsubaSetupError` saying what to install.

Variant: ``cuda_ad_rgb`` when a CUDA device is usable, else ``llvm_ad_rgb``;
``$RTCOMPARE_MITSUBA_VARIANT`` overrides the choice.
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
_VERSION_RE = re.compile(r"^libLLVM(?:-|\.so\.)(\d+)")

_state: dict[str, str] = {}


def llvm_version(path: str | os.PathLike) -> int | None:
    """Major version encoded in a libLLVM file name (``libLLVM-15.so.1`` → 15, ``libLLVM.so.19.1`` → 19)."""
    m = _VERSION_RE.match(Path(path).name)
    return int(m.group(1)) if m else None


def find_libllvm(dirs=None, minimum: int = MIN_LLVM) -> Path | None:
    """The newest libLLVM shared library with major version >= ``minimum`` in ``dirs``, or None."""
    best: tuple[int, Path] | None = None
    for d in LIB_DIRS if dirs is None else dirs:
        d = Path(d)
        if not d.is_dir():
            continue
        for f in d.glob("libLLVM*.so*"):
            v = llvm_version(f)
            if v is not None and v >= minimum and f.is_file() and (best is None or v > best[0]):
                best = (v, f)
    return None if best is None else best[1]


def configure_llvm(environ=None, dirs=None) -> Path | None:
    """Make sure Dr.Jit will load a libLLVM >= 16; return its path (None if there is none).

    An explicit ``DRJIT_LIBLLVM_PATH`` is respected when it names a new enough
    library and rejected (MitsubaSetupError) when it names an older one.
    """
    environ = os.environ if environ is None else environ
    explicit = environ.get("DRJIT_LIBLLVM_PATH")
    if explicit:
        v = llvm_version(explicit)
        if v is not None and v < MIN_LLVM:
            raise MitsubaSetupError(f"DRJIT_LIBLLVM_PATH={explicit}: LLVM {v} makes Dr.Jit abort; {_INSTALL_HINT}")
        if not Path(explicit).is_file():
            raise MitsubaSetupError(f"DRJIT_LIBLLVM_PATH={explicit}: no such file; {_INSTALL_HINT}")
        return Path(explicit)
    found = find_libllvm(dirs)
    if found is not None:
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
        raise MitsubaSetupError(f"no libLLVM >= {MIN_LLVM} found in {', '.join(LIB_DIRS)} and no CUDA GPU: {_INSTALL_HINT}")
    if variant.startswith("llvm") and llvm is None:
        raise MitsubaSetupError(f"variant {variant} needs libLLVM >= {MIN_LLVM}: {_INSTALL_HINT}")
    if variant not in mi.variants():
        raise MitsubaSetupError(f"RTCOMPARE_MITSUBA_VARIANT={variant}: not a variant of this Mitsuba build ({', '.join(mi.variants())})")
    mi.set_variant(variant)
    _state["variant"] = variant
    return variant


def mitsuba_version() -> str:
    import mitsuba as mi

    return str(mi.__version__)
