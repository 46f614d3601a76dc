"""Tuning trial cost: one scene at 256², GL render of changed settings + scoring (budget ≤ 0.3 s median).

For each study (effect/technique with a search space) and each scene, runs trials with
random settings from the study's space through :class:`rtcompare.tune.Evaluator` — the
tuner's own trial path: one GL context, one Renderer per scene, references loaded once,
shadow maps reused where a trial leaves their kind and size alone, the passes the effect
does not read switched off — and prints the median seconds per trial and trials/s per
scene, then writes them as JSON to ``benchmarks/results/bench_tune.json``.

    python benchmarks/bench_tune.py [--scenes box_on_plane,McUsd] [--trials 12] [--resolution 256]

The 256² references come from the tuner's cache (built on demand, as ``rtcompare tune`` does).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

BUDGET_S = 0.3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="box_on_plane,contact_shadows,crevices,relief,material_grid,distant_sun,McUsd")
    ap.add_argument("--studies", default="shadows/pcss,shadows/pcf,ao/ssao_blur,shading/default")
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    import optuna

    from rtcompare.effects import get_effect
    from rtcompare.search_space import space_for
    from rtcompare.settings import RenderSettings
    from rtcompare.tune import Evaluator, ensure_references, load_scenes, needed_aovs, reference_store

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    names = [n for n in args.scenes.split(",") if n]
    scenes = load_scenes(names)
    store = reference_store(args.resolution)
    results = []
    gl_info = None
    for study_name in args.studies.split(","):
        effect_name, technique_name = study_name.split("/")
        eff = get_effect(effect_name)
        tech = eff.technique(technique_name)
        params = space_for(effect_name, technique_name)
        base = tech.apply(RenderSettings())
        for s in scenes:
            ensure_references(s, needed_aovs(eff), args.resolution, base, store, log=lambda m: print(m, file=sys.stderr))
        sampler = optuna.samplers.RandomSampler(seed=args.seed)
        study = optuna.create_study(sampler=sampler, direction="maximize")
        settings = [base.replace(**{p.key: p.suggest(t) for p in params}) for t in (study.ask() for _ in range(args.trials))]
        for scene in scenes:
            with Evaluator([scene], eff, tech, store) as ev:
                gl_info = gl_info or ev.gl_info
                ev.evaluate(base)  # warm-up: programs, shadow maps, references
                times = []
                for st in settings:
                    t0 = time.perf_counter()
                    ev.evaluate(st)
                    times.append(time.perf_counter() - t0)
            med = statistics.median(times)
            row = {"study": study_name, "scene": scene.name, "trials": len(times), "median_s": round(med, 4),
                   "min_s": round(min(times), 4), "max_s": round(max(times), 4), "trials_per_s": round(1 / med, 3),
                   "within_budget": med <= BUDGET_S}
            results.append(row)
            print(f"{study_name:18s} {scene.name:16s} median {med * 1e3:7.1f} ms  ({1 / med:5.2f} trials/s)  "
                  f"{'ok' if med <= BUDGET_S else 'OVER'} (budget {BUDGET_S * 1e3:.0f} ms)")
    overall = statistics.median(r["median_s"] for r in results)
    print(f"median over studies and scenes: {overall * 1e3:.1f} ms per trial-scene at {args.resolution}² (budget {BUDGET_S * 1e3:.0f} ms)")
    out = REPO / "benchmarks" / "results" / "bench_tune.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "benchmark": "tune_trial", "resolution": args.resolution, "budget_s": BUDGET_S, "median_s": round(overall, 4),
        "results": results, "gl": gl_info, "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "created": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
    }, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
