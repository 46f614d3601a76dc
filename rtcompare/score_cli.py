"""``rtcompare score``: render one scene, score it against its committed references, print the table."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    from .effects import EFFECT_NAMES

    p = sub.add_parser(
        "score",
        help="score a scene's effects against its references",
        description=(
            "Render SCENE with the GL renderer for every technique of every effect (or the ones chosen), "
            "score each against the committed reference (masked SSIM / PSNR) and print the scores with "
            "the reference's noise floor beside them. A stale or missing reference is an error that names "
            "the command rebuilding it."
        ),
    )
    p.add_argument("scene", metavar="SCENE", help="built-in scene name or USD file")
    p.add_argument("--effect", choices=EFFECT_NAMES, help="only this effect")
    p.add_argument("--technique", metavar="T", help="only this technique (e.g. pcss, ssao_blur, default)")
    p.add_argument("--profile", metavar="P", help="settings profile (TOML) the techniques are applied on")
    p.add_argument("--references", metavar="DIR", help="reference store (default: the repository's references/)")
    p.add_argument("--json", action="store_true", help="print the scores as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from . import scoring
    from .scoring import SceneScorer, plan, select
    from .settings import RenderSettings

    profile = RenderSettings.load(args.profile) if args.profile else RenderSettings()
    pairs = select(args.effect, args.technique)
    scene = scoring.default_scene_loader()(args.scene)
    store = scoring.store_at(args.references) if args.references else scoring.default_store()
    scorer = SceneScorer(scene, None, store)
    for job in plan(pairs, profile):  # every reference checked before a GL context is made
        for eff, _ in job.pairs:
            scorer.reference(eff.ref_aov, job.settings)
    with scoring.default_renderer_factory()(scene) as renderer:
        scorer.renderer = renderer
        scores = scorer.score_pairs(pairs, profile)
    warnings = list(scene.warnings) + scorer.gl_warnings + sorted({w for s in scores for w in s.warnings})
    if args.json:
        print(json.dumps({"scene": scene.name, "profile": args.profile or "defaults", "scores": [s.to_dict() for s in scores], "warnings": warnings}, indent=1, allow_nan=False))
        return 0
    print(format_table(scene.name, scores, args.profile or "defaults"))
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    return 0


def format_table(scene_name: str, scores, profile: str) -> str:
    from .report.html import fmt_ms, fmt_psnr, fmt_ssim

    head = ("effect", "technique", "SSIM", "PSNR dB", "floor SSIM", "floor PSNR", "settings", "GL ms")
    rows = [
        (s.effect, s.technique, fmt_ssim(s.ssim), fmt_psnr(s.psnr), fmt_ssim(s.floor_ssim), fmt_psnr(s.floor_psnr), s.settings_digest, fmt_ms(s.gl_timings.get("total")))
        for s in scores
    ]
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    def line(r):
        return "  ".join(str(c).ljust(w) if i < 2 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
    out = [f"{scene_name} (profile {profile})", line(head)] + [line(r) for r in rows]
    return "\n".join(out)
