"""Atomic file writes: nothing already written is lost or left half-written.

Every file rtcompare writes (references, manifests, reports, AOVs) goes to a
temporary file in the same directory first and is renamed over the target only
once complete, so a crash or an error mid-write leaves the previous file intact.
A command that writes several files into one folder (``rtcompare render``) writes
them all into a staging folder first (:func:`output_dir`), so a full disk half-way
leaves the previous outputs as they were, not a mix of old and new files.

A write that fails because of the file system (a file where a folder should be,
no permission, a read-only or full disk) raises :class:`~rtcompare.errors.OutputError`
naming the path and what to do, which the command line prints as one line.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from .errors import OutputError

# Errors a write into a file just created can meet that come from the disk, not from the
# program: reported as OutputError. (Others, e.g. a missing *input* file read inside the
# block, keep their traceback.)
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO}


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _hint(exc: OSError, option: str | None = None) -> str:
    where = f"choose another {option}" if option else "write elsewhere"
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        return f"free some disk space or {where}"
    return where


def output_error(path: str | os.PathLike, exc: OSError, option: str | None = None) -> OutputError:
    """The one-line OutputError for an OSError met writing ``path``."""
    return OutputError(f"{path}: cannot write ({_reason(exc)}); {_hint(exc, option)}")


def _first_existing(path: Path) -> Path:
    cur = path
    while not os.path.lexists(cur) and cur.parent != cur:
        cur = cur.parent
    return cur


def _not_a_folder(path: Path, target: Path, option: str | None) -> OutputError:
    what = f"{option} {target}" if option else str(target)
    where = f"choose another {option}" if option else "write elsewhere"
    if path == target:
        return OutputError(f"{target}: not a folder (a file is in the way); {where}")
    return OutputError(f"{path}: not a folder, so {what} cannot be created in it; {where}")


def make_dirs(target: str | os.PathLike, option: str | None = None) -> list[Path]:
    """Create folder ``target`` and its missing parents; return the folders created (outermost first).

    Raises
    ------
    OutputError
        A file is in the way, or the folder cannot be created (permission, read-only
        file system, /proc...); the message names the path and ``option``.
    """
    target = Path(target)
    existing = _first_existing(target)
    if not existing.is_dir():
        raise _not_a_folder(existing, target, option)
    missing = []
    cur = target
    while cur != existing:
        missing.append(cur)
        cur = cur.parent
    created: list[Path] = []
    try:
        for d in reversed(missing):
            try:
                d.mkdir()
            except FileExistsError:
                if d.is_dir():  # made meanwhile by another process
                    continue
                raise
            created.append(d)
    except OSError as exc:
        remove_empty_dirs(created)
        if exc.errno == errno.ENOTDIR or (exc.errno == errno.EEXIST and not Path(exc.filename or d).is_dir()):
            raise _not_a_folder(Path(exc.filename or d), target, option) from None
        raise output_error(target, exc, option) from None
    return created


def remove_empty_dirs(created: list[Path]) -> None:
    """Remove the folders :func:`make_dirs` created, innermost first, as far as they are empty."""
    for d in reversed(created):
        try:
            d.rmdir()
        except OSError:
            break


def probe_output_dir(target: str | os.PathLike, option: str | None = None) -> None:
    """Check that files can be created in folder ``target`` (made if missing), leaving nothing behind.

    Used before a long computation, so that an unwritable ``--out`` fails at once and
    not after the work. A full disk is only found when the real files are written.
    """
    target = Path(target)
    created = make_dirs(target, option)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".rtcompare-probe-", dir=target)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise output_error(target, exc, option) from None
    finally:
        remove_empty_dirs(created)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    The temporary file keeps ``target``'s suffix (writers such as OpenEXR pick the
    format from it). On an exception the temporary file is removed and
    ``target`` is left as it was. File-system failures (the folder cannot be made,
    no permission, a full disk while the body writes) raise
    :class:`~rtcompare.errors.OutputError`.
    """
    target = Path(target)
    make_dirs(target.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix if suffix is not None else target.suffix, dir=target.parent)
    except OSError as exc:
        raise output_error(target, exc) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        try:
            yield tmp_path
        except OSError as exc:
            if exc.errno in _WRITE_ERRNOS and exc.filename in (None, str(tmp_path)):
                raise output_error(target, exc) from None
            raise
        # mkstemp creates 0600 files; give the result the target's mode (or the
        # usual 0644) so reports and references stay readable by others.
        try:
            mode = target.stat().st_mode & 0o777
        except FileNotFoundError:
            mode = 0o644
        try:
            os.chmod(tmp_path, mode)
            os.replace(tmp_path, target)
        except OSError as exc:
            raise output_error(target, exc) from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


@contextlib.contextmanager
def output_dir(target: str | os.PathLike, option: str | None = None) -> Iterator[Path]:
    """Yield an empty staging folder inside ``target``; on success move its files into ``target``.

    ``target`` (and its parents) are created if missing. Files are written into the
    staging folder; only when the block completes are they renamed into ``target``,
    one ``os.replace`` each (no copy, so no disk space is needed then). On an
    exception the staging folder and any folder this call created are removed:
    the previous contents of ``target`` are untouched. An :class:`OutputError`
    raised inside names the file in ``target``, not its staging path.
    """
    target = Path(target)
    created = make_dirs(target, option)
    try:
        stage = Path(tempfile.mkdtemp(prefix=".rtcompare-staging-", dir=target))
    except OSError as exc:
        remove_empty_dirs(created)
        raise output_error(target, exc, option) from None
    try:
        try:
            yield stage
        except OutputError as exc:
            raise OutputError(str(exc).replace(str(stage), str(target))) from None
        try:
            for f in sorted(stage.iterdir()):
                os.replace(f, target / f.name)
            stage.rmdir()
        except OSError as exc:
            raise output_error(target, exc, option) from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        remove_empty_dirs(created)
        raise


def write_text(target: str | os.PathLike, text: str) -> None:
    """Atomically write a UTF-8 text file."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(target: str | os.PathLike, data: bytes) -> None:
    """Atomically write a binary file."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
