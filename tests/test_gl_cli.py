"""``rtcompare render`` end to end, on a built-in scene and on McUsd."""

import json

import numpy as np
import pytest

from rtcompare.cli import main
from rtcompare.gl import AOV_NAMES
from rtcompare.imageio import read_exr, read_image

from gl_helpers import require_gl

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module", autouse=True)
def _gl():
    require_gl().release()


def test_render_writes_every_aov_and_timings(tmp_path, capsys):
    out = tmp_path / "box"
    rc = main(["render", "box_on_plane", "--out", str(out), "--shadows", "pcss", "--ao", "ssao_blur", "--width", "48", "--height", "32"])
    assert rc == 0
    for name in AOV_NAMES:
        img = read_exr(out / f"{name}.exr")
        assert img.shape[:2] == (32, 48), name
        assert np.isfinite(img).all(), name
    png = read_image(out / "display.png")
    assert png.shape[:2] == (32, 48)
    np.testing.assert_allclose(png[:, :, :3], read_exr(out / "display.exr"), atol=0.5 / 255 + 1e-6)
    info = json.loads((out / "timings.json").read_text())
    assert info["scene"] == "box_on_plane" and info["width"] == 48 and info["warm"] is True
    assert {"gbuffer", "shadow_maps", "lighting", "ssao", "ao_blur", "composite", "total"} <= set(info["timings_ms"])
    assert info["timings_ms"]["shadow_maps"] > 0  # the timed frame renders its shadow maps
    assert "technique = \"pcss\"" in (out / "settings.toml").read_text()
    text = capsys.readouterr().out
    assert "gbuffer" in text and "total" in text


def test_render_profile_and_bad_options(tmp_path, capsys):
    prof = tmp_path / "p.toml"
    prof.write_text("[shadows]\ntechnique = \"hard\"\n[ao]\ntechnique = \"none\"\n")
    rc = main(["render", "box_on_plane", "--out", str(tmp_path / "o"), "--profile", str(prof), "--width", "16", "--height", "16"])
    assert rc == 0
    assert (read_exr(tmp_path / "o" / "ao.exr") == 1.0).all()
    capsys.readouterr()
    bad = tmp_path / "bad.toml"
    bad.write_text("[ao]\nradius = -1.0\n")
    assert main(["render", "box_on_plane", "--out", str(tmp_path / "b"), "--profile", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ao.radius" in err[0] and str(bad) in err[0]
    assert not (tmp_path / "b").exists()  # nothing written on bad input
    assert main(["render", "box_on_plane", "--out", str(tmp_path / "c"), "--width", "0"]) == 2
    assert "--width" in capsys.readouterr().err
    assert main(["render", "no_such_scene", "--out", str(tmp_path / "d")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.shared
def test_render_mcusd(tmp_path, mcusd_path, capsys):
    out = tmp_path / "mc"
    assert main(["render", str(mcusd_path), "--out", str(out), "--width", "64", "--height", "64"]) == 0
    mask = read_exr(out / "mask.exr")
    color = read_exr(out / "color.exr")
    assert 0.3 < mask.mean() < 1.0  # geometry and some sky
    assert np.isfinite(color).all() and color.max() > 0
    vis = read_exr(out / "visibility.exr")
    assert vis.min() < 0.1 and vis.max() == 1.0  # the sun casts shadows
