"""rtcompare: score real-time OpenGL effects against Mitsuba 3 path-traced references.

Pipeline: USD file → :class:`~rtcompare.scene.Scene` → GL renderer and Mitsuba
reference → masked SSIM / PSNR per effect → report, regression tests, tuner.
"""

__version__ = "0.1.0"


def score(*args, **kwargs):
    """Render and score one (scene, effect, technique): see :func:`rtcompare.scoring.score`.

    ``rtcompare.score("box_on_plane", "shadows", "pcss")`` returns a
    :class:`~rtcompare.scoring.Score` (SSIM, PSNR, the reference's noise floor).
    """
    from .scoring import score as _score

    return _score(*args, **kwargs)
