"""The deferred real-time renderer: G-buffer, shadow maps, lighting, SSAO, composite.

:class:`Renderer` uploads a :class:`~rtcompare.scene.Scene` once (vertex buffers
grouped by material, textures) and renders it with any
:class:`~rtcompare.settings.RenderSettings`; programs are compiled once per
(file, defines) and kept, framebuffers are rebuilt only when the image size
changes, shadow maps only when their kind or resolution does. The tuner and the
report render hundreds of variants through one Renderer.

Passes (timed with GPU timer queries, ms):

``gbuffer``
    position + view depth, normal-mapped shading normal, spec/gloss diffuse and
    F0 (glTF conversion), roughness, smooth and face normals, base colour, emission;
    alpha-tested cut-outs.
``shadow_maps``
    one float-distance map per emitter: sphere/disk/rect lights a cube map (six
    faces in a 3×2 atlas; every tap picks its face, so kernels cross face edges)
    or one perspective map; distant lights an orthographic map fitted to the
    scene bounds. Skipped when ``shadows.technique`` is ``none``.
``lighting``
    one full-screen pass per emitter, blended: normalised Blinn-Phong in the
    units of DESIGN.md × the shadow technique (hard, PCF, PCSS).
``back_depth`` (GTAO only)
    the nearest back-facing surface behind each pixel, packed with the depth
    into (depth, occluder thickness) for GTAO's samples.
``ssao``, ``ao_blur``
    cosine-weighted hemisphere visibility within ``ao.radius``: range-checked
    SSAO rays, or GTAO's horizon slices (``gtao.glsl``); separable
    depth-aware blur for ``ssao_blur`` and ``gtao``.
``composite``
    direct + emission + ambient × (kd + F0) × AO; the dome behind the geometry.
``readback``
    CPU time to read the AOVs back and build ``display`` (not a GPU pass).

Timings come from timer queries (``ctx.query(time=True)``). On Mesa's llvmpipe a
query only sees the rasterisation that happens inside it, and llvmpipe defers
rasterisation to the next flush, so there each timed pass ends with
``ctx.finish()``; on a GPU the queries time the passes as queued.

AOVs follow DEVELOPERS.md: float32 (H, W, C), row 0 at the top, see :data:`AOV_NAMES`.
``display`` is ``rtcompare.color.to_display(color, ...)``, the one display transform.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import color as _color
from ..errors import SettingsError
from ..scene.model import DiskLight, DistantLight, Material, RectLight, Scene, SphereLight, Texture
from ..scene.textures import black_border, black_border_mapping
from ..settings import SHADING_MODELS, SHADOW_TECHNIQUES, RenderSettings
from . import maths
from .context import create_context, describe
from .shaders import ProgramCache

AOV_NAMES = ("shading", "visibility", "direct", "ao", "color", "display", "depth", "normal", "albedo", "mask")
PASS_NAMES = ("gbuffer", "shadow_maps", "lighting", "shadow_denoise", "back_depth", "ssao", "ao_blur", "composite", "readback")

# Material input slots, in the order of the bits of u_tex_flags.
SLOTS = ("diffuse", "metallic", "roughness", "normal", "opacity", "emissive", "specular")
_SLOT_FIELDS = {"diffuse": "diffuse_color", "metallic": "metallic", "roughness": "roughness", "normal": "normal",
                "opacity": "opacity", "emissive": "emissive_color", "specular": "specular_color"}
WRAPS = ("repeat", "clamp", "mirror", "black")
MAP_KINDS = ("cube", "perspective", "ortho")
LIGHT_KINDS = ("sphere", "area", "distant")

#: Constants shared by Python and every shader (emitted as #define, never written in GLSL).
SHARED_CONSTANTS = {
    "PI": math.pi,
    "LUM_R": maths.LUMINANCE_WEIGHTS[0],
    "LUM_G": maths.LUMINANCE_WEIGHTS[1],
    "LUM_B": maths.LUMINANCE_WEIGHTS[2],
    "SPEC_GLOSS_EPS": maths.SPEC_GLOSS_EPS,
    "NUM_SLOTS": len(SLOTS),
    **{f"SLOT_{s.upper()}": i for i, s in enumerate(SLOTS)},
    **{f"WRAP_{w.upper()}": i for i, w in enumerate(WRAPS)},
    **{f"SHADOW_{t.upper()}": i for i, t in enumerate(SHADOW_TECHNIQUES)},
    **{f"SHADING_{m.upper()}": i for i, m in enumerate(SHADING_MODELS)},
    **{f"MAP_{k.upper()}": i for i, k in enumerate(MAP_KINDS)},
    **{f"LIGHT_{k.upper()}": i for i, k in enumerate(LIGHT_KINDS)},
}

# G-buffer targets: (name, components, dtype).
_GBUFFER = (("depth", 1, "f4"), ("normal", 4, "f2"), ("kd", 4, "f2"), ("f0", 4, "f2"),
            ("vnormal", 4, "f2"), ("fnormal", 4, "f2"), ("albedo", 4, "f2"), ("emission", 4, "f2"))


@dataclass(frozen=True)
class GLResult:
    """What one render returns.

    Attributes
    ----------
    aovs : dict of str → (H, W, C) float32
        ``shading, visibility, direct, ao, color, display, depth, normal, albedo, mask``;
        row 0 = top. Colour AOVs are linear RGB radiance (W m⁻² sr⁻¹) except
        ``display`` (sRGB-encoded [0, 1]); ``depth`` is view depth in metres
        (0 without geometry); ``normal`` the world-space shading normal.
    timings : dict of str → float
        GPU milliseconds per pass (:data:`PASS_NAMES`; ``readback`` is CPU time)
        and ``total`` (wall-clock ms of the whole render call).
    warnings : tuple of str
    """

    aovs: dict
    timings: dict
    warnings: tuple = ()
    renderer: str = ""


@dataclass
class _Group:
    """The meshes of one material in one vertex/index buffer."""

    material: int
    vbo: object
    ibo: object
    vaos: dict = field(default_factory=dict)
    ranges: list = field(default_factory=list)  # (first index, index count) per mesh
    bounds: np.ndarray | None = None  # (M, 2, 3) per-mesh AABBs, for frustum culling
    # An instanced mesh (Mesh.instances) is a group of its own: one copy of its vertices
    # and a per-instance buffer (model matrix, normal matrix), drawn with one instanced call.
    inst: object = None
    instance_count: int = 0


def instance_attributes(instances: np.ndarray) -> np.ndarray:
    """(K, 25) float32 per-instance vertex data: the model matrix and the normal matrix.

    Columns 0-15: the (4, 4) world-from-mesh matrix, column-major (GLSL ``mat4``);
    16-24: the inverse transpose of its linear part, column-major (GLSL ``mat3``).
    """
    m = np.asarray(instances, dtype=np.float64)
    normal = np.transpose(np.linalg.inv(m[:, :3, :3]), (0, 2, 1))
    # GLSL reads matrices column by column: column-major = the transpose's rows.
    return np.concatenate([np.transpose(m, (0, 2, 1)).reshape(-1, 16), np.transpose(normal, (0, 2, 1)).reshape(-1, 9)], axis=1).astype(np.float32)


@dataclass
class _ShadowMap:
    kind: str
    resolution: int
    texture: object
    depth: object
    fbo: object
    key: tuple = ()        # what the contents depend on
    info: dict | None = None  # lighting-pass uniforms of the rendered contents


class Renderer:
    """A scene uploaded to a GL context, ready to render many settings.

    Use as a context manager, or call :meth:`release`::

        with Renderer(scene) as r:
            result = r.render(settings, 512, 512)

    Parameters
    ----------
    scene : Scene
    ctx : moderngl.Context, optional
        An existing context (it is not released by :meth:`release`); by default
        one is created through EGL (:func:`rtcompare.gl.context.create_context`).
    cache_shadow_maps : bool
        Keep shadow maps between renders while their kind and resolution stay
        the same (the scene cannot change), so that the report's and tuner's
        variants do not pay for them again; their ``shadow_maps`` time is then 0.
        False renders them every frame (a real-time frame; the benchmark).
    """

    def __init__(self, scene: Scene, ctx=None, *, cache_shadow_maps: bool = True):
        self.scene = scene
        self.cache_shadow_maps = cache_shadow_maps
        self._own_ctx = ctx is None
        self.ctx = create_context() if ctx is None else ctx
        self._make_current()  # a caller's context may not be the current one
        self.renderer_name = describe(self.ctx)
        info = self.ctx.info  # read now: the context may be gone when a report asks
        self._gl_info = {k: str(info.get(f"GL_{k.upper()}", "")) for k in ("vendor", "renderer", "version")}
        self._software = any(k in self.renderer_name.lower() for k in ("llvmpipe", "softpipe", "swrast"))
        self.programs = ProgramCache(self.ctx, SHARED_CONSTANTS)
        self.warnings: list[str] = []
        self._released = False
        try:
            self._warm_up_timer()
            self._upload()
        except BaseException:
            self.release()
            raise

    @property
    def gl_info(self) -> dict[str, str]:
        """Which GL ran: ``{"vendor", "renderer", "version"}``, the ``GL_VENDOR``, ``GL_RENDERER`` and ``GL_VERSION`` strings."""
        return dict(self._gl_info)

    # ------------------------------------------------------------------ lifetime

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def release(self) -> None:
        """Free every GL object (and the context when this Renderer created it). Idempotent."""
        if self._released:
            return
        self._released = True
        objs = []
        for g in getattr(self, "_groups", []):
            objs += [g.vbo, g.ibo, *g.vaos.values()] + ([g.inst] if g.inst is not None else [])
        objs += list(getattr(self, "_textures", {}).values())
        objs += [getattr(self, n, None) for n in ("_white", "_noise_tex", "_dome_tex")]
        objs += list(getattr(self, "_empty_vaos", {}).values())
        for sm in getattr(self, "_shadow_maps", {}).values():
            objs += [sm.fbo, sm.texture, sm.depth]
        objs += self._frame_objects()
        self._make_current()
        for o in objs:
            if o is not None:
                o.release()
        self.programs.release()
        if self._own_ctx:
            self.ctx.release()

    def _separable_blur(self, radius: int, depth_sigma: float, src: str, tmp: str, dst: str, w: int, h: int) -> None:
        """Depth-aware (bilateral) blur of frame texture ``src`` into ``dst``: horizontal, then vertical."""
        f = self._frame
        prog = self.programs.get("ao_blur.glsl", BLUR_RADIUS=radius)
        prog["u_depth_sigma"] = depth_sigma
        for a, b, step in ((src, tmp, (1, 0)), (tmp, dst, (0, 1))):
            fbo = f["fbo_" + b]
            fbo.use()
            fbo.viewport = (0, 0, w, h)
            prog.bind_sampler("u_ao", f[a], 0)
            prog["u_step"] = step
            self._fullscreen(prog)

    def _make_current(self) -> None:
        """Make this renderer's context current (and leave it so).

        Several renderers (one per scene) may be open at once, each with its own
        EGL context; without this the draws and readbacks of one would go to the
        context created last. ``with ctx:`` is not used because on exit it
        leaves no context current (glcontext's EGL backend, moderngl 5.13).
        """
        self.ctx.__enter__()

    def _warm_up_timer(self) -> None:
        # Mesa's first timer query on a context reports 2^32 - 1 ns: spend it here.
        tex = self.ctx.texture((1, 1), 4, dtype="f4")
        fbo = self.ctx.framebuffer([tex])
        q = self.ctx.query(time=True)
        with q:
            fbo.use()
            fbo.clear(0.0, 0.0, 0.0, 0.0)
        _ = q.elapsed
        fbo.release()
        tex.release()

    # ------------------------------------------------------------------ upload

    def _upload(self) -> None:
        import moderngl

        ctx = self.ctx
        scene = self.scene
        self._groups: list[_Group] = []
        by_material: dict[int, list] = {}
        instanced = []
        for mesh in scene.meshes:
            if mesh.triangle_count and mesh.instances is not None:
                if mesh.instance_count:
                    instanced.append(mesh)
            elif mesh.triangle_count:
                by_material.setdefault(mesh.material, []).append(mesh)
        groups = [(mat, meshes, False) for mat, meshes in sorted(by_material.items())]
        groups += [(mesh.material, [mesh], True) for mesh in instanced]
        for mat_index, meshes, is_instanced in groups:
            verts, idx, offset = [], [], 0
            ranges, bounds, first = [], [], 0
            for mesh in meshes:
                ranges.append((first, 3 * mesh.triangle_count))
                bounds.append(mesh.bounds)
                first += 3 * mesh.triangle_count
                n = mesh.positions.shape[0]
                uvs = mesh.uvs if mesh.uvs is not None else np.zeros((n, 2), np.float32)
                if mesh.tangents is not None:
                    tan = mesh.tangents
                else:
                    from ..scene.geometry import any_perpendicular

                    tan = np.concatenate([any_perpendicular(mesh.normals), np.ones((n, 1))], axis=1)
                verts.append(np.concatenate([mesh.positions, mesh.normals, uvs, tan], axis=1).astype(np.float32))
                idx.append(mesh.indices.astype(np.uint32) + offset)
                offset += n
            vbo = ctx.buffer(np.concatenate(verts).tobytes())
            ibo = ctx.buffer(np.concatenate(idx).tobytes())
            group = _Group(mat_index, vbo, ibo, ranges=ranges, bounds=np.asarray(bounds))
            if is_instanced:
                group.inst = ctx.buffer(instance_attributes(meshes[0].instances).tobytes())
                group.instance_count = meshes[0].instance_count
            self._groups.append(group)
        self._textures: dict[int, object] = {}
        for mat in scene.materials:
            for tex in mat.textures.values():
                self._texture(tex)
        self._white = ctx.texture((1, 1), 4, np.ones(4, np.float32).tobytes(), dtype="f4")
        self._empty_vaos: dict[int, object] = {}
        dome = scene.dome
        self._dome_tex = None
        if dome is not None and dome.texture is not None:
            self._dome_tex = self._make_texture(dome.texture)
            self._dome_tex.repeat_x = True
            self._dome_tex.repeat_y = False
        # PCSS blocker search bound and shadow-map near planes: the nearest
        # scene vertex to each point light.
        # scene triangles: exact nearest distance (vertices alone miss big triangles).
        tris = [m.positions[m.indices] for m in scene.meshes if m.triangle_count and m.instances is None]
        tris += [t for m in scene.meshes if m.triangle_count and m.instances is not None for t in _instanced_triangles(m)]
        tris = np.concatenate(tris).astype(np.float64) if tris else np.zeros((1, 3, 3))
        self._bounds = scene.bounds
        self._diag = max(float(np.linalg.norm(self._bounds[1] - self._bounds[0])), 1e-3)
        self._near_geometry = {}
        for i, light in enumerate(scene.emitters):
            if isinstance(light, DistantLight):
                continue
            pos = np.asarray(light.position, dtype=np.float64)
            dmin = float(maths.point_triangle_distance(pos, tris[:, 0], tris[:, 1], tris[:, 2]).min())
            dmax = float(np.linalg.norm(tris.reshape(-1, 3) - pos, axis=1).max())
            self._near_geometry[i] = (dmin, dmax)
        self._shadow_maps: dict[int, _ShadowMap] = {}
        self._frame_size = None
        self._frame: dict[str, object] = {}
        self._noise_key = None
        self._noise_tex = None
        self._kernel_cache: dict = {}
        for light in scene.emitters:
            if not isinstance(light, (SphereLight, DistantLight, DiskLight, RectLight)):
                self.warnings.append(f"light {light.name}: unsupported type {type(light).__name__}, skipped")

    def _make_texture(self, tex: Texture):
        padded, _ = black_border(tex.data, tex.wrap_s, tex.wrap_t)
        data = np.ascontiguousarray(padded[::-1], dtype=np.float32)  # row 0 = bottom (st t = 0)
        h, w, c = data.shape
        t = self.ctx.texture((w, h), c, data.tobytes(), dtype="f4")
        if c == 1:
            t.swizzle = "RRR1"
        elif c == 2:
            t.swizzle = "RRRG"
        import moderngl

        t.filter = (moderngl.LINEAR, moderngl.LINEAR)
        return t

    def _texture(self, tex: Texture):
        t = self._textures.get(id(tex))
        if t is None:
            t = self._make_texture(tex)
            t.repeat_x = tex.wrap_s == "repeat"
            t.repeat_y = tex.wrap_t == "repeat"
            self._textures[id(tex)] = t
        return t

    # ------------------------------------------------------------------ per-size objects

    def _frame_objects(self) -> list:
        return list(getattr(self, "_frame", {}).values()) if hasattr(self, "_frame") else []

    def _ensure_frame(self, w: int, h: int) -> None:
        if self._frame_size == (w, h):
            return
        for o in self._frame.values():
            o.release()
        ctx = self.ctx
        f: dict[str, object] = {}
        for name, comps, dtype in _GBUFFER:
            f["g_" + name] = ctx.texture((w, h), comps, dtype=dtype)
        f["g_zbuffer"] = ctx.depth_renderbuffer((w, h))
        f["fbo_g"] = ctx.framebuffer([f["g_" + n] for n, _, _ in _GBUFFER], f["g_zbuffer"])
        f["l_shading"] = ctx.texture((w, h), 4, dtype="f4")
        f["l_direct"] = ctx.texture((w, h), 4, dtype="f4")
        f["fbo_l"] = ctx.framebuffer([f["l_shading"], f["l_direct"]])
        # one light at a time, for the shadow denoiser: (radiance, w) and (V, depth)
        f["ls_light"] = ctx.texture((w, h), 4, dtype="f4")
        for n in ("ls_vis", "ls_vis_tmp", "ls_vis_blur"):
            f[n] = ctx.texture((w, h), 2, dtype="f4")
        f["fbo_ls"] = ctx.framebuffer([f["ls_light"], f["ls_vis"]])
        f["fbo_ls_vis_tmp"] = ctx.framebuffer([f["ls_vis_tmp"]])
        f["fbo_ls_vis_blur"] = ctx.framebuffer([f["ls_vis_blur"]])
        for n in ("ao_raw", "ao_tmp", "ao_blur"):
            f[n] = ctx.texture((w, h), 2, dtype="f4")  # (AO, view depth)
            f["fbo_" + n] = ctx.framebuffer([f[n]])
        f["back_depth"] = ctx.texture((w, h), 1, dtype="f4")
        f["back_zbuffer"] = ctx.depth_renderbuffer((w, h))
        f["fbo_back"] = ctx.framebuffer([f["back_depth"]], f["back_zbuffer"])
        f["ao_depth"] = ctx.texture((w, h), 2, dtype="f4")  # (view depth, thickness) for GTAO
        f["fbo_ao_depth"] = ctx.framebuffer([f["ao_depth"]])
        f["color"] = ctx.texture((w, h), 4, dtype="f4")
        f["fbo_color"] = ctx.framebuffer([f["color"]])
        import moderngl

        for k, v in f.items():
            if isinstance(v, moderngl.Texture):
                v.filter = (moderngl.NEAREST, moderngl.NEAREST)
                v.repeat_x = v.repeat_y = False
        self._frame = f
        self._frame_size = (w, h)

    def _ensure_shadow_map(self, index: int, kind: str, res: int) -> _ShadowMap:
        sm = self._shadow_maps.get(index)
        if sm is not None and sm.kind == kind and sm.resolution == res:
            return sm
        if sm is not None:
            for o in (sm.fbo, sm.texture, sm.depth):
                o.release()
        size = (3 * res, 2 * res) if kind == "cube" else (res, res)
        import moderngl

        tex = self.ctx.texture(size, 1, dtype="f4")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        tex.repeat_x = tex.repeat_y = False
        depth = self.ctx.depth_renderbuffer(size)
        sm = _ShadowMap(kind, res, tex, depth, self.ctx.framebuffer([tex], depth))
        self._shadow_maps[index] = sm
        return sm

    # ------------------------------------------------------------------ helpers

    def _vao(self, group: _Group, prog, depth_only: bool):
        key = (id(prog), depth_only)
        vao = group.vaos.get(key)
        if vao is None:
            if depth_only:
                content = [(group.vbo, "3f 12x 2f 16x", "in_position", "in_uv")]
            else:
                content = [(group.vbo, "3f 3f 2f 4f", "in_position", "in_normal", "in_uv", "in_tangent")]
            if group.inst is not None:
                content.append((group.inst, "16f 36x/i" if depth_only else "16f 9f/i", *(("in_model",) if depth_only else ("in_model", "in_normal_matrix"))))
            vao = self.ctx.vertex_array(prog.glprog, content, index_buffer=group.ibo, index_element_size=4, skip_errors=True)
            group.vaos[key] = vao
        return vao

    @staticmethod
    def _tex_flags(mat: Material) -> int:
        """Bit i set when material input SLOTS[i] is a texture (the TEX_FLAGS define)."""
        return sum(1 << i for i, slot in enumerate(SLOTS) if isinstance(getattr(mat, _SLOT_FIELDS[slot]), Texture))

    @staticmethod
    def _draw(vao, group: _Group, view_proj: np.ndarray) -> None:
        """Draw the group's meshes whose bounds intersect the frustum of ``view_proj``.

        llvmpipe transforms, clips and bins every submitted triangle; skipping
        meshes outside a cube face's frustum saves most of a shadow pass.
        """
        import moderngl

        if group.inst is not None:
            vao.render(moderngl.TRIANGLES, instances=group.instance_count)
            return
        b = group.bounds
        corners = np.stack([np.stack([b[:, i >> 2 & 1, 0], b[:, i >> 1 & 1, 1], b[:, i & 1, 2]], axis=1) for i in range(8)], axis=1)
        clip = corners @ view_proj[:3, :3].T + view_proj[:3, 3]
        w = corners @ view_proj[3, :3] + view_proj[3, 3]
        outside = np.zeros(len(b), dtype=bool)
        for axis in range(3):
            outside |= (clip[:, :, axis] > w).all(axis=1) | (clip[:, :, axis] < -w).all(axis=1)
        visible = ~outside
        if visible.all():
            vao.render(moderngl.TRIANGLES)
            return
        # merge runs of consecutive visible meshes into one draw each
        start = None
        for k, (first, count) in enumerate(group.ranges + [(None, None)]):
            if k < len(visible) and visible[k]:
                if start is None:
                    start = first
                end = first + count
            elif start is not None:
                vao.render(moderngl.TRIANGLES, vertices=end - start, first=start)
                start = None

    def _bind_material(self, prog, mat: Material, first_unit: int = 0) -> None:
        flags = 0
        wraps = np.zeros((len(SLOTS), 2), np.int32)
        st_s = np.tile(np.array([1.0, 0.0, 0.0], np.float32), (len(SLOTS), 1))
        st_t = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (len(SLOTS), 1))
        border = np.tile(np.array([1.0, 0.0, 1.0, 0.0], np.float32), (len(SLOTS), 1))
        for i, slot in enumerate(SLOTS):
            value = getattr(mat, _SLOT_FIELDS[slot])
            tex = value if isinstance(value, Texture) else None
            if tex is not None:
                flags |= 1 << i
                wraps[i] = (WRAPS.index(tex.wrap_s), WRAPS.index(tex.wrap_t))
                st_s[i], st_t[i] = tex.st_transform
                border[i] = black_border_mapping(tex.shape[0], tex.shape[1], tex.wrap_s, tex.wrap_t)
                prog.bind_sampler(f"u_tex_{slot}", self._texture(tex), first_unit + i)
            else:
                prog.bind_sampler(f"u_tex_{slot}", self._white, first_unit + i)
        prog.set("u_wrap", wraps)
        prog.set("u_st_s", st_s)
        prog.set("u_st_t", st_t)
        prog.set("u_border", border)
        prog["u_diffuse"] = mat.diffuse_color if not isinstance(mat.diffuse_color, Texture) else (1.0, 1.0, 1.0)
        prog["u_metallic"] = mat.metallic if not isinstance(mat.metallic, Texture) else 0.0
        prog["u_dielectric_f0"] = maths.dielectric_f0(mat.ior)
        prog["u_roughness"] = mat.roughness if not isinstance(mat.roughness, Texture) else 0.5
        prog["u_opacity"] = mat.opacity if not isinstance(mat.opacity, Texture) else 1.0
        prog["u_opacity_threshold"] = mat.opacity_threshold
        prog["u_emissive"] = mat.emissive_color if not isinstance(mat.emissive_color, Texture) else (0.0, 0.0, 0.0)
        prog["u_specular"] = mat.specular_color if not isinstance(mat.specular_color, Texture) else (0.0, 0.0, 0.0)
        prog["u_specular_workflow"] = int(mat.use_specular_workflow)

    def _kernel(self, kind: str, n: int) -> np.ndarray:
        key = (kind, n)
        if key not in self._kernel_cache:
            if kind == "hemisphere":
                self._kernel_cache[key] = maths.cosine_hemisphere_kernel(n)
            elif kind.startswith("blocker:"):
                self._kernel_cache[key] = maths.blocker_search_kernel(kind.split(":", 1)[1], n)
            else:
                self._kernel_cache[key] = maths.shadow_kernel(kind, n)
        return self._kernel_cache[key]

    def _noise(self, size: int):
        if self._noise_key != size:
            if self._noise_tex is not None:
                self._noise_tex.release()
            rot = maths.noise_tile(size)
            # Step jitter: another permutation of the same tile (a transpose
            # with a golden-ratio shift), so rotation and jitter are uncorrelated.
            jit = np.mod(rot.T + 0.61803398875, 1.0).astype(np.float32)
            data = np.stack([rot, jit], axis=2).astype(np.float32)
            import moderngl

            self._noise_tex = self.ctx.texture((size, size), 2, data.tobytes(), dtype="f4")
            self._noise_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._noise_key = size
        return self._noise_tex

    # ------------------------------------------------------------------ render

    def render(self, settings: RenderSettings | None = None, width: int = 512, height: int = 512) -> GLResult:
        """Render every AOV at ``width`` × ``height`` (× ``settings.supersample`` internally).

        Raises
        ------
        SettingsError
            A non-positive or too large image size.
        """
        if self._released:
            raise RuntimeError("Renderer.render called after release()")
        self._make_current()
        return self._render(settings, width, height)

    def _render(self, settings: RenderSettings | None, width: int, height: int) -> GLResult:
        import moderngl

        settings = RenderSettings() if settings is None else settings
        for name, v in (("width", width), ("height", height)):
            if not isinstance(v, (int, np.integer)) or not 1 <= int(v) <= 8192:
                raise SettingsError(f"{name}: must be an integer in [1, 8192] (got {v!r})")
        k = settings.supersample
        w, h = int(width) * k, int(height) * k
        if w > 16384 or h > 16384:
            raise SettingsError(f"supersample: {width}x{height} x {k} exceeds 16384 pixels per side")
        t_start = time.perf_counter()
        ctx = self.ctx
        self._ensure_frame(w, h)
        f = self._frame
        cam = self.scene.camera
        view = cam.view_matrix()
        proj = cam.projection_matrix(w, h)
        view_proj = proj @ view
        eye = tuple(float(x) for x in cam.position)
        cam_uniforms = {"u_world_from_view": cam.world_from_camera, "u_proj_scale": (float(proj[0, 0]), float(proj[1, 1])),
                        "u_frame_size": (float(w), float(h))}
        self._cam_uniforms = cam_uniforms
        timings = {p: 0.0 for p in PASS_NAMES}
        queries = []

        import contextlib

        @contextlib.contextmanager
        def timed(name):
            q = ctx.query(time=True)
            queries.append((name, q))
            with q:
                yield
                if self._software:
                    # llvmpipe bins draws and rasterises them at the next flush:
                    # without one inside the query the work lands in a later pass.
                    ctx.finish()

        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)

        # 1. G-buffer
        with timed("gbuffer"):
            fbo = f["fbo_g"]
            fbo.use()
            fbo.viewport = (0, 0, w, h)
            fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            ctx.enable(moderngl.DEPTH_TEST)
            for g in self._groups:
                mat = self.scene.materials[g.material]
                prog = self.programs.get("gbuffer.glsl", TEX_FLAGS=self._tex_flags(mat), CUTOUT=int(mat.has_cutout), INSTANCED=int(g.inst is not None))
                prog.set("u_view_proj", view_proj)
                prog.set("u_view", view)
                prog["u_eye"] = eye
                self._bind_material(prog, mat)
                self._draw(self._vao(g, prog, False), g, view_proj)

        # 2. shadow maps
        technique = settings.shadows.technique
        lights = [(i, l) for i, l in enumerate(self.scene.emitters) if isinstance(l, (SphereLight, DistantLight, DiskLight, RectLight))]
        maps: dict[int, tuple] = {}
        if technique != "none" and lights:
            for i, light in lights:
                maps[i] = self._cached_shadow_map(i, light, settings)
            stale = [(i, l) for i, l in lights if maps[i] is None]
            if stale:
                with timed("shadow_maps"):
                    for i, light in stale:
                        maps[i] = self._shadow_map(i, light, settings)

        # 3. lighting
        with timed("lighting"):
            fbo = f["fbo_l"]
            fbo.use()
            fbo.viewport = (0, 0, w, h)
            fbo.clear(0.0, 0.0, 0.0, 0.0)
            ctx.disable(moderngl.DEPTH_TEST)
            ctx.enable(moderngl.BLEND)
            ctx.blend_func = moderngl.ONE, moderngl.ONE
            ctx.blend_equation = moderngl.FUNC_ADD
            denoise = settings.shadows.technique in ("pcf", "pcss") and settings.shadows.denoise_radius > 0
            for i, light in lights:
                if denoise and maps.get(i) is not None:
                    continue
                self._light_pass(i, light, settings, maps.get(i), eye)
            ctx.disable(moderngl.BLEND)
        if denoise:
            for i, light in lights:
                if maps.get(i) is None:
                    continue
                with timed("lighting"):
                    fbo = f["fbo_ls"]
                    fbo.use()
                    fbo.viewport = (0, 0, w, h)
                    fbo.clear(0.0, 0.0, 0.0, 0.0)
                    self._light_pass(i, light, settings, maps[i], eye, split=True)
                with timed("shadow_denoise"):
                    self._separable_blur(settings.shadows.denoise_radius, settings.shadows.denoise_depth_sigma,
                                         "ls_vis", "ls_vis_tmp", "ls_vis_blur", w, h)
                with timed("lighting"):
                    fbo = f["fbo_l"]
                    fbo.use()
                    fbo.viewport = (0, 0, w, h)
                    ctx.enable(moderngl.BLEND)
                    ctx.blend_func = moderngl.ONE, moderngl.ONE
                    prog = self.programs.get("light_accumulate.glsl")
                    prog.bind_sampler("u_light", f["ls_light"], 0)
                    prog.bind_sampler("u_visibility", f["ls_vis_blur"], 1)
                    self._fullscreen(prog)
                    ctx.disable(moderngl.BLEND)

        # 4. SSAO / GTAO
        ao_tex = self._white
        ao = settings.ao
        if ao.technique != "none":
            if ao.technique == "gtao":
                with timed("back_depth"):
                    fbo = f["fbo_back"]
                    fbo.use()
                    fbo.viewport = (0, 0, w, h)
                    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
                    ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
                    # Meshes wind CCW around their geometric normal (the Scene
                    # contract): culling front faces leaves the back faces to
                    # the shader, which still tests the smooth normal.
                    ctx.front_face = "ccw"
                    ctx.cull_face = "front"
                    for g in self._groups:
                        # Instanced groups need the per-copy transforms in the vertex stage.
                        prog = self.programs.get("back_depth.glsl", INSTANCED=int(g.inst is not None))
                        prog.set("u_view_proj", view_proj)
                        prog.set("u_view", view)
                        prog["u_eye"] = eye
                        prog.bind_sampler("g_depth", f["g_depth"], 0)
                        self._draw(self._vao(g, prog, False), g, view_proj)
                    ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
                    ctx.cull_face = "back"
                    fbo = f["fbo_ao_depth"]
                    fbo.use()
                    fbo.viewport = (0, 0, w, h)
                    prog = self.programs.get("ao_depth.glsl")
                    for unit, (name, tex) in enumerate((("g_depth", f["g_depth"]), ("g_vnormal", f["g_vnormal"]), ("g_back_depth", f["back_depth"]))):
                        prog.bind_sampler(name, tex, unit)
                    prog["u_thickness"] = ao.effective_thickness
                    prog["u_bias"] = ao.bias
                    self._fullscreen(prog)
            with timed("ssao"):
                if ao.technique == "gtao":
                    prog = self.programs.get("gtao.glsl", GTAO_SLICES=ao.gtao_slices, GTAO_STEPS=ao.gtao_steps)
                    prog.bind_sampler("u_depth_thickness", f["ao_depth"], 3)
                else:
                    prog = self.programs.get("ssao.glsl", AO_SAMPLES=ao.samples, AO_STEPS=ao.steps)
                    prog.set_array("u_kernel", self._kernel("hemisphere", ao.samples))
                fbo = f["fbo_ao_raw"]
                fbo.use()
                fbo.viewport = (0, 0, w, h)
                prog.bind_sampler("g_depth", f["g_depth"], 0)
                prog.bind_sampler("g_vnormal", f["g_vnormal"], 1)
                # Raw SSAO uses one kernel for every pixel: per-pixel rotation
                # without a blur scored under no AO in SSIM on every built-in
                # scene (crevices 0.807 vs 0.815, relief 0.803 vs 0.875 at 32
                # samples; still under at 128), the banding of one kernel less so.
                prog.bind_sampler("u_noise", self._noise(1 if ao.technique == "ssao" else ao.noise_size), 2)
                prog.set("u_view_rotation", view[:3, :3])
                self._set_camera(prog, cam_uniforms)
                prog["u_radius"] = ao.radius
                prog["u_bias"] = ao.bias
                if ao.technique != "gtao":
                    prog["u_thickness"] = ao.effective_thickness
                self._fullscreen(prog)
            ao_tex = f["ao_raw"]
            if ao.technique in ("ssao_blur", "gtao") and ao.blur_radius > 0:
                with timed("ao_blur"):
                    self._separable_blur(ao.blur_radius, ao.blur_depth_sigma, "ao_raw", "ao_tmp", "ao_blur", w, h)
                ao_tex = f["ao_blur"]

        # 5. composite
        with timed("composite"):
            prog = self.programs.get("composite.glsl")
            fbo = f["fbo_color"]
            fbo.use()
            fbo.viewport = (0, 0, w, h)
            self._set_camera(prog, cam_uniforms)
            for unit, (name, tex) in enumerate((("g_depth", f["g_depth"]), ("g_kd", f["g_kd"]), ("g_f0", f["g_f0"]),
                                                ("g_emission", f["g_emission"]), ("u_direct", f["l_direct"]), ("u_ao", ao_tex))):
                prog.bind_sampler(name, tex, unit)
            dome = self.scene.dome
            prog.bind_sampler("u_dome", self._dome_tex if self._dome_tex is not None else self._white, 6)
            prog["u_has_dome_texture"] = int(self._dome_tex is not None)
            prog["u_has_ao"] = int(ao_tex is not self._white)
            prog["u_dome_radiance"] = tuple(float(x) for x in (dome.radiance if dome is not None else (0.0, 0.0, 0.0)))
            prog.set("u_light_from_world", (dome.world_from_light.T if dome is not None else np.eye(3)).astype(np.float64))
            prog["u_ambient"] = tuple(float(x) for x in self._ambient(settings))
            prog.set("u_inv_view_proj", np.linalg.inv(view_proj))
            prog["u_size"] = (float(w), float(h))
            self._fullscreen(prog)

        for name, q in queries:
            timings[name] += q.elapsed / 1e6
        t0 = time.perf_counter()
        aovs = self._read_aovs(settings, ao_tex, k)
        timings["readback"] = (time.perf_counter() - t0) * 1e3
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        return GLResult(aovs=aovs, timings=timings, warnings=tuple(self.scene.warnings) + tuple(self.warnings), renderer=self.renderer_name)

    def _ambient(self, settings: RenderSettings) -> np.ndarray:
        if settings.shading.ambient == "constant":
            return np.asarray(settings.shading.ambient_color, dtype=np.float64)
        dome = self.scene.dome
        return dome.average_radiance if dome is not None else np.zeros(3)

    @staticmethod
    def _set_camera(prog, cam_uniforms: dict) -> None:
        for k, v in cam_uniforms.items():
            prog.set(k, np.asarray(v, dtype=np.float64) if isinstance(v, np.ndarray) else v)

    def _fullscreen(self, prog) -> None:
        import moderngl

        vao = self._empty_vaos.get(id(prog))
        if vao is None:
            vao = self._empty_vaos[id(prog)] = self.ctx.vertex_array(prog.glprog, [])
        vao.render(moderngl.TRIANGLES, vertices=3)

    # ------------------------------------------------------------------ shadows

    def _map_kind(self, light, settings: RenderSettings) -> str:
        if isinstance(light, DistantLight):
            return "ortho"
        return "perspective" if settings.shadows.sphere_map == "perspective" else "cube"

    def _shadow_key(self, light, settings: RenderSettings) -> tuple:
        kind = self._map_kind(light, settings)
        return (kind, settings.shadows.resolution, settings.shadows.perspective_fov if kind == "perspective" else None)

    def _cached_shadow_map(self, index: int, light, settings: RenderSettings) -> dict | None:
        sm = self._shadow_maps.get(index)
        if self.cache_shadow_maps and sm is not None and sm.info is not None and sm.key == self._shadow_key(light, settings):
            return sm.info
        return None

    def _shadow_map(self, index: int, light, settings: RenderSettings) -> dict:
        """Light ``index``'s map, re-rendered only when what it depends on changed.

        The scene is static for a Renderer, so a map depends only on its kind,
        resolution and (perspective maps) field of view; with
        ``cache_shadow_maps=False`` every frame renders its maps, as a real-time
        frame would (the benchmark times it that way).
        """
        key = self._shadow_key(light, settings)
        info = self._render_shadow_map(index, light, settings)
        sm = self._shadow_maps[index]
        sm.key, sm.info = key, info
        return info

    def _render_shadow_map(self, index: int, light, settings: RenderSettings) -> dict:
        """Render light ``index``'s map; returns the uniforms the lighting pass needs."""
        import moderngl

        ctx = self.ctx
        kind = self._map_kind(light, settings)
        res = settings.shadows.resolution
        sm = self._ensure_shadow_map(index, kind, res)
        fbo = sm.fbo
        fbo.use()
        fbo.viewport = (0, 0, *sm.texture.size)
        fbo.clear(1e30, 1e30, 1e30, 1e30, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        info: dict = {"kind": kind, "texture": sm.texture, "res": res}
        passes = []  # (viewport, view_proj)
        if kind == "ortho":
            view, proj, extent, near, far = maths.ortho_light_frame(light.direction, self._bounds)
            vp = proj @ view
            wfv = np.linalg.inv(view)
            origin = wfv[:3, 3]
            # depth along the light direction from the view origin
            info.update(origin=origin, direction=np.asarray(light.direction), right=wfv[:3, 0], up=wfv[:3, 1],
                        extent=extent, texel=extent / res, view_proj=vp, search_near=near)
            passes.append(((0, 0, res, res), vp))
            depth_dir = np.asarray(light.direction)
        else:
            pos = np.asarray(light.position, dtype=np.float64)
            dmin, dmax = self._near_geometry[index]
            near = max(min(0.5 * dmin, 0.5 * self._diag), 1e-4 * self._diag, 1e-5)
            far = max(dmax * 1.05, near * 10.0)
            origin = pos
            depth_dir = np.zeros(3)
            radius = self._light_radius(light)
            info.update(origin=pos, search_near=max(dmin, radius, near))
            if kind == "cube":
                proj = maths.perspective(90.0, 1.0, near, far)
                for face in range(6):
                    vp = proj @ maths.cube_face_view(pos, face)
                    passes.append(((face % 3 * res, face // 3 * res, res, res), vp))
                info.update(texel=2.0 / res, view_proj=np.eye(4))
            else:
                fov = settings.shadows.perspective_fov
                centre = (self._bounds[0] + self._bounds[1]) / 2.0
                fwd = centre - pos
                if np.linalg.norm(fwd) < 1e-6:
                    fwd = np.array([0.0, -1.0, 0.0])
                up = np.array([0.0, 1.0, 0.0]) if abs(fwd[1]) < 0.99 * np.linalg.norm(fwd) else np.array([1.0, 0.0, 0.0])
                vp = maths.perspective(fov, 1.0, near, far) @ maths.view_from_basis(pos, fwd, up)
                passes.append(((0, 0, res, res), vp))
                info.update(texel=2.0 * math.tan(math.radians(fov) / 2.0) / res, view_proj=vp)
        for g in self._groups:
            mat = self.scene.materials[g.material]
            cut = mat.has_cutout
            defines = {"MAP_KIND": SHARED_CONSTANTS[f"MAP_{kind.upper()}"], "CUTOUT": int(cut), "INSTANCED": int(g.inst is not None)}
            if cut:
                defines["TEX_FLAGS"] = self._tex_flags(mat)
            prog = self.programs.get("shadow_depth.glsl", **defines)
            prog.set("u_origin", np.asarray(origin, dtype=np.float64))
            prog.set("u_direction", np.asarray(depth_dir, dtype=np.float64))
            if cut:
                self._bind_material(prog, mat)
            vao = self._vao(g, prog, True)
            for viewport, vp in passes:
                fbo.viewport = viewport
                prog.set("u_view_proj", vp)
                self._draw(vao, g, vp)
        ctx.disable(moderngl.DEPTH_TEST)
        return info

    @staticmethod
    def _light_radius(light) -> float:
        """Radius of the light's disk for PCSS, metres (0 for point lights)."""
        if isinstance(light, SphereLight):
            return 0.0 if light.treat_as_point else light.radius
        if isinstance(light, DiskLight):
            return light.radius
        if isinstance(light, RectLight):
            return math.sqrt(light.area / math.pi)  # disk of the same area
        return 0.0

    def _light_pass(self, index: int, light, settings: RenderSettings, smap: dict | None, eye, split: bool = False) -> None:
        f = self._frame
        sh = settings.shadows
        technique = sh.technique if smap is not None else "none"
        if isinstance(light, DistantLight):
            lk = "distant"
            kind = "ortho"
        else:
            lk = "sphere" if isinstance(light, SphereLight) else "area"
            kind = self._map_kind(light, settings)
        if technique == "pcf":
            blocker_taps, filter_taps = 1, settings.pcf.taps
        elif technique == "pcss":
            blocker_taps, filter_taps = settings.pcss.blocker_taps, settings.pcss.filter_taps
        else:
            blocker_taps, filter_taps = 1, 1
        prog = self.programs.get(
            "lighting.glsl",
            LIGHT_KIND=SHARED_CONSTANTS[f"LIGHT_{lk.upper()}"],
            MAP_KIND=SHARED_CONSTANTS[f"MAP_{kind.upper()}"],
            TECHNIQUE=SHARED_CONSTANTS[f"SHADOW_{technique.upper()}"],
            BLOCKER_TAPS=blocker_taps,
            FILTER_TAPS=filter_taps,
            FRESNEL=int(settings.shading.fresnel),
            SHADING_MODEL=SHARED_CONSTANTS[f"SHADING_{settings.shading.model.upper()}"],
            SPLIT=int(split),
        )
        self._set_camera(prog, self._cam_uniforms)
        for unit, name in enumerate(("depth", "normal", "kd", "f0", "fnormal", "vnormal")):
            prog.bind_sampler("g_" + name, f["g_" + name], unit)
        prog["u_eye"] = eye
        sd = settings.shading
        if sd.model == "blinn_phong":
            prog["u_exponent_min"] = sd.exponent_min
            prog["u_exponent_max"] = sd.exponent_max
        prog["u_roughness_floor"] = sd.roughness_floor
        # Widening is Blinn-Phong's: GGX's long-tailed lobe matches the
        # principled references better without it (settings.ShadingSettings).
        prog["u_widen"] = int(sd.light_size_widening and sd.model == "blinn_phong")
        prog["u_light_radius"] = float(self._light_radius(light))
        prog["u_light_tan_half"] = math.tan(light.half_angle) if isinstance(light, DistantLight) else 0.0
        if isinstance(light, DistantLight):
            prog["u_light_dir"] = light.direction
            prog["u_light_power"] = light.irradiance
            prog["u_light_pos"] = (0.0, 0.0, 0.0)
        else:
            prog["u_light_pos"] = light.position
            if isinstance(light, SphereLight):
                power = light.intensity
                prog["u_light_dir"] = (0.0, 0.0, 1.0)
            else:
                power = np.asarray(light.radiance) * light.area
                prog["u_light_dir"] = tuple(float(x) for x in light.normal)
            prog["u_light_power"] = tuple(float(x) for x in power)
        if technique != "none":
            prog.bind_sampler("u_shadow_map", smap["texture"], 6)
            prog["u_map_res"] = smap["res"]
            _, right, up = maths.cube_face_bases()
            prog.set_array("u_face_right", right)
            prog.set_array("u_face_up", up)
            prog.set("u_shadow_view_proj", smap["view_proj"])
            prog.set("u_map_origin", np.asarray(smap["origin"], dtype=np.float64))
            if kind == "ortho":
                prog.set("u_map_dir", np.asarray(smap["direction"], dtype=np.float64))
                prog.set("u_map_right", np.asarray(smap["right"], dtype=np.float64))
                prog.set("u_map_up", np.asarray(smap["up"], dtype=np.float64))
                prog["u_map_extent"] = float(smap["extent"])
                light_size = math.tan(light.half_angle) * settings.pcss.light_size_scale
            else:
                light_size = self._light_radius(light) * settings.pcss.light_size_scale
            prog["u_texel"] = float(smap["texel"])
            prog["u_depth_bias"] = sh.depth_bias
            prog["u_slope_bias"] = sh.slope_bias
            prog["u_normal_offset"] = sh.normal_offset
            prog["u_light_size"] = float(light_size)
            prog["u_search_near"] = float(smap["search_near"])
            prog["u_radius_min"] = settings.pcss.min_radius
            prog["u_radius_max"] = settings.pcss.max_radius
            prog["u_pcf_radius"] = settings.pcf.radius
            if technique in ("pcf", "pcss"):
                prog.set_array("u_filter_taps", self._kernel(sh.kernel, filter_taps))
            if technique == "pcss":
                prog.set_array("u_blocker_taps", self._kernel("blocker:" + sh.kernel, blocker_taps))
        self._fullscreen(prog)

    # ------------------------------------------------------------------ readback

    def _read_aovs(self, settings: RenderSettings, ao_tex, k: int) -> dict:
        f = self._frame
        w, h = self._frame_size

        def read(tex, comps, _unused=None):
            a = np.frombuffer(tex.read(), dtype=tex.dtype).reshape(h, w, comps)
            return a[::-1].astype(np.float32)

        depth = read(f["g_depth"], 1)
        nrm = read(f["g_normal"], 4, "f2")
        alb = read(f["g_albedo"], 4, "f2")
        sh = read(f["l_shading"], 4)
        di = read(f["l_direct"], 4)
        col = read(f["color"], 4)
        mask = nrm[:, :, 3:4]
        if ao_tex is self._white:
            ao = np.ones((h, w, 1), np.float32)
        else:
            ao = read(ao_tex, 2)[:, :, :1]
        weight = sh[:, :, 3:4]
        # Geometry that no light reaches (facing away: an attached shadow) has
        # visibility 0, as in the reference (shadowed / unshadowed := 0 there);
        # pixels without geometry keep 1.
        unreached = np.where(mask > 0.5, 0.0, 1.0)
        vis = np.where(weight > 1e-12, di[:, :, 3:4] / np.maximum(weight, 1e-30), unreached).astype(np.float32)
        aovs = {
            "shading": sh[:, :, :3],
            "visibility": np.clip(vis, 0.0, 1.0),
            "direct": di[:, :, :3],
            "ao": ao,
            "color": col[:, :, :3],
            "depth": depth,
            "normal": nrm[:, :, :3],
            "albedo": alb[:, :, :3],
            "mask": mask,
        }
        if k > 1:
            # Visibility is the ratio of the downsampled sums, as a light-weighted mean.
            wsum = _box_down(weight, k)
            vsum = _box_down(di[:, :, 3:4], k)
            aovs = {n: _box_down(a, k) for n, a in aovs.items()}
            unreached = np.where(aovs["mask"] > 0.5, 0.0, 1.0)
            aovs["visibility"] = np.clip(np.where(wsum > 1e-12, vsum / np.maximum(wsum, 1e-30), unreached), 0.0, 1.0).astype(np.float32)
        aovs["display"] = _color.DisplayParams.for_scene(self.scene, settings).apply(aovs["color"])
        return {n: np.ascontiguousarray(aovs[n], dtype=np.float32) for n in AOV_NAMES}


def _box_down(a: np.ndarray, k: int) -> np.ndarray:
    h, w, c = a.shape
    return a.reshape(h // k, k, w // k, k, c).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)


def render_gl(scene: Scene, settings: RenderSettings | None = None, width: int = 512, height: int = 512) -> GLResult:
    """Render ``scene`` once (creates and releases a context); see :class:`Renderer`."""
    with Renderer(scene) as r:
        return r.render(settings, width, height)


def _instanced_triangles(mesh, budget: int = 1 << 21):
    """World-space (T, 3, 3) triangle chunks of every copy of an instanced mesh.

    Beyond ``budget`` triangles in all, each copy is represented by the 12 triangles of its
    transformed local bounding box (nearer and farther than the mesh: conservative for the
    shadow maps' near and far planes).
    """
    p = mesh.positions.astype(np.float64)
    tri = p[mesh.indices]
    if mesh.triangle_count * mesh.instance_count > budget:
        lb = mesh.local_bounds
        c = np.array([[lb[i >> 2 & 1, 0], lb[i >> 1 & 1, 1], lb[i & 1, 2]] for i in range(8)])
        faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                          [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
        tri = c[faces]
    step = max(1, budget // max(len(tri), 1))
    for start in range(0, mesh.instance_count, step):
        m = mesh.instances[start : start + step]
        w = np.einsum("kij,tcj->ktci", m[:, :3, :3], tri) + m[:, None, None, :3, 3]
        yield w.reshape(-1, 3, 3)
