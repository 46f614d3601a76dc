"""Command-line options shared by several sub-commands, kept free of heavy imports.

``rtcompare --help`` builds every sub-command's parser: nothing here may import numpy,
pxr, moderngl or Mitsuba.
"""

from __future__ import annotations

from pathlib import Path

from .errors import SettingsError

#: ``--rig`` modes besides a layer's path (see :mod:`rtcompare.scene.rig`).
RIG_MODES = ("auto", "none")


def parse_rig(value: str) -> str:
    """``auto``, ``none`` or an existing USD file's path (argparse ``type=``).

    Raises
    ------
    SettingsError
        Neither a mode nor an existing file (the message names ``--rig``).
    """
    if value in RIG_MODES:
        return value
    p = Path(value)
    if p.suffix.lower() not in (".usd", ".usda", ".usdc", ".usdz"):
        raise SettingsError(f"--rig {value!r}: expected auto, none or a USD layer (.usd/.usda/.usdc/.usdz)")
    if not p.is_file():
        raise SettingsError(f"--rig {value}: no such file")
    return str(p)


def add_rig_argument(parser) -> None:
    """Add the ``--rig auto|none|PATH`` option to a sub-command's parser."""
    parser.add_argument(
        "--rig", default="auto", metavar="auto|none|PATH",
        help=("what to add to a stage that cannot be scored as it is: 'auto' (default) adds a key light when the "
              "stage has no light but a dome and a ground plane when nothing lies under the asset; 'none' adds "
              "nothing; PATH composes your own rig layer (lights, ground, camera) over the asset"),
    )
