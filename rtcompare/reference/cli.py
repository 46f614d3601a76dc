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
    ``--keep-floor`` aims each adaptive AOV at least at the floor of the reference it
    replaces, so that a rebuild (a new estimator, say) never makes a reference noisier
    than the one the thresholds were derived against.
    ``--scheduler tcp://HOST:8786`` renders every batch half on that Dask scheduler's
    workers, ``--workers N`` on a local cluster of N processes (see
    :mod:`rtcompare.reference.distributed`); the client merges the batches exactly as a
    local build does, and builds the scenes concurrently.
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
import contextlib
import os
import sys
from pathlib import Path

from ..cli_options import add_rig_argument, add_subdiv_level_argument, parse_rig

def register(subparsers) -> None:
    p = subparsers.add_parser("references", help="build and check the Mitsuba reference images")
    sub = p.add_subparsers(dest="references_command", metavar="ACTION")
    sub.required = True

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("scenes", nargs="*", metavar="SCENE", help="built-in scene name or USD path (default: all built-in and shared scenes)")
    common.add_argument("--root", type=Path, default=None, help="reference store (default: the repository's references/)")
    common.add_argument("--settings", type=Path, default=None, help="settings profile (TOML); only ao.radius matters to references")
    add_rig_argument(common)
    add_subdiv_level_argument(common)

    b = sub.add_parser("build", parents=[common], help="render and store references")
    b.add_argument("--aov", action="append", default=None, help="AOV to build (repeatable; default: all)")
    b.add_argument("--spp", type=int, default=None, help="total samples per pixel (both halves; default: adaptive until the floor target)")
    b.add_argument("--force", action="store_true", help="replace references that are up to date")
    b.add_argument("--width", type=int, default=512)
    b.add_argument("--height", type=int, default=512)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--sampler", default=None, help="multijitter (default), ldsampler, stratified or independent")
    b.add_argument("--time-budget", type=float, default=None, help="seconds per AOV after which the adaptive spp stops growing")
    b.add_argument("--keep-floor", action="store_true",
                   help="aim each adaptive AOV at least at the floor of the reference it replaces (a rebuild never gets noisier)")
    b.add_argument("--wait", action="store_true", help="when another process is building a scene, wait for it instead of exiting 2")
    b.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="render on the workers of this Dask scheduler (tcp://HOST:8786); workers need the scene files at the same path")
    b.add_argument("--workers", type=int, default=None, metavar="N", help="render on a local Dask cluster of N worker processes")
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
    scenes = [load_scene(shared.get(n, n), rig=rig, subdiv_level=args.subdiv_level) for n in names]
    for scene, n in zip(scenes, names):
        check_folder_name(scene, store.root)
        _SOURCES[id(scene)] = shared.get(n, n)  # what a Dask worker loads it from
    return scenes, settings, store


_SOURCES: dict[int, str] = {}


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
        if args.scheduler is None and args.workers is None:
            for scene in scenes:
                with store.lock(scene.name, wait=args.wait):
                    _build_scene(args, scene, aovs, settings, store, short)
        else:
            _build_distributed(args, scenes, aovs, settings, store, short)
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
    scheduler, workers = getattr(args, "scheduler", None), getattr(args, "workers", None)
    if scheduler is not None and workers is not None:
        raise SettingsError("--scheduler/--workers: give one (a remote scheduler's workers, or a local cluster of N)")
    if workers is not None and not 1 <= workers <= 256:
        raise SettingsError(f"--workers {workers}: must be in [1, 256] processes")
    if scheduler is not None and "://" not in scheduler:
        raise SettingsError(f"--scheduler {scheduler!r}: expected a Dask scheduler address such as tcp://HOST:8786")


def _build_distributed(args, scenes, aovs, settings, store, short) -> None:
    """Build every scene at once, one client thread each, rendering on Dask workers."""
    from concurrent.futures import ThreadPoolExecutor

    from .distributed import cluster, dask_runner, scene_spec

    from .render import CLIENT_RENDER_LOCK

    # The client's own Mitsuba work (scene conversion, the colour estimator's choice pilot)
    # is not run from two threads at once.
    mitsuba_lock = CLIENT_RENDER_LOCK
    with cluster(args.scheduler, args.workers) as client:

        def one(scene):
            spec = scene_spec(_SOURCES.get(id(scene), scene.source), scene, args.width, args.height,
                              rig=args.rig, subdiv_level=args.subdiv_level)
            with store.lock(scene.name, wait=args.wait):
                _build_scene(args, scene, aovs, settings, store, short,
                             runner=dask_runner(client, spec, settings), mitsuba_lock=mitsuba_lock)

        with ThreadPoolExecutor(max_workers=max(1, len(scenes))) as pool:
            for f in [pool.submit(one, scene) for scene in scenes]:
                f.result()  # the first failure (one line) ends the build


def _build_scene(args, scene, aovs, settings, store, short, *, runner=None, mitsuba_lock=None) -> None:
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
            with mitsuba_lock or contextlib.nullcontext():
                ms = to_mitsuba(scene, args.width, args.height)
            for w in ms.warnings:
                print(f"{scene.name}: warning: {w}", file=sys.stderr)
        target = _kept_floor(store, scene.name, aov) if getattr(args, "keep_floor", False) else None
        # Concurrent distributed builds print one line per AOV instead of progress bars.
        with tqdm(desc=f"{scene.name}/{aov}", unit="spp", file=sys.stderr, leave=False, dynamic_ncols=True, disable=runner is not None) as bar:

            def progress(label, n, bar=bar):
                bar.set_postfix_str(label, refresh=False)
                bar.update(n)

            res = render_reference(
                scene, aov, args.width, args.height, settings, spp=args.spp, seed=args.seed,
                sampler=args.sampler or DEFAULT_SAMPLER, time_budget=args.time_budget,
                mitsuba_scenes=ms, progress=progress, runner=runner, target_db=target,
            )
        what = store.save(scene, res, settings, force=True)
        met = "" if res.target_met else f"  BELOW TARGET {res.target_db:.0f} dB"
        print(f"{scene.name}/{aov}: {what}: {res.spp} spp, {res.seconds:.1f} s, floor {res.floor_psnr:.1f} dB, SSIM {res.floor_ssim:.5f}{met}")
        if not res.target_met:
            short.append(f"{scene.name}/{aov}")


def _kept_floor(store, scene_name: str, aov: str) -> float | None:
    """``--keep-floor``: the stored AOV's floor when it is above the AOV's default target."""
    import math

    from ..errors import ReferenceStoreError
    from .render import TARGETS_DB

    try:
        floor = store.manifest(scene_name).get("aovs", {}).get(aov, {}).get("floor_psnr")
        floor = float(floor)
    except (ReferenceStoreError, TypeError, ValueError, AttributeError):
        return None
    return floor if math.isfinite(floor) and floor > TARGETS_DB[aov] else None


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
