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


#: Refinement steps applied to subdivision surfaces unless ``--subdiv-level`` says otherwise
#: (each step multiplies a mesh's faces by about four); the loader's default too.
DEFAULT_SUBDIV_LEVEL = 1
#: The largest level accepted (level 5 is ~1000× the cage's faces).
MAX_SUBDIV_LEVEL = 5


def parse_subdiv_level(value) -> int:
    """An int in [0, MAX_SUBDIV_LEVEL] from an int or its text (argparse ``type=``, the loader).

    Raises
    ------
    SettingsError
        Anything else (the message names ``--subdiv-level``).
    """
    if isinstance(value, bool) or not isinstance(value, (int, str)) and not hasattr(value, "__index__"):
        raise SettingsError(f"--subdiv-level {value!r}: expected an integer from 0 to {MAX_SUBDIV_LEVEL}")
    text = str(int(value) if not isinstance(value, str) else value).strip()
    if not text.isdigit() or not 0 <= int(text) <= MAX_SUBDIV_LEVEL:
        raise SettingsError(f"--subdiv-level {value!r}: expected an integer from 0 to {MAX_SUBDIV_LEVEL}")
    return int(text)


def _subdiv_level_type(text: str) -> int:
    # argparse turns ArgumentTypeError into its one-line "argument --subdiv-level: ..." error.
    import argparse

    try:
        return parse_subdiv_level(text)
    except SettingsError:
        raise argparse.ArgumentTypeError(f"expected an integer from 0 to {MAX_SUBDIV_LEVEL}, got {text!r}") from None


def add_subdiv_level_argument(parser) -> None:
    """Add ``--subdiv-level N`` (refinement steps of subdivision surfaces; 0 = the cage)."""
    parser.add_argument(
        "--subdiv-level", type=_subdiv_level_type, default=DEFAULT_SUBDIV_LEVEL, metavar="N",
        help=(f"refine subdivision surfaces (catmullClark, loop, bilinear) N times before rendering "
              f"(0 = draw the cage; default {DEFAULT_SUBDIV_LEVEL}, at most {MAX_SUBDIV_LEVEL})"),
    )
