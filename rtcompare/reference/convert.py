"""Scene → Mitsuba 3: the same triangles, texels, lights and camera as the GL renderer sees.

Three Mitsuba scenes are built from one :class:`~rtcompare.scene.model.Scene`, each for
the estimators that need it (:class:`MitsubaScenes`):

``geometry``
    The meshes with their BSDFs and the camera; no emitters. Primary rays, AO rays and
    shadow rays are traced here, so light geometry is never seen by the camera and never
    occludes (the rasterizer draws no light geometry and its lights cast no shadow on
    each other).
``lights``
    Only the scene's lights (sphere/disk/rect shapes with ``area`` emitters, ``point``,
    ``directional``): the estimators sample them with
    ``sample_emitter_direction(..., test_visibility=False)`` and find them along BSDF-sampled
    directions, independently of what occludes them.
``direct`` / ``full``
    Geometry + lights (``direct``), plus the dome and emissive surfaces (``full``), for
    Mitsuba's native ``direct`` and ``path`` integrators.

Conventions (verified by the tests in ``tests/test_reference_convert.py``)
------------------------------------------------------------------------
- Meshes go through ``mi.Mesh`` + ``mi.traverse`` with the Scene's positions, shading
  normals and uvs; nothing is re-tessellated or re-smoothed. An instanced mesh
  (``Mesh.instances``, a PointInstancer prototype) becomes one merged ``mi.Mesh`` of all
  its copies (:func:`~rtcompare.scene.geometry.bake_instances`, float64 then float32) while
  the copies hold at most :data:`INSTANCE_BAKE_LIMIT` triangles in all, else one
  ``shapegroup`` holding the mesh once and one ``instance`` per transform (``to_world``).
  Why not always instances: on ``llvm_ad_rgb`` each ``instance`` is a separate shape in
  Dr.Jit's virtual calls and the kernels grow with them — measured here (Mitsuba 3.9.1,
  2 cores, 64², 8 spp visibility): 16 / 64 / 400 instances of a 48-triangle mesh took
  2.2 / 6.5 / 82.5 s against 1.1 / 0.8 / 1.7 s for the same copies merged. Mitsuba holds
  no emitters inside shape groups: an emissive mesh above the limit emits nothing in
  ``full`` (a warning says so).
- Textures become ``bitmap`` textures from the decoded float arrays (``raw``: float
  bitmaps are never sRGB-decoded again). Mitsuba looks up row 0 at v = 0 while the
  Scene's row 0 is the top of the image (st t = 1), so rows are flipped once here.
  ``Texture.st_transform`` (UsdTransform2d) is the bitmap's ``to_uv``; the ``black`` wrap is
  ``clamp`` on the texture with a black border texel, as in GL (``scene.textures.black_border``).
- Materials: ``principled`` with base_color, metallic, roughness and
  ``specular = F0 / 0.08`` (F0 from the material's ior, 0.04 for ior 1.5 ↔ specular 0.5);
  the specular workflow maps the luminance of ``specular_color`` to ``specular`` with
  metallic 0 (principled has no coloured dielectric F0). Normal maps: ``normalmap`` with the
  tangent-space texture re-encoded to [0, 1]; triangles with mirrored uvs (tangent sign −1) get
  the map with green negated, because Mitsuba's normal-map frame is always right-handed while
  the Scene's bitangent follows +v (``_Builder._mesh_parts``). Cut-outs: ``mask`` with a binary,
  nearest-filtered opacity (opacity >= threshold), i.e. an alpha test, not a blend.
  Every BSDF is ``twosided`` (both renderers shade back faces). ``Mesh.colors`` (vertex
  colours) become the mesh's ``vertex_color`` attribute, premultiplied by the constant
  diffuse colour, read as base_color by a ``mesh_attribute`` texture.
- SphereLight → ``sphere`` + ``area`` (radiance as given; ``treat_as_point`` → ``point`` of
  intensity L·π·r²); DiskLight → ``disk``; RectLight → ``rectangle``; DistantLight with an
  angle → a far ``sphere`` emitter at distance D subtending the angle (radius D·sin(θ/2),
  radiance E / (π·sin²(θ/2)), so the irradiance is E); angle 0 → ``directional``.
  DomeLight → ``constant`` or ``envmap`` (``bitmap=`` texture × radiance, ``to_world`` =
  the light's rotation; Mitsuba's latlong puts -Z at u = 0 and +X at u = 0.25, as Storm does).
- Camera → ``perspective`` with ``fov_axis = 'y'`` and ``Camera.fov_y(width / height)``;
  Mitsuba's camera frame is (+X left, +Y up, +Z forward), ours (+X right, +Y up, -Z forward).
- ``mi.load_dict(..., optimize=False)``: shape merging can corrupt ``scene.bbox()`` and with it
  the shadow rays of directional and environment emitters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SceneError
from ..scene.textures import binary_mask, black_border, black_border_mapping
from ..scene.model import (
    Camera,
    DiskLight,
    DistantLight,
    DomeLight,
    Material,
    RectLight,
    Scene,
    SphereLight,
    Texture,
)
from .backend import init_mitsuba

#: Instanced meshes whose copies hold at most this many triangles in all are merged into
#: one Mitsuba mesh; above it they become ``shapegroup`` + ``instance`` (module docstring).
INSTANCE_BAKE_LIMIT = 4_000_000

# F0 of the principled BSDF's dielectric layer per unit of its ``specular`` parameter.
PRINCIPLED_F0_PER_SPECULAR = 0.08
# Distance of the sphere that stands in for a DistantLight, in units of the scene's size.
SUN_DISTANCE_FACTOR = 1.0e3
MIN_SUN_DISTANCE = 1.0e3  # metres


def specular_from_ior(ior: float) -> float:
    """Principled ``specular`` giving the Fresnel F0 = ((ior − 1)/(ior + 1))² (ior 1.5 → 0.5)."""
    f0 = ((ior - 1.0) / (ior + 1.0)) ** 2
    return float(min(max(f0 / PRINCIPLED_F0_PER_SPECULAR, 0.0), 1.0))


def sun_sphere(light: DistantLight, scene_center: np.ndarray, scene_radius: float) -> tuple[np.ndarray, float, float, np.ndarray]:
    """Far sphere emitter equivalent to a DistantLight of non-zero angle.

    Returns
    -------
    center : (3,) float64, metres
    distance : float, metres (from ``scene_center``)
    radius : float, metres, D·sin(θ/2)
    radiance : (3,) float64, E / (π·sin²(θ/2))

    Notes
    -----
    Seen from ``scene_center`` the sphere subtends a cone of half-angle θ/2, so a surface
    facing it receives E = L·π·sin²(θ/2) exactly; elsewhere in the scene the error is of
    order (scene radius / D)².
    """
    d = max(MIN_SUN_DISTANCE, SUN_DISTANCE_FACTOR * max(scene_radius, 1.0))
    s = math.sin(light.half_angle)
    center = np.asarray(scene_center, dtype=np.float64) - d * np.asarray(light.direction, dtype=np.float64)
    return center, d, d * s, np.asarray(light.irradiance, dtype=np.float64) / (math.pi * s * s)


def mitsuba_camera_to_world(camera: Camera) -> np.ndarray:
    """(4, 4) Mitsuba ``to_world`` of the camera: our camera frame with X and Z negated."""
    return np.asarray(camera.world_from_camera, dtype=np.float64) @ np.diag([-1.0, 1.0, -1.0, 1.0])


def frame_to_world(position, z_axis, x_scale: float, y_scale: float, x_axis=None) -> np.ndarray:
    """(4, 4) transform taking local +Z onto ``z_axis`` at ``position`` with local X/Y scaled."""
    z = np.asarray(z_axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    if x_axis is None:
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
    else:
        x = np.asarray(x_axis, dtype=np.float64) - z * float(np.dot(x_axis, z))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x * x_scale, y * y_scale, z, position
    return m


@dataclass
class MitsubaScenes:
    """The Mitsuba scenes of one Scene at one resolution (see the module docstring).

    Attributes
    ----------
    geometry, lights : mi.Scene
    sensor : mi.Sensor
        Perspective camera of ``geometry`` (film ``width`` × ``height``).
    has_cutouts : bool
        Some material is alpha-tested: rays must step through ``mask`` holes.
    warnings : list of str
        What the conversion approximated (one line each).
    glossy_spheres : tuple of (centre (3,), radius) in metres
        Bounding spheres of the glossy meshes (see :func:`glossy_bounding_spheres`),
        towards which the guided path tracer also samples.
    """

    source: Scene
    width: int
    height: int
    geometry: Any
    lights: Any
    sensor: Any
    has_cutouts: bool
    warnings: list[str]
    glossy_spheres: tuple = ()
    _direct: Any = None
    _full: Any = None

    @property
    def direct(self):
        """Geometry + lights (no dome, no emission) for the native ``direct`` integrator."""
        if self._direct is None:
            self._direct = _Builder(self.source, self.width, self.height).load(lights=True)
        return self._direct

    @property
    def full(self):
        """Everything (lights, dome, emissive surfaces) for the colour estimators (native ``path``, ``path_custom``).

        Its emitters are sampled by brightness, not uniformly
        (:func:`rtcompare.reference.estimators.balance_emitter_sampling`), set once here.
        """
        if self._full is None:
            from .estimators import balance_emitter_sampling

            full = _Builder(self.source, self.width, self.height).load(lights=True, dome=True, emission=True)
            balance_emitter_sampling(full)
            self._full = full
        return self._full


def to_mitsuba(scene: Scene, width: int, height: int) -> MitsubaScenes:
    """Convert ``scene`` for rendering at ``width`` × ``height`` pixels."""
    init_mitsuba()
    b = _Builder(scene, width, height)
    geometry = b.load()
    lights = b.load(meshes=False, lights=True, camera=False)
    if not any(not isinstance(l, DomeLight) for l in scene.lights):
        b.warnings.append(f"{scene.name}: no light other than the dome: visibility, shading and direct are black")
    warnings = list(dict.fromkeys(b.warnings))  # one line per texture, not per use
    return MitsubaScenes(scene, width, height, geometry, lights, geometry.sensors()[0], b.has_cutouts, warnings,
                         glossy_bounding_spheres(scene))


# A mesh is a guide target of the colour path tracer when its (untextured) material
# reflects like a glossy metal: the paths diffuse -> glossy -> light through it are the
# caustics that unidirectional BSDF sampling finds only by chance.
GLOSSY_MAX_ROUGHNESS = 0.2
GLOSSY_MIN_METALLIC = 0.5
MAX_GLOSSY_SPHERES = 16


def glossy_bounding_spheres(scene: Scene) -> tuple:
    """Guide targets of the colour path tracer: (glossy mesh's sphere) × (light).

    Returns
    -------
    tuple of (centre (3,) m, radius m, GGX α, light centre (3,) m, light radius m)
        One bounding sphere (centred on its bounding box) per mesh (per instance) with a
        scalar ``metallic`` ≥ :data:`GLOSSY_MIN_METALLIC` and scalar ``roughness`` ≤
        :data:`GLOSSY_MAX_ROUGHNESS` (α = roughness², as principled), paired with each
        sphere, disk, rect or distant light (a distant one as a far sphere of its angle);
        at most :data:`MAX_GLOSSY_SPHERES`, the largest spheres first. Only a sampling
        proposal: any set leaves the estimate unbiased.
    """
    spheres = []
    for mesh in scene.meshes:
        mat = scene.materials[mesh.material] if 0 <= mesh.material < len(scene.materials) else None
        if mat is None or not isinstance(mat.metallic, (int, float)) or not isinstance(mat.roughness, (int, float)):
            continue
        if float(mat.metallic) < GLOSSY_MIN_METALLIC or float(mat.roughness) > GLOSSY_MAX_ROUGHNESS:
            continue
        pos = np.asarray(mesh.positions, dtype=np.float64)
        if pos.size == 0:
            continue
        transforms = [None] if mesh.instances is None else list(np.asarray(mesh.instances, dtype=np.float64))
        for m in transforms:
            p = pos if m is None else pos @ m[:3, :3].T + m[:3, 3]
            c = (p.min(axis=0) + p.max(axis=0)) / 2
            r = float(np.sqrt(((p - c) ** 2).sum(axis=1).max()))
            if r > 0:
                spheres.append((c, r * 1.001, float(mat.roughness) ** 2))
    spheres.sort(key=lambda s: -s[1])
    lights = []
    for light in scene.lights:
        if isinstance(light, SphereLight):
            lights.append((np.asarray(light.position, dtype=np.float64), 0.0 if light.treat_as_point else float(light.radius)))
        elif isinstance(light, DiskLight):
            lights.append((np.asarray(light.position, dtype=np.float64), float(light.radius)))
        elif isinstance(light, RectLight):
            half = (np.linalg.norm(light.u_axis) + np.linalg.norm(light.v_axis)) / 2.0
            lights.append((np.asarray(light.position, dtype=np.float64), float(half)))
        elif isinstance(light, DistantLight):
            far = 1.0e4
            lights.append((-far * np.asarray(light.direction, dtype=np.float64), far * math.sin(light.half_angle)))
    out = [(tuple(map(float, c)), r, a, tuple(map(float, lc)), float(lr)) for c, r, a in spheres for lc, lr in lights]
    return tuple(out[:MAX_GLOSSY_SPHERES])


class _Builder:
    def __init__(self, scene: Scene, width: int, height: int) -> None:
        import mitsuba as mi

        self.mi = mi
        self.scene = scene
        self.width = int(width)
        self.height = int(height)
        self.warnings: list[str] = []
        self._bitmaps: dict[tuple[int, str], Any] = {}
        self.has_cutouts = any(m.has_cutout for m in scene.materials)
        lo, hi = scene.bounds
        self.center = (lo + hi) / 2.0
        self.radius = float(np.linalg.norm(hi - lo)) / 2.0

    # ------------------------------------------------------------------ textures

    def _bitmap(self, tex: Texture, kind: str, channels: int):
        """A mi.Bitmap of the texture's data prepared for ``kind`` (cached)."""
        key = (id(tex), kind)
        if key not in self._bitmaps:
            data = np.asarray(tex.data, dtype=np.float32)
            if channels == 3:
                data = np.repeat(data[:, :, :1], 3, axis=2) if data.shape[2] < 3 else data[:, :, :3]
            else:
                data = data[:, :, :1]
            data = black_border(data, tex.wrap_s, tex.wrap_t)[0]
            if kind == "normal_mirrored":
                data = data * np.array([1.0, -1.0, 1.0], np.float32)  # see _mesh_parts
            if kind in ("normal", "normal_mirrored"):
                data = data * 0.5 + 0.5  # normalmap decodes 2x − 1
            elif kind == "cutout":
                raise AssertionError("cut-outs use _cutout_bitmap")
            self._bitmaps[key] = self.mi.Bitmap(np.ascontiguousarray(data[::-1]))
        return self._bitmaps[key]

    def _wrap(self, tex: Texture) -> str:
        # "black" is clamp on a bitmap with a black border texel (rtcompare.scene.textures.black_border)
        modes = {"black": "clamp"}
        ws, wt = modes.get(tex.wrap_s, tex.wrap_s), modes.get(tex.wrap_t, tex.wrap_t)
        if ws != wt:
            self.warnings.append(f"{tex.source}: wrap modes {tex.wrap_s}/{tex.wrap_t} differ; Mitsuba uses {tex.wrap_s} for both")
        return ws

    def _texture(self, tex: Texture, kind: str, channels: int) -> dict:
        return {
            "type": "bitmap",
            "bitmap": self._bitmap(tex, kind, channels),
            "raw": True,
            "wrap_mode": self._wrap(tex),
            "filter_type": "bilinear",
            "to_uv": self._to_uv(tex),
        }

    def _to_uv(self, tex: Texture):
        """``Texture.st_transform`` (UsdTransform2d) as the bitmap's ``to_uv``, applied before the wrap as in GL."""
        (a, b, c), (d, e, f) = tex.st_transform
        ss, os_, st, ot = black_border_mapping(tex.shape[0], tex.shape[1], tex.wrap_s, tex.wrap_t)
        # the border mapping after the transform: black wraps are clamps, so it commutes with the wrap
        return self.mi.ScalarTransform3f([[ss * a, ss * b, ss * c + os_], [st * d, st * e, st * f + ot], [0.0, 0.0, 1.0]])

    def _color(self, value, kind: str = "color"):
        if isinstance(value, Texture):
            return self._texture(value, kind, 3)
        return {"type": "rgb", "value": [float(x) for x in value]}

    def _scalar(self, value, kind: str = "scalar"):
        if isinstance(value, Texture):
            return self._texture(value, kind, 1)
        return float(value)

    # ------------------------------------------------------------------ materials

    def _bsdf(self, mat: Material, mirrored: bool = False, vertex_colors: bool = False) -> dict:
        if mat.use_specular_workflow:
            spec = mat.specular_color
            if isinstance(spec, Texture):
                f0 = float(np.dot(spec.mean[:3] if spec.mean.size >= 3 else np.repeat(spec.mean[:1], 3), [0.2126, 0.7152, 0.0722]))
                self.warnings.append(f"{mat.name}: textured specularColor replaced by its mean luminance F0 = {f0:.3f}")
            else:
                f0 = float(np.dot(spec, [0.2126, 0.7152, 0.0722]))
            specular = float(min(max(f0 / PRINCIPLED_F0_PER_SPECULAR, 0.0), 1.0))
            metallic: Any = 0.0
        else:
            specular = specular_from_ior(mat.ior)
            metallic = self._scalar(mat.metallic)
        bsdf: dict = {
            "type": "principled",
            # Mesh.colors, already multiplied by the constant diffuse colour (see _mesh)
            "base_color": {"type": "mesh_attribute", "name": "vertex_color"} if vertex_colors else self._color(mat.diffuse_color),
            "metallic": metallic,
            "roughness": self._scalar(mat.roughness),
            "specular": specular,
        }
        if mat.normal is not None:
            bsdf = {"type": "normalmap", "normalmap": self._texture(mat.normal, "normal_mirrored" if mirrored else "normal", 3), "bsdf": bsdf}
        bsdf = {"type": "twosided", "bsdf": bsdf}
        if mat.opacity_threshold > 0.0:
            if isinstance(mat.opacity, Texture):
                data = binary_mask(mat.opacity, mat.opacity_threshold)
                opacity: Any = {
                    "type": "bitmap",
                    "bitmap": self.mi.Bitmap(np.ascontiguousarray(data[::-1])),
                    "raw": True,
                    "wrap_mode": self._wrap(mat.opacity),
                    "filter_type": "nearest",
                    "to_uv": self._to_uv(mat.opacity),
                }
                bsdf = {"type": "mask", "opacity": opacity, "bsdf": bsdf}
            elif mat.opacity < mat.opacity_threshold:
                bsdf = {"type": "mask", "opacity": 0.0, "bsdf": bsdf}
        elif (isinstance(mat.opacity, Texture) or mat.opacity < 1.0):
            self.warnings.append(f"{mat.name}: partial opacity without an opacityThreshold is rendered opaque")
        return bsdf

    def _emission(self, mat: Material):
        e = mat.emissive_color
        if isinstance(e, Texture):
            return {"type": "area", "radiance": self._texture(e, "color", 3)}
        if max(e) > 0.0:
            return {"type": "area", "radiance": {"type": "rgb", "value": [float(x) for x in e]}}
        return None

    # ------------------------------------------------------------------ shapes

    def _mesh_parts(self, index: int, emission: bool, bake: bool = False) -> dict:
        """``{name: mi.Mesh}`` of one Scene mesh: one shape, or two when a normal map meets mirrored uvs.

        Mitsuba's ``normalmap`` builds its frame as (s, n × s, n) with s = ∂p/∂u: always
        right-handed. The Scene's tangent frame (MikkTSpace-style, what GL uses) is
        (t, w·(n × t), n), whose bitangent follows +v; where the uvs are mirrored
        (tangent sign w = −1) the two differ by the sign of the bitangent, i.e. of the
        map's green channel. Those triangles therefore become a shape of their own whose
        normal map has green negated, and both renderers perturb towards the same side.
        """
        m = self.scene.meshes[index]
        mat = self.scene.materials[m.material]
        if mat.normal is None or m.tangents is None or m.uvs is None:
            return {f"mesh{index}": self._mesh(index, emission, m.indices, bake=bake)}
        w = np.asarray(m.tangents, dtype=np.float64)[:, 3][np.asarray(m.indices)]
        mirrored = w.sum(axis=1) < 0.0  # a triangle's corners share one handedness but for degenerate uvs
        if not mirrored.any():
            return {f"mesh{index}": self._mesh(index, emission, m.indices, bake=bake)}
        parts = {}
        if (~mirrored).any():
            parts[f"mesh{index}"] = self._mesh(index, emission, m.indices[~mirrored], bake=bake)
        parts[f"mesh{index}m"] = self._mesh(index, emission, m.indices[mirrored], mirrored=True, bake=bake)
        return parts

    def _mesh(self, index: int, emission: bool, faces: np.ndarray, mirrored: bool = False, bake: bool = False):
        mi = self.mi
        m = self.scene.meshes[index]
        mat = self.scene.materials[m.material]
        props = mi.Properties()
        props["bsdf"] = mi.load_dict(self._bsdf(mat, mirrored, vertex_colors=m.colors is not None))
        positions, normals, uvs = m.positions, m.normals, m.uvs
        colors = self._vertex_colors(m, mat)
        if bake:
            from ..scene.geometry import bake_instances

            positions, normals, faces = bake_instances(m.positions, m.normals, faces, m.instances)
            uvs = np.tile(m.uvs, (m.instance_count, 1)) if m.uvs is not None else None
            colors = np.tile(colors, (m.instance_count, 1)) if colors is not None else None
        if emission and m.instances is not None and not bake:
            if self._emission(mat) is not None:
                self.warnings.append(f"mesh {m.name}: emissive instanced mesh; Mitsuba shape groups hold no emitters, so it does not emit")
        elif emission:
            em = self._emission(mat)
            if em is not None:
                props["emitter"] = mi.load_dict(em)
        has_uv = uvs is not None
        mesh = mi.Mesh(
            f"mesh{index}" + ("m" if mirrored else ""),
            vertex_count=int(positions.shape[0]),
            face_count=int(faces.shape[0]),
            props=props,
            has_vertex_normals=True,
            has_vertex_texcoords=has_uv,
        )
        params = mi.traverse(mesh)
        params["vertex_positions"] = mi.Float(np.ascontiguousarray(positions, dtype=np.float32).reshape(-1))
        params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, dtype=np.float32).reshape(-1))
        params["faces"] = mi.UInt32(np.ascontiguousarray(faces, dtype=np.uint32).reshape(-1))
        if has_uv:
            params["vertex_texcoords"] = mi.Float(np.ascontiguousarray(uvs, dtype=np.float32).reshape(-1))
        params.update()
        if colors is not None:
            mesh.add_attribute("vertex_color", 3, np.ascontiguousarray(colors, dtype=np.float32).reshape(-1).tolist())
        return mesh

    def _vertex_colors(self, m, mat: Material):
        """(N, 3) base colour per vertex: ``Mesh.colors`` × the constant diffuse colour, or None.

        Mitsuba's ``mesh_attribute`` texture cannot be multiplied by another texture, so a
        textured diffuse colour under vertex colours uses the texture's mean (with a warning;
        the loader never makes this: a primvar reader replaces the diffuse input).
        """
        if m.colors is None:
            return None
        base = mat.diffuse_color
        if isinstance(base, Texture):
            mean = base.mean[:3] if base.mean.size >= 3 else np.repeat(base.mean[:1], 3)
            self.warnings.append(f"mesh {m.name}: vertex colours over a textured diffuse colour; Mitsuba uses the texture's mean")
            base = mean
        return np.asarray(m.colors, dtype=np.float64) * np.asarray(base, dtype=np.float64)

    def _lights(self) -> dict:
        mi = self.mi
        out: dict = {}
        for i, light in enumerate(self.scene.lights):
            key = f"light{i}"
            if isinstance(light, SphereLight):
                if light.treat_as_point or light.radius <= 0.0:
                    out[key] = {"type": "point", "position": list(light.position), "intensity": _rgb(light.intensity)}
                else:
                    out[key] = {
                        "type": "sphere",
                        "center": list(light.position),
                        "radius": light.radius,
                        "emitter": {"type": "area", "radiance": _rgb(light.radiance)},
                    }
            elif isinstance(light, DistantLight):
                if light.angle <= 0.0:
                    out[key] = {"type": "directional", "direction": list(light.direction), "irradiance": _rgb(light.irradiance)}
                else:
                    if light.angle < 0.5:
                        self.warnings.append(f"{light.name}: angle {light.angle}° < 0.5°: float32 cone sampling biases the irradiance (about +10 % at 0.1°)")
                    c, _, r, radiance = sun_sphere(light, self.center, self.radius)
                    out[key] = {"type": "sphere", "center": c.tolist(), "radius": r, "emitter": {"type": "area", "radiance": _rgb(radiance)}}
            elif isinstance(light, DiskLight):
                m = frame_to_world(light.position, light.normal, light.radius, light.radius)
                out[key] = {"type": "disk", "to_world": mi.ScalarTransform4f(m.tolist()), "emitter": {"type": "area", "radiance": _rgb(light.radiance)}}
            elif isinstance(light, RectLight):
                u = np.asarray(light.u_axis)
                v = np.asarray(light.v_axis)
                n = light.normal
                # Columns (-u/2, v/2, n) keep the determinant positive with +Z = the emission side.
                m = np.eye(4)
                m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = -u / 2.0, v / 2.0, n, light.position
                out[key] = {"type": "rectangle", "to_world": mi.ScalarTransform4f(m.tolist()), "emitter": {"type": "area", "radiance": _rgb(light.radiance)}}
            elif isinstance(light, DomeLight):
                continue
            else:  # pragma: no cover - the model has no other light types
                raise SceneError(f"{self.scene.name}: unsupported light {type(light).__name__}")
        return out

    def _dome(self):
        dome = self.scene.dome
        if dome is None:
            return None
        if dome.texture is None:
            return {"type": "constant", "radiance": _rgb(dome.radiance)}
        data = np.asarray(dome.texture.data, dtype=np.float32)
        data = np.repeat(data[:, :, :1], 3, axis=2) if data.shape[2] < 3 else data[:, :, :3]
        data = data * np.asarray(dome.radiance, dtype=np.float32)
        m = np.eye(4)
        m[:3, :3] = dome.world_from_light
        return {"type": "envmap", "bitmap": self.mi.Bitmap(np.ascontiguousarray(data)), "to_world": self.mi.ScalarTransform4f(m.tolist())}

    def _sensor(self) -> dict:
        cam = self.scene.camera
        return {
            "type": "perspective",
            "to_world": self.mi.ScalarTransform4f(mitsuba_camera_to_world(cam).tolist()),
            "fov": float(cam.fov_y(self.width / self.height)),
            "fov_axis": "y",
            "near_clip": float(cam.near),
            "far_clip": float(cam.far),
            "film": {"type": "hdrfilm", "width": self.width, "height": self.height, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": 1},
        }

    def load(self, *, meshes: bool = True, lights: bool = False, dome: bool = False, emission: bool = False, camera: bool = True):
        d: dict = {"type": "scene"}
        if camera:
            d["sensor"] = self._sensor()
        if meshes:
            for i in range(len(self.scene.meshes)):
                m = self.scene.meshes[i]
                if not m.triangle_count:
                    continue
                if m.instances is None:
                    d.update(self._mesh_parts(i, emission))
                elif 0 < m.instance_count * m.triangle_count <= INSTANCE_BAKE_LIMIT:
                    d.update(self._mesh_parts(i, emission, bake=True))
                elif m.instance_count:
                    for name, part in self._mesh_parts(i, emission).items():
                        d[f"group_{name}"] = {"type": "shapegroup", "mesh": part}
                        for k, xf in enumerate(m.instances):
                            d[f"{name}_instance{k}"] = {
                                "type": "instance",
                                "shapegroup": {"type": "ref", "id": f"group_{name}"},
                                "to_world": self.mi.ScalarTransform4f([[float(x) for x in row] for row in xf]),
                            }
        if lights:
            d.update(self._lights())
        if dome:
            env = self._dome()
            if env is not None:
                d["dome"] = env
        return self.mi.load_dict(d, optimize=False)


def _rgb(v) -> dict:
    return {"type": "rgb", "value": [float(x) for x in np.asarray(v, dtype=np.float64).reshape(3)]}
