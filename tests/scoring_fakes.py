"""A synthetic GL renderer and reference store for scoring and report tests.

They follow the interfaces in DEVELOPERS.md ("Interfaces between the parts"):
``Renderer(scene)`` is a context manager with ``render(settings, w, h) ->
GLResult`` (``aovs``, ``timings``, ``warnings``) and the store has
``load(scene_name, aov) -> StoredReference`` and ``status(scene, settings,
aov=)``. The pictures are analytic, so that the right ordering of techniques is
known: the "truth" has a contact-hardening soft shadow (penumbra widening with
distance from a contact line) and a smooth occlusion field; the fake GL
techniques approximate them increasingly well (none < hard < pcf < pcss < pcss_contact < raytraced,
none < ssao < ssao_blur < gtao, blinn_phong < ggx).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rtcompare.errors import ReferenceStoreError
from rtcompare.scene import Camera, Material, Scene, SphereLight, shapes

AOVS = ("shading", "visibility", "direct", "ao", "color")


def make_scene(name: str = "synthetic", warnings: tuple[str, ...] = ()) -> Scene:
    mesh = shapes.make_mesh("/plane", shapes.tessellate_plane(2, 2, "Y"))
    cam = Camera("/cam", shapes.look_at((0, 2, 3), (0, 0, 0)), 40.0, 40.0)
    return Scene(name=name, meshes=(mesh,), materials=(Material("/m"),), lights=(SphereLight("/l", (0, 1, 0), 0.1, (10, 10, 10)),), camera=cam, warnings=warnings)


def _grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    return (x + 0.5) / w, (y + 0.5) / h


def geometry_mask(h: int, w: int) -> np.ndarray:
    """Ground in the lower 5/6 of the frame (sky above)."""
    _, v = _grid(h, w)
    return (v > 1 / 6).astype(np.float32)[:, :, None]


def lit_mask(h: int, w: int) -> np.ndarray:
    u, _ = _grid(h, w)
    return ((u < 0.92) & (geometry_mask(h, w)[:, :, 0] > 0)).astype(np.float32)[:, :, None]


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / np.maximum(e1 - e0, 1e-9), 0, 1)
    return t * t * (3 - 2 * t)


def visibility(h: int, w: int, technique: str = "truth") -> np.ndarray:
    """A shadow whose edge is at u = 0.5; its penumbra widens with v (contact at the bottom)."""
    u, v = _grid(h, w)
    width_true = 0.01 + 0.25 * (1 - v)  # contact-hardening
    if technique == "none":
        vis = np.ones_like(u)
    elif technique == "hard":
        vis = (u > 0.5).astype(np.float64)
    elif technique == "pcf":
        width = np.full_like(u, 0.08)  # one fixed filter width
        vis = _smoothstep(0.5 - width / 2, 0.5 + width / 2, u)
    elif technique == "pcss":
        width = width_true * 1.1  # slightly overestimated penumbra
        vis = _smoothstep(0.5 - width / 2, 0.5 + width / 2, u)
    elif technique == "pcss_contact":
        width = width_true * 1.04  # its contact rays trim the overestimate
        vis = _smoothstep(0.5 - width / 2, 0.5 + width / 2, u)
    else:
        vis = _smoothstep(0.5 - width_true / 2, 0.5 + width_true / 2, u)
        if technique == "raytraced":  # the truth up to its rays' noise in the penumbra
            rng = np.random.default_rng(3)
            vis = np.clip(vis + np.where((vis > 0) & (vis < 1), rng.normal(0.0, 0.01, vis.shape), 0.0), 0.0, 1.0)
    return vis.astype(np.float32)[:, :, None]


def ambient_occlusion(h: int, w: int, technique: str = "truth", seed: int = 0) -> np.ndarray:
    u, v = _grid(h, w)
    truth = 1 - 0.6 * np.exp(-((u - 0.3) ** 2 + (v - 0.7) ** 2) / 0.02) - 0.3 * np.exp(-((u - 0.75) ** 2) / 0.004)
    if technique == "truth":
        return truth.astype(np.float32)[:, :, None]
    if technique == "none":
        return np.ones((h, w, 1), np.float32)
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((h, w))
    if technique == "ssao":
        out = truth + 0.06 * noise
    else:  # ssao_blur: the same noise, blurred; gtao: less of it
        from scipy.ndimage import uniform_filter

        out = truth + (0.08 if technique == "gtao" else 0.15) * uniform_filter(noise, 5)
    return np.clip(out, 0, 1).astype(np.float32)[:, :, None]


def shading(h: int, w: int, scale: float = 1.0) -> np.ndarray:
    u, v = _grid(h, w)
    base = np.stack([0.6 * u + 0.2, 0.5 * v + 0.1, 0.3 + 0.2 * u * v], axis=2)
    return (scale * base * geometry_mask(h, w)).astype(np.float32)


@dataclass
class FakeReference:
    """Duck-types ``rtcompare.reference.store.StoredReference``."""

    aov: str
    image: np.ndarray
    variance: np.ndarray
    mask: np.ndarray
    lit: np.ndarray
    floor_psnr: float | None
    floor_ssim: float | None
    manifest: dict[str, Any] = field(default_factory=dict)


class FakeStore:
    """References computed from the analytic truth; ``status`` answers from ``statuses``."""

    def __init__(self, size: tuple[int, int] = (64, 64), statuses: dict[tuple[str, str], str] | None = None, floor_psnr: float = 48.0):
        self.root = "references"
        self.size = size
        self.statuses = statuses or {}
        self.floor_psnr = floor_psnr
        self.loads: list[tuple[str, str]] = []
        self.status_calls: list[tuple[str, str | None]] = []

    def status(self, scene: Any, settings: Any, aov: str | None = None) -> str:
        self.status_calls.append((scene.name, aov))
        return self.statuses.get((scene.name, aov), "ok")

    def load(self, scene_name: str, aov: str) -> FakeReference:
        if self.statuses.get((scene_name, aov), "ok") != "ok":
            raise ReferenceStoreError(f"references/{scene_name}/{aov}.exr: missing")
        self.loads.append((scene_name, aov))
        h, w = self.size
        vis = visibility(h, w)
        ao = ambient_occlusion(h, w)
        img = {
            "shading": shading(h, w),
            "visibility": vis,
            "direct": shading(h, w) * vis,
            "ao": ao,
            "color": shading(h, w) * vis + 0.05 * ao,
        }[aov]
        return FakeReference(
            aov=aov,
            image=img,
            variance=np.full_like(img, 1e-6),
            mask=geometry_mask(h, w),
            lit=lit_mask(h, w),
            floor_psnr=self.floor_psnr,
            floor_ssim=0.999,
            manifest={"aovs": {aov: {"spp": 256, "render_time_s": 1.5}}, "variant": "llvm_ad_rgb"},
        )


@dataclass
class FakeGLResult:
    aovs: dict[str, np.ndarray]
    timings: dict[str, float]
    warnings: tuple[str, ...] = ()


class FakeRenderer:
    """Context manager like ``rtcompare.gl.Renderer``; counts renders per settings digest."""

    instances: list["FakeRenderer"] = []

    def __init__(self, scene: Scene, warnings: tuple[str, ...] = ("GL: shadow map resolution clamped to 4096",)):
        self.scene = scene
        self.renders: list[str] = []
        self.open = False
        self.warnings = warnings
        FakeRenderer.instances.append(self)

    #: Like ``rtcompare.gl.Renderer.gl_info``; markup in it must come out escaped.
    gl_info = {"vendor": "Fake & Sons", "renderer": "fakepipe <analytic>", "version": "4.5 (Core Profile) Fake 1.0"}

    def __enter__(self) -> "FakeRenderer":
        self.open = True
        return self

    def __exit__(self, *exc) -> None:
        self.open = False

    def render(self, settings, width: int, height: int) -> FakeGLResult:
        assert self.open, "render() outside the context manager"
        self.renders.append(settings.digest())
        h, w = height, width
        technique = settings.shadows.technique
        if technique == "pcss" and settings.pcss.contact_rays > 0:
            technique = "pcss_contact"
        vis = visibility(h, w, technique)
        ao = ambient_occlusion(h, w, settings.ao.technique, seed=1)
        sh = shading(h, w, 0.98 if settings.shading.model == "ggx" else 0.95)  # ggx nearer the truth
        direct = sh * vis
        color = direct + 0.05 * ao
        from rtcompare.color import to_display

        disp = to_display(color, exposure=self.scene.camera.exposure + settings.shading.exposure, transfer=settings.shading.transfer, gamma=settings.shading.gamma)
        aovs = {
            "shading": sh,
            "visibility": vis,
            "direct": direct,
            "ao": ao,
            "color": color,
            "display": disp,
            "depth": np.ones((h, w, 1), np.float32),
            "normal": np.zeros((h, w, 3), np.float32),
            "albedo": np.full((h, w, 3), 0.5, np.float32),
            "mask": geometry_mask(h, w),
        }
        return FakeGLResult(aovs, {"gbuffer": 1.0, "shadow": 2.0, "lighting": 1.5, "ssao": 0.7, "total": 5.2}, self.warnings)


def _counts() -> tuple[int, int]:
    from rtcompare.effects import EFFECTS
    from rtcompare.scoring import plan
    from rtcompare.settings import RenderSettings

    pairs = [(e, t) for e in EFFECTS for t in e.techniques]
    return len(pairs), len({j.digest for j in plan(pairs, RenderSettings())})


#: (effect, technique) pairs a scene is scored on, and the distinct settings they render with
PAIRS_PER_SCENE, RENDERS_PER_SCENE = _counts()
