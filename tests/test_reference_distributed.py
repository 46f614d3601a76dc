"""Reference builds on Dask workers: a two-process LocalCluster renders what a local build does.

One cluster serves the module (its workers import Mitsuba and load the scene once); the
images are tiny so that the whole file takes seconds once the workers are up.
"""

from __future__ import annotations

import numpy as np
import pytest

from rtcompare.cli import main
from rtcompare.errors import SceneError
from rtcompare.imageio import read_exr
from rtcompare.reference.render import HalfTask, render_reference
from rtcompare.scene import load_scene
from rtcompare.settings import RenderSettings

pytestmark = pytest.mark.mitsuba

SIZE = 24


@pytest.fixture(scope="module")
def client():
    from rtcompare.reference.distributed import cluster

    with cluster(workers=2) as c:
        yield c


def test_dask_build_matches_local_build(client):
    """Same seeds, same batches: the workers' halves are the local halves (float summation order aside)."""
    from rtcompare.reference.distributed import dask_runner, scene_spec

    scene = load_scene("distant_sun")
    settings = RenderSettings()
    spec = scene_spec("distant_sun", scene, SIZE, SIZE)
    # Adaptive colour: a pilot pair, then per-pixel counts, so every kind of task travels.
    # (Not box_on_plane: compiling the guided path tracer on both workers takes a minute
    # on a loaded 2-core machine.)
    kw = dict(seed=3, adaptive=True, max_spp=96)
    local = render_reference(scene, "color", SIZE, SIZE, settings, **kw)
    remote = render_reference(scene, "color", SIZE, SIZE, settings, runner=dask_runner(client, spec, settings), **kw)
    assert [h["spp"] for h in remote.history] == [h["spp"] for h in local.history]
    assert local.history[0].get("pilot") is True and len(local.history) >= 2
    assert remote.integrator == local.integrator
    for a, b in ((local.half1, remote.half1), (local.half2, remote.half2), (local.image, remote.image)):
        np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-6)
    assert remote.floor_psnr == pytest.approx(local.floor_psnr, abs=1e-3)
    # The halves are independent estimates, not one estimate twice.
    assert np.abs(local.half1 - local.half2).max() > 0
    # ... and the workers, not this process, rendered them.
    loaded = client.run(lambda: len(__import__("rtcompare.reference.distributed", fromlist=["_CACHE"])._CACHE))
    assert sum(loaded.values()) >= 1


def test_cli_scheduler_build_equals_local_build(client, tmp_path, capsys):
    common = ["references", "build", "distant_sun", "--aov", "ao", "--spp", "8", "--width", str(SIZE), "--height", str(SIZE)]
    assert main(common + ["--root", str(tmp_path / "local")]) == 0
    assert main(common + ["--root", str(tmp_path / "dask"), "--scheduler", client.scheduler.address]) == 0
    a = read_exr(tmp_path / "local" / "distant_sun" / "ao.exr")
    b = read_exr(tmp_path / "dask" / "distant_sun" / "ao.exr")
    np.testing.assert_allclose(b, a, atol=1e-3)  # half-float EXRs of the same sums
    assert "distant_sun/ao: " in capsys.readouterr().out


def test_worker_that_cannot_load_the_scene_says_so_in_one_line(client, tmp_path):
    from rtcompare.reference.backend import init_mitsuba
    from rtcompare.reference.distributed import SceneSpec, dask_runner

    gone = tmp_path / "not_on_the_workers.usda"
    spec = SceneSpec(str(gone), "auto", None, "0" * 64, 8, 8, init_mitsuba())
    with pytest.raises(SceneError) as err:
        dask_runner(client, spec, RenderSettings())([HalfTask("ao", 1, 0, "multijitter", 8)])
    msg = str(err.value)
    assert "\n" not in msg and "cannot load scene" in msg and str(gone) in msg and "same path" in msg


def test_bad_scheduler_address_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    from rtcompare.reference import distributed

    monkeypatch.setattr(distributed, "CONNECT_TIMEOUT_S", 1)
    args = ["references", "build", "distant_sun", "--aov", "ao", "--spp", "4", "--width", "8", "--height", "8", "--root", str(tmp_path)]
    assert main(args + ["--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--scheduler tcp://127.0.0.1:9" in err and "Traceback" not in err
    assert main(args + ["--scheduler", "localhost"]) == 2
    assert "tcp://HOST:8786" in capsys.readouterr().err
    assert main(args + ["--workers", "0"]) == 2
    assert "--workers 0" in capsys.readouterr().err
