"""tools/system-deps.sh's Mesa upgrade, on emulated machines (no root, apt or network used).

The script upgrades Debian 12's Mesa 22.3 to bookworm-backports' 25.0 (a faster
llvmpipe, the same scores: README "The GL implementation"). Each test runs it with
fake ``id``, ``dpkg-query`` and ``apt-get`` first on PATH, an os-release file of its
own and a sources directory under tmp_path; the fake apt-get logs its arguments.
The required packages (libLLVM, EGL, chromium) are whatever this machine has, so the
tests look only at what the script does about Mesa (as root, the fake apt-get
"installs" anything missing; the one non-root case skips, saying so, when something is).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "tools" / "system-deps.sh"
LIST_NAME = "rtcompare-bookworm-backports.list"


def _machine(tmp_path: Path, *, codename="bookworm", mesa="22.3.6-1+deb12u1", uid=0, update_fails=False):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "apt.log"

    def tool(name, body):
        p = bin_dir / name
        p.write_text("#!/bin/sh\n" + body + "\n")
        p.chmod(0o755)

    tool("id", f'[ "$1" = -u ] && echo {uid} || exec /usr/bin/id "$@"')
    tool("dpkg-query", f'[ -n "{mesa}" ] && printf %s "{mesa}" || exit 1')
    fail = 'case "$*" in *update*) exit 100;; esac' if update_fails else ""
    tool("apt-get", f'echo "$*" >> "{log}"\n{fail}\nexit 0')
    (tmp_path / "os-release").write_text(f'NAME="Debian GNU/Linux"\nVERSION_CODENAME={codename}\n')
    sources = tmp_path / "sources.list.d"
    sources.mkdir()
    env = {"PATH": f"{bin_dir}:{os.environ['PATH']}", "HOME": str(tmp_path / "home"),
           "RTCOMPARE_OS_RELEASE": str(tmp_path / "os-release"), "RTCOMPARE_APT_SOURCES_DIR": str(sources)}
    return env, log, sources


def _run(env, **extra):
    return subprocess.run(["sh", str(SCRIPT)], env={**env, **extra}, capture_output=True, text=True, timeout=60)


def _mesa_calls(log: Path) -> list[str]:
    """The fake apt-get's calls that take packages from bookworm-backports: the Mesa upgrade
    (a plain install of a required package this machine lacks is not one)."""
    return [c for c in (log.read_text().splitlines() if log.exists() else []) if "bookworm-backports" in c]


def test_bookworm_with_mesa_22_upgrades_from_backports(tmp_path):
    env, log, sources = _machine(tmp_path)
    res = _run(env)
    assert res.returncode == 0, res.stderr
    assert _mesa_calls(log) == ["install -y -qq --no-install-recommends -t bookworm-backports libegl-mesa0 libgl1-mesa-dri"]
    calls = log.read_text().splitlines()
    assert calls.index("update -qq") < calls.index(_mesa_calls(log)[0]), "the backports list is read before the install"
    line = (sources / LIST_NAME).read_text()
    assert "http://deb.debian.org/debian bookworm-backports main" in line
    assert "upgrading Mesa 22.3.6" in res.stdout


@pytest.mark.parametrize("case", [
    {"mesa": "25.0.7-2~bpo12+1"},       # already upgraded: silent
    {"codename": "trixie"},             # Debian 13 ships a new Mesa itself
    {"codename": "jammy"},              # not Debian 12: no bookworm-backports
])
def test_nothing_to_do_about_mesa(tmp_path, case):
    env, log, sources = _machine(tmp_path, **case)
    res = _run(env)
    assert res.returncode == 0, res.stderr
    assert _mesa_calls(log) == []
    assert not (sources / LIST_NAME).exists()
    assert "Mesa" not in res.stdout + res.stderr


def test_keep_leaves_the_system_mesa(tmp_path):
    env, log, sources = _machine(tmp_path)
    res = _run(env, RTCOMPARE_SYSTEM_MESA="keep")
    assert res.returncode == 0 and _mesa_calls(log) == [] and not (sources / LIST_NAME).exists()


def test_unreadable_backports_is_removed_and_setup_goes_on(tmp_path):
    env, log, sources = _machine(tmp_path, update_fails=True)
    res = _run(env)
    assert res.returncode == 0, res.stderr
    assert _mesa_calls(log) == []
    # left in place, it would break every later 'apt-get update' on the machine
    assert not (sources / LIST_NAME).exists()
    assert "bookworm-backports cannot be read" in res.stderr


def test_not_root_says_how_once_and_never_fails(tmp_path):
    env, log, sources = _machine(tmp_path, uid=1000)
    first = _run(env)
    if first.returncode == 2 and "missing system packages" in first.stderr:
        pytest.skip(f"this machine lacks required packages, so the script stops before Mesa: {first.stderr.strip()}")
    second = _run(env)
    assert first.returncode == 0 and second.returncode == 0
    assert "sudo sh tools/system-deps.sh" in first.stderr and first.stderr.count("\n") == 1
    assert second.stderr == "", "the hint is said once per user"
    assert _mesa_calls(log) == [] and not (sources / LIST_NAME).exists()
