"""Run every scene × effect × technique and collect what the report shows.

For each scene: load it, check its references (a stale or missing one stops
the run with the rebuild command, before any rendering), open one GL
``Renderer``, render each *distinct* settings once (:func:`rtcompare.scoring.plan`:
the pcss render serves ``shadows/pcss``, ``direct/pcss``, ``full/pcss`` and the
``default`` rows), score every pair it serves, then write that scene's PNGs on
a small thread pool (Pillow's zlib releases the GIL) and drop the arrays, so
memory stays at one scene's worth.
"""

from __future__ import annotations

import re
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..effects import EFFECTS, SPACE_DISPLAY, Effect
from ..errors import ReferenceStoreError
from ..metrics import MetricError
from ..scoring import RenderJob, floor_target, SceneScorer, Score, check_reference, plan, reference_cost, select
from ..settings import RenderSettings
from . import images

IMG_DIR = "img"


@dataclass
class Row:
    """One technique's line in an effect section (score + its pictures, paths relative to the report)."""

    technique: str
    label: str
    score: Score | None
    error: str = ""
    gl_png: str = ""
    ref_png: str = ""
    err_png: str = ""
    ssim_png: str = ""
    best: bool = False


@dataclass
class EffectSection:
    effect: Effect
    rows: list[Row] = field(default_factory=list)
    err_vmax: float = 1.0
    floor_ssim: float | None = None
    floor_psnr: float | None = None

    @property
    def scored(self) -> list[Row]:
        return [r for r in self.rows if r.score is not None]


@dataclass
class RenderInfo:
    digest: str
    serves: list[str]
    timings: dict[str, float]
    wall_ms: float


@dataclass
class ReferenceInfo:
    aov: str
    floor_psnr: float | None
    floor_ssim: float | None
    cost: dict[str, Any]
    shape: tuple[int, int]


@dataclass
class SceneReport:
    name: str
    slug: str
    source: str = ""
    warnings: list[str] = field(default_factory=list)
    gl_warnings: list[str] = field(default_factory=list)
    reference_warnings: list[str] = field(default_factory=list)
    effects: list[EffectSection] = field(default_factory=list)
    renders: list[RenderInfo] = field(default_factory=list)
    references: list[ReferenceInfo] = field(default_factory=list)
    skipped: str = ""
    resolution: tuple[int, int] = (0, 0)
    load_s: float = 0.0
    score_s: float = 0.0

    @property
    def scores(self) -> list[Score]:
        return [r.score for sec in self.effects for r in sec.rows if r.score is not None]

    @property
    def gl_total_median(self) -> float | None:
        totals = sorted(float(r.timings["total"]) for r in self.renders if "total" in r.timings)
        return totals[len(totals) // 2] if totals else None

    @property
    def all_warnings(self) -> list[tuple[str, str]]:
        # The renderer repeats some loader warnings (an unsupported material input): show each text once.
        seen = set(self.warnings)
        gl = [w for w in dict.fromkeys(self.gl_warnings) if w not in seen]
        return [("scene", w) for w in dict.fromkeys(self.warnings)] + [("GL", w) for w in gl] + [("reference", w) for w in self.reference_warnings]


@dataclass
class ReportData:
    scenes: list[SceneReport]
    profile: RenderSettings
    profile_source: str
    created: str
    wall_s: float = 0.0
    effects: Sequence[Effect] = EFFECTS

    @property
    def scores(self) -> list[Score]:
        return [s for sc in self.scenes for s in sc.scores]


def slugify(name: str, taken: set[str]) -> str:
    """A file-name-safe, unique version of a scene name."""
    base = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "scene"
    slug, i = base, 2
    while slug.lower() in taken:
        slug, i = f"{base}_{i}", i + 1
    taken.add(slug.lower())
    return slug


@dataclass
class SceneSpec:
    """A scene to report on: how the user named it, and whether a missing reference skips it instead of failing."""

    name_or_path: str | Path
    optional: bool = False


def run_pipeline(
    specs: Sequence[SceneSpec],
    out: Path,
    profile: RenderSettings,
    *,
    store: Any,
    load_scene: Callable[[Any], Any],
    renderer_factory: Callable[[Any], Any],
    profile_source: str = "defaults",
    effects: Sequence[Effect] = EFFECTS,
    progress: bool = True,
    workers: int = 2,
) -> ReportData:
    """Score every scene and write the report's images under ``out/img``.

    Parameters
    ----------
    specs : sequence of SceneSpec
    out : Path
        The report folder (images go to ``out/img/<scene>/``).
    profile : RenderSettings
    store : ReferenceStore-like
    load_scene : callable
        Name or path → Scene.
    renderer_factory : callable
        Scene → context manager yielding an object with ``render(settings, w, h)``
        (``rtcompare.gl.Renderer``).
    effects : sequence of Effect
    progress : bool
        Show a tqdm progress bar on stderr (one step per GL render).
    workers : int
        Threads writing PNGs.

    Returns
    -------
    ReportData
    """
    from datetime import datetime, timezone

    from tqdm import tqdm

    t_start = time.perf_counter()
    pairs = select(effects=effects)
    jobs = plan(pairs, profile)
    created = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    scenes: list[SceneReport] = []
    taken: set[str] = set()
    # Load every scene and check every reference first: a typo or a stale
    # reference fails in seconds, before any rendering.
    loaded = []
    for spec in specs:
        t0 = time.perf_counter()
        scene = load_scene(spec.name_or_path)
        rep = SceneReport(name=scene.name, slug=slugify(scene.name, taken), source=str(getattr(scene, "source", "")), warnings=list(getattr(scene, "warnings", ())))
        rep.load_s = time.perf_counter() - t0
        try:
            _check_references(store, scene, jobs)
        except ReferenceStoreError as exc:
            if not spec.optional:
                raise
            rep.skipped = str(exc)
        scenes.append(rep)
        loaded.append(scene)
    todo = [(rep, scene) for rep, scene in zip(scenes, loaded) if not rep.skipped]
    bar = tqdm(total=len(todo) * len(jobs), desc="report", unit="render", disable=not progress, dynamic_ncols=True, leave=True)
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        try:
            for rep, scene in todo:
                bar.set_postfix_str(rep.name[-30:])
                t1 = time.perf_counter()
                _score_scene(rep, scene, jobs, pairs, store, renderer_factory, out, pool, bar)
                rep.score_s = time.perf_counter() - t1
        finally:
            bar.close()
    return ReportData(scenes=scenes, profile=profile, profile_source=profile_source, created=created, wall_s=time.perf_counter() - t_start, effects=effects)


def _check_references(store: Any, scene: Any, jobs: Iterable[RenderJob]) -> None:
    seen = set()
    for job in jobs:
        for eff, _ in job.pairs:
            key = (eff.ref_aov, str(sorted(job.settings.reference_key().items())))
            if key not in seen:
                seen.add(key)
                check_reference(store, scene, job.settings, eff.ref_aov)


def _score_scene(rep: SceneReport, scene: Any, jobs: list[RenderJob], pairs, store, renderer_factory, out: Path, pool: ThreadPoolExecutor, bar) -> None:
    scorer = SceneScorer(scene, None, store)
    by_pair: dict[tuple[str, str], Score] = {}
    errors: dict[tuple[str, str], str] = {}
    gl_images: dict[tuple[str, str], str] = {}  # (digest, gl_aov) -> png path
    pair_settings: dict[tuple[str, str], RenderSettings] = {}
    pending: list[Any] = []
    img_rel = f"{IMG_DIR}/{rep.slug}"
    img_dir = out / IMG_DIR / rep.slug

    def submit(rel: str, arr: np.ndarray) -> str:
        pending.append(pool.submit(images.write_png_fast, out / rel, arr))
        return rel

    with renderer_factory(scene) as renderer:
        scorer.renderer = renderer
        for job in jobs:
            refs = {eff.ref_aov: scorer.reference(eff.ref_aov, job.settings) for eff, _ in job.pairs}
            first = next(iter(refs.values()))
            h, w = int(first.image.shape[0]), int(first.image.shape[1])
            rep.resolution = (w, h)
            t0 = time.perf_counter()
            result = scorer.render(job, w, h)
            wall_ms = (time.perf_counter() - t0) * 1e3
            rep.renders.append(RenderInfo(job.digest, [f"{e.name}/{t.name}" for e, t in job.pairs], dict(getattr(result, "timings", {})), wall_ms))
            for eff, tech in job.pairs:
                pair_settings[(eff.name, tech.name)] = job.settings
                try:
                    (s,), _ = scorer.score_job(RenderJob(job.settings, job.digest, ((eff, tech),)), keep_maps=True, result=result)
                except MetricError as exc:  # e.g. nothing lit: shown in the report as unscored
                    errors[(eff.name, tech.name)] = str(exc)
                    continue
                by_pair[(eff.name, tech.name)] = s
                key = (job.digest, eff.gl_aov)
                if key not in gl_images:
                    gl_images[key] = submit(f"{img_rel}/gl_{eff.gl_aov}_{job.digest}.png", s.maps.image)
            del result
            bar.update(1)
    rep.gl_warnings = list(scorer.gl_warnings)

    # references (one PNG per AOV, in the effect's comparison space)
    ref_images: dict[str, str] = {}
    map_images: dict[tuple[str, str], tuple[str, str]] = {}
    seen_aovs = []
    for eff in dict.fromkeys(e for e, _ in pairs):
        ref = scorer.reference(eff.ref_aov, pair_settings[(eff.name, eff.techniques[0].name)])
        if eff.ref_aov not in seen_aovs:
            seen_aovs.append(eff.ref_aov)
            img = ref.image
            rep.references.append(ReferenceInfo(eff.ref_aov, _f(ref.floor_psnr), _f(ref.floor_ssim), reference_cost(ref), (int(img.shape[1]), int(img.shape[0]))))
            target = floor_target(ref)
            if _f(ref.floor_psnr) is not None and ref.floor_psnr < target:
                rep.reference_warnings.append(f"{eff.ref_aov}: noise floor {ref.floor_psnr:.1f} dB is under its {target:g} dB target")
        sec = EffectSection(eff, floor_ssim=_f(ref.floor_ssim), floor_psnr=_f(ref.floor_psnr))
        scored = [by_pair[(eff.name, t.name)] for t in eff.techniques if (eff.name, t.name) in by_pair]
        sec.err_vmax = images.error_scale([s.maps.abs_error for s in scored], [s.maps.mask for s in scored])
        best = max((s.ssim for s in scored), default=None)
        for t in eff.techniques:
            s = by_pair.get((eff.name, t.name))
            row = Row(t.name, t.label, s.without_maps() if s else None, error=errors.get((eff.name, t.name), ""))
            if s is not None:
                m = s.maps
                if eff.ref_aov not in ref_images:
                    ref_images[eff.ref_aov] = submit(f"{img_rel}/ref_{eff.ref_aov}.png", m.reference)
                row.ref_png = ref_images[eff.ref_aov]
                row.gl_png = gl_images[(s.settings_digest, eff.gl_aov)]
                key = (eff.name, s.settings_digest)  # "default" is often the same render as a named technique
                if key not in map_images:
                    map_images[key] = (
                        submit(f"{img_rel}/err_{eff.name}_{t.name}.png", images.apply_colormap(m.abs_error, 0.0, sec.err_vmax, images.ERROR_CMAP, m.mask)),
                        submit(f"{img_rel}/ssim_{eff.name}_{t.name}.png", images.apply_colormap(m.ssim, images.SSIM_MIN, 1.0, images.SSIM_CMAP, m.mask)),
                    )
                row.err_png, row.ssim_png = map_images[key]
                row.best = best is not None and len(scored) > 1 and s.ssim == best
            sec.rows.append(row)
        rep.effects.append(sec)
    by_pair.clear()
    for fut in pending:
        fut.result()  # re-raise a failed write here, not silently
    img_dir.mkdir(parents=True, exist_ok=True)


def _f(x: Any) -> float | None:
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return None if v != v else v
