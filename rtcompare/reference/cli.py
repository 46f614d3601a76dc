"""``rtcompare references build|check``.

``build [SCENE...] [--aov AOV ...] [--spp N] [--force] [--width W --height H]``
    Renders the references of the given scenes (built-in names or USD paths; default:
    every built-in scene and the shared real scenes) and stores them. An up-to-date
    reference is kept unless ``--force``; a stale one is replaced, and the command says
    which and why.
``check [SCENE...]``
    Lists every reference as ok / stale / missing with its floor; exits with status 1
    when any is stale or missing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("references", help="build and check the Mitsuba reference images")
    sub = p.add_subparsers(dest="references_command", metavar="ACTION")
    sub.required = True

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("scenes", nargs="*", metavar="SCENE", help="built-in scene name or USD path (default: all built-in and shared scenes)")
    common.add_argument("--root", type=Path, default=None, help="reference store (default: the repository's references/)")
    common.add_argument("--settings", type=Path, default=None, help="settings profile (TOML); only ao.radius matters to references")

    b = sub.add_parser("build", parents=[common], help="render and store references")
    b.add_argument("--aov", action="append", default=None, help="AOV to build (repeatable; default: all)")
    b.add_argument("--spp", type=int, default=None, help="total samples per pixel (both halves; default: adaptive until the floor target)")
    b.add_argument("--force", action="store_true", help="replace references that are up to date")
    b.add_argument("--width", type=int, default=512)
    b.add_argument("--height", type=int, default=512)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--sampler", default=None, help="multijitter (default), ldsampler, stratified or independent")
    b.add_argument("--time-budget", type=float, default=None, help="seconds per AOV after which the adaptive spp stops growing")
    b.set_defaults(func=_build)

    c = sub.add_parser("check", parents=[common], help="list references as ok / stale / missing")
    c.set_defaults(func=_check)


def _resolve(args) -> tuple[list, object, object]:
    from ..scene import load_scene
    from ..settings import RenderSettings
    from .store import ReferenceStore, repository_references

    settings = RenderSettings.load(args.settings) if args.settings else RenderSettings()
    store = ReferenceStore(args.root if args.root is not None else repository_references())
    names = list(args.scenes)
    shared: dict = {}
    if not names or any(not Path(n).suffix for n in names):
        from ..scene import builtin

        shared = {k: str(v) for k, v in builtin.shared_scene_paths().items()}
        if not names:
            names = list(builtin.BUILTIN_SCENES) + list(shared)
    # Real scenes from ../shared are named by their stem (McUsd) as well as by path.
    scenes = [load_scene(shared.get(n, n)) for n in names]
    return scenes, settings, store


def _build(args) -> int:
    from tqdm import tqdm

    from ..errors import SettingsError
    from .convert import to_mitsuba
    from .render import AOVS, DEFAULT_SAMPLER, render_reference

    aovs = args.aov or list(AOVS)
    for a in aovs:
        if a not in AOVS:
            raise SettingsError(f"--aov: unknown AOV {a!r} (expected one of {', '.join(AOVS)})")
    if args.width < 1 or args.height < 1:
        raise SettingsError("--width/--height: must be positive")
    scenes, settings, store = _resolve(args)
    short = []
    for scene in scenes:
        for w in scene.warnings:
            print(f"{scene.name}: warning: {w}", file=sys.stderr)
        ms = None
        for aov in aovs:
            state, reason = store.check(scene, settings, aov, resolution=(args.width, args.height))
            if state == "ok" and not args.force:
                print(f"{scene.name}/{aov}: ok, kept ({reason}; --force replaces it)")
                continue
            if ms is None:
                ms = to_mitsuba(scene, args.width, args.height)
                for w in ms.warnings:
                    print(f"{scene.name}: warning: {w}", file=sys.stderr)
            with tqdm(desc=f"{scene.name}/{aov}", unit="spp", file=sys.stderr, leave=False, dynamic_ncols=True) as bar:

                def progress(label, n, bar=bar):
                    bar.set_postfix_str(label, refresh=False)
                    bar.update(n)

                res = render_reference(
                    scene, aov, args.width, args.height, settings, spp=args.spp, seed=args.seed,
                    sampler=args.sampler or DEFAULT_SAMPLER, time_budget=args.time_budget,
                    mitsuba_scenes=ms, progress=progress,
                )
            what = store.save(scene, res, settings, force=True)
            met = "" if res.target_met else f"  BELOW TARGET {res.target_db:.0f} dB"
            print(f"{scene.name}/{aov}: {what}: {res.spp} spp, {res.seconds:.1f} s, floor {res.floor_psnr:.1f} dB, SSIM {res.floor_ssim:.5f}{met}")
            if not res.target_met:
                short.append(f"{scene.name}/{aov}")
    if short:
        print(f"below their floor targets: {', '.join(short)}", file=sys.stderr)
    return 0


def _check(args) -> int:
    from .render import AOVS, TARGETS_DB

    scenes, settings, store = _resolve(args)
    bad = 0
    for scene in scenes:
        man = store.manifest(scene.name).get("aovs", {})
        for aov in AOVS:
            state, reason = store.check(scene, settings, aov)
            entry = man.get(aov, {})
            floor = entry.get("floor_psnr")
            info = ""
            if state != "missing" and floor is not None:
                below = "" if float(floor) >= TARGETS_DB[aov] else f" < target {TARGETS_DB[aov]:.0f}"
                info = f"floor {float(floor):.1f} dB{below}, SSIM {float(entry.get('floor_ssim')):.5f}, {entry.get('spp')} spp"
            if state != "ok":
                bad += 1
                info = f"{reason}; rebuild: rtcompare references build {scene.name} --aov {aov}" + (f" ({info})" if info else "")
            print(f"{state:8s} {scene.name}/{aov}  {info}")
    return 1 if bad else 0
