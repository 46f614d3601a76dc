"""Mitsuba 3 references: Scene → Mitsuba, pixel-centre estimators, noise floors, the store.

Public API::

    from rtcompare.reference import render_reference, ReferenceStore
    res = render_reference(scene, "ao", 512, 512, settings)       # ReferenceResult
    store = ReferenceStore(Path("references"))
    store.status(scene, settings, "ao")                            # "ok" | "stale" | "missing"
    ref = store.load(scene.name, "ao")                             # StoredReference

Importing this package does not import Mitsuba; the first render does (see
:mod:`rtcompare.reference.backend`).
"""

from .render import AOVS, TARGETS_DB, ReferenceResult, render_reference
from .store import ReferenceStore, StoredReference

__all__ = ["AOVS", "TARGETS_DB", "ReferenceResult", "ReferenceStore", "StoredReference", "render_reference"]
