"""The reference store: ``references/<scene>/`` with one EXR per AOV and a manifest.

Layout of ``<root>/<scene>/``
----------------------------
``<aov>.exr``
    The reference (linear; half float), for ``visibility, ao, shading, direct, color``.
``<aov>.var.exr``
    Per-pixel variance of the reference (see :mod:`rtcompare.reference.noise`): float32
    (half floats would flush the small variances of smooth regions to zero) rounded to
    :data:`VARIANCE_MANTISSA_BITS` mantissa bits (relative error ≤ 0.4 %, far below the
    spread of a one-degree-of-freedom estimate) so that it compresses under ~2 MB.
``mask.exr``, ``lit.exr``
    Geometry coverage of the pixel-centre rays, and unshadowed irradiance > ε (written
    with ``visibility``); (H, W, 1), 0 or 1.
``manifest.json``
    Format 2. Scene name and key, resolution, camera, and per AOV: the key it was rendered
    for (see below), spp, seed, sampler, floors, target, seconds, the adaptive history, the
    package versions that built it and the SHA-256 of each file. ``sources`` and
    ``fingerprints`` hold, per scene key in use, what the scene was derived from and a
    tolerance fingerprint of the derived scene, so that a stale reference says *what*
    changed.

The key of an AOV is the scene's :meth:`~rtcompare.scene.model.Scene.content_hash` — a
hash of the authored inputs (layers, textures, loader version), never of floats computed
here, so it is the same on every CPU and BLAS kernel — plus the resolution, the settings
that matter to the AOV (``ao.radius`` for ``ao``; the path depth for ``color``) and the
estimator's version.

A reference is ``ok`` when its files exist, their checksums match the manifest, its key
matches the scene and settings asked about, and the scene still loads as the one rendered
(fingerprint within tolerance); ``stale`` when the key differs (an edited scene, another AO
radius, a new estimator version) or the same files load as another scene (a loader change
without a version bump); ``corrupt`` when a checksum differs or the manifest is
unreadable (a truncated EXR, an edited file); ``missing`` otherwise. Updates are
transactions (see :class:`ReferenceStore`): an interrupted build leaves the previous
reference intact and ``ok``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import json
import math
import os
import shutil
import socket
import sys
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import ImageFileError, ReferenceLockedError, ReferenceStoreError
from ..fsutil import write_text
from ..imageio import read_exr, write_exr
from ..scene.fingerprint import diff_fingerprints, fingerprint
from ..scene.model import Scene
from ..scene.provenance import diff_provenance, file_sha256
from ..settings import RenderSettings
from .render import AOVS, PATH_MAX_DEPTH, ReferenceResult, estimator_version

MANIFEST = "manifest.json"
VARIANCE_MANTISSA_BITS = 7
#: 2: portable keys (the scene's provenance, not its float bytes), per-key provenance and
#: fingerprints, estimator versions and package versions. Format-1 manifests read as
#: stale until ``rtcompare references rekey`` migrates them.
FORMAT_VERSION = 2
DEFAULT_ROOT = Path("references")
PENDING = ".pending"  # a build's files before they are committed (git-ignored)
COMMIT = "COMMIT"  # inside PENDING: present once every pending file is complete
LOCK = ".lock"  # flock-ed by the process building this scene (git-ignored)
#: Packages whose version is recorded with each AOV; a difference from the running one is
#: a warning of ``references check`` (not a failure: a newer Mitsuba usually renders the
#: same images, and the noise floor says how much a difference would matter).
TRACKED_PACKAGES = ("mitsuba", "drjit", "usd-core", "numpy")
WARN_PACKAGES = ("mitsuba", "usd-core")


def repository_references() -> Path:
    """``references/`` of the checkout this package runs from (falls back to ./references)."""
    repo = Path(__file__).resolve().parents[2] / "references"
    return repo if repo.parent.joinpath("pyproject.toml").is_file() else DEFAULT_ROOT


def rebuild_command(scene_name: str, aov: str | None = None, *, force: bool = False) -> str:
    cmd = f"rtcompare references build {scene_name}"
    return cmd + (f" --aov {aov}" if aov else "") + (" --force" if force else "")


def package_versions() -> dict[str, str]:
    """The installed versions of :data:`TRACKED_PACKAGES` (from package metadata; no import)."""
    from importlib import metadata

    out = {}
    for name in TRACKED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


_FINGERPRINTS: "weakref.WeakKeyDictionary[Scene, dict]" = weakref.WeakKeyDictionary()


def scene_fingerprint(scene: Scene) -> dict:
    """:func:`rtcompare.scene.fingerprint.fingerprint`, computed once per Scene object."""
    fp = _FINGERPRINTS.get(scene)
    if fp is None:
        fp = _FINGERPRINTS[scene] = fingerprint(scene)
    return fp


def reference_key(scene: Scene, settings: RenderSettings, aov: str, width: int, height: int, *, max_depth: int = PATH_MAX_DEPTH) -> dict[str, Any]:
    """What a stored ``aov`` must have been rendered for to be up to date.

    ``scene_hash`` is :meth:`Scene.content_hash` (the authored inputs, portable across
    machines), ``estimator`` the AOV's :data:`ESTIMATOR_VERSIONS` entry (for this scene:
    :func:`~rtcompare.reference.render.estimator_version`); then the
    resolution and the settings that matter to this AOV.
    """
    rk = settings.reference_key()
    key: dict[str, Any] = {
        "scene_hash": scene.content_hash(),
        "resolution": [int(width), int(height)],
        "estimator": estimator_version(aov, scene),
    }
    if aov == "ao":
        key["settings"] = {"ao.radius": float(rk["ao.radius"])}
    else:
        key["settings"] = {}
    if aov == "color":
        key["max_depth"] = int(max_depth)
    return key


@dataclass
class StoredReference:
    """A reference read back from the store.

    Attributes
    ----------
    image : (H, W, C) float32, linear
    variance : (H, W, C) float32
    mask : (H, W, 1) float32, geometry coverage
    lit : (H, W, 1) float32 or None (None until ``visibility`` has been built)
    floor_psnr : float, dB
    floor_ssim : float
    manifest : dict
        The AOV's manifest entry with the scene-level fields (``scene``, ``scene_hash``,
        ``resolution``, ``camera``, ``mitsuba_version``, ``variant``) merged in.
    """

    scene: str
    aov: str
    path: Path
    image: np.ndarray
    variance: np.ndarray
    mask: np.ndarray
    lit: np.ndarray | None
    floor_psnr: float
    floor_ssim: float
    manifest: dict


def round_mantissa(x: np.ndarray, bits: int = VARIANCE_MANTISSA_BITS) -> np.ndarray:
    """float32 values rounded to nearest with ``bits`` mantissa bits (finite, non-negative input)."""
    u = np.ascontiguousarray(x, dtype=np.float32).view(np.uint32)
    drop = 23 - bits
    r = (u + np.uint32(1 << (drop - 1))) & np.uint32((0xFFFFFFFF << drop) & 0xFFFFFFFF)
    return r.view(np.float32)


def _float(x) -> float:
    if isinstance(x, str):
        return float(x)  # "inf" / "nan"
    return float(x)


def _json_num(x: float, digits: int = 3):
    x = float(x)
    return round(x, digits) if math.isfinite(x) else str(x)


class ReferenceStore:
    """Read and write references under ``root``.

    The default is the checkout's committed ``references/``
    (:func:`repository_references`), whatever the current directory, so that
    ``ReferenceStore()`` in a user's test finds the ground truth.

    Writes are transactions per (scene, AOV): :meth:`save` writes every file into
    ``<scene>/.pending/`` and marks it complete with a ``COMMIT`` file, then renames the
    files into place, manifest last. A process killed before ``COMMIT`` leaves the previous
    reference untouched (the pending folder is discarded later); one killed after it is
    rolled forward by the next reader or writer. Builders hold ``<scene>/.lock``
    (:meth:`lock`, an ``flock`` that dies with its process) so that two builds of one
    scene never interleave.
    """

    def __init__(self, root: str | os.PathLike | None = None) -> None:
        self.root = Path(root) if root is not None else repository_references()
        self._locks: dict[str, Any] = {}

    # ------------------------------------------------------------------ paths

    def scene_dir(self, scene_name: str) -> Path:
        """``root/scene_name``; a name that is not one plain path component is refused.

        Raises
        ------
        ReferenceStoreError
            ``scene_name`` is empty, ``.``/``..``, or holds a path separator or a NUL.
        """
        name = str(scene_name)
        if not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name or (os.altsep and os.altsep in name):
            raise ReferenceStoreError(f"scene name {name!r}: not usable as a reference folder name (rename the scene file)")
        return self.root / name

    def image_path(self, scene_name: str, aov: str) -> Path:
        return self.scene_dir(scene_name) / f"{aov}.exr"

    def variance_path(self, scene_name: str, aov: str) -> Path:
        return self.scene_dir(scene_name) / f"{aov}.var.exr"

    def manifest_path(self, scene_name: str) -> Path:
        return self.scene_dir(scene_name) / MANIFEST

    # ------------------------------------------------------------------ locking and recovery

    @contextlib.contextmanager
    def lock(self, scene_name: str, *, wait: bool = False):
        """Hold the scene's build lock (re-entrant within this store object).

        Raises
        ------
        ReferenceLockedError
            Another process holds it and ``wait`` is False; the message names the holder.
        """
        if scene_name in self._locks:
            yield
            return
        d = self.scene_dir(scene_name)
        try:
            d.mkdir(parents=True, exist_ok=True)
            f = open(d / LOCK, "a+", encoding="utf-8")
        except OSError as exc:
            raise ReferenceStoreError(f"{d}: cannot create the build lock ({exc.strerror or exc})", path=str(d)) from None
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            f.close()
            raise ReferenceLockedError(
                f"{d}: being built by {holder}; wait for it to finish (or pass --wait to queue behind it)",
                path=str(d),
            ) from None
        try:
            f.seek(0)
            f.truncate()
            since = _dt.datetime.now().strftime("%H:%M:%S")
            f.write(f"pid {os.getpid()} on {socket.gethostname()} since {since} ({' '.join(['rtcompare'] + sys.argv[1:])[:200]})\n")
            f.flush()
            self._locks[scene_name] = f
            yield
        finally:
            self._locks.pop(scene_name, None)
            with contextlib.suppress(OSError):
                f.truncate(0)
            f.close()  # releases the flock

    def _pending(self, scene_name: str) -> Path:
        return self.scene_dir(scene_name) / PENDING

    def recover(self, scene_name: str) -> str:
        """Finish or discard an interrupted save; return ``"rolled forward"``, ``"discarded"`` or ``""``.

        A pending folder with ``COMMIT`` holds a complete update: its files are moved into
        place (waiting for the writer's lock, held for a few milliseconds at that stage).
        Without ``COMMIT`` it is an abandoned build's, removed once nobody holds the lock.
        """
        pending = self._pending(scene_name)
        if not pending.is_dir():
            return ""
        committed = (pending / COMMIT).is_file()
        try:
            with self.lock(scene_name, wait=committed):
                if not pending.is_dir():
                    return ""
                if (pending / COMMIT).is_file():
                    self._apply(scene_name)
                    return "rolled forward"
                shutil.rmtree(pending)
                return "discarded"
        except ReferenceLockedError:
            return ""  # a build is running: its pending files are its own
        except OSError as exc:
            raise ReferenceStoreError(f"{pending}: cannot recover an interrupted update ({exc.strerror or exc})", path=str(pending)) from None

    def _apply(self, scene_name: str) -> None:
        """Move a committed pending update into place: data files first, the manifest last."""
        d = self.scene_dir(scene_name)
        pending = self._pending(scene_name)
        names = json.loads((pending / COMMIT).read_text(encoding="utf-8"))["files"]
        for name in [n for n in names if n != MANIFEST] + [MANIFEST]:
            src = pending / name
            if src.is_file():  # absent: already moved by an apply that was itself interrupted
                os.replace(src, d / name)
        (pending / COMMIT).unlink()
        shutil.rmtree(pending)

    # ------------------------------------------------------------------ manifest

    def manifest(self, scene_name: str) -> dict:
        """The scene's manifest ({} when there is none)."""
        path = self.manifest_path(scene_name)
        if (self._pending(scene_name) / COMMIT).is_file():
            self.recover(scene_name)
        if not path.is_file():
            return {}
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ReferenceStoreError(
                f"{path}: not a valid manifest ({exc}); rebuild with '{rebuild_command(scene_name, force=True)}'",
                status="corrupt", path=str(path), command=rebuild_command(scene_name, force=True),
            ) from None
        if not isinstance(data, dict) or not isinstance(data.get("aovs", {}), dict):
            raise ReferenceStoreError(
                f"{path}: not a valid manifest; rebuild with '{rebuild_command(scene_name, force=True)}'",
                status="corrupt", path=str(path), command=rebuild_command(scene_name, force=True),
            )
        return data

    # ------------------------------------------------------------------ status

    def check(self, scene: Scene, settings: RenderSettings | None = None, aov: str | None = None, *, resolution: tuple[int, int] | None = None) -> tuple[str, str]:
        """(status, reason) of one AOV, or the worst over all AOVs when ``aov`` is None.

        ``status`` is ``"ok"``, ``"stale"`` (rendered for other inputs: the reason says what
        changed), ``"corrupt"`` (a file does not match its manifest checksum, or the
        manifest is unreadable) or ``"missing"``.
        """
        settings = settings or RenderSettings()
        if aov is None:
            results = [self.check(scene, settings, a, resolution=resolution) for a in AOVS]
            for state in ("missing", "corrupt", "stale"):
                bad = [f"{a}: {r}" for a, (s, r) in zip(AOVS, results) if s == state]
                if bad:
                    return state, "; ".join(bad)
            return "ok", "all AOVs up to date"
        if aov not in AOVS:
            raise ReferenceStoreError(f"unknown reference AOV {aov!r} (expected one of {', '.join(AOVS)})")
        name = scene.name
        try:
            man = self.manifest(name)
        except ReferenceStoreError as exc:
            return "corrupt", str(exc)
        entry = man.get("aovs", {}).get(aov)
        image = self.image_path(name, aov)
        if entry is None or not image.is_file():
            return "missing", f"{image} not built"
        for fname, digest in entry.get("files", {}).items():
            p = self.scene_dir(name) / fname
            if not p.is_file():
                return "missing", f"{p} is gone"
            if file_sha256(p) != digest:
                return "corrupt", f"{p} does not match its manifest checksum (truncated, edited or half-written)"
        if int(man.get("format", 1)) < 2:
            return "stale", (
                f"manifest format {man.get('format', 1)} (its key hashed machine-dependent float bytes); "
                f"migrate it with 'rtcompare references rekey {name}'"
            )
        width, height = entry.get("key", {}).get("resolution", [0, 0])
        if resolution is not None:
            width, height = resolution
        want = reference_key(scene, settings, aov, width, height)
        have = entry.get("key", {})
        if have.get("scene_hash") != want["scene_hash"]:
            return "stale", self._scene_change(man, have.get("scene_hash"), scene)
        if list(have.get("resolution", [])) != want["resolution"]:
            return "stale", f"rendered at {have.get('resolution')}, wanted {want['resolution']}"
        if have.get("settings", {}) != want["settings"]:
            return "stale", f"rendered for {have.get('settings')}, settings now {want['settings']}"
        if have.get("estimator") != want["estimator"]:
            return "stale", f"the {aov} estimator changed since it was rendered (version {have.get('estimator')} -> {want['estimator']})"
        if aov == "color" and have.get("max_depth") != want["max_depth"]:
            return "stale", f"rendered with max_depth {have.get('max_depth')}, now {want['max_depth']}"
        stored = man.get("fingerprints", {}).get(have["scene_hash"])
        if stored is not None:
            diff = diff_fingerprints(stored, scene_fingerprint(scene))
            if diff:
                return "stale", (
                    "the same files now load as a different scene (" + "; ".join(diff) + "): a loader change "
                    "that alters the scene must bump rtcompare.scene.provenance.LOADER_VERSION"
                )
        return "ok", f"floor {entry.get('floor_psnr')} dB"

    def _scene_change(self, man: dict, old_hash: str | None, scene: Scene) -> str:
        """Why a reference rendered for ``old_hash`` no longer fits ``scene``, in words."""
        files = diff_provenance(man.get("sources", {}).get(old_hash, []), scene.provenance)
        where = f" ({', '.join(files[:4])}{', ...' if len(files) > 4 else ''})" if files else ""
        stored = man.get("fingerprints", {}).get(old_hash)
        if stored is None:
            return f"the scene changed since it was rendered{where}"
        diff = diff_fingerprints(stored, scene_fingerprint(scene))
        if diff:
            return "the scene changed since it was rendered: " + "; ".join(diff) + where
        return (
            f"the scene's files changed{where} but it loads as the scene that was rendered, within tolerance; "
            f"if the images are still right, accept them with 'rtcompare references rekey {scene.name}'"
        )

    def status(self, scene: Scene, settings: RenderSettings | None = None, aov: str | None = None, *, resolution: tuple[int, int] | None = None) -> str:
        """``"ok"``, ``"stale"``, ``"corrupt"`` or ``"missing"`` (see :meth:`check`)."""
        return self.check(scene, settings, aov, resolution=resolution)[0]

    def version_warnings(self, scene_name: str, aov: str) -> list[str]:
        """One line per tracked package whose running version differs from the one that built ``aov``."""
        entry = self.manifest(scene_name).get("aovs", {}).get(aov, {})
        built = dict(entry.get("versions", {}))
        if "mitsuba" not in built and entry.get("mitsuba_version"):
            built["mitsuba"] = entry["mitsuba_version"]
        now = package_versions()
        out = []
        for name in WARN_PACKAGES:
            if name in built and built[name] != now.get(name):
                out.append(f"{scene_name}/{aov}: built with {name} {built[name]}, running {now.get(name)}")
        return out

    # ------------------------------------------------------------------ load

    def load(self, scene_name: str, aov: str, *, scene: Scene | None = None, settings: RenderSettings | None = None) -> StoredReference:
        """Read a stored reference.

        With ``scene`` (and ``settings``) given, a stale or corrupt reference raises as a
        missing one does.

        Raises
        ------
        ReferenceStoreError
            Missing, stale, corrupt or unreadable; the message names the path and the
            command that rebuilds it, and ``.status``, ``.path``, ``.command`` say the same.
        """
        if aov not in AOVS:
            raise ReferenceStoreError(f"unknown reference AOV {aov!r} (expected one of {', '.join(AOVS)})")
        path = self.image_path(scene_name, aov)
        man = self.manifest(scene_name)
        entry = man.get("aovs", {}).get(aov)
        if entry is None or not path.is_file():
            cmd = rebuild_command(scene_name, aov)
            raise ReferenceStoreError(f"{path}: no reference; build it with '{cmd}'", status="missing", path=str(path), command=cmd)
        if scene is not None:
            state, reason = self.check(scene, settings, aov)
            if state != "ok":
                cmd = rebuild_command(scene_name, aov, force=state == "corrupt")
                raise ReferenceStoreError(f"{path}: {state} ({reason}); rebuild it with '{cmd}'", status=state, path=str(path), command=cmd)
        d = self.scene_dir(scene_name)
        # Checksums first: a truncated file is then "corrupt" before OpenEXR tries to decode it
        # (and prints a screen of chunk errors).
        for fname, digest in entry.get("files", {}).items():
            p = d / fname
            if p.is_file() and file_sha256(p) != digest:
                cmd = rebuild_command(scene_name, aov, force=True)
                raise ReferenceStoreError(f"{p}: does not match its manifest checksum (reference corrupt); rebuild with '{cmd}'", status="corrupt", path=str(p), command=cmd)
        try:
            image = read_exr(path)
            variance = read_exr(self.variance_path(scene_name, aov))
            mask = read_exr(d / "mask.exr")
            lit = read_exr(d / "lit.exr") if (d / "lit.exr").is_file() else None
        except ImageFileError as exc:
            cmd = rebuild_command(scene_name, aov, force=True)
            raise ReferenceStoreError(f"{exc} (reference corrupt); rebuild with '{cmd}'", status="corrupt", path=str(path), command=cmd) from None
        merged = {k: v for k, v in man.items() if k not in ("aovs", "fingerprints", "sources")}
        merged.update(entry)
        return StoredReference(
            scene=scene_name,
            aov=aov,
            path=path,
            image=image,
            variance=variance,
            mask=mask[:, :, :1],
            lit=None if lit is None else lit[:, :, :1],
            floor_psnr=_float(entry["floor_psnr"]),
            floor_ssim=_float(entry["floor_ssim"]),
            manifest=merged,
        )

    # ------------------------------------------------------------------ save

    def _source(self, source: str) -> str:
        """The scene file relative to the store's parent (the repository), when it can be."""
        if not source:
            return ""
        try:
            return os.path.relpath(Path(source).resolve(), self.root.resolve().parent)
        except ValueError:
            return source

    def save(self, scene: Scene, result: ReferenceResult, settings: RenderSettings | None = None, *, force: bool = False) -> str:
        """Store ``result`` as the reference of ``scene``; return what happened.

        An existing ``ok`` reference is replaced only with ``force``; a stale, corrupt or
        missing one is (re)written. Returns ``"created"``, ``"replaced stale (...)"``,
        ``"replaced corrupt (...)"`` or ``"replaced (--force)"``. The update is a
        transaction (see the class docstring) under the scene's build lock.

        Raises
        ------
        ReferenceStoreError
            The reference exists, is up to date and ``force`` is False.
        ReferenceLockedError
            Another process is building this scene.
        """
        settings = settings or RenderSettings()
        name, aov = scene.name, result.aov
        with self.lock(name):
            self.recover(name)
            state, reason = self.check(scene, settings, aov, resolution=(result.width, result.height))
            if state == "ok" and not force:
                raise ReferenceStoreError(f"{self.image_path(name, aov)}: up to date; pass --force to replace it")
            what = {"missing": "created", "stale": f"replaced stale ({reason})", "corrupt": f"replaced corrupt ({reason})", "ok": "replaced (--force)"}[state]
            try:
                man = self.manifest(name)
            except ReferenceStoreError:
                man = {}  # a corrupt manifest is replaced whole
            self._write(scene, result, settings, man)
            return what

    def _transaction(self, name: str, stage: Callable[[Path], tuple[list[str], dict]]) -> None:
        """One update of the scene's folder: ``stage(pending)`` writes the data files into the
        pending folder and returns (their names, the manifest); the manifest and ``COMMIT`` are
        written after them, then everything is moved into place (:meth:`_apply`)."""
        d = self.scene_dir(name)
        pending = self._pending(name)
        try:
            if pending.exists():
                shutil.rmtree(pending)
            pending.mkdir(parents=True)
            names, manifest = stage(pending)
            write_text(pending / MANIFEST, json.dumps(manifest, indent=1, sort_keys=False) + "\n")
            write_text(pending / COMMIT, json.dumps({"files": list(names) + [MANIFEST]}) + "\n")
        except OSError as exc:
            with contextlib.suppress(OSError):
                shutil.rmtree(pending)
            raise ReferenceStoreError(f"{d}: cannot write the reference ({exc.strerror or exc}); the previous one is kept", path=str(d)) from None
        self._apply(name)

    def _write(self, scene: Scene, result: ReferenceResult, settings: RenderSettings, man: dict) -> None:
        aov = result.aov
        files = {
            f"{aov}.exr": (result.image, True),
            f"{aov}.var.exr": (round_mantissa(result.variance), False),
            "mask.exr": (result.mask, True),
        }
        if result.lit is not None:
            files["lit.exr"] = (result.lit, True)

        def stage(pending: Path) -> tuple[list[str], dict]:
            for fname, (img, half) in files.items():
                write_exr(pending / fname, img, half=half)
            digests = {fname: file_sha256(pending / fname) for fname in files}
            return list(files), self._manifest_with(scene, result, settings, man, digests)

        self._transaction(scene.name, stage)

    def _manifest_with(self, scene: Scene, result: ReferenceResult, settings: RenderSettings, man: dict, digests: dict) -> dict:
        name, aov = scene.name, result.aov
        aovs = dict(man.get("aovs", {}))
        # mask.exr / lit.exr are shared: keep the other AOVs' checksums of them current
        # (their content depends only on the scene and the resolution).
        for other, entry in aovs.items():
            if other == aov:
                continue
            entry = dict(entry)
            ofiles = dict(entry.get("files", {}))
            for shared in ("mask.exr", "lit.exr"):
                if shared in ofiles and shared in digests:
                    ofiles[shared] = digests[shared]
            entry["files"] = ofiles
            aovs[other] = entry
        depth = int(result.integrator.get("max_depth", PATH_MAX_DEPTH))
        key = reference_key(scene, settings, aov, result.width, result.height, max_depth=depth)
        versions = package_versions()
        versions["mitsuba"] = result.mitsuba_version or versions["mitsuba"]
        aovs[aov] = {
            "file": f"{aov}.exr",
            "variance": f"{aov}.var.exr",
            "key": key,
            "spp": int(result.spp),
            "seed": int(result.seed),
            "sampler": result.sampler,
            "floor_psnr": _json_num(result.floor_psnr),
            "floor_ssim": _json_num(result.floor_ssim, 6),
            "floor_space": "display" if aov in ("shading", "direct", "color") else "linear",
            "target_db": float(result.target_db),
            "target_met": bool(result.target_met),
            "seconds": round(float(result.seconds), 2),
            "history": result.history,
            "integrator": result.integrator,
            "variant": result.variant,
            "mitsuba_version": result.mitsuba_version,
            "versions": versions,
            "files": digests,
            "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        }
        return self._manifest_doc(scene, settings, man, aovs, resolution=(result.width, result.height),
                                  mitsuba_version=result.mitsuba_version, variant=result.variant, warnings=result.warnings)

    def _manifest_doc(self, scene: Scene, settings: RenderSettings, man: dict, aovs: dict, *, resolution, mitsuba_version, variant, warnings) -> dict:
        """The whole manifest: scene-level fields, per-key provenance and fingerprints, AOVs."""
        h = scene.content_hash()
        used = {e.get("key", {}).get("scene_hash") for e in aovs.values()}
        sources = {k: v for k, v in man.get("sources", {}).items() if k in used}
        fingerprints = {k: v for k, v in man.get("fingerprints", {}).items() if k in used}
        sources[h] = [list(p) for p in scene.provenance]
        fingerprints[h] = scene_fingerprint(scene)
        cam = scene.camera
        width, height = resolution
        return {
            "format": FORMAT_VERSION,
            "scene": scene.name,
            "scene_hash": h,
            "source": self._source(scene.source),
            "resolution": [int(width), int(height)],
            "camera": {
                "world_from_camera": np.asarray(cam.world_from_camera).round(9).tolist(),
                "fov_y": round(cam.fov_y(width / height), 9),
                "near": cam.near,
                "far": cam.far,
                "exposure": cam.exposure,
            },
            "settings": settings.reference_key(),
            "mitsuba_version": mitsuba_version,
            "variant": variant,
            "warnings": list(warnings),
            "aovs": {a: aovs[a] for a in AOVS if a in aovs},
            "sources": sources,
            "fingerprints": fingerprints,
        }

    # ------------------------------------------------------------------ migration

    def rekey(self, scene: Scene, settings: RenderSettings | None = None, *, legacy_hashes: dict[str, str] | None = None) -> list[tuple[str, str, bool]]:
        """Give references whose images are still right the current key, without re-rendering.

        An AOV is re-keyed when its files match their manifest checksums (they are the
        images that were rendered) and the scene it was rendered for is the current one:

        - format 2: the stored fingerprint of its scene key matches the current scene within
          tolerance (e.g. a layer was re-saved with other whitespace), and every other part of
          the key (resolution, settings, estimator version, path depth) is unchanged;
        - format 1 (keys hashed the loader's float bytes): its stored hash equals one of
          ``legacy_hashes`` — :meth:`Scene.derived_hash` computed under the BLAS kernels this
          CPU can run (:func:`rtcompare.reference.migrate.legacy_hashes`), which reproduces
          the hash of the machine that rendered it.

        Returns
        -------
        list of (aov, what, rekeyed)
            One line per AOV in the manifest saying what was done or why not.
        """
        settings = settings or RenderSettings()
        name = scene.name
        out: list[tuple[str, str, bool]] = []
        with self.lock(name):
            self.recover(name)
            man = self.manifest(name)
            if not man.get("aovs"):
                return [(a, "missing: nothing to re-key", False) for a in AOVS]
            fmt = int(man.get("format", 1))
            aovs = {}
            for aov, entry in man["aovs"].items():
                entry = dict(entry)
                aovs[aov] = entry
                bad = [f for f, dg in entry.get("files", {}).items() if not (self.scene_dir(name) / f).is_file() or file_sha256(self.scene_dir(name) / f) != dg]
                if bad:
                    out.append((aov, f"not re-keyed: {', '.join(bad)} do(es) not match the manifest checksum; rebuild with '{rebuild_command(name, aov, force=True)}'", False))
                    continue
                have = dict(entry.get("key", {}))
                depth = int(have.get("max_depth", PATH_MAX_DEPTH))
                want = reference_key(scene, settings, aov, *have.get("resolution", [0, 0]), max_depth=depth)
                if fmt >= 2 and have == want:
                    out.append((aov, "already up to date", False))
                    continue
                if fmt >= 2:
                    stored = man.get("fingerprints", {}).get(have.get("scene_hash"))
                    diff = ["no fingerprint stored"] if stored is None else diff_fingerprints(stored, scene_fingerprint(scene))
                    rest_have = {k: v for k, v in have.items() if k != "scene_hash"}
                    rest_want = {k: v for k, v in want.items() if k != "scene_hash"}
                    if diff:
                        out.append((aov, f"not re-keyed: the scene differs from the one rendered ({'; '.join(diff)}); rebuild with '{rebuild_command(name, aov)}'", False))
                        continue
                    if rest_have != rest_want:
                        out.append((aov, f"not re-keyed: rendered for {rest_have}, now {rest_want}; rebuild with '{rebuild_command(name, aov)}'", False))
                        continue
                    how = "fingerprint matches within tolerance"
                else:
                    matches = sorted(k for k, v in (legacy_hashes or {}).items() if v == have.get("scene_hash"))
                    if not matches:
                        tried = ", ".join(sorted(legacy_hashes or {})) or "none"
                        out.append((aov, f"not re-keyed: its format-1 hash matches the scene under none of the BLAS kernels tried ({tried}); rebuild with '{rebuild_command(name, aov)}'", False))
                        continue
                    if have.get("settings", {}) != want["settings"] or list(have.get("resolution", [])) != want["resolution"] or (aov == "color" and have.get("max_depth") != want.get("max_depth")):
                        out.append((aov, f"not re-keyed: rendered for {have}, wanted {want}; rebuild with '{rebuild_command(name, aov)}'", False))
                        continue
                    how = f"format-1 hash reproduced under OPENBLAS_CORETYPE={', '.join(matches)}"
                entry["key"] = want
                entry.setdefault("versions", {"mitsuba": entry.get("mitsuba_version", "unknown")})
                out.append((aov, f"re-keyed ({how}; checksums match)", True))
            if not any(done for _, _, done in out):
                return out
            # AOVs not re-keyed keep their old key; their provenance is unknown for format 1.
            doc = self._manifest_doc(scene, settings, man if fmt >= 2 else {}, aovs, resolution=tuple(man.get("resolution", [512, 512])),
                                     mitsuba_version=man.get("mitsuba_version", ""), variant=man.get("variant", ""), warnings=man.get("warnings", []))
            self._transaction(name, lambda pending: ([], doc))
        return out
