"""The evaluation rig: what a production asset lacks to be scored (a key light, a ground).

Real assets usually ship without lights and without a camera: their direct, shading and
full images are black and the shadows mask is empty. ``--rig`` decides what is added:

``auto`` (default)
    When the stage has no light other than a dome: a **key light** — a sphere light above
    and to the side of the camera, sized from the scene's bounds so that its penumbrae are
    visible, with a radiance that makes a white diffuse surface facing it read ~0.8 on
    display; and then, when nothing lies under the asset, a large matte **ground plane**
    touching its lowest point, so contact shadows and AO have a receiver. A stage that has
    its own lights gets nothing — it is an authored shot, and a ground it did not ask for
    would change its lighting and show in its camera (the built-in scenes are unchanged).
``none``
    Nothing is added.
``PATH``
    A USD layer with the user's own rig (lights, ground, camera), composed over the asset
    (as a sublayer of the session layer, so its opinions are the strongest); its camera wins.

The rig is part of the :class:`~rtcompare.scene.model.Scene` (both renderers see it), is
named in the scene's warnings and in ``Scene.rig`` (shown by ``scenes info``), and enters
the reference key through the scene's provenance (``("option", "rig", ...)``), so changing
it makes references stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..color import srgb_decode
from ..cli_options import RIG_MODES, parse_rig  # noqa: F401  (re-exported)
from . import geometry, shapes
from .model import Camera, Material, Scene, SphereLight

#: Bump when the automatic rig's placement, size or radiance rule changes: the references
#: of every scene that got an automatic rig then read as stale.
RIG_VERSION = 1
KEY_LIGHT = "/Rig/KeyLight"
GROUND = "/Rig/Ground"
GROUND_MATERIAL = "/Rig/GroundMaterial"
#: A white diffuse surface facing the key light reads this on display (sRGB).
TARGET_DISPLAY = 0.8
#: Light radius and distance from the scene's centre, in units of the scene's bounding radius.
LIGHT_RADIUS = 0.15
LIGHT_DISTANCE = 3.0
#: Ground half-size in units of the bounding radius (its far edge is outside the frame).
GROUND_HALF_SIZE = 20.0
GROUND_ALBEDO = 0.5


@dataclass(frozen=True)
class AutoRig:
    """What :func:`auto_rig` adds (empty tuples when nothing)."""

    lights: tuple
    meshes: tuple
    materials: tuple
    notes: tuple[str, ...]
    camera: Camera | None = None


def _bounding_sphere(bounds: np.ndarray) -> tuple[np.ndarray, float]:
    lo, hi = np.asarray(bounds, dtype=np.float64)
    return (lo + hi) / 2.0, max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-3)


def has_ground(meshes, bounds: np.ndarray, *, flat: float = 0.02, coverage: float = 0.8) -> bool:
    """True when a flat, horizontal mesh at the bottom covers ``coverage`` of the footprint.

    Parameters
    ----------
    meshes : sequence of Mesh
    bounds : (2, 3) float, metres
        The scene's bounds (Y up).
    flat : float
        A ground's height extent, and its distance above the lowest point, at most this
        fraction of the scene's height (or of its size, for flat scenes).
    coverage : float
        Fraction of the scene's XZ footprint the ground must cover.
    """
    lo, hi = np.asarray(bounds, dtype=np.float64)
    size = hi - lo
    tol = flat * max(size[1], 1e-3 * float(np.linalg.norm(size)), 1e-6)
    footprint = max(size[0], 1e-9) * max(size[2], 1e-9)
    for m in meshes:
        mlo, mhi = m.bounds
        if mhi[1] - mlo[1] > tol or mhi[1] > lo[1] + tol:
            continue
        ox = max(0.0, min(mhi[0], hi[0]) - max(mlo[0], lo[0]))
        oz = max(0.0, min(mhi[2], hi[2]) - max(mlo[2], lo[2]))
        if ox * oz >= coverage * footprint:
            return True
    return False


def key_light_radiance(distance: float, radius: float, exposure: float = 0.0) -> float:
    """Radiance (W m⁻² sr⁻¹) of a sphere light that makes a white Lambertian surface facing it,
    ``distance`` metres from its centre, read :data:`TARGET_DISPLAY` on display.

    Notes
    -----
    A sphere of radius r and radiance L gives E = π L (r/d)² on a surface facing it (exact
    for a sphere); a white Lambertian surface reflects E/π = L (r/d)², and the display shows
    srgb_encode(2^exposure · L (r/d)²).
    """
    linear = float(srgb_decode(np.array([TARGET_DISPLAY]))[0]) / 2.0**exposure
    return linear * (distance / radius) ** 2


def auto_rig(scene: Scene) -> AutoRig:
    """The key light and ground that ``--rig auto`` adds to ``scene`` (see the module docstring)."""
    lights, meshes, materials, notes = [], [], [], []
    bounds = scene.bounds
    centre, radius = _bounding_sphere(bounds)
    camera = None
    if not scene.emitters:
        cam = scene.camera
        # Above and to the side of the camera: half-way between "up" and the camera's right,
        # a little towards the camera, so shadows fall to the side and behind, visibly.
        up = np.array([0.0, 1.0, 0.0])
        right = geometry.normalize(np.cross(cam.forward, up)) if abs(float(np.dot(cam.forward, up))) < 0.999 else np.array([1.0, 0.0, 0.0])
        back = geometry.normalize(cam.position - centre)
        direction = geometry.normalize(1.0 * up + 0.7 * right + 0.4 * back)
        distance = LIGHT_DISTANCE * radius
        r = LIGHT_RADIUS * radius
        L = key_light_radiance(distance, r, cam.exposure)
        lights.append(SphereLight(KEY_LIGHT, centre + direction * distance, r, (L, L, L)))
        kind = "no light" if scene.dome is None else "no light but a dome"
        notes.append(
            f"{kind} in the stage: the evaluation rig added key light {KEY_LIGHT} (sphere, radius {r:.3g} m, "
            f"{distance:.3g} m from the scene's centre, radiance {L:.4g}); --rig none adds nothing"
        )
    # A stage with its own lights is an authored shot: it gets no geometry it did not ask for.
    if lights and not has_ground(scene.meshes, bounds):
        half = GROUND_HALF_SIZE * radius
        local = shapes.tessellate_plane(2 * half, 2 * half, axis="Y")
        at = shapes.translate(centre[0], float(bounds[0][1]), centre[2])
        meshes.append(shapes.make_mesh(GROUND, local, at, material=len(scene.materials)))
        materials.append(Material(GROUND_MATERIAL, diffuse_color=(GROUND_ALBEDO,) * 3, roughness=1.0))
        notes.append(
            f"nothing lies under the asset: the evaluation rig added ground plane {GROUND} "
            f"({2 * half:.3g} m wide, matte, albedo {GROUND_ALBEDO}, at y = {float(bounds[0][1]):.4g} m); --rig none adds nothing"
        )
        if scene.camera.name == "<framing>":
            # The framing camera's far plane fits the asset; the ground must not end in view.
            cam = scene.camera
            far = float(np.linalg.norm(cam.position - centre)) + half * math.sqrt(2.0) + radius
            camera = replace(cam, far=max(cam.far, far))
    return AutoRig(tuple(lights), tuple(meshes), tuple(materials), tuple(notes), camera)


#: The default ``ao.radius`` is too large for an asset smaller than this many radii across:
#: the reference then darkens everything near the ground while screen-space AO cannot
#: reach that far, so every AO technique (``none`` included) scores alike.
AO_RADIUS_ASSET_RADII = 1.0
#: The radius suggested for such an asset, as a fraction of its largest extent (the
#: built-in scenes use 0.5 m on assets 3-13 m across: 0.04-0.15).
AO_RADIUS_SUGGESTED_FRACTION = 0.1


def ao_radius_notes(bounds: np.ndarray) -> tuple[str, ...]:
    """A warning when the default ``ao.radius`` is too large for an asset with ``bounds`` ((2, 3) m)."""
    from ..settings import AOSettings

    radius = AOSettings().radius
    extent = float(np.max(bounds[1] - bounds[0])) if np.all(np.isfinite(bounds)) else 0.0
    if extent <= 0.0 or extent >= AO_RADIUS_ASSET_RADII * radius:
        return ()
    suggested = float(f"{AO_RADIUS_SUGGESTED_FRACTION * extent:.2g}")
    return (f"the asset is {extent:.3g} m across, smaller than the default ao.radius ({radius:g} m): "
            f"AO techniques will score alike; score it with a profile holding [ao] radius = {suggested:g}",)


def apply_auto_rig(scene: Scene) -> Scene:
    """``scene`` with :func:`auto_rig` added (the same object when nothing is added)."""
    rig = auto_rig(scene)
    if not rig.lights and not rig.meshes:
        return scene
    parts = [f"key light {l.name}" for l in rig.lights] + [f"ground plane {m.name}" for m in rig.meshes]
    if scene.camera.name == "<framing>":
        parts.append("camera <framing> (made by the loader: the stage has none)")
    option = ("option", "rig", f"auto v{RIG_VERSION}: " + ", ".join(p.split(" (")[0] for p in parts))
    notes = rig.notes + ao_radius_notes(scene.bounds)
    return replace(
        scene,
        meshes=scene.meshes + rig.meshes,
        materials=scene.materials + rig.materials,
        lights=scene.lights + rig.lights,
        camera=rig.camera or scene.camera,
        warnings=tuple(w for w in scene.warnings if w != "no lights in the stage") + notes,
        rig=tuple(parts),
        provenance=scene.provenance + ((option,) if scene.provenance else ()),
    )
