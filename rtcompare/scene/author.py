"""Author the built-in scenes as .usda files (``python -m rtcompare.scene.author``).

Writes ``references/scenes/<name>.usda`` for every name in
:data:`rtcompare.scene.builtin.BUILTIN_SCENES`, plus the textures they use in
``references/scenes/textures/``. The output is deterministic (re-running it on
an unchanged script changes no byte) and is committed: the references are
rendered from these files.

Every scene is in metres, Y up, with a square camera (horizontal aperture =
vertical aperture, scored at 512×512), a ground plane sized to fill the view, a
key light with a physical size (a SphereLight, or a DistantLight for
``distant_sun``) and a dim constant DomeLight for ambient light. Light radiance
is chosen so that the lit grey ground (albedo 0.5) reads about 0.5 in display
values at exposure 0, i.e. a linear radiance of about 0.21:
``albedo · (E / π + L_dome) ≈ 0.214``.

Scenes (what each one tests):

box_on_plane
    A rough grey cube and a polished metal sphere on a normal-mapped tiled
    ground, under a 0.3 m sphere light: normal mapping, shading, soft shadows.
contact_shadows
    Thin poles and pens (1–3 cm radius, 0.5–1.5 m, some leaning) under a 0.5 m
    sphere light: penumbrae that are sharp at the contact and widen with
    distance (contact hardening, PCSS).
crevices
    Stacked boxes, a corner of two walls, steps and a torus lying on the
    ground: ambient occlusion in creases and corners.
relief
    A 128×128 height-field relief (bumps, grooves, a raised panel) on a wall,
    lit at a grazing angle: fine shadow and AO detail.
material_grid
    4×4 spheres over metallic (rows) × roughness (columns): shading.
distant_sun
    A DistantLight of 1° (normalized: intensity is the irradiance) at 35°
    elevation over a table, a pole, boxes and a raised sphere: orthographic
    soft shadows.
instanced_looks
    A PointInstancer scattering brass balls and clay blocks (rotations, scales,
    one invisibleId) whose looks are a MaterialX document written beside the
    scene (``instanced_looks.mtlx``: standard_surface brass, open_pbr_surface
    clay), on a ground whose colour is a per-vertex ``displayColor`` read by a
    ``UsdPrimvarReader_float3``: the asset features of issue 10 in a scene with
    committed references. Authored here (no third-party bytes).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ..fsutil import atomic_path
from . import geometry, shapes
from .builtin import BUILTIN_SCENES, SCENES_DIR, TEXTURES_DIR

IMAGE_SIZE = 512
APERTURE_MM = 24.0  # both apertures: square frame
GROUND_ALBEDO = 0.5
TARGET_LINEAR = 0.214  # sRGB 0.5
GROUND_NORMAL_TEXTURE = "box_on_plane_ground_n.png"


# --------------------------------------------------------------------------- radiometry helpers


def direct_irradiance_target(dome_radiance: float, albedo: float = GROUND_ALBEDO) -> float:
    """Direct irradiance E (W m⁻²) so that ``albedo · (E/π + L_dome)`` is the target display value."""
    return math.pi * max(TARGET_LINEAR / albedo - dome_radiance, 0.05)


def sphere_light_radiance(irradiance: float, light_pos, radius: float, point, normal=(0.0, 1.0, 0.0)) -> float:
    """Radiance L of a sphere light giving ``irradiance`` at ``point`` with ``normal``.

    Exact for a sphere entirely above the point's horizon: E = L·π·(r/d)²·cosθ.
    """
    d_vec = np.asarray(light_pos, float) - np.asarray(point, float)
    d = float(np.linalg.norm(d_vec))
    cos = float(np.dot(d_vec / d, geometry.normalize(np.asarray(normal, float))))
    return irradiance / (math.pi * (radius / d) ** 2 * cos)


def focal_length_mm(vertical_fov_deg: float) -> float:
    """Focal length (mm) giving ``vertical_fov_deg`` with the square :data:`APERTURE_MM` frame."""
    return APERTURE_MM / 2 / math.tan(math.radians(vertical_fov_deg) / 2)


def ground_half_size(eye, target, fov_deg: float, margin: float = 1.15, far: float = 14.0) -> float:
    """Half the side of a square ground centred at the origin that covers the view's footprint on y = 0.

    Corner rays that miss the ground (above the horizon) count with their point
    at ``far`` metres, so the plane then reaches ``far`` and the horizon region
    is still ground.
    """
    m = shapes.look_at(eye, target)
    t = math.tan(math.radians(fov_deg) / 2)
    eye = np.asarray(eye, float)
    pts = []
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            d = m[:3, :3] @ np.array([sx * t, sy * t, -1.0])
            d /= np.linalg.norm(d)
            if d[1] < -1e-6:
                s = -eye[1] / d[1]
                p = eye + d * min(s, far)
            else:
                p = eye + d * far
            pts.append(p)
    pts = np.asarray(pts)
    return float(np.abs(pts[:, [0, 2]]).max() * margin)


# --------------------------------------------------------------------------- texture


def ground_normal_map(size: int = 256, tiles: int = 2) -> np.ndarray:
    """(size, size, 3) float in [0, 1]: an encoded tangent-space normal map of bevelled tiles with round studs.

    Encoding ``(n + 1) / 2``; the material decodes it with scale 2, bias -1.
    Rows run top (t = 1) to bottom (t = 0); +Y of the normal points to +t.
    """
    i, j = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    u = (j + 0.5) / size
    v = 1.0 - (i + 0.5) / size
    fu, fv = (u * tiles) % 1.0, (v * tiles) % 1.0
    edge = np.minimum(np.minimum(fu, 1 - fu), np.minimum(fv, 1 - fv))  # distance to the tile border, in tiles
    bevel = 0.08
    h = np.clip(edge / bevel, 0.0, 1.0)
    h = h * h * (3 - 2 * h)  # smoothstep bevel
    # One round stud in the middle of each tile.
    r = np.hypot(fu - 0.5, fv - 0.5)
    stud = np.clip(1 - (r / 0.18) ** 2, 0.0, None) ** 0.5
    height = 0.012 * h + 0.01 * stud  # metres over a tile of 1 / tiles texture units
    du = 1.0 / size  # metres per texel: one texture repeat spans 1 m of ground (st_per_metre = 1)
    dh_du = np.gradient(height, axis=1) / du
    dh_dv = -np.gradient(height, axis=0) / du
    n = np.stack([-dh_du, -dh_dv, np.ones_like(height)], axis=-1)
    n = geometry.normalize(n)
    return (n + 1.0) / 2.0


# --------------------------------------------------------------------------- USD helpers


class _Author:
    """Helpers around one in-memory stage."""

    def __init__(self, name: str):
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

        self.Gf, self.Sdf, self.Usd, self.UsdGeom, self.UsdLux, self.UsdShade = Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade
        self.name = name
        self.stage = Usd.Stage.CreateInMemory(f"{name}.usda")
        s = self.stage
        UsdGeom.SetStageUpAxis(s, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(s, 1.0)
        world = UsdGeom.Xform.Define(s, "/World")
        s.SetDefaultPrim(world.GetPrim())
        UsdGeom.Scope.Define(s, "/World/Looks")
        UsdGeom.Xform.Define(s, "/World/Geom")
        UsdGeom.Xform.Define(s, "/World/Lights")
        s.GetRootLayer().documentation = (
            f"rtcompare built-in scene '{name}'. Generated by 'python -m rtcompare.scene.author'; do not edit by hand."
        )
        s.GetRootLayer().customLayerData = {"cameraSettings": {"boundCamera": "/World/Camera"}}

    # ---- materials
    def material(self, name, diffuse, roughness, metallic=0.0, normal_texture=None):
        Sdf, UsdShade, Gf = self.Sdf, self.UsdShade, self.Gf
        path = f"/World/Looks/{name}"
        mat = UsdShade.Material.Define(self.stage, path)
        sh = UsdShade.Shader.Define(self.stage, f"{path}/PreviewSurface")
        sh.CreateIdAttr("UsdPreviewSurface")
        sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*map(float, diffuse)))
        sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(roughness))
        sh.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(float(metallic))
        sh.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0)
        mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        if normal_texture:
            reader = UsdShade.Shader.Define(self.stage, f"{path}/uv_reader")
            reader.CreateIdAttr("UsdPrimvarReader_float2")
            reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
            reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
            tex = UsdShade.Shader.Define(self.stage, f"{path}/normal_texture")
            tex.CreateIdAttr("UsdUVTexture")
            tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(normal_texture))
            tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
            tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
            tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
            tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
            tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2, 2, 2, 1))
            tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1, -1, -1, 0))
            tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
            sh.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(tex.ConnectableAPI(), "rgb")
        return mat

    def vertex_color_material(self, name, roughness, varname="displayColor"):
        """UsdPreviewSurface whose diffuseColor is the primvar ``varname`` (UsdPrimvarReader_float3)."""
        Sdf, UsdShade, Gf = self.Sdf, self.UsdShade, self.Gf
        path = f"/World/Looks/{name}"
        mat = UsdShade.Material.Define(self.stage, path)
        sh = UsdShade.Shader.Define(self.stage, f"{path}/PreviewSurface")
        sh.CreateIdAttr("UsdPreviewSurface")
        reader = UsdShade.Shader.Define(self.stage, f"{path}/color_reader")
        reader.CreateIdAttr("UsdPrimvarReader_float3")
        reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set(varname)
        reader.CreateInput("fallback", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(GROUND_ALBEDO, GROUND_ALBEDO, GROUND_ALBEDO))
        reader.CreateOutput("result", Sdf.ValueTypeNames.Float3)
        sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(reader.ConnectableAPI(), "result")
        sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(roughness))
        sh.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
        mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        return mat

    def bind_path(self, prim, material_path: str):
        """Bind to a material that only a referenced MaterialX document defines (usd-core cannot compose it)."""
        self.UsdShade.MaterialBindingAPI.Apply(prim)
        prim.CreateRelationship("material:binding").SetTargets([self.Sdf.Path(material_path)])

    def bind(self, prim, mat):
        self.UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat)

    # ---- transforms
    def xform(self, prim, translate=None, rotate=None, scale=None, offset=None):
        """translate · rotateXYZ · translate:offset · scale (USD op order, applied right to left)."""
        x = self.UsdGeom.Xformable(prim)
        Gf = self.Gf
        if translate is not None:
            x.AddTranslateOp().Set(Gf.Vec3d(*map(float, translate)))
        if rotate is not None:
            x.AddRotateXYZOp().Set(Gf.Vec3f(*map(float, rotate)))
        if offset is not None:
            x.AddTranslateOp(opSuffix="offset").Set(Gf.Vec3d(*map(float, offset)))
        if scale is not None:
            x.AddScaleOp().Set(Gf.Vec3f(*map(float, scale)))

    # ---- geometry
    def mesh(self, name, points, quads_or_tris, normals, st, material, counts=None):
        UsdGeom, Sdf, Gf = self.UsdGeom, self.Sdf, self.Gf
        m = UsdGeom.Mesh.Define(self.stage, f"/World/Geom/{name}")
        faces = np.asarray(quads_or_tris, dtype=np.int64)
        pts = np.asarray(points, dtype=np.float64)
        m.CreatePointsAttr([Gf.Vec3f(*map(float, p)) for p in pts])
        m.CreateFaceVertexCountsAttr([int(faces.shape[1])] * len(faces))
        m.CreateFaceVertexIndicesAttr([int(i) for i in faces.reshape(-1)])
        m.CreateSubdivisionSchemeAttr("none")
        m.CreateExtentAttr([Gf.Vec3f(*map(float, pts.min(0))), Gf.Vec3f(*map(float, pts.max(0)))])
        api = UsdGeom.PrimvarsAPI(m.GetPrim())
        pv = api.CreatePrimvar("normals", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.vertex)
        pv.Set([Gf.Vec3f(*map(float, n)) for n in np.asarray(normals)])
        pv = api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
        pv.Set([Gf.Vec2f(*map(float, t)) for t in np.asarray(st)])
        self.bind(m.GetPrim(), material)
        return m.GetPrim()

    def cube(self, name, size_xyz, translate, material, rotate=None):
        c = self.UsdGeom.Cube.Define(self.stage, f"/World/Geom/{name}")
        c.CreateSizeAttr(1.0)
        self.xform(c.GetPrim(), translate=translate, rotate=rotate, scale=size_xyz)
        self.bind(c.GetPrim(), material)
        return c.GetPrim()

    def sphere(self, name, radius, translate, material):
        s = self.UsdGeom.Sphere.Define(self.stage, f"/World/Geom/{name}")
        s.CreateRadiusAttr(float(radius))
        self.xform(s.GetPrim(), translate=translate)
        self.bind(s.GetPrim(), material)
        return s.GetPrim()

    def pole(self, name, radius, height, base, material, lean=(0.0, 0.0, 0.0)):
        """A Y-axis cylinder standing on ``base``, tilted by ``lean`` (degrees XYZ) about its base."""
        c = self.UsdGeom.Cylinder.Define(self.stage, f"/World/Geom/{name}")
        c.CreateRadiusAttr(float(radius))
        c.CreateHeightAttr(float(height))
        c.CreateAxisAttr("Y")
        self.xform(c.GetPrim(), translate=base, rotate=lean, offset=(0.0, height / 2, 0.0))
        self.bind(c.GetPrim(), material)
        return c.GetPrim()

    def ground(self, half_size, material, segments=16, st_per_metre=1.0):
        """A square grid on y = 0, normal +Y; st = (x, -z)·st_per_metre so the tangent frame is (+X, -Z, +Y)."""
        n = segments
        xs = np.linspace(-half_size, half_size, n + 1)
        zz, xx = np.meshgrid(xs, xs, indexing="ij")
        pts = np.stack([xx.reshape(-1), np.zeros(xx.size), zz.reshape(-1)], 1)
        idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
        a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
        quads = np.stack([a, b, c, d], -1).reshape(-1, 4)
        st = np.stack([pts[:, 0], -pts[:, 2]], 1) * st_per_metre
        nrm = np.tile([0.0, 1.0, 0.0], (len(pts), 1))
        return self.mesh("Ground", pts, quads, nrm, st, material)

    # ---- lights and camera
    def sphere_light(self, name, position, radius, radiance, color=(1.0, 1.0, 1.0)):
        light = self.UsdLux.SphereLight.Define(self.stage, f"/World/Lights/{name}")
        light.CreateRadiusAttr(float(radius))
        light.CreateIntensityAttr(float(radiance))
        light.CreateColorAttr(self.Gf.Vec3f(*map(float, color)))
        light.CreateNormalizeAttr(False)
        light.CreateTreatAsPointAttr(False)
        self.xform(light.GetPrim(), translate=position)
        return light

    def distant_light(self, name, direction_to_light, angle, irradiance):
        """A normalized DistantLight (intensity = irradiance on a surface facing it) pointing away from ``direction_to_light``."""
        light = self.UsdLux.DistantLight.Define(self.stage, f"/World/Lights/{name}")
        light.CreateAngleAttr(float(angle))
        light.CreateIntensityAttr(float(irradiance))
        light.CreateNormalizeAttr(True)
        light.CreateColorAttr(self.Gf.Vec3f(1.0, 1.0, 1.0))
        # The light shines along its local -Z: aim -Z at -direction_to_light.
        m = shapes.look_at((0.0, 0.0, 0.0), -np.asarray(direction_to_light, float), up=(0.0, 1.0, 0.0) if abs(direction_to_light[1]) < 0.99 else (1.0, 0.0, 0.0))
        self.UsdGeom.Xformable(light.GetPrim()).AddTransformOp().Set(self.Gf.Matrix4d(m.T.tolist()))
        return light

    def dome_light(self, radiance):
        light = self.UsdLux.DomeLight.Define(self.stage, "/World/Lights/Ambient")
        light.CreateIntensityAttr(float(radiance))
        light.CreateColorAttr(self.Gf.Vec3f(1.0, 1.0, 1.0))
        return light

    def camera(self, eye, target, fov_deg, near=0.05, far=100.0):
        cam = self.UsdGeom.Camera.Define(self.stage, "/World/Camera")
        cam.CreateProjectionAttr("perspective")
        cam.CreateFocalLengthAttr(float(focal_length_mm(fov_deg)))
        cam.CreateHorizontalApertureAttr(APERTURE_MM)
        cam.CreateVerticalApertureAttr(APERTURE_MM)
        cam.CreateClippingRangeAttr(self.Gf.Vec2f(near, far))
        m = shapes.look_at(eye, target)
        self.UsdGeom.Xformable(cam.GetPrim()).AddTransformOp().Set(self.Gf.Matrix4d(m.T.tolist()))
        return cam

    def write(self, path: Path) -> None:
        with atomic_path(path) as tmp:
            self.stage.GetRootLayer().Export(str(tmp))


def _grid_quads(nu: int, nv: int, periodic_u=False, periodic_v=False) -> np.ndarray:
    """(nu·nv, 4) quads over a (nv+1)×(nu+1) vertex grid (row-major, v rows)."""
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nv + 1, nu + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    return np.stack([a, b, c, d], -1).reshape(-1, 4)


def _orient(points, quads, normals):
    """Reverse every quad if the first one winds against its vertex normal."""
    q = quads[0]
    fn = np.cross(points[q[1]] - points[q[0]], points[q[2]] - points[q[0]])
    if np.dot(fn, normals[q].sum(0)) < 0:
        return quads[:, ::-1].copy()
    return quads


def torus(major: float, minor: float, nu: int = 64, nv: int = 24):
    """Torus around +Y lying on y = 0 (centre at height ``minor``): (points, quads, normals, st)."""
    u, v = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1))
    phi, theta = u.reshape(-1) * 2 * math.pi, v.reshape(-1) * 2 * math.pi
    n = np.stack([np.cos(theta) * np.cos(phi), np.sin(theta), np.cos(theta) * np.sin(phi)], 1)
    ring = np.stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)], 1) * major
    p = ring + n * minor
    p[:, 1] += minor
    st = np.stack([u.reshape(-1) * 4, v.reshape(-1)], 1)
    quads = _orient(p, _grid_quads(nu, nv), n)
    return p, quads, n, st


def relief_heightfield(n: int = 128) -> np.ndarray:
    """(n+1, n+1) heights in metres over [0, 1]², row 0 at the bottom (v = 0)."""
    v, u = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    h = np.zeros_like(u)
    # Round bumps of several sizes.
    for cu, cv, r, a in ((0.22, 0.72, 0.12, 0.06), (0.45, 0.8, 0.07, 0.04), (0.62, 0.7, 0.045, 0.03), (0.78, 0.78, 0.09, 0.05), (0.3, 0.42, 0.05, 0.035)):
        d = np.hypot(u - cu, v - cv) / r
        h += a * np.sqrt(np.clip(1 - d * d, 0, None))
    # Engraved grooves (V-shaped) along u in the lower third.
    for gv in (0.12, 0.18, 0.24, 0.30):
        h -= 0.015 * np.clip(1 - np.abs(v - gv) / 0.012, 0, None) * ((u > 0.08) & (u < 0.52))
    # A raised panel with a sharp step, and a sinusoidal ripple field.
    panel = (u > 0.6) & (u < 0.9) & (v > 0.12) & (v < 0.48)
    h += 0.04 * panel
    ripple = (u > 0.6) & (u < 0.9) & (v > 0.12) & (v < 0.48)
    h += ripple * 0.008 * np.sin(u * 2 * math.pi * 14)
    return h


# --------------------------------------------------------------------------- the scenes


def _standard_ground(a: _Author, eye, target, fov, tex=None, st_per_metre=1.0, roughness=0.7, max_half_size=None):
    mat = a.material("GroundMat", (GROUND_ALBEDO,) * 3, roughness, normal_texture=tex)
    half = ground_half_size(eye, target, fov)
    if max_half_size is not None:
        half = min(half, max_half_size)
    a.ground(half, mat, st_per_metre=st_per_metre)


def box_on_plane() -> _Author:
    a = _Author("box_on_plane")
    eye, target, fov = (0.0, 3.2, 3.6), (0.0, 0.3, 0.0), 40.0
    dome = 0.15
    _standard_ground(a, eye, target, fov, tex=f"./textures/{GROUND_NORMAL_TEXTURE}", st_per_metre=1.0)
    grey = a.material("RoughGrey", (0.5, 0.5, 0.5), 0.8)
    metal = a.material("PolishedMetal", (0.95, 0.93, 0.88), 0.1, metallic=1.0)
    a.cube("Cube", (0.9, 0.9, 0.9), (-0.75, 0.45, 0.0), grey, rotate=(0.0, 25.0, 0.0))
    a.sphere("Sphere", 0.5, (0.85, 0.5, 0.35), metal)
    pos, radius = (-1.6, 2.6, -1.0), 0.3
    a.sphere_light("Key", pos, radius, sphere_light_radiance(direct_irradiance_target(dome), pos, radius, (0, 0, 0.5)))
    a.dome_light(dome)
    a.camera(eye, target, fov)
    return a


def contact_shadows() -> _Author:
    a = _Author("contact_shadows")
    eye, target, fov = (0.4, 2.9, 2.9), (0.0, 0.5, 0.0), 40.0
    dome = 0.12
    _standard_ground(a, eye, target, fov)
    pole = a.material("PoleMat", (0.6, 0.6, 0.6), 0.5)
    pen = a.material("PenMat", (0.15, 0.25, 0.6), 0.35)
    board = a.material("BoardMat", (0.62, 0.5, 0.36), 0.7)
    # Blockers whose shadows have an umbra at the contact and a penumbra that
    # widens with the distance to the ground, so that hard shadows are right at
    # the contact and wrong far from it (contact hardening, what PCSS models).
    # Poles thick enough to keep an umbra over their lower part; two pens for
    # the thin case. (name, radius, height, base, lean)
    for name, r, h, base, lean, mat in (
        ("PoleTall", 0.05, 1.5, (-0.9, 0.0, -0.3), (0, 0, 0), pole),
        ("PoleMid", 0.04, 1.0, (-0.3, 0.0, 0.2), (0, 0, -12), pole),
        ("PoleLeanBack", 0.045, 1.2, (0.35, 0.0, -0.5), (-20, 0, 0), pole),
        ("PoleShort", 0.035, 0.5, (0.8, 0.0, 0.3), (0, 0, 0), pole),
        ("PenUpright", 0.012, 0.6, (0.15, 0.0, 0.75), (0, 0, 0), pen),
        ("PenLeaning", 0.012, 0.7, (-0.65, 0.0, 0.8), (15, 0, 25), pen),
        ("PoleLeanRight", 0.04, 1.3, (1.1, 0.0, -0.6), (0, 0, -25), pole),
    ):
        a.pole(name, r, h, base, mat, lean=lean)
    # An upright board standing on its edge and a panel leaning at 35 degrees:
    # wide shadows, hard along the contact line, soft at the far edge.
    a.cube("BoardUpright", (0.7, 0.55, 0.03), (0.55, 0.275, 0.75), board, rotate=(0, -30, 0))
    a.cube("PanelLeaning", (0.6, 0.02, 0.8), (-1.25, 0.23, 0.45), board, rotate=(35, 20, 0))
    pos, radius = (-1.8, 3.0, -1.4), 0.25
    a.sphere_light("Key", pos, radius, sphere_light_radiance(direct_irradiance_target(dome), pos, radius, (0, 0, 0.3)))
    a.dome_light(dome)
    a.camera(eye, target, fov)
    return a


def crevices() -> _Author:
    a = _Author("crevices")
    eye, target, fov = (1.7, 3.4, 3.1), (-0.2, 0.35, -0.1), 40.0
    dome = 0.25
    _standard_ground(a, eye, target, fov)
    clay = a.material("Clay", (0.7, 0.68, 0.65), 0.8)
    wall = a.material("Wall", (0.6, 0.6, 0.62), 0.9)
    # Stacked boxes, each slightly rotated so the creases are not all parallel.
    a.cube("BoxBottom", (0.7, 0.35, 0.7), (-1.0, 0.175, 0.6), clay)
    a.cube("BoxMiddle", (0.5, 0.3, 0.5), (-1.0, 0.5, 0.6), clay, rotate=(0, 20, 0))
    a.cube("BoxTop", (0.3, 0.25, 0.3), (-0.95, 0.775, 0.6), clay, rotate=(0, -15, 0))
    # A corner: two walls meeting at right angles.
    a.cube("WallBack", (2.0, 1.2, 0.1), (-0.6, 0.6, -1.05), wall)
    a.cube("WallLeft", (0.1, 1.2, 1.4), (-1.55, 0.6, -0.4), wall)
    # Steps.
    for k in range(4):
        depth = 0.25 * (4 - k)
        a.cube(f"Step{k}", (0.9, 0.15, depth), (0.85, 0.075 + 0.15 * k, -0.8 + depth / 2), clay)
    # A torus lying on the ground (authored as a Mesh).
    p, q, n, st = torus(0.3, 0.1)
    a.mesh("Torus", p + np.array([0.45, 0.0, 0.75]), q, n, st, clay)
    pos, radius = (2.6, 3.6, 0.8), 0.4
    a.sphere_light("Key", pos, radius, sphere_light_radiance(direct_irradiance_target(dome), pos, radius, (0, 0, 0)))
    a.dome_light(dome)
    a.camera(eye, target, fov)
    return a


def relief() -> _Author:
    a = _Author("relief")
    eye, target, fov = (0.0, 1.0, 2.6), (0.0, 0.9, 0.0), 45.0
    dome = 0.12
    # The wall hides everything behind it: 3 m of ground around it is plenty.
    _standard_ground(a, eye, target, fov, max_half_size=3.0)
    stone = a.material("Stone", (0.55, 0.53, 0.5), 0.75)
    n = 128
    width, height = 2.6, 2.1
    h = relief_heightfield(n)
    v, u = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    pts = np.stack([(u - 0.5) * width, v * height, h + 0.0], -1).reshape(-1, 3)
    quads = _grid_quads(n, n)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    nrm = geometry.vertex_normals(pts, tris)
    st = np.stack([u.reshape(-1) * width, v.reshape(-1) * height], 1)
    a.mesh("Relief", pts, quads, nrm, st, stone)
    # The light grazes the wall from the left (about 12° above its plane).
    pos, radius = (-2.4, 1.5, 0.55), 0.25
    centre = (0.0, 1.05, 0.0)
    a.sphere_light("Key", pos, radius, sphere_light_radiance(1.1 * direct_irradiance_target(dome), pos, radius, centre, (0, 0, 1)))
    a.dome_light(dome)
    a.camera(eye, target, fov)
    return a


def material_grid() -> _Author:
    a = _Author("material_grid")
    eye, target, fov = (0.0, 2.6, 2.4), (0.0, 0.15, 0.05), 40.0
    dome = 0.15
    _standard_ground(a, eye, target, fov)
    metallic = (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
    roughness = (0.15, 0.4, 0.65, 0.9)
    spacing, radius = 0.5, 0.2
    for i, m in enumerate(metallic):
        for j, r in enumerate(roughness):
            mat = a.material(f"M{i}R{j}", (0.85, 0.45, 0.25), r, metallic=m)
            x = (j - 1.5) * spacing
            z = (i - 1.5) * spacing
            a.sphere(f"Sphere_M{i}_R{j}", radius, (x, radius, z), mat)
    pos, radius_l = (-1.2, 2.8, 2.2), 0.3
    a.sphere_light("Key", pos, radius_l, sphere_light_radiance(direct_irradiance_target(dome), pos, radius_l, (0, 0, 0)))
    a.dome_light(dome)
    a.camera(eye, target, fov)
    return a


def distant_sun() -> _Author:
    a = _Author("distant_sun")
    eye, target, fov = (0.5, 3.5, 3.3), (0.0, 0.4, 0.0), 42.0
    dome = 0.15
    _standard_ground(a, eye, target, fov)
    wood = a.material("Wood", (0.55, 0.4, 0.28), 0.6)
    grey = a.material("Grey", (0.6, 0.6, 0.6), 0.7)
    red = a.material("Red", (0.7, 0.15, 0.1), 0.4)
    # A table: top slab on four legs (shadow of the top is far from the ground, legs touch it).
    top_y = 0.75
    a.cube("TableTop", (1.1, 0.05, 0.7), (-0.5, top_y, -0.2), wood)
    for k, (dx, dz) in enumerate(((-0.5, -0.3), (0.5, -0.3), (-0.5, 0.3), (0.5, 0.3))):
        a.cube(f"TableLeg{k}", (0.05, top_y - 0.025, 0.05), (-0.5 + dx, (top_y - 0.025) / 2, -0.2 + dz), wood)
    a.pole("Pole", 0.03, 1.6, (0.7, 0.0, -1.2), grey)
    a.cube("Box", (0.4, 0.4, 0.4), (0.9, 0.2, 0.5), grey, rotate=(0, 30, 0))
    a.pole("Pedestal", 0.02, 0.6, (-0.2, 0.0, 1.0), grey)
    a.sphere("RaisedSphere", 0.2, (-0.2, 0.8, 1.0), red)
    elevation, azimuth = 35.0, 130.0
    el, az = math.radians(elevation), math.radians(azimuth)
    to_sun = (math.cos(el) * math.cos(az), math.sin(el), -math.cos(el) * math.sin(az))
    a.distant_light("Sun", to_sun, 1.0, direct_irradiance_target(dome) / math.sin(el))
    a.dome_light(dome)
    a.camera(eye, target, fov)
    return a


#: The MaterialX document of ``instanced_looks`` (materials at /MaterialX/Materials/<name>, as usdMtlx lays them out).
INSTANCED_LOOKS_MTLX = """<?xml version="1.0"?>
<!-- rtcompare built-in scene 'instanced_looks'. Generated by 'python -m rtcompare.scene.author'; do not edit by hand. -->
<materialx version="1.38" colorspace="lin_rec709">
  <standard_surface name="SR_brass" type="surfaceshader">
    <input name="base" type="float" value="1" />
    <input name="base_color" type="color3" value="0.91, 0.72, 0.38" />
    <input name="metalness" type="float" value="1" />
    <input name="specular_roughness" type="float" value="0.35" />
  </standard_surface>
  <surfacematerial name="Brass" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="SR_brass" />
  </surfacematerial>
  <open_pbr_surface name="SR_clay" type="surfaceshader">
    <input name="base_weight" type="float" value="1" />
    <input name="base_color" type="color3" value="0.62, 0.3, 0.2" />
    <input name="base_metalness" type="float" value="0" />
    <input name="specular_roughness" type="float" value="0.8" />
  </open_pbr_surface>
  <surfacematerial name="Clay" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="SR_clay" />
  </surfacematerial>
</materialx>
"""


def instanced_looks() -> _Author:
    a = _Author("instanced_looks")
    Gf, Sdf, UsdGeom = a.Gf, a.Sdf, a.UsdGeom
    eye, target, fov = (0.3, 2.5, 2.7), (0.0, 0.15, 0.0), 40.0
    dome = 0.15
    # The ground's colour is per vertex: a warm-to-cool gradient around the usual albedo 0.5.
    mat = a.vertex_color_material("GroundMat", 0.7)
    ground = a.ground(ground_half_size(eye, target, fov), mat)
    pts = np.asarray(ground.GetAttribute("points").Get(), dtype=np.float64)
    # Across the part of the ground in view (x in [-2, 2] m), so the gradient shows in the frame.
    u = np.clip((pts[:, 0] + 2.0) / 4.0, 0.0, 1.0)
    warm, cool = np.array([0.68, 0.46, 0.34]), np.array([0.34, 0.46, 0.68])
    colors = warm[None] * (1 - u[:, None]) + cool[None] * u[:, None]
    pv = UsdGeom.PrimvarsAPI(ground).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex)
    pv.Set([Gf.Vec3f(*map(float, c)) for c in colors])
    looks = a.stage.DefinePrim("/MaterialX", "Scope")
    looks.GetReferences().AddReference("./instanced_looks.mtlx", "/MaterialX")
    inst = UsdGeom.PointInstancer.Define(a.stage, "/World/Geom/Scatter")
    protos = UsdGeom.Scope.Define(a.stage, "/World/Geom/Scatter/Prototypes")
    ball = UsdGeom.Sphere.Define(a.stage, f"{protos.GetPath()}/Ball")
    ball.CreateRadiusAttr(0.15)
    a.xform(ball.GetPrim(), translate=(0.0, 0.15, 0.0))  # the prototype's own transform: resting on y = 0
    a.bind_path(ball.GetPrim(), "/MaterialX/Materials/Brass")
    block = UsdGeom.Cube.Define(a.stage, f"{protos.GetPath()}/Block")
    block.CreateSizeAttr(0.24)
    a.xform(block.GetPrim(), translate=(0.0, 0.12, 0.0))
    a.bind_path(block.GetPrim(), "/MaterialX/Materials/Clay")
    inst.CreatePrototypesRel().SetTargets([ball.GetPath(), block.GetPath()])
    n = 9
    positions, orients, scales, ids = [], [], [], []
    for k in range(n):
        ang = 2 * math.pi * k / n
        r = 0.85 if k % 2 == 0 else 0.6
        positions.append(Gf.Vec3f(r * math.cos(ang), 0.0, r * math.sin(ang)))
        yaw = math.radians(37.0 * k)
        orients.append(Gf.Quath(math.cos(yaw / 2), 0.0, math.sin(yaw / 2), 0.0))
        s = 0.8 + 0.1 * (k % 3)
        scales.append(Gf.Vec3f(s, s * (1.4 if k % 2 else 1.0), s))
        ids.append(k % 2)
    positions.append(Gf.Vec3f(0.0, 0.0, 0.0))  # a larger block in the middle
    orients.append(Gf.Quath(math.cos(math.radians(20)), 0.0, math.sin(math.radians(20)), 0.0))
    scales.append(Gf.Vec3f(1.6, 1.6, 1.6))
    ids.append(1)
    inst.CreatePositionsAttr(positions)
    inst.CreateOrientationsAttr(orients)
    inst.CreateScalesAttr(scales)
    inst.CreateProtoIndicesAttr(ids)
    inst.CreateIdsAttr(list(range(len(ids))))
    inst.CreateInvisibleIdsAttr([4])  # one copy hidden: it must be missing in both renderers
    pos, radius = (-1.5, 2.7, -0.9), 0.3
    a.sphere_light("Key", pos, radius, sphere_light_radiance(direct_irradiance_target(dome), pos, radius, (0, 0, 0.3)))
    a.dome_light(dome)
    a.camera(eye, target, fov)
    return a


#: Files a scene needs beside its .usda (name → text), written with it.
SIDECARS = {"instanced_looks": {"instanced_looks.mtlx": INSTANCED_LOOKS_MTLX}}

AUTHORS = {
    "box_on_plane": box_on_plane,
    "contact_shadows": contact_shadows,
    "crevices": crevices,
    "relief": relief,
    "material_grid": material_grid,
    "distant_sun": distant_sun,
    "instanced_looks": instanced_looks,
}
assert tuple(AUTHORS) == BUILTIN_SCENES


def write_textures(textures_dir: Path = TEXTURES_DIR) -> list[Path]:
    from ..imageio import write_png

    path = textures_dir / GROUND_NORMAL_TEXTURE
    write_png(path, ground_normal_map())
    return [path]


def write_scenes(names=BUILTIN_SCENES, scenes_dir: Path = SCENES_DIR) -> list[Path]:
    """Author the named built-in scenes into ``scenes_dir``; return the written paths."""
    written = write_textures(scenes_dir / "textures")
    for name in names:
        for file_name, text in SIDECARS.get(name, {}).items():
            with atomic_path(scenes_dir / file_name) as tmp:
                Path(tmp).write_text(text, encoding="utf-8")
            written.append(scenes_dir / file_name)
        path = scenes_dir / f"{name}.usda"
        AUTHORS[name]().write(path)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rtcompare.scene.author", description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", metavar="NAME", help=f"scenes to write (default: all of {', '.join(BUILTIN_SCENES)})")
    parser.add_argument("--out", type=Path, default=SCENES_DIR, help=f"output folder (default: {SCENES_DIR})")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in BUILTIN_SCENES]
    if unknown:
        parser.error(f"not a built-in scene: {', '.join(unknown)}")
    for path in write_scenes(tuple(args.names) or BUILTIN_SCENES, args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
