"""The neutral scene model that sits between USD and both renderers.

Everything is in world space, in metres, right-handed, +Y up; colours are linear
RGB. The USD loader converts a stage's ``upAxis`` and ``metersPerUnit`` into this
frame, fan-triangulates polygons, resolves primvar interpolation and decodes
textures once, so that the GL renderer and the Mitsuba reference see exactly the
same triangles, texels, camera and light radiometry.

All classes are frozen dataclasses. Array fields are made read-only in
``__post_init__`` so that a renderer cannot change a scene behind the other's
back; equality is identity (``eq=False``) because arrays have no useful ``==``.

Units
-----
radiance
    W m⁻² sr⁻¹ per RGB channel (UsdLux treats ``intensity`` as luminance in nits;
    rtcompare reads the same numbers as radiance).
irradiance
    W m⁻².
lengths
    metres.
angles
    degrees in the dataclasses (as USD authors them), radians in the maths.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, fields
from typing import Union

import numpy as np

from .geometry import box_corners

Vec3 = tuple[float, float, float]

WRAP_MODES = ("repeat", "clamp", "mirror", "black")


def perspective_matrix(fov_y_degrees: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL clip-from-view perspective matrix (looks down −Z, depth to [−1, 1]).

    Shared by the camera and the GL renderer's perspective shadow maps.
    """
    t = math.tan(math.radians(fov_y_degrees) / 2.0)
    p = np.zeros((4, 4))
    p[0, 0] = 1.0 / (t * aspect)
    p[1, 1] = 1.0 / t
    p[2, 2] = -(far + near) / (far - near)
    p[2, 3] = -2.0 * far * near / (far - near)
    p[3, 2] = -1.0
    return p


def _frozen_array(value, dtype, shape_tail: tuple[int, ...] | None, name: str) -> np.ndarray:
    """Return ``value`` as a read-only contiguous array, checking its trailing shape."""
    arr = np.ascontiguousarray(value, dtype=dtype)
    if shape_tail is not None:
        if arr.ndim != len(shape_tail) + 1 or any(
            want is not None and got != want for got, want in zip(arr.shape[1:], shape_tail)
        ):
            tail = ", ".join("*" if s is None else str(s) for s in shape_tail)
            raise ValueError(f"{name}: expected shape (N, {tail}), got {arr.shape}")
    arr.setflags(write=False)
    return arr


def _vec3(value, name: str) -> Vec3:
    v = tuple(float(x) for x in np.asarray(value, dtype=np.float64).reshape(-1))
    if len(v) != 3:
        raise ValueError(f"{name}: expected 3 components, got {len(v)}")
    return v  # type: ignore[return-value]


# --------------------------------------------------------------------------- textures


@dataclass(frozen=True, eq=False)
class Texture:
    """A decoded texture (UsdUVTexture), shared by both renderers.

    Attributes
    ----------
    data : (H, W, C) float32
        Linear values with the texture's ``scale`` and ``bias`` already applied and
        the output channel(s) already selected (C is 1 for ``r``/``g``/``b``/``a``
        outputs, 3 for ``rgb``). Row 0 is the *top* of the image, as image files
        store it; texture coordinate ``(s, t) = (0, 0)`` is the bottom-left
        corner (USD convention), i.e. row ``H - 1``.
    source : str
        Resolved path of the image file, or ``"<generated>"``.
    channels : str
        The UsdUVTexture output the material reads: ``"rgb"``, ``"r"``, ``"g"``,
        ``"b"`` or ``"a"``.
    color_space : {"sRGB", "raw", "ACEScg"}
        How the file's values were decoded (sRGB → linear, raw, or ACEScg → linear
        Rec.709 primaries).
    wrap_s, wrap_t : {"repeat", "clamp", "mirror", "black"}
        Addressing outside [0, 1] (USD's ``useMetadata`` resolves to ``repeat``).
    uv_set : str
        Name of the primvar the texture coordinates come from (normally ``"st"``).
    st_transform : ((3,) float, (3,) float)
        Affine map of the coordinates before the lookup and the wrap (UsdTransform2d):
        ``s' = a·s + b·t + c``, ``t' = d·s + e·t + f`` for rows ``(a, b, c), (d, e, f)``.
        Identity by default.
    """

    data: np.ndarray
    source: str = "<generated>"
    channels: str = "rgb"
    color_space: str = "raw"
    wrap_s: str = "repeat"
    wrap_t: str = "repeat"
    uv_set: str = "st"
    st_transform: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))

    def __post_init__(self) -> None:
        data = np.asarray(self.data, dtype=np.float32)
        if data.ndim == 2:
            data = data[:, :, None]
        if data.ndim != 3 or data.shape[2] not in (1, 2, 3, 4) or data.shape[0] < 1 or data.shape[1] < 1:
            raise ValueError(f"texture {self.source}: expected (H, W, C) data, got {data.shape}")
        object.__setattr__(self, "data", _frozen_array(data, np.float32, None, "texture data"))
        for wrap in (self.wrap_s, self.wrap_t):
            if wrap not in WRAP_MODES:
                raise ValueError(f"texture {self.source}: unknown wrap mode {wrap!r}")
        m = np.asarray(self.st_transform, dtype=np.float64)
        if m.shape != (2, 3) or not np.all(np.isfinite(m)):
            raise ValueError(f"texture {self.source}: st_transform must be 2×3 finite, got {m.shape}")
        object.__setattr__(self, "st_transform", tuple(tuple(float(x) for x in row) for row in m))

    @property
    def has_st_transform(self) -> bool:
        """Whether :attr:`st_transform` is not the identity."""
        return self.st_transform != ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))

    @property
    def shape(self) -> tuple[int, int, int]:
        """(H, W, C) of the decoded data."""
        return tuple(self.data.shape)  # type: ignore[return-value]

    @property
    def mean(self) -> np.ndarray:
        """(C,) float64 mean texel value (plain average over texels)."""
        return self.data.reshape(-1, self.data.shape[2]).mean(axis=0, dtype=np.float64)


ColorInput = Union[Vec3, Texture]
ScalarInput = Union[float, Texture]


# --------------------------------------------------------------------------- materials


@dataclass(frozen=True, eq=False)
class Material:
    """A UsdPreviewSurface material; each input is a constant or a :class:`Texture`.

    Attributes
    ----------
    name : str
        Prim path of the Material (or a generated name).
    diffuse_color : (3,) float or Texture
        Base colour, linear RGB in [0, 1].
    metallic : float or Texture (C = 1)
        0 = dielectric, 1 = metal.
    roughness : float or Texture (C = 1)
        Perceptual roughness in [0, 1] (UsdPreviewSurface / glTF convention).
    normal : Texture (C = 3) or None
        Tangent-space normal in [-1, 1]³ (scale/bias already applied), +Z out of
        the surface; None means the geometric/shading normal is used.
    opacity : float or Texture (C = 1)
        Coverage in [0, 1].
    opacity_threshold : float
        0 disables cut-outs; otherwise a texel with ``opacity < opacity_threshold``
        is not part of the surface (alpha test), in both renderers.
    emissive_color : (3,) float or Texture
        Emitted radiance, W m⁻² sr⁻¹, linear RGB.
    use_specular_workflow : bool
        When True, ``specular_color`` gives F0 and ``metallic`` is ignored.
    specular_color : (3,) float or Texture
        F0 for the specular workflow, linear RGB.
    ior : float
        Index of refraction of the dielectric layer.
    double_sided : bool
        Whether any mesh using the material was authored ``doubleSided``.
    """

    name: str
    diffuse_color: ColorInput = (0.18, 0.18, 0.18)
    metallic: ScalarInput = 0.0
    roughness: ScalarInput = 0.5
    normal: Texture | None = None
    opacity: ScalarInput = 1.0
    opacity_threshold: float = 0.0
    emissive_color: ColorInput = (0.0, 0.0, 0.0)
    use_specular_workflow: bool = False
    specular_color: ColorInput = (0.0, 0.0, 0.0)
    ior: float = 1.5
    double_sided: bool = False

    def __post_init__(self) -> None:
        for f in ("diffuse_color", "emissive_color", "specular_color"):
            v = getattr(self, f)
            if not isinstance(v, Texture):
                object.__setattr__(self, f, _vec3(v, f"material {self.name}: {f}"))
        for f in ("metallic", "roughness", "opacity"):
            v = getattr(self, f)
            if not isinstance(v, Texture):
                object.__setattr__(self, f, float(v))
        object.__setattr__(self, "opacity_threshold", float(self.opacity_threshold))
        object.__setattr__(self, "ior", float(self.ior))

    @property
    def textures(self) -> dict[str, Texture]:
        """The inputs that are textured, by UsdPreviewSurface-style field name."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if isinstance(getattr(self, f.name), Texture)
        }

    @property
    def has_cutout(self) -> bool:
        """True when the material is alpha-tested (opacity threshold > 0 and opacity < 1 somewhere)."""
        if self.opacity_threshold <= 0.0:
            return False
        if isinstance(self.opacity, Texture):
            return bool((self.opacity.data < self.opacity_threshold).any())
        return self.opacity < self.opacity_threshold


# --------------------------------------------------------------------------- meshes


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh in world space, or one shared mesh drawn at several instance transforms.

    Attributes
    ----------
    name : str
        Prim path of the source prim.
    positions : (N, 3) float32
        Vertex positions, metres: world space, or the mesh's own space when
        ``instances`` is set.
    normals : (N, 3) float32
        Unit shading normals, in the same space as ``positions`` (authored or computed).
    indices : (T, 3) uint32
        Triangles, counter-clockwise when seen from the side the geometric
        normal ``cross(p1 - p0, p2 - p0)`` points to; the loader reverses the
        winding of ``leftHanded`` prims and of prims under a negative-determinant
        transform so that this always holds.
    material : int
        Index into :attr:`Scene.materials`.
    uvs : (N, 2) float32 or None
        Texture coordinates (USD ``st``: (0, 0) is the bottom-left of an image).
    tangents : (N, 4) float32 or None
        Unit tangent along +u in xyz and the handedness in w (±1): the bitangent
        (along +v) is ``w * cross(normal, tangent)``. Present whenever ``uvs`` is.
    double_sided : bool
        The prim's ``doubleSided`` attribute.
    instances : (K, 4, 4) float64 or None
        None: the mesh is drawn once, as it is. Otherwise the mesh is drawn K times
        (a UsdGeom.PointInstancer's prototype), copy k with world-from-mesh transform
        ``instances[k]`` (acting on column vectors, last row (0, 0, 0, 1)): world
        position ``M @ p``, world normal ``inverse(M[:3, :3]).T @ n``. The vertex
        data is stored once and both renderers draw it instanced (GL instanced draws,
        Mitsuba ``shapegroup`` + ``instance``). Winding is counter-clockwise in the
        mesh's space; a negative-determinant instance mirrors it (both renderers shade
        both sides).
    colors : (N, 3) float32 or None
        Per-vertex linear RGB factor of the base colour: the shaded base colour is
        ``material.diffuse_color × colors`` (constant or texel), interpolated across
        each triangle. Set when the material's diffuse colour reads a primvar
        (``UsdPrimvarReader_float3`` / MaterialX ``geompropvalue``; the loader then makes
        the material's own factor white) or a material-less mesh has a non-constant
        ``displayColor``. None: no per-vertex factor (white).
    """

    name: str
    positions: np.ndarray
    normals: np.ndarray
    indices: np.ndarray
    material: int = 0
    uvs: np.ndarray | None = None
    tangents: np.ndarray | None = None
    double_sided: bool = False
    instances: np.ndarray | None = None
    colors: np.ndarray | None = None

    def __post_init__(self) -> None:
        pos = _frozen_array(self.positions, np.float32, (3,), f"mesh {self.name}: positions")
        nrm = _frozen_array(self.normals, np.float32, (3,), f"mesh {self.name}: normals")
        idx = _frozen_array(self.indices, np.uint32, (3,), f"mesh {self.name}: indices")
        n = pos.shape[0]
        if nrm.shape[0] != n:
            raise ValueError(f"mesh {self.name}: {nrm.shape[0]} normals for {n} positions")
        if idx.size and int(idx.max()) >= n:
            raise ValueError(f"mesh {self.name}: index {int(idx.max())} out of range for {n} vertices")
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "normals", nrm)
        object.__setattr__(self, "indices", idx)
        if self.uvs is not None:
            uvs = _frozen_array(self.uvs, np.float32, (2,), f"mesh {self.name}: uvs")
            if uvs.shape[0] != n:
                raise ValueError(f"mesh {self.name}: {uvs.shape[0]} uvs for {n} positions")
            object.__setattr__(self, "uvs", uvs)
        if self.tangents is not None:
            tan = _frozen_array(self.tangents, np.float32, (4,), f"mesh {self.name}: tangents")
            if tan.shape[0] != n:
                raise ValueError(f"mesh {self.name}: {tan.shape[0]} tangents for {n} positions")
            object.__setattr__(self, "tangents", tan)
        if self.colors is not None:
            col = _frozen_array(self.colors, np.float32, (3,), f"mesh {self.name}: colors")
            if col.shape[0] != n:
                raise ValueError(f"mesh {self.name}: {col.shape[0]} colors for {n} positions")
            if not np.isfinite(col).all():
                raise ValueError(f"mesh {self.name}: colors contain NaN or inf")
            object.__setattr__(self, "colors", col)
        object.__setattr__(self, "material", int(self.material))
        if self.instances is not None:
            inst = np.array(self.instances, dtype=np.float64)
            if inst.ndim != 3 or inst.shape[1:] != (4, 4):
                raise ValueError(f"mesh {self.name}: instances: expected shape (K, 4, 4), got {inst.shape}")
            if not np.isfinite(inst).all():
                raise ValueError(f"mesh {self.name}: instances contain NaN or inf")
            if inst.size and not np.allclose(inst[:, 3], [0.0, 0.0, 0.0, 1.0]):
                raise ValueError(f"mesh {self.name}: instances must be affine (last row 0, 0, 0, 1)")
            inst.setflags(write=False)
            object.__setattr__(self, "instances", inst)

    @property
    def triangle_count(self) -> int:
        """Triangles stored (drawn :attr:`instance_count` times)."""
        return int(self.indices.shape[0])

    @property
    def instance_count(self) -> int:
        """How many copies are drawn: 1 for a plain mesh."""
        return 1 if self.instances is None else int(self.instances.shape[0])

    @property
    def local_bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max corner of ``positions`` as stored, metres."""
        if self.positions.shape[0] == 0:
            return np.full((2, 3), np.nan)
        return np.stack([self.positions.min(axis=0), self.positions.max(axis=0)]).astype(np.float64)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max world-space corner of every drawn copy, metres.

        Exact for instanced meshes of up to ~4M instanced vertices; beyond that the
        transformed corners of :attr:`local_bounds` (a box that contains the copies).
        """
        if self.instances is None or self.positions.shape[0] == 0:
            return self.local_bounds
        if not len(self.instances):
            return np.full((2, 3), np.nan)
        p = self.positions.astype(np.float64)
        if len(p) * len(self.instances) > (1 << 22):
            lb = self.local_bounds
            p = box_corners(lb)
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        step = max(1, (1 << 22) // max(len(p), 1))
        for start in range(0, len(self.instances), step):
            m = self.instances[start : start + step]
            w = np.einsum("kij,nj->kni", m[:, :3, :3], p) + m[:, None, :3, 3]
            lo = np.minimum(lo, w.reshape(-1, 3).min(axis=0))
            hi = np.maximum(hi, w.reshape(-1, 3).max(axis=0))
        return np.stack([lo, hi])

    def world_positions(self, k: int = 0) -> np.ndarray:
        """(N, 3) float64 world positions of copy ``k`` (the positions themselves when not instanced)."""
        p = self.positions.astype(np.float64)
        if self.instances is None:
            return p
        m = self.instances[k]
        return p @ m[:3, :3].T + m[:3, 3]


# --------------------------------------------------------------------------- lights


@dataclass(frozen=True, eq=False)
class SphereLight:
    """A spherical area light (UsdLux SphereLight).

    Attributes
    ----------
    name : str
    position : (3,) float, metres
    radius : float, metres (world-space, after the prim's scale)
    radiance : (3,) float, W m⁻² sr⁻¹
        color × intensity × 2^exposure, divided by the surface area 4πr² when the
        light is ``normalize``-d.
    treat_as_point : bool
        UsdLux ``treatAsPoint``: render as a point light of the same intensity.
    """

    name: str
    position: Vec3
    radius: float
    radiance: Vec3
    treat_as_point: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, f"light {self.name}: position"))
        object.__setattr__(self, "radiance", _vec3(self.radiance, f"light {self.name}: radiance"))
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def intensity(self) -> np.ndarray:
        """(3,) radiant intensity seen from afar, W sr⁻¹: I = L·π·r²."""
        return np.asarray(self.radiance) * math.pi * self.radius**2

    def irradiance_at(self, distance: float) -> np.ndarray:
        """(3,) unoccluded irradiance facing the light at ``distance`` metres from its centre.

        Exact for a sphere: E = L·π·(r/d)²; equal to the inverse-square law I/d².
        """
        return np.asarray(self.radiance) * math.pi * (self.radius / distance) ** 2


@dataclass(frozen=True, eq=False)
class DistantLight:
    """A directional light with an angular size (UsdLux DistantLight).

    Attributes
    ----------
    name : str
    direction : (3,) float
        Unit vector the light travels along (the prim's -Z axis in world space);
        the direction *towards* the light is ``-direction``.
    angle : float, degrees
        Angular diameter of the source (0 = a delta light).
    irradiance : (3,) float, W m⁻²
        Irradiance on a surface facing the light. For an un-normalized light
        this is radiance × π·sin²(angle/2); a ``normalize``-d light's intensity
        is the irradiance itself (UsdLux).
    """

    name: str
    direction: Vec3
    angle: float
    irradiance: Vec3

    def __post_init__(self) -> None:
        d = np.asarray(_vec3(self.direction, f"light {self.name}: direction"))
        norm = float(np.linalg.norm(d))
        if not norm > 0:
            raise ValueError(f"light {self.name}: zero direction")
        object.__setattr__(self, "direction", tuple(float(x) for x in d / norm))
        object.__setattr__(self, "irradiance", _vec3(self.irradiance, f"light {self.name}: irradiance"))
        object.__setattr__(self, "angle", float(self.angle))

    @property
    def half_angle(self) -> float:
        """Angular radius in radians."""
        return math.radians(self.angle) / 2.0

    @property
    def radiance(self) -> np.ndarray:
        """(3,) radiance of the sun disk, W m⁻² sr⁻¹ (inf for a delta light)."""
        s = math.sin(self.half_angle)
        if s <= 0.0:
            return np.full(3, np.inf)
        return np.asarray(self.irradiance) / (math.pi * s * s)


@dataclass(frozen=True, eq=False)
class DiskLight:
    """A one-sided disk area light (UsdLux DiskLight), emitting along ``normal``.

    Attributes
    ----------
    name : str
    position : (3,) float, metres — centre of the disk
    normal : (3,) float — unit emission direction (the prim's -Z axis)
    radius : float, metres
    radiance : (3,) float, W m⁻² sr⁻¹
    """

    name: str
    position: Vec3
    normal: Vec3
    radius: float
    radiance: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, f"light {self.name}: position"))
        n = np.asarray(_vec3(self.normal, f"light {self.name}: normal"))
        object.__setattr__(self, "normal", tuple(float(x) for x in n / np.linalg.norm(n)))
        object.__setattr__(self, "radiance", _vec3(self.radiance, f"light {self.name}: radiance"))
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def area(self) -> float:
        return math.pi * self.radius**2


@dataclass(frozen=True, eq=False)
class RectLight:
    """A one-sided rectangular area light (UsdLux RectLight).

    Attributes
    ----------
    name : str
    position : (3,) float, metres — centre of the rectangle
    u_axis : (3,) float, metres — full width vector (the prim's +X scaled by width)
    v_axis : (3,) float, metres — full height vector (the prim's +Y scaled by height)
    radiance : (3,) float, W m⁻² sr⁻¹
        The light emits towards ``normal = -cross(u_axis, v_axis)/|...|`` (the prim's -Z).
    """

    name: str
    position: Vec3
    u_axis: Vec3
    v_axis: Vec3
    radiance: Vec3

    def __post_init__(self) -> None:
        for f in ("position", "u_axis", "v_axis", "radiance"):
            object.__setattr__(self, f, _vec3(getattr(self, f), f"light {self.name}: {f}"))

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit emission direction."""
        n = -np.cross(self.u_axis, self.v_axis)
        return n / np.linalg.norm(n)

    @property
    def area(self) -> float:
        return float(np.linalg.norm(np.cross(self.u_axis, self.v_axis)))


@dataclass(frozen=True, eq=False)
class DomeLight:
    """Environment light at infinity (UsdLux DomeLight).

    Attributes
    ----------
    name : str
    radiance : (3,) float, W m⁻² sr⁻¹
        color × intensity × 2^exposure; multiplies ``texture`` when there is one.
    texture : Texture (C = 3) or None
        Lat-long environment image, linear. USD's latlong convention: the top row
        is +Y, and longitude is measured in the light's local frame.
    world_from_light : (3, 3) float64
        Rotation from the light's local frame to world space (no scale).
    """

    name: str
    radiance: Vec3
    texture: Texture | None = None
    world_from_light: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "radiance", _vec3(self.radiance, f"light {self.name}: radiance"))
        m = np.asarray(self.world_from_light, dtype=np.float64)
        if m.shape != (3, 3):
            raise ValueError(f"light {self.name}: world_from_light must be (3, 3)")
        m = m.copy()
        m.setflags(write=False)
        object.__setattr__(self, "world_from_light", m)

    @property
    def average_radiance(self) -> np.ndarray:
        """(3,) solid-angle-weighted mean radiance over the sphere, W m⁻² sr⁻¹.

        This is the constant ambient term the real-time renderer uses: a white
        Lambertian surface under a uniform dome of this radiance reflects it.
        """
        base = np.asarray(self.radiance, dtype=np.float64)
        if self.texture is None:
            return base
        data = self.texture.data.astype(np.float64)
        h = data.shape[0]
        # Each latlong row spans a band of solid angle proportional to cos(latitude).
        lat = (0.5 - (np.arange(h) + 0.5) / h) * math.pi
        w = np.cos(lat)[:, None]
        rgb = data[:, :, :3] if data.shape[2] >= 3 else np.repeat(data[:, :, :1], 3, axis=2)
        mean = (rgb * w[:, :, None]).sum(axis=(0, 1)) / (w.sum() * data.shape[1])
        return base * mean


Light = Union[SphereLight, DistantLight, DiskLight, RectLight, DomeLight]


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True, eq=False)
class Camera:
    """A perspective pinhole camera.

    Attributes
    ----------
    name : str
        Prim path of the camera, or ``"<framing>"`` for one the loader made up.
    world_from_camera : (4, 4) float64
        Rigid transform (rotation + translation, no scale) from camera space to
        world space. The camera looks down its -Z axis with +Y up, as in USD.
    vertical_fov : float, degrees
        Full vertical field of view of the authored aperture.
    horizontal_fov : float, degrees
        Full horizontal field of view of the authored aperture.
    near, far : float, metres
        Clipping range.
    exposure : float, stops
        Display exposure for this scene (the camera's ``exposure`` attribute,
        or a value the loader chose; see :func:`rtcompare.scene.usd.load_scene`).
    """

    name: str
    world_from_camera: np.ndarray
    vertical_fov: float
    horizontal_fov: float
    near: float = 0.1
    far: float = 1000.0
    exposure: float = 0.0

    def __post_init__(self) -> None:
        m = np.array(self.world_from_camera, dtype=np.float64)
        if m.shape != (4, 4):
            raise ValueError(f"camera {self.name}: world_from_camera must be (4, 4)")
        m.setflags(write=False)
        object.__setattr__(self, "world_from_camera", m)
        for f in ("vertical_fov", "horizontal_fov", "near", "far", "exposure"):
            object.__setattr__(self, f, float(getattr(self, f)))
        if not (0.0 < self.vertical_fov < 180.0 and 0.0 < self.horizontal_fov < 180.0):
            raise ValueError(f"camera {self.name}: field of view must be in (0°, 180°)")
        if not (0.0 < self.near < self.far):
            raise ValueError(f"camera {self.name}: clipping range must satisfy 0 < near < far")

    @property
    def position(self) -> np.ndarray:
        """(3,) float64 eye position, metres."""
        return self.world_from_camera[:3, 3].copy()

    @property
    def forward(self) -> np.ndarray:
        """(3,) unit viewing direction (camera -Z in world space)."""
        f = -self.world_from_camera[:3, 2]
        return f / np.linalg.norm(f)

    @property
    def up(self) -> np.ndarray:
        """(3,) unit up vector (camera +Y in world space)."""
        u = self.world_from_camera[:3, 1]
        return u / np.linalg.norm(u)

    @property
    def aperture_aspect(self) -> float:
        """Width / height of the authored aperture."""
        return math.tan(math.radians(self.horizontal_fov) / 2) / math.tan(math.radians(self.vertical_fov) / 2)

    def fov_y(self, aspect: float) -> float:
        """Vertical field of view in degrees for an image of ``aspect`` = width / height.

        The authored aperture is fitted inside the image (CameraUtil's "fit"
        policy): a square image of a 4:3 camera keeps the authored horizontal
        field of view and widens vertically, so nothing the camera frames is
        cropped. Both renderers call this, so they agree on the frustum.
        """
        tan_v = math.tan(math.radians(self.vertical_fov) / 2)
        tan_h = math.tan(math.radians(self.horizontal_fov) / 2)
        tan_v = max(tan_v, tan_h / aspect)
        return math.degrees(2 * math.atan(tan_v))

    def view_matrix(self) -> np.ndarray:
        """(4, 4) float64 camera-from-world."""
        return np.linalg.inv(self.world_from_camera)

    def projection_matrix(self, width: int, height: int) -> np.ndarray:
        """(4, 4) float64 OpenGL clip-from-camera for a ``width`` × ``height`` image."""
        aspect = width / height
        return perspective_matrix(self.fov_y(aspect), aspect, self.near, self.far)


# --------------------------------------------------------------------------- scene


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything both renderers need to render one view.

    Attributes
    ----------
    name : str
        Short name (a built-in scene's name, or the file's stem).
    meshes : tuple of Mesh
    materials : tuple of Material
        ``Mesh.material`` indexes this tuple.
    lights : tuple of SphereLight, DistantLight, DiskLight, RectLight, DomeLight
    camera : Camera
    source : str
        Path of the file the scene came from ('' when built in memory).
    warnings : tuple of str
        Everything the loader skipped or replaced, one line each, for the CLI and
        the report.
    meters_per_unit : float
        The stage's ``metersPerUnit`` (information only: data is in metres).
    up_axis : str
        The stage's ``upAxis`` (information only: data is Y-up).
    provenance : tuple of (kind, name, digest)
        What the scene was derived from, as authored and versioned: the loader's version,
        every composed layer's and every resolved asset's SHA-256, with paths relative to
        the root layer's folder (see :mod:`rtcompare.scene.provenance`). Empty for a scene
        built in memory.
    rig : tuple of str
        What the evaluation rig added or supplied (``"key light /Rig/KeyLight"``, ...), one
        phrase each; empty when nothing came from a rig (see :mod:`rtcompare.scene.rig`).
    load_args : tuple of str
        The command-line options that reproduce this load where they differ from the
        defaults (``("--rig", "none")``, ``("--subdiv-level", "2")``), so that a printed
        ``references build`` command builds the same scene. Not part of any hash.
    """

    name: str
    meshes: tuple[Mesh, ...]
    materials: tuple[Material, ...]
    lights: tuple[Light, ...]
    camera: Camera
    source: str = ""
    warnings: tuple[str, ...] = ()
    meters_per_unit: float = 1.0
    up_axis: str = "Y"
    provenance: tuple[tuple[str, str, str], ...] = ()
    rig: tuple[str, ...] = ()
    load_args: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "rig", tuple(str(x) for x in self.rig))
        object.__setattr__(self, "load_args", tuple(str(x) for x in self.load_args))
        object.__setattr__(self, "provenance", tuple(tuple(str(x) for x in p) for p in self.provenance))
        for f in ("meshes", "materials", "lights", "warnings"):
            object.__setattr__(self, f, tuple(getattr(self, f)))
        for mesh in self.meshes:
            if not 0 <= mesh.material < len(self.materials):
                raise ValueError(f"mesh {mesh.name}: material index {mesh.material} out of range")

    @property
    def triangle_count(self) -> int:
        """Triangles drawn (an instanced mesh counts once per copy)."""
        return sum(m.triangle_count * m.instance_count for m in self.meshes)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max corner of all meshes, metres."""
        if not self.meshes:
            return np.zeros((2, 3))
        b = np.stack([m.bounds for m in self.meshes])
        if np.isnan(b).all():
            return np.zeros((2, 3))
        return np.stack([np.nanmin(b[:, 0], axis=0), np.nanmax(b[:, 1], axis=0)])

    @property
    def dome(self) -> DomeLight | None:
        """The first DomeLight, or None (a second one is warned about by the loader)."""
        return next((l for l in self.lights if isinstance(l, DomeLight)), None)

    @property
    def emitters(self) -> tuple[Light, ...]:
        """Lights other than the dome: the ones that cast shadows."""
        return tuple(l for l in self.lights if not isinstance(l, DomeLight))

    def content_hash(self) -> str:
        """SHA-256 key of everything that affects a rendered image, the same on every machine.

        For a loaded scene it hashes :attr:`provenance` — the bytes that were authored
        (layers, textures) and the loader's version — never floats computed here: the
        loader's float64 output depends on the CPU's BLAS kernel in its last bits
        (OpenBLAS picks Haswell, SkylakeX, ... at run time), so hashing it made
        references "stale" on another CPU. Derived data is compared with a tolerance
        instead (:mod:`rtcompare.scene.fingerprint`).

        A scene built in memory has no authored file; its key is :meth:`derived_hash`,
        which is exact and so only stable on one machine (such scenes live in tests'
        temporary stores, never in the committed one).
        """
        if not self.provenance:
            return self.derived_hash()
        h = hashlib.sha256(b"rtcompare-scene-provenance-v1\n")
        for entry in sorted(self.provenance):
            h.update(("\t".join(entry) + "\n").encode("utf-8"))
        return h.hexdigest()

    def derived_hash(self) -> str:
        """Exact SHA-256 of the derived arrays (geometry, materials with texels, lights, camera).

        Not the name, source path or warnings. Bit-exact, so machine-dependent for loaded
        scenes: it is the key of in-memory scenes and of the format-1 manifests that
        ``rtcompare references rekey`` migrates, nothing else.
        """
        h = hashlib.sha256()
        _hash_into(h, (self.meshes, self.materials, self.lights, self.camera))
        return h.hexdigest()


def _hash_into(h, obj) -> None:
    """Feed a stable byte serialisation of ``obj`` into the hash ``h``."""
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"nd{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif isinstance(obj, (tuple, list)):
        h.update(f"seq{len(obj)}(".encode())
        for item in obj:
            _hash_into(h, item)
        h.update(b")")
    elif isinstance(obj, float):
        h.update(b"f" + np.float64(obj).tobytes())
    elif isinstance(obj, (bool, int, str)) or obj is None:
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
    elif hasattr(obj, "__dataclass_fields__"):
        h.update(type(obj).__name__.encode())
        for f in fields(obj):
            if f.name in ("name", "source"):
                continue
            if f.name in ("instances", "colors") and getattr(obj, f.name) is None:
                continue  # a plain mesh hashes as it did before instancing / vertex colours existed (format-1 keys)
            _hash_into(h, getattr(obj, f.name))
    else:
        raise TypeError(f"cannot hash {type(obj).__name__}")
