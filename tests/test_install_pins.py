"""Reproducible installs: constraints.txt pins the whole dependency closure, as installed.

The README's commands install with ``pip -c constraints.txt``; a dependency added to
pyproject.toml without a pin (or a pin that is not what the references were made with)
fails here, naming it. The store records the versions per AOV and ``references check``
warns — does not fail — when the running Mitsuba or usd-core differs.
"""

from __future__ import annotations

import json
import re
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from rtcompare.cli import main

REPO = Path(__file__).resolve().parents[1]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (REPO / "constraints.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([A-Za-z0-9_.+\-!]+)", line)
        assert m, f"constraints.txt: {line!r} is not an exact 'name==version' pin"
        pins[canonicalize_name(m.group(1))] = m.group(2)
    return pins


def _closure() -> set[str]:
    """Every distribution the package and its test extra need, transitively (this platform)."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    todo = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]
    seen: set[str] = set()
    while todo:
        req = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = canonicalize_name(req.name)
        if name in seen:
            continue
        seen.add(name)
        for sub in metadata.requires(req.name) or []:
            todo.append(Requirement(sub))
    return seen


def test_every_dependency_is_pinned_and_installed_at_its_pin():
    pins = _pins()
    closure = _closure()
    unpinned = sorted(closure - set(pins))
    assert not unpinned, f"constraints.txt lacks {unpinned}: run 'make constraints' and commit it"
    wrong = {n: (pins[n], metadata.version(n)) for n in closure if metadata.version(n) != pins[n]}
    assert not wrong, f"installed versions differ from constraints.txt (pinned, installed): {wrong}; run 'make setup'"
    for core in ("mitsuba", "drjit", "usd-core", "numpy", "moderngl", "scikit-image"):
        assert core in pins


def test_the_makefile_installs_from_the_constraints():
    text = (REPO / "Makefile").read_text(encoding="utf-8")
    assert "-c constraints.txt" in text and re.search(r"^\$\(STAMP\):.*constraints\.txt", text, re.M)


def test_references_record_versions_and_check_warns_on_another_mitsuba(tmp_path, capsys):
    from test_reference_store import _fake_result, _write_scene

    from rtcompare.reference.store import ReferenceStore, package_versions
    from rtcompare.scene import load_scene

    store = ReferenceStore(tmp_path / "refs")
    usd = _write_scene(tmp_path / "tiny.usda")
    scene = load_scene(usd)
    store.save(scene, _fake_result("ao"), None)
    man_path = store.manifest_path("tiny")
    man = json.loads(man_path.read_text())
    assert man["aovs"]["ao"]["versions"]["usd-core"] == package_versions()["usd-core"]
    assert set(man["aovs"]["ao"]["versions"]) >= {"mitsuba", "drjit", "usd-core", "numpy"}
    assert store.version_warnings("tiny", "ao") == [] or man["aovs"]["ao"]["versions"]["mitsuba"] != package_versions()["mitsuba"]
    # Pretend another Mitsuba built it: check warns, still exits 0 for an ok reference.
    man["aovs"]["ao"]["versions"]["mitsuba"] = "3.0.0"
    man["aovs"]["ao"]["versions"]["usd-core"] = "23.11"
    man_path.write_text(json.dumps(man))
    # The checksum of the manifest is not in the manifest: editing it keeps the AOV ok.
    assert store.check(scene, None, "ao")[0] == "ok"
    warnings = store.version_warnings("tiny", "ao")
    assert any("mitsuba 3.0.0" in w for w in warnings) and any("usd-core 23.11" in w for w in warnings)
    main(["references", "check", str(usd), "--root", str(store.root)])
    err = capsys.readouterr().err
    assert "warning: tiny/ao: built with mitsuba 3.0.0, running" in err
