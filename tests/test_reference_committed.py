"""The committed references: up to date with their scenes, honest about their floors, small.

No rendering here: this reads ``references/<scene>/`` and the scenes they were built from.
A failure "stale" means a scene or the default AO radius changed: rebuild with
``rtcompare references build SCENE`` and commit the result.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtcompare.reference.render import AOVS, TARGETS_DB
from rtcompare.reference.store import ReferenceStore, repository_references
from rtcompare.scene import builtin, load_scene
from rtcompare.settings import RenderSettings

MAX_FILE_BYTES = 2_200_000  # "each under ~2 MB"


@pytest.fixture(scope="module")
def store() -> ReferenceStore:
    return ReferenceStore(repository_references())


def _check_scene(store: ReferenceStore, scene) -> None:
    settings = RenderSettings()
    for aov in AOVS:
        state, reason = store.check(scene, settings, aov)
        assert state == "ok", f"{store.image_path(scene.name, aov)}: {state} ({reason}); rebuild: rtcompare references build {scene.name} --aov {aov}"
        ref = store.load(scene.name, aov, scene=scene, settings=settings)
        c = 1 if aov in ("visibility", "ao") else 3
        assert ref.image.shape == (512, 512, c) and ref.variance.shape == ref.image.shape
        assert ref.mask.shape == (512, 512, 1) and set(np.unique(ref.mask)) <= {0.0, 1.0}
        assert np.isfinite(ref.image).all() and (ref.image >= 0).all()
        if c == 1:
            assert ref.image.max() <= 1.0
            assert np.all(ref.image[ref.mask[:, :, 0] == 0] == 0)
        m = ref.manifest
        # The manifest tells the truth about the floor and the target.
        assert m["target_met"] == (ref.floor_psnr >= m["target_db"])
        # The default target, or a higher one: `build --keep-floor` aims at the floor it replaced.
        assert m["target_db"] >= TARGETS_DB[aov]
        assert m["history"][-1]["spp"] == m["spp"]
        assert math.isclose(m["history"][-1]["floor_psnr"], ref.floor_psnr, abs_tol=1e-3)
        if aov != "color":
            assert ref.floor_psnr >= TARGETS_DB[aov], f"{scene.name}/{aov}: floor {ref.floor_psnr} dB"
    vis = store.load(scene.name, "visibility")
    assert vis.lit is not None and (vis.lit <= vis.mask).all()
    for f in store.scene_dir(scene.name).iterdir():
        assert f.stat().st_size <= MAX_FILE_BYTES, f"{f}: {f.stat().st_size} bytes"


@pytest.mark.parametrize("name", builtin.BUILTIN_SCENES)
def test_builtin_references_are_up_to_date(store, name):
    _check_scene(store, load_scene(name))


@pytest.mark.shared
def test_mcusd_references_are_up_to_date(store, mcusd_path):
    _check_scene(store, load_scene(mcusd_path))
