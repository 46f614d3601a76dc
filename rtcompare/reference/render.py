"""The pixel-centre render loop, the two-halves noise floor and adaptive sampling.

One loop serves every AOV: lane ``i`` of a pass is sample ``i % n`` of pixel ``i // n``
(n samples per pixel per pass, pixel-major so that ``dr.scatter_add(...,
mode=Local)`` can reduce neighbouring lanes before the atomic add), its primary ray
goes through the pixel centre exactly like the rasterizer's, and the samples buy
effect samples only (light, hemisphere and BSDF directions). Passes keep each
wavefront under :data:`MAX_LANES`; the sampler is seeded once for the total sample
count and ``advance()``-d between passes, so a stratified sampler stratifies over
all of a half's samples.

A reference is two independent halves (seeds ``2·seed`` and ``2·seed + 1``): the
image is their mean, the floor PSNR(half₁, half₂) + 6.02 dB, the variance
(half₁ − half₂)²/4 (see :mod:`rtcompare.reference.noise`). Without an explicit
``spp``, a pilot batch of :data:`PILOT_SPP` samples is measured and further
independent batches (new seeds, :func:`batch_seed`) are added, each sized from the
measured convergence rate, until the floor reaches :data:`TARGETS_DB` (and the spp
:data:`MIN_SPP`), or :data:`MAX_SPP` or the time budget stops it. Every sample is
kept: each half is the spp-weighted mean of its batches. Every batch is recorded in
:attr:`ReferenceResult.history`.

Metric space for the floor: ``visibility`` and ``ao`` as they are (data range 1);
``shading``, ``direct`` and ``color`` on display values
(``rtcompare.color.DisplayParams``: the camera's exposure plus
``settings.shading.exposure``), as the effects score them. Pixels: the effect's mask,
i.e. coverage (``mask``), coverage ∧ ``lit`` for visibility, every pixel for color.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..color import DisplayParams
from ..errors import SettingsError
from ..scene.model import Scene
from ..settings import RenderSettings
from . import estimators as est
from .backend import init_mitsuba, mitsuba_version
from .convert import MitsubaScenes, to_mitsuba
from .noise import convergence_rate, noise_floor, spp_for_target, variance_of_mean

AOVS = ("visibility", "ao", "shading", "direct", "color")
# Version of each AOV's estimator, part of the reference key: bump one in the same commit as
# a change to that estimator (or to the Scene -> Mitsuba conversion it uses) that alters its
# images, and its references read as stale ("estimator 1 -> 2").
ESTIMATOR_VERSIONS = {"visibility": 1, "ao": 1, "shading": 1, "direct": 1, "color": 1}
CHANNELS = {"visibility": 1, "ao": 1, "shading": 3, "direct": 3, "color": 3}
DISPLAY_AOVS = frozenset({"shading", "direct", "color"})
TARGETS_DB = {"visibility": 60.0, "ao": 60.0, "shading": 55.0, "direct": 55.0, "color": 42.0}
# Total samples per pixel (both halves) at most, when chosen adaptively.
MAX_SPP = {"visibility": 8192, "ao": 8192, "shading": 8192, "direct": 8192, "color": 2048}
PILOT_SPP = 32  # total, both halves
# At least this many samples (total) even when the floor is met sooner: a colour reference
# that meets 42 dB at 32 spp still shows visible noise (SSIM between halves ≈ 0.87).
MIN_SPP = {"color": 128}
# Adaptive sampling adds independent batches (new seeds) until the floor is reached and
# keeps every sample: the reference is the spp-weighted mean of its batches.
MAX_BATCHES = 16
# Floor gain per doubling of spp assumed after the pilot (measured afterwards): stratified
# samplers converge faster than 1/spp on the smooth parts of an image (the pilot-to-288 spp
# step of a 512² AO gained 4.4 dB per doubling with multijitter).
FIRST_RATE_DB = {"multijitter": 4.0, "stratified": 4.0, "ldsampler": 4.0, "independent": 3.01}
TARGET_MARGIN_DB = 0.5
MAX_LANES = 1 << 22
PATH_MAX_DEPTH = 8
DEFAULT_SAMPLER = "multijitter"
SAMPLERS = ("multijitter", "ldsampler", "stratified", "independent")
# lit = unshadowed irradiance > LIT_EPSILON × its 99th percentile over the covered pixels.
LIT_EPSILON = 1.0e-3


@dataclass
class ReferenceResult:
    """A rendered reference AOV.

    Attributes
    ----------
    aov : str
    image : (H, W, C) float32
        Linear (radiance for shading/direct/color, W m⁻² sr⁻¹; [0, 1] for visibility/ao).
    variance : (H, W, C) float32
        Unbiased per-pixel variance of ``image`` (one degree of freedom).
    mask : (H, W, 1) float32
        Geometry coverage of the pixel-centre rays (0 or 1).
    lit : (H, W, 1) float32 or None
        Unshadowed irradiance > ε (visibility only).
    half1, half2 : (H, W, C) float32
        The two independent halves (``image`` is their mean, or ΣS/ΣU for visibility).
    floor_psnr : float, dB
    floor_ssim : float
    target_db : float
    spp : int
        Total samples per pixel (both halves).
    seed : int
    sampler : str
    seconds : float
        Wall time of every attempt together.
    history : list of dict
        One entry per attempt: spp, floor_psnr, floor_ssim, seconds.
    integrator : dict
        What produced the AOV (estimator, max depth, ...).
    """

    aov: str
    image: np.ndarray
    variance: np.ndarray
    mask: np.ndarray
    lit: np.ndarray | None
    half1: np.ndarray
    half2: np.ndarray
    floor_psnr: float
    floor_ssim: float
    target_db: float
    spp: int
    seed: int
    sampler: str
    seconds: float
    width: int
    height: int
    variant: str
    mitsuba_version: str
    history: list = field(default_factory=list)
    integrator: dict = field(default_factory=dict)
    warnings: tuple = ()

    @property
    def target_met(self) -> bool:
        return bool(self.floor_psnr >= self.target_db)


def _check_aov(aov: str) -> None:
    if aov not in AOVS:
        raise SettingsError(f"aov: unknown reference AOV {aov!r} (expected one of {', '.join(AOVS)})")


def half_spp(sampler: str, want: int) -> int:
    """Samples per pixel of one half that ``sampler`` accepts as they are, at least ``want``.

    multijitter and stratified stratify a k×k grid; ldsampler needs a power of two;
    independent takes any count.
    """
    want = max(1, int(want))
    if sampler in ("multijitter", "stratified"):
        k = math.isqrt(want - 1) + 1
        return k * k
    if sampler == "ldsampler":
        return 1 << math.ceil(math.log2(want))
    return want


def _spp_per_pass(spp_half: int, pixels: int) -> int:
    limit = max(1, MAX_LANES // pixels)
    best = 1
    for k in range(1, min(spp_half, limit) + 1):
        if spp_half % k == 0:
            best = k
    return best


def render_half(ms: MitsubaScenes, aov: str, spp: int, seed: int, settings: RenderSettings, *, sampler: str = DEFAULT_SAMPLER, max_depth: int = PATH_MAX_DEPTH, on_pass: Callable[[int], None] | None = None, custom: bool | None = None) -> dict[str, np.ndarray]:
    """One independent estimate with ``spp`` samples per pixel.

    ``custom`` selects our own ``direct`` / ``path`` estimators instead of Mitsuba's
    (default: when the scene has cut-outs, whose shadows Mitsuba's shadow rays miss).

    Returns
    -------
    dict of (H, W, C) float32 per-pixel means: ``mask`` and, by AOV, ``ao``;
    ``shadowed`` + ``unshadowed`` (visibility); ``shading``; ``radiance`` (direct, color).
    """
    import drjit as dr
    import mitsuba as mi

    _check_aov(aov)
    w, h = ms.width, ms.height
    pixels = w * h
    smp = mi.load_dict({"type": sampler, "sample_count": half_spp(sampler, spp)})
    spp = int(smp.sample_count())
    per_pass = _spp_per_pass(spp, pixels)
    passes = spp // per_pass
    lanes = pixels * per_pass
    smp.set_samples_per_wavefront(per_pass)
    smp.seed(seed, lanes)

    if custom is None:
        custom = ms.has_cutouts
    # A scene lit by its dome alone has nothing for the light-sampling estimators to sample.
    no_lights = len(ms.lights.emitters()) == 0
    integrator = environment = native_scene = None
    if custom:
        pass
    elif aov == "direct":
        integrator = mi.load_dict({"type": "direct"})
        native_scene = ms.direct
    elif aov == "color":
        integrator = mi.load_dict({"type": "path", "max_depth": int(max_depth)})
        native_scene = ms.full
        environment = native_scene.environment()

    acc: dict[str, tuple[object, int]] = {}
    # Every sample of a pixel shares its pixel-centre primary ray: trace it once per pixel
    # (full surface interactions cost more than the effect rays) and gather it per lane.
    pix = dr.arange(mi.UInt32, pixels)
    pos_pix = mi.Point2f((mi.Float(pix % w) + 0.5) / w, (mi.Float(pix // w) + 0.5) / h)
    ray_pix, _ = ms.sensor.sample_ray(0.0, 0.5, pos_pix, mi.Point2f(0.5, 0.5))
    si_pix = est.first_hit(ms.geometry, ray_pix, ms.has_cutouts)
    start_pix = est.native_ray(si_pix, ray_pix, native_scene) if native_scene is not None else ray_pix
    dr.eval(ray_pix, si_pix, start_pix)
    idx = dr.arange(mi.UInt32, lanes)
    pixel = idx // per_pass
    for p in range(passes):
        ray = dr.gather(mi.Ray3f, ray_pix, pixel)
        si = dr.gather(mi.SurfaceInteraction3f, si_pix, pixel)
        start = dr.gather(mi.Ray3f, start_pix, pixel) if native_scene is not None else None
        active = si.is_valid()
        outs: dict = {"mask": dr.select(active, 1.0, 0.0)}
        if no_lights and aov in ("visibility", "shading", "direct"):
            zero = dr.zeros(mi.Float, lanes)
            outs.update({"shadowed": zero, "unshadowed": zero} if aov == "visibility" else {"shading" if aov == "shading" else "radiance": mi.Color3f(zero)})
        elif aov == "visibility":
            outs.update(est.visibility(ms, si, ray, smp, active))
        elif aov == "ao":
            outs.update(est.ao(ms, si, ray, smp, active, settings.ao.radius))
        elif aov == "shading":
            outs.update(est.shading(ms, si, ray, smp, active))
        elif aov == "direct" and custom:
            outs.update(est.direct_custom(ms, si, ray, smp, active))
        elif aov == "color" and custom:
            outs.update(est.path_custom(ms, si, ray, smp, dr.full(mi.Bool, True, lanes), max_depth))
        else:
            outs.update(est.native(integrator, native_scene, si, ray, smp, dr.full(mi.Bool, True, lanes), environment, start))
        for name, value in outs.items():
            comps = [value] if isinstance(value, mi.Float) else [value[c] for c in range(3)]
            if name not in acc:
                acc[name] = (dr.zeros(mi.Float, pixels * len(comps)), len(comps))
            target, nc = acc[name]
            for c, comp in enumerate(comps):
                dr.scatter_add(target, comp, pixel * nc + c, mode=dr.ReduceMode.Local)
        smp.schedule_state()
        dr.eval([a for a, _ in acc.values()])
        # The LLVM backend runs kernels asynchronously: without waiting here the loop queues
        # every pass at once, the progress bar runs ahead, and Ctrl-C (delivered between
        # Python bytecodes) waits for the whole render (18 s at 512², 4096 spp). Same images.
        dr.sync_thread()
        smp.advance()
        if on_pass is not None:
            on_pass(per_pass)
    return {name: (np.array(a, dtype=np.float32).reshape(h, w, nc) / spp) for name, (a, nc) in acc.items()}


def display(image: np.ndarray, scene: Scene, settings: RenderSettings) -> np.ndarray:
    """Display values of a linear colour AOV, as the effects score them."""
    return DisplayParams.for_scene(scene, settings).apply(image)


def _lit(unshadowed: np.ndarray, mask: np.ndarray) -> np.ndarray:
    covered = unshadowed[mask[:, :, 0] > 0.5]
    scale = float(np.percentile(covered, 99)) if covered.size else 0.0
    eps = LIT_EPSILON * scale if scale > 0 else np.inf
    return ((unshadowed > eps) & (mask > 0.5)).astype(np.float32)


def _ratio(s: np.ndarray, u: np.ndarray, lit: np.ndarray) -> np.ndarray:
    return np.where(lit > 0.5, s / np.where(u > 0, u, 1.0), 0.0).astype(np.float32)


def combine_halves(aov: str, a: dict, b: dict, scene: Scene, settings: RenderSettings) -> dict:
    """Image, halves, variance, mask, lit and floor from two independent half estimates."""
    mask = a["mask"]
    lit = None
    if aov == "visibility":
        lit = _lit((a["unshadowed"] + b["unshadowed"]) / 2, mask)
        h1 = _ratio(a["shadowed"], a["unshadowed"], lit)
        h2 = _ratio(b["shadowed"], b["unshadowed"], lit)
        image = _ratio(a["shadowed"] + b["shadowed"], a["unshadowed"] + b["unshadowed"], lit)
        floor_mask = lit
    else:
        key = {"ao": "ao", "shading": "shading"}.get(aov, "radiance")
        h1, h2 = a[key], b[key]
        image = ((h1 + h2) / 2).astype(np.float32)
        floor_mask = None if aov == "color" else mask
    if aov in DISPLAY_AOVS:
        m1, m2 = display(h1, scene, settings), display(h2, scene, settings)
    else:
        m1, m2 = h1, h2
    psnr, ssim = noise_floor(m1, m2, mask=floor_mask, data_range=1.0)
    return {
        "image": image,
        "half1": h1,
        "half2": h2,
        "variance": variance_of_mean(h1, h2),
        "mask": mask.astype(np.float32),
        "lit": lit,
        "floor_psnr": psnr,
        "floor_ssim": ssim,
    }


def integrator_info(aov: str, max_depth: int, custom: bool = False) -> dict:
    """What produced an AOV, for the manifest."""
    if aov == "direct":
        if custom:
            return {"estimator": "rtcompare direct (cut-outs: Mitsuba shadow rays ignore masks)", "emitter_samples": 1, "bsdf_samples": 1}
        return {"estimator": "mitsuba direct", "emitter_samples": 1, "bsdf_samples": 1}
    if aov == "color":
        if custom:
            return {"estimator": "rtcompare path (cut-outs: Mitsuba shadow rays ignore masks)", "max_depth": int(max_depth), "rr_depth": 5}
        return {"estimator": "mitsuba path", "max_depth": int(max_depth)}
    if aov == "shading":
        return {"estimator": "unshadowed direct, light + BSDF sample, power heuristic"}
    if aov == "visibility":
        return {"estimator": "shadowed / unshadowed light-sampled irradiance", "lit_epsilon": LIT_EPSILON}
    return {"estimator": "cosine-weighted hemisphere within ao.radius"}


def render_reference(
    scene: Scene,
    aov: str,
    width: int = 512,
    height: int = 512,
    settings: RenderSettings | None = None,
    *,
    spp: int | None = None,
    seed: int = 0,
    sampler: str = DEFAULT_SAMPLER,
    max_depth: int = PATH_MAX_DEPTH,
    target_db: float | None = None,
    max_spp: int | None = None,
    time_budget: float | None = None,
    mitsuba_scenes: MitsubaScenes | None = None,
    progress: Callable[[str, int], None] | None = None,
) -> ReferenceResult:
    """Render one reference AOV of ``scene`` with its noise floor.

    Parameters
    ----------
    scene : Scene
    aov : {"visibility", "ao", "shading", "direct", "color"}
    width, height : int, pixels
    settings : RenderSettings
        Only ``settings.reference_key()`` (the AO radius) and the display transform
        matter; defaults to ``RenderSettings()``.
    spp : int, optional
        Total samples per pixel (both halves). None: adaptive, until the floor reaches
        ``target_db`` (default :data:`TARGETS_DB`) or ``max_spp`` / ``time_budget`` (s).
    seed : int
        The halves use seeds ``2·seed`` and ``2·seed + 1``.
    sampler : {"multijitter", "ldsampler", "stratified", "independent"}
    max_depth : int
        Path length of ``color``.
    mitsuba_scenes : MitsubaScenes, optional
        A conversion of ``scene`` at this resolution to reuse across AOVs.
    progress : callable(stage, samples), optional
        Called after each pass with a label and the samples per pixel it added.
    """
    _check_aov(aov)
    if sampler not in SAMPLERS:
        raise SettingsError(f"sampler: unknown sampler {sampler!r} (expected one of {', '.join(SAMPLERS)})")
    if spp is not None and spp < 2:
        raise SettingsError(f"spp: must be >= 2 (two halves), got {spp}")
    settings = settings or RenderSettings()
    variant = init_mitsuba()
    ms = mitsuba_scenes or to_mitsuba(scene, width, height)
    if (ms.width, ms.height) != (width, height):
        raise ValueError("mitsuba_scenes were converted for another resolution")
    target = TARGETS_DB[aov] if target_db is None else float(target_db)
    cap = max_spp or MAX_SPP[aov]
    min_total = spp if spp is not None else min(MIN_SPP.get(aov, PILOT_SPP), cap)
    want_total = spp if spp is not None else min(PILOT_SPP, cap)
    history: list[dict] = []
    seconds = 0.0
    acc: list[dict] = [{}, {}]
    done = 0  # samples per pixel per half so far
    for batch in range(MAX_BATCHES):
        n = half_spp(sampler, max(1, (want_total + 1) // 2 - done))
        if spp is None and 2 * (done + n) > cap and done:
            n = _largest_half_within(sampler, cap // 2 - done)
            if n < 1 or 2 * (done + n) > cap:
                break
        t0 = time.perf_counter()

        def cb(k, label=f"{aov} {2 * (done + n)} spp"):
            if progress is not None:
                progress(label, k)

        for parity in (0, 1):
            part = render_half(ms, aov, n, batch_seed(seed, batch, parity), settings, sampler=sampler, max_depth=max_depth, on_pass=cb)
            acc[parity] = _merge(acc[parity], done, part, n)
        done += n
        out = combine_halves(aov, acc[0], acc[1], scene, settings)
        dt = time.perf_counter() - t0
        seconds += dt
        history.append({"spp": 2 * done, "batch_spp": 2 * n, "floor_psnr": _num(out["floor_psnr"]), "floor_ssim": _num(out["floor_ssim"]), "seconds": round(dt, 3)})
        if spp is not None or math.isnan(out["floor_psnr"]) or 2 * done >= cap:
            break
        if out["floor_psnr"] >= target and 2 * done >= min_total:
            break
        rate = convergence_rate(history, default=FIRST_RATE_DB.get(sampler, 3.01))
        # Aim a little past the target so that noise in the floor estimate does not cost a round.
        want_total = max(min_total, spp_for_target(2 * done, out["floor_psnr"], target + TARGET_MARGIN_DB, cap=cap, db_per_doubling=rate))
        if time_budget is not None:
            per_spp = dt / (2 * n)
            affordable = 2 * done + int((time_budget - seconds) / per_spp)
            if affordable < 2 * done * 1.25:  # not worth another batch
                break
            want_total = min(want_total, affordable)
    return ReferenceResult(
        aov=aov,
        image=out["image"],
        variance=out["variance"],
        mask=out["mask"],
        lit=out["lit"],
        half1=out["half1"],
        half2=out["half2"],
        floor_psnr=out["floor_psnr"],
        floor_ssim=out["floor_ssim"],
        target_db=target,
        spp=2 * done,
        seed=seed,
        sampler=sampler,
        seconds=seconds,
        width=width,
        height=height,
        variant=variant,
        mitsuba_version=mitsuba_version(),
        history=history,
        integrator=integrator_info(aov, max_depth, ms.has_cutouts),
        warnings=tuple(ms.warnings),
    )


def batch_seed(seed: int, batch: int, parity: int) -> int:
    """Seed of one half of one batch, distinct for every (seed, batch, half).

    Batch 0 uses (2·seed, 2·seed + 1); later batches live above 2²⁰ so that they never
    repeat another seed's first batch.
    """
    if batch == 0:
        return 2 * seed + parity
    return (1 << 20) + 2 * (seed * MAX_BATCHES + batch) + parity


def _merge(acc: dict, n_acc: int, part: dict, n_part: int) -> dict:
    """Sample-count-weighted mean of two independent estimates (per-pixel means)."""
    if not acc:
        return part
    out = {}
    for k, v in part.items():
        out[k] = v if k == "mask" else ((acc[k].astype(np.float64) * n_acc + v * n_part) / (n_acc + n_part)).astype(np.float32)
    return out


def _largest_half_within(sampler: str, limit: int) -> int:
    """Largest per-half count ``sampler`` accepts that does not exceed ``limit`` (at least 1)."""
    best = half_spp(sampler, 1)
    n = best
    while True:
        n = half_spp(sampler, n + 1)
        if n > limit:
            return best
        best = n


def _num(x: float):
    """JSON-safe float (inf/nan become strings)."""
    x = float(x)
    return round(x, 6) if math.isfinite(x) else str(x)
