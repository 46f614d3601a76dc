"""Wall time of the default report from committed references (budget: 3 minutes on 2 cores).

    python benchmarks/report_wall_time.py [--repeat N] [SCENE ...]

Runs ``rtcompare report`` into a temporary folder, prints the median wall time
and the per-scene split (scene load, GL renders, scoring + images), the ratio
to the 180 s budget, and writes ``benchmarks/results/report_wall_time.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

BUDGET_S = 180.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", help="default: every built-in scene (+ McUsd when ../shared is there)")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()

    from rtcompare.report import build_report

    runs = []
    for i in range(args.repeat):
        with tempfile.TemporaryDirectory(prefix="rtcompare-bench-report-") as tmp:
            t0 = time.perf_counter()
            data = build_report(args.scenes or None, Path(tmp) / "report", progress=False)
            wall = time.perf_counter() - t0
            size = sum(p.stat().st_size for p in (Path(tmp) / "report").rglob("*") if p.is_file())
        per_scene = {
            sc.name: {
                "skipped": bool(sc.skipped),
                "load_s": round(sc.load_s, 3),
                "score_s": round(sc.score_s, 3),
                "gl_render_wall_s": round(sum(r.wall_ms for r in sc.renders) / 1e3, 3),
                "renders": len(sc.renders),
            }
            for sc in data.scenes
        }
        runs.append({"wall_s": wall, "scores": len(data.scores), "bytes": size, "scenes": per_scene})
        print(f"run {i + 1}: {wall:.1f} s, {len(data.scores)} scores, {size / 1e6:.1f} MB")
        for name, d in per_scene.items():
            print(f"  {name:18s} load {d['load_s']:6.2f} s  GL {d['gl_render_wall_s']:6.2f} s ({d['renders']} renders)  score+images {d['score_s'] - d['gl_render_wall_s']:6.2f} s{'  (skipped)' if d['skipped'] else ''}")
    med = statistics.median(r["wall_s"] for r in runs)
    print(f"median wall time {med:.1f} s = {med / BUDGET_S:.2f} x the {BUDGET_S:.0f} s budget")
    out = REPO / "benchmarks" / "results" / "report_wall_time.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"median_wall_s": med, "budget_s": BUDGET_S, "ratio": med / BUDGET_S, "runs": runs, "machine": platform.platform(), "python": platform.python_version()}, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
