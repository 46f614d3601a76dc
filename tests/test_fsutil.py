"""rtcompare.fsutil: atomic writes, the staging folder of multi-file outputs, file-system errors as OutputError."""

from __future__ import annotations

import errno

import pytest

from rtcompare.errors import OutputError
from rtcompare.fsutil import atomic_path, make_dirs, output_dir, probe_output_dir, write_text


def _tree(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_output_dir_moves_every_file_in_at_the_end(tmp_path):
    out = tmp_path / "a" / "b"
    with output_dir(out, option="--out") as stage:
        write_text(stage / "one.txt", "1")
        write_text(stage / "two.txt", "2")
        assert not (out / "one.txt").exists()  # nothing in place until the block completes
    assert _tree(out) == ["one.txt", "two.txt"]
    assert (out / "two.txt").read_text() == "2"


def test_output_dir_failure_keeps_the_previous_files_and_removes_what_it_made(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    write_text(out / "one.txt", "previous")
    with pytest.raises(RuntimeError):
        with output_dir(out) as stage:
            write_text(stage / "one.txt", "new")
            raise RuntimeError("render failed half-way")
    assert _tree(tmp_path) == ["out", "out/one.txt"]
    assert (out / "one.txt").read_text() == "previous"
    fresh = tmp_path / "x" / "y"
    with pytest.raises(RuntimeError):
        with output_dir(fresh):
            raise RuntimeError
    assert not (tmp_path / "x").exists()


def test_output_error_inside_names_the_target_not_the_staging_folder(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(OutputError) as info:
        with output_dir(out) as stage:
            with atomic_path(stage / "big.exr"):
                raise OSError(errno.ENOSPC, "No space left on device")
    msg = str(info.value)
    assert msg.startswith(f"{out}/big.exr: cannot write (No space left on device); free some disk space")
    assert ".rtcompare-staging" not in msg
    assert _tree(tmp_path) == []


def test_atomic_path_turns_a_full_disk_into_one_line_and_keeps_the_old_file(tmp_path):
    target = tmp_path / "t.txt"
    target.write_text("old")
    with pytest.raises(OutputError, match=r"t.txt: cannot write \(No space left on device\)"):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert _tree(tmp_path) == ["t.txt"] and target.read_text() == "old"


def test_other_errors_pass_through(tmp_path):
    with pytest.raises(ValueError):
        with atomic_path(tmp_path / "t.txt"):
            raise ValueError("a bug, not the disk")
    assert _tree(tmp_path) == []


def test_a_file_in_the_way(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match=r"file: not a folder \(a file is in the way\); choose another --out"):
        make_dirs(f, "--out")
    with pytest.raises(OutputError, match=r"file: not a folder, so --out .*file/a/b cannot be created in it"):
        probe_output_dir(f / "a" / "b", "--out")
    with pytest.raises(OutputError, match="not a folder"):
        write_text(f / "inside.txt", "x")
    assert _tree(tmp_path) == ["file"]


def test_probe_leaves_nothing_behind(tmp_path):
    probe_output_dir(tmp_path / "new" / "deep", "--out")
    assert _tree(tmp_path) == []
    with pytest.raises(OutputError, match="/proc/rtcompare-x: cannot write"):
        probe_output_dir("/proc/rtcompare-x", "--out")
