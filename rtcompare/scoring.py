"""Scoring: GL AOVs against stored references, effect by effect.

The layers, from pure to wired-up:

- :func:`comparison_images` turns a GL result and a reference into the two
  images and the mask an effect compares (:mod:`rtcompare.effects` says which
  AOVs, mask and space);
- :func:`score_images` scores those with :mod:`rtcompare.metrics` and returns a
  :class:`Score` (no GL, no Mitsuba: usable on any arrays, e.g. a user's own
  renderer's output);
- :class:`SceneScorer` scores many (effect, technique) pairs of one scene,
  rendering each distinct settings once through one ``rtcompare.gl.Renderer``
  and loading each reference AOV once — the report and the tuner use it;
- :func:`score_scene` / :func:`score` are the one-call forms.

Pixels outside the mask are copied from the reference into the GL image before
SSIM, so that a difference the effect does not judge (the background, the
unlit side of an object for ``shadows``) cannot lower the SSIM of the masked
pixels next to it through the 11×11 window. The maps kept for the report are
the images before that fill.
"""

from __future__ import annotations

import functools
import inspect

import dataclasses
import math
import shlex
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Protocol, Sequence

import numpy as np

from . import metrics
from .color import DisplayParams
from .effects import EFFECTS, MASK_ALL, MASK_GEOMETRY_LIT, SPACE_DISPLAY, Effect, Technique, get_effect
from .errors import ReferenceStoreError, RtcompareError
from .settings import RenderSettings

#: Noise floor under which the report flags a reference (DESIGN.md: 45 dB by default).
FLOOR_TARGET_PSNR = 45.0


class ScoringError(RtcompareError):
    """GL result and reference do not fit together (missing AOV, size mismatch)."""


class ReferenceLike(Protocol):
    """What scoring reads from a stored reference (``rtcompare.reference.store.StoredReference``)."""

    image: np.ndarray
    mask: np.ndarray
    lit: np.ndarray
    floor_psnr: float | None
    floor_ssim: float | None
    manifest: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class ScoreMaps:
    """The arrays behind a score, for the report and for failure output.

    Attributes
    ----------
    image : (H, W, C) float32
        The GL side in the comparison space (display values or the linear scalar).
    reference : (H, W, C) float32
        The reference side, same space.
    mask : (H, W) bool
        Pixels that count.
    ssim : (H, W) float32
        Local SSIM (after the outside-mask fill).
    abs_error : (H, W) float32
        ``mean_c |image − reference|``.
    flip : (H, W) float32 or None
        LDR-ꟻLIP error map (after the same fill), for display-space effects; None otherwise.
    """

    image: np.ndarray
    reference: np.ndarray
    mask: np.ndarray
    ssim: np.ndarray
    abs_error: np.ndarray
    flip: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Score:
    """One (scene, effect, technique) score.

    Attributes
    ----------
    scene, effect, technique : str
    ssim : float
        Mean SSIM over the mask (Wang et al.), 1 for identical images.
    psnr : float, dB
        ``math.inf`` for identical masked pixels.
    floor_ssim, floor_psnr : float or None
        The reference's own noise floor (SSIM / PSNR of the reference against
        the truth, estimated from two independent halves), as stored.
    ceiling_ssim : float or None
        The best SSIM an image can be expected to reach against this reference over
        this effect's mask, from the reference's per-pixel variance
        (:func:`rtcompare.metrics.ssim_ceiling`); None when the reference has no variance.
    flip : float or None
        Mean LDR-ꟻLIP over the mask (:func:`rtcompare.metrics.masked_flip`), 0 for
        identical images, lower is better; None for effects scored in linear space
        (shadows, ao) and for scores read from JSON written before ꟻLIP.
    settings_digest : str
        :meth:`RenderSettings.digest` of the settings the GL image was rendered with.
    mask_fraction : float
        Share of the image's pixels that were scored.
    gl_timings : dict of str to float, ms
        GL per-pass timings of the render (``total`` included).
    reference_cost : dict
        What the reference cost to make (from its manifest: seconds, spp).
    score_ms : float
        Time spent computing the metrics.
    warnings : tuple of str
    maps : ScoreMaps or None
        Kept when asked for (``keep_maps``).
    """

    scene: str
    effect: str
    technique: str
    ssim: float
    psnr: float
    floor_ssim: float | None = None
    floor_psnr: float | None = None
    ceiling_ssim: float | None = None
    flip: float | None = None
    settings_digest: str = ""
    mask_fraction: float = 1.0
    gl_timings: Mapping[str, float] = field(default_factory=dict)
    reference_cost: Mapping[str, Any] = field(default_factory=dict)
    score_ms: float = 0.0
    warnings: tuple[str, ...] = ()
    maps: ScoreMaps | None = None

    @property
    def key(self) -> str:
        """``scene/effect/technique`` (the thresholds' key)."""
        return f"{self.scene}/{self.effect}/{self.technique}"

    @property
    def identical(self) -> bool:
        return math.isinf(self.psnr)

    def without_maps(self) -> "Score":
        return dataclasses.replace(self, maps=None)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict; an infinite PSNR is written as the string ``"inf"``."""
        return {
            "scene": self.scene,
            "effect": self.effect,
            "technique": self.technique,
            "ssim": _json_float(self.ssim),
            "psnr": _json_float(self.psnr),
            "floor_ssim": _json_float(self.floor_ssim),
            "floor_psnr": _json_float(self.floor_psnr),
            "ceiling_ssim": _json_float(self.ceiling_ssim),
            "flip": _json_float(self.flip),
            "settings_digest": self.settings_digest,
            "mask_fraction": self.mask_fraction,
            "gl_timings_ms": dict(self.gl_timings),
            "reference_cost": dict(self.reference_cost),
            "score_ms": round(self.score_ms, 3),
            "warnings": list(self.warnings),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Score":
        """Inverse of :meth:`to_dict` (maps are not stored)."""
        return cls(
            scene=d["scene"],
            effect=d["effect"],
            technique=d["technique"],
            ssim=_from_json_float(d["ssim"]),
            psnr=_from_json_float(d["psnr"]),
            floor_ssim=_from_json_float(d.get("floor_ssim")),
            floor_psnr=_from_json_float(d.get("floor_psnr")),
            ceiling_ssim=_from_json_float(d.get("ceiling_ssim")),
            flip=_from_json_float(d.get("flip")),
            settings_digest=d.get("settings_digest", ""),
            mask_fraction=float(d.get("mask_fraction", 1.0)),
            gl_timings=dict(d.get("gl_timings_ms", {})),
            reference_cost=dict(d.get("reference_cost", {})),
            score_ms=float(d.get("score_ms", 0.0)),
            warnings=tuple(d.get("warnings", ())),
        )


def _json_float(x: float | None) -> float | str | None:
    if x is None:
        return None
    x = float(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if math.isnan(x):
        return None
    return x


def _from_json_float(x: Any) -> float | None:
    if x is None:
        return None
    return float(x)  # float("inf") parses the string form


def _mask2d(arr: np.ndarray, name: str, shape: tuple[int, int]) -> np.ndarray:
    m = np.asarray(arr)
    if m.ndim == 3:
        m = m[:, :, 0]
    if m.shape != shape:
        raise ScoringError(f"{name}: expected a {shape[1]}×{shape[0]} mask, got shape {np.asarray(arr).shape}")
    return m > 0.5


def comparison_images(
    gl_aovs: Mapping[str, np.ndarray], reference: ReferenceLike, effect: Effect, display: DisplayParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The GL image, the reference image and the mask that ``effect`` compares.

    Parameters
    ----------
    gl_aovs : dict of str to ndarray
        GL AOVs (``GLResult.aovs``); needs ``effect.gl_aov`` and, unless the
        effect scores all pixels, ``mask``.
    reference : StoredReference-like
        The reference of ``effect.ref_aov`` (``image``, ``mask``, ``lit``).
    effect : Effect
    display : DisplayParams

    Returns
    -------
    image, reference : (H, W, C) float32
        In the effect's space (display values, or the scalar AOV as is).
    mask : (H, W) bool

    Raises
    ------
    ScoringError
        An AOV is missing or the sizes differ.
    """
    if effect.gl_aov not in gl_aovs:
        raise ScoringError(f"GL result has no {effect.gl_aov!r} AOV (needed by effect {effect.name!r}; has {', '.join(sorted(gl_aovs))})")
    gl = np.asarray(gl_aovs[effect.gl_aov], dtype=np.float32)
    ref = np.asarray(reference.image, dtype=np.float32)
    if gl.ndim == 2:
        gl = gl[:, :, None]
    if ref.ndim == 2:
        ref = ref[:, :, None]
    if gl.shape[:2] != ref.shape[:2]:
        raise ScoringError(
            f"effect {effect.name!r}: GL image is {gl.shape[1]}×{gl.shape[0]} but the reference is {ref.shape[1]}×{ref.shape[0]}"
        )
    c = effect.channels
    if gl.shape[2] < c or ref.shape[2] < c:
        raise ScoringError(f"effect {effect.name!r}: needs {c} channel(s), GL has {gl.shape[2]}, reference has {ref.shape[2]}")
    gl, ref = gl[:, :, :c], ref[:, :, :c]
    if effect.space == SPACE_DISPLAY:
        a = gl if effect.gl_is_display else display.apply(gl)
        b = display.apply(ref)
    else:
        a, b = gl, ref
    shape = gl.shape[:2]
    if effect.mask == MASK_ALL:
        mask = np.ones(shape, dtype=bool)
    else:
        if "mask" not in gl_aovs:
            raise ScoringError(f"GL result has no 'mask' AOV (needed by effect {effect.name!r})")
        mask = _mask2d(reference.mask, "reference mask", shape) & _mask2d(gl_aovs["mask"], "GL mask", shape)
        if effect.mask == MASK_GEOMETRY_LIT:
            if getattr(reference, "lit", None) is None:
                raise ScoringError(f"effect {effect.name!r}: the reference has no lit mask (lit.exr is written with the visibility reference)")
            mask &= _mask2d(reference.lit, "reference lit mask", shape)
    return np.ascontiguousarray(a, dtype=np.float32), np.ascontiguousarray(b, dtype=np.float32), mask


def score_images(
    gl_aovs: Mapping[str, np.ndarray],
    reference: ReferenceLike,
    effect: Effect | str,
    display_params: DisplayParams,
    *,
    scene: str = "",
    technique: str = "",
    settings_digest: str = "",
    gl_timings: Mapping[str, float] | None = None,
    keep_maps: bool = False,
    flip: bool = True,
) -> Score:
    """Score GL AOVs against a reference for one effect.

    Parameters
    ----------
    gl_aovs : dict of str to ndarray
        ``GLResult.aovs`` or any dict with the effect's GL AOV and ``mask``.
    reference : StoredReference-like
        ``image``, ``mask``, ``lit``, ``floor_psnr``, ``floor_ssim``, ``manifest``.
    effect : Effect or str
    display_params : DisplayParams
    scene, technique, settings_digest : str
        Recorded in the score.
    gl_timings : dict, optional
    keep_maps : bool
        Keep the images, mask, SSIM map and error map in :attr:`Score.maps`.
    flip : bool
        Compute ꟻLIP for display-space effects (about 0.1 s a 256² image); False
        leaves ``Score.flip`` None, for callers that read only SSIM and PSNR (the tuner).

    Returns
    -------
    Score

    Raises
    ------
    ScoringError, rtcompare.metrics.MetricError
        Missing AOV, size mismatch; :class:`rtcompare.metrics.EmptyMaskError` (a MetricError) for an empty mask.
    """
    eff = get_effect(effect) if isinstance(effect, str) else effect
    t0 = time.perf_counter()
    a, b, mask = comparison_images(gl_aovs, reference, eff, display_params)
    if not mask.any():
        raise metrics.EmptyMaskError(f"{scene or 'scene'}: effect {eff.name!r} has no pixel to score (its mask is empty)")
    filled = a if eff.mask == MASK_ALL else np.where(mask[:, :, None], a, b)
    ssim, smap = metrics.masked_ssim(filled, b, mask, data_range=eff.data_range, channel_axis=eff.channel_axis, full=True)
    psnr = metrics.masked_psnr(a, b, mask, data_range=eff.data_range, channel_axis=eff.channel_axis)
    want_flip, flip, fmap = flip, None, None
    if want_flip and eff.space == SPACE_DISPLAY:
        flip, fmap = metrics.masked_flip(filled, b, mask, data_range=eff.data_range, channel_axis=eff.channel_axis, full=True)
    maps = None
    if keep_maps:
        maps = ScoreMaps(
            image=a,
            reference=b,
            mask=mask,
            ssim=smap.astype(np.float32),
            abs_error=metrics.abs_error_map(a, b, channel_axis=eff.channel_axis).astype(np.float32),
            flip=fmap,
        )
    floor_psnr = _opt_float(getattr(reference, "floor_psnr", None))
    floor_ssim = _opt_float(getattr(reference, "floor_ssim", None))
    ceiling = reference_ceiling(reference, eff, display_params, mask)
    warnings = []
    target = floor_target(reference)
    if floor_psnr is not None and floor_psnr < target:
        warnings.append(f"{scene}: reference {eff.ref_aov} noise floor {floor_psnr:.1f} dB is under its {target:g} dB target")
    return Score(
        scene=scene,
        effect=eff.name,
        technique=technique,
        ssim=ssim,
        psnr=psnr,
        floor_ssim=floor_ssim,
        floor_psnr=floor_psnr,
        ceiling_ssim=ceiling,
        flip=flip,
        settings_digest=settings_digest,
        mask_fraction=float(mask.mean()),
        gl_timings=dict(gl_timings or {}),
        reference_cost=reference_cost(reference),
        score_ms=(time.perf_counter() - t0) * 1e3,
        warnings=tuple(warnings),
        maps=maps,
    )


#: (ids of the reference image and variance, effect, display, mask digest) -> ((image, variance) kept alive, ceiling).
_CEILINGS: dict[tuple, tuple[tuple, float | None]] = {}
_CEILINGS_MAX = 64


def metric_variance(reference: ReferenceLike, effect: Effect, display: DisplayParams) -> np.ndarray | None:
    """(H, W, C) float64 per-pixel variance of the reference in the effect's metric space, or None.

    Display values: the variance is carried through the display transform by its secant
    over ±σ, (f(x + σ) − f(x − σ))² / 4, which is f'(x)²·σ² where f is smooth and goes to
    0 where f clips (a clipped pixel is exact on display).
    """
    var = getattr(reference, "variance", None)
    if var is None:
        return None
    v = np.asarray(var, dtype=np.float64)
    if v.ndim == 2:
        v = v[:, :, None]
    c = effect.channels
    v = np.maximum(v[:, :, :c], 0.0)
    if effect.space != SPACE_DISPLAY:
        return v
    x = np.asarray(reference.image, dtype=np.float64)
    x = (x[:, :, None] if x.ndim == 2 else x)[:, :, :c]
    sd = np.sqrt(v)
    hi = display.apply(x + sd).astype(np.float64)
    lo = display.apply(np.maximum(x - sd, 0.0)).astype(np.float64)
    return (hi - lo) ** 2 / 4.0


def reference_ceiling(reference: ReferenceLike, effect: Effect, display: DisplayParams, mask: np.ndarray) -> float | None:
    """:func:`rtcompare.metrics.ssim_ceiling` of ``reference`` for ``effect`` over ``mask`` (cached).

    Pixels outside the mask are copied from the reference into the scored image, so they
    carry no noise; None when the reference has no variance.
    """
    img = reference.image
    var = getattr(reference, "variance", None)
    key = (id(img), id(var), effect.name, repr(display), hash(np.packbits(mask).tobytes()))
    hit = _CEILINGS.get(key)
    if hit is not None and hit[0][0] is img and hit[0][1] is var:
        return hit[1]
    v = metric_variance(reference, effect, display)
    if v is None:
        ceiling = None
    else:
        x = np.asarray(img, dtype=np.float64)
        x = (x[:, :, None] if x.ndim == 2 else x)[:, :, : effect.channels]
        y = display.apply(x) if effect.space == SPACE_DISPLAY else x
        if effect.mask != MASK_ALL:
            v = np.where(mask[:, :, None], v, 0.0)
        ceiling = metrics.ssim_ceiling(y, v, mask, data_range=effect.data_range, channel_axis=effect.channel_axis)
    if len(_CEILINGS) >= _CEILINGS_MAX:
        _CEILINGS.clear()
    _CEILINGS[key] = ((img, var), ceiling)
    return ceiling


def floor_target(reference: Any) -> float:
    """The noise-floor target the reference was rendered for (its manifest's ``target_db``; 45 dB by default)."""
    manifest = getattr(reference, "manifest", None) or {}
    t = _opt_float(manifest.get("target_db")) if isinstance(manifest, Mapping) else None
    return FLOOR_TARGET_PSNR if t is None else t


def _opt_float(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


_COST_KEYS = ("seconds", "render_time_s", "spp", "sampler", "variant", "floor_space", "target_db", "target_met")


def reference_cost(reference: ReferenceLike) -> dict[str, Any]:
    """What a reference cost to render, from its manifest (render time, spp, sampler).

    The manifest may keep these per AOV (``manifest["aovs"][aov]``) or at the
    top level; both are read, the per-AOV entry winning.
    """
    manifest = getattr(reference, "manifest", None) or {}
    out: dict[str, Any] = {}
    sources: list[Mapping[str, Any]] = [manifest]
    aov = getattr(reference, "aov", None)
    per_aov = manifest.get("aovs") if isinstance(manifest, Mapping) else None
    if isinstance(per_aov, Mapping) and aov in per_aov and isinstance(per_aov[aov], Mapping):
        sources.append(per_aov[aov])
    for src in sources:
        for k in _COST_KEYS:
            v = src.get(k)
            if isinstance(v, (int, float, str)):
                out[k] = v
    return out


# --------------------------------------------------------------------------- planning


@dataclass(frozen=True)
class RenderJob:
    """One GL render and the (effect, technique) pairs it serves.

    Attributes
    ----------
    settings : RenderSettings
    digest : str
    pairs : tuple of (Effect, Technique)
    """

    settings: RenderSettings
    digest: str
    pairs: tuple[tuple[Effect, Technique], ...]


def select(effect: str | None = None, technique: str | None = None, effects: Sequence[Effect] = EFFECTS) -> list[tuple[Effect, Technique]]:
    """The (effect, technique) pairs to score; ``None`` means all.

    A technique without an effect selects every effect that has it.

    Raises
    ------
    rtcompare.effects.EffectError
        Unknown effect, or no effect has the technique.
    """
    chosen = [get_effect(effect)] if effect else list(effects)
    pairs = []
    for e in chosen:
        if technique is None:
            pairs.extend((e, t) for t in e.techniques)
        elif technique in e.technique_names or effect:
            pairs.append((e, e.technique(technique)))
    if not pairs:
        from .effects import EffectError

        names = sorted({t.name for e in chosen for t in e.techniques})
        raise EffectError(f"no effect has technique {technique!r} (techniques: {', '.join(names)})")
    return pairs


def plan(pairs: Iterable[tuple[Effect, Technique]], profile: RenderSettings) -> list[RenderJob]:
    """Group (effect, technique) pairs by the settings they render with, so each is rendered once.

    The pcss render serves ``shadows/pcss``, ``direct/pcss``, ``full/pcss`` and,
    when the profile's shadow technique is pcss, every ``default`` technique too.
    """
    jobs: dict[str, tuple[RenderSettings, list]] = {}
    for eff, tech in pairs:
        s = tech.apply(profile)
        d = s.digest()
        jobs.setdefault(d, (s, []))[1].append((eff, tech))
    return [RenderJob(s, d, tuple(p)) for d, (s, p) in jobs.items()]


# --------------------------------------------------------------------------- wired up


# The three seams to the other parts, looked up at call time (tests replace them).


def default_store() -> Any:
    """``rtcompare.reference.store.ReferenceStore`` of the committed ``references/``."""
    from .reference import store

    root = store.repository_references() if hasattr(store, "repository_references") else Path("references")
    return store.ReferenceStore(root)


def store_at(root: str | Path) -> Any:
    """A ``ReferenceStore`` rooted at ``root`` (``--references DIR``); ReferenceStoreError if it is not a folder."""
    root = Path(root)
    if not root.is_dir():
        raise ReferenceStoreError(f"{root}: no such reference folder")
    from .reference.store import ReferenceStore

    return ReferenceStore(root)


def default_renderer_factory() -> Callable[[Any], Any]:
    """``rtcompare.gl.Renderer``: ``Renderer(scene)`` is a context manager with ``render(settings, w, h)``."""
    from .gl import Renderer

    return Renderer


def default_scene_loader() -> Callable[[Any], Any]:
    """``rtcompare.scene.load_scene`` (a built-in name or a USD path)."""
    from .scene import load_scene

    return load_scene


def with_rig(loader: Callable[..., Any], rig: str) -> Callable[[Any], Any]:
    """``loader`` with the evaluation rig ``rig`` (``auto``, the loader's default, changes nothing)."""
    return loader if rig == "auto" else functools.partial(loader, rig=rig)


def with_subdiv_level(loader: Callable[..., Any], level: int) -> Callable[[Any], Any]:
    """``loader`` refining subdivision surfaces ``level`` times (the default level changes nothing)."""
    from .cli_options import DEFAULT_SUBDIV_LEVEL

    return loader if level == DEFAULT_SUBDIV_LEVEL else functools.partial(loader, subdiv_level=level)


def rebuild_command(scene: Any, aov: str | None = None, *, force: bool = False, root: str | Path | None = None) -> str:
    """The command that (re)builds ``aov`` of ``scene``: ``rtcompare references build SCENE --aov AOV``.

    Parameters
    ----------
    scene : Scene or str
        A scene (a built-in or ../shared scene is named, any other by its file's
        path, which ``references build`` needs) or a name as it is.
    aov : str, optional
        None: every AOV.
    force : bool
        Add ``--force`` (a corrupt file: ``references build`` keeps what its manifest calls up to date).
    root : path, optional
        A store other than the repository's ``references/``: add ``--root ROOT``.
    """
    from .reference.store import rebuild_command as store_command

    cmd = store_command(_scene_arg(scene), aov, force=force)
    if root is not None and not _is_default_root(root):
        cmd += f" --root {shlex.quote(str(root))}"
    # a non-default --rig / --subdiv-level is part of what the reference was keyed on
    for arg in getattr(scene, "load_args", ()):
        cmd += f" {shlex.quote(arg)}"
    return cmd


def _scene_arg(scene: Any) -> str:
    if isinstance(scene, str):
        return shlex.quote(scene)
    from .scene.builtin import BUILTIN_SCENES, shared_scene_paths

    name, source = scene.name, str(getattr(scene, "source", "") or "")
    if name in BUILTIN_SCENES or not source or name in shared_scene_paths():
        return shlex.quote(name)
    return shlex.quote(source)  # `references build` finds a user's file only by its path


def _is_default_root(root: str | Path) -> bool:
    from .reference.store import repository_references

    try:
        return Path(root).resolve() == repository_references().resolve()
    except OSError:
        return False


def check_reference(store: Any, scene: Any, settings: RenderSettings, aov: str) -> None:
    """Raise :class:`ReferenceStoreError` unless the reference of ``aov`` is up to date.

    The error names the file and the command that rebuilds it, and carries them
    as attributes for callers that go on without it (the report, ``score``):
    ``.status`` (the store's: ``"missing"``, ``"stale"``, ``"corrupt"``...),
    ``.path`` and ``.command`` (``rtcompare references build SCENE --aov AOV``,
    plus ``--force`` for a corrupt file and ``--root DIR`` for a store other
    than the repository's).
    """
    if hasattr(store, "check"):  # ReferenceStore.check also says why
        status, reason = store.check(scene, settings, aov)
    else:
        status, reason = store.status(scene, settings, aov=aov), ""
    if status == "ok":
        return
    root = Path(getattr(store, "root", "references"))
    path = root / scene.name / f"{aov}.exr"
    command = rebuild_command(scene, aov, force=status == "corrupt", root=root)
    if reason.startswith(str(path)):  # the store's reason already names the file first
        head = f"{reason} (reference {status})"
    else:
        head = f"{path}: reference is {status}" + (f" ({reason})" if reason else "")
    raise ReferenceStoreError(f"{head}; rebuild it with: {command}", status=status, path=str(path), command=command)


def _load_error(exc: ReferenceStoreError, store: Any, scene: Any, aov: str) -> ReferenceStoreError:
    """``exc`` from ``store.load`` with its status, path and command made exact for this store.

    A file that passed the check but cannot be read is corrupt (when the store
    left the status empty). The command is :func:`rebuild_command`'s, which also
    names a store other than the repository's (``--root``) and a user's scene by
    its path: the store only knows the scene's name.
    """
    root = Path(getattr(store, "root", "references"))
    if not exc.status:
        exc.status = "corrupt"
    if not exc.path:
        exc.path = str(root / scene.name / f"{aov}.exr")
    exc.command = rebuild_command(scene, aov, force=exc.status == "corrupt", root=root)
    return exc


# --------------------------------------------------------------------------- partial results

#: ``Skipped.status`` of a pair whose mask has no pixel (the reference itself is fine).
EMPTY_MASK = "empty_mask"
#: ``Skipped.status`` of a pair whose GL result and reference do not fit together (a ScoringError or MetricError).
UNSCORABLE = "unscorable"
#: ``Skipped.status`` of a scene whose file could not be loaded.
SCENE_ERROR = "scene_error"
EMPTY_MASK_REASON = "no pixel to score (its mask is empty: e.g. no light in the stage)"


@dataclass(frozen=True)
class Skipped:
    """A (scene, effect, technique) that was not scored, and why.

    Attributes
    ----------
    scene : str
    effect, technique : str or None
        None: every effect / technique of the scene (the scene did not load, or
        it has no reference at all).
    reason : str
        What is wrong, naming the file (without the rebuild command).
    status : str
        The reference's status (``"missing"``, ``"stale"``, ``"corrupt"``),
        :data:`EMPTY_MASK` or :data:`SCENE_ERROR`.
    command : str
        The command that fixes it ('' when none does: an empty mask, a broken scene file).
    """

    scene: str
    effect: str | None
    technique: str | None
    reason: str
    status: str
    command: str = ""

    @property
    def key(self) -> str:
        return f"{self.scene}/{self.effect or '*'}/{self.technique or '*'}"

    def to_dict(self) -> dict[str, Any]:
        return {"scene": self.scene, "effect": self.effect, "technique": self.technique, "reason": self.reason, "status": self.status, "command": self.command}

    @classmethod
    def for_reference(cls, scene: str, effect: str | None, technique: str | None, exc: ReferenceStoreError) -> "Skipped":
        """From a :class:`ReferenceStoreError` (of :func:`check_reference` or ``store.load``)."""
        command = getattr(exc, "command", "") or ""
        return cls(scene, effect, technique, _reason(str(exc), command), getattr(exc, "status", "") or "unreadable", command)

    @classmethod
    def empty_mask(cls, scene: str, effect: str, technique: str) -> "Skipped":
        return cls(scene, effect, technique, EMPTY_MASK_REASON, EMPTY_MASK)


def _reason(message: str, command: str) -> str:
    """``message`` without its trailing "; rebuild it with: ..." when the command is kept apart."""
    cut = message.rfind("; rebuild") if command else -1
    return message[:cut] if cut > 0 else message


def summary_lines(skipped: Sequence[Skipped], scored: int, *, what: str = "score") -> list[str]:
    """The stderr summary of a partial run: one line per (scene, reason, command), then the counts.

    Parameters
    ----------
    skipped : sequence of Skipped
    scored : int
        How many scores the run did produce.
    what : str
        What the run produced ("score", "report"), for the last line.
    """
    groups: dict[tuple[str, str, str], list[Skipped]] = {}
    for sk in skipped:
        groups.setdefault((sk.scene, sk.reason, sk.command), []).append(sk)
    lines = []
    for (scene, reason, command), items in groups.items():
        pairs = ", ".join("all effects" if sk.effect is None else f"{sk.effect}/{sk.technique}" for sk in items)
        line = f"rtcompare: skipped {scene} {pairs}: {reason}"
        if command:
            line += f"; rebuild it with: {command}"
        lines.append(line)
    whole = sum(sk.effect is None for sk in skipped)
    n = len(skipped) - whole
    counts = [f"{n} (scene, effect, technique) skipped"] + ([f"{whole} whole scene(s) skipped"] if whole else [])
    lines.append(f"rtcompare: {', '.join(counts)}, {scored} scored: the {what} is partial (exit status 1)")
    return lines


def reference_backends(references: Iterable[Any]) -> list[dict[str, str]]:
    """The distinct Mitsuba (variant, version) pairs the references' manifests name, in first-seen order."""
    seen: dict[tuple[str, str], dict[str, str]] = {}
    for ref in references:
        man = getattr(ref, "manifest", None) or {}
        if not isinstance(man, Mapping):
            continue
        variant, version = man.get("variant"), man.get("mitsuba_version")
        if variant or version:
            key = (str(variant or ""), str(version or ""))
            seen.setdefault(key, {"renderer": "mitsuba", "variant": key[0], "mitsuba_version": key[1]})
    return list(seen.values())


class SceneScorer:
    """Scores one scene for many (effect, technique) pairs.

    Each distinct settings is rendered once (:func:`plan`), each reference AOV
    is loaded once, and the GL renderer is the caller's (one ``Renderer`` per
    scene, many settings).

    Parameters
    ----------
    scene : rtcompare.scene.Scene
    renderer : object with ``render(settings, width, height) -> GLResult``
    store : ReferenceStore-like (``load(scene_name, aov)``, ``status(scene, settings, aov=)``)
    """

    def __init__(self, scene: Any, renderer: Any, store: Any) -> None:
        self.scene = scene
        self.renderer = renderer
        self.store = store
        self._refs: dict[str, Any] = {}
        self._ref_errors: dict[str, ReferenceStoreError] = {}
        self.gl_warnings: list[str] = []

    def reference(self, aov: str, settings: RenderSettings) -> Any:
        """The stored reference of ``aov`` (checked for staleness against ``settings``; cached).

        Raises
        ------
        ReferenceStoreError
            Missing, stale, corrupt or unreadable, with ``.status``, ``.path`` and
            ``.command`` filled (:func:`check_reference`); a failure is cached too,
            so that each reference is checked and read once.
        """
        key = f"{aov}|{sorted(settings.reference_key().items())}"
        if key in self._ref_errors:
            raise self._ref_errors[key]
        if key not in self._refs:
            try:
                check_reference(self.store, self.scene, settings, aov)
                try:
                    ref = self.store.load(self.scene.name, aov)
                except ReferenceStoreError as exc:
                    raise _load_error(exc, self.store, self.scene, aov)
            except ReferenceStoreError as exc:
                self._ref_errors[key] = exc
                raise
            self._refs[key] = ref
        return self._refs[key]

    @property
    def loaded_references(self) -> list[Any]:
        """The references read so far (for their manifests: the Mitsuba variant and version)."""
        return list(self._refs.values())

    def resolution(self, aov: str, settings: RenderSettings) -> tuple[int, int]:
        """(width, height) of the stored reference: GL renders at the reference's size."""
        img = self.reference(aov, settings).image
        return int(img.shape[1]), int(img.shape[0])

    def usable(self, job: RenderJob) -> tuple[RenderJob | None, list[Skipped]]:
        """``job`` cut down to the pairs whose reference is up to date and readable, and the pairs it dropped.

        Returns
        -------
        job : RenderJob or None
            None when no pair is left (nothing to render).
        skipped : list of Skipped
        """
        keep, skipped = [], []
        for eff, tech in job.pairs:
            try:
                self.reference(eff.ref_aov, job.settings)
            except ReferenceStoreError as exc:
                skipped.append(Skipped.for_reference(self.scene.name, eff.name, tech.name, exc))
                continue
            keep.append((eff, tech))
        return (RenderJob(job.settings, job.digest, tuple(keep)) if keep else None), skipped

    def render(self, job: RenderJob, width: int, height: int) -> Any:
        """Render ``job.settings``: only the AOVs its pairs score (and the mask) when the renderer takes ``aovs=``."""
        try:  # the renderer may be swapped (scorer.renderer = ...), so asked each time (microseconds)
            takes_aovs = "aovs" in inspect.signature(self.renderer.render).parameters
        except (TypeError, ValueError):
            takes_aovs = False
        if takes_aovs:
            names = tuple(dict.fromkeys([eff.gl_aov for eff, _ in job.pairs] + ["mask"]))
            result = self.renderer.render(job.settings, width, height, aovs=names)
        else:
            result = self.renderer.render(job.settings, width, height)
        for w in getattr(result, "warnings", ()):
            if w not in self.gl_warnings:
                self.gl_warnings.append(w)
        return result

    def score_job(self, job: RenderJob, *, keep_maps: bool = False, result: Any = None, skipped: list[Skipped] | None = None,
                  flip: bool = True) -> tuple[list[Score], Any]:
        """Render ``job`` (unless ``result`` is given) and score every pair it serves (``flip``: as :func:`score_images`).

        With a ``skipped`` list, a pair that cannot be scored (an empty mask; a
        GL result and reference that do not fit) is appended to it instead of
        raising, and the other pairs are still scored.
        """
        refs = {eff.ref_aov: self.reference(eff.ref_aov, job.settings) for eff, _ in job.pairs}
        if result is None:
            first = next(iter(refs.values()))
            result = self.render(job, int(first.image.shape[1]), int(first.image.shape[0]))
        display = DisplayParams.for_scene(self.scene, job.settings)
        scores = []
        # One render often serves an effect twice ("default" and the named technique it
        # equals): same images, same reference, so the same score (ꟻLIP costs ~0.35 s a 512² image).
        by_effect: dict[str, Score] = {}
        for eff, tech in job.pairs:
            if eff.name in by_effect:
                scores.append(dataclasses.replace(by_effect[eff.name], technique=tech.name))
                continue
            try:
                scores.append(
                    score_images(
                        result.aovs,
                        refs[eff.ref_aov],
                        eff,
                        display,
                        scene=self.scene.name,
                        technique=tech.name,
                        settings_digest=job.digest,
                        gl_timings=getattr(result, "timings", {}),
                        keep_maps=keep_maps,
                        flip=flip,
                    )
                )
                by_effect[eff.name] = scores[-1]
            except (ScoringError, metrics.MetricError) as exc:
                if skipped is None:
                    raise
                skipped.append(unscorable(self.scene.name, eff.name, tech.name, exc))
        return scores, result

    def score_pairs(self, pairs: Iterable[tuple[Effect, Technique]], profile: RenderSettings, *, keep_maps: bool = False, on_render: Callable[[RenderJob], None] | None = None) -> list[Score]:
        """Score every pair (in the given order), rendering each distinct settings once.

        Raises on the first reference that is not up to date (the threshold
        checks want that); :meth:`score_available` goes on without it.
        """
        pairs = list(pairs)
        out: dict[tuple[str, str], Score] = {}
        for job in plan(pairs, profile):
            scores, _ = self.score_job(job, keep_maps=keep_maps)
            for s in scores:
                out[(s.effect, s.technique)] = s
            if on_render is not None:
                on_render(job)
        return [out[(e.name, t.name)] for e, t in pairs]

    def score_available(
        self, pairs: Iterable[tuple[Effect, Technique]], profile: RenderSettings, *, keep_maps: bool = False, on_render: Callable[[RenderJob], None] | None = None
    ) -> tuple[list[Score], list[Skipped]]:
        """Score every pair that can be scored; say why for the others.

        A settings none of whose pairs has a usable reference is not rendered.

        Returns
        -------
        scores : list of Score
            In the order of ``pairs``.
        skipped : list of Skipped
            In the order of ``pairs``.
        """
        pairs = list(pairs)
        scores: dict[tuple[str, str], Score] = {}
        skipped: dict[tuple[str, str], Skipped] = {}
        for job in plan(pairs, profile):
            ok, dropped = self.usable(job)
            if ok is not None:
                more: list[Skipped] = []
                got, _ = self.score_job(ok, keep_maps=keep_maps, skipped=more)
                dropped += more
                scores.update(((s.effect, s.technique), s) for s in got)
                if on_render is not None:
                    on_render(job)
            skipped.update(((sk.effect, sk.technique), sk) for sk in dropped)
        order = [(e.name, t.name) for e, t in pairs]
        return [scores[k] for k in order if k in scores], [skipped[k] for k in order if k in skipped]


def unscorable(scene: str, effect: str, technique: str, exc: Exception) -> Skipped:
    """The :class:`Skipped` of a pair whose metrics raised: an empty mask, or images that do not fit."""
    if isinstance(exc, metrics.EmptyMaskError):
        return Skipped.empty_mask(scene, effect, technique)
    return Skipped(scene, effect, technique, str(exc), UNSCORABLE)


def _load(scene: Any) -> Any:
    if isinstance(scene, (str, Path)):
        return default_scene_loader()(scene)
    return scene


def score_scene(
    scene: Any,
    effect: Effect | str,
    technique: Technique | str,
    settings: RenderSettings | None = None,
    *,
    store: Any = None,
    renderer: Any = None,
    keep_maps: bool = False,
) -> Score:
    """Render ``scene`` with ``technique`` and score ``effect`` against its committed reference.

    Parameters
    ----------
    scene : Scene, or a built-in name or USD path
    effect : Effect or str
    technique : Technique or str
    settings : RenderSettings, optional
        The profile the technique is applied on (defaults).
    store : ReferenceStore, optional
        ``ReferenceStore()`` (``references/``) by default.
    renderer : rtcompare.gl.Renderer, optional
        An open renderer for this scene; one is opened (and released) otherwise.
    keep_maps : bool

    Returns
    -------
    Score

    Raises
    ------
    ReferenceStoreError
        The reference is missing or stale (the message names the rebuild command).
    """
    scene = _load(scene)
    eff = get_effect(effect) if isinstance(effect, str) else effect
    tech = eff.technique(technique) if isinstance(technique, str) else technique
    profile = settings if settings is not None else RenderSettings()
    store = store if store is not None else default_store()
    job = plan([(eff, tech)], profile)[0]
    if renderer is not None:
        return SceneScorer(scene, renderer, store).score_job(job, keep_maps=keep_maps)[0][0]
    scorer = SceneScorer(scene, None, store)
    scorer.reference(eff.ref_aov, job.settings)  # fail on a stale reference before opening a GL context
    with default_renderer_factory()(scene) as r:
        scorer.renderer = r
        return scorer.score_job(job, keep_maps=keep_maps)[0][0]


def score(
    scene: Any,
    effect: str = "full",
    technique: str = "default",
    settings: RenderSettings | str | Path | None = None,
    *,
    store: Any = None,
    keep_maps: bool = False,
) -> Score:
    """Public one-call API: ``rtcompare.score("box_on_plane", "shadows", "pcss")``.

    ``settings`` may be a :class:`RenderSettings` or the path of a TOML profile.
    See :func:`score_scene`.
    """
    if isinstance(settings, (str, Path)):
        settings = RenderSettings.load(settings)
    return score_scene(scene, effect, technique, settings, store=store, keep_maps=keep_maps)
