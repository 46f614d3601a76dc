"""rtcompare: score real-time OpenGL effects against Mitsuba 3 path-traced references.

Pipeline: USD file → :class:`~rtcompare.scene.Scene` → GL renderer and Mitsuba
reference → masked SSIM / PSNR per effect → report, regression tests, tuner.
"""

__version__ = "0.1.0"
