"""``rtcompare references build|check``.

``build [SCENE...] [--aov AOV ...] [--spp N] [--force] [--width W --height H]``
    Renders the references of the given scenes (built-in names or USD paths; default:
    every built-in scene and the shared real scenes) and stores them. An up-to-date
    reference is kept unless ``--force``; a stale one is replaced, and the command says
    which and why.
    Each scene is built under its lock (``<scene>/.lock``): a second build of the same
    scene exits 2 naming the holder, or queues behind it with ``--wait``. Each AOV is
    committed as soon as it is rendered, so a build that is interrupted (Ctrl-C, a kill)
    keeps the previous images of the AOV it was on and every AOV it finished; running the
    same command again resumes with what is still stale.
``check [SCENE...]``
    Lists every reference as ok / stale / corrupt / missing with its floor, and warns when
    the running Mitsuba or usd-core differs from the one that built it; exits with status 1
    when any is not ok.
``rekey [SCENE...]``
    Gives references whose images are still right the current key without re-rendering
    (see :meth:`rtcompare.reference.store.ReferenceStore.rekey`): a format-1 manifest, or
    a scene file re-saved without changing the scene.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..cli_options import add_rig_argument, parse_rig

def register(subparsers) -> None:
    p = subparsers.add_parser("references", help="build and check the Mitsuba reference images")
    sub = p.add_subparsers(dest="references_command", metavar="ACTION")
    sub.required = True

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("scenes", nargs="*", metavar="SCENE", help="built-in scene name or USD path (default: all built-in and shared scenes)")
    common.add_argument("--root", type=Path, default=None, help="reference store (default: the repository's references/)")
    common.add_argument("--settings", type=Path, default=None, help="settings profile (TOML); only ao.radius matters to references")
    add_rig_argument(common)

    b = sub.add_parser("build", parents=[common], help="render and store references")
    b.add_argument("--aov", action="append", default=None, help="AOV to build (repeatable; default: all)")
    b.add_argument("--spp", type=int, default=None, help="total samples per pixel (both halves; default: adaptive until the floor target)")
    b.add_argument("--force", action="store_true", help="replace references that are up to date")
    b.add_argument("--width", type=int, default=512)
    b.add_argument("--height", type=int, default=512)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--sampler", default=None, help="multijitter (default), ldsampler, stratified or independent")
    b.add_argument("--time-budget", type=float, default=None, help="seconds per AOV after which the adaptive spp stops growing")
    b.add_argument("--wait", action="store_true", help="when another process is building a scene, wait for it instead of exiting 2")
    b.set_defaults(func=_build)

    c = sub.add_parser("check", parents=[common], help="list references as ok / stale / corrupt / missing")
    c.set_defaults(func=_check)

    r = sub.add_parser(
        "rekey", parents=[common],
        help="give references whose images are still right the current key (no re-render)",
        description=(
            "Re-key references without re-rendering them, when their files match their checksums and "
            "the scene they were rendered for is the current one: for a format-1 manifest, its hash is "
            "reproduced under one of the OpenBLAS kernels this CPU runs; for format 2, the stored "
            "fingerprint of the derived scene matches within tolerance."
        ),
    )
    r.set_defaults(func=_rekey)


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
    rig = parse_rig(args.rig)
    scenes = [load_scene(shared.get(n, n), rig=rig) for n in names]
    for scene in scenes:
        check_folder_name(scene, store.root)
    return scenes, settings, store


def check_folder_name(scene, root) -> None:
    """A scene's references live in ``ROOT/<scene.name>/``: the name must be one plain folder name.

    A file called ``...usda`` is a scene named ``..`` (its stem), whose references would
    land beside the store instead of in it.

    Raises
    ------
    SceneError
        The name is empty, ``.``/``..``, or holds a path separator or a NUL.
    """
    from ..errors import SceneError

    name = scene.name
    if name in ("", ".", "..") or "/" in name or os.sep in name or "\0" in name:
        raise SceneError(
            f"{scene.source or name}: scene name {name!r} (the file's stem) cannot name a reference folder "
            f"under {root}; rename the file"
        )


def _build(args) -> int:
    from ..errors import SettingsError
    from ..fsutil import probe_output_dir
    from .render import AOVS

    aovs = args.aov or list(AOVS)
    for a in aovs:
        if a not in AOVS:
            raise SettingsError(f"--aov: unknown AOV {a!r} (expected one of {', '.join(AOVS)})")
    if args.width < 1 or args.height < 1:
        raise SettingsError("--width/--height: must be positive")
    check_build_options(args)
    scenes, settings, store = _resolve(args)
    probe_output_dir(store.root, "--root")  # before any rendering
    if args.force or any(store.check(scene, settings, aov, resolution=(args.width, args.height))[0] != "ok"
                         for scene in scenes for aov in aovs):
        # Fail on a missing libLLVM or a bad variant now, before a scene's lock and
        # folder are created for a build that cannot start.
        from .backend import init_mitsuba

        init_mitsuba()
    short = []
    try:
        for scene in scenes:
            with store.lock(scene.name, wait=args.wait):
                _build_scene(args, scene, aovs, settings, store, short)
    except KeyboardInterrupt:
        print("rtcompare: interrupted; the AOVs finished so far are kept, the one in progress keeps its previous images; "
              "run the same command again to resume", file=sys.stderr)
        return 130
    if short:
        print(f"below their floor targets: {', '.join(short)}", file=sys.stderr)
    return 0


def check_build_options(args) -> None:
    """Refuse build options that would fail (or allocate too much) only once rendering has begun.

    Raises
    ------
    SettingsError
        Naming the option and what it must be.
    """
    from ..errors import SettingsError
    from ..gl.cli import MAX_PIXELS, MAX_SIDE
    from .render import SAMPLERS

    for name in ("width", "height"):
        v = getattr(args, name)
        if not 1 <= v <= MAX_SIDE:
            raise SettingsError(f"--{name} {v}: must be in [1, {MAX_SIDE}] pixels")
    if args.width * args.height > MAX_PIXELS:
        raise SettingsError(f"--width/--height {args.width}x{args.height}: more than the maximum {MAX_PIXELS} pixels (4096x4096); lower them")
    if args.spp is not None and args.spp < 2:
        raise SettingsError(f"--spp {args.spp}: must be >= 2 (the estimate is rendered in two independent halves)")
    if args.sampler is not None and args.sampler not in SAMPLERS:
        raise SettingsError(f"--sampler {args.sampler!r}: unknown sampler (expected one of {', '.join(SAMPLERS)})")
    if not 0 <= args.seed < 2**31:
        raise SettingsError(f"--seed {args.seed}: must be in [0, 2^31)")
    if args.time_budget is not None and not args.time_budget > 0:
        raise SettingsError(f"--time-budget {args.time_budget:g}: must be > 0 seconds")


def _build_scene(args, scene, aovs, settings, store, short) -> None:
    from tqdm import tqdm

    from .convert import to_mitsuba
    from .render import DEFAULT_SAMPLER, render_reference

    recovered = store.recover(scene.name)
    if recovered:
        print(f"{scene.name}: an interrupted update was {recovered}", file=sys.stderr)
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


def _check(args) -> int:
    from ..errors import ReferenceStoreError
    from .render import AOVS, TARGETS_DB

    scenes, settings, store = _resolve(args)
    bad = 0
    warnings = []
    for scene in scenes:
        recovered = store.recover(scene.name)
        if recovered:
            print(f"{scene.name}: an interrupted update was {recovered}", file=sys.stderr)
        try:
            man = store.manifest(scene.name).get("aovs", {})
        except ReferenceStoreError:  # a corrupt manifest: check() reports it per AOV
            man = {}
        for aov in AOVS:
            state, reason = store.check(scene, settings, aov)
            if state != "missing" and man:
                warnings.extend(store.version_warnings(scene.name, aov))
            entry = man.get(aov, {})
            floor = entry.get("floor_psnr")
            info = ""
            if state != "missing" and floor is not None:
                below = "" if float(floor) >= TARGETS_DB[aov] else f" < target {TARGETS_DB[aov]:.0f}"
                info = f"floor {float(floor):.1f} dB{below}, SSIM {float(entry.get('floor_ssim')):.5f}, {entry.get('spp')} spp"
            if state != "ok":
                bad += 1
                fix = f"rtcompare references build {scene.name} --aov {aov}" + (" --force" if state == "corrupt" else "")
                info = f"{reason}; rebuild: {fix}" + (f" ({info})" if info else "")
            print(f"{state:8s} {scene.name}/{aov}  {info}")
    for w in warnings:
        print(f"warning: {w} (images may differ slightly; the floors say by how much it could matter)", file=sys.stderr)
    return 1 if bad else 0


def _rekey(args) -> int:
    from .migrate import legacy_hashes

    scenes, settings, store = _resolve(args)
    failed = 0
    for scene in scenes:
        man = store.manifest(scene.name)
        legacy = legacy_hashes(scene.source) if man and int(man.get("format", 1)) < 2 and scene.source else {}
        for aov, what, done in store.rekey(scene, settings, legacy_hashes=legacy):
            print(f"{scene.name}/{aov}: {what}")
            failed += what.startswith("not re-keyed")
    return 1 if failed else 0
