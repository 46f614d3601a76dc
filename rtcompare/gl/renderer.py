"""The deferred real-time renderer: G-buffer, shadow maps, lighting, SSAO, composite.

:class:`Renderer` uploads a :class:`~rtcompare.scene.Scene` once (vertex buffers
grouped by material, textures) and renders it with any
:class:`~rtcompare.settings.RenderSettings`; programs are compiled once per
(file, defines) and kept, framebuffers are rebuilt only when the image size
changes, shadow maps only when their kind or resolution does. The tuner and the
report render hundreds of variants through one Renderer.

Passes (timed per pass, ms: see below), one module each in :mod:`rtcompare.gl.passes`
(this module keeps the resources and calls them in order in ``Renderer._render``):

``gbuffer``
    view depth, normal-mapped shading normal (the face normal packed beside), spec/gloss diffuse
    and F0 (glTF conversion), roughness, smooth normal; emission and base colour
    only when needed; alpha-tested cut-outs.
``shadow_maps``
    one float-distance map per emitter: sphere/disk/rect lights a cube map (six
    faces in a 3×2 atlas; every tap picks its face, so kernels cross face edges)
    or one perspective map; distant lights an orthographic map fitted to the
    scene bounds. Skipped when ``shadows.technique`` is ``none``; for
    ``raytraced`` the scene's BVH instead, built and uploaded once per Renderer.
``lighting``
    one full-screen pass per emitter, blended: normalised Blinn-Phong in the
    units of DESIGN.md × the shadow technique (hard, PCF, PCSS; or shadow rays
    through the BVH).
``back_depth`` (GTAO only)
    the nearest back-facing surface behind each pixel, packed with the depth
    into (depth, occluder thickness) for GTAO's samples.
``ssao``, ``ao_blur``
    cosine-weighted hemisphere visibility within ``ao.radius``: range-checked
    SSAO rays, or GTAO's horizon slices (``gtao.glsl``); separable
    depth-aware blur for ``ssao_blur`` and ``gtao``.
``composite``
    direct + emission + ambient × ρ × AO, ρ the BRDF's directional albedo at the
    pixel's N·V and roughness (:func:`.maths.ambient_brdf_table`); the dome behind the geometry.
``readback``
    CPU time to read the AOVs back and build ``display`` (not a GPU pass).

Timings come from timer queries (``ctx.query(time=True)``) on a GPU, which time
the passes as queued. On a software rasteriser (Mesa's llvmpipe), which defers
rasterisation to the next flush, each timed pass instead ends with
``ctx.finish()`` and its time is the wall time around it: there the CPU is the
device, and Mesa's queries misread some passes (a G-buffer drawn alone: 0.4 ms
of 27). That synchronisation is itself a cost on llvmpipe (its threads
rasterise one pass while the main thread transforms and bins the next geometry
pass), so a frame that does not ask for per-pass times (``render(...,
pass_timings=False)``, a real-time frame: the benchmark's budget row) runs
without queries or finishes.

AOVs follow DEVELOPERS.md: float32 (H, W, C), row 0 at the top, see :data:`AOV_NAMES`.
``display`` is ``rtcompare.color.to_display(color, ...)``, the one display transform.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..errors import SettingsError
from ..scene.model import DiskLight, DistantLight, Material, RectLight, Scene, SphereLight, Texture
from ..scene.geometry import box_corners
from ..scene.textures import black_border, black_border_mapping
from ..settings import RenderSettings
from . import maths
from .constants import AOV_NAMES, LIGHT_KINDS, MAP_KINDS, PASS_NAMES, SHARED_CONSTANTS, SLOT_FIELDS, SLOTS, WRAPS
from .context import create_context, describe
from .passes import ao as ao_passes
from .passes import composite, gbuffer, lighting, raytrace, readback, shadow_maps
from .passes.shadow_maps import ShadowMap
from .shaders import ProgramCache, ShaderError

__all__ = ["AOV_NAMES", "PASS_NAMES", "SHARED_CONSTANTS", "SLOTS", "WRAPS", "MAP_KINDS", "LIGHT_KINDS",
           "GLResult", "Renderer", "render_gl", "instance_attributes", "VERTEX_LAYOUT", "INSTANCE_LAYOUT",
           "COLOR_LAYOUT"]

#: Per-vertex buffer layout of a group: (attribute, float count, meaning).
VERTEX_LAYOUT = (("in_position", 3, "world/mesh position, m"), ("in_normal", 3, "smooth normal"),
                 ("in_uv", 2, "texture st"), ("in_tangent", 4, "tangent xyz, bitangent sign w"))
#: Per-instance buffer layout of an instanced group (see :func:`instance_attributes`).
INSTANCE_LAYOUT = (("in_model", 16, "world-from-mesh mat4, column-major"),
                   ("in_normal_matrix", 9, "inverse-transpose mat3, column-major"))
#: Per-vertex colour buffer of a group whose meshes carry ``Mesh.colors`` (the VERTEX_COLORS
#: define of gbuffer.glsl); a buffer of its own, so groups without colours keep their layout.
COLOR_LAYOUT = (("in_color", 3, "base-colour factor, linear RGB"),)


@dataclass(frozen=True)
class GLResult:
    """What one render returns.

    Attributes
    ----------
    aovs : dict of str → (H, W, C) float32
        ``shading, visibility, direct, ao, color, display, depth, normal, albedo, mask``
        (those the render asked for; all by default); row 0 = top. Colour AOVs are linear RGB radiance (W m⁻² sr⁻¹) except
        ``display`` (sRGB-encoded [0, 1]); ``depth`` is view depth in metres
        (0 without geometry); ``normal`` the world-space shading normal.
    timings : dict of str → float
        Milliseconds per pass (:data:`PASS_NAMES`; GPU time, or the wall time of the
        finished pass on a software rasteriser; ``readback`` is CPU time)
        and ``total`` (wall-clock ms of the whole render call); only ``readback``
        and ``total`` when the render was asked for no pass timings.
    warnings : tuple of str
    """

    aovs: dict
    timings: dict
    warnings: tuple = ()
    renderer: str = ""


def eye_inside(group: "_Group", eye, margin: float = 1e-3) -> bool:
    """Whether ``eye`` (3,) (world, metres; None: an orthographic view from outside the scene) lies
    inside the bounds of any of ``group``'s meshes, each grown by ``margin`` of its diagonal; False
    for a group that is never culled."""
    if eye is None or group.closed == 0:
        return False
    b = np.asarray(group.bounds, dtype=np.float64)
    pad = margin * np.linalg.norm(b[:, 1] - b[:, 0], axis=1)[:, None]
    p = np.asarray(eye, dtype=np.float64)
    return bool(((p >= b[:, 0] - pad) & (p <= b[:, 1] + pad)).all(axis=1).any())


def _instanced_closed(mesh, scene: Scene) -> int:
    """:func:`.maths.closed_orientation` of an instanced mesh's copies: the prototype's, times the
    sign its transforms share; 0 when some copies mirror it and others do not, or for a cut-out material."""
    if scene.materials[mesh.material].has_cutout:
        return 0
    det = np.linalg.det(np.asarray(mesh.instances, dtype=np.float64)[:, :3, :3])
    if not ((det > 0.0).all() or (det < 0.0).all()):
        return 0
    return maths.closed_orientation(mesh.positions, mesh.indices) * (1 if det[0] > 0.0 else -1)


def texture_addressing(tex: Texture) -> tuple[tuple[int, int], tuple, tuple, tuple[float, float, float, float]]:
    """How a shader addresses ``tex``: (wrap codes (s, t) in :data:`WRAPS`, st-transform rows (a, b, c) and (d, e, f), black-border mapping)."""
    return ((WRAPS.index(tex.wrap_s), WRAPS.index(tex.wrap_t)), tex.st_transform[0], tex.st_transform[1],
            black_border_mapping(tex.shape[0], tex.shape[1], tex.wrap_s, tex.wrap_t))


class MaterialInputs(NamedTuple):
    """How the material shaders read one material's inputs, per slot of :data:`SLOTS`.

    textures : tuple of (Texture or None)
        The slot's texture, None where the input is a constant.
    flags : int
        Bit i set where slot i is a texture (the ``TEX_FLAGS`` define).
    wrap : (S, 2) int32
        Wrap codes (s, t) in :data:`WRAPS` (0 for a constant).
    st_s, st_t : (S, 3) float32
        The st-transform rows (identity for a constant).
    border : (S, 4) float32
        The black-border mappings (identity for a constant).
    """

    textures: tuple
    flags: int
    wrap: np.ndarray
    st_s: np.ndarray
    st_t: np.ndarray
    border: np.ndarray


def material_inputs(mat: Material) -> MaterialInputs:
    """:class:`MaterialInputs` of ``mat`` (each slot's :func:`texture_addressing`)."""
    wrap = np.zeros((len(SLOTS), 2), np.int32)
    st_s = np.tile(np.array([1.0, 0.0, 0.0], np.float32), (len(SLOTS), 1))
    st_t = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (len(SLOTS), 1))
    border = np.tile(np.array([1.0, 0.0, 1.0, 0.0], np.float32), (len(SLOTS), 1))
    textures = []
    for i, slot in enumerate(SLOTS):
        value = getattr(mat, SLOT_FIELDS[slot])
        tex = value if isinstance(value, Texture) else None
        if tex is not None:
            wrap[i], st_s[i], st_t[i], border[i] = texture_addressing(tex)
        textures.append(tex)
    flags = sum(1 << i for i, tex in enumerate(textures) if tex is not None)
    return MaterialInputs(tuple(textures), flags, wrap, st_s, st_t, border)


#: What a timer query reads when the pass took longer than a 32-bit count of
#: nanoseconds holds: Mesa clamps its result there (4.29 s; a ray-traced light
#: pass on llvmpipe can take longer).
QUERY_CLAMP_NS = 2**32 - 1


def query_ms(elapsed_ns: int, wall_ms: float) -> float:
    """A pass's time in ms: its timer query, or the wall time around it where the query is clamped (:data:`QUERY_CLAMP_NS`)."""
    return wall_ms if elapsed_ns >= QUERY_CLAMP_NS else elapsed_ns / 1e6


@dataclass
class _Group:
    """The meshes of one material in one vertex/index buffer."""

    material: int
    vbo: object
    ibo: object
    vaos: dict = field(default_factory=dict)
    ranges: list = field(default_factory=list)  # (first index, index count) per mesh
    bounds: np.ndarray | None = None  # (M, 2, 3) per-mesh AABBs, for frustum culling
    corners: np.ndarray | None = None  # (M, 8, 3) their corners (scene.geometry.box_corners), for Renderer._draw
    # An instanced mesh (Mesh.instances) is a group of its own: one copy of its vertices
    # and a per-instance buffer (model matrix, normal matrix), drawn with one instanced call.
    inst: object = None
    instance_count: int = 0
    colors: object = None  # per-vertex colour buffer (COLOR_LAYOUT) when a mesh has Mesh.colors
    # maths.closed_orientation of every mesh of the group (+1 / -1), or 0: the group's
    # back faces may be culled where the eye is outside their bounds (Renderer._cull)
    closed: int = 0


#: Textures whose values all lie below this go to the GPU as half floats (float16's largest
#: finite value is 65504; an HDR texel above it keeps the texture float32).
HALF_TEXTURE_MAX = 65000.0


def instance_attributes(instances: np.ndarray) -> np.ndarray:
    """(K, 25) float32 per-instance vertex data: the model matrix and the normal matrix.

    Columns 0-15: the (4, 4) world-from-mesh matrix, column-major (GLSL ``mat4``);
    16-24: the inverse transpose of its linear part, column-major (GLSL ``mat3``).
    """
    m = np.asarray(instances, dtype=np.float64)
    normal = np.transpose(np.linalg.inv(m[:, :3, :3]), (0, 2, 1))
    # GLSL reads matrices column by column: column-major = the transpose's rows.
    return np.concatenate([np.transpose(m, (0, 2, 1)).reshape(-1, 16), np.transpose(normal, (0, 2, 1)).reshape(-1, 9)], axis=1).astype(np.float32)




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
        objs += list(getattr(self, "_ambient_tables", {}).values())
        objs += list(getattr(self, "_empty_vaos", {}).values())
        for sm in getattr(self, "_shadow_maps", {}).values():
            objs += [sm.fbo, sm.texture, sm.depth]
        if getattr(self, "_traced", None) is not None:
            objs += self._traced.objects()
        objs += self._frame_objects()
        self._make_current()
        for o in objs:
            if o is not None:
                o.release()
        self.programs.release()
        if self._own_ctx:
            self.ctx.release()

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
                # Closed meshes of opaque materials go to groups of their own, which
                # the geometry passes draw with back-face culling (_cull); cut-out
                # materials show their back faces through the holes.
                closed = 0 if scene.materials[mesh.material].has_cutout else maths.closed_orientation(mesh.positions, mesh.indices)
                by_material.setdefault((mesh.material, closed), []).append(mesh)
        groups = [(mat, meshes, False, closed) for (mat, closed), meshes in sorted(by_material.items())]
        groups += [(mesh.material, [mesh], True, _instanced_closed(mesh, scene)) for mesh in instanced]
        for mat_index, meshes, is_instanced, closed in groups:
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
            group = _Group(mat_index, vbo, ibo, ranges=ranges, bounds=np.asarray(bounds), corners=box_corners(np.asarray(bounds)), closed=closed)
            if any(mesh.colors is not None for mesh in meshes):
                # a mesh of the group without colours multiplies by white
                cols = [mesh.colors if mesh.colors is not None else np.ones((mesh.positions.shape[0], 3), np.float32) for mesh in meshes]
                group.colors = ctx.buffer(np.concatenate(cols).astype(np.float32).tobytes())
            if is_instanced:
                group.inst = ctx.buffer(instance_attributes(meshes[0].instances).tobytes())
                group.instance_count = meshes[0].instance_count
            self._groups.append(group)
        self._textures: dict[int, object] = {}
        for mat in scene.materials:
            for tex in mat.textures.values():
                self._texture(tex)
        self._material_inputs = tuple(material_inputs(mat) for mat in scene.materials)  # per scene material index
        self._white = ctx.texture((1, 1), 4, np.ones(4, np.float32).tobytes(), dtype="f4")
        self._ambient_tables: dict = {}  # composite.ambient_table, per (Fresnel, roughness floor)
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
        self._shadow_maps: dict[int, ShadowMap] = {}
        self._traced = None  # the ray-traced shadows' hierarchy (passes.raytrace), on first use
        self._frame_size = None
        self._frame: dict[str, object] = {}
        self._back_drawn: set[str] = set()  # back-surface targets drawn this frame (passes.ao.back_surfaces)
        self._noise_key = None
        self._noise_tex = None
        self._kernel_cache: dict = {}
        for light in scene.emitters:
            if not isinstance(light, (SphereLight, DistantLight, DiskLight, RectLight)):
                self.warnings.append(f"light {light.name}: unsupported type {type(light).__name__}, skipped")

    def _make_texture(self, tex: Texture):
        padded, _ = black_border(tex.data, tex.wrap_s, tex.wrap_t)
        # Half floats where every value fits (any 8-bit source does: relative error < 2^-11):
        # llvmpipe filters them about a quarter faster than float32 (McUsd's G-buffer).
        half = bool(np.abs(padded).max(initial=0.0) < HALF_TEXTURE_MAX)
        data = np.ascontiguousarray(padded[::-1], dtype=np.float16 if half else np.float32)  # row 0 = bottom (st t = 0)
        h, w, c = data.shape
        t = self.ctx.texture((w, h), c, data.tobytes(), dtype="f2" if half else "f4")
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
        for name, comps, dtype in gbuffer.TARGETS + gbuffer.OPTIONAL_TARGETS:
            f["g_" + name] = ctx.texture((w, h), comps, dtype=dtype)
        f["g_zbuffer"] = ctx.depth_renderbuffer((w, h))  # framebuffers: gbuffer.framebuffer
        f["l_shading"] = ctx.texture((w, h), 4, dtype="f4")
        f["l_direct"] = ctx.texture((w, h), 4, dtype="f4")
        f["fbo_l"] = ctx.framebuffer([f["l_shading"], f["l_direct"]])
        # one light at a time, for the shadow denoiser: (radiance, w) and (V, ±depth, facet term)
        f["ls_light"] = ctx.texture((w, h), 4, dtype="f4")
        f["ls_vis"] = ctx.texture((w, h), 4, dtype="f4")
        for n in ("ls_vis_tmp", "ls_vis_blur"):
            f[n] = ctx.texture((w, h), 2, dtype="f4")
        f["fbo_ls"] = ctx.framebuffer([f["ls_light"], f["ls_vis"]])
        f["fbo_ls_vis_tmp"] = ctx.framebuffer([f["ls_vis_tmp"]])
        f["fbo_ls_vis_blur"] = ctx.framebuffer([f["ls_vis_blur"]])
        for n in ("ao_raw", "ao_tmp", "ao_blur"):
            f[n] = ctx.texture((w, h), 2, dtype="f4")  # (AO, view depth)
            f["fbo_" + n] = ctx.framebuffer([f[n]])
        f["color"] = ctx.texture((w, h), 4, dtype="f4")
        f["fbo_color"] = ctx.framebuffer([f["color"]])
        import moderngl

        for k, v in f.items():
            if isinstance(v, moderngl.Texture):
                v.filter = (moderngl.NEAREST, moderngl.NEAREST)
                v.repeat_x = v.repeat_y = False
        self._frame = f
        self._frame_size = (w, h)

    # ------------------------------------------------------------------ helpers

    def _vao(self, group: _Group, prog):
        """The group's vertex array for ``prog``, binding exactly the attributes the program declares.

        Raises
        ------
        ShaderError
            The program declares (and uses) a vertex attribute that the group's
            buffers do not hold (a misspelled name, or ``in_model`` without instancing).
        """
        vao = group.vaos.get(id(prog))
        if vao is None:
            import moderngl

            declared = {n for n in prog.glprog if isinstance(prog.glprog[n], moderngl.Attribute)}
            layouts = [(group.vbo, VERTEX_LAYOUT, "")]
            if group.inst is not None:
                layouts.append((group.inst, INSTANCE_LAYOUT, "/i"))
            if group.colors is not None:
                layouts.append((group.colors, COLOR_LAYOUT, ""))
            known = {name for _, layout, _ in layouts for name, _, _ in layout}
            missing = sorted(declared - known)
            if missing:
                raise ShaderError(f"{prog.name}: vertex attribute(s) {', '.join(missing)} not in the vertex buffers "
                                  f"(available: {', '.join(sorted(known))})")
            content = []
            for buffer, layout, divisor in layouts:
                # An attribute the program does not use becomes padding, keeping the others' offsets.
                fmt = " ".join(f"{count}f" if name in declared else f"{4 * count}x" for name, count, _ in layout)
                names = [name for name, _, _ in layout if name in declared]
                if names:
                    content.append((buffer, fmt + divisor, *names))
            vao = self.ctx.vertex_array(prog.glprog, content, index_buffer=group.ibo, index_element_size=4)
            group.vaos[id(prog)] = vao
        return vao

    def _tex_flags(self, material: int) -> int:
        """The TEX_FLAGS define of scene material ``material`` (:attr:`MaterialInputs.flags`)."""
        return self._material_inputs[material].flags

    def _cull(self, group: _Group, flipping_view: bool, eye_inside: bool) -> None:
        """Back-face culling for the next draw of ``group``.

        ``flipping_view``: det(view_proj) < 0 for the view drawn through
        (compute it once per view); ``eye_inside``: the eye lies inside the
        bounds of one of the group's meshes (:func:`eye_inside`, once per
        group and eye). On for a closed group (:func:`.maths.closed_orientation`)
        while the eye is outside: there each back-facing
        triangle lies behind a front-facing one, so the nearest surface is
        the same and llvmpipe skips the set-up of half the triangles. Off
        otherwise. The front face stays counter-clockwise (gl_FrontFacing
        keeps its meaning); which side is culled follows the view's
        orientation: a projective map with det < 0, as GL's projections have
        (NDC is left-handed), keeps a counter-clockwise-from-outside
        triangle counter-clockwise on screen.

        The shadow-map pass uses it (bench scene, 512²: 27 -> 19 ms; every
        report score unchanged). The G-buffer does not: culled there too
        (24 -> 16 ms), 3 silhouette pixels of contact_shadows went black,
        where a back face had won the depth test by rounding and the front
        face's interpolated normal faces away from the camera (the lighting
        pass leaves such pixels unlit): GGX shading PSNR 52.35 -> 51.50 dB.
        """
        import moderngl

        ctx = self.ctx
        if group.closed == 0 or eye_inside:
            ctx.disable(moderngl.CULL_FACE)
            return
        ctx.front_face = "ccw"
        ctx.cull_face = "back" if flipping_view == (group.closed > 0) else "front"
        ctx.enable(moderngl.CULL_FACE)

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
        corners = group.corners
        clip = corners @ view_proj[:3, :3].T + view_proj[:3, 3]
        w = corners @ view_proj[3, :3] + view_proj[3, 3]
        outside = np.zeros(len(corners), dtype=bool)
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

    def _bind_material(self, prog, material: int, first_unit: int = 0) -> None:
        """Bind scene material ``material``'s textures (from ``first_unit``) and set its uniforms on ``prog``."""
        mat = self.scene.materials[material]
        inputs = self._material_inputs[material]
        for i, (slot, tex) in enumerate(zip(SLOTS, inputs.textures)):
            prog.bind_sampler(f"u_tex_{slot}", self._white if tex is None else self._texture(tex), first_unit + i)
        prog.set("u_wrap", inputs.wrap)
        prog.set("u_st_s", inputs.st_s)
        prog.set("u_st_t", inputs.st_t)
        prog.set("u_border", inputs.border)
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
            elif kind == "sobol":
                self._kernel_cache[key] = maths.sobol_2d(n)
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

    def render(self, settings: RenderSettings | None = None, width: int = 512, height: int = 512, *, aovs=None,
               pass_timings: bool = True) -> GLResult:
        """Render at ``width`` × ``height`` (× ``settings.supersample`` internally).

        Parameters
        ----------
        settings : RenderSettings, optional
        width, height : int
            Image size in pixels.
        aovs : iterable of str, optional
            The AOVs to return (names of :data:`AOV_NAMES`); None = all. Only the
            passes they need are rendered (:func:`needed_passes`) and only their
            textures read back; ``GLResult.aovs`` holds exactly these.
        pass_timings : bool
            Time every pass (timer queries; on llvmpipe each pass then ends
            with a ``finish``, which keeps the next pass's geometry work from
            overlapping its rasterisation). False: no queries, no finishes;
            ``GLResult.timings`` holds only ``readback`` and ``total``. The
            images are the same either way.

        Raises
        ------
        SettingsError
            A non-positive or too large image size; an unknown AOV name.
        """
        if self._released:
            raise RuntimeError("Renderer.render called after release()")
        names = AOV_NAMES if aovs is None else tuple(dict.fromkeys(aovs))
        unknown = [n for n in names if n not in AOV_NAMES]
        if unknown or not names:
            raise SettingsError(f"aovs: unknown AOV {', '.join(map(repr, unknown))} (known: {', '.join(AOV_NAMES)})" if unknown
                                else f"aovs: at least one AOV (known: {', '.join(AOV_NAMES)})")
        self._make_current()
        return self._render(settings, width, height, names, pass_timings=bool(pass_timings))

    def _render(self, settings: RenderSettings | None, width: int, height: int, names: tuple = AOV_NAMES, *,
                pass_timings: bool = True) -> GLResult:
        import contextlib

        import moderngl

        settings = RenderSettings() if settings is None else settings
        needs = needed_passes(names)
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
        cam = self.scene.camera
        view = cam.view_matrix()
        proj = cam.projection_matrix(w, h)
        view_proj = proj @ view
        eye = tuple(float(x) for x in cam.position)
        self._view = view  # view-from-world, for passes that march in view space
        self._cam_uniforms = {"u_world_from_view": cam.world_from_camera, "u_proj_scale": (float(proj[0, 0]), float(proj[1, 1])),
                              "u_frame_size": (float(w), float(h))}
        timings = {p: 0.0 for p in PASS_NAMES} if pass_timings else {}
        queries = []

        @contextlib.contextmanager
        def timed(name):
            if not pass_timings:
                yield
                return
            t = time.perf_counter()
            if self._software:
                # llvmpipe bins draws and rasterises them at the next flush, so
                # the pass ends with one; its time is then the wall time (CPU
                # work is the whole pass there, and Mesa's queries read a
                # pass drawn alone into a fresh framebuffer as ~0.4 ms of 27).
                yield
                ctx.finish()
                timings[name] += (time.perf_counter() - t) * 1e3
                return
            q = ctx.query(time=True)
            with q:
                yield
            queries.append((name, q, (time.perf_counter() - t) * 1e3))

        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)

        # 1. G-buffer
        optional = gbuffer.optional_targets(self.scene, albedo="albedo" in names)
        with timed("gbuffer"):
            gbuffer.render(self, w, h, view, view_proj, eye, optional, principled_diffuse=settings.shading.model == "ggx")

        # 2. shadow maps
        technique = settings.shadows.technique if "shadows" in needs else "none"
        lights = [(i, l) for i, l in enumerate(self.scene.emitters)
                  if "lighting" in needs and isinstance(l, (SphereLight, DistantLight, DiskLight, RectLight))]
        if technique != settings.shadows.technique:
            # shading alone is the unshadowed term: the same radiance without the shadow passes
            settings = settings.replace(**{"shadows.technique": "none"})
        maps: dict[int, dict | None] = {}
        if technique == "raytraced" and lights:
            # no maps: the lighting pass traces the scene's hierarchy, built once (the scene is static)
            if self._traced is None:
                with timed("shadow_maps"):
                    raytrace.ensure(self)
            maps = {i: {"kind": "raytraced"} for i, _ in lights}
        elif technique != "none" and lights:
            for i, light in lights:
                maps[i] = shadow_maps.cached(self, i, light, settings)
            stale = [(i, l) for i, l in lights if maps[i] is None]
            if stale:
                with timed("shadow_maps"):
                    for i, light in stale:
                        maps[i] = shadow_maps.render(self, i, light, settings)

        # 3. lighting (shadowed lights through the denoiser, when on, one at a time)
        self._back_drawn = set()
        if lighting.contact_shadows(settings) and maps:
            # PCSS's contact shadows know each occluder's back (shared with GTAO's)
            with timed("back_depth"):
                ao_passes.back_surfaces(self, 2, w, h, view, view_proj, eye)
        denoise = lighting.denoised(settings)
        if "lighting" in needs:
            with timed("lighting"):
                lighting.begin(self, w, h)
                for i, light in lights:
                    if denoise and maps.get(i) is not None:
                        continue
                    lighting.light_pass(self, i, light, settings, maps.get(i), eye)
                lighting.end(self)
            if denoise:
                for i, light in lights:
                    if maps.get(i) is None:
                        continue
                    with timed("lighting"):
                        lighting.begin_split(self, w, h)
                        lighting.light_pass(self, i, light, settings, maps[i], eye, split=True)
                    with timed("shadow_denoise"):
                        lighting.denoise(self, settings, w, h)
                    with timed("lighting"):
                        lighting.accumulate(self, w, h)

        # 4. SSAO / GTAO
        ao_tex = self._white
        ao = settings.ao
        if ao.technique != "none" and "ao" in needs:
            if ao.technique == "gtao":
                with timed("back_depth"):
                    ao_passes.back_depth(self, ao, w, h, view, view_proj, eye)
            with timed("ssao"):
                ao_passes.occlusion(self, ao, w, h, view)
            ao_tex = self._frame["ao_raw"]
            if ao_passes.blurred(ao):
                with timed("ao_blur"):
                    ao_passes.blur(self, ao, w, h)
                ao_tex = self._frame["ao_blur"]

        # 5. composite
        if "composite" in needs:
            with timed("composite"):
                composite.render(self, settings, ao_tex, view_proj, w, h)

        for name, q, wall_ms in queries:
            timings[name] += query_ms(q.elapsed, wall_ms)
        t0 = time.perf_counter()
        aovs = readback.read_aovs(self, settings, ao_tex, k, names)
        timings["readback"] = (time.perf_counter() - t0) * 1e3
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        return GLResult(aovs=aovs, timings=timings, warnings=tuple(self.scene.warnings) + tuple(self.warnings), renderer=self.renderer_name)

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
#: The passes (besides the G-buffer) each AOV needs: ``lighting`` fills ``shading``, ``shadows`` its
#: shadowed half (``direct``, ``visibility``); ``color`` / ``display`` need everything.
AOV_PASSES = {
    "shading": ("lighting",), "visibility": ("lighting", "shadows"), "direct": ("lighting", "shadows"),
    "ao": ("ao",), "color": ("lighting", "shadows", "ao", "composite"), "display": ("lighting", "shadows", "ao", "composite"),
    "depth": (), "normal": (), "albedo": (), "mask": (),
}


def needed_passes(aovs) -> frozenset:
    """The passes a render of ``aovs`` (names of :data:`AOV_NAMES`) needs: a subset of
    ``{"lighting", "shadows", "ao", "composite"}`` (the G-buffer is always drawn)."""
    return frozenset(p for a in aovs for p in AOV_PASSES[a])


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
        c = box_corners(lb)
        faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                          [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
        tri = c[faces]
    step = max(1, budget // max(len(tri), 1))
    for start in range(0, mesh.instance_count, step):
        m = mesh.instances[start : start + step]
        w = np.einsum("kij,tcj->ktci", m[:, :3, :3], tri) + m[:, None, None, :3, 3]
        yield w.reshape(-1, 3, 3)
