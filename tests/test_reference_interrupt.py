"""Interrupted, concurrent and corrupted reference builds, on a tiny scene, with real processes.

Each build is a real ``rtcompare references build`` subprocess, signalled while it renders
(its lock file names it once rendering has begun). What must hold: the previous images and
manifest are untouched and ``references check`` says ok; two builds of one scene never
interleave; corruption reads as "corrupt" with the rebuild command; a killed multi-AOV
build resumes where it stopped.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rtcompare.reference.store import COMMIT, LOCK, PENDING, ReferenceStore
from rtcompare.scene import load_scene
from test_reference_store import _fake_result, _write_scene

pytestmark = [pytest.mark.mitsuba, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "rtcompare", *args]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _run(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(_cli(*args), capture_output=True, text=True, timeout=timeout, env=_env())


def _snapshot(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir()) if p.is_file() and p.name != LOCK}


def _wait_for_lock(lock: Path, proc: subprocess.Popen, timeout: float = 120.0) -> str:
    """The holder line, once the build holds the scene's lock (it then loads Mitsuba and renders)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"build ended early ({proc.returncode}): {proc.communicate()}")
        # A killed holder leaves its line behind: wait for this process's own.
        if lock.is_file() and lock.read_text().startswith(f"pid {proc.pid} "):
            return lock.read_text().strip()
        time.sleep(0.05)
    raise AssertionError("the build never took its lock")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A tiny scene with every AOV built at 16², and the file snapshot."""
    d = tmp_path_factory.mktemp("tiny")
    usd = _write_scene(d / "tiny.usda")
    root = d / "refs"
    res = _run("references", "build", str(usd), "--root", str(root), "--width", "16", "--height", "16", "--spp", "8")
    assert res.returncode == 0, res.stderr
    return usd, root


def _default_sigint() -> None:
    # A shell without job control starts `cmd &` with SIGINT ignored, and an
    # ignored SIGINT is inherited across exec: Python then installs no
    # KeyboardInterrupt handler and the build never sees the signal (this test
    # failed so whenever the suite was started as a background job). Ctrl-C
    # reaches a build from a terminal, which is what this emulates.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _long_build(usd: Path, root: Path, *extra: str) -> subprocess.Popen:
    # 64² at 400k spp takes minutes: it is always mid-render when signalled.
    return subprocess.Popen(
        _cli("references", "build", str(usd), "--root", str(root), "--width", "16", "--height", "16",
             "--aov", "ao", "--spp", "4000000", "--force", *extra),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), preexec_fn=_default_sigint,
    )


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_a_signal_during_a_build_keeps_the_previous_reference(built, sig):
    usd, root = built
    d = root / "tiny"
    before = _snapshot(d)
    proc = _long_build(usd, root)
    _wait_for_lock(d / LOCK, proc)
    time.sleep(1.5)  # into Mitsuba's render loop
    t_sig = time.monotonic()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    print(f"{sig!r}: exited {time.monotonic() - t_sig:.2f} s after the signal")
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    else:
        assert proc.returncode == -signal.SIGKILL
    assert _snapshot(d) == before
    check = _run("references", "check", str(usd), "--root", str(root))
    assert check.returncode == 0, check.stdout + check.stderr
    assert check.stdout.count("ok       tiny/") == 5
    assert not (d / PENDING).exists() or not (d / PENDING / COMMIT).exists()


def test_a_second_build_of_the_same_scene_exits_2_naming_the_holder(built):
    usd, root = built
    d = root / "tiny"
    before = _snapshot(d)
    first = _long_build(usd, root)
    try:
        holder = _wait_for_lock(d / LOCK, first)
        second = _run("references", "build", str(usd), "--root", str(root), "--width", "16", "--height", "16", "--aov", "ao", "--force", "--spp", "8")
        assert second.returncode == 2, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rtcompare: error:"), second.stderr
        assert f"pid {first.pid}" in lines[0] and "--wait" in lines[0] and str(d) in lines[0]
        assert f"pid {first.pid}" in holder
    finally:
        first.kill()
        first.communicate(timeout=60)
    assert _snapshot(d) == before


def test_wait_queues_behind_the_holder(built, tmp_path):
    usd, root = built
    d = root / "tiny"
    first = _long_build(usd, root)
    waiter = None
    try:
        _wait_for_lock(d / LOCK, first)
        waiter = subprocess.Popen(
            _cli("references", "build", str(usd), "--root", str(root), "--width", "16", "--height", "16", "--aov", "ao", "--force", "--spp", "8", "--wait"),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        )
        time.sleep(3.0)
        assert waiter.poll() is None, "the second build did not wait for the lock"
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
        out, err = waiter.communicate(timeout=300)
        assert waiter.returncode == 0, err
        assert "tiny/ao: replaced (--force)" in out
    finally:
        for p in (first, waiter):
            if p is not None and p.poll() is None:
                p.kill()
                p.communicate()
    assert _run("references", "check", str(usd), "--root", str(root)).returncode == 0


def _keys(root: Path) -> dict[str, str]:
    man = root / "tiny" / "manifest.json"
    if not man.is_file():
        return {}
    return {a: e["key"]["scene_hash"] for a, e in json.loads(man.read_text()).get("aovs", {}).items()}


def test_a_killed_multi_aov_build_resumes_where_it_stopped(tmp_path):
    usd = _write_scene(tmp_path / "tiny.usda")
    root = tmp_path / "refs"
    args = ["references", "build", str(usd), "--root", str(root), "--width", "32", "--height", "32",
            "--aov", "visibility", "--aov", "shading", "--aov", "ao"]
    # ~100M samples per AOV: seconds each, so the kill lands while the second one renders.
    proc = subprocess.Popen(_cli(*args, "--spp", "100000"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    t0 = time.monotonic()
    while time.monotonic() - t0 < 240 and "visibility" not in _keys(root):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    proc.kill()
    proc.communicate(timeout=60)
    finished = _keys(root)
    assert "visibility" in finished and "ao" not in finished, finished
    kept = _snapshot(root / "tiny")
    # Run the same build again (cheaper spp): what was finished is kept, the rest is built.
    res = _run(*args, "--spp", "8")
    assert res.returncode == 0, res.stderr
    assert "tiny/visibility: ok, kept" in res.stdout
    for aov in ("shading", "ao"):
        if aov not in finished:
            assert f"tiny/{aov}: created" in res.stdout, res.stdout
    assert hashlib.sha256((root / "tiny" / "visibility.exr").read_bytes()).hexdigest() == kept["visibility.exr"]
    check = _run("references", "check", str(usd), "--root", str(root))
    assert check.stdout.count("ok       tiny/") == 3 and "missing  tiny/color" in check.stdout


# --------------------------------------------------------------------------- corruption, roll-forward (in process)


def _tiny_store(tmp_path):
    store = ReferenceStore(tmp_path / "refs")
    scene = load_scene(_write_scene(tmp_path / "tiny.usda"))
    for aov in ("visibility", "ao"):
        store.save(scene, _fake_result(aov, value=0.25), None)
    return store, scene


@pytest.mark.parametrize("how", ["truncated EXR", "edited checksum"])
def test_corruption_is_reported_as_corrupt_with_the_rebuild_command(tmp_path, how, capsys):
    from rtcompare.cli import main

    store, scene = _tiny_store(tmp_path)
    d = store.scene_dir("tiny")
    if how == "truncated EXR":
        data = (d / "ao.exr").read_bytes()
        (d / "ao.exr").write_bytes(data[: len(data) // 2])
    else:
        man = json.loads((d / "manifest.json").read_text())
        man["aovs"]["ao"]["files"]["ao.exr"] = "0" * 64
        (d / "manifest.json").write_text(json.dumps(man))
    state, reason = store.check(scene, None, "ao")
    assert state == "corrupt" and "ao.exr" in reason and "checksum" in reason
    assert store.check(scene, None, "visibility")[0] == "ok"
    with pytest.raises(Exception) as info:
        store.load("tiny", "ao", scene=scene)
    assert getattr(info.value, "status", "") == "corrupt"
    assert info.value.command == "rtcompare references build tiny --aov ao --force"
    assert main(["references", "check", str(tmp_path / "tiny.usda"), "--root", str(store.root)]) == 1
    out = capsys.readouterr().out
    assert "corrupt  tiny/ao" in out and "rtcompare references build tiny --aov ao --force" in out


def test_an_unreadable_exr_with_a_matching_checksum_is_corrupt_at_load(tmp_path):
    store, scene = _tiny_store(tmp_path)
    d = store.scene_dir("tiny")
    (d / "ao.exr").write_bytes(b"not an exr")
    man = json.loads((d / "manifest.json").read_text())
    man["aovs"]["ao"]["files"]["ao.exr"] = hashlib.sha256(b"not an exr").hexdigest()
    (d / "manifest.json").write_text(json.dumps(man))
    from rtcompare.errors import ReferenceStoreError

    with pytest.raises(ReferenceStoreError, match="corrupt.*--force") as info:
        store.load("tiny", "ao")
    assert info.value.status == "corrupt"


def test_a_kill_between_commit_and_rename_is_rolled_forward(tmp_path, monkeypatch):
    """The commit point is COMMIT: after it, the next reader finishes the update."""
    from rtcompare.reference import store as store_mod

    store, scene = _tiny_store(tmp_path)
    d = store.scene_dir("tiny")
    real_replace = os.replace
    moved = []

    def dying_replace(src, dst):
        if Path(src).parent.name == PENDING and Path(dst).parent == d and len(moved) == 1:
            raise KeyboardInterrupt  # the process dies after moving one file
        if Path(dst).parent == d:
            moved.append(dst)
        return real_replace(src, dst)

    monkeypatch.setattr(store_mod.os, "replace", dying_replace)
    with pytest.raises(KeyboardInterrupt):
        store.save(scene, _fake_result("ao", value=0.75), None, force=True)
    monkeypatch.setattr(store_mod.os, "replace", real_replace)
    assert (d / PENDING / COMMIT).is_file()
    fresh = ReferenceStore(store.root)  # another process, later
    assert fresh.check(scene, None, "ao")[0] == "ok"
    assert not (d / PENDING).exists()
    assert np.all(fresh.load("tiny", "ao").image == 0.75)
    assert fresh.check(scene, None, "visibility")[0] == "ok"


def test_an_abandoned_pending_folder_is_discarded(tmp_path):
    store, scene = _tiny_store(tmp_path)
    d = store.scene_dir("tiny")
    before = _snapshot(d)
    (d / PENDING).mkdir()
    (d / PENDING / "ao.exr").write_bytes(b"half")
    assert store.recover("tiny") == "discarded"
    assert not (d / PENDING).exists() and _snapshot(d) == before
    assert store.check(scene, None, "ao")[0] == "ok"
