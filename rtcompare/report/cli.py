"""``rtcompare report``: score every scene × effect × technique and write the HTML report."""

from __future__ import annotations

import argparse
import sys
import time

from ..cli_options import add_rig_argument, add_subdiv_level_argument, parse_rig
from .changes import HISTORY_CAP, HISTORY_NAME, default_history, parse_delta


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="write the HTML quality report",
        description=(
            "Render every scene (default: all built-in scenes, plus McUsd when ../shared/scenes is there) with "
            "every technique of every effect, score each against the committed references and write "
            "DIR/index.html (a self-contained folder that opens offline), DIR/report.json and DIR/summary.md. "
            "What cannot be scored (a missing, stale or corrupt reference, an effect with no pixel to score, "
            "a scene file that does not load) is skipped and listed with the reason and the rebuild command, "
            "on the page, in report.json and on stderr. Every cell is compared with a baseline report (--baseline, "
            "else the report this run replaces): ΔSSIM per cell, grey within the reference's noise, and a 'changes' list; "
            "each run is appended to a short history (reports/history.jsonl) that the index plots. Exit status 0 when "
            "everything was scored, 1 when something was skipped (or --check-browser failed, or --fail-on-regression "
            "found a drop), 2 for bad input."
        ),
    )
    p.add_argument("scenes", nargs="*", metavar="SCENE", help="built-in scene names or USD files (default: all)")
    p.add_argument("--out", default="reports/latest", metavar="DIR", help="report folder (default: reports/latest)")
    p.add_argument("--profile", metavar="P", help="settings profile (TOML) the techniques are applied on")
    p.add_argument("--compare-profile", metavar="P", help="also score everything with this profile (e.g. a 'rtcompare tune' result) and add a 'tuned vs defaults' section")
    p.add_argument("--references", metavar="DIR", help="reference store (default: the repository's references/)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_rig_argument(p)
    add_subdiv_level_argument(p)
    p.add_argument("--check-browser", action="store_true", help="afterwards, open every page in headless Chromium and fail if an image or script did not load, and drive the compare viewer of each scene page (keys, zoom, pixel readout)")
    p.add_argument("--baseline", metavar="FILE", help="an earlier report.json to compare with: Δ SSIM per cell and a 'changes' list (default: the report in DIR that this run replaces, else, for DIR in reports/, the newest reports/*/report.json)")
    p.add_argument("--no-baseline", action="store_true", help="compare with no earlier report")
    p.add_argument("--fail-on-regression", metavar="DELTA", type=parse_delta, help="exit status 1, naming each cell, when a cell's SSIM dropped by more than DELTA against the baseline")
    p.add_argument("--history", metavar="FILE", help=f"run history the index plots, one JSON line per run, the last {HISTORY_CAP} kept (default: reports/{HISTORY_NAME} when DIR is in reports/, as reports/latest is; else DIR/{HISTORY_NAME})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..settings import RenderSettings
    from . import build_report

    t0 = time.perf_counter()
    profile = RenderSettings.load(args.profile) if args.profile else RenderSettings()
    out = Path(args.out)
    from .. import scoring

    store = scoring.store_at(args.references) if args.references else None
    compare = RenderSettings.load(args.compare_profile) if args.compare_profile else None
    loader = scoring.with_rig(scoring.default_scene_loader(), parse_rig(args.rig))
    loader = scoring.with_subdiv_level(loader, args.subdiv_level)
    baseline = _baseline(args, out)
    history = Path(args.history) if args.history else default_history(out)
    data = build_report(args.scenes or None, out, profile, profile_source=args.profile or "defaults", store=store, progress=not args.no_progress,
                        load_scene=loader, compare_profile=compare, compare_source=args.compare_profile or "",
                        baseline=baseline, history=history)
    n_scored = sum(1 for s in data.scenes if not s.skipped)
    print(f"rtcompare: wrote {out / 'index.html'} ({len(data.scores)} scores, {n_scored} scene(s)) in {time.perf_counter() - t0:.1f} s")
    status = 0
    if data.skipped:
        for line in scoring.summary_lines(data.skipped, len(data.scores), what="report"):
            print(line, file=sys.stderr)
        status = 1
    if data.changes is not None:
        cs = data.changes
        print(f"changes since {cs.baseline.path} ({cs.baseline.created}): {len(cs.changes)} outside noise, {cs.n_noise} within noise"
              + (f", {len(cs.added)} new, {len(cs.removed)} gone" if cs.added or cs.removed else ""))
        for d in cs.changes:
            print(f"  {d.key}: SSIM {d.old:.4f} -> {d.new:.4f} ({d.d:+.4f}, {'up' if d.d > 0 else 'DOWN'})")
    if args.fail_on_regression is not None:
        if data.changes is None:
            print("rtcompare: --fail-on-regression: no baseline report to compare with; nothing checked", file=sys.stderr)
        else:
            worse = data.changes.regressions(args.fail_on_regression)
            for d in worse:
                print(f"regression: {d.key}: SSIM {d.old:.4f} -> {d.new:.4f} (dropped {d.old - d.new:.4f} > {args.fail_on_regression:g})", file=sys.stderr)
            if worse:
                print(f"rtcompare: {len(worse)} cell(s) dropped by more than {args.fail_on_regression:g} SSIM against {data.changes.baseline.path}", file=sys.stderr)
                status = 1
    if args.check_browser:
        from .browser import check_page
        from .viewer_check import check_viewer

        pages = [out / "index.html"] + sorted((out / "scenes").glob("*.html"))
        bad = 0
        for page in pages:
            r = check_page(page, screenshot=out / "screenshots" / f"{page.stem}.png")
            verdict = "ok" if r.ok else "FAILED"
            print(f"browser: {page.relative_to(out)}: {len(r.images)} images, {verdict}")
            for src in r.broken_images:
                print(f"  image did not load: {src}")
            for e in r.console_errors:
                print(f"  {e}")
            bad += not r.ok
            if page.parent.name == "scenes":
                v = check_viewer(page)
                print(f"browser: {page.relative_to(out)}: compare viewer ({v.summary}), {'ok' if v.ok else 'FAILED'}")
                for problem in v.problems:
                    print(f"  {problem}")
                bad += not v.ok
        return 1 if bad else status
    return status


def _baseline(args: argparse.Namespace, out):
    """The baseline to compare with: --baseline (bad file: exit 2), else the previous report if one reads."""
    from .changes import BaselineError, default_baseline, load_baseline

    if args.baseline and args.no_baseline:
        from ..errors import RtcompareError

        raise RtcompareError("--baseline and --no-baseline: give one of them")
    if args.baseline:
        return load_baseline(args.baseline)
    if args.no_baseline:
        return None
    found = default_baseline(out)
    if found is None:
        return None
    try:
        return load_baseline(found)
    except BaselineError as exc:  # not the user's input: say so and go on without
        print(f"rtcompare: previous report not used as baseline: {exc}", file=sys.stderr)
        return None
