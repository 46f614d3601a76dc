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

``color`` (estimator 3) picks next-event emitters by their brightness
(:func:`rtcompare.reference.estimators.balance_emitter_sampling`). On a scene with glossy
metal it first picks its estimator from a
small independent pilot: Mitsuba's ``path`` (or ours, with cut-outs), or our path tracer
guided towards the lights' images in the metal (:func:`_choose_guiding`). Batches are
:class:`HalfTask` s handed to a runner: rendered here one after the other, or on Dask
workers (:mod:`rtcompare.reference.distributed`) with the same seeds and the same merge.

Metric space for the floor: ``visibility`` and ``ao`` as they are (data range 1);
``shading``, ``direct`` and ``color`` on display values
(``rtcompare.color.DisplayParams``: the camera's exposure plus
``settings.shading.exposure``), as the effects score them. Pixels: the effect's mask,
i.e. coverage (``mask``), coverage ∧ ``lit`` for visibility, every pixel for color.
"""

from __future__ import annotations

import math
import threading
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
ESTIMATOR_VERSIONS = {"visibility": 1, "ao": 1, "shading": 1, "direct": 1, "color": 3}
# color 2 chose between plain and guided path tracing (see _choose_guiding) on scenes with
# glossy-metal guide targets; on the others it ran estimator 1's code path. color 3 also
# picks next-event emitters by brightness instead of uniformly
# (estimators.balance_emitter_sampling): same expectation, other samples, so every scene
# with two emitters or more gets version 3; with one emitter the samples are those of 1 / 2.
UNGUIDED_COLOR_VERSION = 1
GUIDED_COLOR_VERSION = 2


def color_emitter_count(scene: Scene) -> int:
    """Emitters of the ``color`` estimators' scene: lights (dome included) and emissive meshes."""
    from ..scene.model import Texture

    def emits(m) -> bool:
        e = scene.materials[m.material].emissive_color if 0 <= m.material < len(scene.materials) else (0.0, 0.0, 0.0)
        return isinstance(e, Texture) or max(e) > 0.0

    return len(scene.lights) + sum(1 for m in scene.meshes if emits(m))


def estimator_version(aov: str, scene: Scene) -> int:
    """The estimator version in ``aov``'s reference key for ``scene`` (see ESTIMATOR_VERSIONS)."""
    from .convert import glossy_bounding_spheres

    if aov == "color" and color_emitter_count(scene) < 2:
        return GUIDED_COLOR_VERSION if glossy_bounding_spheres(scene) else UNGUIDED_COLOR_VERSION
    return int(ESTIMATOR_VERSIONS[aov])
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
# Path-traced colour gains at most the Monte Carlo 3.01 dB per doubling on display values
# (all eight scenes at 256²: 1.1-3.0 from the 32-spp pilot on, lowest where fireflies
# clip at 1): aimed at the stratified rate, its first batch fell short and cost a round
# (relief: 32 -> 320 -> 608 spp; at 3.01 it aims at ~580 in one step).
FIRST_RATE_DB_AOV = {"color": 3.01}
TARGET_MARGIN_DB = 0.5
# Colour's floor is predicted at <= its real rate (the rate grows with spp as fireflies
# stop clipping), so it lands past the aim: a smaller margin suffices.
TARGET_MARGIN_DB_AOV = {"color": 0.25}
MIN_BATCH_GROWTH = 1.25
MAX_LANES = 1 << 22
PATH_MAX_DEPTH = 8
DEFAULT_SAMPLER = "multijitter"
SAMPLERS = ("multijitter", "ldsampler", "stratified", "independent")
# lit = unshadowed irradiance > LIT_EPSILON × its 99th percentile over the covered pixels.
LIT_EPSILON = 1.0e-3
# Per-pixel adaptive sampling (AOVs in ADAPTIVE_AOVS, adaptive builds only): a pilot of
# ADAPTIVE_PILOT_SPP samples (total, both halves; independent seeds, then discarded, so
# that the sample counts never depend on the samples they weigh) measures where the
# variance is, and every later batch spends its samples in proportion to the pixels' σ.
# Off by default (render_reference(adaptive=True) turns it on): with the guided colour
# estimator, box_on_plane at 512² met 44.1 dB at 140 mean spp against 42.2 dB at 130
# uniform, but its samples land on the expensive pixels and each count level is its own
# kernel, so it did not reach the floor sooner on this (loaded) 2-core machine.
ADAPTIVE_AOVS: frozenset = frozenset()
ADAPTIVE_PILOT_SPP = 32
# Density bounds relative to the mean, and the pilot's variance smoothing window in
# pixels per 512 pixels of image width.
DENSITY_RANGE = (0.125, 16.0)
DENSITY_SIGMA_PX_512 = 4.0
COUNT_LEVELS_PER_OCTAVE = 1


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

    multijitter stratifies an r×c grid, r = ⌊√want⌋, c = ⌈want / r⌉ (Mitsuba's own rounding:
    at most r − 1 samples over, where a square grid went up to 2√want over: relief's
    colour batch of 125 became 144, now 132); stratified a k×k grid; ldsampler a power of
    four, at least 4 (Mitsuba 3.9 rounds 8 up to 16: a power of two rendered twice the
    samples the merge divided by); independent takes any count.
    """
    want = max(1, int(want))
    if sampler == "multijitter":
        r = math.isqrt(want)
        return r * -(-want // r)
    if sampler == "stratified":
        k = math.isqrt(want - 1) + 1
        return k * k
    if sampler == "ldsampler":
        n = 4
        while n < want:
            n *= 4
        return n
    return want


def _spp_per_pass(spp_half: int, pixels: int) -> int:
    limit = max(1, MAX_LANES // pixels)
    best = 1
    for k in range(1, min(spp_half, limit) + 1):
        if spp_half % k == 0:
            best = k
    return best


def render_half(ms: MitsubaScenes, aov: str, spp: int, seed: int, settings: RenderSettings, *, sampler: str = DEFAULT_SAMPLER, max_depth: int = PATH_MAX_DEPTH, on_pass: Callable[[float], None] | None = None, custom: bool | None = None, counts: np.ndarray | None = None, guide: bool = True) -> dict[str, np.ndarray]:
    """One independent estimate with ``spp`` samples per pixel (or ``counts[y, x]`` each).

    ``custom`` selects our own ``direct`` / ``path`` estimators instead of Mitsuba's
    (default: when the scene has cut-outs, whose shadows Mitsuba's shadow rays miss, and
    for ``color`` when ``guide`` and the scene has glossy-metal guide targets,
    ``ms.glossy_spheres``: our path tracer then also samples towards the lights' images
    in them, see :func:`rtcompare.reference.estimators.path_custom`).
    ``counts`` (H, W) int, each a count ``sampler`` accepts as it is (see
    :func:`pixel_counts`), replaces ``spp`` by a per-pixel number of samples: the pixels
    sharing a count are rendered together, as one stratified set per pixel, with a
    sampler seeded by :func:`level_seed` (``seed``, the level's index).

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
    if counts is None:
        groups = [(half_spp(sampler, spp), None, seed)]
    else:
        flat = np.asarray(counts).reshape(-1)
        if flat.shape[0] != pixels or flat.min() < 1:
            raise ValueError("counts: one positive count per pixel expected")
        levels = np.unique(flat)
        groups = [(int(k), np.flatnonzero(flat == k).astype(np.uint32), level_seed(seed, j)) for j, k in enumerate(levels)]

    spheres = ms.glossy_spheres if guide else ()
    if custom is None:
        custom = ms.has_cutouts or (aov == "color" and bool(spheres))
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
    for n, sel, group_seed in groups:
        smp = mi.load_dict({"type": sampler, "sample_count": n})
        if int(smp.sample_count()) != n:  # the per-pixel sums are divided by n
            raise ValueError(f"sampler {sampler} renders {int(smp.sample_count())} samples for {n} requested (see half_spp)")
        npx = pixels if sel is None else len(sel)
        per_pass = _spp_per_pass(n, npx)
        passes = n // per_pass
        lanes = npx * per_pass
        smp.set_samples_per_wavefront(per_pass)
        smp.seed(group_seed, lanes)
        idx = dr.arange(mi.UInt32, lanes)
        pixel = idx // per_pass if sel is None else dr.gather(mi.UInt32, mi.UInt32(sel), idx // per_pass)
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
                outs.update(est.path_custom(ms, si, ray, smp, dr.full(mi.Bool, True, lanes), max_depth, spheres=spheres))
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
                on_pass(per_pass * npx / pixels)
    if counts is None:
        div = np.float32(groups[0][0])
    else:
        div = np.asarray(counts, dtype=np.float32).reshape(h, w, 1)
    return {name: (np.array(a, dtype=np.float32).reshape(h, w, nc) / div) for name, (a, nc) in acc.items()}


def level_seed(seed: int, level: int) -> int:
    """32-bit sampler seed of one sample-count level of a half seeded ``seed``.

    A bijective 32-bit mix (splitmix-style) of ``seed`` and the level: distinct levels of
    one half, and the levels of distinct halves, draw distinct streams unless two
    (seed, level) pairs hash alike (probability 2⁻³² per pair).
    """
    x = (int(seed) * 0x9E3779B1 + int(level) * 0x85EBCA77 + 0x165667B1) & 0xFFFFFFFF
    x ^= x >> 16
    x = (x * 0x7FEB352D) & 0xFFFFFFFF
    x ^= x >> 15
    x = (x * 0x846CA68B) & 0xFFFFFFFF
    x ^= x >> 16
    return x


def sample_density(pilot1: np.ndarray, pilot2: np.ndarray, *, sigma_px: float, lo: float = DENSITY_RANGE[0], hi: float = DENSITY_RANGE[1]) -> np.ndarray:
    """Relative samples per pixel that minimise the image's MSE, from an independent pilot.

    For a fixed total, the MSE Σᵢ σᵢ²/nᵢ is smallest with nᵢ ∝ σᵢ (Lagrange); σᵢ² is
    estimated from the two pilot halves as (p₁ − p₂)²/2 averaged over the channels and
    over a gaussian window of ``sigma_px`` pixels (one pilot pair is one degree of
    freedom, and fireflies are sparse: a window spreads their evidence to the pixels
    that would see the next ones).

    Parameters
    ----------
    pilot1, pilot2 : (H, W, C) float
        Two independent estimates in metric space (display values for colour).
    sigma_px : float, pixels
    lo, hi : float
        Bounds of the density relative to its mean: every pixel keeps at least ``lo``
        of the mean (a pilot that saw no firefly there is no proof there are none).

    Returns
    -------
    (H, W) float64, mean 1 (before clipping to [lo, hi]·mean; renormalised after).
    """
    from scipy.ndimage import gaussian_filter

    d = np.asarray(pilot1, dtype=np.float64) - np.asarray(pilot2, dtype=np.float64)
    var = (d * d).mean(axis=-1) / 2.0 if d.ndim == 3 else d * d / 2.0
    var = gaussian_filter(var, sigma=float(sigma_px), mode="nearest")
    sigma = np.sqrt(np.maximum(var, 0.0))
    mean = sigma.mean()
    if not np.isfinite(mean) or mean <= 0:
        return np.ones(sigma.shape)
    r = np.clip(sigma / mean, lo, hi)
    for _ in range(8):  # clipping moves the mean; a few rounds bring it back to 1
        r = np.clip(r / r.mean(), lo, hi)
    return r


def pixel_counts(density: np.ndarray, mean_spp: float, sampler: str) -> np.ndarray:
    """(H, W) int samples per pixel ≈ ``density · mean_spp``, each a count ``sampler`` accepts.

    Counts are rounded (in log space) to :data:`COUNT_LEVELS_PER_OCTAVE` levels per
    doubling, so that an image renders as a handful of groups of pixels, one stratified
    set per pixel and group. Every count is at least 1.
    """
    want = np.maximum(np.asarray(density, dtype=np.float64) * float(mean_spp), 1.0)
    step = 1.0 / COUNT_LEVELS_PER_OCTAVE
    q = np.exp2(np.round(np.log2(want) / step) * step)
    levels = {v: half_spp(sampler, int(round(v))) for v in np.unique(q)}
    return np.vectorize(levels.__getitem__, otypes=[np.int64])(q)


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


def integrator_info(aov: str, max_depth: int, custom: bool = False, guided: bool = False) -> dict:
    """What produced an AOV, for the manifest."""
    if aov == "color" and guided:
        why = "cut-outs, and glossy metal" if custom else "glossy metal"
        return {"estimator": f"rtcompare path, guided towards the lights' images in glossy metal ({why})", "max_depth": int(max_depth), "rr_depth": 5}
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
    progress: Callable[[str, float], None] | None = None,
    runner: Callable[[list["HalfTask"]], list[dict]] | None = None,
    adaptive: bool | None = None,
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
        Called after each pass with a label and the samples per pixel it added (local
        runs only).
    runner : callable(list of HalfTask) -> list of dict, optional
        Renders independent half-estimates (:func:`render_half` results, in order): the
        default renders them here, one after the other;
        :mod:`rtcompare.reference.distributed` renders them on Dask workers. The same
        tasks give the same image either way (within float summation order).
    adaptive : bool, optional
        Per-pixel sample counts from an independent pilot (see :data:`ADAPTIVE_AOVS`);
        default: for those AOVs when ``spp`` is None.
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
    if adaptive is None:
        adaptive = spp is None and aov in ADAPTIVE_AOVS
    if runner is None:
        runner = local_runner(ms, settings, progress)
    history: list[dict] = []
    seconds = 0.0
    guide = True
    first_rate = FIRST_RATE_DB_AOV.get(aov, FIRST_RATE_DB.get(sampler, 3.01))
    margin = TARGET_MARGIN_DB_AOV.get(aov, TARGET_MARGIN_DB)
    if aov == "color" and ms.glossy_spheres and spp is None:
        guide = _choose_guiding(scene, ms, settings, seed, sampler, max_depth, history)
        seconds += sum(h["seconds"] for h in history)
    density = None
    if adaptive:
        t0 = time.perf_counter()
        pilot_n = half_spp(sampler, max(1, ADAPTIVE_PILOT_SPP // 2))
        pilot = _run(runner, [HalfTask(aov, pilot_n, batch_seed(seed, PILOT_BATCH, parity), sampler, max_depth, None, f"{aov} pilot", guide) for parity in (0, 1)])
        p = combine_halves(aov, pilot[0], pilot[1], scene, settings)
        m1, m2 = (display(x, scene, settings) for x in (p["half1"], p["half2"])) if aov in DISPLAY_AOVS else (p["half1"], p["half2"])
        density = sample_density(m1, m2, sigma_px=DENSITY_SIGMA_PX_512 * width / 512.0)
        dt = time.perf_counter() - t0
        seconds += dt
        # The pilot is not part of the estimate: its floor is recorded, its samples are not kept.
        history.append({"pilot": True, "spp": 2 * pilot_n, "batch_spp": 2 * pilot_n, "floor_psnr": _num(p["floor_psnr"]), "floor_ssim": _num(p["floor_ssim"]), "seconds": round(dt, 3)})
        # The first batch is sized from the pilot's (uniform) floor, at the optimistic
        # stratified rate: it falls short rather than past the target.
        if math.isfinite(p["floor_psnr"]):
            want_total = max(min_total, spp_for_target(2 * pilot_n, p["floor_psnr"], target + margin, cap=cap, db_per_doubling=first_rate))
    acc: list[dict] = [{}, {}]
    done = 0.0  # mean samples per pixel per half so far
    done_px = None  # (H, W, 1) samples per pixel per half so far (adaptive)
    for batch in range(MAX_BATCHES):
        counts = None
        if density is None:
            n = half_spp(sampler, max(1, (want_total + 1) // 2 - int(done)))
            if spp is None and 2 * (done + n) > cap and done:
                n = _largest_half_within(sampler, cap // 2 - int(done))
                if n < 1 or 2 * (done + n) > cap:
                    break
            n_mean = float(n)
        else:
            n_mean = max(1.0, want_total / 2.0 - done)
            if 2 * (done + n_mean) > cap:
                n_mean = cap / 2.0 - done
                if n_mean < 1:
                    break
            counts = pixel_counts(density, n_mean, sampler)
            n = int(counts.max())
            n_mean = float(counts.mean())
        t0 = time.perf_counter()
        label = f"{aov} {2 * (done + n_mean):.0f} spp"
        parts = _run(runner, [HalfTask(aov, n, batch_seed(seed, batch, parity), sampler, max_depth, counts, label, guide) for parity in (0, 1)])
        if counts is None:
            for parity in (0, 1):
                acc[parity] = _merge(acc[parity], done, parts[parity], n)
        else:
            w_new = counts.reshape(height, width, 1).astype(np.float64)
            w_old = np.zeros_like(w_new) if done_px is None else done_px
            for parity in (0, 1):
                acc[parity] = _merge(acc[parity], w_old, parts[parity], w_new)
            done_px = w_old + w_new
        done += n_mean
        out = combine_halves(aov, acc[0], acc[1], scene, settings)
        dt = time.perf_counter() - t0
        seconds += dt
        entry = {"spp": _spp_record(2 * done), "batch_spp": _spp_record(2 * n_mean), "floor_psnr": _num(out["floor_psnr"]), "floor_ssim": _num(out["floor_ssim"]), "seconds": round(dt, 3)}
        if counts is not None:
            entry["batch_spp_range"] = [2 * int(counts.min()), 2 * int(counts.max())]
        history.append(entry)
        if spp is not None or math.isnan(out["floor_psnr"]) or 2 * done >= cap - 1e-9:
            break
        if out["floor_psnr"] >= target and 2 * done >= min_total:
            break
        rate = convergence_rate([h for h in history if not h.get("pilot")], default=first_rate)
        # Aim a little past the target so that noise in the floor estimate does not cost a round.
        # Every earlier sample is kept, so a short last batch costs only its samples: grow by
        # as little as MIN_BATCH_GROWTH instead of doubling past the target (material_grid's
        # colour went 468 -> 980 spp for a floor needed at ~660, 43.8 dB for a 42 dB target).
        want_total = max(min_total, spp_for_target(max(1, round(2 * done)), out["floor_psnr"], target + margin, cap=cap, db_per_doubling=rate, minimum_step=MIN_BATCH_GROWTH))
        if time_budget is not None:
            per_spp = dt / (2 * n_mean)
            affordable = 2 * done + int((time_budget - seconds) / per_spp)
            if affordable < 2 * done * 1.25:  # not worth another batch
                break
            want_total = min(want_total, affordable)
    info = integrator_info(aov, max_depth, ms.has_cutouts, guided=guide and bool(ms.glossy_spheres))
    if aov == "color" and color_emitter_count(scene) >= 2:
        info["emitter_sampling"] = f"by brightness from the scene centre, each at least {est.NEE_MIN_SHARE:g} of the brightest"
    if density is not None:
        info["adaptive"] = (f"per-pixel spp ∝ σ from an independent {2 * pilot_n}-spp pilot (discarded), "
                            f"density in [{DENSITY_RANGE[0]:g}, {DENSITY_RANGE[1]:g}]× the mean; spp is the mean")
        info["spp_range"] = [int(2 * done_px.min()), int(2 * done_px.max())]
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
        spp=int(round(2 * done)),
        seed=seed,
        sampler=sampler,
        seconds=seconds,
        width=width,
        height=height,
        variant=variant,
        mitsuba_version=mitsuba_version(),
        history=history,
        integrator=info,
        warnings=tuple(ms.warnings),
    )


def _run(runner, tasks: list[HalfTask]) -> list[dict]:
    """The runner's results without their ``seconds`` (kept apart from the images)."""
    out = runner(tasks)
    for o in out:
        o.pop("seconds", None)
    return out


# The estimator-choice pilot: CHOICE_PILOT_SPP samples (total) per candidate at
# 1/CHOICE_PILOT_DOWNSCALE of the resolution (at least CHOICE_PILOT_MIN_SIDE pixels a side).
# Rare, bright caustic paths make an unguided estimate look less noisy than it is until it
# has drawn enough of them: at 512², 32 spp, box_on_plane's plain path tracer looked as good
# as the guided one; at 128², 128 spp (the same cost) it shows 35.0 dB against 43.1 dB.
CHOICE_PILOT_SPP = 128
CHOICE_PILOT_DOWNSCALE = 4
CHOICE_PILOT_MIN_SIDE = 32


def choice_seed(seed: int, guided: bool, parity: int) -> int:
    """Seed of one half of one candidate's choice pilot: a 32-bit hash (:func:`level_seed`)
    of the build seed, the candidate and the half, off the batches' plain seeds (equal to
    one of them with probability 2⁻³² per pair)."""
    return level_seed(level_seed(seed, 7 + int(guided)), 11 + int(parity))


def _choose_guiding(scene, ms, settings, seed, sampler, max_depth, history) -> bool:
    """Guided or plain path tracing for ``color``: whichever reaches a floor sooner in a pilot.

    Both are unbiased; guiding removes box_on_plane's caustic fireflies (+8 dB at equal
    spp) but costs ~1.5× per sample and buys nothing on material_grid, whose variance is
    ordinary indirect light. Each candidate renders a pilot pair here, at reduced
    resolution and more spp (see :data:`CHOICE_PILOT_SPP`), with its own seeds; the pilot
    is then discarded, so the choice never depends on the samples it weighs, and it is
    the same whichever runner renders the batches. The cost of a floor is MSE × seconds,
    10^(−floor/10) · t, with t the second half's time (the first one compiles the
    kernels). Appends both pilots to ``history``.
    """
    with CLIENT_RENDER_LOCK:  # distributed builds run one client thread per scene
        return _choose_guiding_locked(scene, ms, settings, seed, sampler, max_depth, history)


# Held while this process renders on behalf of a (possibly threaded) distributed client.
CLIENT_RENDER_LOCK = threading.RLock()


def _choose_guiding_locked(scene, ms, settings, seed, sampler, max_depth, history) -> bool:
    w = max(CHOICE_PILOT_MIN_SIDE, ms.width // CHOICE_PILOT_DOWNSCALE)
    h = max(CHOICE_PILOT_MIN_SIDE, ms.height // CHOICE_PILOT_DOWNSCALE)
    small = to_mitsuba(scene, w, h)
    n = half_spp(sampler, CHOICE_PILOT_SPP // 2)
    cost = {}
    for guided in (True, False):
        out, times = [], []
        for parity in (0, 1):
            t0 = time.perf_counter()
            out.append(render_half(small, "color", n, choice_seed(seed, guided, parity), settings, sampler=sampler, max_depth=max_depth, guide=guided))
            times.append(time.perf_counter() - t0)
        p = combine_halves("color", out[0], out[1], scene, settings)
        floor = p["floor_psnr"]
        cost[guided] = (10.0 ** (-floor / 10.0) * times[1]) if math.isfinite(floor) else 0.0
        history.append({"pilot": "guided" if guided else "unguided", "resolution": [w, h], "spp": 2 * n, "batch_spp": 2 * n, "floor_psnr": _num(floor), "floor_ssim": _num(p["floor_ssim"]), "seconds": round(sum(times), 3), "half_seconds": round(times[1], 3)})
    return bool(cost[True] <= cost[False])


def _spp_record(x: float):
    return int(x) if float(x).is_integer() else round(float(x), 2)


@dataclass(frozen=True, eq=False)
class HalfTask:
    """One independent half-estimate of a batch: the unit a runner renders.

    Attributes
    ----------
    aov, spp, seed, sampler, max_depth
        As :func:`render_half`.
    counts : (H, W) int or None
        Per-pixel sample counts (adaptive batches), replacing ``spp``.
    label : str
        For progress display.
    guide : bool
        ``color``: sample towards the glossy guide targets (see :func:`render_half`).
    """

    aov: str
    spp: int
    seed: int
    sampler: str
    max_depth: int
    counts: np.ndarray | None = None
    label: str = ""
    guide: bool = True

    def render(self, ms: MitsubaScenes, settings: RenderSettings, on_pass: Callable[[float], None] | None = None) -> dict[str, np.ndarray]:
        """:func:`render_half` of this task; adds ``seconds`` (float, wall time of the render)."""
        t0 = time.perf_counter()
        out = render_half(ms, self.aov, self.spp, self.seed, settings, sampler=self.sampler, max_depth=self.max_depth, on_pass=on_pass, counts=self.counts, guide=self.guide)
        out["seconds"] = time.perf_counter() - t0
        return out


def local_runner(ms: MitsubaScenes, settings: RenderSettings, progress: Callable[[str, float], None] | None = None) -> Callable[[list[HalfTask]], list[dict]]:
    """A runner that renders the tasks here, one after the other."""

    def run(tasks: list[HalfTask]) -> list[dict]:
        out = []
        for t in tasks:
            cb = None if progress is None else (lambda k, label=t.label: progress(label, k))
            out.append(t.render(ms, settings, cb))
        return out

    return run


# Batch index of the adaptive pilot's seeds: past the last batch, so that its seeds are
# none of the batches' (see batch_seed).
PILOT_BATCH = MAX_BATCHES


def batch_seed(seed: int, batch: int, parity: int) -> int:
    """Seed of one half of one batch, distinct for every (seed, batch, half).

    Batch 0 uses (2·seed, 2·seed + 1); later batches live above 2²⁰ so that they never
    repeat another seed's first batch. ``batch`` = :data:`PILOT_BATCH` lands on the
    slots of batch 0 of seed + 1 above 2²⁰, which batch 0 never uses.
    """
    if batch == 0:
        return 2 * seed + parity
    return (1 << 20) + 2 * (seed * MAX_BATCHES + batch) + parity


def _merge(acc: dict, n_acc, part: dict, n_part) -> dict:
    """Sample-count-weighted mean of two independent estimates (per-pixel means).

    ``n_acc``, ``n_part``: samples per pixel, scalars or (H, W, 1) arrays. The weights
    are fixed before either estimate is drawn, so the mean stays unbiased.
    """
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
