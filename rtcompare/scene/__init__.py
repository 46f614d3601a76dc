"""Scene model (frozen dataclasses), USD loader and built-in scenes."""

from .model import (
    Camera,
    DiskLight,
    DistantLight,
    DomeLight,
    Light,
    Material,
    Mesh,
    RectLight,
    Scene,
    SphereLight,
    Texture,
)

__all__ = [
    "Camera",
    "DiskLight",
    "DistantLight",
    "DomeLight",
    "Light",
    "Material",
    "Mesh",
    "RectLight",
    "Scene",
    "SphereLight",
    "Texture",
    "load_scene",
]


def load_scene(path_or_name, **kwargs):
    """Load a built-in scene by name or a USD file by path; see :func:`rtcompare.scene.usd.load_scene`."""
    from .usd import load_scene as _load

    return _load(path_or_name, **kwargs)
