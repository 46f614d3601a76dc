"""The real-time OpenGL renderer (moderngl through EGL).

``Renderer(scene)`` uploads a scene once and renders many settings;
``render_gl(scene, settings, width, height)`` is the one-shot form. Both return a
:class:`GLResult` (AOVs + per-pass GPU timings). See :mod:`rtcompare.gl.renderer`.
"""

from .renderer import AOV_NAMES, PASS_NAMES, GLResult, Renderer, render_gl

__all__ = ["AOV_NAMES", "PASS_NAMES", "GLResult", "Renderer", "render_gl"]
