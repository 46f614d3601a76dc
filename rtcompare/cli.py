"""The ``rtcompare`` command line.

One argparse parser; each concept contributes its sub-commands from its own
``cli`` module (``register(subparsers)``), so this file only wires them up and
owns the error policy: an :class:`~rtcompare.errors.RtcompareError` (bad input)
is printed as one line and exits with status 2; ``--debug`` shows the traceback
instead; argparse's own errors (an unknown option, a bad value) are one line too,
still exit status 2. A command's ``--out`` folder is probed for writability before the
command runs, so a path under a file or on a read-only file system fails in a second,
not after the rendering. Command modules import heavy packages (Mitsuba, moderngl, pxr)
inside their handlers, so ``rtcompare --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .errors import RtcompareError

# Modules that define ``register(subparsers)``; the order is the order of --help.
COMMAND_MODULES = (
    "rtcompare.scene.cli",
    "rtcompare.gl.cli",
    "rtcompare.reference.cli",
    "rtcompare.score_cli",
    "rtcompare.report.cli",
    "rtcompare.thresholds_cli",
    "rtcompare.tune_cli",
)


class _Parser(argparse.ArgumentParser):
    """argparse with the one-line error policy: ``rtcompare: error: ...``, exit status 2.

    argparse's own form (the usage, then ``PROG: error: ...``) is two lines or more; the
    usage is one ``--help`` away, and the line says so. Sub-command parsers inherit this
    class (``add_subparsers`` uses the parent's class).
    """

    def error(self, message: str):
        text = " ".join(message.split())
        self.exit(2, f"rtcompare: error: {self.prog}: {text} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rtcompare",
        description=(
            "Score real-time OpenGL effects (Blinn-Phong shading, shadow maps, SSAO) "
            "against Mitsuba 3 path-traced references on USD scenes."
        ),
        epilog="Run 'rtcompare COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"rtcompare {__version__}")
    parser.add_argument("--debug", action="store_true", help="show a traceback for errors caused by bad input")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        out = getattr(args, "out", None)
        if out is not None:
            # An unwritable --out must fail now, not after minutes of rendering.
            from .fsutil import probe_output_dir

            probe_output_dir(out, "--out")
        result = args.func(args)
    except RtcompareError as exc:
        if args.debug:
            raise
        print(f"rtcompare: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rtcompare: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
