"""Run every scene × effect × technique and collect what the report shows.

For each scene: load it and check its references first (a typo in a scene
name fails in seconds, before any rendering), open one GL ``Renderer``, render
each *distinct* settings once (:func:`rtcompare.scoring.plan`: the pcss render
serves ``shadows/pcss``, ``direct/pcss``, ``full/pcss`` and the ``default``
rows), score every pair it serves, then write that scene's PNGs on a small
thread pool (Pillow's zlib releases the GIL) and drop the arrays, so memory
stays at one scene's worth.

Partial results: what cannot be scored is skipped, never the whole report.
A missing, stale or corrupt reference skips the (effect, technique) pairs that
compare against it (a settings none of whose pairs is left is not rendered); an
effect with no pixel to score (``shadows`` on a stage with no light) skips that
pair; a scene whose file does not load, or that has no reference at all, is
skipped as a whole. Each :class:`rtcompare.scoring.Skipped` carries the reason
and the command that fixes it, and the report shows them. A scene *name* that is
neither a built-in nor a file is bad input and still raises.
"""

from __future__ import annotations

import math
import os
import re
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..fsutil import make_dirs
from ..effects import EFFECTS, Effect
from ..errors import ReferenceStoreError, RtcompareError
from ..scoring import SCENE_ERROR, RenderJob, SceneScorer, Score, Skipped, floor_target, plan, rebuild_command, reference_backends, reference_cost, select
from ..settings import RenderSettings
from . import images, viewer

IMG_DIR = "img"


@dataclass
class Row:
    """One technique's line in an effect section (score + its pictures, paths relative to the report)."""

    technique: str
    label: str
    score: Score | None
    error: str = ""
    skip: Skipped | None = None
    gl_png: str = ""
    ref_png: str = ""
    err_png: str = ""
    ssim_png: str = ""
    flip_png: str = ""  # display-space effects only (ꟻLIP map)
    best: bool = False
    # Within the reference's noise (1 − ceiling) of the row's best SSIM, with another
    # score: the reference cannot rank them, so nobody wins (``best`` stays False).
    tie: bool = False


def mark_ties(ssims: list[float], ceiling: float | None, renders: list[str] | None = None) -> list[bool]:
    """Which scores of a row tie for first place, given the reference's SSIM ceiling.

    The best and the second best tie when they are within noise of each other
    (:func:`rtcompare.metrics.within_noise`: closer than 1 − ceiling); every score
    within noise of the best then shares the tie. ``renders`` (e.g. settings digests)
    names the image each score is of: scores of one image count once (``default`` is
    often the same render as a named technique, and is not its rival). No ceiling, or
    fewer than two distinct images: no tie.
    """
    from ..metrics import within_noise

    renders = renders if renders is not None else [str(i) for i in range(len(ssims))]
    distinct: dict[str, float] = {}
    for x, r in zip(ssims, renders):
        if math.isfinite(x):
            distinct.setdefault(r, x)
    finite = sorted(distinct.values(), reverse=True)
    if len(finite) < 2 or not within_noise(finite[0], finite[1], ceiling):
        return [False] * len(ssims)
    return [math.isfinite(x) and within_noise(finite[0], x, ceiling) for x in ssims]


@dataclass
class EffectSection:
    effect: Effect
    rows: list[Row] = field(default_factory=list)
    err_vmax: float = 1.0
    floor_ssim: float | None = None
    floor_psnr: float | None = None
    ceiling_ssim: float | None = None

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
    optional: bool = False
    skips: list[Skipped] = field(default_factory=list)
    gl_info: dict[str, str] | None = None
    reference_backend: list[dict[str, str]] = field(default_factory=list)
    resolution: tuple[int, int] = (0, 0)
    load_s: float = 0.0
    score_s: float = 0.0

    @property
    def scores(self) -> list[Score]:
        return [r.score for sec in self.effects for r in sec.rows if r.score is not None]

    @property
    def partial(self) -> bool:
        """Something of this scene was not scored."""
        return bool(self.skips)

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
    #: This run against a baseline report (:class:`.changes.ChangeSet`), when there is one.
    changes: Any = None
    #: The run history the index plots (:mod:`.changes`), this run last; empty without a history file.
    history: list[dict[str, Any]] = field(default_factory=list)

    @property
    def scores(self) -> list[Score]:
        return [s for sc in self.scenes for s in sc.scores]

    @property
    def skipped(self) -> list[Skipped]:
        """Every (scene, effect, technique) not scored, in report order (a whole scene is one item)."""
        return [sk for sc in self.scenes for sk in sc.skips]

    @property
    def gl_info(self) -> dict[str, str] | None:
        """The GL vendor / renderer / version that rendered (the first scene's; one context type per run)."""
        return next((sc.gl_info for sc in self.scenes if sc.gl_info), None)

    @property
    def reference_backend(self) -> list[dict[str, str]]:
        """The distinct Mitsuba variants and versions of the references used."""
        out: list[dict[str, str]] = []
        for sc in self.scenes:
            out += [b for b in sc.reference_backend if b not in out]
        return out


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
    """A scene to report on: how the user named it, and whether the report found it itself (../shared).

    Any scene that cannot be scored is skipped with the reason, optional or
    not; ``optional`` is recorded in report.json.
    """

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
    # Load every scene and check every reference first: a typo in a scene
    # name fails in seconds, before any rendering, and the progress bar knows its length.
    todo = []
    for spec in specs:
        t0 = time.perf_counter()
        try:
            scene = load_scene(spec.name_or_path)
        except RtcompareError as exc:
            if not _names_a_file(spec.name_or_path):
                raise  # not a scene at all: bad input, the run stops
            name = _scene_name(spec.name_or_path)
            rep = SceneReport(name=name, slug=slugify(name, taken), source=str(spec.name_or_path), skipped=str(exc), optional=spec.optional)
            rep.skips = [Skipped(name, None, None, str(exc), SCENE_ERROR)]
            rep.load_s = time.perf_counter() - t0
            scenes.append(rep)
            continue
        rep = SceneReport(name=scene.name, slug=slugify(scene.name, taken), source=str(getattr(scene, "source", "")), warnings=list(getattr(scene, "warnings", ())), optional=spec.optional)
        rep.load_s = time.perf_counter() - t0
        # Checked (not read) here: the images are read scene by scene, so memory stays at one scene's worth.
        statuses = _check_statuses(store, scene, jobs)
        n_ready = sum(any(statuses[(e.ref_aov, job.digest)] == "ok" for e, _ in job.pairs) for job in jobs)
        if not n_ready and all(st == "missing" for st in statuses.values()):
            # Never built (e.g. a scene of ../shared): one item, not one per effect and technique.
            root = Path(getattr(store, "root", "references"))
            rep.skipped = f"{root / scene.name}: every reference is missing (none built yet)"
            rep.skips = [Skipped(scene.name, None, None, rep.skipped, "missing", rebuild_command(scene, root=root))]
        scenes.append(rep)
        if not rep.skipped:
            todo.append((rep, scene, n_ready))
    bar = tqdm(total=sum(n for *_, n in todo), desc="report", unit="render", disable=not progress, dynamic_ncols=True, leave=True)
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        try:
            for rep, scene, n_ready in todo:
                bar.set_postfix_str(rep.name[-30:])
                t1 = time.perf_counter()
                _score_scene(rep, scene, SceneScorer(scene, None, store), n_ready, jobs, pairs, renderer_factory, out, pool, bar)
                rep.score_s = time.perf_counter() - t1
        finally:
            bar.close()
    return ReportData(
        scenes=scenes, profile=profile, profile_source=profile_source, created=created, wall_s=time.perf_counter() - t_start,
        effects=effects,
    )


def _check_statuses(store: Any, scene: Any, jobs: Sequence[RenderJob]) -> dict[tuple[str, str], str]:
    """(reference AOV, job digest) → the reference's status for that job's settings (checked once per distinct key)."""
    from ..scoring import check_reference

    by_key: dict[tuple[str, str], str] = {}
    out = {}
    for job in jobs:
        rk = str(sorted(job.settings.reference_key().items()))
        for eff, _ in job.pairs:
            key = (eff.ref_aov, rk)
            if key not in by_key:
                try:
                    check_reference(store, scene, job.settings, eff.ref_aov)
                    by_key[key] = "ok"
                except ReferenceStoreError as exc:
                    by_key[key] = exc.status or "unreadable"
            out[(eff.ref_aov, job.digest)] = by_key[key]
    return out


def _names_a_file(name_or_path: Any) -> bool:
    """A built-in name or an existing file: a load failure is then the file's, and skips the scene."""
    from ..scene.builtin import BUILTIN_SCENES

    text = os.fspath(name_or_path)
    return text in BUILTIN_SCENES or Path(text).expanduser().is_file()


def _scene_name(name_or_path: Any) -> str:
    from ..scene.builtin import scene_name

    return scene_name(name_or_path)


def _score_scene(rep: SceneReport, scene: Any, scorer: SceneScorer, n_ready: int, jobs: list[RenderJob], pairs, renderer_factory, out: Path, pool: ThreadPoolExecutor, bar) -> None:
    """Read the scene's references, render the jobs that still have a usable one, score them, build ``rep.effects``."""
    by_pair: dict[tuple[str, str], Score] = {}
    gl_images: dict[tuple[str, str], str] = {}  # (digest, gl_aov) -> png path
    pair_settings = {(e.name, t.name): job.settings for job in jobs for e, t in job.pairs}
    gl_aov = {e.name: e.gl_aov for e, _ in pairs}
    pending: list[Any] = []
    img_rel = f"{IMG_DIR}/{rep.slug}"
    img_dir = out / IMG_DIR / rep.slug

    def submit(rel: str, arr: np.ndarray) -> str:
        pending.append(pool.submit(images.write_png_fast, out / rel, arr))
        return rel

    def submit_data(rel_png: str, write: Callable[..., None], *arrays: np.ndarray) -> None:
        """The compare viewer's data script beside a PNG (:mod:`.viewer`)."""
        pending.append(pool.submit(write, out, viewer.js_path(rel_png), *arrays))

    ready = []
    for job in jobs:
        ok, dropped = scorer.usable(job)
        rep.skips += dropped
        if ok is not None:
            ready.append(ok)
    if n_ready > len(ready):  # a file that passed its check but could not be read: that render is not made
        bar.update(n_ready - len(ready))
    if ready:  # no GL context for a scene none of whose references can be used
        with renderer_factory(scene) as renderer:
            scorer.renderer = renderer
            info = getattr(renderer, "gl_info", None)
            rep.gl_info = dict(info) if info else None
            for job in ready:
                first = scorer.reference(job.pairs[0][0].ref_aov, job.settings)
                h, w = int(first.image.shape[0]), int(first.image.shape[1])
                rep.resolution = (w, h)
                t0 = time.perf_counter()
                result = scorer.render(job, w, h)
                wall_ms = (time.perf_counter() - t0) * 1e3
                rep.renders.append(RenderInfo(job.digest, [f"{e.name}/{t.name}" for e, t in job.pairs], dict(getattr(result, "timings", {})), wall_ms))
                scores, _ = scorer.score_job(job, keep_maps=True, result=result, skipped=rep.skips)
                for s in scores:
                    by_pair[(s.effect, s.technique)] = s
                    key = (job.digest, gl_aov[s.effect])
                    if key not in gl_images:
                        gl_images[key] = submit(f"{img_rel}/gl_{key[1]}_{job.digest}.png", s.maps.image)
                        submit_data(gl_images[key], viewer.write_value_js, s.maps.image)
                del result, scores
                bar.update(1)
    rep.gl_warnings = list(scorer.gl_warnings)
    order = {(e.name, t.name): i for i, (e, t) in enumerate(pairs)}
    rep.skips.sort(key=lambda sk: order.get((sk.effect, sk.technique), -1))
    skip_of = {(sk.effect, sk.technique): sk for sk in rep.skips}

    # references (one PNG per AOV, in the effect's comparison space)
    ref_images: dict[str, str] = {}
    map_images: dict[tuple[str, str], tuple[str, str]] = {}
    seen_aovs = []
    for eff in dict.fromkeys(e for e, _ in pairs):
        try:
            ref = scorer.reference(eff.ref_aov, pair_settings[(eff.name, eff.techniques[0].name)])
        except ReferenceStoreError:
            ref = None  # its rows say why
        if ref is not None and eff.ref_aov not in seen_aovs:
            seen_aovs.append(eff.ref_aov)
            img = ref.image
            rep.references.append(ReferenceInfo(eff.ref_aov, _f(ref.floor_psnr), _f(ref.floor_ssim), reference_cost(ref), (int(img.shape[1]), int(img.shape[0]))))
            target = floor_target(ref)
            if _f(ref.floor_psnr) is not None and ref.floor_psnr < target:
                rep.reference_warnings.append(f"{eff.ref_aov}: noise floor {ref.floor_psnr:.1f} dB is under its {target:g} dB target")
        sec = EffectSection(eff, floor_ssim=_f(ref.floor_ssim) if ref else None, floor_psnr=_f(ref.floor_psnr) if ref else None)
        scored = [by_pair[(eff.name, t.name)] for t in eff.techniques if (eff.name, t.name) in by_pair]
        sec.err_vmax = images.error_scale([s.maps.abs_error for s in scored], [s.maps.mask for s in scored])
        best = max((s.ssim for s in scored), default=None)
        sec.ceiling_ssim = next((s.ceiling_ssim for s in scored if s.ceiling_ssim is not None), None)
        tied = mark_ties([s.ssim for s in scored], sec.ceiling_ssim, [s.settings_digest for s in scored])
        tied_ssims = {s.ssim for s, t in zip(scored, tied) if t}
        for t in eff.techniques:
            s = by_pair.get((eff.name, t.name))
            sk = skip_of.get((eff.name, t.name))
            row = Row(t.name, t.label, s.without_maps() if s else None, error=sk.reason if sk else "", skip=sk)
            if s is not None:
                m = s.maps
                if eff.ref_aov not in ref_images:
                    ref_images[eff.ref_aov] = submit(f"{img_rel}/ref_{eff.ref_aov}.png", m.reference)
                    submit_data(ref_images[eff.ref_aov], viewer.write_value_js, m.reference)
                row.ref_png = ref_images[eff.ref_aov]
                row.gl_png = gl_images[(s.settings_digest, eff.gl_aov)]
                key = (eff.name, s.settings_digest)  # "default" is often the same render as a named technique
                if key not in map_images:
                    map_images[key] = (
                        submit(f"{img_rel}/err_{eff.name}_{t.name}.png", images.apply_colormap(m.abs_error, 0.0, sec.err_vmax, images.ERROR_CMAP, m.mask)),
                        submit(f"{img_rel}/ssim_{eff.name}_{t.name}.png", images.apply_colormap(m.ssim, images.SSIM_MIN, 1.0, images.SSIM_CMAP, m.mask)),
                        submit(f"{img_rel}/flip_{eff.name}_{t.name}.png", images.apply_colormap(m.flip, 0.0, 1.0, images.FLIP_CMAP, m.mask)) if m.flip is not None else "",
                    )
                    submit_data(map_images[key][1], viewer.write_ssim_js, m.ssim, m.mask)
                row.err_png, row.ssim_png, row.flip_png = map_images[key]
                row.tie = s.ssim in tied_ssims
                row.best = best is not None and len(scored) > 1 and s.ssim == best and not row.tie
            sec.rows.append(row)
        rep.effects.append(sec)
    rep.reference_backend = reference_backends(scorer.loaded_references)
    by_pair.clear()
    for fut in pending:
        fut.result()  # re-raise a failed write here, not silently
    make_dirs(img_dir, "--out")


def _f(x: Any) -> float | None:
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return None if v != v else v
