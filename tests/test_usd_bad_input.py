"""Bad input: one SceneError naming the file or prim (the CLI turns it into one line, exit status 2)."""

from __future__ import annotations

import pytest

from rtcompare.errors import SceneError
from rtcompare.scene.usd import load_scene

from usd_helpers import mesh, write_stage


def test_missing_file(tmp_path):
    path = tmp_path / "absent.usda"
    with pytest.raises(SceneError, match="absent.usda: no such file"):
        load_scene(path)


def test_directory_is_not_a_scene(tmp_path):
    with pytest.raises(SceneError, match="is a directory"):
        load_scene(tmp_path)


def test_file_with_a_non_usd_extension(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    with pytest.raises(SceneError, match=r"notes.txt: not a USD file"):
        load_scene(path)


def test_garbage_with_a_usd_extension(tmp_path):
    path = tmp_path / "garbage.usd"
    path.write_bytes(b"\x00\x01 definitely not usd")
    with pytest.raises(SceneError, match=r"garbage.usd: cannot open as USD"):
        load_scene(path)


def test_usda_syntax_error_names_file_and_line(tmp_path):
    path = tmp_path / "broken.usda"
    path.write_text('#usda 1.0\ndef Xform "A"\n{\n    float x = \n}\n')
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert "broken.usda" in msg and "\n" not in msg
    assert "broken.usda:4" in msg or "line" in msg


def test_no_renderable_geometry(tmp_path):
    path = write_stage(tmp_path, 'def Xform "Empty"\n{\n}\n')
    with pytest.raises(SceneError, match="no renderable geometry"):
        load_scene(path)


def test_only_invisible_geometry_is_no_geometry(tmp_path):
    body = mesh("Hidden", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2], extra='    token visibility = "invisible"')
    with pytest.raises(SceneError, match="no renderable geometry"):
        load_scene(write_stage(tmp_path, body))


def test_face_vertex_indices_out_of_range_name_the_prim(tmp_path):
    body = mesh("Bad", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 7])
    with pytest.raises(SceneError, match=r"prim /Bad: faceVertexIndices out of range"):
        load_scene(write_stage(tmp_path, body))


def test_face_vertex_counts_mismatch_name_the_prim(tmp_path):
    body = mesh("Bad", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [4], [0, 1, 2])
    with pytest.raises(SceneError, match=r"prim /Bad: faceVertexCounts"):
        load_scene(write_stage(tmp_path, body))


def test_nan_normals_name_the_prim(tmp_path):
    extra = '    normal3f[] primvars:normals = [(0, 0, 1), (0, 0, nan), (0, 0, 1)] (interpolation = "vertex")'
    body = mesh("BadN", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 2], extra=extra)
    with pytest.raises(SceneError, match=r"prim /BadN: normals contain NaN"):
        load_scene(write_stage(tmp_path, body))


def test_unknown_name_lists_the_builtins():
    with pytest.raises(SceneError, match="not a built-in scene.*box_on_plane"):
        load_scene("no_such_scene")
