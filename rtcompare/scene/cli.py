"""``rtcompare scenes``: list the built-in scenes, describe any scene.

- ``rtcompare scenes list [--json]``: the built-in scenes (name and path) and
  the shared third-party scenes found (``../shared/scenes`` or
  ``$RTCOMPARE_SHARED_SCENES``).
- ``rtcompare scenes info SCENE [--json]``: meshes, triangle count, materials
  (with the textured inputs), lights (type, radiance, size), camera (vertical
  FOV, clipping range, position), bounds in metres and every loader warning.
  SCENE is a built-in name or a path to a .usd/.usda/.usdc/.usdz file.
"""

from __future__ import annotations

import json

from ..cli_options import add_rig_argument, parse_rig

def register(subparsers) -> None:
    p = subparsers.add_parser("scenes", help="list the built-in scenes or describe a scene", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="scenes_command", metavar="SUBCOMMAND")
    sub.required = True
    lp = sub.add_parser("list", help="built-in scene names and paths, and the shared scenes found")
    lp.add_argument("--json", action="store_true", help="print JSON")
    lp.set_defaults(func=_list)
    ip = sub.add_parser("info", help="meshes, materials, lights, camera, bounds and warnings of a scene")
    ip.add_argument("scene", metavar="SCENE", help="a built-in scene name or a path to a USD file")
    ip.add_argument("--json", action="store_true", help="print JSON")
    add_rig_argument(ip)
    ip.set_defaults(func=_info)


def _list(args) -> int:
    from .builtin import BUILTIN_SCENES, builtin_path, shared_scene_paths, shared_scenes_dir

    builtins = {name: str(builtin_path(name)) for name in BUILTIN_SCENES}
    shared = {name: str(path) for name, path in shared_scene_paths().items()}
    if args.json:
        print(json.dumps({"builtin": builtins, "shared": shared, "shared_dir": str(shared_scenes_dir())}, indent=2))
        return 0
    print("built-in scenes:")
    width = max(len(n) for n in builtins)
    for name, path in builtins.items():
        print(f"  {name:<{width}}  {path}")
    if shared:
        print(f"shared scenes ({shared_scenes_dir()}):")
        for name, path in shared.items():
            print(f"  {name:<{width}}  {path}")
    else:
        print(f"shared scenes: none found under {shared_scenes_dir()}")
    return 0


def _info(args) -> int:
    from .summary import describe, format_text
    from .usd import load_scene

    scene = load_scene(args.scene, rig=parse_rig(args.rig))
    d = describe(scene)
    print(json.dumps(d, indent=2) if args.json else format_text(d))
    return 0
