"""``rtcompare render``: render a scene with the GL renderer and write every AOV."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..settings import AO_TECHNIQUES, SHADOW_TECHNIQUES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "render",
        help="render a scene with the real-time GL renderer",
        description=(
            "Render SCENE (a built-in scene name or a USD file) with the GL renderer and write every AOV "
            "as EXR (linear float), display.png, timings.json (GPU ms per pass) and the settings used."
        ),
    )
    p.add_argument("scene", metavar="SCENE", help="built-in scene name or path to a .usd/.usda/.usdc file")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (created if needed)")
    p.add_argument("--shadows", choices=SHADOW_TECHNIQUES, help="shadow technique (default: the profile's)")
    p.add_argument("--ao", choices=AO_TECHNIQUES, help="ambient-occlusion technique (default: the profile's)")
    p.add_argument("--profile", type=Path, metavar="TOML", help="settings profile (TOML); defaults otherwise")
    p.add_argument("--width", type=int, default=512, help="image width in pixels (default 512)")
    p.add_argument("--height", type=int, default=512, help="image height in pixels (default 512)")
    p.add_argument("--supersample", type=int, metavar="K", help="render K×K samples per pixel and box-filter")
    p.add_argument("--no-warmup", action="store_true",
                   help="time the first frame (by default one untimed frame runs first, so that the timings "
                        "exclude the driver's shader compilation)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import SettingsError
    from ..fsutil import write_text
    from ..imageio import write_exr, write_png
    from ..scene import load_scene
    from ..settings import RenderSettings
    from .renderer import AOV_NAMES, PASS_NAMES, Renderer

    settings = RenderSettings.load(args.profile) if args.profile else RenderSettings()
    changes = {}
    if args.shadows:
        changes["shadows.technique"] = args.shadows
    if args.ao:
        changes["ao.technique"] = args.ao
    if args.supersample is not None:
        changes["supersample"] = args.supersample
    if changes:
        settings = settings.replace(**changes)
    for name in ("width", "height"):
        v = getattr(args, name)
        if not 1 <= v <= 8192:
            raise SettingsError(f"--{name}: must be in [1, 8192] (got {v})")
    scene = load_scene(args.scene)
    with Renderer(scene, cache_shadow_maps=False) as renderer:  # time a whole frame
        if not args.no_warmup:
            renderer.render(settings, args.width, args.height)
        result = renderer.render(settings, args.width, args.height)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    for name in AOV_NAMES:
        write_exr(out / f"{name}.exr", result.aovs[name])
    write_png(out / "display.png", result.aovs["display"])
    info = {"scene": scene.name, "source": scene.source, "width": args.width, "height": args.height,
            "renderer": result.renderer, "warm": not args.no_warmup, "timings_ms": result.timings, "warnings": list(result.warnings)}
    write_text(out / "timings.json", json.dumps(info, indent=2) + "\n")
    settings.save(out / "settings.toml")
    for w in result.warnings:
        print(f"warning: {w}")
    print(f"{scene.name}: {args.width}x{args.height}, {scene.triangle_count} triangles, {result.renderer}")
    print(format_timings(result.timings, PASS_NAMES))
    print(f"wrote {len(AOV_NAMES)} AOVs, display.png, timings.json, settings.toml to {out}")
    return 0


def format_timings(timings: dict, order) -> str:
    """The per-pass table: one ``pass  ms`` line per pass, then the total."""
    lines = [f"{'pass':<12} {'ms':>9}"]
    for name in order:
        lines.append(f"{name:<12} {timings.get(name, 0.0):9.2f}")
    lines.append(f"{'total':<12} {timings.get('total', 0.0):9.2f}")
    return "\n".join(lines)
