"""``rtcompare thresholds check|update``: hold the report's scores in ``references/thresholds.toml``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "thresholds",
        help="check or update the regression thresholds (references/thresholds.toml)",
        description=(
            "Score every scene x effect x technique with the committed default settings against the committed "
            "references and compare with, or rewrite, the minimum SSIM/PSNR in references/thresholds.toml."
        ),
    )
    tsub = p.add_subparsers(dest="thresholds_command", metavar="ACTION")
    tsub.required = True

    c = tsub.add_parser("check", help="exit 1 with a table of what fell short; otherwise print a one-line summary")
    _common(c)
    c.set_defaults(func=run_check)

    u = tsub.add_parser(
        "update",
        help="rewrite thresholds from the current scores and print every one that moved",
        description=(
            "Rewrite each threshold as current score minus margin and print every threshold that moved. "
            "Lowering a threshold is refused (nothing is written) unless --allow-lower is given; "
            "--raise-only raises what improved and keeps the rest."
        ),
    )
    _common(u)
    u.add_argument("--margin-ssim", type=float, default=None, metavar="M", help="SSIM margin (default 0.005)")
    u.add_argument("--margin-psnr", type=float, default=None, metavar="M", help="PSNR margin in dB (default 0.5)")
    u.add_argument("--only", action="append", default=[], metavar="SCENE/EFFECT/TECHNIQUE",
                   help="update only matching entries (parts may be *; repeatable)")
    lower = u.add_mutually_exclusive_group()
    lower.add_argument("--allow-lower", action="store_true", help="allow thresholds to go down (listed as lowered)")
    lower.add_argument("--raise-only", action="store_true",
                       help="raise the thresholds whose scores improved and keep every other one as it is (nothing is lowered or refused)")
    u.set_defaults(func=run_update)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenes", nargs="*", metavar="SCENE",
                   help="scenes to score (default: every built-in scene, plus McUsd when ../shared/scenes is there)")
    p.add_argument("--file", default=None, metavar="TOML", help="thresholds file (default: references/thresholds.toml)")
    p.add_argument("--profile", default=None, metavar="P",
                   help="settings profile (TOML) to score with (default: the defaults, which the committed thresholds hold)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def default_scenes() -> list[str | Path]:
    """Built-in scene names, then the shared real scenes that are present."""
    from .scene.builtin import BUILTIN_SCENES, shared_scene_paths

    return [*BUILTIN_SCENES, *shared_scene_paths().values()]


def measure(scenes, *, progress: bool = True, only: list[str] | None = None, profile=None):
    """Score every (effect, technique) on ``scenes`` with ``profile`` (the default settings).

    Returns
    -------
    list of rtcompare.thresholds.Measured
    """
    from tqdm import tqdm

    from .gl import Renderer
    from .reference.store import ReferenceStore
    from .scene import load_scene
    from .scoring import SceneScorer, plan, select
    from .settings import RenderSettings
    from .thresholds import Measured, match

    profile = profile if profile is not None else RenderSettings()
    pairs = select()
    jobs = plan(pairs, profile)
    store = ReferenceStore()
    loaded = [load_scene(s) for s in scenes]  # every bad name fails before any rendering
    out: list[Measured] = []
    bar = tqdm(total=len(loaded) * len(jobs), desc="thresholds", unit="render", disable=not progress, dynamic_ncols=True)
    try:
        for scene in loaded:
            want = [(e, t) for e, t in pairs if not only or any(match((scene.name, e.name, t.name), o) for o in only)]
            if not want:
                bar.update(len(jobs))
                continue
            bar.set_postfix_str(scene.name[-30:])
            with Renderer(scene) as r:
                scorer = SceneScorer(scene, r, store)
                for s in scorer.score_pairs(want, profile, on_render=lambda job: bar.update(1)):
                    out.append(Measured(s.scene, s.effect, s.technique, s.ssim, s.psnr, s.flip))
            bar.update(len(jobs) - len(plan(want, profile)))
    finally:
        bar.close()
    return out


def _path(args) -> Path:
    from .thresholds import DEFAULT_PATH

    return Path(args.file) if args.file else DEFAULT_PATH


def _profile(args):
    from .settings import RenderSettings

    return RenderSettings.load(args.profile) if getattr(args, "profile", None) else RenderSettings()


def _fmt(x: float, nd: int) -> str:
    return "inf" if math.isinf(x) else f"{x:.{nd}f}"


def run_check(args: argparse.Namespace) -> int:
    from . import thresholds as th

    path = _path(args)
    profile = _profile(args)  # a bad profile fails before anything else
    table = th.load(path)
    if not table:
        print(f"rtcompare: {path}: no thresholds yet; create them with: rtcompare thresholds update", file=sys.stderr)
        return 1
    scores = measure(args.scenes or default_scenes(), progress=not args.no_progress, profile=profile)
    short = th.check(table, scores)
    scored = {m.key for m in scores}
    unthresholded = sorted(scored - set(table))
    if short:
        print(f"{'scene/effect/technique':44s} {'metric':6s} {'score':>9s} {'threshold':>9s} {'short by':>9s}")
        for s in short:
            nd = 2 if s.metric == "psnr" else 4
            print(f"{'/'.join(s.key):44s} {s.metric:6s} {_fmt(s.score, nd):>9s} {_fmt(s.threshold, nd):>9s} {_fmt(s.by, nd):>9s}")
    for key in unthresholded:
        print(f"{'/'.join(key)}: scored but has no threshold (rtcompare thresholds update --only {'/'.join(key)})")
    n_checked = len(scored & set(table))
    if short or unthresholded:
        print(f"rtcompare: {len({s.key for s in short})} of {n_checked} checked scores fell short"
              + (f", {len(unthresholded)} without a threshold" if unthresholded else ""))
        return 1
    print(f"rtcompare: all {n_checked} scores meet their thresholds ({path})")
    return 0


def run_update(args: argparse.Namespace) -> int:
    from . import thresholds as th

    path = _path(args)
    for o in args.only:
        th.match(("", "", ""), o)  # validates the pattern before any rendering
    for name in ("margin_ssim", "margin_psnr"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v >= 0):  # before any rendering, too
            raise th.ThresholdsError(f"--{name.replace('_', '-')} {v}: must be a finite number >= 0")
    profile = _profile(args)  # a bad profile fails before any rendering
    table = th.load(path)
    scores = measure(args.scenes or default_scenes(), progress=not args.no_progress, only=args.only or None, profile=profile)
    date, commit = th.provenance()
    plan = th.plan_update(
        table, scores,
        margin_ssim=th.MARGIN_SSIM if args.margin_ssim is None else args.margin_ssim,
        margin_psnr=th.MARGIN_PSNR if args.margin_psnr is None else args.margin_psnr,
        date=date, commit=commit, raise_only=args.raise_only,
    )
    for mv in plan.moves:
        print(mv.describe())
    if plan.lowered and not args.allow_lower:
        print(f"rtcompare: refused: {len(plan.lowered)} threshold(s) would be lowered (listed above as lowered); "
              f"nothing written. Re-run with --allow-lower if that is intended.", file=sys.stderr)
        return 1
    if not plan.moves:
        print(f"rtcompare: no threshold moved ({len(scores)} scores); {path} unchanged")
        return 0
    th.save(plan.thresholds, path)
    lowered = f", {len(plan.lowered)} lowered" if plan.lowered else ""
    print(f"rtcompare: wrote {path}: {len(plan.moves)} threshold(s) moved{lowered}")
    return 0
