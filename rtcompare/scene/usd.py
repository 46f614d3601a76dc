"""USD stage → :class:`~rtcompare.scene.model.Scene`.

The loader walks the *composed* stage (references, payloads, variants and
instancing are USD's job; instance proxies are traversed), and converts
everything into the neutral model: world space, metres, right-handed, +Y up.

Conventions and choices (what a user may want to know):

- Time: every attribute is read at ``Usd.TimeCode.EarliestTime()`` (the default
  value, or the first time sample when only samples are authored).
- Units and axes: the stage's ``metersPerUnit`` scales and its ``upAxis = Z``
  rotates (-90° about X) every transform, so points, light sizes, clipping
  ranges and bounds come out in Y-up metres.
- Meshes: polygons are fan-triangulated (faces in ``holeIndices`` dropped); a
  mesh whose faces all have zero area is skipped (an error when nothing else is
  left); out-of-range or negative indices, NaN/inf points, normals or
  transforms are errors naming the prim;
  ``orientation = leftHanded`` and a
  negative-determinant world transform each reverse the winding (both cancel),
  so triangles are counter-clockwise around their geometric normals. Primvars
  ``normals`` (or the ``normals`` attribute) and ``st`` are read with constant,
  uniform, vertex, varying and faceVarying interpolation, indexed or not. Where
  every attribute is per point the points stay shared; otherwise the mesh is
  expanded to one vertex per triangle corner. Without authored normals,
  area-weighted smooth vertex normals are computed.
- Subdivision surfaces (``subdivisionScheme`` catmullClark, USD's default when
  unauthored, loop and bilinear) are refined ``subdiv_level`` times
  (:mod:`rtcompare.scene.subdivision`: creases, corners, ``interpolateBoundary``;
  texture coordinates linear inside each face) before triangulation; their authored
  normals are ignored, as USD specifies for subdivision surfaces, and smooth normals
  computed on the refined mesh. ``subdiv_level = 0`` keeps the cage (with a warning).
  The level is part of the scene's key only when the stage has a subdivided mesh.
- PointInstancers: every gprim under a prototype becomes one :class:`Mesh` in its own
  space with ``instances`` = the world transforms of its copies
  (``ComputeInstanceTransformsAtTime`` with the prototype root's transform: positions,
  orientations, scales; ``invisibleIds``/``inactiveIds`` dropped; nested instancers
  multiply), so both renderers store it once. Prototypes keep their own transforms and
  materials and are never drawn in place; lights and cameras in prototypes are skipped
  with a warning; velocities are ignored (every attribute is read at one time).
- Implicit Cube, Sphere, Cylinder, Cone, Capsule and Plane are tessellated by
  :mod:`rtcompare.scene.shapes`.
- Only ``default`` and ``render`` purposes are loaded; invisible prims and their
  descendants are skipped.
- Materials: UsdPreviewSurface inputs, each a constant or a UsdUVTexture (see
  :mod:`rtcompare.scene.textures`). A texture that is missing or unreadable gives
  a warning and the input's fallback: the texture node's authored ``fallback``,
  else the surface input's authored value, else UsdPreviewSurface's default (a
  missing normal map means no normal map). Gprims without a material use their
  constant ``displayColor`` when authored (a varying one becomes per-vertex colour on a
  white material), else the UsdPreviewSurface defaults. A ``UsdPrimvarReader_float3``
  (float4, float) feeding ``diffuseColor`` — or a MaterialX ``geompropvalue`` feeding the
  base colour — reads its primvar (any interpolation) into :attr:`Mesh.colors`, which
  replaces the constant diffuse colour (the material's factor becomes white); a gprim
  without that primvar gets the reader's ``fallback`` with a warning naming the prim.
  Material bindings on ``GeomSubset`` s split a mesh into one :class:`Mesh` per
  material. A NaN or infinite constant input is an error naming the material. A
  texture with a side over 2048 texels is reduced while decoded, with a warning
  (:data:`rtcompare.scene.textures.MAX_TEXTURE_SIZE`).
- Lights: radiance = color × intensity × 2^exposure (× the blackbody colour
  when ``enableColorTemperature``), divided by the world-space area when
  ``normalize`` is on. A negative or non-finite intensity, colour or exposure is
  an error, and so is a light of no size: a SphereLight or DiskLight of radius
  <= 0, a RectLight of width or height <= 0. Their radiance is per unit area, so
  a zero-size light emits nothing (I = L·π·r² for a sphere); turning it into a
  point light would need a radius the author never gave (a point light is a small
  radius with ``treatAsPoint``). DistantLight irradiance is radiance × π·sin²(angle/2), or
  the intensity itself when normalized (and, with a warning, for an
  un-normalized light of angle 0); the angle must be in [0°, 180°]. A second DomeLight, unknown light types,
  mesh lights (loaded as plain geometry) and shaping (cone < 180°) give warnings.
- Camera: the one named by ``customLayerData.cameraSettings.boundCamera``, else
  the first Camera prim, else a camera framing the scene's bounds (warning). A
  camera inside a closed mesh (every ray from the eye hits a back face) is a
  warning, not an error: an interior built as a closed box around the camera is a
  legitimate scene, but a camera that slipped into a solid renders its dark inside.
  ``Camera.exposure`` is the camera's ``exposure`` attribute (stops) when
  authored, else 0; the photographic ``exposure:iso/time/fStop/responsivity``
  attributes are ignored with a warning.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ImageFileError, SceneError
from . import geometry, shapes
from .builtin import USD_SUFFIXES, resolve_scene_path, scene_name
from .model import (
    Camera,
    DiskLight,
    DistantLight,
    DomeLight,
    Material,
    Mesh,
    RectLight,
    Scene,
    SphereLight,
    Texture,
)
from .textures import TextureCache, canonical_color_space
from .provenance import stage_provenance
from . import subdivision

# --subdiv-level's default and bound live with the option (one place, no numpy import there).
from ..cli_options import DEFAULT_SUBDIV_LEVEL, parse_subdiv_level  # noqa: E402

# UsdPreviewSurface inputs → (Material field, kind, UsdPreviewSurface default).
_SURFACE_INPUTS = {
    "diffuseColor": ("diffuse_color", "color", (0.18, 0.18, 0.18)),
    "emissiveColor": ("emissive_color", "color", (0.0, 0.0, 0.0)),
    "specularColor": ("specular_color", "color", (0.0, 0.0, 0.0)),
    "metallic": ("metallic", "float", 0.0),
    "roughness": ("roughness", "float", 0.5),
    "opacity": ("opacity", "float", 1.0),
    "normal": ("normal", "normal", None),
}
_WRAP = {"repeat": "repeat", "clamp": "clamp", "mirror": "mirror", "black": "black", "useMetadata": "repeat"}
_DEFAULT_MATERIAL = "<default>"
_DEFAULT_DIFFUSE = (0.18, 0.18, 0.18)  # UsdPreviewSurface's diffuseColor default
#: A material-less gprim with a non-constant displayColor: white, times the per-vertex colours.
_DISPLAY_COLOR_MATERIAL = "<displayColor primvar>"
#: Primvar readers whose value can be a diffuse colour (a float is replicated, a float4 drops w).
_COLOR_READERS = ("UsdPrimvarReader_float3", "UsdPrimvarReader_float4", "UsdPrimvarReader_float",
                  "UsdPrimvarReader_color3", "UsdPrimvarReader_color4")


def _pxr():
    try:
        from pxr import Ar, Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdShade, UsdUtils  # noqa: F401
    except ImportError as exc:  # pragma: no cover - usd-core is a hard dependency
        raise SceneError(f"the USD Python bindings are not installed ({exc}); pip install usd-core") from None
    import pxr

    return pxr


def _tf_message(exc: Exception) -> str:
    """The most specific message of a (multi-line) ``Tf.ErrorException`` on one line."""
    text = str(exc)
    msgs = re.findall(r" : '(.*?)'(?=\s*(?:\n\tError in|$))", text, flags=re.S)
    msg = msgs[0] if msgs else text
    return " ".join(msg.split())


def _matrix(gf_matrix) -> np.ndarray:
    """Gf.Matrix4d (row vectors) → (4, 4) float64 acting on column vectors."""
    return np.array(gf_matrix, dtype=np.float64).reshape(4, 4).T


def stage_to_world(up_axis: str, meters_per_unit: float) -> np.ndarray:
    """(4, 4) correction from stage coordinates to Y-up metres."""
    m = np.eye(4) * meters_per_unit
    m[3, 3] = 1.0
    if up_axis == "Z":
        rot = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])
        m = rot @ m
    return m


@dataclass
class _Context:
    stage: object
    path: Path
    time: object
    xf_cache: object
    correction: np.ndarray
    textures: TextureCache
    warnings: list[str] = field(default_factory=list)
    materials: dict[str, int] = field(default_factory=dict)
    material_prims: list = field(default_factory=list)  # (key, prim or display colour)
    double_sided: set[str] = field(default_factory=set)
    assets: set[str] = field(default_factory=set)  # resolved texture files (for the key)
    mtlx_documents: dict = field(default_factory=dict)  # stage prim path -> (.mtlx file, document prim)
    missing_assets: set[str] = field(default_factory=set)  # authored ones that did not resolve
    subdiv_level: int = DEFAULT_SUBDIV_LEVEL
    subdiv_normals_ignored: list[str] = field(default_factory=list)  # prims whose authored normals were dropped
    color_readers: dict = field(default_factory=dict)  # material key -> (primvar name, fallback rgb) feeding its diffuse colour

    def asset_texture(self, path, **kw):
        """A decoded texture whose file's bytes become part of the scene's key."""
        self.assets.add(path)
        return self.textures.texture(path, **kw)

    def warn(self, msg: str) -> None:
        if msg not in self.warnings:
            self.warnings.append(msg)

    def world(self, prim) -> np.ndarray:
        return self.correction @ _matrix(self.xf_cache.GetLocalToWorldTransform(prim))

    def get(self, attr, default=None):
        if not attr or not attr.HasValue():
            return default
        v = attr.Get(self.time)
        return default if v is None else v


# --------------------------------------------------------------------------- entry point


def load_scene(
    path_or_name: str | os.PathLike,
    *,
    texture_cache: TextureCache | None = None,
    rig: str = "auto",
    subdiv_level: int = DEFAULT_SUBDIV_LEVEL,
) -> Scene:
    """Load a built-in scene by name, or a USD file (.usd/.usda/.usdc/.usdz) by path.

    Parameters
    ----------
    path_or_name : str or path-like
        A name from :data:`rtcompare.scene.builtin.BUILTIN_SCENES` or a path.
    texture_cache : TextureCache, optional
        Share decoded images between several loads.
    rig : {"auto", "none"} or str
        The evaluation rig (:mod:`rtcompare.scene.rig`): ``"auto"`` adds a key light to a
        stage without lights and a ground under an asset that has none; ``"none"`` adds
        nothing; a USD layer's path composes that layer over the asset.
    subdiv_level : int
        Uniform refinement steps for subdivision surfaces (0 = the cage).

    Returns
    -------
    Scene
        ``Scene.name`` is the built-in name or the file's stem; ``warnings`` lists
        everything skipped or replaced.

    Raises
    ------
    SceneError
        The file is missing, not USD, malformed, has no renderable geometry, or
        a prim holds NaN/inf points (the message names the file or the prim).
    """
    from . import rig as rig_mod

    subdiv_level = parse_subdiv_level(subdiv_level)
    path = resolve_scene_path(path_or_name)
    rig = rig_mod.parse_rig(str(rig))
    pxr = _pxr()
    # USD's own warnings (unresolved references, bad metadata...) are collected
    # into Scene.warnings instead of being printed to stderr.
    delegate = pxr.UsdUtils.CoalescingDiagnosticDelegate()
    try:
        scene = _load(pxr, path, scene_name(path_or_name), texture_cache, delegate,
                      rig_layer=None if rig in rig_mod.RIG_MODES else Path(rig), subdiv_level=subdiv_level)
    finally:
        del delegate
    args: list[str] = []
    if rig != "auto":
        args += ["--rig", rig if rig in rig_mod.RIG_MODES else str(Path(rig).resolve())]
    if subdiv_level != DEFAULT_SUBDIV_LEVEL:
        args += ["--subdiv-level", str(subdiv_level)]
    if args:
        scene = dataclasses.replace(scene, load_args=tuple(args))
    return rig_mod.apply_auto_rig(scene) if rig == "auto" else scene


def _usd_diagnostics(delegate) -> list[str]:
    out = []
    for diag in delegate.TakeUncoalescedDiagnostics():
        text = " ".join(str(diag.commentary).split())
        # Drop the "(instantiating stage on stage @...@ <0x...>)" tail: it holds a pointer.
        text = re.sub(r"\s*\(instantiating stage on stage @[^@]*@ <0x[0-9a-f]+>\)", "", text)
        if text:
            out.append(f"USD: {text}")
    return out


def _load(pxr, path: Path, name: str, texture_cache, delegate, rig_layer: Path | None = None,
          subdiv_level: int = DEFAULT_SUBDIV_LEVEL) -> Scene:
    Usd, UsdGeom, Tf, Sdf = pxr.Usd, pxr.UsdGeom, pxr.Tf, pxr.Sdf
    if path.suffix.lower() not in USD_SUFFIXES:
        raise SceneError(f"{path}: not a USD file (expected {', '.join(USD_SUFFIXES)})")
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise SceneError(f"{path}: cannot open as USD: {_tf_message(exc)}") from None
    if stage is None:
        raise SceneError(f"{path}: cannot open as USD")
    rig = None
    if rig_layer is not None:
        try:
            rig = Sdf.Layer.FindOrOpen(str(rig_layer.resolve()))
        except Tf.ErrorException as exc:
            raise SceneError(f"--rig {rig_layer}: cannot open as USD: {_tf_message(exc)}") from None
        if rig is None:
            raise SceneError(f"--rig {rig_layer}: cannot open as USD")
        # A sublayer of the session layer: stronger than anything the asset says.
        stage.GetSessionLayer().subLayerPaths.append(rig.identifier)
    up = UsdGeom.GetStageUpAxis(stage)
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    if up not in ("Y", "Z"):
        raise SceneError(f"{path}: unsupported upAxis {up!r} (expected \"Y\" or \"Z\")")
    if not (mpu > 0 and math.isfinite(mpu)):
        raise SceneError(f"{path}: metersPerUnit must be a positive number of metres, got {mpu:g}")
    time = Usd.TimeCode.EarliestTime()
    ctx = _Context(
        stage=stage,
        path=path,
        time=time,
        xf_cache=UsdGeom.XformCache(time),
        correction=stage_to_world(up, mpu),
        textures=texture_cache if texture_cache is not None else TextureCache(),
        subdiv_level=subdiv_level,
    )
    from . import materialx

    ctx.mtlx_documents = materialx.find_documents(stage, pxr)
    meshes: list[Mesh] = []
    lights: list = []
    cameras: list = []
    subdiv: list[str] = []
    instancers: list[str] = []
    def from_rig(prim) -> bool:
        spec = rig.GetPrimAtPath(prim.GetPath()) if rig is not None else None
        return bool(spec) and spec.specifier == Sdf.SpecifierDef

    rig_parts: list[str] = []
    for prim in _renderable_prims(ctx):
        if rig is not None and from_rig(prim):
            kind = "camera" if prim.IsA(UsdGeom.Camera) else "light" if _is_light(pxr, prim) else "geometry"
            rig_parts.append(f"{kind} {prim.GetPath()} (from {rig_layer.name})")
        if prim.IsA(UsdGeom.Camera):
            cameras.append(prim)
        elif prim.IsA(UsdGeom.PointInstancer):
            instancers.append(str(prim.GetPath()))
            meshes.extend(_point_instancer(ctx, pxr, prim, ctx.world(prim)[None], subdiv))
        elif prim.IsA(UsdGeom.Gprim):
            if prim.HasAPI(pxr.UsdLux.LightAPI):
                ctx.warn(f"prim {prim.GetPath()}: mesh lights are not supported; loaded as geometry without emission")
            if prim.IsA(UsdGeom.Mesh):
                meshes.extend(_mesh(ctx, pxr, prim, subdiv))
            else:
                meshes.extend(_implicit(ctx, pxr, prim))
        elif _is_light(pxr, prim):
            light = _light(ctx, pxr, prim)
            if light is not None:
                lights.append(light)
    if ctx.subdiv_normals_ignored:
        first, n = ctx.subdiv_normals_ignored[0], len(ctx.subdiv_normals_ignored)
        ctx.warn(
            f"prim {first}{f' and {n - 1} more' if n > 1 else ''}: authored normals ignored on subdivision surfaces "
            "(as USD specifies; author subdivisionScheme = \"none\" to keep them); computed on the refined mesh"
        )
    if subdiv and ctx.subdiv_level == 0:
        ctx.warn(
            f"{len(subdiv)} mesh(es) use a subdivision scheme ({subdiv[0]}{', ...' if len(subdiv) > 1 else ''}); "
            "rendered as their polygonal cage (--subdiv-level 0)"
        )
    meshes = [m for m in meshes if m.triangle_count > 0]
    flat = [m.name for m in meshes if not geometry.has_area(m.positions, m.indices)]
    if flat:
        # Nothing to rasterize or hit; a mesh of only degenerate triangles is dropped.
        meshes = [m for m in meshes if geometry.has_area(m.positions, m.indices)]
        if meshes:
            ctx.warn(f"prim {flat[0]}{f' and {len(flat) - 1} more' if len(flat) > 1 else ''}: every face has zero area; skipped")
    if not meshes:
        why = f"prim {flat[0]}: every face has zero area" if flat else "no visible Mesh or implicit prim with triangles"
        raise SceneError(f"{path}: no renderable geometry ({why}); add a mesh with faces of non-zero area")
    domes = [l for l in lights if isinstance(l, DomeLight)]
    if len(domes) > 1:
        ctx.warn(f"{len(domes)} DomeLights; only {domes[0].name} is used")
        lights = [l for l in lights if not isinstance(l, DomeLight) or l is domes[0]]
    if not lights:
        ctx.warn("no lights in the stage")
    materials = _build_materials(ctx, pxr)
    mtlx_read = any(isinstance(src, _MtlxSource) for _, src in ctx.material_prims)
    for w in _usd_diagnostics(delegate):
        # usd-core cannot compose .mtlx; when the materialx package read them, that is no news.
        if mtlx_read and "Cannot determine file format for @" in w and ".mtlx" in w:
            continue
        ctx.warn(w)
    bounds = np.stack([np.min([m.bounds[0] for m in meshes], axis=0), np.max([m.bounds[1] for m in meshes], axis=0)])
    # The rig's own camera wins over the asset's.
    cameras = [c for c in cameras if from_rig(c)] + [c for c in cameras if not from_rig(c)]
    camera = _camera(ctx, pxr, cameras, bounds, prefer_listed=rig is not None and any(from_rig(c) for c in cameras))
    for m in meshes:
        if m.instances is not None:
            continue  # (instanced copies: their winding is per copy; not checked)
        if geometry.encloses(m.positions, m.indices, camera.position):
            ctx.warn(
                f"camera {camera.name} is inside the closed mesh {m.name} (rays from the eye hit its back faces in every "
                "direction): the image shows only its inside, and lights outside it are blocked"
            )
    return Scene(
        name=name,
        meshes=tuple(meshes),
        materials=tuple(materials),
        lights=tuple(lights),
        camera=camera,
        source=str(path),
        warnings=tuple(ctx.warnings),
        meters_per_unit=mpu,
        up_axis=up,
        # The subdivision level changes only subdivided meshes and PointInstancers were skipped
        # before version 1 of their loading: each is recorded only when the stage has one, so
        # the keys of other stages (every committed one) stay what they were.
        provenance=stage_provenance(stage, path, ctx.assets, ctx.missing_assets,
                                    options=_options(rig is not None, ctx.subdiv_level if subdiv else None, bool(instancers))),
        rig=tuple(rig_parts),
    )


#: Version of PointInstancer loading, in the key of stages that have one (0: skipped).
POINT_INSTANCER_VERSION = 1


def _options(rig_layer: bool, subdiv_level: int | None, instancers: bool = False) -> dict | None:
    """Loader options for the key (None when none applies)."""
    out = {}
    if rig_layer:
        out["rig"] = "layer"
    if subdiv_level is not None:
        out["subdiv_level"] = subdiv_level
    if instancers:
        out["point_instancer"] = POINT_INSTANCER_VERSION
    return out or None


def _renderable_prims(ctx: _Context):
    """Prims to convert, skipping invisible subtrees and proxy/guide purposes."""
    pxr = _pxr()
    Usd, UsdGeom = pxr.Usd, pxr.UsdGeom
    it = iter(Usd.PrimRange(ctx.stage.GetPseudoRoot(), Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)))
    for prim in it:
        if prim.IsA(UsdGeom.Imageable):
            img = UsdGeom.Imageable(prim)
            if ctx.get(img.GetVisibilityAttr(), "inherited") == "invisible":
                it.PruneChildren()
                continue
            purpose = ctx.get(img.GetPurposeAttr(), "default")
            if purpose not in ("default", "render"):
                it.PruneChildren()
                continue
        if prim.IsA(UsdGeom.PointInstancer):
            # Its prototypes (usually its children) exist only as instances: they are
            # loaded by _point_instancer, never drawn in place.
            it.PruneChildren()
        yield prim


# --------------------------------------------------------------------------- geometry


def _material_key(ctx: _Context, pxr, prim, material_prim=None) -> int:
    """Index of the material bound to ``prim`` (registering it on first use)."""
    UsdShade, UsdGeom = pxr.UsdShade, pxr.UsdGeom
    if material_prim is None:
        mat, _rel = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(UsdShade.Tokens.full)
        material_prim = mat.GetPrim() if mat else None
    mtlx = None if (material_prim is not None and material_prim.IsValid()) else _mtlx_binding(ctx, pxr, prim)
    if material_prim is not None and material_prim.IsValid():
        key = str(material_prim.GetPath())
        src = material_prim
    elif mtlx is not None:
        key, src = mtlx
    else:
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
        color = None
        if pv and pv.HasAuthoredValue() and pv.GetInterpolation() == "constant":
            v = pv.ComputeFlattened(ctx.time)
            if v is not None and len(v):
                color = tuple(round(float(x), 6) for x in v[0])
        if color is not None:
            key, src = f"<displayColor {color[0]:g} {color[1]:g} {color[2]:g}>", color
        elif pv and pv.HasAuthoredValue():
            # Hydra's fallback surface shows a varying displayColor per vertex.
            key, src = _DISPLAY_COLOR_MATERIAL, (1.0, 1.0, 1.0)
            ctx.color_readers[key] = ("displayColor", _DEFAULT_DIFFUSE)
        else:
            key, src = _DEFAULT_MATERIAL, None
    if key not in ctx.materials:
        ctx.materials[key] = len(ctx.material_prims)
        ctx.material_prims.append((key, src))
        reader = _color_reader(ctx, pxr, key, src)
        if reader is not None:
            ctx.color_readers[key] = reader
    return ctx.materials[key]


def _color_reader(ctx: _Context, pxr, key: str, src):
    """(primvar name, fallback rgb) when material ``src``'s diffuse colour reads a primvar, else None.

    UsdPreviewSurface: ``diffuseColor`` connected to a ``UsdPrimvarReader_float3`` (or
    float4/float); the reader's value replaces the constant, and its ``fallback`` (default 0)
    stands in on gprims without the primvar. MaterialX: ``base_color`` reading a
    ``geompropvalue`` node (see :func:`rtcompare.scene.materialx.color_primvar`).
    """
    if isinstance(src, _MtlxSource):
        from . import materialx

        return materialx.color_primvar(src.documents, src.name)
    if src is None or isinstance(src, tuple):
        return None
    mat = pxr.UsdShade.Material(src)
    shader = mat.ComputeSurfaceSource()[0] if mat else None
    if not shader or (shader.GetIdAttr().Get() or "") != "UsdPreviewSurface":
        return None
    inp = shader.GetInput("diffuseColor")
    conn = _connected_output(pxr, inp) if inp else None
    if conn is None:
        return None
    reader = conn[0]
    if (reader.GetIdAttr().Get() or "") not in _COLOR_READERS:
        return None
    name = _input_value(ctx, reader.GetInput("varname"))
    if not name:
        ctx.warn(f"material {key}: {reader.GetPath()} has no varname; its fallback colour is used")
    fb = _input_value(ctx, reader.GetInput("fallback"))
    fallback = _as_kind(fb, "color") if fb is not None else (0.0, 0.0, 0.0)
    return (str(name) if name else "", tuple(float(x) for x in fallback))


def _check_finite(ctx: _Context, prim, name: str, arr: np.ndarray) -> None:
    if arr.size and not np.isfinite(arr).all():
        raise SceneError(f"{ctx.path}: prim {prim.GetPath()}: {name} contain NaN or inf")


def _primvar(ctx: _Context, pxr, prim, name: str, n_points: int, n_faces: int, n_corners: int, warn_missing=False):
    """(values (K, D) float64, interpolation) for a primvar, flattened; None when absent or unusable."""
    api = pxr.UsdGeom.PrimvarsAPI(prim)
    pv = api.GetPrimvar(name)
    if not pv or not pv.HasAuthoredValue():
        return None
    try:
        values = pv.ComputeFlattened(ctx.time)
    except Exception as exc:  # pxr raises Tf.ErrorException for out-of-range indices
        ctx.warn(f"prim {prim.GetPath()}: primvar {name} is malformed ({_tf_message(exc)}); ignored")
        return None
    if values is None:
        return None
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    interp = pv.GetInterpolation()
    want = {"constant": 1, "uniform": n_faces, "vertex": n_points, "varying": n_points, "faceVarying": n_corners}.get(interp)
    if want is None:
        ctx.warn(f"prim {prim.GetPath()}: primvar {name} has unknown interpolation {interp!r}; ignored")
        return None
    if len(values) < want:
        ctx.warn(f"prim {prim.GetPath()}: primvar {name} has {len(values)} values, {interp} needs {want}; ignored")
        return None
    return values, interp


def _per_corner(values: np.ndarray, interp: str, fvi: np.ndarray, corners: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(T, 3, D) values for each triangle corner."""
    if interp == "constant":
        return np.broadcast_to(values[0], corners.shape + values.shape[1:]).copy()
    if interp == "uniform":
        return np.repeat(values[faces][:, None, :], 3, axis=1)
    if interp in ("vertex", "varying"):
        return values[fvi[corners]]
    return values[corners]


def _mesh(ctx: _Context, pxr, prim, subdiv: list[str], world: np.ndarray | None = None) -> list[Mesh]:
    UsdGeom = pxr.UsdGeom
    mesh = UsdGeom.Mesh(prim)
    path = str(prim.GetPath())
    points = ctx.get(mesh.GetPointsAttr())
    counts = ctx.get(mesh.GetFaceVertexCountsAttr())
    fvi = ctx.get(mesh.GetFaceVertexIndicesAttr())
    if points is None or counts is None or fvi is None or len(points) == 0:
        ctx.warn(f"prim {path}: mesh without points or faces; skipped")
        return []
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64)
    fvi = np.asarray(fvi, dtype=np.int64)
    _check_finite(ctx, prim, "points", points)
    if (counts < 0).any():
        raise SceneError(f"{ctx.path}: prim {path}: faceVertexCounts has a negative count ({int(counts.min())}); every face needs >= 3 vertices")
    if counts.sum() != len(fvi):
        raise SceneError(f"{ctx.path}: prim {path}: faceVertexCounts sum to {counts.sum()}, faceVertexIndices has {len(fvi)}")
    if len(fvi) and (fvi.min() < 0 or fvi.max() >= len(points)):
        raise SceneError(f"{ctx.path}: prim {path}: faceVertexIndices out of range for {len(points)} points")
    scheme = ctx.get(mesh.GetSubdivisionSchemeAttr(), "catmullClark")
    if scheme not in ("none", *subdivision.SCHEMES):
        ctx.warn(f"prim {path}: unknown subdivisionScheme {scheme!r}; rendered as its cage")
        scheme = "none"
    if scheme != "none":
        subdiv.append(path)
    # Materials first: the primvars their diffuse colours read are refined with the mesh.
    base = _material_key(ctx, pxr, prim)
    subset_keys = []
    for subset in pxr.UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets():
        mat, _ = pxr.UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial(pxr.UsdShade.Tokens.full)
        if not mat:
            continue
        if subset.GetElementTypeAttr().Get() != "face":
            continue
        ids = np.asarray(ctx.get(subset.GetIndicesAttr(), []), dtype=np.int64)
        subset_keys.append((ids, _material_key(ctx, pxr, prim, mat.GetPrim())))
    color_names = {ctx.color_readers[ctx.material_prims[k][0]][0] for k in [base] + [k for _, k in subset_keys]
                   if ctx.material_prims[k][0] in ctx.color_readers}
    colors = {n: _color_primvar(ctx, pxr, prim, n, len(points), len(counts), len(fvi)) for n in sorted(color_names) if n}
    refined = None
    if scheme != "none" and ctx.subdiv_level > 0:
        refined = _subdivide(ctx, pxr, prim, mesh, scheme, points, counts, fvi, colors)
    if refined is not None:
        cage, normals, uvs, uv_name, colors = refined
        points, counts, fvi, parent = cage.points, cage.counts, cage.indices, cage.parent
    else:
        parent = None
    corners, faces = geometry.fan_triangulate(counts)
    # The authored face each triangle belongs to (holes, GeomSubsets are authored on the cage).
    orig_faces = parent[faces] if parent is not None else faces
    holes = ctx.get(mesh.GetHoleIndicesAttr())
    if holes is not None and len(holes):
        keep = ~np.isin(orig_faces, np.asarray(holes, dtype=np.int64))
        corners, faces, orig_faces = corners[keep], faces[keep], orig_faces[keep]
    if ctx.get(mesh.GetOrientationAttr(), "rightHanded") == "leftHanded":
        corners = corners[:, [0, 2, 1]]
    world = ctx.world(prim) if world is None else world
    if not np.isfinite(world).all():
        raise SceneError(f"{ctx.path}: prim {path}: transform contains NaN or inf")
    if np.linalg.det(world[:3, :3]) < 0:
        corners = corners[:, [0, 2, 1]]
    n_points, n_faces, n_corners = len(points), len(counts), len(fvi)

    if refined is None:
        normals, uv_name, uvs = _mesh_primvars(ctx, pxr, prim, mesh, n_points, n_faces, n_corners)

    shared = all(a is None or a[1] in ("vertex", "varying") for a in (normals, uvs)) and all(
        c is None or c[1] in ("vertex", "varying", "constant") for c in colors.values()
    )
    if shared:
        pos = points
        idx = fvi[corners]
        nrm = normals[0][:n_points, :3] if normals is not None else None
        uv = uvs[0][:n_points, :2] if uvs is not None else None
        vcol = {n: (np.broadcast_to(c[0][0], (n_points, 3)) if c[1] == "constant" else c[0][:n_points])
                for n, c in colors.items() if c is not None}
    else:
        pos = points[fvi[corners]].reshape(-1, 3)
        idx = np.arange(corners.size, dtype=np.int64).reshape(-1, 3)
        nrm = _per_corner(normals[0], normals[1], fvi, corners, faces).reshape(-1, normals[0].shape[1])[:, :3] if normals is not None else None
        uv = _per_corner(uvs[0], uvs[1], fvi, corners, faces).reshape(-1, uvs[0].shape[1])[:, :2] if uvs is not None else None
        vcol = {n: _per_corner(c[0], c[1], fvi, corners, faces).reshape(-1, 3) for n, c in colors.items() if c is not None}

    wpos = geometry.transform_points(world, pos)
    if nrm is not None:
        wnrm = geometry.transform_normals(world, nrm)
        bad = (wnrm * wnrm).sum(axis=1) < 0.5
        if bad.any():
            ctx.warn(f"prim {path}: {int(bad.sum())} zero-length normals replaced by computed ones")
            wnrm[bad] = geometry.vertex_normals(wpos, idx)[bad]
    elif shared:
        wnrm = geometry.vertex_normals(wpos, idx)
    else:
        # Smooth normals over the welded points, then spread to the corners.
        welded = geometry.vertex_normals(geometry.transform_points(world, points), fvi[corners])
        wnrm = welded[fvi[corners]].reshape(-1, 3)
    double_sided = bool(ctx.get(mesh.GetDoubleSidedAttr(), False))

    # Per-triangle material, from GeomSubsets with their own bindings.
    tri_material = np.full(len(corners), base, dtype=np.int64)
    for ids, key in subset_keys:
        tri_material[np.isin(orig_faces, ids)] = key

    out = []
    for key in np.unique(tri_material):
        sel = tri_material == key
        name = path if len(np.unique(tri_material)) == 1 else f"{path}:{ctx.material_prims[key][0].rsplit('/', 1)[-1]}"
        col = _mesh_colors(ctx, path, ctx.material_prims[key][0], vcol, len(pos))
        out.append(_make_mesh(ctx, name, wpos, wnrm, uv, idx[sel], int(key), double_sided, col))
    return out


def _color_primvar(ctx: _Context, pxr, prim, name: str, n_points: int, n_faces: int, n_corners: int):
    """A colour primvar as ``((K, 3) float64, interpolation)`` (a float replicated, a float4's w dropped), or None."""
    pv = _primvar(ctx, pxr, prim, name, n_points, n_faces, n_corners)
    if pv is None:
        return None
    values, interp = pv
    if values.shape[1] not in (1, 3, 4):
        ctx.warn(f"prim {prim.GetPath()}: primvar {name} has {values.shape[1]} components, a colour needs 1, 3 or 4; ignored")
        return None
    values = np.repeat(values, 3, axis=1) if values.shape[1] == 1 else values[:, :3]
    _check_finite(ctx, prim, f"primvar {name} values", values)
    return values, interp


def _mesh_colors(ctx: _Context, path: str, material_key: str, vcol: dict, n: int):
    """(n, 3) per-vertex colours for a mesh part whose material reads a primvar, else None."""
    reader = ctx.color_readers.get(material_key)
    if reader is None:
        return None
    name, fallback = reader
    if name in vcol:
        return vcol[name]
    ctx.warn(f"prim {path}: material {material_key} reads primvar {name or '(no varname)'}, which the prim does not have; "
             f"using the reader's fallback ({', '.join(f'{x:g}' for x in fallback)})")
    return np.broadcast_to(np.asarray(fallback, dtype=np.float64), (n, 3))


def _mesh_primvars(ctx: _Context, pxr, prim, mesh, n_points: int, n_faces: int, n_corners: int):
    """(normals, uv set name, uvs) of a mesh, each ``(values, interpolation)`` or None."""
    path = str(prim.GetPath())
    normals = _primvar(ctx, pxr, prim, "normals", n_points, n_faces, n_corners)
    if normals is None:
        attr = mesh.GetNormalsAttr()
        if attr.HasAuthoredValue():
            vals = ctx.get(attr)
            arr = np.asarray(vals) if vals is not None else None
            if arr is not None and (arr.ndim == 0 or arr.dtype.kind not in "fiu" or arr.size % 3):
                # e.g. a mistyped ``int normals = 7`` (usd-wg-test-assets normals_types)
                ctx.warn(f"prim {path}: normals attribute is not an array of 3-vectors; computed instead")
                vals = None
            if vals is not None and len(vals):
                interp = mesh.GetNormalsInterpolation()
                vals = np.asarray(vals, dtype=np.float64).reshape(-1, 3)
                want = {"constant": 1, "uniform": n_faces, "vertex": n_points, "varying": n_points, "faceVarying": n_corners}.get(interp, -1)
                if want >= 0 and len(vals) >= want:
                    normals = (vals, interp)
                else:
                    ctx.warn(f"prim {path}: normals have {len(vals)} values, {interp} needs {want}; computed instead")
    if normals is not None:
        _check_finite(ctx, prim, "normals", normals[0])
    uv_name = _uv_set_for(ctx, pxr, prim)
    uvs = _primvar(ctx, pxr, prim, uv_name, n_points, n_faces, n_corners)
    if uvs is not None and uvs[0].shape[1] < 2:
        ctx.warn(f"prim {path}: primvar {uv_name} is not 2-component; ignored")
        uvs = None
    return normals, uv_name, uvs


def _subdivide(ctx: _Context, pxr, prim, mesh, scheme: str, points, counts, fvi, colors=None):
    """Refine a subdivision surface ``ctx.subdiv_level`` times.

    Returns ``(cage, normals, uvs, uv_name, colors)`` with ``cage`` the refined
    :class:`~rtcompare.scene.subdivision.Cage`, ``normals`` None (computed on the
    refined mesh: USD ignores authored normals on subdivision surfaces) and ``uvs`` the
    refined texture coordinates as ``(values, interpolation)`` or None, ``colors`` the
    colour primvars (name → ``(values, interpolation)`` or None) refined alike; None when the mesh
    cannot be refined (a warning says why; it is drawn as its cage).
    """
    path = str(prim.GetPath())
    if (counts < 3).any():
        ctx.warn(f"prim {path}: faces with fewer than 3 vertices; subdivision surface drawn as its cage")
        return None
    n_points, n_faces, n_corners = len(points), len(counts), len(fvi)
    normals, uv_name, uvs = _mesh_primvars(ctx, pxr, prim, mesh, n_points, n_faces, n_corners)
    if normals is not None:
        ctx.subdiv_normals_ignored.append(path)
    try:
        creases = subdivision.crease_map(
            ctx.get(mesh.GetCreaseIndicesAttr()), ctx.get(mesh.GetCreaseLengthsAttr()), ctx.get(mesh.GetCreaseSharpnessesAttr())
        )
        corners = subdivision.corner_map(ctx.get(mesh.GetCornerIndicesAttr()), ctx.get(mesh.GetCornerSharpnessesAttr()))
    except ValueError as exc:
        raise SceneError(f"{ctx.path}: prim {path}: {exc}") from None
    boundary = ctx.get(mesh.GetInterpolateBoundaryAttr(), "edgeAndCorner")
    if boundary not in subdivision.BOUNDARY_RULES:
        ctx.warn(f"prim {path}: unknown interpolateBoundary {boundary!r}; edgeAndCorner used")
        boundary = "edgeAndCorner"
    elif boundary == "none":
        ctx.warn(f"prim {path}: interpolateBoundary none: boundary faces are kept and refined as edgeOnly")
        boundary = "edgeOnly"
    if scheme == "loop" and (counts != 3).any():
        ctx.warn(f"prim {path}: loop subdivision of non-triangle faces; they are fan-triangulated first")
    cage = subdivision.Cage(points, counts, fvi, creases=creases, corners=corners)
    lists = {"vertex": cage.vertex_data, "varying": cage.varying_data, "faceVarying": cage.face_varying}
    slots = []  # (list kind, position in it) per primvar refined with the surface
    for pv in [uvs] + list((colors or {}).values()):
        if pv is not None and pv[1] in lists:
            lst = lists[pv[1]]
            slots.append((pv[1], len(lst)))
            lst.append(pv[0][: n_corners if pv[1] == "faceVarying" else n_points])
        else:
            slots.append(None)
    out = subdivision.refine(cage, scheme, ctx.subdiv_level, boundary)
    done = {"vertex": out.vertex_data, "varying": out.varying_data, "faceVarying": out.face_varying}

    def refined(pv, slot):
        if pv is None:
            return None
        if slot is not None:
            kind, i = slot
            return done[kind][i], ("faceVarying" if kind == "faceVarying" else "vertex")
        if pv[1] == "uniform":
            return pv[0][:n_faces][out.parent], "uniform"
        return pv  # constant

    if uvs is not None:
        uvs = refined((uvs[0][:, :2], uvs[1]), slots[0])
    new_colors = {n: refined(pv, slot) for (n, pv), slot in zip((colors or {}).items(), slots[1:])}
    return out, None, uvs, uv_name, new_colors


def _make_mesh(ctx, name, pos, nrm, uv, idx, material, double_sided, colors=None) -> Mesh:
    used = np.unique(idx)
    if len(used) < len(pos):
        remap = np.full(len(pos), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        pos, nrm = pos[used], nrm[used]
        uv = uv[used] if uv is not None else None
        colors = colors[used] if colors is not None else None
        idx = remap[idx]
    tan = geometry.tangents(pos, nrm, uv, idx) if uv is not None else None
    if double_sided:
        ctx.double_sided.add(ctx.material_prims[material][0])
    return Mesh(name, pos, nrm, idx, material=material, uvs=uv, tangents=tan, double_sided=double_sided, colors=colors)


def _uv_set_for(ctx: _Context, pxr, prim) -> str:
    """The texture-coordinate primvar the bound material reads (``st`` unless a reader says otherwise)."""
    mat, _ = pxr.UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(pxr.UsdShade.Tokens.full)
    if not mat:
        return "st"
    for p in pxr.Usd.PrimRange(mat.GetPrim()):
        if p.IsA(pxr.UsdShade.Shader):
            sh = pxr.UsdShade.Shader(p)
            if (sh.GetIdAttr().Get() or "").startswith("UsdPrimvarReader_float2"):
                inp = sh.GetInput("varname")
                name = _input_value(ctx, inp) if inp else None
                if name:
                    return str(name)
    return "st"


def _implicit(ctx: _Context, pxr, prim, world: np.ndarray | None = None) -> list[Mesh]:
    UsdGeom = pxr.UsdGeom
    g = None
    path = str(prim.GetPath())

    def val(attr, default):
        return float(ctx.get(attr, default))

    if prim.IsA(UsdGeom.Cube):
        g = shapes.tessellate_cube(val(UsdGeom.Cube(prim).GetSizeAttr(), 2.0))
    elif prim.IsA(UsdGeom.Sphere):
        g = shapes.tessellate_sphere(val(UsdGeom.Sphere(prim).GetRadiusAttr(), 1.0))
    elif prim.IsA(UsdGeom.Cylinder):
        c = UsdGeom.Cylinder(prim)
        g = shapes.tessellate_cylinder(val(c.GetRadiusAttr(), 1.0), val(c.GetHeightAttr(), 2.0), ctx.get(c.GetAxisAttr(), "Z"))
    elif prim.IsA(UsdGeom.Cone):
        c = UsdGeom.Cone(prim)
        g = shapes.tessellate_cone(val(c.GetRadiusAttr(), 1.0), val(c.GetHeightAttr(), 2.0), ctx.get(c.GetAxisAttr(), "Z"))
    elif prim.IsA(UsdGeom.Capsule):
        c = UsdGeom.Capsule(prim)
        g = shapes.tessellate_capsule(val(c.GetRadiusAttr(), 0.5), val(c.GetHeightAttr(), 1.0), ctx.get(c.GetAxisAttr(), "Z"))
    elif prim.IsA(UsdGeom.Plane):
        c = UsdGeom.Plane(prim)
        g = shapes.tessellate_plane(val(c.GetWidthAttr(), 2.0), val(c.GetLengthAttr(), 2.0), ctx.get(c.GetAxisAttr(), "Z"))
    else:
        ctx.warn(f"prim {path}: unsupported prim type {prim.GetTypeName()}; skipped")
        return []
    world = ctx.world(prim) if world is None else world
    if not np.isfinite(world).all():
        raise SceneError(f"{ctx.path}: prim {path}: transform contains NaN or inf")
    mat = _material_key(ctx, pxr, prim)
    double_sided = bool(ctx.get(UsdGeom.Gprim(prim).GetDoubleSidedAttr(), False))
    m = shapes.make_mesh(path, g, world, material=mat, double_sided=double_sided)
    reader = ctx.color_readers.get(ctx.material_prims[mat][0])
    if reader is not None:
        # Tessellated shapes have no vertices of their own: only a constant primvar applies.
        pv = _color_primvar(ctx, pxr, prim, reader[0], 0, 0, 0) if reader[0] else None
        const = {reader[0]: np.broadcast_to(pv[0][0], (len(m.positions), 3))} if pv is not None and pv[1] == "constant" else {}
        if pv is not None and pv[1] != "constant":
            ctx.warn(f"prim {path}: {pv[1]} primvar {reader[0]} on an implicit {prim.GetTypeName()}; using the reader's fallback")
        m = dataclasses.replace(m, colors=_mesh_colors(ctx, path, ctx.material_prims[mat][0], const, len(m.positions)))
    if double_sided:
        ctx.double_sided.add(ctx.material_prims[mat][0])
    return [m]


# --------------------------------------------------------------------------- point instancers

#: More instances than this in one mesh (after nesting) is an error naming the instancer:
#: a GL instance buffer of 100 bytes per instance stays under ~1 GB.
MAX_INSTANCES = 10_000_000


def _point_instancer(ctx: _Context, pxr, prim, to_world: np.ndarray, subdiv: list[str]) -> list[Mesh]:
    """The meshes of a UsdGeom.PointInstancer, each stored once with its instance transforms.

    Parameters
    ----------
    to_world : (M, 4, 4) float64
        World-from-instancer transforms, one per copy of the instancer itself (one for a
        top-level instancer; one per outer instance for a nested one).

    Notes
    -----
    The per-instance transforms are ``ComputeInstanceTransformsAtTime`` with the
    prototype root's own transform included (positions, orientations, scales); instances
    listed in ``invisibleIds`` or ``inactiveIds`` (the instancer's mask) are dropped. A
    gprim G under prototype P is drawn at ``to_world @ T_k @ rel(G, P)`` with rel(G, P)
    the transform of G relative to P's space. Nested instancers recurse with their copies.
    """
    UsdGeom, Usd = pxr.UsdGeom, pxr.Usd
    path = str(prim.GetPath())
    pi = UsdGeom.PointInstancer(prim)
    protos = pi.GetPrototypesRel().GetForwardedTargets()
    proto_idx = ctx.get(pi.GetProtoIndicesAttr())
    if proto_idx is None or len(proto_idx) == 0 or not protos:
        ctx.warn(f"prim {path}: PointInstancer without protoIndices or prototypes; nothing to draw")
        return []
    proto_idx = np.asarray(proto_idx, dtype=np.int64)
    if proto_idx.min() < 0 or proto_idx.max() >= len(protos):
        raise SceneError(
            f"{ctx.path}: prim {path}: protoIndices out of range for {len(protos)} prototype(s) "
            f"(found {int(proto_idx.min() if proto_idx.min() < 0 else proto_idx.max())})"
        )
    positions = ctx.get(pi.GetPositionsAttr())
    if positions is None or len(positions) != len(proto_idx):
        n = 0 if positions is None else len(positions)
        raise SceneError(f"{ctx.path}: prim {path}: {n} positions for {len(proto_idx)} protoIndices (one position per instance)")
    for name, attr in (("orientations", pi.GetOrientationsAttr()), ("scales", pi.GetScalesAttr())):
        v = ctx.get(attr)
        if v is not None and len(v) and len(v) != len(proto_idx):
            raise SceneError(f"{ctx.path}: prim {path}: {len(v)} {name} for {len(proto_idx)} instances")
    xforms = pi.ComputeInstanceTransformsAtTime(ctx.time, ctx.time, UsdGeom.PointInstancer.IncludeProtoXform, UsdGeom.PointInstancer.IgnoreMask)
    if xforms is None or len(xforms) != len(proto_idx):
        raise SceneError(f"{ctx.path}: prim {path}: cannot compute the instance transforms (check positions, orientations, scales)")
    local = np.array([_matrix(m) for m in xforms], dtype=np.float64).reshape(-1, 4, 4)
    if not np.isfinite(local).all():
        raise SceneError(f"{ctx.path}: prim {path}: instance transforms contain NaN or inf")
    mask = np.asarray(pi.ComputeMaskAtTime(ctx.time), dtype=bool)
    if mask.size == len(proto_idx):  # empty when every instance is visible and active
        local, proto_idx = local[mask], proto_idx[mask]
    out: list[Mesh] = []
    for p_index, target in enumerate(protos):
        proto = ctx.stage.GetPrimAtPath(target)
        if not proto or not proto.IsValid():
            ctx.warn(f"prim {path}: prototype {target} does not exist; its instances are skipped")
            continue
        sel = local[proto_idx == p_index]
        if not len(sel):
            continue
        frames = np.einsum("mij,kjl->mkil", to_world, sel).reshape(-1, 4, 4)
        if len(frames) > MAX_INSTANCES:
            raise SceneError(f"{ctx.path}: prim {path}: {len(frames)} instances of {target} (nested), more than {MAX_INSTANCES}")
        out.extend(_prototype(ctx, pxr, proto, frames, subdiv))
    return out


def _prototype(ctx: _Context, pxr, proto, frames: np.ndarray, subdiv: list[str]) -> list[Mesh]:
    """Meshes of one prototype subtree, drawn at ``frames`` (K world-from-prototype transforms)."""
    from dataclasses import replace

    Usd, UsdGeom = pxr.Usd, pxr.UsdGeom
    proto_world_inv = np.linalg.inv(_matrix(ctx.xf_cache.GetLocalToWorldTransform(proto)))
    pred = Usd.TraverseInstanceProxies(Usd.PrimIsActive & Usd.PrimIsLoaded)
    it = iter(Usd.PrimRange(proto, pred))
    out: list[Mesh] = []
    for prim in it:
        if prim.IsA(UsdGeom.Imageable):
            img = UsdGeom.Imageable(prim)
            if ctx.get(img.GetVisibilityAttr(), "inherited") == "invisible" or ctx.get(img.GetPurposeAttr(), "default") not in ("default", "render"):
                it.PruneChildren()
                continue
        # rel(G, P): G's space → the prototype root's space (P's own transform is in T_k).
        rel = proto_world_inv @ _matrix(ctx.xf_cache.GetLocalToWorldTransform(prim))
        if prim.IsA(UsdGeom.PointInstancer):
            it.PruneChildren()
            out.extend(_point_instancer(ctx, pxr, prim, frames @ rel, subdiv))
            continue
        if not prim.IsA(UsdGeom.Gprim):
            if _is_light(pxr, prim) or prim.IsA(UsdGeom.Camera):
                ctx.warn(f"prim {prim.GetPath()}: lights and cameras inside PointInstancer prototypes are not instanced; skipped")
            continue
        made = _mesh(ctx, pxr, prim, subdiv, world=np.eye(4)) if prim.IsA(UsdGeom.Mesh) else _implicit(ctx, pxr, prim, world=np.eye(4))
        inst = frames @ rel
        out.extend(replace(m, instances=inst) for m in made)
    return out


# --------------------------------------------------------------------------- materials


def _input_value(ctx: _Context, inp):
    """The value of a shader input, following connections to interface inputs; None if unset."""
    if not inp:
        return None
    for attr in inp.GetValueProducingAttributes():
        if attr.HasValue():
            return attr.Get(ctx.time)
    return None


def _connected_output(pxr, inp):
    """(shader, output name) an input is connected to (through node graphs), or None."""
    UsdShade = pxr.UsdShade
    for attr in inp.GetValueProducingAttributes(shaderOutputsOnly=True):
        name = attr.GetBaseName()
        return UsdShade.Shader(attr.GetPrim()), name
    return None


@dataclass(frozen=True)
class _MtlxSource:
    """A material that lives in a referenced MaterialX document (see rtcompare.scene.materialx)."""

    documents: tuple[str, ...]
    name: str


def _mtlx_binding(ctx: _Context, pxr, prim):
    """(key, _MtlxSource) when ``prim`` (or an ancestor) is bound to a material of a .mtlx document."""
    if not ctx.mtlx_documents:
        return None
    from . import materialx

    p = prim
    while p and p.IsValid() and not p.IsPseudoRoot():
        rel = pxr.UsdShade.MaterialBindingAPI(p).GetDirectBindingRel()
        targets = rel.GetTargets() if rel else []
        if targets:
            found = materialx.locate(str(targets[0]), ctx.mtlx_documents)
            return (str(targets[0]), _MtlxSource(*found)) if found else None
        p = p.GetParent()
    return None


def _build_materials(ctx: _Context, pxr) -> list[Material]:
    out = []
    for key, src in ctx.material_prims:
        ds = key in ctx.double_sided
        if src is None:
            out.append(Material(key, double_sided=ds))
        elif isinstance(src, _MtlxSource):
            out.append(_mtlx_material(ctx, key, src, ds))
        elif isinstance(src, tuple):
            out.append(Material(key, diffuse_color=src, double_sided=ds))
        else:
            out.append(_material(ctx, pxr, key, src, ds))
    return out


def _mtlx_kw_material(ctx: _Context, key: str, kw: dict, double_sided: bool) -> Material:
    """The Material of MaterialX-mapped keyword arguments, after checking that constants are finite."""
    for name, value in kw.items():
        if not isinstance(value, Texture) and not np.isfinite(np.asarray(value, dtype=np.float64)).all():
            raise SceneError(f"{ctx.path}: material {key}: MaterialX input for {name} is not finite")
    return Material(key, double_sided=double_sided, **kw)


def _mtlx_material(ctx: _Context, key: str, src: "_MtlxSource", double_sided: bool) -> Material:
    from . import materialx

    ctx.assets.update(src.documents)  # the documents' bytes are part of the key
    kw = materialx.material_inputs(src.documents, src.name, key, ctx.warn, ctx.asset_texture)
    if kw is None:
        return Material(key, double_sided=double_sided)
    return _mtlx_kw_material(ctx, key, kw, double_sided)


#: Surface shaders read as UsdPreviewSurface: USD's own, and MaterialX's node definition of
#: it as usdMtlx writes it into UsdShade (same input names and meanings).
_PREVIEW_SURFACE_IDS = ("UsdPreviewSurface", "ND_UsdPreviewSurface_surfaceshader")


#: MaterialX node categories read from UsdShade prims whose info:id is ``ND_<category>[_<type>]``.
_MTLX_CATEGORIES = ("standard_surface", "open_pbr_surface", "UsdPreviewSurface", "tiledimage", "image", "normalmap", "geompropvalue")


def _mtlx_category(shader_id: str) -> str | None:
    """``ND_tiledimage_color3`` -> ``tiledimage``; None for an id that is not one of ours."""
    if not shader_id.startswith("ND_"):
        return None
    rest = shader_id[3:]
    return next((c for c in _MTLX_CATEGORIES if rest == c or rest.startswith(c + "_")), None)


def _usdshade_mtlx_material(ctx: _Context, pxr, key: str, shader, cat: str, double_sided: bool) -> Material:
    """A MaterialX surface encoded as UsdShade prims (usdMtlx's layout, e.g. a flattened stage).

    The mapping is :func:`rtcompare.scene.materialx.surface_inputs`, the one a ``.mtlx``
    document goes through; only reading an input differs (USD connections, interface inputs
    of the Material, nodes whose ``info:id`` is ``ND_<category>_<type>``).
    """
    from . import materialx

    def value(name: str, default, kind: str):
        inp = shader.GetInput(name)
        fallback = default if default is None else materialx._as(default, kind)
        if not inp:
            return fallback
        conn = _connected_output(pxr, inp)
        if conn is None:
            v = _input_value(ctx, inp)
            return fallback if v is None else materialx._as(v, kind)
        node = conn[0]
        node_cat = _mtlx_category(node.GetIdAttr().Get() or "")
        scale, bias = (1.0, 1.0, 1.0, 1.0), (0.0, 0.0, 0.0, 0.0)
        if kind == "normal" and node_cat == "normalmap":
            s = _input_value(ctx, node.GetInput("scale"))
            s = float(s) if isinstance(s, (int, float)) else 1.0
            src = node.GetInput("in")
            up = _connected_output(pxr, src) if src else None
            node, node_cat = (up[0], _mtlx_category(up[0].GetIdAttr().Get() or "")) if up else (None, None)
            if node_cat not in ("image", "tiledimage"):
                ctx.warn(f"material {key}: input {name}: normalmap without an image; ignored")
                return None
            scale, bias = (2 * s, 2 * s, 2.0, 1.0), (-s, -s, -1.0, 0.0)  # as for a .mtlx normalmap
        elif kind == "normal":
            ctx.warn(f"material {key}: input {name} reads {node.GetPath()}, not a normalmap; ignored")
            return None
        if node_cat in ("image", "tiledimage"):
            file_inp = node.GetInput("file")
            asset = _input_value(ctx, file_inp) if file_inp else None
            resolved = getattr(asset, "resolvedPath", "") if asset is not None else ""
            shown = getattr(asset, "path", "") if asset is not None else ""
            if not resolved or not Path(resolved).is_file():
                ctx.warn(f"material {key}: input {name}: texture file {shown or '(none)'} of {node.GetPath()} not found; using the default")
                return fallback
            space = file_inp.GetAttr().GetColorSpace() or ""
            tiled = node_cat == "tiledimage"
            return materialx.image_texture(ctx.asset_texture, ctx.warn, key, name, kind, Path(resolved), shown, space,
                                           _input_value(ctx, node.GetInput("uvtiling")) if tiled else None,
                                           _input_value(ctx, node.GetInput("uvoffset")) if tiled else None, scale, bias)
        if node_cat == "geompropvalue" and name in materialx._COLOR_INPUTS:
            ctx.warn(f"material {key}: input {name} reads a geompropvalue node in UsdShade, which is not supported; using the default")
            return fallback
        ctx.warn(f"material {key}: input {name} reads {node.GetPath()} ({node.GetIdAttr().Get() or 'no info:id'}), which is not supported; using the default")
        return fallback

    handled = materialx._HANDLED[cat]
    for inp in shader.GetInputs():
        if inp.GetBaseName() not in handled and (_connected_output(pxr, inp) is not None or _input_value(ctx, inp) is not None):
            ctx.warn(f"material {key}: MaterialX input {cat}.{inp.GetBaseName()} is not supported; ignored")
    kw = materialx.surface_inputs(cat, value, key, ctx.warn)
    return _mtlx_kw_material(ctx, key, kw, double_sided)


def _material(ctx: _Context, pxr, key: str, prim, double_sided: bool) -> Material:
    UsdShade = pxr.UsdShade
    mat = UsdShade.Material(prim)
    shader = mat.ComputeSurfaceSource()[0] if mat else None
    if mat and not shader:
        # MaterialX composed (or flattened) into UsdShade: the surface is the "mtlx" render
        # context's output, and a UsdPreviewSurface node there has the same inputs.
        shader = mat.ComputeSurfaceSource("mtlx")[0]
    shader_id = (shader.GetIdAttr().Get() or "") if shader else ""
    mtlx_cat = _mtlx_category(shader_id)
    if mtlx_cat in ("standard_surface", "open_pbr_surface"):
        return _usdshade_mtlx_material(ctx, pxr, key, shader, mtlx_cat, double_sided)
    if shader_id not in _PREVIEW_SURFACE_IDS:
        if not shader:
            ctx.warn(f"material {key}: has no surface shader; using default inputs")
        else:
            ctx.warn(f"material {key}: surface shader {shader.GetPath()} is {shader_id or 'a shader without info:id'}, "
                     f"not UsdPreviewSurface; using default inputs")
        return Material(key, double_sided=double_sided)
    kw: dict = {"double_sided": double_sided}
    for usd_name, (field_name, kind, default) in _SURFACE_INPUTS.items():
        inp = shader.GetInput(usd_name)
        if not inp:
            continue
        value = _surface_input(ctx, pxr, key, usd_name, kind, inp, default)
        if value is not None and not isinstance(value, Texture) and not np.isfinite(np.asarray(value, dtype=np.float64)).all():
            shown = ", ".join(f"{v:g}" for v in np.atleast_1d(np.asarray(value, dtype=np.float64)))
            raise SceneError(f"{ctx.path}: material {key}: inputs:{usd_name} is ({shown}); it must be finite")
        if value is not None:
            kw[field_name] = value
    for usd_name, field_name in (("opacityThreshold", "opacity_threshold"), ("ior", "ior")):
        v = _input_value(ctx, shader.GetInput(usd_name))
        if v is not None:
            kw[field_name] = float(v)
    v = _input_value(ctx, shader.GetInput("useSpecularWorkflow"))
    if v is not None:
        kw["use_specular_workflow"] = bool(v)
    opacity = kw.get("opacity", 1.0)
    if kw.get("opacity_threshold", 0.0) <= 0.0 and (
        bool((opacity.data < 1.0).any()) if isinstance(opacity, Texture) else opacity < 1.0
    ):
        ctx.warn(f"material {key}: partial opacity without opacityThreshold (translucency) is not supported; rendered opaque")
    for name in ("clearcoat", "clearcoatRoughness", "displacement", "occlusion"):
        inp = shader.GetInput(name)
        if inp and _connected_output(pxr, inp) is not None:
            ctx.warn(f"material {key}: textured input {name} is not supported; ignored")
    return Material(key, **kw)


def _surface_input(ctx: _Context, pxr, key: str, name: str, kind: str, inp, default):
    """A constant (tuple/float), a Texture, or None (= keep the model default)."""
    authored = None
    if inp.GetAttr().HasAuthoredValue():
        authored = inp.GetAttr().Get(ctx.time)
    conn = _connected_output(pxr, inp)
    if conn is None:
        value = _input_value(ctx, inp)
        return None if value is None or kind == "normal" else _as_kind(value, kind)
    tex_shader, output = conn
    tex_id = tex_shader.GetIdAttr().Get() or ""
    if name == "diffuseColor" and tex_id in _COLOR_READERS:
        # The reader's value replaces the constant: it reaches the meshes as Mesh.colors
        # (ctx.color_readers), so the material's own factor is white.
        return (1.0, 1.0, 1.0)
    if not tex_id.startswith("UsdUVTexture"):
        ctx.warn(f"material {key}: input {name} is connected to {tex_id or 'an unknown node'}; using its constant value")
        return None if authored is None or kind == "normal" else _as_kind(authored, kind)
    return _texture_input(ctx, pxr, key, name, kind, tex_shader, output, authored)


def _warn_reduced(ctx: _Context, where: str, resolved: str) -> None:
    reduced = ctx.textures.reduced.get(str(resolved))
    if reduced:
        (w, h), (kw, kh) = reduced
        ctx.warn(f"{where}: texture {resolved} is {w}x{h}; reduced to {kw}x{kh} (textures are held as float32 RGBA, "
                 f"at most {ctx.textures.max_size} texels a side)")


def _as_kind(value, kind: str):
    if kind == "color":
        v = tuple(float(x) for x in value)
        return v[:3] if len(v) >= 3 else (v[0],) * 3
    if kind == "float":
        try:
            return float(value)
        except TypeError:
            return float(tuple(value)[0])
    return value


def _texture_input(ctx: _Context, pxr, key: str, name: str, kind: str, tex, output: str, authored):
    inputs = {n: _input_value(ctx, tex.GetInput(n)) for n in ("scale", "bias", "fallback", "sourceColorSpace", "wrapS", "wrapT")}
    scale = tuple(inputs["scale"]) if inputs["scale"] is not None else (1.0, 1.0, 1.0, 1.0)
    bias = tuple(inputs["bias"]) if inputs["bias"] is not None else (0.0, 0.0, 0.0, 0.0)
    authored_space = str(inputs["sourceColorSpace"] or "auto")
    color_space = canonical_color_space(authored_space)
    file_attr = tex.GetInput("file").GetAttr() if tex.GetInput("file") else None
    if color_space == "auto" and file_attr is not None and file_attr.HasColorSpace():
        # The asset's colorSpace metadata speaks where sourceColorSpace leaves it to 'auto'.
        authored_space = str(file_attr.GetColorSpace())
        color_space = canonical_color_space(authored_space)
    if color_space is None:
        ctx.warn(f"material {key}: texture {tex.GetPath()}: colour space {authored_space!r} is not supported "
                 f"(sRGB, raw, ACEScg and their MaterialX/OCIO names are); decoded as auto")
        color_space = "auto"
    wraps = []
    for w in ("wrapS", "wrapT"):
        mode = str(inputs[w] or "useMetadata")
        if mode not in _WRAP:
            ctx.warn(f"material {key}: texture {tex.GetPath()}: unknown {w} {mode!r}; using repeat")
        wraps.append(_WRAP.get(mode, "repeat"))
    uv_set = "st"
    st_transform = None
    st_inp = tex.GetInput("st")
    if st_inp:
        conn = _connected_output(pxr, st_inp)
        if conn is not None:
            reader = conn[0]
            if (reader.GetIdAttr().Get() or "") == "UsdTransform2d":
                st_transform = _transform2d(ctx, reader)
                inner = _connected_output(pxr, reader.GetInput("in")) if reader.GetInput("in") else None
                reader = inner[0] if inner is not None else None
            if reader is None:
                pass
            elif (reader.GetIdAttr().Get() or "").startswith("UsdPrimvarReader"):
                uv_set = str(_input_value(ctx, reader.GetInput("varname")) or "st")
            else:
                ctx.warn(f"material {key}: texture {tex.GetPath()}: st comes from {reader.GetIdAttr().Get()}; using primvar st")
    if output not in ("r", "g", "b", "a", "rgb"):
        ctx.warn(f"material {key}: input {name} reads unsupported texture output {output!r}; using rgb")
        output = "rgb"
    channels = output
    if kind in ("color", "normal") and output != "rgb":
        ctx.warn(f"material {key}: input {name} reads a single channel ({output}); replicated to RGB")
    if kind == "float" and output == "rgb":
        ctx.warn(f"material {key}: input {name} reads rgb; using the r channel")
        channels = "r"

    def fallback():
        if kind == "normal":
            return None
        fb = inputs["fallback"]
        if tex.GetInput("fallback") and tex.GetInput("fallback").GetAttr().HasAuthoredValue() and fb is not None:
            fb = tuple(float(x) for x in fb)
            sel = {"r": [0], "g": [1], "b": [2], "a": [3], "rgb": [0, 1, 2]}[channels]
            vals = [fb[i] for i in sel]
            return _as_kind(vals, kind)
        return None if authored is None else _as_kind(authored, kind)

    asset = tex.GetInput("file")
    asset_path = asset.GetAttr().Get(ctx.time) if asset else None
    if asset_path is None or not asset_path.path:
        ctx.warn(f"material {key}: input {name}: texture {tex.GetPath()} has no file; using fallback")
        return fallback()
    resolved = asset_path.resolvedPath
    if resolved:
        ctx.assets.add(resolved)
    else:
        ctx.missing_assets.add(asset_path.path)
    if not resolved:
        layer_dir = Path(ctx.path).parent
        ctx.warn(f"material {key}: input {name}: texture file {asset_path.path} not found (relative to {layer_dir}); using fallback")
        return fallback()
    try:
        texture = ctx.textures.texture(
            resolved,
            channels=channels,
            color_space=color_space,
            scale=(tuple(scale) + (1.0,) * 4)[:4],
            bias=(tuple(bias) + (0.0,) * 4)[:4],
            wrap_s=wraps[0],
            wrap_t=wraps[1],
            uv_set=uv_set,
        )
    except ImageFileError as exc:
        ctx.warn(f"material {key}: input {name}: {exc}; using fallback")
        return fallback()
    _warn_reduced(ctx, f"material {key}: input {name}", resolved)
    if kind in ("color", "normal") and texture.shape[2] == 1:
        texture = Texture(
            np.repeat(texture.data, 3, axis=2),
            source=texture.source,
            channels=texture.channels,
            color_space=texture.color_space,
            wrap_s=texture.wrap_s,
            wrap_t=texture.wrap_t,
            uv_set=texture.uv_set,
        )
    if st_transform is not None:
        texture = dataclasses.replace(texture, st_transform=st_transform)
    return texture


def _transform2d(ctx: _Context, shader) -> tuple:
    """UsdTransform2d as the 2×3 affine st' = T + R(rotation)·(S ⊙ st) (UsdPreviewSurface spec:
    scale, then a counter-clockwise rotation in degrees, then the translation)."""
    def vec(name, default):
        v = _input_value(ctx, shader.GetInput(name)) if shader.GetInput(name) else None
        return default if v is None else v

    sx, sy = (float(x) for x in vec("scale", (1.0, 1.0)))
    rot = math.radians(float(vec("rotation", 0.0)))
    tx, ty = (float(x) for x in vec("translation", (0.0, 0.0)))
    c, s = math.cos(rot), math.sin(rot)
    return ((c * sx, -s * sy, tx), (s * sx, c * sy, ty))


# --------------------------------------------------------------------------- lights


_LIGHT_TYPES = ("SphereLight", "DistantLight", "DiskLight", "RectLight", "DomeLight", "DomeLight_1")


def _is_light(pxr, prim) -> bool:
    UsdLux = pxr.UsdLux
    return prim.HasAPI(UsdLux.LightAPI) or prim.IsA(UsdLux.BoundableLightBase) or prim.IsA(UsdLux.NonboundableLightBase)


def _bad_light(ctx: _Context, prim, attr: str, value, rule: str) -> SceneError:
    shown = value if isinstance(value, str) else f"{value:g}" if isinstance(value, float) else str(value)
    return SceneError(f"{ctx.path}: light {prim.GetPath()}: {attr} is {shown}; it must be {rule}")


def _light_radiance(ctx: _Context, pxr, prim) -> np.ndarray:
    """(3,) color × intensity × 2^exposure (× blackbody colour), before normalization.

    A negative or non-finite intensity, colour or exposure is a SceneError: neither
    renderer has negative light, and a NaN would turn every lit pixel into NaN.
    """
    api = pxr.UsdLux.LightAPI(prim)
    color = np.asarray(ctx.get(api.GetColorAttr(), (1.0, 1.0, 1.0)), dtype=np.float64)
    intensity = float(ctx.get(api.GetIntensityAttr(), 1.0))
    exposure = float(ctx.get(api.GetExposureAttr(), 0.0))
    if not (math.isfinite(intensity) and intensity >= 0.0):
        raise _bad_light(ctx, prim, "inputs:intensity", intensity, "a finite number >= 0")
    if not math.isfinite(exposure):
        raise _bad_light(ctx, prim, "inputs:exposure", exposure, "a finite number of stops")
    if not (np.isfinite(color).all() and (color >= 0.0).all()):
        raise _bad_light(ctx, prim, "inputs:color", "(" + ", ".join(f"{c:g}" for c in color) + ")", "three finite numbers >= 0")
    if ctx.get(api.GetEnableColorTemperatureAttr(), False):
        temp = float(ctx.get(api.GetColorTemperatureAttr(), 6500.0))
        if not (math.isfinite(temp) and temp > 0.0):
            raise _bad_light(ctx, prim, "inputs:colorTemperature", temp, "a finite number of kelvin > 0")
        color = color * np.asarray(pxr.UsdLux.BlackbodyTemperatureAsRgb(temp), dtype=np.float64)
    with np.errstate(over="ignore"):
        radiance = color * intensity * np.power(2.0, exposure)
        overflow = not np.isfinite(radiance.astype(np.float32)).all()
    if overflow:
        raise SceneError(f"{ctx.path}: light {prim.GetPath()}: color × intensity × 2^exposure overflows 32-bit floats; lower inputs:intensity or inputs:exposure")
    return radiance


def _axis_scales(world: np.ndarray) -> np.ndarray:
    return np.linalg.norm(world[:3, :3], axis=0)


def _light(ctx: _Context, pxr, prim):
    UsdLux = pxr.UsdLux
    path = str(prim.GetPath())
    type_name = str(prim.GetTypeName())
    if type_name not in _LIGHT_TYPES:
        ctx.warn(f"light {path}: unsupported light type {type_name or 'LightAPI'}; skipped")
        return None
    world = ctx.world(prim)
    if not np.isfinite(world).all():
        raise SceneError(f"{ctx.path}: prim {path}: transform contains NaN or inf")
    api = UsdLux.LightAPI(prim)
    normalize = bool(ctx.get(api.GetNormalizeAttr(), False))
    radiance = _light_radiance(ctx, pxr, prim)
    if prim.HasAPI(UsdLux.ShapingAPI):
        cone = float(ctx.get(UsdLux.ShapingAPI(prim).GetShapingConeAngleAttr(), 90.0))
        if cone < 180.0:
            ctx.warn(f"light {path}: shaping cone {cone:g}° is not supported; the light emits unshaped")
    position = world[:3, 3]
    scales = _axis_scales(world)
    if type_name == "SphereLight":
        light = UsdLux.SphereLight(prim)
        r_local = float(ctx.get(light.GetRadiusAttr(), 0.5))
        if not (math.isfinite(r_local) and r_local > 0.0):
            # Radiance is per unit area: a point is I = L·π·r², so radius 0 would emit
            # nothing (and with normalize on, divide by zero). Guessing a radius would put
            # a light in the scene that the author never sized; say so instead.
            raise _bad_light(
                ctx, prim, "inputs:radius", r_local,
                "> 0 metres: a SphereLight's radiance is per unit area, so a zero-size sphere emits nothing "
                "(for a point light keep a small radius, e.g. 0.01, and set treatAsPoint = true)",
            )
        if scales.max() - scales.min() > 1e-6 * scales.max():
            ctx.warn(f"light {path}: non-uniform scale; radius uses the mean axis scale")
        radius = r_local * float(scales.mean())
        treat = bool(ctx.get(light.GetTreatAsPointAttr(), False))
        if normalize and radius > 0:
            radiance = radiance / (4.0 * math.pi * radius**2)
        return SphereLight(path, position, radius, radiance, treat_as_point=treat)
    if type_name == "DistantLight":
        light = UsdLux.DistantLight(prim)
        angle = float(ctx.get(light.GetAngleAttr(), 0.53))
        if not (math.isfinite(angle) and 0.0 <= angle <= 180.0):
            raise _bad_light(ctx, prim, "inputs:angle", angle, "an angular diameter in [0, 180] degrees")
        direction = -world[:3, 2]
        if normalize:
            irradiance = radiance
        elif angle <= 0.0:
            # π·sin²(0) = 0 would make an un-normalized delta sun black; read intensity as irradiance.
            ctx.warn(f"light {path}: DistantLight with angle 0 and normalize off; intensity read as irradiance")
            irradiance = radiance
        else:
            irradiance = radiance * math.pi * math.sin(math.radians(angle) / 2.0) ** 2
        return DistantLight(path, direction, angle, irradiance)
    if type_name == "DiskLight":
        light = UsdLux.DiskLight(prim)
        r_local = float(ctx.get(light.GetRadiusAttr(), 0.5))
        if not (math.isfinite(r_local) and r_local > 0.0):
            raise _bad_light(ctx, prim, "inputs:radius", r_local, "> 0 metres (a disk of no area emits nothing)")
        radius = r_local * float(scales[:2].mean())
        if normalize and radius > 0:
            radiance = radiance / (math.pi * radius**2)
        return DiskLight(path, position, -world[:3, 2], radius, radiance)
    if type_name == "RectLight":
        light = UsdLux.RectLight(prim)
        width = float(ctx.get(light.GetWidthAttr(), 1.0))
        height = float(ctx.get(light.GetHeightAttr(), 1.0))
        for attr, v in (("inputs:width", width), ("inputs:height", height)):
            if not (math.isfinite(v) and v > 0.0):
                raise _bad_light(ctx, prim, attr, v, "> 0 metres (a rectangle of no area emits nothing)")
        if ctx.get(light.GetTextureFileAttr()) is not None and ctx.get(light.GetTextureFileAttr()).path:
            ctx.warn(f"light {path}: RectLight texture is not supported; using its colour")
        u = world[:3, 0] * width
        v = world[:3, 1] * height
        area = float(np.linalg.norm(np.cross(u, v)))
        if normalize and area > 0:
            radiance = radiance / area
        return RectLight(path, position, u, v, radiance)
    # DomeLight: the latlong map's pole is light-space +Y. DomeLight_1's poleAxis says which
    # light-space axis the pole is ("scene": the stage's up axis), so for "Z" the map is
    # turned +90° about X first (light +Y -> light +Z).
    rot = world[:3, :3] / np.where(scales > 0, scales, 1.0)
    if prim.GetTypeName() == "DomeLight_1":
        pole = str(ctx.get(prim.GetAttribute("poleAxis"), "scene"))
        if pole == "scene":
            pole = pxr.UsdGeom.GetStageUpAxis(ctx.stage)
        if pole not in ("Y", "Z"):
            ctx.warn(f"light {path}: unknown poleAxis {pole!r}; using Y")
        elif pole == "Z":
            rot = rot @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    texture = None
    file_attr = prim.GetAttribute("inputs:texture:file")
    asset = ctx.get(file_attr) if file_attr else None
    if asset is not None and asset.path:
        fmt = str(ctx.get(prim.GetAttribute("inputs:texture:format"), "automatic"))
        if fmt not in ("latlong", "automatic"):
            ctx.warn(f"light {path}: texture format {fmt!r} is not supported; using its colour only")
        elif not asset.resolvedPath:
            ctx.warn(f"light {path}: texture file {asset.path} not found; using its colour only")
        else:
            try:
                texture = ctx.textures.texture(asset.resolvedPath, channels="rgb", color_space="auto", wrap_t="clamp")
            except ImageFileError as exc:
                ctx.warn(f"light {path}: {exc}; using its colour only")
            else:
                _warn_reduced(ctx, f"light {path}", asset.resolvedPath)
    return DomeLight(path, radiance, texture=texture, world_from_light=rot)


# --------------------------------------------------------------------------- camera


def _bound_camera_path(stage) -> str | None:
    data = stage.GetRootLayer().customLayerData or {}
    settings = data.get("cameraSettings") or {}
    bound = settings.get("boundCamera") if hasattr(settings, "get") else None
    return str(bound) if bound else None


def _camera(ctx: _Context, pxr, cameras: list, bounds: np.ndarray, prefer_listed: bool = False) -> Camera:
    UsdGeom = pxr.UsdGeom
    prim = None
    bound = None if prefer_listed else _bound_camera_path(ctx.stage)
    if bound:
        candidate = ctx.stage.GetPrimAtPath(bound)
        if candidate and candidate.IsA(UsdGeom.Camera):
            prim = candidate
        else:
            ctx.warn(f"boundCamera {bound} is not a Camera prim; using the first camera")
    if prim is None and cameras:
        prim = cameras[0]
    if prim is None:
        ctx.warn("no camera in the stage; using a camera that frames the scene's bounds")
        return framing_camera(bounds)
    cam = UsdGeom.Camera(prim)
    path = str(prim.GetPath())
    focal = float(ctx.get(cam.GetFocalLengthAttr(), 50.0))
    h_ap = float(ctx.get(cam.GetHorizontalApertureAttr(), 20.955))
    v_ap = float(ctx.get(cam.GetVerticalApertureAttr(), 15.2908))
    if not (focal > 0 and h_ap > 0 and v_ap > 0 and math.isfinite(focal + h_ap + v_ap)):
        raise SceneError(f"{ctx.path}: camera {path}: focalLength {focal:g}, horizontalAperture {h_ap:g}, verticalAperture {v_ap:g}: all must be positive")
    if ctx.get(cam.GetProjectionAttr(), "perspective") != "perspective":
        ctx.warn(f"camera {path}: orthographic projection is not supported; rendered as perspective")
    for attr in (cam.GetHorizontalApertureOffsetAttr(), cam.GetVerticalApertureOffsetAttr()):
        if float(ctx.get(attr, 0.0)) != 0.0:
            ctx.warn(f"camera {path}: aperture offsets are ignored")
            break
    near, far = (float(x) for x in ctx.get(cam.GetClippingRangeAttr(), (1.0, 1000000.0)))
    if not (math.isfinite(near) and math.isfinite(far) and 0.0 < near < far):
        raise SceneError(f"{ctx.path}: camera {path}: clippingRange is ({near:g}, {far:g}); it must be (near, far) with 0 < near < far")
    world = ctx.world(prim)
    if not np.isfinite(world).all():
        raise SceneError(f"{ctx.path}: prim {path}: transform contains NaN or inf")
    # Clipping distances are along the camera axis, so they scale like lengths.
    axis_scale = float(np.linalg.norm(world[:3, 2]))
    rigid = np.eye(4)
    r = world[:3, :3]
    # Orthonormalise (drop scale/shear) keeping the viewing direction exact.
    z = geometry.normalize(r[:, 2])
    x = geometry.normalize(np.cross(r[:, 1], z))
    y = np.cross(z, x)
    rigid[:3, 0], rigid[:3, 1], rigid[:3, 2], rigid[:3, 3] = x, y, z, world[:3, 3]
    for name in ("exposure:iso", "exposure:time", "exposure:fStop", "exposure:responsivity"):
        attr = prim.GetAttribute(name)
        if attr and attr.HasAuthoredValue():
            ctx.warn(f"camera {path}: {name} is ignored; Camera.exposure uses the 'exposure' attribute only")
            break
    exposure_attr = cam.GetExposureAttr()
    exposure = float(exposure_attr.Get(ctx.time)) if exposure_attr and exposure_attr.HasAuthoredValue() else 0.0
    return Camera(
        path,
        rigid,
        vertical_fov=math.degrees(2 * math.atan(v_ap / 2 / focal)),
        horizontal_fov=math.degrees(2 * math.atan(h_ap / 2 / focal)),
        near=float(near) * axis_scale,
        far=float(far) * axis_scale,
        exposure=exposure,
    )


def framing_camera(bounds: np.ndarray, vertical_fov: float = 45.0) -> Camera:
    """A camera looking at the centre of ``bounds`` (2, 3) from above and the front-right, fitting its bounding sphere."""
    lo, hi = np.asarray(bounds, dtype=np.float64)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    dist = radius / math.sin(math.radians(vertical_fov) / 2) * 1.05
    direction = geometry.normalize(np.array([1.0, 0.8, 1.6]))
    eye = centre + direction * dist
    return Camera(
        "<framing>",
        shapes.look_at(eye, centre),
        vertical_fov=vertical_fov,
        horizontal_fov=vertical_fov,
        near=max(dist - radius * 1.5, dist * 1e-3),
        far=dist + radius * 1.5,
    )
