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
    Scene name and content hash, resolution, camera, the Mitsuba version and variant,
    and per AOV: the key it was rendered for (scene hash, resolution, the settings that
    matter to it: ``ao.radius`` for ``ao``; the path depth for ``color``), spp, seed,
    sampler, floors, target, seconds, the adaptive history, and the SHA-256 of each file.

A reference is ``ok`` when its files exist, their checksums match the manifest and its key
matches the scene and settings asked about; ``stale`` when the key or a checksum differs
(an interrupted update, an edited scene, another AO radius); ``missing`` otherwise.
Every file is written atomically (temporary file + rename) and the manifest last, so an
interrupted build leaves either the old reference or, at worst, files whose checksums
mark it stale — never a reference that claims to be something it is not.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ImageFileError, ReferenceStoreError
from ..fsutil import write_text
from ..imageio import read_exr, write_exr
from ..scene.model import Scene
from ..settings import RenderSettings
from .render import AOVS, PATH_MAX_DEPTH, ReferenceResult

MANIFEST = "manifest.json"
VARIANCE_MANTISSA_BITS = 7
FORMAT_VERSION = 1
DEFAULT_ROOT = Path("references")


def repository_references() -> Path:
    """``references/`` of the checkout this package runs from (falls back to ./references)."""
    repo = Path(__file__).resolve().parents[2] / "references"
    return repo if repo.parent.joinpath("pyproject.toml").is_file() else DEFAULT_ROOT


def rebuild_command(scene_name: str, aov: str | None = None) -> str:
    cmd = f"rtcompare references build {scene_name}"
    return cmd + (f" --aov {aov}" if aov else "")


def reference_key(scene: Scene, settings: RenderSettings, aov: str, width: int, height: int, *, max_depth: int = PATH_MAX_DEPTH) -> dict[str, Any]:
    """What a stored ``aov`` must have been rendered for to be up to date."""
    rk = settings.reference_key()
    key: dict[str, Any] = {"scene_hash": scene.content_hash(), "resolution": [int(width), int(height)]}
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


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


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
    """

    def __init__(self, root: str | os.PathLike | None = None) -> None:
        self.root = Path(root) if root is not None else repository_references()

    # ------------------------------------------------------------------ paths

    def scene_dir(self, scene_name: str) -> Path:
        return self.root / scene_name

    def image_path(self, scene_name: str, aov: str) -> Path:
        return self.scene_dir(scene_name) / f"{aov}.exr"

    def variance_path(self, scene_name: str, aov: str) -> Path:
        return self.scene_dir(scene_name) / f"{aov}.var.exr"

    def manifest_path(self, scene_name: str) -> Path:
        return self.scene_dir(scene_name) / MANIFEST

    # ------------------------------------------------------------------ manifest

    def manifest(self, scene_name: str) -> dict:
        """The scene's manifest ({} when there is none)."""
        path = self.manifest_path(scene_name)
        if not path.is_file():
            return {}
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ReferenceStoreError(f"{path}: not a valid manifest ({exc}); rebuild with '{rebuild_command(scene_name)} --force'") from None
        if not isinstance(data, dict) or not isinstance(data.get("aovs", {}), dict):
            raise ReferenceStoreError(f"{path}: not a valid manifest; rebuild with '{rebuild_command(scene_name)} --force'")
        return data

    # ------------------------------------------------------------------ status

    def check(self, scene: Scene, settings: RenderSettings | None = None, aov: str | None = None, *, resolution: tuple[int, int] | None = None) -> tuple[str, str]:
        """(status, reason) of one AOV, or the worst over all AOVs when ``aov`` is None."""
        settings = settings or RenderSettings()
        if aov is None:
            results = [self.check(scene, settings, a, resolution=resolution) for a in AOVS]
            for state in ("missing", "stale"):
                bad = [f"{a}: {r}" for a, (s, r) in zip(AOVS, results) if s == state]
                if bad:
                    return state, "; ".join(bad)
            return "ok", "all AOVs up to date"
        if aov not in AOVS:
            raise ReferenceStoreError(f"unknown reference AOV {aov!r} (expected one of {', '.join(AOVS)})")
        name = scene.name
        entry = self.manifest(name).get("aovs", {}).get(aov)
        image = self.image_path(name, aov)
        if entry is None or not image.is_file():
            return "missing", f"{image} not built"
        files = entry.get("files", {})
        for fname, digest in files.items():
            p = self.scene_dir(name) / fname
            if not p.is_file():
                return "missing", f"{p} is gone"
            if _sha256(p) != digest:
                return "stale", f"{p} does not match its manifest (interrupted or edited)"
        width, height = entry.get("key", {}).get("resolution", [0, 0])
        if resolution is not None:
            width, height = resolution
        want = reference_key(scene, settings, aov, width, height)
        have = entry.get("key", {})
        if have.get("scene_hash") != want["scene_hash"]:
            return "stale", "the scene changed since it was rendered"
        if list(have.get("resolution", [])) != want["resolution"]:
            return "stale", f"rendered at {have.get('resolution')}, wanted {want['resolution']}"
        if have.get("settings", {}) != want["settings"]:
            return "stale", f"rendered for {have.get('settings')}, settings now {want['settings']}"
        if aov == "color" and have.get("max_depth") != want["max_depth"]:
            return "stale", f"rendered with max_depth {have.get('max_depth')}, now {want['max_depth']}"
        return "ok", f"floor {entry.get('floor_psnr')} dB"

    def status(self, scene: Scene, settings: RenderSettings | None = None, aov: str | None = None, *, resolution: tuple[int, int] | None = None) -> str:
        """``"ok"``, ``"stale"`` or ``"missing"`` (see :meth:`check`)."""
        return self.check(scene, settings, aov, resolution=resolution)[0]

    # ------------------------------------------------------------------ load

    def load(self, scene_name: str, aov: str, *, scene: Scene | None = None, settings: RenderSettings | None = None) -> StoredReference:
        """Read a stored reference.

        With ``scene`` (and ``settings``) given, a stale reference raises as a missing one does.

        Raises
        ------
        ReferenceStoreError
            Missing, stale or unreadable; the message names the path and the command that
            rebuilds it.
        """
        if aov not in AOVS:
            raise ReferenceStoreError(f"unknown reference AOV {aov!r} (expected one of {', '.join(AOVS)})")
        path = self.image_path(scene_name, aov)
        man = self.manifest(scene_name)
        entry = man.get("aovs", {}).get(aov)
        if entry is None or not path.is_file():
            raise ReferenceStoreError(f"{path}: no reference; build it with '{rebuild_command(scene_name, aov)}'")
        if scene is not None:
            state, reason = self.check(scene, settings, aov)
            if state != "ok":
                raise ReferenceStoreError(f"{path}: {state} ({reason}); rebuild it with '{rebuild_command(scene_name, aov)}'")
        d = self.scene_dir(scene_name)
        try:
            image = read_exr(path)
            variance = read_exr(self.variance_path(scene_name, aov))
            mask = read_exr(d / "mask.exr")
            lit = read_exr(d / "lit.exr") if (d / "lit.exr").is_file() else None
        except ImageFileError as exc:
            raise ReferenceStoreError(f"{exc}; rebuild with '{rebuild_command(scene_name, aov)} --force'") from None
        merged = {k: v for k, v in man.items() if k != "aovs"}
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

        An existing ``ok`` reference is replaced only with ``force``; a stale or missing one
        is (re)written. Returns ``"created"``, ``"replaced stale"`` or ``"replaced (--force)"``.

        Raises
        ------
        ReferenceStoreError
            The reference exists, is up to date and ``force`` is False.
        """
        settings = settings or RenderSettings()
        name, aov = scene.name, result.aov
        state, reason = self.check(scene, settings, aov, resolution=(result.width, result.height))
        if state == "ok" and not force:
            raise ReferenceStoreError(f"{self.image_path(name, aov)}: up to date; pass --force to replace it")
        what = {"missing": "created", "stale": f"replaced stale ({reason})", "ok": "replaced (--force)"}[state]
        d = self.scene_dir(name)
        d.mkdir(parents=True, exist_ok=True)
        files = {
            f"{aov}.exr": (result.image, True),
            f"{aov}.var.exr": (round_mantissa(result.variance), False),
            "mask.exr": (result.mask, True),
        }
        if result.lit is not None:
            files["lit.exr"] = (result.lit, True)
        for fname, (img, half) in files.items():
            write_exr(d / fname, img, half=half)
        digests = {fname: _sha256(d / fname) for fname in files}

        man = self.manifest(name)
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
        aovs[aov] = {
            "file": f"{aov}.exr",
            "variance": f"{aov}.var.exr",
            "key": reference_key(scene, settings, aov, result.width, result.height, max_depth=depth),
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
            "files": digests,
            "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        }
        cam = scene.camera
        manifest = {
            "format": FORMAT_VERSION,
            "scene": name,
            "scene_hash": scene.content_hash(),
            "source": self._source(scene.source),
            "resolution": [int(result.width), int(result.height)],
            "camera": {
                "world_from_camera": np.asarray(cam.world_from_camera).round(9).tolist(),
                "fov_y": round(cam.fov_y(result.width / result.height), 9),
                "near": cam.near,
                "far": cam.far,
                "exposure": cam.exposure,
            },
            "settings": settings.reference_key(),
            "mitsuba_version": result.mitsuba_version,
            "variant": result.variant,
            "warnings": list(result.warnings),
            "aovs": {a: aovs[a] for a in AOVS if a in aovs},
        }
        write_text(self.manifest_path(name), json.dumps(manifest, indent=1, sort_keys=False) + "\n")
        return what
