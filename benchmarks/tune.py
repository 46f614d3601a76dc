"""Tuning trial cost: one scene at 256², render the trial's settings and score the effect.

For each study (effect/technique with a search space) and scene, random settings
from the study's space (Optuna's seeded ``RandomSampler``) go through
:class:`rtcompare.tune.Evaluator`, the tuner's own trial path (one GL context, one
Renderer per scene, references loaded once, shadow maps reused where the trial leaves
their kind and size alone, the passes the effect does not read switched off), after a
warm-up trial with the base settings. A row per (study, scene): median seconds per
trial; then the median over those rows, the figure judged against the budget.

The 256² references come from the tuner's cache, built on demand exactly as
``rtcompare tune`` does (a first run on a fresh machine pays for that once; the line
saying so goes to stderr).
"""

from __future__ import annotations

import sys
import time

from .common import Recorder, Row, median, missing_shared_scene


def run(opts, rec: Recorder) -> None:
    import optuna

    from rtcompare.effects import get_effect
    from rtcompare.search_space import space_for
    from rtcompare.settings import RenderSettings
    from rtcompare.tune import Evaluator, ensure_references, load_scenes, needed_aovs, reference_store

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    res = opts.tune_resolution
    scenes = []
    for name in opts.tune_scenes:
        why = missing_shared_scene(name)
        if why:
            rec.skip("tune", name, why)
            continue
        try:
            scenes += load_scenes([name])
        except Exception as exc:  # noqa: BLE001 - a missing ../shared scene skips that scene only
            rec.error(f"tune {name}", exc)
    store = reference_store(res)
    medians = []
    for study_name in opts.studies:
        effect_name, technique_name = study_name.split("/")
        eff = get_effect(effect_name)
        tech = eff.technique(technique_name)
        params = space_for(effect_name, technique_name)
        base = tech.apply(RenderSettings())
        for s in scenes:
            ensure_references(s, needed_aovs(eff), res, base, store, log=lambda m: print(m, file=sys.stderr))
        study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=opts.seed), direction="maximize")
        trials = [base.replace(**{p.key: p.suggest(t) for p in params}) for t in (study.ask() for _ in range(opts.trials))]
        for scene in scenes:
            with Evaluator([scene], eff, tech, store) as ev:
                ev.evaluate(base)  # warm-up: programs, shadow maps, references
                times = []
                for st in trials:
                    t0 = time.perf_counter()
                    ev.evaluate(st)
                    times.append(time.perf_counter() - t0)
            med = median(times)
            medians.append(med)
            rec.add(Row("tune", f"trial {study_name} {scene.name} {res}²", med, "s", None, len(times), {},
                        {"study": study_name, "scene": scene.name, "resolution": res, "min_s": min(times), "max_s": max(times), "trials_per_s": 1 / med}))
    if medians:
        budget = "tune_trial_256" if res == 256 else None
        rec.add(Row("tune", f"trial {res}² (median over {len(medians)} study-scenes)", median(medians), "s", budget, len(medians), {},
                    {"resolution": res, "studies": list(opts.studies), "scenes": [s.name for s in scenes], "trials": opts.trials}))
