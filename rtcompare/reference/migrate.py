"""Running code under other OpenBLAS kernels: emulating other CPUs, migrating format-1 keys.

numpy's OpenBLAS picks a kernel for the CPU at start-up; ``OPENBLAS_CORETYPE`` forces
one. Kernels differ in the last bits of float results, which is how a key that hashed
the loader's float64 output (manifest format 1) came to depend on the machine. Here:

- :func:`runnable_coretypes`: the kernels this CPU can run (one it lacks dies with an
  illegal instruction);
- :func:`run_under`: a Python snippet in a subprocess under one kernel;
- :func:`legacy_hashes`: a scene's format-1 hash (:meth:`Scene.derived_hash`) under each
  runnable kernel, so ``references rekey`` can prove that committed images were rendered
  from the current scene on whatever machine built them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

#: Kernel → the /proc/cpuinfo flags it needs.
CORETYPES = {"Prescott": (), "Haswell": ("avx2",), "SkylakeX": ("avx512f",)}


def cpu_flags(cpuinfo: str | None = None) -> set[str]:
    """The CPU's feature flags (empty when /proc/cpuinfo is unreadable, e.g. not Linux)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
        except OSError:
            return set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags") and ":" in line:
            return set(line.split(":", 1)[1].split())
    return set()


def runnable_coretypes(flags: set[str] | None = None) -> dict[str, str]:
    """Kernel name → ``""`` when this CPU can run it, else why not (``"needs avx512f"``).

    Only x86-64 has these kernels; elsewhere every entry says so.
    """
    flags = cpu_flags() if flags is None else flags
    if not flags:
        return {k: "no x86 CPU flags found (/proc/cpuinfo)" for k in CORETYPES}
    out = {}
    for name, needs in CORETYPES.items():
        lacking = [f for f in needs if f not in flags]
        out[name] = f"needs {', '.join(lacking)}, which this CPU lacks" if lacking else ""
    return out


def run_under(coretype: str, code: str, *args: str, timeout: float = 300.0) -> str:
    """Run ``python -c code args...`` with ``OPENBLAS_CORETYPE=coretype``; return its stdout.

    The child imports this checkout's ``rtcompare`` (the parent's ``sys.path`` is passed).
    """
    env = dict(os.environ)
    env["OPENBLAS_CORETYPE"] = coretype
    env["PYTHONPATH"] = os.pathsep.join([p for p in sys.path if p] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    proc = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [f"exit status {proc.returncode}"]
        raise RuntimeError(f"OPENBLAS_CORETYPE={coretype}: {tail[0]}")
    return proc.stdout


_HASHES = """
import json, sys
from rtcompare.scene import load_scene
out = {}
for src in sys.argv[1:]:
    s = load_scene(src)
    out[src] = {"content_hash": s.content_hash(), "derived_hash": s.derived_hash()}
print(json.dumps(out))
"""


def scene_hashes_under(coretype: str, sources: list[str]) -> dict[str, dict[str, str]]:
    """source → {"content_hash", "derived_hash"} of each scene, loaded under ``coretype``."""
    return json.loads(run_under(coretype, _HASHES, *[str(s) for s in sources]).strip().splitlines()[-1])


def legacy_hashes(source: str) -> dict[str, str]:
    """Kernel → the scene's format-1 hash (:meth:`Scene.derived_hash`) under that kernel."""
    out = {}
    for kernel, why_not in runnable_coretypes().items():
        if why_not:
            continue
        out[kernel] = scene_hashes_under(kernel, [source])[str(source)]["derived_hash"]
    return out
