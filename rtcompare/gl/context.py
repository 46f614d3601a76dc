"""The headless OpenGL context (moderngl through EGL).

On a machine without a GPU this is Mesa's llvmpipe; on an NVIDIA machine it is
the GPU's EGL driver. Both give a core profile ≥ 4.0, which is what the shaders
need: most are ``#version 330 core``; the lighting pass (the PCSS blocker search)
and GTAO use ``textureGather`` and declare ``#version 400 core``.

When no context can be made (no libEGL, no Mesa driver, GL older than 4.0) the
error is one :class:`~rtcompare.errors.GLContextError` naming the Debian packages
to install. Mesa's libEGL prints its own loader warnings to stderr on the way
("MESA-LOADER: failed to open swrast ..."); they would break the one-line error,
so ``EGL_LOG_LEVEL`` defaults to ``fatal`` here (set it to ``debug`` to see them).
The libraries come from glcontext, which honours ``GLCONTEXT_LINUX_LIBEGL`` and
``GLCONTEXT_LINUX_LIBGL`` (how the tests stage a machine without EGL).
"""

from __future__ import annotations

import os

from ..errors import GLContextError

#: Lowest OpenGL version the shaders are written for (moderngl's version_code).
REQUIRED_GL_VERSION = 400

_INSTALL_HINT = (
    "install Mesa's EGL and software rasterizer "
    "(Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or a GPU driver with EGL"
)


def create_context():
    """Create a standalone moderngl context through EGL.

    Returns
    -------
    moderngl.Context

    Raises
    ------
    GLContextError
        moderngl is missing, EGL cannot create a context, or the context is older
        than OpenGL 4.0; the message says what to install.
    """
    try:
        import moderngl
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise GLContextError(f"moderngl is not installed ({exc}); pip install moderngl") from None
    os.environ.setdefault("EGL_LOG_LEVEL", "fatal")
    try:
        ctx = moderngl.create_context(standalone=True, backend="egl", require=REQUIRED_GL_VERSION)
    except Exception as exc:  # moderngl/glcontext raise plain Exception subclasses
        raise GLContextError(f"cannot create an OpenGL {REQUIRED_GL_VERSION // 100}.{REQUIRED_GL_VERSION // 10 % 10} context through EGL ({exc}); {_INSTALL_HINT}") from None
    if ctx.version_code < REQUIRED_GL_VERSION:
        version = ctx.info.get("GL_VERSION", ctx.version_code)
        ctx.release()
        raise GLContextError(f"OpenGL {version} is older than {REQUIRED_GL_VERSION // 100}.{REQUIRED_GL_VERSION // 10 % 10}; {_INSTALL_HINT}")
    return ctx


def describe(ctx) -> str:
    """One line naming the renderer and version, e.g. ``llvmpipe (LLVM 15.0.6, 256 bits), 4.5 (Core Profile) Mesa 22.3.6``."""
    return f"{ctx.info.get('GL_RENDERER', '?')}, {ctx.info.get('GL_VERSION', '?')}"


def context_info(ctx) -> dict[str, str]:
    """``{"vendor", "renderer", "version"}`` of a moderngl context (GL_VENDOR, GL_RENDERER, GL_VERSION)."""
    info = ctx.info
    return {"vendor": str(info.get("GL_VENDOR", "")), "renderer": str(info.get("GL_RENDERER", "")),
            "version": str(info.get("GL_VERSION", ""))}


def gl_info() -> dict[str, str]:
    """Vendor, renderer and version strings of the context this machine gives (made and released here).

    Raises
    ------
    GLContextError
        As :func:`create_context`.
    """
    ctx = create_context()
    try:
        return context_info(ctx)
    finally:
        ctx.release()


def is_software(renderer: str) -> bool:
    """Whether a GL_RENDERER string names a CPU rasterizer (llvmpipe, softpipe, swrast)."""
    r = renderer.lower()
    return any(k in r for k in ("llvmpipe", "softpipe", "swrast"))
