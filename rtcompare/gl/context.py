"""The headless OpenGL context (moderngl through EGL).

On a machine without a GPU this is Mesa's llvmpipe; on an NVIDIA machine it is
the GPU's EGL driver. Both give a core profile ≥ 3.3, which is all the shaders
need (``#version 330 core``).
"""

from __future__ import annotations

from ..errors import GLContextError

#: Lowest OpenGL version the shaders are written for (moderngl's version_code).
REQUIRED_GL_VERSION = 330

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
        than OpenGL 3.3; the message says what to install.
    """
    try:
        import moderngl
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise GLContextError(f"moderngl is not installed ({exc}); pip install moderngl") from None
    try:
        ctx = moderngl.create_context(standalone=True, backend="egl", require=REQUIRED_GL_VERSION)
    except Exception as exc:  # moderngl/glcontext raise plain Exception subclasses
        raise GLContextError(f"cannot create an OpenGL {REQUIRED_GL_VERSION // 100}.{REQUIRED_GL_VERSION // 10 % 10} context through EGL ({exc}); {_INSTALL_HINT}") from None
    if ctx.version_code < REQUIRED_GL_VERSION:
        version = ctx.info.get("GL_VERSION", ctx.version_code)
        ctx.release()
        raise GLContextError(f"OpenGL {version} is older than 3.3; {_INSTALL_HINT}")
    return ctx


def describe(ctx) -> str:
    """One line naming the renderer and version, e.g. ``llvmpipe (LLVM 15.0.6, 256 bits), 4.5 (Core Profile) Mesa 22.3.6``."""
    return f"{ctx.info.get('GL_RENDERER', '?')}, {ctx.info.get('GL_VERSION', '?')}"
