"""The shader preprocessor: includes, cycles, #line, declared defaults, strict uniforms, cache."""

import re

import pytest

from rtcompare.gl.shaders import ProgramCache, ShaderError, map_log, preprocess

from gl_helpers import require_gl


def _write(d, files):
    for name, text in files.items():
        (d / name).write_text(text)
    return d


def _effective_lines(src: str, files):
    """Simulate GLSL 3.30 #line semantics: (file, line) of every source line."""
    out = []
    cur_file, cur_line = None, 1
    for line in src.splitlines():
        m = re.match(r"#line (\d+) (\d+)$", line)
        if m:
            cur_line, cur_file = int(m.group(1)), files[int(m.group(2))]
            continue
        out.append((cur_file, cur_line, line))
        cur_line += 1
    return out


def test_include_expands_once_and_line_directives_point_home(tmp_path):
    _write(tmp_path, {
        "prog.glsl": "#include \"a.glsl\"\n#include \"b.glsl\"\n// MAIN3\n#if defined(VERTEX_SHADER)\nvoid main() {}\n#endif\n",
        "a.glsl": "// A1\n#include \"b.glsl\"\n// A3\n",
        "b.glsl": "// B1\n// B2\n",
    })
    src = preprocess("prog.glsl", shader_dir=tmp_path)
    text = src.stages["VERTEX_SHADER"]
    assert text.startswith("#version 330 core\n#define VERTEX_SHADER 1\n")
    assert text.count("// B1") == 1  # included once
    where = {line: (f, n) for f, n, line in _effective_lines(text, src.files) if line.startswith("// ")}
    assert where["// A1"] == ("a.glsl", 1)
    assert where["// A3"] == ("a.glsl", 3)
    assert where["// B1"] == ("b.glsl", 1)
    assert where["// B2"] == ("b.glsl", 2)
    assert where["// MAIN3"] == ("prog.glsl", 3)
    assert "FRAGMENT_SHADER" not in src.stages


def test_include_cycle_is_an_error_naming_the_chain(tmp_path):
    _write(tmp_path, {
        "prog.glsl": "#include \"a.glsl\"\n#if defined(VERTEX_SHADER)\nvoid main() {}\n#endif\n",
        "a.glsl": "#include \"b.glsl\"\n",
        "b.glsl": "#include \"a.glsl\"\n",
    })
    with pytest.raises(ShaderError, match=r"include cycle prog.glsl -> a.glsl -> b.glsl -> a.glsl"):
        preprocess("prog.glsl", shader_dir=tmp_path)
    _write(tmp_path, {"self.glsl": "#include \"self.glsl\"\n"})
    with pytest.raises(ShaderError, match="include cycle"):
        preprocess("self.glsl", shader_dir=tmp_path)


def test_missing_include_names_file_and_includer(tmp_path):
    _write(tmp_path, {"prog.glsl": "#include \"nope.glsl\"\n"})
    with pytest.raises(ShaderError, match=r"nope.glsl: no such shader file \(included from prog.glsl\)"):
        preprocess("prog.glsl", shader_dir=tmp_path)


def test_defines_override_only_declared_defaults(tmp_path):
    _write(tmp_path, {
        "prog.glsl": "#include \"inc.glsl\"\n#default TAPS 16\n#if defined(VERTEX_SHADER)\nvoid main() {}\n#endif\n",
        "inc.glsl": "#default MODE 2\n",
    })
    src = preprocess("prog.glsl", {"TAPS": 32}, shader_dir=tmp_path)
    assert "#define TAPS 32" in src.stages["VERTEX_SHADER"]
    assert "#define MODE 2" in src.stages["VERTEX_SHADER"]  # default kept
    assert src.defaults == {"TAPS": "16", "MODE": "2"}
    assert "#define MODE 5" in preprocess("prog.glsl", {"MODE": 5}, shader_dir=tmp_path).stages["VERTEX_SHADER"]
    with pytest.raises(ShaderError, match=r"unknown define\(s\) TAPZ \(the program declares: MODE, TAPS\)"):
        preprocess("prog.glsl", {"TAPZ": 32}, shader_dir=tmp_path)
    # a shared constant may not be re-declared as an overridable default
    with pytest.raises(ShaderError, match="TAPS is a shared constant"):
        preprocess("prog.glsl", constants={"TAPS": 8}, shader_dir=tmp_path)
    # shared constants become plain defines
    assert "#define PI_ISH 3.0" in preprocess("prog.glsl", constants={"PI_ISH": 3.0}, shader_dir=tmp_path).stages["VERTEX_SHADER"]


def test_version_only_on_first_line(tmp_path):
    _write(tmp_path, {"prog.glsl": "#version 410 core\n#if defined(VERTEX_SHADER)\nvoid main() {}\n#endif\n",
                      "bad.glsl": "// x\n#version 410 core\n"})
    assert preprocess("prog.glsl", shader_dir=tmp_path).stages["VERTEX_SHADER"].startswith("#version 410 core\n")
    with pytest.raises(ShaderError, match="bad.glsl:2: #version"):
        preprocess("bad.glsl", shader_dir=tmp_path)


def test_log_locations_are_mapped_to_files():
    assert map_log("0:12(5): error: x\n1:3(1): error: y", ("p.glsl", "inc.glsl")) == "p.glsl:12:5: error: x\ninc.glsl:3:1: error: y"
    assert map_log("1(7) : error C0000: z", ("p.glsl", "inc.glsl")) == "inc.glsl:7 : error C0000: z"


def test_every_repository_shader_preprocesses():
    from rtcompare.gl.renderer import SHARED_CONSTANTS

    programs = ("gbuffer.glsl", "shadow_depth.glsl", "lighting.glsl", "ssao.glsl", "ao_blur.glsl", "composite.glsl")
    for name in programs:
        src = preprocess(name, constants=SHARED_CONSTANTS)
        assert "VERTEX_SHADER" in src.stages


@pytest.mark.gl
def test_compile_error_reports_include_file_and_line(tmp_path):
    ctx = require_gl()
    try:
        _write(tmp_path, {
            "prog.glsl": "#include \"inc.glsl\"\n#if defined(VERTEX_SHADER)\nvoid main() { gl_Position = vec4(f()); }\n#endif\n",
            "inc.glsl": "// helper\n\nfloat f() { return undefined_thing; }\n",
        })
        cache = ProgramCache(ctx, shader_dir=tmp_path)
        with pytest.raises(ShaderError, match=r"inc\.glsl:3"):
            cache.get("prog.glsl")
    finally:
        ctx.release()


@pytest.mark.gl
def test_strict_uniforms_and_program_cache(tmp_path):
    ctx = require_gl()
    try:
        _write(tmp_path, {"prog.glsl": (
            "#default SCALE 1.0\nuniform float u_used;\nuniform float u_unused;\n"
            "#if defined(VERTEX_SHADER)\nvoid main() { gl_Position = vec4(u_used * SCALE); }\n#endif\n"
            "#if defined(FRAGMENT_SHADER)\nout vec4 c;\nvoid main() { c = vec4(1.0); }\n#endif\n")})
        cache = ProgramCache(ctx, shader_dir=tmp_path)
        p = cache.get("prog.glsl")
        p["u_used"] = 2.0
        p["u_unused"] = 1.0  # declared but optimised away: accepted, ignored
        with pytest.raises(ShaderError, match=r"no uniform named 'u_usd'"):
            p["u_usd"] = 1.0
        assert cache.get("prog.glsl") is p
        q = cache.get("prog.glsl", SCALE=2.0)
        assert q is not p and cache.get("prog.glsl", SCALE=2.0) is q
        assert cache.compiles == 2 and len(cache) == 2
        cache.release()
    finally:
        ctx.release()
