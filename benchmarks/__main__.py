"""One benchmark entry point: ``python -m benchmarks [--quick] [--only FIGURE ...]``.

Prints every figure as it is measured, with its budget (``benchmarks/budgets.toml``)
and PASS/MISS, medians of interleaved runs and ratios between figures of the same run,
then a summary of the budgeted figures, and writes everything as JSON
(``benchmarks/results/MODE-YYYYmmdd-HHMMSS.json``, git-ignored; ``--out`` names another
file). Timings are printed and recorded, never asserted: the exit status is 0 when
every figure was measured (PASS or MISS), 1 when one could not be, 2 for bad options.

Figures (``--only`` picks some; the modes differ in sizes and repeats):

    gl                 GL frame per pass and whole: box_on_plane, McUsd, the 54k bench scene, 512² and 256²
    gl_techniques      AO, shading and shadow techniques' own passes, ratio to the default (full)
    tune               a tuning trial at 256² (render + score), per study and scene
    metrics            SSIM / PSNR / ꟻLIP per 512² image
    reference_samples  reference samples/s per estimator, against Mitsuba's direct and raw ray casts
    report             the default report end to end and its peak RSS
    reference_floor    seconds to the 45 dB / 42 dB floors per AOV (full)
    reference_rebuild  the committed color references rebuilt into a temporary store (--rebuild only)

``--quick`` takes about two minutes on 2 cores, of which the default report
(a budgeted figure of its own, run as the user runs it) is about 75 s; without
it (``--only gl,tune,metrics,reference_samples``) under a minute.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``benchmarks`` and ``rtcompare`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    __package__ = "benchmarks"

from benchmarks.common import REPO, RESULTS_DIR, Recorder, json_safe, load_budgets, machine_info  # noqa: E402
from benchmarks.gl import gl_size  # noqa: E402

FIGURES = ("gl", "gl_techniques", "tune", "metrics", "reference_samples", "report", "reference_floor", "reference_rebuild")
QUICK_FIGURES = ("gl", "tune", "metrics", "reference_samples", "report")
FULL_FIGURES = ("gl", "gl_techniques", "tune", "metrics", "reference_samples", "report", "reference_floor")
STUDIES = ("shadows/pcss", "shadows/pcf", "ao/ssao_blur", "shading/default")
FLOOR_AOVS = ("visibility", "ao", "shading", "direct", "color")

#: Per-mode defaults of the options left unset on the command line.
DEFAULTS = {
    "quick": dict(scenes="box_on_plane,McUsd,bench", sizes="512,256", frames=5, studies=",".join(STUDIES), tune_scenes="box_on_plane,McUsd",
                  trials=5, metric_repeats=3, ref_size=256, ref_spp=16, ref_repeats=3),
    "full": dict(scenes="box_on_plane,McUsd,bench", sizes="512,256", frames=10, studies=",".join(STUDIES),
                 tune_scenes="box_on_plane,contact_shadows,crevices,relief,material_grid,distant_sun,McUsd",
                 trials=12, metric_repeats=9, ref_size=512, ref_spp=16, ref_repeats=5),
}


def _frame_size(text: str):
    """``"512"`` → 512 (a square frame), ``"1920x1080"`` → (1920, 1080); ValueError otherwise."""
    m = re.fullmatch(r"(\d+)\s*[xX]\s*(\d+)", text.strip())
    return (int(m.group(1)), int(m.group(2))) if m else int(text)


class _Parser(argparse.ArgumentParser):
    """One-line errors, exit status 2 (the project's bad-input policy)."""

    def error(self, message: str):
        self.exit(2, f"benchmarks: error: {' '.join(message.split())} (see 'python -m benchmarks --help')\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m benchmarks", description=__doc__.splitlines()[0], epilog="\n".join(__doc__.splitlines()[2:]), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="the quick set and sizes (about two minutes, the default report included); default: the full set")
    p.add_argument("--only", default=None, help=f"comma-separated figures to run ({', '.join(FIGURES)})")
    p.add_argument("--rebuild", action="store_true", help="add reference_rebuild (minutes: every scene's color reference)")
    p.add_argument("--out", type=Path, default=None, help="JSON file (default: benchmarks/results/MODE-STAMP.json)")
    g = p.add_argument_group("gl")
    g.add_argument("--scenes", default=None, help="scenes of the gl figure: built-in names, McUsd, 'bench' (the 54k-triangle scene) or USD paths")
    g.add_argument("--sizes", default=None, help="frame sizes, square or W x H, e.g. 512,256 or 512,1920x1080")
    g.add_argument("--frames", type=int, default=None, help="frames per scene and size (after one warm-up)")
    t = p.add_argument_group("tune")
    t.add_argument("--studies", default=None, help="effect/technique studies, comma-separated")
    t.add_argument("--tune-scenes", default=None)
    t.add_argument("--trials", type=int, default=None, help="trials per study and scene")
    t.add_argument("--tune-resolution", type=int, default=256)
    t.add_argument("--seed", type=int, default=0)
    m = p.add_argument_group("metrics")
    m.add_argument("--metric-scene", default="box_on_plane", help="built-in scene whose committed color reference is scored")
    m.add_argument("--metric-size", type=int, default=None, help="crop the image to this many pixels square (default: as committed, 512)")
    m.add_argument("--metric-repeats", type=int, default=None)
    m.add_argument("--no-flip", dest="flip", action="store_false", help="leave ꟻLIP out")
    r = p.add_argument_group("reference")
    r.add_argument("--ref-scene", default="box_on_plane")
    r.add_argument("--ref-size", type=int, default=None, help="resolution of the samples/s figure")
    r.add_argument("--ref-spp", type=int, default=None, help="samples per pixel per estimate")
    r.add_argument("--ref-repeats", type=int, default=None)
    r.add_argument("--floor-size", type=int, default=512, help="resolution of the floor figure (visibility, ao, shading, direct)")
    r.add_argument("--color-floor-size", type=int, default=128, help="resolution of the color floor")
    r.add_argument("--floor-aovs", default=",".join(FLOOR_AOVS))
    r.add_argument("--floor-samplers", default="multijitter,independent", help="samplers of the ao / visibility floors (the first is the one judged; others: stratified, ldsampler)")
    r.add_argument("--rebuild-args", default="", help="extra 'references build' arguments (e.g. 'box_on_plane --width 64 --height 64'); the budget applies only without")
    p.add_argument("--report-args", default="", help="extra 'rtcompare report' arguments (e.g. scene names); default: the default report")
    return p


def _split(s: str) -> list[str]:
    return [x.strip() for x in s.split(",") if x.strip()]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse and complete the options (mode defaults, lists, checks); bad input exits 2."""
    p = build_parser()
    opts = p.parse_args(argv)
    opts.mode = "quick" if opts.quick else "full"
    for k, v in DEFAULTS[opts.mode].items():
        if getattr(opts, k) is None:
            setattr(opts, k, v)
    if opts.only is not None:
        opts.figures = _split(opts.only)
        bad = [f for f in opts.figures if f not in FIGURES]
        if bad:
            p.error(f"--only: unknown figure {bad[0]!r} (expected some of {', '.join(FIGURES)})")
    else:
        opts.figures = list(QUICK_FIGURES if opts.quick else FULL_FIGURES) + (["reference_rebuild"] if opts.rebuild else [])
    opts.scenes = _split(opts.scenes)
    opts.tune_scenes = _split(opts.tune_scenes)
    opts.studies = _split(opts.studies)
    opts.floor_aovs = _split(opts.floor_aovs)
    opts.floor_samplers = _split(opts.floor_samplers)
    opts.report_args = opts.report_args.split()
    opts.rebuild_args = opts.rebuild_args.split()
    try:
        opts.sizes = [_frame_size(s) for s in _split(opts.sizes)]
    except ValueError:
        p.error(f"--sizes {opts.sizes!r}: expected comma-separated sizes, square (512) or W x H (1920x1080), e.g. 512,256")
    for name in ("frames", "trials", "metric_repeats", "ref_repeats", "ref_spp", "ref_size", "tune_resolution", "floor_size", "color_floor_size"):
        if getattr(opts, name) < 1:
            p.error(f"--{name.replace('_', '-')} {getattr(opts, name)}: must be >= 1")
    if not opts.sizes or min(min(gl_size(s)) for s in opts.sizes) < 1:
        p.error(f"--sizes: expected positive sizes, got {opts.sizes}")
    if opts.metric_size is not None and opts.metric_size < 8:
        p.error(f"--metric-size {opts.metric_size}: must be >= 8 (SSIM's window)")
    from rtcompare.reference.render import SAMPLERS

    for s in opts.floor_samplers:
        if s not in SAMPLERS:
            p.error(f"--floor-samplers: unknown sampler {s!r} (expected some of {', '.join(SAMPLERS)})")
    if not opts.floor_samplers:
        p.error("--floor-samplers: name at least one sampler")
    from rtcompare.effects import get_effect
    from rtcompare.errors import RtcompareError
    from rtcompare.search_space import space_for

    for s in opts.studies:
        if s.count("/") != 1:
            p.error(f"--studies: {s!r} is not effect/technique")
        effect, technique = s.split("/")
        try:
            get_effect(effect).technique(technique)
            space_for(effect, technique)
        except RtcompareError as exc:
            p.error(f"--studies {s}: {exc}")
    for a in opts.floor_aovs:
        if a not in FLOOR_AOVS:
            p.error(f"--floor-aovs: unknown AOV {a!r} (expected some of {', '.join(FLOOR_AOVS)})")
    _check_scenes(p, "--scenes", opts.scenes, allow_bench=True)
    _check_scenes(p, "--tune-scenes", opts.tune_scenes)
    _check_scenes(p, "--ref-scene", [opts.ref_scene])
    from rtcompare.scene.builtin import BUILTIN_SCENES

    if opts.metric_scene not in BUILTIN_SCENES:
        p.error(f"--metric-scene {opts.metric_scene!r}: not a built-in scene (built-ins: {', '.join(BUILTIN_SCENES)})")
    return opts


def _check_scenes(p, option: str, names: list[str], allow_bench: bool = False) -> None:
    """Each name is 'bench' (where allowed), a built-in, a ../shared scene or an existing file."""
    from rtcompare.scene.builtin import BUILTIN_SCENES, shared_scene_paths

    shared = None
    for n in names:
        if (allow_bench and n == "bench") or n in BUILTIN_SCENES or Path(n).is_file():
            continue
        shared = shared_scene_paths() if shared is None else shared
        if n in shared:
            continue
        if n == "McUsd":  # a default that needs ../shared: measured where it is there, said where not
            continue
        p.error(f"{option}: {n!r} is neither a built-in scene ({', '.join(BUILTIN_SCENES)}), a scene in ../shared/scenes nor a file")


def _figure(name: str):
    from benchmarks import gl, metrics, reference, report, tune

    return {
        "gl": gl.run,
        "gl_techniques": _gl_techniques,
        "tune": tune.run,
        "metrics": metrics.run,
        "reference_samples": reference.run_samples,
        "report": report.run,
        "reference_floor": reference.run_floors,
        "reference_rebuild": reference.run_rebuild,
    }[name]


def _gl_techniques(opts, rec) -> None:
    from rtcompare.gl import Renderer
    from rtcompare.settings import RenderSettings

    from benchmarks import gl

    # On each --scenes scene: a technique's cost depends on the content (GTAO's
    # back-depth pass on the triangle count, PCSS on the penumbrae's share).
    square = [s for s in opts.sizes if isinstance(s, int)]
    for name in opts.scenes:
        why = gl.missing_shared_scene(name)
        if why:
            rec.skip("gl_techniques", name, why)
            continue
        with Renderer(gl.load_scene(name), cache_shadow_maps=False) as r:
            gl.technique_costs(r, RenderSettings(), max(square) if square else 512, opts.frames, rec, name)


TITLES = {
    "gl": "GL frame (wall ms per render call; ms per pass below each: GPU time, or wall time on llvmpipe)",
    "gl_techniques": "GL technique passes (each --scenes scene, GPU ms of the passes each technique changes)",
    "tune": "tuning trial (render + score, one scene)",
    "metrics": "image metrics per image (ms)",
    "reference_samples": "reference samples/s per estimator",
    "report": "default report end to end (child process)",
    "reference_floor": "reference seconds to the noise floor (adaptive)",
    "reference_rebuild": "reference rebuild, color AOV (child process)",
}


def main(argv: list[str] | None = None) -> int:
    opts = parse_args(argv)
    rec = Recorder(load_budgets())
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    t_start = time.perf_counter()
    info = machine_info()
    rec.say(f"rtcompare benchmarks, {opts.mode} mode, {started}; {info['cpu_count']} CPUs, load average {' '.join(map(str, info['load_average']))}")
    walls = {}
    for name in opts.figures:
        rec.say(f"\n{name}: {TITLES[name]}")
        t0 = time.perf_counter()
        try:
            _figure(name)(opts, rec)
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - one figure that cannot run does not stop the others
            rec.error(name, exc)
        walls[name] = time.perf_counter() - t0
        rec.say(f"  ({name}: {walls[name]:.1f} s)")
    wall = time.perf_counter() - t_start
    rec.say("\nbudgets:")
    for line in rec.summary() or ["  (no budgeted figure in this run)"]:
        rec.say(line)
    rec.say(f"\nwall time {wall:.1f} s; load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    out = opts.out or RESULTS_DIR / f"{opts.mode}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}.json"
    doc = {
        "format": "rtcompare-bench/1",
        "mode": opts.mode,
        "argv": sys.argv[1:] if argv is None else list(argv),
        "started": started,
        "wall_s": wall,
        "figure_wall_s": walls,
        "machine": info,
        "load_average_end": [round(x, 2) for x in os.getloadavg()],
        "options": {k: v for k, v in vars(opts).items() if k != "out"},
        **rec.to_json(),
    }
    from rtcompare.fsutil import write_text

    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, json.dumps(json_safe(doc), indent=1, allow_nan=False, default=str) + "\n")
    rec.say(f"wrote {out.relative_to(REPO) if out.is_relative_to(REPO) else out}")
    return 1 if rec.errors else 0


if __name__ == "__main__":
    sys.exit(main())
