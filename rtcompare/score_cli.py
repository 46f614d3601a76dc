"""``rtcompare score``: render one scene, score it against its committed references, print the table."""

from __future__ import annotations

import argparse
import json
import sys

from .cli_options import add_rig_argument, add_subdiv_level_argument, parse_rig

def register(sub: argparse._SubParsersAction) -> None:
    from .effects import EFFECT_NAMES

    p = sub.add_parser(
        "score",
        help="score a scene's effects against its references",
        description=(
            "Render SCENE with the GL renderer for every technique of every effect (or the ones chosen), "
            "score each against the committed reference (masked SSIM / PSNR, and LDR-FLIP for the display-space effects shading, direct and full; lower FLIP is better) and print the scores with "
            "the reference's noise floor beside them. What cannot be scored (a missing, stale or corrupt "
            "reference; an effect with no pixel to score, e.g. shadows on a stage with no light) is skipped: "
            "its row says so and stderr gives the reason and the command that rebuilds the reference. "
            "Exit status 0 when everything was scored, 1 when something was skipped, 2 for bad input."
        ),
    )
    p.add_argument("scene", metavar="SCENE", help="built-in scene name or USD file")
    p.add_argument("--effect", choices=EFFECT_NAMES, help="only this effect")
    p.add_argument("--technique", metavar="T", help="only this technique (e.g. pcss, ssao_blur, default)")
    p.add_argument("--profile", metavar="P", help="settings profile (TOML) the techniques are applied on")
    p.add_argument("--references", metavar="DIR", help="reference store (default: the repository's references/)")
    p.add_argument("--json", action="store_true", help="print the scores as JSON")
    add_rig_argument(p)
    add_subdiv_level_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from . import scoring
    from .scoring import SceneScorer, plan, select
    from .settings import RenderSettings

    profile = RenderSettings.load(args.profile) if args.profile else RenderSettings()
    pairs = select(args.effect, args.technique)
    loader = scoring.with_rig(scoring.default_scene_loader(), parse_rig(args.rig))
    scene = scoring.with_subdiv_level(loader, args.subdiv_level)(args.scene)
    store = scoring.store_at(args.references) if args.references else scoring.default_store()
    scorer = SceneScorer(scene, None, store)
    # Every reference is checked before a GL context is made; none is made when nothing can be scored.
    renderable = [ok for ok, _ in (scorer.usable(job) for job in plan(pairs, profile)) if ok is not None]
    gl_info = None
    if renderable:
        with scoring.default_renderer_factory()(scene) as renderer:
            scorer.renderer = renderer
            gl_info = dict(getattr(renderer, "gl_info", None) or {}) or None
            scores, skipped = scorer.score_available(pairs, profile)
    else:
        scores, skipped = scorer.score_available(pairs, profile)
    backends = scoring.reference_backends(scorer.loaded_references)
    warnings = list(scene.warnings) + scorer.gl_warnings + sorted({w for s in scores for w in s.warnings})
    if args.json:
        print(json.dumps({
            "scene": scene.name,
            "profile": args.profile or "defaults",
            "gl": gl_info,
            "reference_backend": backends,
            "scores": [s.to_dict() for s in scores],
            "skipped": [sk.to_dict() for sk in skipped],
            "warnings": warnings,
        }, indent=1, allow_nan=False))
    else:
        from .report.html import fmt_backends, fmt_gl

        title = f"{scene.name} (profile {args.profile or 'defaults'}; GL {fmt_gl(gl_info)}; references {fmt_backends(backends)})"
        print(format_table(title, scores, skipped=skipped, order=[(e.name, t.name) for e, t in pairs]))
        for w in warnings:
            print(f"warning: {w}", file=sys.stderr)
    if skipped:
        for line in scoring.summary_lines(skipped, len(scores), what="score"):
            print(line, file=sys.stderr)
        return 1
    return 0


def format_table(title: str, scores, *, skipped=(), order=None) -> str:
    """The score table; a skipped (effect, technique) is a row saying ``skipped`` (its reason goes to stderr)."""
    from .report.html import fmt_flip, fmt_ms, fmt_psnr, fmt_ssim

    head = ("effect", "technique", "SSIM", "PSNR dB", "FLIP", "floor SSIM", "floor PSNR", "settings", "GL ms")
    rows = {
        (s.effect, s.technique): (s.effect, s.technique, fmt_ssim(s.ssim), fmt_psnr(s.psnr), fmt_flip(s.flip), fmt_ssim(s.floor_ssim), fmt_psnr(s.floor_psnr), s.settings_digest, fmt_ms(s.gl_timings.get("total")))
        for s in scores
    }
    for sk in skipped:
        rows[(sk.effect, sk.technique)] = (sk.effect, sk.technique, "skipped", "–", "–", "–", "–", sk.status, "–")
    keys = [k for k in order if k in rows] if order is not None else list(rows)
    body = [rows[k] for k in keys]
    widths = [max(len(str(r[i])) for r in [head, *body]) for i in range(len(head))]

    def line(r):
        return "  ".join(str(c).ljust(w) if i < 2 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()

    out = [title, line(head)] + [line(r) for r in body]
    return "\n".join(out)
