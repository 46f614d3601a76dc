"""Render settings: one frozen dataclass per technique, grouped in :class:`RenderSettings`.

Tests, the report, the tuner and the references all speak these names. A
profile is a TOML file with one table per group, e.g.::

    [shadows]
    technique = "pcss"

    [pcss]
    filter_taps = 48

    [ao]
    technique = "ssao_blur"
    radius = 0.5

Only the keys given are changed from the defaults; an unknown table or key, a
value of the wrong type or out of range is a :class:`~rtcompare.errors.SettingsError`
that names the key (``ao.radius``) and the file.

Settings the references depend on are listed by :meth:`RenderSettings.reference_key`:
only the AO radius today (a reference's AO is measured within that radius);
everything else is a property of the real-time technique being judged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .errors import SettingsError
from .fsutil import write_text

SHADOW_TECHNIQUES = ("none", "hard", "pcf", "pcss", "raytraced")
AO_TECHNIQUES = ("none", "ssao", "ssao_blur", "gtao")
SHADING_MODELS = ("blinn_phong", "ggx")
SPHERE_SHADOW_MAPS = ("cube", "perspective")
KERNELS = ("poisson", "rotated_disk")
TRANSFERS = ("srgb", "gamma")
AMBIENT_SOURCES = ("dome", "constant")


def _check(cond: bool, key: str, message: str) -> None:
    if not cond:
        raise SettingsError(f"{key}: {message}")


@dataclass(frozen=True)
class ShadowSettings:
    """Shadow mapping common to every technique.

    Attributes
    ----------
    technique : {"none", "hard", "pcf", "pcss", "raytraced"}
    resolution : int
        Shadow-map size in texels (per cube face for sphere lights). 1024 by
        default: six 2048² faces cost llvmpipe more than the whole 60 ms frame
        budget, and PCSS filters over the penumbra anyway.
    distant_resolution : int
        The same for the one orthographic map of a distant light. 1536: its
        1° sun's penumbrae are narrower than a 1024 texel over the scene's
        19 m, so the map's stair steps were most of the error (PCSS
        distant_sun 0.9795 → 0.9893 SSIM, McUsd 0.9900 → 0.9940; 1280:
        0.9855 / 0.9917, 1792: 0.9878 / 0.9941, 2048: 0.9853 / 0.9922), for
        about 5 ms more per redraw at 512² (one map, where a sphere light
        draws six faces).
    sphere_map : {"cube", "perspective"}
        Omnidirectional cube map, or one perspective map aimed at the scene's
        centre with ``perspective_fov``.
    perspective_fov : float, degrees
    depth_bias : float
        Constant bias, in shadow-map texels of depth (scaled to world units by
        the texel footprint at the receiver). Each tap compares the stored
        distance with the receiver plane's depth along the *same* ray, the
        one through the texel's centre (``shadow_lookup.glsl``), so a planar
        receiver needs no bias for the texel's footprint: the bias covers
        rounding, curvature and creases (where the plane, carried to a
        neighbouring texel's centre, meets the adjoining face).
    slope_bias : float
        Extra bias × tan(angle between normal and light), in texels.
    max_slope : float
        Cap on that tan in the cube/perspective taps of hard shadows and PCF
        (PCSS has its own, ``pcss.max_slope``). 50: capped at 3 as PCSS is,
        PCF lost up to 0.0025 SSIM (crevices) while gaining on relief.
    normal_offset : float
        Receiver offset along the normal, in texels, for hard shadows and PCF
        (PCSS has its own, ``pcss.normal_offset``). Each texel of it erases
        small occluders' shadows under grazing light: 0.75, not 1 (0 and 0.4
        tie with 0.75 over the eight scenes once ``facet_strips`` models the
        triangles' own shadows).
    denoise_radius : int, pixels
        PCF and PCSS only: half-width of a separable depth-aware box blur of
        each light's visibility before it is applied (0 = off). Per-pixel
        kernel rotation trades banding for noise; SSIM against the smooth
        reference punishes that noise, most in faint wide penumbrae.
    denoise_depth_sigma : float
        Relative depth difference at which the denoiser's weight falls to e^-½.
    denoise_min_radius : float, texels
        A PCF/PCSS kernel of at most this radius whose taps all agree (0 or 1)
        is exact and left out of the denoiser's blur, so that sharp shadows stay
        sharp; over wider kernels a unanimous result may be the chance
        agreement of a faint penumbra's taps, and is blurred with the rest.
    denoise_sharp_pixels : float, pixels
        PCSS only: a penumbra at most this wide on screen (its filter kernel's
        diameter on the receiver) is left out of the blur even where its taps
        disagree: it is a sharp edge's antialiasing, which the blur only widens.
    kernel : {"poisson", "rotated_disk"}
        Tap pattern of PCF and PCSS (rotated per pixel). ``rotated_disk`` (a
        golden-angle spiral, evenly stratified) is the default: in a PCSS
        penumbra its per-pixel noise with 32 taps is that of 48 Poisson taps
        (std 0.025 vs 0.033, measured on a straight edge).
    facet_strips : int
        Hard, PCF and PCSS: strips of the light's disk over which the share of
        its light from above the receiver's own triangle is integrated, each
        in closed form (:func:`rtcompare.gl.maths.facet_visibility`; 0 = off;
        4 is within 0.001 of the converged value). The
        references' shadow rays that leave below a triangle's plane enter the
        surface, so a tessellated curved surface darkens towards its
        terminator sooner than its smooth normal says; no shadow map shows
        it. Measured at 512²: PCSS on relief 0.8674 -> 0.9068 SSIM, hard
        0.8424 -> 0.9059, and no scene's shadows lower; no measurable GL time
        (only terminator pixels integrate).
    """

    technique: str = "pcss"
    resolution: int = 1024
    distant_resolution: int = 1536
    sphere_map: str = "cube"
    perspective_fov: float = 120.0
    depth_bias: float = 1.0
    slope_bias: float = 2.0
    max_slope: float = 50.0
    normal_offset: float = 0.75
    denoise_radius: int = 2
    denoise_depth_sigma: float = 0.05
    denoise_min_radius: float = 8.0
    denoise_sharp_pixels: float = 2.0
    kernel: str = "rotated_disk"
    facet_strips: int = 4

    def validate(self, prefix: str = "shadows") -> None:
        _check(self.technique in SHADOW_TECHNIQUES, f"{prefix}.technique", f"must be one of {', '.join(SHADOW_TECHNIQUES)} (got {self.technique!r})")
        _check(16 <= self.resolution <= 16384, f"{prefix}.resolution", f"must be in [16, 16384] (got {self.resolution})")
        _check(16 <= self.distant_resolution <= 16384, f"{prefix}.distant_resolution", f"must be in [16, 16384] (got {self.distant_resolution})")
        _check(self.sphere_map in SPHERE_SHADOW_MAPS, f"{prefix}.sphere_map", f"must be one of {', '.join(SPHERE_SHADOW_MAPS)}")
        _check(0.0 < self.perspective_fov < 179.0, f"{prefix}.perspective_fov", "must be in (0, 179) degrees")
        _check(self.max_slope > 0.0 and math.isfinite(self.max_slope), f"{prefix}.max_slope", f"must be a positive number (got {self.max_slope})")
        for k in ("depth_bias", "slope_bias", "normal_offset"):
            _check(getattr(self, k) >= 0.0, f"{prefix}.{k}", f"must be >= 0 (got {getattr(self, k)})")
        _check(isinstance(self.facet_strips, int) and 0 <= self.facet_strips <= 64, f"{prefix}.facet_strips", f"must be an integer in [0, 64] (got {self.facet_strips})")
        _check(self.kernel in KERNELS, f"{prefix}.kernel", f"must be one of {', '.join(KERNELS)}")
        _check(isinstance(self.denoise_radius, int) and 0 <= self.denoise_radius <= 32, f"{prefix}.denoise_radius", f"must be an integer in [0, 32] (got {self.denoise_radius})")
        _check(self.denoise_depth_sigma > 0.0, f"{prefix}.denoise_depth_sigma", f"must be > 0 (got {self.denoise_depth_sigma})")
        _check(self.denoise_min_radius >= 0.0, f"{prefix}.denoise_min_radius", f"must be >= 0 texels (got {self.denoise_min_radius})")
        _check(self.denoise_sharp_pixels >= 0.0, f"{prefix}.denoise_sharp_pixels", f"must be >= 0 pixels (got {self.denoise_sharp_pixels})")


@dataclass(frozen=True)
class PCFSettings:
    """Percentage-closer filtering with a fixed disk kernel.

    Attributes
    ----------
    radius : float, texels
    taps : int
    """

    radius: float = 2.0
    taps: int = 16

    def validate(self, prefix: str = "pcf") -> None:
        _check(self.radius > 0.0, f"{prefix}.radius", f"must be > 0 texels (got {self.radius})")
        _check(1 <= self.taps <= 256, f"{prefix}.taps", f"must be in [1, 256] (got {self.taps})")


@dataclass(frozen=True)
class RayTracedSettings:
    """Ray-traced shadows: rays from each pixel's G-buffer position to the light.

    ``shadows.technique = "raytraced"`` casts ``rays`` shadow rays per pixel
    and light through a bounding-volume hierarchy of the scene's triangles
    (:mod:`rtcompare.gl.bvh`, ``shaders/raytrace.glsl``), to points of the
    light spread as the references' emitter sampling spreads them (a sphere's
    cone of directions, a disk's or rectangle's area, a distant light's
    cone), each weighted by its irradiance, with cut-outs alpha-tested. The
    same low-discrepancy set is rotated per pixel and the shadow denoiser
    (``shadows.denoise_*``) blurs what that leaves in the penumbrae. It is
    the exact visibility up to its rays: the real-time counterpart of a
    hardware ray-traced shadow pass, a ceiling for the shadow-map techniques
    on the same G-buffer.

    Attributes
    ----------
    rays : int
        Shadow rays per pixel and light (one for a point light).
    denoise_radius : int, pixels
        Radius of the shadow denoiser's blur of the penumbrae (the
        ``shadows.denoise_*`` filter with this radius instead of
        ``shadows.denoise_radius``); 0 = off.
    offset : float, metres per metre of view depth
        How far each ray starts off the surface along its face normal, so that
        it does not meet its own triangle: what the position rebuilt from the
        depth buffer can be off by. Lifting the origin shortens every shadow
        by offset / tan(elevation); behind a 2 cm ridge under a 3-degree light
        (96², tests/test_raytraced_shadows.py) the mean error is 0.0058 at
        3e-4, 0.0036 at 3e-5, 1e-5 and 3e-6, and at 0 the rays meet their
        own triangles (a bare ground 8 % dark). 3e-5 leaves a margin for GL
        implementations that interpolate depth less precisely than llvmpipe.
    """

    rays: int = 32
    denoise_radius: int = 1
    offset: float = 3e-5

    def validate(self, prefix: str = "raytraced") -> None:
        _check(isinstance(self.rays, int) and 1 <= self.rays <= 256, f"{prefix}.rays", f"must be an integer in [1, 256] (got {self.rays})")
        _check(isinstance(self.denoise_radius, int) and 0 <= self.denoise_radius <= 32, f"{prefix}.denoise_radius", f"must be an integer in [0, 32] (got {self.denoise_radius})")
        _check(0.0 <= self.offset <= 0.01, f"{prefix}.offset", f"must be in [0, 0.01] per metre of depth (got {self.offset})")


@dataclass(frozen=True)
class PCSSSettings:
    """Percentage-closer soft shadows (Fernando 2005).

    The penumbra width is w = (d_receiver − d_blocker) · W_light / d_blocker with
    W_light the light's real diameter (sphere: 2r; distant light: its angular
    diameter) times ``light_size_scale``, and d_blocker the blocker nearest
    the receiver that the search finds, not their average: the filter's
    taps then test the rays to the light's disk where they pass that depth,
    and a tap that lands on a blocker nearer still is taken again where the
    ray passes it (``filter_tap()`` in shaders/shadow_lookup.glsl). Where a far
    and a near blocker overlap (a tall pole's wide penumbra across a short
    pole's shadow), the average's wide kernel smeared the near one's sharp
    shadow over the far one's penumbra: PCSS shadows on contact_shadows
    0.9660 → 0.9724 SSIM, box_on_plane 0.9759 → 0.9821, material_grid
    0.9762 → 0.9832, no scene lower by more than 0.00005.

    Attributes
    ----------
    blocker_taps : int
        Taps of the blocker search. On cube and distant-light maps each tap
        reads the 2×2 texels around it (one ``textureGather``, about one
        fetch's cost on llvmpipe), so 8 taps see 32 texels: twice the 16
        single texels they replaced, at half the cost (perspective maps read
        one texel per tap). 12 taps scored up to 0.0024 higher (contact_shadows)
        for 14 % more lighting time on the bench scene.
    filter_taps : int
        Taps of the PCF filter over the estimated penumbra. 16: the denoiser
        covers the noise of fewer taps (every scene's shadows score tied or
        rose from 32 to 16).
    light_size_scale : float
        Multiplier on the light's physical size (1 = physically sized; a tuning knob).
    max_radius : float, texels
        Cap on the filter radius (keeps far receivers from sampling the whole map).
    min_radius : float, texels
        Smallest filter radius (hides shadow-map aliasing at contact points).
        Half a texel: the 1° sun of distant_sun and McUsd casts penumbrae
        narrower than a texel, which a whole-texel floor blurred (hard shadows
        then beat PCSS there).
    max_slope : float
        PCSS's cap on the tan of the slope bias (``shadows.max_slope`` is hard
        shadows' and PCF's). 3 (72°): under grazing light the uncapped bias
        (tan 5.7 on relief's ripples, 11 texels) hid every shadow a ridge
        casts on the next; at 3 relief's PCSS shadows scored 0.9428 SSIM /
        25.4 dB (uncapped: 0.9303 / 21.3; cap 2: 0.9417, 6: 0.9330) and no
        other scene moved by more than 0.0003, where a lower
        ``shadows.slope_bias`` (0.5) gained on relief but lost 0.005 on
        crevices.
    contact_rays : int
        Screen-space contact shadows in PCSS's penumbrae (0 = off): rays from
        the receiver to this many points of the light's disk, marched
        ``contact_steps`` steps over ``contact_length`` metres through the
        depth buffer; a step is blocked behind a visible surface and in front
        of that surface's back (the GTAO back-depth pass, drawn once per frame
        for both; ``contact_thickness`` where there is no back, at most
        ``contact_length``), and the visibility is the lesser of the filter's
        and the rays'. The shadow map holds only what the light sees: beside
        the foot of a box or a board, the side that hides the light from the
        receiver is not in it, the average blocker is the far rim, and the
        filter's wide kernel reads the lit ground past the outline. Off by
        default (they cost 11-16 ms of lighting plus the back-depth pass per
        512² frame); the ``pcss_contact`` technique row turns on 4 (× 8
        steps over 0.7 m): box_on_plane 0.9759 → 0.9804 SSIM, material_grid
        0.9762 → 0.9850, contact_shadows 0.9660 → 0.9712, no scene lower by
        more than 0.0001 (McUsd). Marching every lit pixel, not only the
        penumbrae, scored lower (false occlusion on grazed faces) for 5× the
        lighting time; 8 rays × 12 steps scored the same.
    contact_steps : int
    contact_length : float, metres
    contact_thickness : float, metres
    horizon_steps : int
        Screen-space horizon shadows on receivers the light grazes (0 = off):
        where the light's incidence exceeds ``horizon_incidence`` degrees the
        shadow map's texels stretch along the light by 1 / cos of it (4.8× on
        relief's wall, 1.8 cm per texel) and the slope bias grows, so ridges and
        grooves of a few millimetres cast nothing in the map, while the camera's
        depth buffer still resolves them (4 mm per pixel there). This many depth
        samples along the light's direction, out to ``horizon_length`` metres,
        give the highest horizon towards the light, and the visibility is the
        lesser of the filter's and the share of the light's disk above that
        horizon (``maths.disk_share_above``). It needs the back-depth pass (a
        sample the ray passes behind is no horizon), so it is off by default;
        the ``pcss_contact`` technique row turns on 8 (with its contact rays):
        relief 0.9440 → 0.9610 SSIM, every other scene within 0.0001. On every
        lit receiver (no incidence gate) relief rose less (0.9541) and
        contact_shadows fell (0.9712 → 0.9654: thin pens taken as ridges); a
        gate at 66° instead of 72.5° cost contact_shadows 0.0026.
    horizon_length : float, metres
        How far towards the light the horizon is searched. 0.15: relief 0.9610
        (0.1: 0.9588, 0.25: 0.9624 but contact_shadows lower by 0.0023 at a 69°
        gate).
    horizon_incidence : float, degrees
        The light's incidence (from the face normal) beyond which the horizon
        is searched. 72.5 (cos 0.3).
    normal_offset : float
        PCSS's receiver offset along the normal, in texels (``shadows.normal_offset``
        is hard shadows' and PCF's). 0: PCSS's blocker search tests each texel's
        height above the receiver's plane and its filter the plane's depth
        along each texel's ray, so it needs no offset against acne, and any
        offset erases the shadows of small occluders and shortens contact
        shadows (at 0.75 texels relief scored 0.8547, distant_sun 0.9705,
        McUsd 0.9829; at 0: 0.8682, 0.9791, 0.9874).
    """

    blocker_taps: int = 8
    filter_taps: int = 16
    light_size_scale: float = 1.0
    max_radius: float = 64.0
    min_radius: float = 0.5
    max_slope: float = 3.0
    contact_rays: int = 0
    contact_steps: int = 8
    contact_length: float = 0.7
    contact_thickness: float = 0.03
    horizon_steps: int = 0
    horizon_length: float = 0.15
    horizon_incidence: float = 72.5
    normal_offset: float = 0.0

    def validate(self, prefix: str = "pcss") -> None:
        _check(1 <= self.blocker_taps <= 256, f"{prefix}.blocker_taps", f"must be in [1, 256] (got {self.blocker_taps})")
        _check(1 <= self.filter_taps <= 256, f"{prefix}.filter_taps", f"must be in [1, 256] (got {self.filter_taps})")
        _check(self.light_size_scale > 0.0, f"{prefix}.light_size_scale", f"must be > 0 (got {self.light_size_scale})")
        _check(self.min_radius >= 0.0, f"{prefix}.min_radius", f"must be >= 0 (got {self.min_radius})")
        _check(self.max_radius > self.min_radius, f"{prefix}.max_radius", "must be > pcss.min_radius")
        _check(self.max_slope > 0.0 and math.isfinite(self.max_slope), f"{prefix}.max_slope", f"must be a positive number (got {self.max_slope})")
        _check(isinstance(self.contact_rays, int) and 0 <= self.contact_rays <= 64, f"{prefix}.contact_rays", f"must be an integer in [0, 64] (got {self.contact_rays})")
        _check(isinstance(self.contact_steps, int) and 1 <= self.contact_steps <= 64, f"{prefix}.contact_steps", f"must be an integer in [1, 64] (got {self.contact_steps})")
        _check(self.contact_length > 0.0 and math.isfinite(self.contact_length), f"{prefix}.contact_length", f"must be a positive number of metres (got {self.contact_length})")
        _check(self.contact_thickness > 0.0 and math.isfinite(self.contact_thickness), f"{prefix}.contact_thickness", f"must be a positive number of metres (got {self.contact_thickness})")
        _check(isinstance(self.horizon_steps, int) and 0 <= self.horizon_steps <= 64, f"{prefix}.horizon_steps", f"must be an integer in [0, 64] (got {self.horizon_steps})")
        _check(self.horizon_length > 0.0 and math.isfinite(self.horizon_length), f"{prefix}.horizon_length", f"must be a positive number of metres (got {self.horizon_length})")
        _check(0.0 <= self.horizon_incidence <= 90.0, f"{prefix}.horizon_incidence", f"must be in [0, 90] degrees (got {self.horizon_incidence})")
        _check(self.normal_offset >= 0.0, f"{prefix}.normal_offset", f"must be >= 0 texels (got {self.normal_offset})")


@dataclass(frozen=True)
class AOSettings:
    """Screen-space ambient occlusion.

    Attributes
    ----------
    technique : {"none", "ssao", "ssao_blur", "gtao"}
        ``gtao``: ground-truth AO (Jimenez et al. 2016), a horizon search in
        ``gtao_slices`` screen-space slices with the cosine-weighted integral,
        then the same depth-aware blur as ``ssao_blur`` (``blur_radius``,
        ``blur_depth_sigma``) over its ``noise_size`` rotation tile.
    samples : int
        Hemisphere kernel size of ``ssao_blur``: cosine-distributed ray
        directions per pixel. 48 by default at ``ssao_downsample`` 2 (3/8 of
        the ray marches of 32 at full size): against the references
        ``ssao_blur`` then scored at or above the full-size 32 in SSIM on 7 of
        the 8 scenes (McUsd 0.9559 vs 0.9563, PSNR within 0.06 dB everywhere).
    raw_samples : int
        The same for raw ``ssao``, whose one kernel for all pixels leaves
        shifted copies of each occluder's halo (banding) that no blur
        removes, so it needs more directions. 96: above no AO in SSIM on
        every scene (contact_shadows 0.9570 vs 0.9490; at 48, 0.9348; at 64,
        0.9467), for about twice the ssao pass of 48.
    steps : int
        Depth-buffer tests along each direction's ray (up to ``radius``; the
        last at ``radius``). 3 by default: 2 left PSNR 3–6 dB lower against
        the references (occluders between the steps are missed).
    radius : float, metres
        World-space sampling radius; the reference AO uses the same radius as
        the length of its occlusion rays.
    bias : float, metres
        Depth bias against self-occlusion.
    thickness : float, metres
        How far behind each visible surface the depth buffer counts as solid
        (the range check); 0 means ``radius / 2``. Smaller values lose the
        occlusion of thick objects' hidden sides, larger ones put halos
        behind thin objects; R/2 gave blurred SSAO a higher SSIM than no AO
        on all six built-in scenes against their references, R did not
        (halos behind the thin poles of contact_shadows and distant_sun).
    noise_size : int, pixels
        Side of the tiled per-pixel rotation pattern of the ``ssao_blur``
        kernel and of the GTAO slices and steps (raw ``ssao`` uses one kernel
        for all pixels), laid on the AO grid. 3: on the half-size grids the
        blur is 3 texels wide, so that each blurred texel sees every rotation
        once (4 left a pattern; GTAO material_grid 0.9620 → 0.9761 SSIM).
    blur_radius : int, pixels
        Half-width of the depth-aware blur (``ssao_blur``, ``gtao``) in
        full-size pixels; 2 is one texel (3 taps) on the half-size grids, which
        spans the 3-texel noise tile without smearing the occlusion gradient.
    blur_depth_sigma : float
        Relative depth difference at which the bilateral weight falls to e^-½
        (the blur and the half-size upsample). 0.03: 0.05 let the half-size
        grid's AO bleed across creases (crevices ssao_blur 0.9631 vs 0.9644).
    gtao_slices : int
        GTAO: screen-space slice directions per pixel (each searched both ways).
        3 (with 12 steps): a quarter fewer samples than 4, every score within
        0.002 SSIM and 0.15 dB of 4 slices' and above its thresholds (fewer
        samples fell under them in PSNR: 3 × 9 by up to 1.4 dB on
        contact_shadows, 4 × 10 by 0.6 dB).
    gtao_steps : int
        GTAO: depth-buffer samples per side of a slice, out to ``radius``.
        12 at ``gtao_downsample`` 2: with two layers material_grid scored
        0.9620 SSIM (16: 0.9632, 8: 0.9597) and distant_sun 37.5 dB PSNR
        (8: 37.1).
    gtao_downsample : {1, 2}
        GTAO: pixels per AO texel along each axis. 2 computes GTAO once per
        2x2 block (a quarter of the cost), blurs it at that size and brings it
        back with a depth-aware upsample; ``blur_radius`` stays in full-size
        pixels (half as many texels there).
    multibounce : bool
        Brighten AO in the composite by the light that bounces between
        occluders (Jimenez et al. 2016's multi-bounce fit in the albedo),
        as the references' path-traced colour has it; the ``ao`` AOV stays
        single-bounce. On (default): ``full`` SSIM summed over the 8 scenes
        7.5091 → 7.5252 (material_grid 0.9200 → 0.9223, crevices 0.9523 →
        0.9606); without it ``full`` scored higher with no AO at all.
    ssao_downsample : {1, 2}
        ``ssao`` / ``ssao_blur``: pixels per AO texel along each axis, as
        ``gtao_downsample``: 2 marches the rays once per 2x2 block (a quarter of
        the cost), blurs there and brings the result back with the depth-aware
        upsample; ``blur_radius`` stays in full-size pixels.
    gtao_layers : {1, 2}
        GTAO: depth layers an occluder sample knows. 1: the visible surface
        and the nearest back surface behind it (its thickness). 2: also the
        nearest camera-facing surface behind that back surface (found in the
        same geometry pass), taken ``effective_thickness`` deep, so that what a
        sphere or a panel hides (the ground under it) still occludes:
        material_grid 0.945 → 0.963 SSIM, McUsd 0.963 → 0.968, crevices
        0.970 → 0.975 (distant_sun 0.9906 → 0.9888).
    """

    technique: str = "ssao_blur"
    samples: int = 48
    raw_samples: int = 96
    steps: int = 3
    radius: float = 0.5
    bias: float = 0.01
    thickness: float = 0.0
    blur_radius: int = 2
    blur_depth_sigma: float = 0.03
    noise_size: int = 3
    gtao_slices: int = 3
    gtao_steps: int = 12
    gtao_downsample: int = 2
    gtao_layers: int = 2
    ssao_downsample: int = 2
    multibounce: bool = True

    @property
    def effective_thickness(self) -> float:
        """The range-check thickness in metres (``thickness``, or ``radius / 2`` when 0)."""
        return self.thickness if self.thickness > 0.0 else 0.5 * self.radius

    def validate(self, prefix: str = "ao") -> None:
        _check(self.technique in AO_TECHNIQUES, f"{prefix}.technique", f"must be one of {', '.join(AO_TECHNIQUES)} (got {self.technique!r})")
        _check(1 <= self.samples <= 512, f"{prefix}.samples", f"must be in [1, 512] (got {self.samples})")
        _check(isinstance(self.raw_samples, int) and 1 <= self.raw_samples <= 512, f"{prefix}.raw_samples", f"must be an integer in [1, 512] (got {self.raw_samples})")
        _check(1 <= self.steps <= 64, f"{prefix}.steps", f"must be in [1, 64] (got {self.steps})")
        _check(self.radius > 0.0 and math.isfinite(self.radius), f"{prefix}.radius", f"must be a positive number of metres (got {self.radius})")
        _check(self.bias >= 0.0, f"{prefix}.bias", f"must be >= 0 (got {self.bias})")
        _check(self.thickness >= 0.0 and math.isfinite(self.thickness), f"{prefix}.thickness", f"must be >= 0 metres (got {self.thickness})")
        _check(0 <= self.blur_radius <= 32, f"{prefix}.blur_radius", f"must be in [0, 32] (got {self.blur_radius})")
        _check(self.blur_depth_sigma > 0.0, f"{prefix}.blur_depth_sigma", f"must be > 0 (got {self.blur_depth_sigma})")
        _check(1 <= self.noise_size <= 64, f"{prefix}.noise_size", f"must be in [1, 64] (got {self.noise_size})")
        _check(1 <= self.gtao_slices <= 64, f"{prefix}.gtao_slices", f"must be in [1, 64] (got {self.gtao_slices})")
        _check(1 <= self.gtao_steps <= 128, f"{prefix}.gtao_steps", f"must be in [1, 128] (got {self.gtao_steps})")
        _check(self.gtao_layers in (1, 2), f"{prefix}.gtao_layers", f"must be 1 or 2 (got {self.gtao_layers})")
        _check(self.gtao_downsample in (1, 2), f"{prefix}.gtao_downsample", f"must be 1 or 2 (got {self.gtao_downsample})")
        _check(self.ssao_downsample in (1, 2), f"{prefix}.ssao_downsample", f"must be 1 or 2 (got {self.ssao_downsample})")
        _check(isinstance(self.multibounce, bool), f"{prefix}.multibounce", f"must be true or false (got {self.multibounce!r})")


@dataclass(frozen=True)
class ShadingSettings:
    """Shading model, ambient term and display transform.

    ``model = "blinn_phong"``: the normalised Blinn-Phong lobe of DESIGN.md. The Blinn-Phong exponent comes from roughness through α = roughness², then
    n = 2/α² − 2 (Walter et al. 2007's Beckmann-to-Phong mapping), clamped to
    [exponent_min, exponent_max].

    ``model = "ggx"``: Cook-Torrance with the GGX distribution (α = roughness²),
    separable Smith visibility and Schlick Fresnel, over Burley's diffuse —
    the principled BSDF of the references without sheen and clearcoat
    (:func:`rtcompare.gl.maths.ggx_brdf`). Both take the same metal/rough inputs.

    Attributes
    ----------
    model : {"blinn_phong", "ggx"}
    exponent_min, exponent_max : float
        Blinn-Phong only.
    roughness_floor : float
        Roughness below this is raised to it (a perfect mirror has no finite exponent).
    fresnel : bool
        Schlick's Fresnel on the specular lobe (F0 at normal incidence, 1 at grazing).
    light_size_widening : bool
        Widen α by half the light's angular radius before the exponent mapping
        (Karis 2013, "Real Shading in Unreal Engine 4"), so that an area light's
        highlight on a smooth surface has the size of its reflection instead of
        a point's; the normalised lobe keeps the energy. False: n from
        roughness alone. Blinn-Phong only: with GGX it cost 10 dB of shading
        PSNR on box_on_plane (29.5 vs 39.5) and 8 dB on material_grid, GGX's
        long tails already spread a point light's highlight.
    ambient : {"dome", "constant"}
        The ambient radiance is the scene's DomeLight average, or ``ambient_color``.
    ambient_color : (3,) float, W m⁻² sr⁻¹
    exposure : float, stops
        Added to the scene camera's exposure for display.
    transfer : {"srgb", "gamma"}
    gamma : float
    """

    model: str = "blinn_phong"
    exponent_min: float = 1.0
    exponent_max: float = 16384.0
    roughness_floor: float = 0.02
    fresnel: bool = True
    light_size_widening: bool = True
    ambient: str = "dome"
    ambient_color: tuple[float, float, float] = (0.0, 0.0, 0.0)
    exposure: float = 0.0
    transfer: str = "srgb"
    gamma: float = 2.2

    def validate(self, prefix: str = "shading") -> None:
        _check(self.model in SHADING_MODELS, f"{prefix}.model", f"must be one of {', '.join(SHADING_MODELS)} (got {self.model!r})")
        _check(0.0 < self.exponent_min < self.exponent_max, f"{prefix}.exponent_min", "must satisfy 0 < exponent_min < exponent_max")
        _check(0.0 <= self.roughness_floor < 1.0, f"{prefix}.roughness_floor", "must be in [0, 1)")
        _check(self.ambient in AMBIENT_SOURCES, f"{prefix}.ambient", f"must be one of {', '.join(AMBIENT_SOURCES)}")
        _check(len(self.ambient_color) == 3 and all(c >= 0 for c in self.ambient_color), f"{prefix}.ambient_color", "must be three non-negative numbers")
        _check(math.isfinite(self.exposure), f"{prefix}.exposure", "must be finite")
        _check(self.transfer in TRANSFERS, f"{prefix}.transfer", f"must be one of {', '.join(TRANSFERS)}")
        _check(self.gamma > 0.0, f"{prefix}.gamma", "must be > 0")


_GROUPS = {
    "shadows": ShadowSettings,
    "pcf": PCFSettings,
    "pcss": PCSSSettings,
    "raytraced": RayTracedSettings,
    "ao": AOSettings,
    "shading": ShadingSettings,
}


@dataclass(frozen=True)
class RenderSettings:
    """Every setting of the real-time renderer.

    Attributes
    ----------
    shadows, pcf, pcss, raytraced, ao, shading
        One group per technique (see their classes).
    supersample : int
        K×K samples per pixel (1 = one sample at the pixel centre, like the references).
    """

    shadows: ShadowSettings = field(default_factory=ShadowSettings)
    pcf: PCFSettings = field(default_factory=PCFSettings)
    pcss: PCSSSettings = field(default_factory=PCSSSettings)
    raytraced: RayTracedSettings = field(default_factory=RayTracedSettings)
    ao: AOSettings = field(default_factory=AOSettings)
    shading: ShadingSettings = field(default_factory=ShadingSettings)
    supersample: int = 1

    def __post_init__(self) -> None:
        for name in _GROUPS:
            getattr(self, name).validate(name)
        _check(isinstance(self.supersample, int) and 1 <= self.supersample <= 8, "supersample", f"must be an integer in [1, 8] (got {self.supersample})")

    # ------------------------------------------------------------------ editing

    def replace(self, **changes: Any) -> "RenderSettings":
        """Return a copy with dotted keys changed: ``s.replace(**{"ao.radius": 0.3})``.

        Plain keyword names work for groups and top-level fields
        (``s.replace(supersample=2)``).
        """
        groups: dict[str, dict[str, Any]] = {}
        top: dict[str, Any] = {}
        for key, value in changes.items():
            group, _, name = key.partition(".")
            if name:
                groups.setdefault(group, {})[name] = value
            else:
                top[group] = value
        return _apply(self, groups, top, origin="")

    def to_dict(self) -> dict[str, Any]:
        """Nested plain-Python dict (TOML-ready)."""
        out: dict[str, Any] = {}
        for name in _GROUPS:
            out[name] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(getattr(self, name)).items()}
        out["supersample"] = self.supersample
        return out

    def to_toml(self) -> str:
        import tomli_w

        d = self.to_dict()
        top = {"supersample": d.pop("supersample")}
        return tomli_w.dumps(top) + "\n" + tomli_w.dumps(d)

    def save(self, path: str | os.PathLike) -> None:
        """Write the full settings as a TOML profile (atomically)."""
        write_text(path, self.to_toml())

    def digest(self) -> str:
        """Short stable hash of every setting (the report's settings hash)."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:12]

    def reference_key(self) -> dict[str, Any]:
        """The settings the reference images depend on (recorded in their manifests)."""
        return {"ao.radius": self.ao.radius}

    # ------------------------------------------------------------------ loading

    @classmethod
    def from_dict(cls, data: dict[str, Any], origin: str = "") -> "RenderSettings":
        """Defaults overridden by a nested dict as read from TOML; ``origin`` names the source in errors."""
        groups: dict[str, dict[str, Any]] = {}
        top: dict[str, Any] = {}
        for key, value in data.items():
            if key in _GROUPS:
                if not isinstance(value, dict):
                    raise SettingsError(f"{origin}{key}: expected a table")
                groups[key] = value
            elif isinstance(value, dict):
                raise SettingsError(f"{origin}{key}: unknown settings group (expected one of {', '.join(_GROUPS)})")
            else:
                top[key] = value
        return _apply(cls(), groups, top, origin)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "RenderSettings":
        """Read a TOML profile; missing keys keep their defaults."""
        path = Path(path)
        if path.is_dir():
            raise SettingsError(f"{path}: is a directory, not a settings file (TOML)")
        if not path.is_file():
            raise SettingsError(f"{path}: no such settings file")
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise SettingsError(f"{path}: not valid TOML ({exc})") from None
        except UnicodeDecodeError:
            raise SettingsError(f"{path}: not a text file (a settings profile is UTF-8 TOML)") from None
        except OSError as exc:
            raise SettingsError(f"{path}: cannot read the settings file ({exc.strerror or exc})") from None
        return cls.from_dict(data, origin=f"{path}: ")


def _coerce(value: Any, default: Any, key: str) -> Any:
    """Convert a TOML/keyword value to the type of the field's default, or raise naming ``key``."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise SettingsError(f"{key}: expected true or false (got {value!r})")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise SettingsError(f"{key}: expected an integer (got {value!r})")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SettingsError(f"{key}: expected a number (got {value!r})")
        # TOML has nan and inf; no setting means anything by them (an infinite
        # radius or bias only turns into NaN pixels further down).
        if not math.isfinite(value):
            raise SettingsError(f"{key}: expected a finite number (got {value!r})")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise SettingsError(f"{key}: expected a string (got {value!r})")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise SettingsError(f"{key}: expected {len(default)} numbers (got {value!r})")
        return tuple(_coerce(v, d, key) for v, d in zip(value, default))
    raise TypeError(f"unsupported setting type for {key}")


def _apply(base: RenderSettings, groups: dict[str, dict[str, Any]], top: dict[str, Any], origin: str) -> RenderSettings:
    new_groups = {}
    for gname, values in groups.items():
        if gname not in _GROUPS:
            raise SettingsError(f"{origin}{gname}: unknown settings group (expected one of {', '.join(_GROUPS)})")
        current = getattr(base, gname)
        valid = {f.name: f for f in fields(current)}
        kw = {}
        for k, v in values.items():
            if k not in valid:
                raise SettingsError(f"{origin}{gname}.{k}: unknown setting (expected one of {', '.join(valid)})")
            kw[k] = _coerce(v, getattr(current, k), f"{origin}{gname}.{k}")
        new_groups[gname] = dataclasses.replace(current, **kw)
    kw_top = {}
    for k, v in top.items():
        if k in _GROUPS:
            if not isinstance(v, _GROUPS[k]):
                raise SettingsError(f"{origin}{k}: expected a {_GROUPS[k].__name__}")
            new_groups[k] = v
        elif k == "supersample":
            kw_top[k] = _coerce(v, base.supersample, f"{origin}supersample")
        else:
            raise SettingsError(f"{origin}{k}: unknown setting (expected supersample or a group: {', '.join(_GROUPS)})")
    try:
        return dataclasses.replace(base, **new_groups, **kw_top)
    except SettingsError as exc:
        raise SettingsError(f"{origin}{exc}") from None
