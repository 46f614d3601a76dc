"""``references build --keep-floor``: a rebuild aims at least at the floor it replaces."""

from __future__ import annotations

import json

import pytest

from rtcompare.cli import main
from rtcompare.reference import cli as ref_cli
from rtcompare.reference import render
from rtcompare.reference.store import ReferenceStore

pytestmark = pytest.mark.mitsuba


def test_keep_floor_targets_the_stored_floor(tmp_path, monkeypatch, capsys):
    args = ["references", "build", "distant_sun", "--aov", "ao", "--width", "16", "--height", "16", "--root", str(tmp_path)]
    assert main(args + ["--spp", "8"]) == 0
    store = ReferenceStore(tmp_path)
    first = json.loads((tmp_path / "distant_sun" / "manifest.json").read_text())["aovs"]["ao"]
    floor = float(first["floor_psnr"])
    assert ref_cli._kept_floor(store, "distant_sun", "ao") is None  # below the 60 dB default target
    assert ref_cli._kept_floor(store, "distant_sun", "color") is None  # nothing stored
    # With a default target below the stored floor, an adaptive rebuild must reach the stored floor.
    monkeypatch.setitem(render.TARGETS_DB, "ao", floor - 6.0)
    assert ref_cli._kept_floor(store, "distant_sun", "ao") == pytest.approx(floor)
    assert main(args + ["--force", "--keep-floor"]) == 0
    second = json.loads((tmp_path / "distant_sun" / "manifest.json").read_text())["aovs"]["ao"]
    assert second["target_db"] == pytest.approx(floor)
    assert second["target_met"] and float(second["floor_psnr"]) >= floor
