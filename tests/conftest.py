"""Shared fixtures.

``shared_scenes``: the folder of real third-party scenes (``../shared/scenes``
next to the checkout, or ``$RTCOMPARE_SHARED_SCENES``); tests that need it skip,
saying why, when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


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
