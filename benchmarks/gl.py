"""GL frame cost per pass and whole, and each AO / shading technique's own passes.

Frames of every (scene, size) are interleaved round by round through one
:class:`rtcompare.gl.Renderer` per scene (shadow maps re-rendered every frame:
``cache_shadow_maps=False``, a real-time frame with every pass: the budgeted
row), after one warm-up frame each (shader JIT, allocations). The budgeted frame
asks for no pass timings (``pass_timings=False``: no timer queries, and on
llvmpipe no ``finish`` after each pass); the per-pass figures come from frames
rendered with them, interleaved with the others, and are shown with their own
whole-frame time ("passes timed"); the four frames of a round are drawn in an order
rotated each round. Beside it: the same frame through a Renderer
that keeps its shadow maps (the default, what the report and the tuner do; a
real-time engine does the same for a static light and static geometry), and the
frame that reads every AOV back. Whole frame = ``GLResult.timings["total"]``, the wall
time of the render call; passes = the milliseconds of ``GLResult.timings``
(timer queries on a GPU, wall time around each finished pass on llvmpipe;
``readback`` is CPU time).

Only the renderer's public API is used (``Renderer``, ``GLResult.timings``,
``PASS_NAMES``), so the figure survives a reorganisation of its passes: a pass
that is not in ``PASS_NAMES`` but appears in the timings is reported too.
"""

from __future__ import annotations

import statistics

from .common import Recorder, Row, median, missing_shared_scene

#: The scene built in memory when ``bench`` is asked for (see :func:`bench_scene`).
BENCH_SCENE = "bench"
#: Passes each effect's techniques change, and the technique the others are compared with.
TECHNIQUE_PASSES = {"ao": ("back_depth", "ssao", "ao_blur"), "shading": ("lighting",), "shadows": ("back_depth", "lighting", "shadow_denoise")}
TECHNIQUE_BASELINE = {"ao": "ssao_blur", "shading": "blinn_phong", "shadows": "pcss"}
BUDGET_FOR_SIZE = {512: "gl_frame_512", 256: "gl_frame_256"}


def bench_scene(target_triangles: int = 50_000):
    """The ~54k-triangle GL bench scene (53,772 triangles at the default target).

    The built-in ``box_on_plane`` look (a ground, a cube, one sphere light, a dome) with
    enough 64×32 tessellated spheres, rough and metal, to pass ``target_triangles``.
    """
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
    return Scene(BENCH_SCENE, tuple(meshes), mats, lights, cam)


def gl_size(size) -> tuple[int, int]:
    """(width, height) of a ``--sizes`` entry: an int (square) or a (W, H) pair."""
    return (size, size) if isinstance(size, int) else tuple(size)


def size_label(size) -> str:
    """``512²`` for a square frame, ``1920x1080`` otherwise."""
    return f"{size}²" if isinstance(size, int) else f"{size[0]}x{size[1]}"


def _size_info(size):
    return size if isinstance(size, int) else list(size)


def load_scene(name: str):
    """``bench`` (:func:`bench_scene`), a built-in, a ../shared scene (``McUsd``) or a USD path."""
    if name == BENCH_SCENE:
        return bench_scene()
    from rtcompare.tune import load_scenes

    return load_scenes([name], option="--scenes")[0]


def pass_medians(timings: list[dict]) -> dict[str, float]:
    """Median ms of every pass in ``timings`` (a list of ``GLResult.timings``), ``PASS_NAMES`` first."""
    from rtcompare.gl import PASS_NAMES

    names = [p for p in PASS_NAMES if p in timings[0]] + [p for p in timings[0] if p not in PASS_NAMES and p != "total"]
    return {p: median([t.get(p, 0.0) for t in timings]) for p in names}


#: What the budgeted frame reads back. Every pass still runs (the display needs the shadow
#: maps, lighting, AO and composite); reading all 13 AOVs back to numpy is what scoring
#: does, not what a real-time frame does, so it is shown beside the budget row, not in it.
FRAME_AOVS = ("display",)


def run(opts, rec: Recorder) -> None:
    """Frame figure for ``opts.scenes`` × ``opts.sizes`` (``opts.frames`` frames each)."""
    from rtcompare.gl import Renderer
    from rtcompare.settings import RenderSettings

    settings = RenderSettings()
    renderers = {}
    kept = {}  # the same scenes through renderers that keep their shadow maps
    try:
        for name in opts.scenes:
            why = missing_shared_scene(name)
            if why:
                rec.skip("gl", name, why)
                continue
            try:
                scene = load_scene(name)
            except Exception as exc:  # noqa: BLE001 - a missing ../shared scene skips that scene only
                rec.error(f"gl {name}", exc)
                continue
            r = Renderer(scene, cache_shadow_maps=False)
            renderers[name] = r
            kept[name] = Renderer(scene)
            for size in opts.sizes:
                r.render(settings, *gl_size(size))  # warm-up
                kept[name].render(settings, *gl_size(size))
        if not renderers:
            return
        first = next(iter(renderers.values()))
        rec.say(f"  ({first.renderer_name}; {opts.frames} frames each, interleaved over scenes and sizes)")
        frames = {(n, s): [] for n in renderers for s in opts.sizes}
        samples = {(n, s): [] for n in renderers for s in opts.sizes}  # with pass timings
        every_aov = {(n, s): [] for n in renderers for s in opts.sizes}
        static = {(n, s): [] for n in renderers for s in opts.sizes}
        def variants(n, s):
            size = gl_size(s)
            return (lambda: frames[(n, s)].append(renderers[n].render(settings, *size, aovs=FRAME_AOVS, pass_timings=False).timings["total"]),
                    lambda: samples[(n, s)].append(dict(renderers[n].render(settings, *size, aovs=FRAME_AOVS).timings)),
                    lambda: static[(n, s)].append(kept[n].render(settings, *size, aovs=FRAME_AOVS, pass_timings=False).timings["total"]),
                    lambda: every_aov[(n, s)].append(renderers[n].render(settings, *size, pass_timings=False).timings["total"]))

        for k in range(opts.frames):
            for key in frames:
                # rotated each round: a frame drawn right after one that read every AOV back
                # (13 large arrays) starts with cold caches, so no variant always follows it
                todo = variants(*key)
                for i in range(len(todo)):
                    todo[(i + k) % len(todo)]()
        whole = {k: median(v) for k, v in frames.items()}
        for (n, s), ts in samples.items():
            ratios = {}
            big = max(opts.sizes, key=lambda x: gl_size(x)[0] * gl_size(x)[1])
            if s != big:
                ratios[f"{n} {size_label(big)}"] = whole[(n, s)] / whole[(n, big)]
            if n != BENCH_SCENE and (BENCH_SCENE, s) in whole:
                ratios[f"{BENCH_SCENE} {size_label(s)}"] = whole[(n, s)] / whole[(BENCH_SCENE, s)]
            passes = pass_medians(ts)
            lab, si = size_label(s), _size_info(s)
            rec.add(Row("gl", f"{n} {lab} frame ({renderers[n].scene.triangle_count:,} tris)", whole[(n, s)], "ms", BUDGET_FOR_SIZE.get(s) if isinstance(s, int) else None, len(ts), ratios,
                        {"scene": n, "size": si, "triangles": renderers[n].scene.triangle_count, "passes_ms": passes, "renderer": renderers[n].renderer_name, "settings_digest": settings.digest()}))
            rec.say("      " + "  ".join(f"{p} {v:.1f}" for p, v in passes.items()) + "  (ms per pass: GPU time, or wall time on llvmpipe; from the frames with pass timings)")
            timed_total = median([t["total"] for t in ts])
            rec.add(Row("gl", f"{n} {lab} frame, passes timed", timed_total, "ms", None, len(ts),
                        {"frame": timed_total / whole[(n, s)]}, {"scene": n, "size": si, "pass_timings": True}))
            rec.add(Row("gl", f"{n} {lab} frame, shadow maps kept", median(static[(n, s)]), "ms", None, len(static[(n, s)]),
                        {"frame": median(static[(n, s)]) / whole[(n, s)]}, {"scene": n, "size": si, "shadow_maps": "kept"}))
            rec.add(Row("gl", f"{n} {lab} frame, every AOV read back", median(every_aov[(n, s)]), "ms", None, len(every_aov[(n, s)]),
                        {"frame": median(every_aov[(n, s)]) / whole[(n, s)]}, {"scene": n, "size": si, "aovs": "all"}))
    finally:
        for r in [*renderers.values(), *kept.values()]:
            r.release()


def technique_costs(renderer, settings, size: int, frames: int, rec: Recorder, scene_name: str = BENCH_SCENE) -> None:
    """Median GPU ms of the passes each ``ao`` / ``shading`` / ``shadows`` technique changes, frames interleaved.

    One row per technique, with its ratio to :data:`TECHNIQUE_BASELINE` on the
    same scene (``renderer``'s, named ``scene_name`` in the rows).
    """
    from rtcompare.effects import get_effect

    for effect, passes in TECHNIQUE_PASSES.items():
        techs = [t for t in get_effect(effect).techniques if t.name not in ("default", "none")]
        variants = {t.name: t.apply(settings) for t in techs}
        for v in variants.values():
            renderer.render(v, size, size)  # compile
        samples = {name: [] for name in variants}
        for _ in range(frames):
            for name, v in variants.items():
                samples[name].append(renderer.render(v, size, size).timings)
        ms = {name: statistics.median(sum(t.get(p, 0.0) for p in passes) for t in ts) for name, ts in samples.items()}
        base = ms[TECHNIQUE_BASELINE[effect]]
        for name, ts in samples.items():
            per = {p: median([t.get(p, 0.0) for t in ts]) for p in passes}
            ratios = {} if name == TECHNIQUE_BASELINE[effect] else {TECHNIQUE_BASELINE[effect]: ms[name] / base if base > 0 else float("nan")}
            rec.add(Row("gl_techniques", f"{effect}/{name} {size}² {scene_name} ({'+'.join(passes)})", ms[name], "ms", None, len(ts), ratios,
                        {"effect": effect, "technique": name, "scene": scene_name, "passes_ms": per}))
