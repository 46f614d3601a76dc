"""Reference rendering speed: AO / visibility at 512² to a 45 dB noise floor, samplers compared.

Budget (DESIGN.md): a 512² AO or visibility reference reaching a 45 dB floor in ≤ 5 s on
2 cores, and a stratified sampler at least 10× faster than the independent one.

For each estimator and sampler this sweeps the total spp (both halves) over powers of
two, measures the noise floor at each, interpolates (floor linear in log spp) the spp
that reaches the target, then times one render at the smallest swept spp that meets it
(``--repeats`` times, median). A sampler that does not reach the target within the sweep
is extrapolated from its last two points (the independent sampler's 1/spp law makes that
exact in expectation). ``adaptive`` is what ``render_reference`` itself spends (pilot +
predicted spp) to reach the target.

    PYTHONPATH=. python benchmarks/bench_reference.py [--size 512] [--repeats 3]

Prints medians and ratios; writes ``benchmarks/results/bench_reference.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rtcompare.fsutil import write_text  # noqa: E402
from rtcompare.reference.convert import to_mitsuba  # noqa: E402
from rtcompare.reference.render import render_half, render_reference  # noqa: E402
from rtcompare.scene import model as M  # noqa: E402
from rtcompare.scene import shapes as S  # noqa: E402
from rtcompare.settings import RenderSettings  # noqa: E402


def bench_scene() -> M.Scene:
    """Box and sphere on a plane under a sphere light (contact lines, penumbrae, creases)."""
    mats = (
        M.Material("ground", diffuse_color=(0.7, 0.7, 0.7), roughness=0.8),
        M.Material("metal", diffuse_color=(0.9, 0.6, 0.3), metallic=1.0, roughness=0.3),
    )
    ground = S.make_mesh("ground", S.tessellate_plane(8, 8, axis="Y"))
    cube = S.make_mesh("cube", S.tessellate_cube(1.0), S.translate(-0.8, 0.5, 0.0))
    sphere = S.make_mesh("sphere", S.tessellate_sphere(0.5, 64, 32), S.translate(0.8, 0.5, 0.3), material=1)
    light = M.SphereLight("light", (1.5, 3.0, 1.5), 0.3, (30.0, 30.0, 30.0))
    cam = M.Camera("camera", S.look_at((0.0, 2.5, 5.0), (0.0, 0.4, 0.0)), 40.0, 40.0)
    return M.Scene("bench", (ground, cube, sphere), mats, (light,), cam)


def timed_render(ms, scene, aov, spp, sampler, settings, repeats):
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        res = render_reference(scene, aov, ms.width, ms.height, settings, spp=spp, sampler=sampler, seed=r, mitsuba_scenes=ms)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), res


def spp_at(points, target):
    """Interpolate (or extrapolate from the last two points) the spp where the floor reaches ``target``."""
    pts = [(n, f) for n, f in points if math.isfinite(f)]
    for (n0, f0), (n1, f1) in zip(pts, pts[1:]):
        if f0 < target <= f1:
            return n0 * 2 ** ((target - f0) / (f1 - f0) * math.log2(n1 / n0))
    if pts and pts[0][1] >= target:
        return float(pts[0][0])
    (n0, f0), (n1, f1) = pts[-2], pts[-1]
    slope = max((f1 - f0) / math.log2(n1 / n0), 1e-3)
    return n1 * 2 ** ((target - f1) / slope)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--target", type=float, default=45.0)
    ap.add_argument("--max-spp", type=int, default=1024, help="largest total spp of the sweep")
    ap.add_argument("--aov", action="append", default=None)
    ap.add_argument("--sampler", action="append", default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "bench_reference.json")
    args = ap.parse_args()

    scene = bench_scene()
    settings = RenderSettings()
    ms = to_mitsuba(scene, args.size, args.size)
    pixels = args.size * args.size
    samplers = args.sampler or ["multijitter", "stratified", "ldsampler", "independent"]
    results: dict = {"size": args.size, "target_db": args.target, "cpu_count": os.cpu_count(), "machine": platform.machine(), "estimators": {}}
    for aov in args.aov or ["ao", "visibility"]:
        render_half(ms, aov, 16, 0, settings)  # warm-up: kernels compiled once
        row: dict = {}
        for sampler in samplers:
            sweep = []
            n = 32
            while n <= args.max_spp:
                res = render_reference(scene, aov, args.size, args.size, settings, spp=n, sampler=sampler, mitsuba_scenes=ms)
                sweep.append((res.spp, res.floor_psnr))
                if res.floor_psnr >= args.target + 1.0:
                    break
                n *= 2
            need = spp_at(sweep, args.target)
            meets = [m for m, f in sweep if f >= args.target]
            timed_spp = meets[0] if meets else sweep[-1][0]
            med, res = timed_render(ms, scene, aov, timed_spp, sampler, settings, args.repeats)
            t0 = time.perf_counter()
            adaptive = render_reference(scene, aov, args.size, args.size, settings, sampler=sampler, target_db=args.target, max_spp=16384, mitsuba_scenes=ms) if sampler != "independent" else None
            t_adaptive = time.perf_counter() - t0
            row[sampler] = {
                "sweep": [{"spp": m, "floor_psnr": round(f, 2)} for m, f in sweep],
                "spp_for_target": int(math.ceil(need)),
                "spp_for_target_is": "interpolated" if meets else "extrapolated from the last two sweep points",
                "timed_spp": timed_spp,
                "timed_floor_psnr": round(res.floor_psnr, 2),
                "median_seconds": round(med, 3),
                "seconds_for_target": round(med * need / timed_spp, 3),
                "msamples_per_s": round(pixels * timed_spp / med / 1e6, 1),
            }
            if adaptive is not None:
                row[sampler]["adaptive"] = {"spp": adaptive.spp, "floor_psnr": round(adaptive.floor_psnr, 2), "seconds": round(t_adaptive, 2), "history": adaptive.history}
        strat = [s for s in samplers if s != "independent"]
        best = min(strat, key=lambda s: row[s]["seconds_for_target"])
        row["best"] = best
        if "independent" in row:
            row["spp_ratio_independent_over_best"] = round(row["independent"]["spp_for_target"] / row[best]["spp_for_target"], 1)
            row["time_ratio_independent_over_best"] = round(row["independent"]["seconds_for_target"] / row[best]["seconds_for_target"], 1)
        row["meets_5s_budget"] = row[best]["median_seconds"] <= 5.0
        results["estimators"][aov] = row
        print(f"{aov} at {args.size}², floor target {args.target} dB:")
        for s in samplers:
            r = row[s]
            sweep = ", ".join(f"{p['spp']}:{p['floor_psnr']:.1f}" for p in r["sweep"])
            extra = f"  adaptive {r['adaptive']['spp']} spp in {r['adaptive']['seconds']:.1f} s" if "adaptive" in r else ""
            print(f"  {s:12s} needs {r['spp_for_target']:5d} spp ({r['spp_for_target_is']}); {r['timed_spp']} spp median {r['median_seconds']:.2f} s, {r['msamples_per_s']:.1f} Msamples/s; sweep spp:dB {sweep}{extra}")
        if "independent" in row:
            print(f"  independent / {best}: {row['spp_ratio_independent_over_best']}× spp, {row['time_ratio_independent_over_best']}× time")
        print(f"  ≤ 5 s budget with {best}: {'met' if row['meets_5s_budget'] else 'MISSED'} ({row[best]['median_seconds']:.2f} s)")
    write_text(args.out, json.dumps(results, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
