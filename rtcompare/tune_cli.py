"""``rtcompare tune``: search a technique's parameters against the references (see :mod:`rtcompare.tune`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from .search_space import space_table

    p = sub.add_parser(
        "tune",
        help="search a technique's parameters for the best score (Optuna)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            "Search the parameters of one technique (--effect/--technique) with a seeded Optuna study\n"
            "(TPE; two-objective TPE for --metric both) for the best mean masked SSIM or PSNR over the\n"
            "tuning scenes (--scenes). Each trial renders every tuning scene at --resolution (256 by\n"
            "default) with the suggested settings on top of --profile (or the defaults) and scores it\n"
            "against references at that resolution, built on demand into a cache outside the\n"
            "repository ($XDG_CACHE_HOME/rtcompare/references-RES; 512 uses the committed ones).\n"
            "\n"
            "Writes the best settings as a TOML profile (--out; accepted by render, score, report,\n"
            "thresholds and the tests through --profile), OUT.json with the defaults' and the best\n"
            "profile's scores on the tuning and the hold-out scenes (--holdout: never searched on; a\n"
            "drop there is printed as an over-fitting warning) and OUT.history.png,\n"
            "OUT.importance.png (and OUT.pareto.png for two objectives).\n"
            "\n"
            "Storage: a journal file beside --out by default (several processes can share it);\n"
            "sqlite:///PATH, or postgresql://USER:PW@HOST/DB for workers on several machines (run the\n"
            "same command with the same --storage and --study on each). --workers W starts W local\n"
            "processes on the storage; together they run --trials trials. An existing study is resumed.\n"
            "\n"
            "Search spaces (parameter, range, default):\n" + _indent(space_table())
        ),
        epilog="example: rtcompare tune --effect shadows --technique pcss --scenes contact_shadows,box_on_plane --holdout crevices --trials 60 --out profiles/pcss.toml",
    )
    p.add_argument("--effect", required=True, metavar="E", help="effect to score: shadows, ao or shading (see the spaces above)")
    p.add_argument("--technique", required=True, metavar="T", help="technique whose parameters are searched (pcss, pcf, hard, ssao, ssao_blur, default)")
    p.add_argument("--scenes", required=True, metavar="A,B", help="comma-separated tuning scenes (built-in names or USD paths)")
    p.add_argument("--holdout", default="", metavar="C,D", help="comma-separated hold-out scenes, scored only before and after the search")
    p.add_argument("--trials", type=int, default=50, metavar="N", help="trials to run (all workers together; default 50)")
    p.add_argument("--timeout", type=float, default=None, metavar="S", help="stop starting trials after S seconds")
    p.add_argument("--metric", default="ssim", metavar="M", help="ssim (default), psnr or both (two objectives, Pareto front)")
    p.add_argument("--resolution", type=int, default=256, metavar="PX", help="square render and reference size (default 256)")
    p.add_argument("--storage", default=None, metavar="URL", help="Optuna storage: journal:PATH (default: OUT.journal), sqlite:///PATH, postgresql://...")
    p.add_argument("--study", default=None, metavar="NAME", help="study name in the storage (default EFFECT-TECHNIQUE-METRIC-RES)")
    p.add_argument("--seed", type=int, default=0, metavar="K", help="sampler seed (worker i uses K+i; default 0)")
    p.add_argument("--workers", type=int, default=1, metavar="W", help="local worker processes on the storage (default 1)")
    p.add_argument("--profile", default=None, metavar="BASE", help="base settings profile (TOML) the search starts from")
    p.add_argument("--references", default=None, metavar="DIR", help="reference store at --resolution (default: the cache above)")
    p.add_argument("--out", dest="out_profile", default="tuned.toml", metavar="OUT.toml", help="the best profile (default tuned.toml)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from .cli_options import add_rig_argument

    add_rig_argument(p)
    p.set_defaults(func=run)


def _indent(text: str) -> str:
    return "\n".join("  " + line for line in text.splitlines())


def _names(value: str, option: str, *, required: bool) -> tuple[str, ...]:
    from .tune import TuneError

    names = tuple(n.strip() for n in value.split(",") if n.strip())
    if required and not names:
        raise TuneError(f"{option}: give at least one scene")
    return names


def config_from_args(args: argparse.Namespace):
    """Validate the options and make the :class:`~rtcompare.tune.TuneConfig` (TuneError naming the option)."""
    from .cli_options import parse_rig
    from .effects import EffectError, get_effect
    from .search_space import SEARCH_SPACES, space_for
    from .settings import RenderSettings
    from .tune import METRICS, TuneConfig, TuneError, default_storage

    try:
        eff = get_effect(args.effect)
    except EffectError as exc:
        raise TuneError(f"--effect: {exc}") from None
    if args.technique not in eff.technique_names:
        raise TuneError(f"--technique: effect {eff.name!r} has no technique {args.technique!r} (expected one of {', '.join(eff.technique_names)})")
    if (eff.name, args.technique) not in SEARCH_SPACES:
        space_for(eff.name, args.technique)  # raises, listing the studies there are
    if args.metric not in METRICS:
        raise TuneError(f"--metric {args.metric!r}: expected one of {', '.join(METRICS)}")
    if args.trials < 1:
        raise TuneError(f"--trials {args.trials}: must be >= 1")
    if args.workers < 1 or args.workers > 64:
        raise TuneError(f"--workers {args.workers}: must be in [1, 64]")
    if args.workers > args.trials:
        raise TuneError(f"--workers {args.workers}: more workers than --trials {args.trials}")
    if args.timeout is not None and not args.timeout > 0:
        raise TuneError(f"--timeout {args.timeout:g}: must be > 0 seconds")
    if not 32 <= args.resolution <= 2048:
        raise TuneError(f"--resolution {args.resolution}: must be in [32, 2048] pixels")
    if not 0 <= args.seed < 2**31:
        raise TuneError(f"--seed {args.seed}: must be in [0, 2^31)")
    out = Path(args.out_profile)
    if out.suffix != ".toml":
        raise TuneError(f"--out {out}: a profile is a .toml file")
    if out.is_dir():
        raise TuneError(f"--out {out}: is a folder; name the profile file (e.g. {out / 'tuned.toml'})")
    scenes = _names(args.scenes, "--scenes", required=True)
    holdout = _names(args.holdout, "--holdout", required=False)
    base = RenderSettings.load(args.profile) if args.profile else RenderSettings()
    if args.references and not Path(args.references).parent.is_dir():
        raise TuneError(f"--references {args.references}: folder {Path(args.references).parent} does not exist")
    storage = args.storage if args.storage is not None else default_storage(out)
    if not storage.strip():
        raise TuneError("--storage: empty URL")
    study = args.study or f"{eff.name}-{args.technique}-{args.metric}-{args.resolution}"
    return TuneConfig(
        effect=eff.name, technique=args.technique, scenes=scenes, holdout=holdout, trials=args.trials,
        timeout=args.timeout, metric=args.metric, resolution=args.resolution, storage=storage, study=study,
        seed=args.seed, workers=args.workers, base=base.to_dict(), references=args.references or "", rig=parse_rig(args.rig),
    ), out


def run(args: argparse.Namespace) -> int:
    from .fsutil import probe_output_dir
    from .tune import make_storage, run_tune

    config, out = config_from_args(args)
    probe_output_dir(out.parent, "--out")
    # A malformed or unreachable storage fails before any rendering.
    if config.storage.startswith("journal:"):
        journal = Path(config.storage[len("journal:"):])
        if not config.storage[len("journal:"):] or journal.is_dir():
            from .tune import TuneError

            raise TuneError(f"--storage {config.storage!r}: needs a journal file path, not a folder (journal:study.journal)")
    else:
        make_storage(config.storage)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr)

    res = run_tune(config, out, log=log, progress=not args.quiet)
    s = res.summary
    for w in res.warnings:
        print(f"rtcompare: warning: {w}", file=sys.stderr)
    print(_table(s))
    if s["pareto"]:
        print("Pareto front (mean over the tuning scenes):")
        for t in sorted(s["pareto"], key=lambda t: t["values"][0]):
            print(f"  trial {t['trial']:4d}  SSIM {t['values'][0]:.4f}  PSNR {t['values'][1]:.2f} dB")
    worse = [n for part in ("tuning", "holdout") for n, d in s["defaults"][part].items()
             if any(s["tuned"][part][n][m] <= d[m] for m in s["objectives"])]
    print("the tuned profile beats the defaults on every scene" if not worse else
          f"the tuned profile does not beat the defaults on: {', '.join(worse)}")
    print(f"wrote {out}, {out.with_suffix('.json')}" + "".join(f", {p}" for p in s.get("plots", [])))
    rate = s["trials_per_s"]
    med = s["median_trial_s"]
    objs = ", ".join(f"{m.upper()} {s['defaults']['mean_tuning'][m]:.4f} -> {s['tuned']['mean_tuning'][m]:.4f}" for m in s["objectives"])
    print(f"tune: {s['trials_run']} trials in {s['seconds']:.1f} s ({rate:.2f} trials/s, median {med:.3f} s per trial over "
          f"{len(s['scenes'])} scene(s) at {s['resolution']}²); best trial {s['best']['trial']}: {objs}")
    return 0


def _table(s: dict) -> str:
    rows = [f"{'scene':18s} {'set':8s} {'SSIM default':>12s} {'SSIM tuned':>10s} {'PSNR default':>12s} {'PSNR tuned':>10s}"]
    for part, label in (("tuning", "tuning"), ("holdout", "hold-out")):
        for name, d in s["defaults"][part].items():
            t = s["tuned"][part][name]
            rows.append(f"{name:18s} {label:8s} {d['ssim']:12.4f} {t['ssim']:10.4f} {d['psnr']:12.2f} {t['psnr']:10.2f}")
    return "\n".join(rows)
