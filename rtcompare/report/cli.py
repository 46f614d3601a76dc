"""``rtcompare report``: score every scene × effect × technique and write the HTML report."""

from __future__ import annotations

import argparse
import sys
import time

from ..cli_options import add_rig_argument, add_subdiv_level_argument, parse_rig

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
            "on the page, in report.json and on stderr. Exit status 0 when everything was scored, 1 when "
            "something was skipped (or --check-browser failed), 2 for bad input."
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
    p.add_argument("--check-browser", action="store_true", help="afterwards, open every page in headless Chromium and fail if an image or script did not load")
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
    data = build_report(args.scenes or None, out, profile, profile_source=args.profile or "defaults", store=store, progress=not args.no_progress,
                        load_scene=loader, compare_profile=compare, compare_source=args.compare_profile or "")
    n_scored = sum(1 for s in data.scenes if not s.skipped)
    print(f"rtcompare: wrote {out / 'index.html'} ({len(data.scores)} scores, {n_scored} scene(s)) in {time.perf_counter() - t0:.1f} s")
    status = 0
    if data.skipped:
        for line in scoring.summary_lines(data.skipped, len(data.scores), what="report"):
            print(line, file=sys.stderr)
        status = 1
    if args.check_browser:
        from .browser import check_page

        pages = [out / "index.html"] + sorted((out / "scenes").glob("*.html"))
        bad = 0
        for page in pages:
            r = check_page(page, screenshot=out / "screenshots" / f"{page.stem}.png")
            status = "ok" if r.ok else "FAILED"
            print(f"browser: {page.relative_to(out)}: {len(r.images)} images, {status}")
            for src in r.broken_images:
                print(f"  image did not load: {src}")
            for e in r.console_errors:
                print(f"  {e}")
            bad += not r.ok
        return 1 if bad else status
    return status
