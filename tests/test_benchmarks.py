"""``python -m benchmarks``: its options, its budget table, and two tiny figures end to end.

Timings are never asserted (they belong to the benchmark's PASS/MISS lines, not to
tests); what is checked is that the entry point parses, judges a row against its
budget the right way round, measures a figure and writes strict JSON.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import __main__ as bench
from benchmarks.common import Budget, Recorder, Row, load_budgets

REPO = Path(__file__).resolve().parents[1]


def _strict_json(path):
    def no_constant(name):
        raise ValueError(f"{path}: non-standard JSON constant {name}")

    return json.loads(path.read_text(), parse_constant=no_constant)


def test_quick_and_full_defaults():
    quick = bench.parse_args(["--quick"])
    full = bench.parse_args([])
    assert quick.mode == "quick" and full.mode == "full"
    assert quick.figures == list(bench.QUICK_FIGURES)
    # issue 12: --quick prints the report's budget row too
    assert "report" in quick.figures and "report" in full.figures and "reference_floor" in full.figures and "reference_floor" not in quick.figures
    assert quick.sizes == [512, 256] and quick.scenes == ["box_on_plane", "McUsd", "bench"]
    assert quick.frames < full.frames and quick.trials < full.trials
    only = bench.parse_args(["--quick", "--only", "gl,metrics", "--sizes", "64", "--frames", "2"])
    assert only.figures == ["gl", "metrics"] and only.sizes == [64] and only.frames == 2
    assert bench.parse_args(["--sizes", "512,1920x1080"]).sizes == [512, (1920, 1080)]
    assert "reference_rebuild" in bench.parse_args(["--rebuild"]).figures


@pytest.mark.parametrize("argv, names", [
    (["--only", "gl,nonsense"], "--only"),
    (["--sizes", "512,abc"], "--sizes"),
    (["--sizes", "512,0x64"], "--sizes"),
    (["--frames", "0"], "--frames"),
    (["--scenes", "no_such_scene"], "--scenes"),
    (["--floor-aovs", "depth"], "--floor-aovs"),
    (["--studies", "shadows/nope"], "--studies shadows/nope"),
])
def test_bad_options_exit_2_with_one_line(argv, names, capsys):
    with pytest.raises(SystemExit) as exc:
        bench.parse_args(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and names in err and err.startswith("benchmarks: error:")


def test_budget_table_has_every_budget_the_figures_use():
    from benchmarks import gl

    budgets = load_budgets()
    used = set(gl.BUDGET_FOR_SIZE.values()) | {"tune_trial_256", "report_wall", "reference_ao_visibility_floor", "reference_sampler_speedup", "reference_rebuild"}
    assert used <= set(budgets)
    for b in budgets.values():
        assert b.value > 0 and b.source and b.unit
    assert budgets["gl_frame_512"].unit == "ms" and budgets["tune_trial_256"].unit == "s"
    assert budgets["reference_ao_visibility_floor"].extra["floor_db"] > 0


def test_rows_are_judged_the_right_way_round():
    most = Budget("t", "x", 10.0, "ms", "at_most", "here")
    least = Budget("s", "y", 10.0, "x", "at_least", "here")
    assert most.met(10.0) and not most.met(10.5) and not most.met(math.nan)
    assert least.met(12.0) and not least.met(9.0)
    lines = []
    rec = Recorder({"t": most, "s": least}, stream=type("S", (), {"write": lambda self, s: lines.append(s), "flush": lambda self: None})())
    assert rec.add(Row("f", "fast", 4.0, "ms", "t")).status == "PASS"
    assert rec.add(Row("f", "slow", 40.0, "ms", "t")).status == "MISS"
    assert rec.add(Row("f", "speed-up", 12.0, "x", "s")).status == "PASS"
    assert rec.add(Row("f", "free", 1.0, "ms")).status is None
    assert rec.rows[1].ratios["budget"] == pytest.approx(4.0)
    text = "".join(lines)
    assert "PASS" in text and "MISS" in text and "no budget" in text
    assert [ln.split()[0] for ln in rec.summary()] == ["PASS", "MISS", "PASS"]
    with pytest.raises(ValueError, match="budget t in ms"):
        rec.add(Row("f", "wrong unit", 1.0, "s", "t"))


def test_tiny_metrics_figure_writes_strict_json(tmp_path, capsys):
    out = tmp_path / "m.json"
    rc = bench.main(["--only", "metrics", "--metric-size", "32", "--metric-repeats", "2", "--no-flip", "--out", str(out)])
    assert rc == 0
    doc = _strict_json(out)
    assert doc["format"] == "rtcompare-bench/1" and doc["errors"] == []
    rows = {r["info"]["metric"]: r for r in doc["rows"]}
    assert set(rows) == {"ssim", "psnr"}
    assert rows["ssim"]["samples"] == 2 and rows["ssim"]["value"] > 0 and rows["ssim"]["info"]["size"] == [32, 32]
    assert rows["psnr"]["ratios"]["ssim"] == pytest.approx(rows["psnr"]["value"] / rows["ssim"]["value"])
    assert "ssim per 32x32 image" in capsys.readouterr().out


def _run_without_shared_scenes(tmp_path, figure, *args):
    """``python -m benchmarks --only FIGURE --scenes box_on_plane,McUsd ARGS`` with no ../shared/scenes: (process, JSON).

    It must exit 0 with McUsd skipped and said so, not an error.
    """
    out = tmp_path / f"{figure}.json"
    env = dict(os.environ, RTCOMPARE_SHARED_SCENES=str(tmp_path / "no-shared-scenes"))
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--only", figure, "--scenes", "box_on_plane,McUsd", *args, "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    doc = _strict_json(out)
    assert doc["errors"] == [] and [(s["figure"], s["what"]) for s in doc["skipped"]] == [(figure, "McUsd")]
    return proc, doc


def test_tiny_gl_figure_through_the_command_line(tmp_path, gl_renderer):
    """Also: McUsd without ../shared/scenes is skipped and said so, not an error (exit 0)."""
    from rtcompare.gl import PASS_NAMES

    proc, doc = _run_without_shared_scenes(tmp_path, "gl", "--sizes", "32,16", "--frames", "2")
    assert "skipped McUsd" in proc.stdout
    every = [r for r in doc["rows"] if r["figure"] == "gl" and r["info"].get("aovs") == "all"]
    static = [r for r in doc["rows"] if r["figure"] == "gl" and r["info"].get("shadow_maps") == "kept"]
    timed = [r for r in doc["rows"] if r["figure"] == "gl" and r["info"].get("pass_timings")]
    rows = [r for r in doc["rows"] if r["figure"] == "gl" and r not in every and r not in static and r not in timed]
    assert [r["info"]["size"] for r in rows] == [32, 16]
    # the per-pass figures come from frames with pass timings, shown with their own whole-frame time
    assert [r["info"]["size"] for r in timed] == [32, 16] and all(r["status"] is None and r["value"] > 0 for r in timed)
    assert timed[0]["ratios"]["frame"] == pytest.approx(timed[0]["value"] / rows[0]["value"])
    # beside each budgeted (display-only) frame: the same frame reading every AOV back, no budget
    assert [r["info"]["size"] for r in every] == [32, 16] and all(r["status"] is None and r["value"] > 0 for r in every)
    assert every[0]["ratios"]["frame"] == pytest.approx(every[0]["value"] / rows[0]["value"])
    # and the frame of a renderer that keeps its shadow maps (static light and geometry), no budget
    assert [r["info"]["size"] for r in static] == [32, 16] and all(r["status"] is None and r["value"] > 0 for r in static)
    assert static[1]["ratios"]["frame"] == pytest.approx(static[1]["value"] / rows[1]["value"])
    for r in rows:
        assert r["samples"] == 2 and r["value"] > 0 and r["status"] is None  # no budget at these sizes
        assert set(PASS_NAMES) <= set(r["info"]["passes_ms"])
    assert rows[1]["ratios"]["box_on_plane 32²"] == pytest.approx(rows[1]["value"] / rows[0]["value"])
    assert "box_on_plane 32² frame" in proc.stdout and "no budget" in proc.stdout


def test_tiny_technique_costs_per_scene(tmp_path, gl_renderer):
    proc, doc = _run_without_shared_scenes(tmp_path, "gl_techniques", "--sizes", "32", "--frames", "1")
    rows = {(r["info"]["scene"], r["info"]["effect"], r["info"]["technique"]): r for r in doc["rows"] if r["figure"] == "gl_techniques"}
    assert {("box_on_plane", "ao", "gtao"), ("box_on_plane", "shadows", "pcss_contact"), ("box_on_plane", "shading", "ggx")} <= set(rows)
    gtao, base = rows[("box_on_plane", "ao", "gtao")], rows[("box_on_plane", "ao", "ssao_blur")]
    assert gtao["ratios"]["ssao_blur"] == pytest.approx(gtao["value"] / base["value"])
    assert "ao/gtao 32² box_on_plane" in proc.stdout


def _gpu_check(tmp_path, path_dirs):
    env = dict(os.environ, PATH=os.pathsep.join(map(str, path_dirs)), PYTHON=sys.executable)
    return subprocess.run(["bash", str(REPO / "benchmarks" / "gpu_check.sh"), str(tmp_path / "out")], cwd=REPO, capture_output=True, text=True, timeout=60, env=env)


def test_gpu_check_refuses_a_machine_without_an_nvidia_gpu(tmp_path):
    """The prepared GPU script (issue 12 item 6) exits 2 with one line where there is no nvidia-smi."""
    proc = _gpu_check(tmp_path, ["/usr/bin", "/bin"])
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().splitlines() == ["gpu_check: no nvidia-smi on PATH: this check needs an NVIDIA GPU and its driver"]
    assert not (tmp_path / "out").exists()


def test_gpu_check_never_records_a_software_rasterizer_as_the_gpu(tmp_path, gl_renderer):
    """With a GPU listed but GL on llvmpipe (this machine), the script stops before any benchmark runs."""
    from rtcompare.gl.context import is_software

    if not is_software(gl_renderer):
        pytest.skip(f"GL here is {gl_renderer}, not a software rasterizer")
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "nvidia-smi").write_text("#!/bin/sh\necho 'NVIDIA Test Card, 555.00, 1000 MiB'\n")
    (fake / "nvidia-smi").chmod(0o755)
    proc = _gpu_check(tmp_path, [fake, "/usr/bin", "/bin"])
    assert proc.returncode == 2, proc.stdout + proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("gpu_check: GL is not on the GPU here (SOFTWARE llvmpipe")
    assert (tmp_path / "out" / "gpu.txt").read_text() == "NVIDIA Test Card, 555.00, 1000 MiB\n"
    assert not (tmp_path / "out" / "gl.json").exists()
