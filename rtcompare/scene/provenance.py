"""What a loaded scene was derived from: the portable half of a reference's key.

A reference is up to date when it was rendered from the same *inputs*. The inputs are
what was authored and versioned, so the key hashes exactly that:

- ``("loader", "usd", LOADER_VERSION)``: bumped on purpose whenever a loader change alters
  geometry or radiometry (the derived-scene fingerprint, :mod:`.fingerprint`, catches a
  change that forgot to; see ``ReferenceStore.check``);
- ``("layer", RELPATH, SHA256)`` for every non-anonymous layer the composed stage used
  (root layer, sublayers, references, payloads; a ``.usdz`` package as one file);
- ``("asset", RELPATH, SHA256)`` for every texture file the materials resolved, and
  ``("asset", RELPATH, "missing")`` for an authored texture that did not resolve (so that
  adding it later changes the key);
- ``("option", NAME, VALUE)`` for loader options that change the derived scene.

Paths are relative to the root layer's folder with ``/`` separators, so moving a scene
folder (or checking it out elsewhere) keeps its key. Nothing computed on this machine —
no float — enters the key: the loader's float64 output depends on the CPU's BLAS kernel
in its last bits.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Iterable

#: Version of the USD → Scene conversion. Bump it in the same commit as any loader change
#: that alters the derived geometry, materials, lights or camera; the references of every
#: scene then read as stale (with what changed, when the fingerprint sees it).
LOADER_VERSION = 1

MISSING = "missing"


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def relative_name(path: str, base: Path) -> str:
    """``path`` relative to ``base``, ``/``-separated; a USDZ member keeps its ``[member]``."""
    member = ""
    if path.endswith("]") and "[" in path:
        path, member = path[: path.index("[")], path[path.index("[") :]
    try:
        rel = os.path.relpath(os.path.realpath(path), os.path.realpath(base))
    except ValueError:  # another drive on Windows
        rel = os.path.realpath(path)
    return rel.replace(os.sep, "/") + member


def _package_file(path: str) -> str:
    """The file that holds ``path`` on disk (the .usdz for a package member)."""
    if path.endswith("]") and "[" in path and not Path(path).is_file():
        return path[: path.index("[")]
    return path


def stage_provenance(stage, root: Path, assets: Iterable[str], missing_assets: Iterable[str] = (), options: dict | None = None) -> tuple[tuple[str, str, str], ...]:
    """The provenance entries of a composed stage (see the module docstring).

    Parameters
    ----------
    stage : pxr.Usd.Stage
    root : Path
        The root layer's file; paths are made relative to its folder.
    assets : iterable of str
        Resolved paths of the texture files the materials read.
    missing_assets : iterable of str
        Authored asset paths that did not resolve.
    options : dict, optional
        Loader options that change the derived scene (name → value).
    """
    base = Path(root).resolve().parent
    entries: set[tuple[str, str, str]] = {("loader", "usd", str(LOADER_VERSION))}
    for layer in stage.GetUsedLayers():
        if layer.anonymous:
            # The session layer (and any in-memory layer): what it holds is in its text.
            text = layer.ExportToString()
            if text.strip() and _has_specs(layer):
                entries.add(("layer", "<anonymous>", hashlib.sha256(text.encode("utf-8")).hexdigest()))
            continue
        real = layer.realPath or layer.identifier
        on_disk = _package_file(real)
        if not Path(on_disk).is_file():
            entries.add(("layer", relative_name(real, base), MISSING))
            continue
        entries.add(("layer", relative_name(on_disk, base), file_sha256(on_disk)))
    for asset in assets:
        on_disk = _package_file(asset)
        digest = file_sha256(on_disk) if Path(on_disk).is_file() else MISSING
        entries.add(("asset", relative_name(asset, base), digest))
    for asset in missing_assets:
        entries.add(("asset", str(asset).replace(os.sep, "/"), MISSING))
    for name, value in sorted((options or {}).items()):
        entries.add(("option", str(name), repr(value)))
    return tuple(sorted(entries))


def _has_specs(layer) -> bool:
    """True when an anonymous layer holds any prim spec (an empty session layer does not)."""
    return bool(layer.rootPrims)


def diff_provenance(old: Iterable[Iterable[str]], new: Iterable[Iterable[str]]) -> list[str]:
    """What changed between two provenance lists, one phrase per entry ("layer x.usda changed")."""
    a = {(k, n): d for k, n, d in (tuple(e) for e in old)}
    b = {(k, n): d for k, n, d in (tuple(e) for e in new)}
    out = []
    for key in sorted(set(a) | set(b)):
        kind, name = key
        if key not in a:
            out.append(f"{kind} {name} added")
        elif key not in b:
            out.append(f"{kind} {name} removed")
        elif a[key] != b[key]:
            if kind == "loader":
                out.append(f"loader version {a[key]} -> {b[key]}")
            elif kind == "option":
                out.append(f"option {name} {a[key]} -> {b[key]}")
            elif b[key] == MISSING:
                out.append(f"{kind} {name} is gone")
            elif a[key] == MISSING:
                out.append(f"{kind} {name} appeared")
            else:
                out.append(f"{kind} {name} changed")
    return out
