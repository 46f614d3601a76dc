"""The HTML quality report: every scene × effect × technique, with images, heatmaps and plots.

:func:`build_report` runs the scoring (:mod:`.pipeline`) and writes the folder
(:mod:`.html`): ``index.html`` (scenes at a glance, changes since a baseline,
summary tables, bar charts, the run history), one page per scene under
``scenes/`` (the compare viewer of :mod:`.viewer`: GL image, reference, error
heatmap, SSIM and ꟻLIP maps per technique, GL timings, reference cost,
warnings), ``report.json`` and ``summary.md``. The folder is self-contained
(relative links, no network).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from ..effects import EFFECTS, Effect
from ..settings import RenderSettings
from .pipeline import ReportData, SceneSpec, run_pipeline

__all__ = ["ReportData", "SceneSpec", "build_report", "default_scene_specs"]


def default_scene_specs() -> list[SceneSpec]:
    """Every built-in scene, then the third-party scenes found under ../shared (skipped if they have no references)."""
    from ..scene.builtin import BUILTIN_SCENES, shared_scene_paths

    specs = [SceneSpec(name) for name in BUILTIN_SCENES]
    specs += [SceneSpec(path, optional=True) for _, path in sorted(shared_scene_paths().items())]
    return specs


def build_report(
    scenes: Sequence[SceneSpec | str | Path] | None = None,
    out: str | Path = "reports/latest",
    profile: RenderSettings | None = None,
    *,
    profile_source: str = "defaults",
    store: Any = None,
    load_scene: Callable[[Any], Any] | None = None,
    renderer_factory: Callable[[Any], Any] | None = None,
    effects: Sequence[Effect] = EFFECTS,
    progress: bool = True,
    compare_profile: RenderSettings | None = None,
    compare_source: str = "",
    baseline: Any = None,
    history: str | Path | None = None,
) -> ReportData:
    """Score and write a report folder; returns what it showed.

    Parameters
    ----------
    scenes : sequence of SceneSpec, built-in names or USD paths, optional
        All built-in scenes (+ McUsd when ../shared is there) by default.
    out : path
        The report folder (created; files in it are replaced atomically).
    profile : RenderSettings, optional
    store, load_scene, renderer_factory
        The reference store, scene loader and GL renderer (``ReferenceStore()``,
        ``rtcompare.scene.load_scene``, ``rtcompare.gl.Renderer`` by default);
        tests pass fakes.
    compare_profile : RenderSettings, optional
        Score everything again with this profile too and add the "tuned vs
        defaults" section (:mod:`.compare`); ``compare_source`` names its file.
    baseline : .changes.Baseline, optional
        An earlier report: adds Δ per cell and the "changes" list (``data.changes``).
    history : path, optional
        ``history.jsonl`` to append this run to (capped); the index plots it. None: no history.
    """
    from .html import write_report

    specs = default_scene_specs() if scenes is None else [s if isinstance(s, SceneSpec) else SceneSpec(s) for s in scenes]
    from .. import scoring

    store = store if store is not None else scoring.default_store()
    load_scene = load_scene or scoring.default_scene_loader()
    renderer_factory = renderer_factory or scoring.default_renderer_factory()
    out = Path(out)
    data = run_pipeline(
        specs, out, profile or RenderSettings(), store=store, load_scene=load_scene, renderer_factory=renderer_factory,
        profile_source=profile_source, effects=effects, progress=progress,
    )
    compare = None
    if compare_profile is not None:
        from .compare import compare_profiles

        compare = compare_profiles(data, specs, compare_profile, compare_source or "compare profile", store=store,
                                   load_scene=load_scene, renderer_factory=renderer_factory, effects=effects)
    from . import changes as ch

    if baseline is not None:
        data.changes = ch.compare_to_baseline(data.scores, baseline)
    if history is not None:
        data.history = ch.with_entry(Path(history), ch.history_entry(data))
    write_report(data, out, compare=compare)
    if history is not None:  # after the report, so a failed write leaves no line for a report that is not there
        ch.write_history(Path(history), data.history)
    return data
