"""Parameter search against the references: ``rtcompare tune``.

An Optuna study (seeded TPE; multi-objective TPE for ``--metric both``) searches
one technique's declared space (:mod:`rtcompare.search_space`). A trial applies
the suggested values on top of the base profile (the defaults, or ``--profile``,
with the technique switched on), renders every tuning scene through one
``rtcompare.gl.Renderer`` per scene (context, buffers, programs and — where the
trial leaves their kind and size alone — shadow maps are reused) and scores
the effect with :class:`rtcompare.scoring.SceneScorer`; the objective is the
mean masked SSIM (or PSNR) over the tuning scenes.

The hold-out scenes never enter the search. Once it ends, the base profile and
the best one are scored on the tuning *and* the hold-out scenes; a hold-out
scene that the tuned profile scores lower than the base is over-fitting, and
the tuner prints a warning for it (and records it in the JSON).

References at the tuning resolution. A score compares pixel-centre-aligned
images, so a 256² study needs 256² references, rendered at 256² (a downsampled
512² image is not the pixel-centre estimate at 256²). :func:`ensure_references`
builds the cheap AOVs a study reads (its effect's AOV, plus ``visibility`` for
the lit mask) on demand into a cache outside the repository
(``$RTCOMPARE_TUNE_CACHE``, else ``$XDG_CACHE_HOME/rtcompare/references-RES``,
else ``~/.cache/rtcompare/references-RES``), a :class:`ReferenceStore` keyed
like the committed one, so a changed scene or AO radius rebuilds it. At 512²
the committed references are used.

Storage. The default is an Optuna journal file beside ``--out``
(``tuned.journal``; appends under a file lock, so several processes on one
machine can share it); ``sqlite:///PATH`` works the same way; any other Optuna
RDB URL (``postgresql://user:pw@host/db``) lets workers on several machines
share a study. ``--workers W`` starts W processes on the same storage, each
with sampler seed ``seed + i``; together they run ``--trials`` trials. A study
that already exists in the storage is resumed (its trials count toward the best).
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from .errors import RtcompareError
from .settings import RenderSettings

DEFAULT_RESOLUTION = 256
METRICS = ("ssim", "psnr", "both")
#: PSNR of identical images is infinite; the objective caps it (dB).
PSNR_CAP = 100.0
#: A hold-out score below the base by more than this counts as a drop (over-fitting).
HOLDOUT_TOLERANCE = {"ssim": 1e-4, "psnr": 0.01}


class TuneError(RtcompareError):
    """Bad input to ``rtcompare tune`` (an option, a storage URL, a scene list)."""


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class TuneConfig:
    """Everything one study needs; picklable (it is handed to worker processes).

    Attributes
    ----------
    effect, technique : str
    scenes, holdout : tuple of str
        Built-in names or USD paths.
    trials : int
        Trials to add to the study (all workers together).
    timeout : float or None, s
        Stop starting trials after this long (each worker).
    metric : {"ssim", "psnr", "both"}
    resolution : int, pixels (square)
    storage : str
        Optuna storage URL (``journal:PATH``, ``sqlite:///PATH``, ``postgresql://...``).
    study : str
    seed : int
    workers : int
    base : dict
        :meth:`RenderSettings.to_dict` of the base profile (before the technique).
    references : str
        Root of the reference store at ``resolution``.
    rig : str
        ``--rig``: ``auto``, ``none`` or a rig layer's path (:mod:`rtcompare.scene.rig`).
    """

    effect: str
    technique: str
    scenes: tuple[str, ...]
    holdout: tuple[str, ...] = ()
    trials: int = 50
    timeout: float | None = None
    metric: str = "ssim"
    resolution: int = DEFAULT_RESOLUTION
    storage: str = ""
    study: str = ""
    seed: int = 0
    workers: int = 1
    base: dict = field(default_factory=dict)
    references: str = ""
    rig: str = "auto"

    @property
    def base_settings(self) -> RenderSettings:
        """The base profile with the study's technique switched on."""
        from .effects import get_effect

        profile = RenderSettings.from_dict(self.base) if self.base else RenderSettings()
        return get_effect(self.effect).settings_for(self.technique, profile)

    @property
    def objectives(self) -> tuple[str, ...]:
        return ("ssim", "psnr") if self.metric == "both" else (self.metric,)


def default_cache_root(resolution: int) -> Path:
    """Where the tuning-resolution references live (never inside the repository)."""
    env = os.environ.get("RTCOMPARE_TUNE_CACHE")
    if env:
        return Path(env) / f"references-{resolution}"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rtcompare" / f"references-{resolution}"


def reference_store(resolution: int, root: str | os.PathLike | None = None) -> Any:
    """The store a study at ``resolution`` scores against.

    ``root`` given: that folder. Otherwise the committed ``references/`` at 512²
    and :func:`default_cache_root` at any other size.
    """
    from .reference.store import ReferenceStore

    if root:
        return ReferenceStore(Path(root))
    if resolution == 512:
        from . import scoring

        return scoring.default_store()
    return ReferenceStore(default_cache_root(resolution))


def needed_aovs(effect: Any) -> tuple[str, ...]:
    """Reference AOVs a study of ``effect`` reads: its own, and visibility for the lit mask."""
    from .effects import MASK_GEOMETRY_LIT

    aovs = [effect.ref_aov]
    if effect.mask == MASK_GEOMETRY_LIT and "visibility" not in aovs:
        aovs.append("visibility")
    return tuple(aovs)


def ensure_references(scene: Any, aovs: Sequence[str], resolution: int, settings: RenderSettings, store: Any, *, log: Callable[[str], None] = print) -> list[str]:
    """Build the AOVs of ``scene`` that ``store`` lacks (or has stale) at ``resolution``².

    Each is rendered at that resolution by :func:`rtcompare.reference.render.render_reference`
    (adaptive, to its usual noise-floor target) and saved through the store's
    transaction, under the scene's build lock (another process building the
    same scene is waited for). Returns the AOVs built.
    """
    from .reference.render import render_reference

    def stale(aov: str) -> bool:
        return store.check(scene, settings, aov, resolution=(resolution, resolution))[0] != "ok"

    todo = [a for a in aovs if stale(a)]
    if not todo:
        return []
    built = []
    ms = None
    with store.lock(scene.name, wait=True):
        store.recover(scene.name)
        for aov in todo:
            if not stale(aov):  # another process built it while we waited
                continue
            if ms is None:
                from .reference.convert import to_mitsuba

                ms = to_mitsuba(scene, resolution, resolution)
            t0 = time.perf_counter()
            res = render_reference(scene, aov, resolution, resolution, settings, mitsuba_scenes=ms)
            store.save(scene, res, settings, force=True)
            log(f"{scene.name}/{aov}: built the {resolution}² reference in {time.perf_counter() - t0:.1f} s ({res.spp} spp, floor {res.floor_psnr:.1f} dB) in {store.root}")
            built.append(aov)
    return built


# --------------------------------------------------------------------------- evaluation


#: Passes an effect's GL AOV does not read, switched off while tuning it (the AOV is bit-identical
#: without them; ``tests/test_tune.py`` checks it): visibility does not read SSAO, AO does not read
#: the shadow maps, and ``shading`` is the unshadowed, un-occluded direct term.
UNUSED_PASSES: dict[str, dict[str, str]] = {
    "shadows": {"ao.technique": "none"},
    "ao": {"shadows.technique": "none"},
    "shading": {"ao.technique": "none", "shadows.technique": "none"},
}


def render_settings(effect_name: str, settings: RenderSettings) -> RenderSettings:
    """``settings`` with the passes ``effect_name`` does not read switched off (a trial's render)."""
    off = UNUSED_PASSES.get(effect_name)
    return settings.replace(**off) if off else settings


class Evaluator:
    """Renders and scores one effect/technique on a fixed list of scenes, many settings.

    One GL context, one ``Renderer`` per scene (built once), one
    :class:`~rtcompare.scoring.SceneScorer` per scene (each reference loaded once).
    Use as a context manager.

    Parameters
    ----------
    scenes : sequence of Scene
    effect : Effect
    technique : Technique
    store : ReferenceStore-like
    renderer_factory : callable(scene, ctx) -> Renderer, optional
    """

    def __init__(self, scenes: Sequence[Any], effect: Any, technique: Any, store: Any, *, renderer_factory: Callable[..., Any] | None = None) -> None:
        self.scenes = list(scenes)
        self.effect = effect
        self.technique = technique
        self.store = store
        self._factory = renderer_factory
        self._ctx = None
        self._renderers: list[Any] = []
        self.scorers: list[Any] = []

    def __enter__(self) -> "Evaluator":
        from .scoring import SceneScorer

        try:
            if self._factory is None:
                from .gl import Renderer
                from .gl.context import create_context

                self._ctx = create_context()
                for s in self.scenes:
                    self._renderers.append(Renderer(s, self._ctx))
            else:
                for s in self.scenes:
                    self._renderers.append(self._factory(s))
        except BaseException:
            self.release()
            raise
        self.scorers = [SceneScorer(s, r, self.store) for s, r in zip(self.scenes, self._renderers)]
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def release(self) -> None:
        for r in self._renderers:
            r.release() if hasattr(r, "release") else r.__exit__(None, None, None)
        self._renderers = []
        if self._ctx is not None:
            self._ctx.release()
            self._ctx = None

    @property
    def gl_info(self) -> dict | None:
        return dict(getattr(self._renderers[0], "gl_info", None) or {}) if self._renderers else None

    def evaluate(self, settings: RenderSettings) -> dict[str, Any]:
        """Scene name -> :class:`~rtcompare.scoring.Score` of the effect rendered with ``settings``."""
        from .scoring import RenderJob

        settings = render_settings(self.effect.name, settings)
        job = RenderJob(settings, settings.digest(), ((self.effect, self.technique),))
        # The objectives are SSIM and PSNR (objective_values): no ꟻLIP (most of a display-space trial).
        return {sc.scene.name: sc.score_job(job, flip=False)[0][0] for sc in self.scorers}


def objective_values(scores: dict[str, Any], objectives: Sequence[str]) -> list[float]:
    """Mean SSIM and/or PSNR (capped at :data:`PSNR_CAP`) over the scenes."""
    out = []
    for name in objectives:
        vals = [min(getattr(s, name), PSNR_CAP) if name == "psnr" else getattr(s, name) for s in scores.values()]
        out.append(float(sum(vals) / len(vals)))
    return out


def score_summary(scores: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Scene -> {ssim, psnr} (PSNR capped), JSON-ready."""
    return {k: {"ssim": round(float(s.ssim), 6), "psnr": round(min(float(s.psnr), PSNR_CAP), 4)} for k, s in scores.items()}


def _mean(summary: dict[str, dict[str, float]]) -> dict[str, float]:
    if not summary:
        return {}
    return {m: round(sum(v[m] for v in summary.values()) / len(summary), 6) for m in ("ssim", "psnr")}


# --------------------------------------------------------------------------- storage / study


def default_storage(out: str | os.PathLike) -> str:
    """``journal:<out without suffix>.journal``: the local default, safe for several processes."""
    return f"journal:{Path(out).with_suffix('.journal')}"


def make_storage(url: str) -> Any:
    """An Optuna storage for ``url``; :class:`TuneError` naming ``--storage`` when it is malformed or unreachable.

    ``journal:PATH`` (or a path ending in ``.journal``) is a journal file;
    anything with ``://`` is an SQLAlchemy URL for Optuna's RDB storage
    (``sqlite:///study.db``, ``postgresql://user:pw@host:5432/db``).
    """
    import optuna

    if url.startswith("journal:") or (("://" not in url) and url.endswith(".journal")):
        path = Path(url[len("journal:"):] if url.startswith("journal:") else url)
        if not str(path):
            raise TuneError(f"--storage {url!r}: journal: needs a file path (journal:study.journal)")
        if path.is_dir():
            raise TuneError(f"--storage {url!r}: {path} is a folder, not a journal file")
        if not path.parent.is_dir():
            raise TuneError(f"--storage {url!r}: folder {path.parent} does not exist")
        from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock, JournalStorage

        try:
            return JournalStorage(JournalFileBackend(str(path), lock_obj=JournalFileOpenLock(str(path))))
        except OSError as exc:
            raise TuneError(f"--storage {url!r}: cannot open {path} ({exc.strerror or exc})") from None
    if "://" not in url:
        raise TuneError(f"--storage {url!r}: not a storage URL (expected journal:PATH, sqlite:///PATH or postgresql://USER:PW@HOST/DB)")
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError, SQLAlchemyError

    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError) as exc:
        raise TuneError(f"--storage {url!r}: malformed URL ({exc})") from None
    if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
        folder = Path(parsed.database).parent
        if not folder.is_dir():
            raise TuneError(f"--storage {url!r}: folder {folder} does not exist")
    if parsed.get_backend_name() == "sqlite" and parsed.database in (None, "", ":memory:"):
        raise TuneError(f"--storage {url!r}: an in-memory database cannot be shared; name a file (sqlite:///study.db)")
    sqlite = parsed.get_backend_name() == "sqlite"
    try:
        storage = optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}} if sqlite else None)
        if sqlite:
            _serialise_sqlite_transactions(storage.engine)
        return storage
    except (NoSuchModuleError, ModuleNotFoundError, ImportError) as exc:
        raise TuneError(f"--storage {_redact(url)}: no database driver for {parsed.drivername!r} ({exc}); e.g. pip install psycopg2-binary for PostgreSQL") from None
    except (SQLAlchemyError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise TuneError(f"--storage {_redact(url)}: cannot open the database ({first})") from None


def _serialise_sqlite_transactions(engine: Any) -> None:
    """Make every transaction on ``engine`` take SQLite's write lock when it begins.

    Optuna pops a queued trial by reading its state and then writing RUNNING,
    relying on ``SELECT ... FOR UPDATE``, which SQLite ignores: two processes
    that read the same WAITING trial before either writes both run it, and the
    second to finish fails with "Cannot tell a COMPLETE trial" (optuna#4002).
    ``BEGIN IMMEDIATE`` turns each read-then-write into one critical section.
    pysqlite's own implicit BEGIN is switched off so that it cannot start a
    deferred transaction first (the SQLAlchemy recipe for pysqlite).
    """
    from sqlalchemy import event

    @event.listens_for(engine, "connect")
    def _no_implicit_begin(dbapi_connection, _record):  # noqa: ANN001 - SQLAlchemy callback
        dbapi_connection.isolation_level = None

    @event.listens_for(engine, "begin")
    def _begin_immediate(conn):  # noqa: ANN001 - SQLAlchemy callback
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    # connections pooled while RDBStorage created its tables predate the hooks
    engine.dispose()


def _redact(url: str) -> str:
    """``url`` without its password (for messages and the JSON)."""
    if "://" not in url:
        return url
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - a malformed URL is shown without its credentials part
        scheme, _, rest = url.partition("://")
        return f"{scheme}://***@{rest.rpartition('@')[2]}" if "@" in rest else url


def make_sampler(config: TuneConfig, worker: int = 0) -> Any:
    import optuna

    return optuna.samplers.TPESampler(seed=config.seed + worker, multivariate=True, constant_liar=config.workers > 1)


def open_study(config: TuneConfig, worker: int = 0) -> tuple[Any, bool]:
    """Create (or load) the study in its storage.

    Returns
    -------
    study : optuna.Study
    created : bool
        True for the one process that created the study. The storage decides
        (a unique study name), so of two commands started at once on a new
        study exactly one is the creator: only it queues the defaults' trial.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = make_storage(config.storage)
    directions = ["maximize"] * len(config.objectives)
    sampler = make_sampler(config, worker)
    try:
        study = optuna.create_study(storage=storage, study_name=config.study, sampler=sampler, directions=directions)
        created = True
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(storage=storage, study_name=config.study, sampler=sampler)
        created = False
    if list(study.directions) != [optuna.study.StudyDirection.MAXIMIZE] * len(directions):
        raise TuneError(f"--study {config.study}: exists in the storage with {len(study.directions)} objective(s); --metric {config.metric} needs {len(directions)} (choose another --study)")
    attrs = study.user_attrs
    mine = {"effect": config.effect, "technique": config.technique, "metric": config.metric, "resolution": config.resolution}
    if attrs.get("config"):
        other = {k: attrs["config"].get(k) for k in mine}
        if other != mine:
            raise TuneError(f"--study {config.study}: exists in the storage for {other}, not {mine} (choose another --study)")
    elif worker == 0:
        study.set_user_attr("config", mine | {"scenes": list(config.scenes)})
    return study, created


# --------------------------------------------------------------------------- trials


def load_scenes(names: Sequence[str], option: str = "--scenes", rig: str = "auto") -> list[Any]:
    """Load each scene: a built-in name, a ../shared scene's name (``McUsd``) or a USD path.

    Raises
    ------
    SceneError
        The scene cannot be loaded; the message starts with ``option``.
    """
    from .errors import SceneError
    from .scene.builtin import BUILTIN_SCENES, shared_scene_paths
    from .scoring import default_scene_loader, with_rig

    loader = with_rig(default_scene_loader(), rig)
    shared = shared_scene_paths() if any(n not in BUILTIN_SCENES for n in names) else {}
    out = []
    for n in names:
        try:
            out.append(loader(shared.get(n, n)))
        except SceneError as exc:
            raise SceneError(f"{option}: {exc}") from None
    return out


class Objective:
    """The function a study optimises: suggest, render the tuning scenes, score, record."""

    def __init__(self, config: TuneConfig, evaluator: Evaluator, worker: int = 0) -> None:
        from .search_space import space_for

        self.config = config
        self.evaluator = evaluator
        self.params = space_for(config.effect, config.technique)
        self.base = config.base_settings
        self.worker = worker
        self.durations: list[float] = []

    def __call__(self, trial: Any) -> Any:
        t0 = time.perf_counter()
        values = {p.key: p.suggest(trial) for p in self.params}
        settings = self.base.replace(**values)
        scores = self.evaluator.evaluate(settings)
        for name, s in score_summary(scores).items():
            trial.set_user_attr(f"scene:{name}", s)
        dt = time.perf_counter() - t0
        self.durations.append(dt)
        trial.set_user_attr("worker", f"{os.uname().nodename}:{os.getpid()}:{self.worker}")
        trial.set_user_attr("seconds", round(dt, 4))
        vals = objective_values(scores, self.config.objectives)
        return vals[0] if len(vals) == 1 else vals


def _split(total: int, workers: int) -> list[int]:
    return [total // workers + (1 if i < total % workers else 0) for i in range(workers)]


def worker_main(config: TuneConfig, worker: int, n_trials: int) -> None:
    """One worker process: load the study, render the scenes, run ``n_trials`` trials."""
    study, _ = open_study(config, worker)
    scenes = load_scenes(config.scenes, "--scenes", config.rig)
    effect, technique = _effect_technique(config)
    store = reference_store(config.resolution, config.references or None)
    with Evaluator(scenes, effect, technique, store) as ev:
        study.optimize(Objective(config, ev, worker), n_trials=n_trials, timeout=config.timeout, catch=())


def _worker_entry(config: TuneConfig, worker: int, n_trials: int) -> None:
    try:
        worker_main(config, worker, n_trials)
    except RtcompareError as exc:
        print(f"rtcompare: error: worker {worker}: {exc}", file=sys.stderr)
        sys.exit(2)


def _effect_technique(config: TuneConfig) -> tuple[Any, Any]:
    from .effects import get_effect

    eff = get_effect(config.effect)
    return eff, eff.technique(config.technique)


# --------------------------------------------------------------------------- the whole run


@dataclass
class TuneResult:
    """What :func:`run_tune` found (also written as the JSON)."""

    best_settings: RenderSettings
    summary: dict
    warnings: list[str]


def _finished(study: Any) -> list[Any]:
    import optuna

    return [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]


def best_trial(study: Any, objectives: Sequence[str]) -> Any:
    """The best trial; with two objectives, the Pareto-front member with the largest sum of
    objectives normalised over the front (ties: the higher SSIM)."""
    if len(objectives) == 1:
        return study.best_trial
    front = study.best_trials
    lo = [min(t.values[i] for t in front) for i in range(2)]
    hi = [max(t.values[i] for t in front) for i in range(2)]

    def norm(t):
        return sum((t.values[i] - lo[i]) / (hi[i] - lo[i]) if hi[i] > lo[i] else 0.0 for i in range(2))

    return max(front, key=lambda t: (norm(t), t.values[0]))


def run_tune(config: TuneConfig, out: Path, *, log: Callable[[str], None] = print, progress: bool = True) -> TuneResult:
    """Run a study end to end: references, trials (W workers), evaluation, profile, JSON, plots."""
    from tqdm import tqdm

    from .search_space import base_values, check_space, space_for

    params = space_for(config.effect, config.technique)
    check_space(params)
    effect, technique = _effect_technique(config)
    base = config.base_settings
    tuning = load_scenes(config.scenes, "--scenes", config.rig)
    held = load_scenes(config.holdout, "--holdout", config.rig)
    names = [s.name for s in tuning + held]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise TuneError(f"--scenes/--holdout: {', '.join(dup)} given twice (a hold-out scene must not be a tuning scene)")
    store = reference_store(config.resolution, config.references or None)
    if config.resolution != 512 or config.references:
        for s in tuning + held:
            ensure_references(s, needed_aovs(effect), config.resolution, base, store, log=log)

    if config.storage.startswith("journal:"):
        from .fsutil import make_dirs

        make_dirs(Path(config.storage[len("journal:"):]).parent, "--storage")
    study, created = open_study(config)
    before = len(study.trials)
    if created:
        study.enqueue_trial(base_values(params, base), user_attrs={"base": True})
    else:
        log(f"tune: resuming study {config.study!r} ({before} trials in {_redact(config.storage)})")

    bar = tqdm(total=config.trials, desc=f"tune {config.effect}/{config.technique}", unit="trial", file=sys.stderr, disable=not progress, dynamic_ncols=True)
    t0 = time.perf_counter()
    try:
        if config.workers == 1:
            with Evaluator(tuning, effect, technique, store) as ev:
                obj = Objective(config, ev)

                def callback(st, trial):
                    bar.update(1)
                    bar.set_postfix_str(_best_text(st, config.objectives), refresh=True)

                study.optimize(obj, n_trials=config.trials, timeout=config.timeout, callbacks=[callback], catch=())
        else:
            _run_workers(config, study, before, bar)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0

    trials = _finished(study)
    new = [t for t in trials if t.number >= before]
    durations = [t.user_attrs.get("seconds") for t in new if t.user_attrs.get("seconds") is not None]
    best = best_trial(study, config.objectives)
    # Rounded to 4 significant digits for a readable profile; the scores below are the rounded profile's.
    best_settings = base.replace(**round_params(best.params))

    with Evaluator(tuning + held, effect, technique, store) as ev:
        gl_info = ev.gl_info
        base_scores = score_summary(ev.evaluate(base))
        best_scores = score_summary(ev.evaluate(best_settings))
    tuning_names = [s.name for s in tuning]
    held_names = [s.name for s in held]

    def part(d, keys):
        return {k: d[k] for k in keys}

    warnings = overfit_warnings(part(base_scores, tuning_names), part(best_scores, tuning_names), part(base_scores, held_names), part(best_scores, held_names), config.objectives)
    summary = {
        "effect": config.effect,
        "technique": config.technique,
        "metric": config.metric,
        "objectives": list(config.objectives),
        "resolution": config.resolution,
        "scenes": tuning_names,
        "holdout": held_names,
        "study": config.study,
        "storage": _redact(config.storage),
        "seed": config.seed,
        "workers": config.workers,
        "trials_total": len(trials),
        "trials_run": len(new),
        "seconds": round(elapsed, 2),
        "trials_per_s": round(len(new) / elapsed, 4) if elapsed > 0 else None,
        "median_trial_s": round(statistics.median(durations), 4) if durations else None,
        "median_trial_per_scene_s": round(statistics.median(durations) / len(tuning), 4) if durations else None,
        "gl": gl_info,
        "search_space": [dataclasses.asdict(p) for p in params],
        "best": {"trial": best.number, "values": list(best.values), "params": best.params, "profile_params": round_params(best.params)},
        "pareto": [{"trial": t.number, "values": list(t.values), "params": t.params} for t in study.best_trials] if len(config.objectives) > 1 else [],
        "defaults": {"tuning": part(base_scores, tuning_names), "holdout": part(base_scores, held_names),
                     "mean_tuning": _mean(part(base_scores, tuning_names)), "mean_holdout": _mean(part(base_scores, held_names))},
        "tuned": {"tuning": part(best_scores, tuning_names), "holdout": part(best_scores, held_names),
                  "mean_tuning": _mean(part(best_scores, tuning_names)), "mean_holdout": _mean(part(best_scores, held_names))},
        "beats_defaults_everywhere": beats_everywhere(base_scores, best_scores, config.objectives),
        "warnings": warnings,
        "profile": out.name,
    }
    write_outputs(out, best_settings, summary, study, config, log=log)
    return TuneResult(best_settings, summary, warnings)


def round_params(params: dict[str, Any], digits: int = 4) -> dict[str, Any]:
    """Floats rounded to ``digits`` significant digits (ints, bools and strings as they are)."""
    out = {}
    for k, v in params.items():
        if isinstance(v, float) and v != 0.0 and math.isfinite(v):
            v = round(v, digits - 1 - int(math.floor(math.log10(abs(v)))))
        out[k] = v
    return out


def _best_text(study: Any, objectives: Sequence[str]) -> str:
    try:
        if len(objectives) == 1:
            return f"best {objectives[0]} {study.best_value:.4f} (trial {study.best_trial.number})"
        return f"Pareto front {len(study.best_trials)} trials"
    except ValueError:  # no trial has completed yet
        return ""


def _run_workers(config: TuneConfig, study: Any, before: int, bar: Any) -> None:
    """Start ``config.workers`` processes on the study's storage; follow them on the bar."""
    ctx = multiprocessing.get_context("spawn")  # a GL context does not survive fork
    procs = []
    for i, n in enumerate(_split(config.trials, config.workers)):
        if n == 0:
            continue
        p = ctx.Process(target=_worker_entry, args=(config, i, n), name=f"rtcompare-tune-{i}")
        p.start()
        procs.append(p)
    done = 0
    try:
        while True:
            alive = any(p.is_alive() for p in procs)
            n = len([t for t in _finished(study) if t.number >= before])
            if n > done:
                bar.update(n - done)
                done = n
                bar.set_postfix_str(_best_text(study, config.objectives), refresh=True)
            if not alive:
                break
            time.sleep(0.25)
    except BaseException:
        for p in procs:
            p.terminate()
        raise
    finally:
        for p in procs:
            p.join()
    bad = [f"worker {i} exit status {p.exitcode}" for i, p in enumerate(procs) if p.exitcode != 0]
    if bad:
        raise TuneError(f"--workers {config.workers}: {', '.join(bad)} (its error is printed above)")


def overfit_warnings(base_tune: dict, best_tune: dict, base_hold: dict, best_hold: dict, objectives: Sequence[str]) -> list[str]:
    """One line per hold-out scene (and for the hold-out mean) the tuned profile scores lower than the base."""
    out = []
    for m in objectives:
        tol = HOLDOUT_TOLERANCE[m]
        gain = _mean(best_tune).get(m, 0.0) - _mean(base_tune).get(m, 0.0)
        for name in base_hold:
            a, b = base_hold[name][m], best_hold[name][m]
            if b < a - tol:
                out.append(f"over-fitted? hold-out {name}: {m.upper()} {a:.4f} -> {b:.4f} ({b - a:+.4f}) while the tuning scenes gained {gain:+.4f}")
    return out


def beats_everywhere(base: dict, best: dict, objectives: Sequence[str]) -> bool:
    """True when the tuned scores are higher than the base on every scene (tuning and hold-out) in every objective."""
    return all(best[k][m] > base[k][m] for k in base for m in objectives)


def write_outputs(out: Path, settings: RenderSettings, summary: dict, study: Any, config: TuneConfig, *, log: Callable[[str], None] = print) -> None:
    """The profile (``out``), the JSON (``out`` with ``.json``) and the PNG plots beside them."""
    from .fsutil import write_text

    write_text(out, profile_text(settings, summary))
    plots = write_plots(out, study, config, summary)
    summary["plots"] = [p.name for p in plots]  # beside the JSON, so the folder can move
    write_text(out.with_suffix(".json"), json.dumps(summary, indent=1) + "\n")


def profile_text(settings: RenderSettings, summary: dict) -> str:
    """The settings that differ from the defaults (and the technique), as a commented TOML profile."""
    import tomli_w

    from .search_space import flatten

    defaults = flatten(RenderSettings())
    flat = flatten(settings)
    tech_key = "shadows.technique" if summary["effect"] in ("shadows", "direct", "full") else ("ao.technique" if summary["effect"] == "ao" else None)
    changed = {k: v for k, v in flat.items() if v != defaults[k] or k == tech_key}
    nested: dict[str, Any] = {}
    top: dict[str, Any] = {}
    for k, v in changed.items():
        g, _, name = k.partition(".")
        if name:
            nested.setdefault(g, {})[name] = v
        else:
            top[k] = v
    mean_t = summary["tuned"]["mean_tuning"]
    mean_d = summary["defaults"]["mean_tuning"]
    head = [
        f"# rtcompare tune --effect {summary['effect']} --technique {summary['technique']} --metric {summary['metric']} "
        f"--resolution {summary['resolution']} --seed {summary['seed']}",
        f"# scenes: {', '.join(summary['scenes'])}; hold-out: {', '.join(summary['holdout']) or 'none'}; "
        f"{summary['trials_total']} trials, best trial {summary['best']['trial']}",
        f"# tuning mean SSIM {mean_d.get('ssim', float('nan')):.4f} -> {mean_t.get('ssim', float('nan')):.4f}, "
        f"PSNR {mean_d.get('psnr', float('nan')):.2f} -> {mean_t.get('psnr', float('nan')):.2f} dB (defaults -> tuned)",
        "# Only settings that differ from the defaults are listed; see the .json beside this file.",
        "",
    ]
    body = (tomli_w.dumps(top) + "\n" if top else "") + tomli_w.dumps(nested)
    return "\n".join(head) + body


def write_plots(out: Path, study: Any, config: TuneConfig, summary: dict) -> list[Path]:
    """Optimisation history, parameter importances and (two objectives) the Pareto front, as PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    from .fsutil import atomic_path

    trials = _finished(study)
    paths = []
    stem = out.with_suffix("")

    def save(fig, suffix):
        p = Path(f"{stem}.{suffix}.png")
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=80)
        plt.close(fig)
        paths.append(p)

    # history
    fig, axes = plt.subplots(1, len(config.objectives), figsize=(6 * len(config.objectives), 3.6), squeeze=False)
    for i, m in enumerate(config.objectives):
        ax = axes[0][i]
        xs = [t.number for t in trials]
        ys = [t.values[i] for t in trials]
        ax.scatter(xs, ys, s=10, color="#4477aa", label="trial")
        run, best = [], -math.inf
        for y in ys:
            best = max(best, y)
            run.append(best)
        ax.plot(xs, run, color="#cc3311", label="best so far")
        ax.axhline(summary["defaults"]["mean_tuning"][m], color="#999999", ls="--", label="defaults")
        ax.set_xlabel("trial")
        ax.set_ylabel(f"mean {m.upper()} (tuning scenes)")
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{config.effect}/{config.technique}: optimisation history")
    fig.tight_layout()
    save(fig, "history")

    # importances (PED-ANOVA: no scikit-learn needed)
    if len(trials) >= 4:
        import warnings

        with warnings.catch_warnings():
            # PED-ANOVA always warns that it ranks for low targets: the target below is negated for that.
            warnings.filterwarnings("ignore", message="PedAnovaImportanceEvaluator computes", category=UserWarning)
            imp = optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator(), target=lambda t: -t.values[0]
            )
        fig, ax = plt.subplots(figsize=(6, 0.35 * max(len(imp), 3) + 1))
        keys = list(imp)[::-1]
        ax.barh(keys, [imp[k] for k in keys], color="#4477aa")
        ax.set_xlabel(f"importance for {config.objectives[0].upper()} (PED-ANOVA)")
        fig.tight_layout()
        save(fig, "importance")
        summary["importances"] = {k: round(float(v), 4) for k, v in imp.items()}

    if len(config.objectives) == 2:
        front = {t.number for t in study.best_trials}
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.scatter([t.values[0] for t in trials if t.number not in front], [t.values[1] for t in trials if t.number not in front], s=10, color="#bbbbbb", label="trial")
        ft = sorted((t for t in trials if t.number in front), key=lambda t: t.values[0])
        ax.plot([t.values[0] for t in ft], [t.values[1] for t in ft], "o-", color="#cc3311", ms=4, label="Pareto front")
        ax.scatter([summary["defaults"]["mean_tuning"]["ssim"]], [summary["defaults"]["mean_tuning"]["psnr"]], marker="x", color="k", label="defaults")
        ax.set_xlabel("mean SSIM")
        ax.set_ylabel("mean PSNR (dB)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        save(fig, "pareto")
    return paths
