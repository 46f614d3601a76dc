"""Reference renderer speed: samples/s per estimator, the ray-cast limit, seconds to a floor.

**Samples per second.** Each reference estimator runs through
:func:`rtcompare.reference.render.render_half` (the loop the references are built
with: one pixel-centre primary ray per pixel, ``spp`` effect samples per pixel,
wavefronts of at most ``MAX_LANES`` lanes) on the same scene, resolution and spp,
rounds interleaved after a warm-up call each (kernel compilation). samples/s =
pixels × spp / seconds. Two baselines from the same run:

- Mitsuba's native ``direct`` integrator (the ``direct`` AOV with ``custom=False``),
  the estimator a Mitsuba user would reach for;
- raw ray casts of the same lanes (:func:`raw_ray_casts`): the same primary hits,
  one cosine-distributed ray per sample from each (the rays AO casts, unbounded), and
  nothing but ``scene.ray_intersect`` on them (``scene.ray_test`` in a second row, the
  shadow-ray query): no BSDF, no light sampling, no shading — the limit of this CPU
  for one ray per sample. An estimator's ratio to it says how many such rays' worth
  of work one of its samples costs.

**Seconds to the floor** (full mode). :func:`rtcompare.reference.render.render_reference`
adaptive, to the floor of the budget table (``reference_ao_visibility_floor.floor_db``,
45 dB) for visibility, ao, shading and direct, and to the project's own ``color`` target
(``TARGETS_DB["color"]``, 42 dB) for color, with the first of ``--floor-samplers``
(multijitter, the default sampler); ao and visibility also with the others (independent
by default, for the stratification speed-up; stratified and ldsampler on request). ``color`` runs at a
smaller resolution by default (``--color-floor-size``, 128²): at 512² it is the
15-minute part of a reference rebuild (the floor PSNR is a mean over pixels, so the spp
it needs barely depends on the resolution; the seconds scale with the pixel count).

**Rebuild** (``--rebuild``, full mode, opt-in): ``rtcompare references build --aov color``
of every scene into a temporary store, timed as a child process.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from .common import REPO, Recorder, Row, interleaved, median

#: (row label, AOV, custom) for each estimator; custom=False is Mitsuba's own integrator.
ESTIMATORS = (
    ("visibility", "visibility", None),
    ("ao", "ao", None),
    ("shading (MIS, unshadowed)", "shading", None),
    ("direct: mitsuba direct", "direct", False),
    ("direct: rtcompare MIS", "direct", True),
    ("color: mitsuba path", "color", False),
    ("color: rtcompare path", "color", True),
)
NATIVE_DIRECT = "direct: mitsuba direct"
RAW = "raw ray_intersect"


def lanes_per_pass(spp: int, pixels: int) -> int:
    """Samples per pixel per wavefront: the largest divisor of ``spp`` within ``MAX_LANES`` lanes."""
    from rtcompare.reference.render import MAX_LANES

    limit = max(1, MAX_LANES // pixels)
    return max(k for k in range(1, min(spp, limit) + 1) if spp % k == 0)


def raw_ray_casts(ms, spp: int, seed: int, *, query: str = "ray_intersect") -> float:
    """Seconds to cast one ray per sample (``spp`` per pixel) from every pixel's primary hit.

    Same lane layout as ``render_half``: the primary ray through each pixel centre is
    traced once, then per lane a cosine-distributed direction about the shading normal
    from an independent sampler (the cheapest sample generation) and one ``ms.geometry.ray_intersect`` (or ``ray_test``)
    call. Each lane's hit flag is summed per pixel (so the query cannot be optimised
    away) and the result read back, as the estimators' sums are.
    """
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    w, h = ms.width, ms.height
    pixels = w * h
    t0 = time.perf_counter()
    smp = mi.load_dict({"type": "independent", "sample_count": spp})
    per_pass = lanes_per_pass(spp, pixels)
    lanes = pixels * per_pass
    smp.set_samples_per_wavefront(per_pass)
    smp.seed(seed, lanes)
    pix = dr.arange(mi.UInt32, pixels)
    pos = mi.Point2f((mi.Float(pix % w) + 0.5) / w, (mi.Float(pix // w) + 0.5) / h)
    ray_pix, _ = ms.sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    si_pix = ms.geometry.ray_intersect(ray_pix)
    dr.eval(si_pix)
    pixel = dr.arange(mi.UInt32, lanes) // per_pass
    acc = dr.zeros(mi.Float, pixels)
    for _ in range(spp // per_pass):
        si = dr.gather(mi.SurfaceInteraction3f, si_pix, pixel)
        active = si.is_valid()
        d = mi.Frame3f(si.sh_frame.n).to_world(mi.warp.square_to_cosine_hemisphere(smp.next_2d(active)))
        r = si.spawn_ray(d)
        if query == "ray_test":
            hit = ms.geometry.ray_test(r, active)
        else:
            hit = ms.geometry.ray_intersect(r, active).is_valid()
        dr.scatter_add(acc, dr.select(hit, 1.0, 0.0), pixel, mode=dr.ReduceMode.Local)
        smp.schedule_state()
        dr.eval(acc)
        dr.sync_thread()
        smp.advance()
    np.array(acc)
    return time.perf_counter() - t0


def _scene(name: str):
    from rtcompare.tune import load_scenes

    return load_scenes([name], option="--ref-scene")[0]


def run_samples(opts, rec: Recorder) -> None:
    """Samples/s of every estimator, Mitsuba's ``direct`` and raw ray casts, interleaved."""
    from rtcompare.reference.convert import to_mitsuba
    from rtcompare.reference.render import render_half
    from rtcompare.settings import RenderSettings

    scene = _scene(opts.ref_scene)
    size, spp = opts.ref_size, opts.ref_spp
    settings = RenderSettings()
    ms = to_mitsuba(scene, size, size)
    seeds = iter(range(1, 1 << 30))

    def est_job(aov, custom):
        def job():
            t0 = time.perf_counter()
            render_half(ms, aov, spp, next(seeds), settings, custom=custom)
            return time.perf_counter() - t0
        return job

    jobs = {label: est_job(aov, custom) for label, aov, custom in ESTIMATORS}
    jobs[RAW] = lambda: raw_ray_casts(ms, spp, next(seeds))
    jobs["raw ray_test"] = lambda: raw_ray_casts(ms, spp, next(seeds), query="ray_test")
    for job in jobs.values():
        job()  # warm-up: kernel compilation
    times = interleaved(jobs, opts.ref_repeats)
    samples = size * size * spp
    rate = {k: samples / median(v) / 1e6 for k, v in times.items()}
    rec.say(f"  ({scene.name}, {size}², {spp} spp per estimate = {samples / 1e6:.2f} M samples; Msamples/s, higher is faster)")
    for k, v in times.items():
        ratios = {}
        if k != NATIVE_DIRECT:
            ratios["mitsuba direct"] = rate[k] / rate[NATIVE_DIRECT]
        if k != RAW:
            ratios["raw rays"] = rate[k] / rate[RAW]
        rec.add(Row("reference_samples", f"{k}", rate[k], "Ms/s", None, len(v), ratios,
                    {"scene": scene.name, "size": size, "spp": spp, "median_s": median(v), "runs_s": v}))


def run_floors(opts, rec: Recorder) -> None:
    """Seconds (and spp) to the 45 dB floor per AOV, 42 dB for color; sampler speed-up for ao / visibility."""
    from rtcompare.reference.convert import to_mitsuba
    from rtcompare.reference.render import TARGETS_DB, render_reference
    from rtcompare.settings import RenderSettings

    floor_db = float(rec.budgets["reference_ao_visibility_floor"].extra["floor_db"])
    scene = _scene(opts.ref_scene)
    settings = RenderSettings()
    converted = {}

    def ms_at(size):
        if size not in converted:
            converted[size] = to_mitsuba(scene, size, size)
        return converted[size]

    for aov in opts.floor_aovs:
        size = opts.color_floor_size if aov == "color" else opts.floor_size
        target = TARGETS_DB["color"] if aov == "color" else floor_db
        ms = ms_at(size)
        render_reference(scene, aov, size, size, settings, spp=8, mitsuba_scenes=ms)  # warm-up: kernel compilation
        samplers = opts.floor_samplers if aov in ("ao", "visibility") else opts.floor_samplers[:1]
        first = samplers[0]
        secs = {}
        for sampler in samplers:
            res = render_reference(scene, aov, size, size, settings, sampler=sampler, target_db=target, mitsuba_scenes=ms)
            secs[sampler] = res.seconds
            reached = res.floor_psnr >= target
            budget = "reference_ao_visibility_floor" if aov in ("ao", "visibility") and size == 512 and sampler == first else None
            note = "" if reached else f", stopped at {res.floor_psnr:.2f} dB after {res.seconds:.1f} s: max spp"
            rec.add(Row("reference_floor", f"{aov} {size}² to {target:g} dB, {sampler} ({res.spp} spp{note})", res.seconds if reached else float("nan"), "s", budget, 1, {},
                        {"scene": scene.name, "aov": aov, "size": size, "target_db": target, "sampler": sampler, "spp": res.spp, "floor_psnr": res.floor_psnr, "seconds": res.seconds, "history": res.history, "reached": reached}))
        if "independent" in secs and first != "independent" and secs[first] > 0:
            rec.add(Row("reference_floor", f"{aov} {size}² independent / {first} time", secs["independent"] / secs[first], "x", "reference_sampler_speedup" if size == 512 else None, 1, {},
                        {"aov": aov, "size": size, "seconds": secs}))


def run_rebuild(opts, rec: Recorder) -> None:
    """``rtcompare references build --aov color`` of every scene into a temporary store, wall time."""
    from .report import run_child

    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with tempfile.TemporaryDirectory(prefix="rtcompare-bench-rebuild-") as tmp:
        root = Path(tmp) / "references"
        argv = [sys.executable, "-m", "rtcompare", "references", "build", "--root", str(root), "--aov", "color", *opts.rebuild_args]
        rc, wall, rss, cpu = run_child(argv, Path(tmp) / "build.log", env)
        if rc != 0:
            tail = (Path(tmp) / "build.log").read_text(errors="replace").strip().splitlines()[-5:]
            raise RuntimeError(f"references build exited {rc}: " + " | ".join(tail))
        full = not opts.rebuild_args
        rec.add(Row("reference_rebuild", "color references rebuild" + ("" if full else f" ({' '.join(opts.rebuild_args)})"), wall, "s", "reference_rebuild" if full else None, 1, {},
                    {"argv": argv[1:], "peak_rss_mib": rss, "cpu_s": cpu}))
