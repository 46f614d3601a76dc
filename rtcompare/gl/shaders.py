"""Shader files: a small preprocessor, a program cache and strict uniforms.

File format
-----------
One ``.glsl`` file per program in ``shaders/``. Stages are selected with guards
``#if defined(VERTEX_SHADER)``, ``FRAGMENT_SHADER`` or ``GEOMETRY_SHADER``; a stage
is compiled when the file (or an include) mentions its macro. The preprocessor
adds the ``#version`` line (``330 core`` unless the file starts with its own).

``#include "name.glsl"``
    Inserts ``shaders/name.glsl``. Each file is included at most once per program
    (include guards are implicit); a file that includes itself, directly or
    through others, is an error naming the chain.
``#default NAME VALUE``
    Declares a define the caller may override, with its default. The line becomes
    ``#define NAME <override or VALUE>``. Overriding a name no file of the
    program declares is an error, so a misspelled define cannot pass silently.
Shared constants
    Constants that Python and GLSL share (technique codes, light kinds, tap counts)
    are passed by the caller as ``constants``: plain ``#define`` lines emitted before
    the body; the shaders use them and never write their values.

``#line`` directives keep compiler messages pointing at the right file and line:
every file gets a source-string number (0 = the program file, then includes in
the order met), and a compile error is re-written to ``file.glsl:LINE``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..errors import RtcompareError

SHADER_DIR = Path(__file__).resolve().parents[2] / "shaders"
DEFAULT_VERSION = "#version 330 core"
STAGES = ("VERTEX_SHADER", "GEOMETRY_SHADER", "FRAGMENT_SHADER")

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_DEFAULT = re.compile(r"^\s*#\s*default\s+([A-Za-z_][A-Za-z0-9_]*)\s+(.+?)\s*$")
_VERSION = re.compile(r"^\s*#\s*version\b")
_UNIFORM = re.compile(r"\buniform\s+(?:(?:lowp|mediump|highp)\s+)?\w+\s+([A-Za-z_][A-Za-z0-9_]*)\s*(\[[^\]]*\])?\s*;")


class ShaderError(RtcompareError):
    """A shader file is missing, malformed, fails to compile or is used with a wrong name."""


@dataclass(frozen=True)
class Source:
    """A program's preprocessed source.

    Attributes
    ----------
    name : str — program file name (``"lighting.glsl"``)
    stages : dict of stage macro → full GLSL source
    files : tuple of str — file of each source-string number
    defaults : dict of NAME → default value declared with ``#default``
    uniforms : frozenset of str — uniform names declared in the source
    arrays : frozenset of str — those declared as arrays
    """

    name: str
    stages: dict
    files: tuple
    defaults: dict
    uniforms: frozenset
    arrays: frozenset = frozenset()


def _format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(float(v)) if "e" in repr(v) or "." in repr(v) else f"{v}.0"
    return str(v)


def preprocess(name: str, defines: Mapping[str, Any] | None = None, constants: Mapping[str, Any] | None = None, shader_dir: Path | None = None) -> Source:
    """Expand a program file into per-stage GLSL.

    Parameters
    ----------
    name : str
        File name inside ``shader_dir`` (``"gbuffer.glsl"``).
    defines : mapping NAME → value
        Overrides of ``#default`` declarations.
    constants : mapping NAME → value
        Shared constants emitted as ``#define`` (must not also be ``#default``-ed).
    shader_dir : Path, default ``shaders/`` of the repository

    Raises
    ------
    ShaderError
        Missing file, include cycle, a define with no ``#default``, a constant that
        clashes with a default.
    """
    root = Path(shader_dir) if shader_dir is not None else SHADER_DIR
    defines = dict(defines or {})
    constants = dict(constants or {})
    files: list[str] = []
    defaults: dict[str, str] = {}
    version = DEFAULT_VERSION
    body: list[str] = []

    def expand(fname: str, stack: tuple[str, ...]) -> None:
        nonlocal version
        if fname in stack:
            raise ShaderError(f"{root / stack[0]}: include cycle {' -> '.join(stack + (fname,))}")
        if fname in files:
            return  # included once per program
        path = root / fname
        if not path.is_file():
            where = f" (included from {stack[-1]})" if stack else ""
            raise ShaderError(f"{path}: no such shader file{where}")
        index = len(files)
        files.append(fname)
        lines = path.read_text(encoding="utf-8").splitlines()
        body.append(f"#line 1 {index}")
        for lineno, line in enumerate(lines, start=1):
            if _VERSION.match(line):
                if stack or lineno != 1:
                    raise ShaderError(f"{path}:{lineno}: #version is only allowed on the first line of the program file")
                version = line.strip()
                body.append("")
                continue
            m = _INCLUDE.match(line)
            if m:
                expand(m.group(1), stack + (fname,))
                body.append(f"#line {lineno + 1} {index}")
                continue
            m = _DEFAULT.match(line)
            if m:
                key, value = m.group(1), m.group(2)
                if key in defaults:
                    raise ShaderError(f"{path}:{lineno}: #default {key} declared twice")
                if key in constants:
                    raise ShaderError(f"{path}:{lineno}: {key} is a shared constant and cannot have a #default")
                defaults[key] = value
                chosen = _format_value(defines[key]) if key in defines else value
                body.append(f"#define {key} {chosen}")
                continue
            if re.match(r"^\s*#\s*include\b", line):
                raise ShaderError(f'{path}:{lineno}: malformed #include (expected #include "file.glsl")')
            body.append(line)

    expand(name, ())
    unknown = sorted(set(defines) - set(defaults))
    if unknown:
        declared = ", ".join(sorted(defaults)) or "none"
        raise ShaderError(f"{root / name}: unknown define(s) {', '.join(unknown)} (the program declares: {declared})")
    text = "\n".join(body)
    stages = {}
    head_constants = "".join(f"#define {k} {_format_value(v)}\n" for k, v in sorted(constants.items()))
    for stage in STAGES:
        if stage in text:
            stages[stage] = f"{version}\n#define {stage} 1\n{head_constants}{text}\n"
    if "VERTEX_SHADER" not in stages:
        raise ShaderError(f"{root / name}: no VERTEX_SHADER stage")
    found = list(_UNIFORM.finditer(_strip_comments(text)))
    uniforms = frozenset(m.group(1) for m in found)
    arrays = frozenset(m.group(1) for m in found if m.group(2))
    return Source(name, stages, tuple(files), defaults, uniforms, arrays)


def _strip_comments(text: str) -> str:
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    return re.sub(r"//[^\n]*", "", text)


_LOG_LINE = (
    re.compile(r"(?m)^(\d+):(\d+)\((\d+)\)"),  # Mesa: 0:12(5): error: ...
    re.compile(r"(?m)^(\d+)\((\d+)\)()"),  # NVIDIA: 0(12) : error C0000: ...
)


def map_log(log: str, files: tuple[str, ...]) -> str:
    """Rewrite compiler log locations ``S:L`` to ``file.glsl:L`` using the source-string table."""

    def name(idx: str) -> str:
        i = int(idx)
        return files[i] if 0 <= i < len(files) else f"<source {i}>"

    out = _LOG_LINE[0].sub(lambda m: f"{name(m.group(1))}:{m.group(2)}:{m.group(3)}", log)
    return _LOG_LINE[1].sub(lambda m: f"{name(m.group(1))}:{m.group(2)}", out)


class Program:
    """A compiled program with strict uniform access.

    ``prog["u_name"] = value`` (or :meth:`set`) raises :class:`ShaderError` when
    the source declares no uniform of that name; a declared uniform that the
    compiler optimised away is accepted and ignored (it cannot affect the result).
    """

    def __init__(self, ctx, source: Source):
        import moderngl

        self.source = source
        st = source.stages
        try:
            self.glprog = ctx.program(
                vertex_shader=st["VERTEX_SHADER"],
                geometry_shader=st.get("GEOMETRY_SHADER"),
                fragment_shader=st.get("FRAGMENT_SHADER"),
            )
        except moderngl.Error as exc:
            raise ShaderError(f"{SHADER_DIR / source.name}: compile/link failed:\n{map_log(str(exc), source.files)}") from None
        self._samplers: dict[str, int] = {}
        # what the linker kept, once: ``name in glprog`` walks every member (moderngl 5.x
        # has no __contains__), and a frame sets some 600 uniforms
        self._active = frozenset(self.glprog)

    @property
    def name(self) -> str:
        return self.source.name

    def _check(self, name: str) -> bool:
        if name not in self.source.uniforms:
            raise ShaderError(f"{self.source.name}: no uniform named {name!r} (declared: {', '.join(sorted(self.source.uniforms))})")
        return name in self._active

    def __setitem__(self, name: str, value) -> None:
        self.set(name, value)

    def set(self, name: str, value) -> None:
        """Set a uniform; arrays and matrices as numpy arrays (matrices row-major, transposed here)."""
        if not self._check(name):
            return
        u = self.glprog[name]
        import numpy as np

        if isinstance(value, np.ndarray):
            arr = value
            if arr.ndim == 2 and arr.shape[0] == arr.shape[1] and arr.shape[0] in (2, 3, 4) and u.dimension == arr.size:
                arr = arr.T  # numpy row-major, GLSL column-major
            arr = np.ascontiguousarray(arr, dtype="f4" if arr.dtype.kind == "f" else "i4").reshape(-1)
            active = u.array_length * u.dimension
            if arr.size > active and name in self.source.arrays:
                arr = arr[:active]  # the compiler trimmed the array to the elements the shader reads
            u.write(arr.tobytes())
        else:
            u.value = value

    def set_array(self, name: str, values) -> None:
        """Write a uniform array (``vec2 u_taps[N]``) from an (N, C) array, truncating or checking its length."""
        import numpy as np

        if not self._check(name):
            return
        u = self.glprog[name]
        arr = np.ascontiguousarray(values, dtype="f4")
        need = u.array_length * u.dimension
        if arr.size > need and name in self.source.arrays:
            arr = arr.reshape(-1)[:need]  # the compiler trimmed the array to what the shader reads
        if arr.size != need:
            raise ShaderError(f"{self.source.name}: uniform {name} needs {need} floats, got {arr.size}")
        u.write(arr.tobytes())

    def bind_sampler(self, name: str, texture, unit: int) -> None:
        """Bind ``texture`` to ``unit`` and point the sampler uniform ``name`` at it."""
        texture.use(location=unit)
        if self._check(name):
            self.glprog[name].value = unit

    def release(self) -> None:
        self.glprog.release()


class ProgramCache:
    """Programs compiled once per (file name, frozen defines), for one context."""

    def __init__(self, ctx, constants: Mapping[str, Any] | None = None, shader_dir: Path | None = None):
        self.ctx = ctx
        self.constants = dict(constants or {})
        self.shader_dir = shader_dir
        self._programs: dict[tuple, Program] = {}
        self.compiles = 0

    def get(self, name: str, **defines: Any) -> Program:
        key = (name, frozenset((k, _format_value(v)) for k, v in defines.items()))
        prog = self._programs.get(key)
        if prog is None:
            src = preprocess(name, defines, self.constants, self.shader_dir)
            prog = Program(self.ctx, src)
            self._programs[key] = prog
            self.compiles += 1
        return prog

    def __len__(self) -> int:
        return len(self._programs)

    def release(self) -> None:
        for p in self._programs.values():
            p.release()
        self._programs.clear()
