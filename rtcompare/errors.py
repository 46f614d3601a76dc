"""User-facing errors.

Every error that bad input can cause (a missing file, a malformed prim, an
invalid option) is raised as a subclass of :class:`RtcompareError`. The command
line prints such an error as one line, ``rtcompare: error: <message>``, and exits
with status 2; any other exception is a bug and keeps its traceback.

Messages name the thing at fault first (a file, a prim path, a setting), so that
the one line is enough to find it.
"""

from __future__ import annotations


class RtcompareError(Exception):
    """Base class of the errors caused by bad input; the CLI exits with status 2."""


class SceneError(RtcompareError):
    """A scene file or one of its prims cannot be loaded."""


class SettingsError(RtcompareError):
    """A render setting or a settings profile (TOML) is invalid."""


class GLContextError(RtcompareError):
    """No OpenGL context can be created (EGL or the driver is missing)."""


class MitsubaSetupError(RtcompareError):
    """Mitsuba cannot run here (no usable LLVM or CUDA backend)."""


class ReferenceStoreError(RtcompareError):
    """A reference is missing, stale, corrupt or unreadable.

    Attributes
    ----------
    status : str
        ``"missing"``, ``"stale"``, ``"corrupt"`` or ``""`` (another store problem).
    path : str
        The file at fault ('' when none).
    command : str
        The command that rebuilds it ('' when none applies).
    """

    def __init__(self, message: str, *, status: str = "", path: str = "", command: str = "") -> None:
        super().__init__(message)
        self.status = status
        self.path = str(path)
        self.command = command


class ReferenceLockedError(ReferenceStoreError):
    """Another process is building the same scene's references."""


class ImageFileError(RtcompareError):
    """An image file cannot be read or written."""


class OutputError(RtcompareError):
    """An output file or folder cannot be written (a file in the way, no permission, a full disk)."""
