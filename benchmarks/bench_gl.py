"""GL frame cost at 512² on a ~50k-triangle scene (budget: ≤ 60 ms median on llvmpipe, 2 cores).

Renders warm frames through one :class:`rtcompare.gl.Renderer` and prints the
median GPU milliseconds per pass (timer queries; see rtcompare.gl.renderer for
how llvmpipe is timed) and the median wall-clock total, then writes them as
JSON to ``benchmarks/results/bench_gl.json``.

    python benchmarks/bench_gl.py [--scene NAME_OR_PATH] [--size 512] [--frames 10] [--profile P.toml]

Then the cost of each technique of the ``ao`` and ``shading`` effects: frames of
every technique interleaved (so that a busy machine slows them alike), the
median GPU ms of the passes the technique changes (AO: ``back_depth`` +
``ssao`` + ``ao_blur``; shading model: ``lighting``) and the ratio to the
default technique (``ssao_blur``, ``blinn_phong``); ``--no-techniques`` skips it.

Without ``--scene`` the scene is built in memory: the built-in ``box_on_plane``
look (a ground, a cube, spheres, one sphere light, a dome) with enough
tessellated spheres to reach about 50 000 triangles.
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

BUDGET_MS = 60.0


def synthetic_scene(target_triangles: int = 50_000):
    from rtcompare.scene import Camera, DomeLight, Material, Scene, SphereLight
    from rtcompare.scene import shapes

    mats = (
        Material("/ground", (0.7, 0.7, 0.7), roughness=0.8),
        Material("/rough", (0.7, 0.3, 0.2), roughness=0.9),
        Material("/metal", (0.9, 0.9, 0.9), metallic=1.0, roughness=0.25),
    )
    meshes = [
        shapes.make_mesh("/ground", shapes.tessellate_plane(10.0, 10.0, "Y", segments=16), material=0),
        shapes.make_mesh("/cube", shapes.tessellate_cube(1.0), shapes.translate(-1.2, 0.5, 0.0), material=1),
    ]
    tris = sum(m.triangle_count for m in meshes)
    i = 0
    while tris < target_triangles:
        x, z = (i % 5 - 2) * 0.9, (i // 5 - 2) * 0.9 + 0.4
        m = shapes.make_mesh(f"/sphere{i}", shapes.tessellate_sphere(0.3, slices=64, stacks=32), shapes.translate(x + 0.6, 0.3, z), material=2 if i % 2 else 1)
        meshes.append(m)
        tris += m.triangle_count
        i += 1
    cam = Camera("/cam", shapes.look_at((0.0, 3.0, 5.0), (0.0, 0.3, 0.0)), 45.0, 45.0)
    lights = (SphereLight("/light", (1.5, 4.0, 1.5), 0.4, (40.0, 40.0, 40.0)), DomeLight("/dome", (0.2, 0.25, 0.3)))
    return Scene("bench50k", tuple(meshes), mats, lights, cam)


#: Passes each effect's techniques change, and the technique the others are compared with.
TECHNIQUE_PASSES = {"ao": ("back_depth", "ssao", "ao_blur"), "shading": ("lighting",)}
TECHNIQUE_BASELINE = {"ao": "ssao_blur", "shading": "blinn_phong"}


def technique_costs(renderer, settings, size: int, frames: int) -> dict:
    """Median GPU ms of the passes each ``ao`` / ``shading`` technique changes, frames interleaved.

    Returns ``{effect: {technique: {"ms", "ratio", "passes": {pass: ms}}}}``;
    ``ratio`` is to :data:`TECHNIQUE_BASELINE`.
    """
    from rtcompare.effects import get_effect

    out = {}
    for effect, passes in TECHNIQUE_PASSES.items():
        techs = [t for t in get_effect(effect).techniques if t.name != "default" and t.name != "none"]
        variants = {t.name: t.apply(settings) for t in techs}
        for v in variants.values():
            renderer.render(v, size, size)  # compile
        samples = {name: [] for name in variants}
        for _ in range(frames):
            for name, v in variants.items():
                samples[name].append(renderer.render(v, size, size).timings)
        rows = {}
        for name, ts in samples.items():
            per = {p: statistics.median(t[p] for t in ts) for p in passes}
            rows[name] = {"ms": statistics.median(sum(t[p] for p in passes) for t in ts), "passes": per}
        base = rows[TECHNIQUE_BASELINE[effect]]["ms"]
        for row in rows.values():
            row["ratio"] = row["ms"] / base if base > 0 else float("nan")
        out[effect] = rows
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", help="built-in scene name or USD path (default: the synthetic 50k-triangle scene)")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--profile", type=Path, help="settings profile (TOML)")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "bench_gl.json")
    ap.add_argument("--no-techniques", action="store_true", help="skip the per-technique AO and shading costs")
    args = ap.parse_args(argv)

    from rtcompare.fsutil import write_text
    from rtcompare.gl import PASS_NAMES, Renderer
    from rtcompare.settings import RenderSettings

    if args.scene:
        from rtcompare.scene import load_scene

        scene = load_scene(args.scene)
    else:
        scene = synthetic_scene()
    settings = RenderSettings.load(args.profile) if args.profile else RenderSettings()
    with Renderer(scene, cache_shadow_maps=False) as r:  # time whole frames
        r.render(settings, args.size, args.size)  # shader JIT, allocations
        frames = []
        walls = []
        for _ in range(args.frames):
            t = time.perf_counter()
            frames.append(r.render(settings, args.size, args.size).timings)
            walls.append((time.perf_counter() - t) * 1e3)
        renderer = r.renderer_name
        techniques = {} if args.no_techniques else technique_costs(r, settings, args.size, args.frames)
    med = {p: statistics.median(f[p] for f in frames) for p in PASS_NAMES}
    med["total"] = statistics.median(walls)
    print(f"{scene.name}: {scene.triangle_count} triangles, {args.size}², {args.frames} frames, {renderer}")
    for p in PASS_NAMES:
        print(f"  {p:<12} {med[p]:8.2f} ms")
    print(f"  {'total':<12} {med['total']:8.2f} ms   (budget {BUDGET_MS:.0f} ms: {'ok' if med['total'] <= BUDGET_MS else 'OVER'}, ratio {med['total'] / BUDGET_MS:.2f})")
    for effect, rows in techniques.items():
        print(f"{effect} techniques (median GPU ms of {' + '.join(TECHNIQUE_PASSES[effect])}, interleaved frames):")
        for name, row in rows.items():
            print(f"  {name:<12} {row['ms']:8.2f} ms   ratio to {TECHNIQUE_BASELINE[effect]} {row['ratio']:.2f}   " + "  ".join(f"{p} {row['passes'][p]:.2f}" for p in TECHNIQUE_PASSES[effect]))
    result = {
        "scene": scene.name, "triangles": scene.triangle_count, "size": args.size, "frames": args.frames,
        "renderer": renderer, "cpu_count": os.cpu_count(), "load_average": list(os.getloadavg()), "python": platform.python_version(),
        "settings_digest": settings.digest(), "median_ms": med, "budget_ms": BUDGET_MS, "within_budget": med["total"] <= BUDGET_MS,
        "techniques": techniques,
    }
    write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
