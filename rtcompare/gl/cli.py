"""``rtcompare render``: render a scene with the GL renderer and write every AOV."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..settings import AO_TECHNIQUES, SHADOW_TECHNIQUES

from ..cli_options import add_rig_argument, add_subdiv_level_argument, parse_rig

def register(subparsers) -> None:
    p = subparsers.add_parser(
        "render",
        help="render a scene with the real-time GL renderer",
        description=(
            "Render SCENE (a built-in scene name or a USD file) with the GL renderer and write every AOV "
            "as EXR (linear float), display.png, timings.json (ms per pass: GPU time, or wall time on llvmpipe) and the settings used."
        ),
    )
    p.add_argument("scene", metavar="SCENE", help="built-in scene name or path to a .usd/.usda/.usdc file")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (created if needed)")
    p.add_argument("--shadows", choices=SHADOW_TECHNIQUES, help="shadow technique (default: the profile's)")
    p.add_argument("--ao", choices=AO_TECHNIQUES, help="ambient-occlusion technique (default: the profile's)")
    p.add_argument("--profile", type=Path, metavar="TOML", help="settings profile (TOML); defaults otherwise")
    add_rig_argument(p)
    p.add_argument("--width", type=int, default=512, help="image width in pixels (default 512)")
    p.add_argument("--height", type=int, default=512, help="image height in pixels (default 512)")
    p.add_argument("--supersample", type=int, metavar="K", help="render K×K samples per pixel and box-filter")
    add_subdiv_level_argument(p)
    p.add_argument("--no-warmup", action="store_true",
                   help="time the first frame (by default one untimed frame runs first, so that the timings "
                        "exclude the driver's shader compilation)")
    p.set_defaults(func=run)


#: Largest image side ``rtcompare render`` accepts, in pixels (the renderer's own limit).
MAX_SIDE = 8192
#: Most pixels one render may hold, supersamples included: 4096² pixels are about 5 GB of
#: float frame buffers on llvmpipe (~300 bytes per pixel: G-buffer, lighting, AO, AOVs).
MAX_PIXELS = 4096 * 4096


def check_size(width: int, height: int, supersample: int) -> None:
    """Refuse an image size the renderer cannot hold, before anything is allocated.

    Raises
    ------
    SettingsError
        Naming the option (``--width``, ``--height``, ``--supersample``) and the maximum.
    """
    from ..errors import SettingsError

    for name, v in (("width", width), ("height", height)):
        if not 1 <= v <= MAX_SIDE:
            raise SettingsError(f"--{name} {v}: must be in [1, {MAX_SIDE}] pixels")
    if not 1 <= supersample <= 8:
        raise SettingsError(f"--supersample {supersample}: must be in [1, 8]")
    pixels = width * height * supersample * supersample
    if pixels > MAX_PIXELS:
        ss = f" at --supersample {supersample}" if supersample > 1 else ""
        fix = "lower --width/--height" + (" or --supersample" if supersample > 1 else "")
        raise SettingsError(
            f"--width/--height {width}x{height}{ss}: {pixels} rendered pixels, more than the maximum {MAX_PIXELS} "
            f"(4096x4096, about 5 GB of frame buffers); {fix}"
        )


def run(args: argparse.Namespace) -> int:
    from ..fsutil import output_dir, write_text
    from ..imageio import write_exr, write_png
    from ..scene import load_scene
    from ..settings import RenderSettings
    from .renderer import AOV_NAMES, PASS_NAMES, Renderer

    settings = RenderSettings.load(args.profile) if args.profile else RenderSettings()
    check_size(args.width, args.height, args.supersample if args.supersample is not None else settings.supersample)
    changes = {}
    if args.shadows:
        changes["shadows.technique"] = args.shadows
    if args.ao:
        changes["ao.technique"] = args.ao
    if args.supersample is not None:
        changes["supersample"] = args.supersample
    if changes:
        settings = settings.replace(**changes)
    scene = load_scene(args.scene, rig=parse_rig(args.rig), subdiv_level=args.subdiv_level)
    out: Path = args.out
    # Every file goes to a staging folder first and is renamed into --out only when all
    # are written: a full disk half-way leaves the previous render's files as they were.
    with output_dir(out, option="--out") as stage:
        with Renderer(scene, cache_shadow_maps=False) as renderer:  # time a whole frame
            if not args.no_warmup:
                renderer.render(settings, args.width, args.height)
            result = renderer.render(settings, args.width, args.height)
        for name in AOV_NAMES:
            write_exr(stage / f"{name}.exr", result.aovs[name])
        write_png(stage / "display.png", result.aovs["display"])
        info = {"scene": scene.name, "source": scene.source, "width": args.width, "height": args.height,
                "renderer": result.renderer, "warm": not args.no_warmup, "timings_ms": result.timings, "warnings": list(result.warnings)}
        write_text(stage / "timings.json", json.dumps(info, indent=2) + "\n")
        settings.save(stage / "settings.toml")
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
