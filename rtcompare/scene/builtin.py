"""Where scenes live: the built-in scenes and the shared third-party scenes.

The built-in scenes are authored by :mod:`rtcompare.scene.author` and committed
as ``references/scenes/<name>.usda`` (textures in ``references/scenes/textures/``).
Real third-party scenes (McUsd) are never copied into the repository; they are
found under ``../shared/scenes`` beside the checkout or under the folder named by
``$RTCOMPARE_SHARED_SCENES``.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import SceneError

#: Built-in scene names, in report order.
BUILTIN_SCENES: tuple[str, ...] = (
    "box_on_plane",
    "contact_shadows",
    "crevices",
    "relief",
    "material_grid",
    "distant_sun",
    "instanced_looks",
)

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENES_DIR = REPO_ROOT / "references" / "scenes"
TEXTURES_DIR = SCENES_DIR / "textures"
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")


def builtin_path(name: str) -> Path:
    """Path of the built-in scene ``name`` (``references/scenes/<name>.usda``)."""
    if name not in BUILTIN_SCENES:
        raise SceneError(f"{name}: not a built-in scene (built-ins: {', '.join(BUILTIN_SCENES)})")
    return SCENES_DIR / f"{name}.usda"


def resolve_scene_path(name_or_path: str | os.PathLike) -> Path:
    """A built-in scene name or a path to a USD file → the file's path.

    Raises
    ------
    SceneError
        Neither a built-in name nor an existing file.
    """
    text = os.fspath(name_or_path)
    if text in BUILTIN_SCENES:
        path = builtin_path(text)
        if not path.is_file():
            raise SceneError(f"{path}: built-in scene {text!r} is missing; run 'python -m rtcompare.scene.author'")
        return path
    path = Path(text).expanduser()
    if path.is_dir():
        raise SceneError(f"{path}: is a directory, not a USD file")
    if path.exists() and not path.is_file():
        raise SceneError(f"{path}: not a regular file (a device, a pipe or a socket), not a USD file")
    if not path.is_file():
        raise SceneError(f"{path}: no such file and not a built-in scene (built-ins: {', '.join(BUILTIN_SCENES)})")
    return path


def scene_name(name_or_path: str | os.PathLike) -> str:
    """``Scene.name`` for a loader argument: the built-in name, else the file's stem."""
    text = os.fspath(name_or_path)
    return text if text in BUILTIN_SCENES else Path(text).stem


def shared_scenes_dir() -> Path:
    """``$RTCOMPARE_SHARED_SCENES`` if set, else ``../shared/scenes`` beside the checkout."""
    env = os.environ.get("RTCOMPARE_SHARED_SCENES")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "scenes"


def shared_scene_paths() -> dict[str, Path]:
    """The real scenes found in :func:`shared_scenes_dir`, by name.

    A scene is a folder ``<name>/`` holding ``<name>.usd[a|c|z]``; an empty dict
    when the folder is absent.
    """
    root = shared_scenes_dir()
    found: dict[str, Path] = {}
    if not root.is_dir():
        return found
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        for suffix in USD_SUFFIXES:
            candidate = folder / f"{folder.name}{suffix}"
            if candidate.is_file():
                found[folder.name] = candidate
                break
    return found
