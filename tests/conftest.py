"""Shared fixtures.

``shared_scenes``: the folder of real third-party scenes (``../shared/scenes``
next to the checkout, or ``$RTCOMPARE_SHARED_SCENES``); tests that need it skip,
saying why, when it is absent.

``gl_renderer``: the GL_RENDERER string of the context this machine gives (skips
without one). ``thresholds_renderer``: skips unless that renderer is the one the
regression thresholds were derived on, Mesa llvmpipe, or ``$RTCOMPARE_ANY_GL=1``
(see :func:`rtcompare.thresholds.renderer_skip_reason`).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def pytest_addoption(parser):
    parser.addoption("--profile", default=None, metavar="TOML",
                     help="rtcompare settings profile the regression tests render with (e.g. a 'rtcompare tune' result; default: the defaults)")


@pytest.fixture(scope="session")
def profile(request):
    """The ``--profile`` settings (``RenderSettings()`` without it)."""
    from rtcompare.settings import RenderSettings

    path = request.config.getoption("--profile")
    return RenderSettings.load(path) if path else RenderSettings()


def shared_scenes_dir() -> Path:
    env = os.environ.get("RTCOMPARE_SHARED_SCENES")
    return Path(env) if env else REPO.parent / "shared" / "scenes"


@pytest.fixture(scope="session")
def shared_scenes() -> Path:
    path = shared_scenes_dir()
    if not path.is_dir():
        pytest.skip(f"third-party scenes not found at {path} (set RTCOMPARE_SHARED_SCENES or check out ../shared)")
    return path


@pytest.fixture(scope="session")
def mcusd_path(shared_scenes) -> Path:
    path = shared_scenes / "McUsd" / "McUsd.usda"
    if not path.is_file():
        pytest.skip(f"McUsd not found at {path}")
    return path


@pytest.fixture(scope="session")
def gl_renderer() -> str:
    from rtcompare.errors import GLContextError
    from rtcompare.gl.context import gl_info

    try:
        return gl_info()["renderer"]
    except GLContextError as exc:
        pytest.skip(str(exc))


@pytest.fixture
def thresholds_renderer(gl_renderer) -> str:
    from rtcompare.thresholds import renderer_skip_reason

    reason = renderer_skip_reason(gl_renderer)
    if reason:
        pytest.skip(reason)
    return gl_renderer
