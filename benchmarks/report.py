"""The default report end to end, and its peak memory.

Runs ``python -m rtcompare report --out TMP`` (every built-in scene, and McUsd when
../shared is there, from the committed references) as a child process and takes its
wall time and its peak resident set size from the kernel's accounting of that one
child (``os.wait4``: ``ru_maxrss``, KiB on Linux), so nothing this process holds
is counted. The child's own stdout/stderr go to a log file in TMP (its last lines
are shown when it fails).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import REPO, Recorder, Row


def run_child(argv: list[str], log: Path, env: dict | None = None) -> tuple[int, float, float, float]:
    """Run ``argv`` to the end; returns (exit status, wall s, peak RSS MiB, CPU s = user + system) of that child.

    The peak is the child's own ``ru_maxrss`` (``os.wait4``), not the largest of every
    child this process ever had (``RUSAGE_CHILDREN``).
    """
    with open(log, "wb") as out:
        t0 = time.perf_counter()
        p = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, cwd=REPO, env=env)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)  # reaped here: keep Popen from waiting again
    return p.returncode, wall, usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime


def run(opts, rec: Recorder) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with tempfile.TemporaryDirectory(prefix="rtcompare-bench-report-") as tmp:
        out = Path(tmp) / "report"
        log = Path(tmp) / "report.log"
        argv = [sys.executable, "-m", "rtcompare", "report", "--out", str(out), *opts.report_args]
        rc, wall, rss, cpu = run_child(argv, log, env)
        info: dict = {"argv": argv[1:], "exit_status": rc}
        data = out / "report.json"
        if data.is_file():
            rep = json.loads(data.read_text())
            info["scores"] = len(rep.get("scores", []))
            info["skipped"] = len(rep.get("skipped", []))
            info["scenes"] = len(rep.get("scenes", {}))
        if rc not in (0, 1):  # 1 = partial: still a whole report
            tail = log.read_text(errors="replace").strip().splitlines()[-5:]
            raise RuntimeError(f"rtcompare report exited {rc}: " + " | ".join(tail))
        note = f", {info.get('scores', '?')} scores, {info.get('skipped', 0)} skipped" + (" (partial)" if rc == 1 else "")
        # The budget is the default report's; with --report-args it is another report.
        what = "default report" if not opts.report_args else f"report {' '.join(opts.report_args)}"
        rec.add(Row("report", f"{what} wall time{note}", wall, "s", None if opts.report_args else "report_wall", 1, {}, info))
        # CPU seconds move less than wall time when other work shares the cores.
        rec.add(Row("report", f"{what} CPU time (user + system)", cpu, "s", None, 1, {"wall time": cpu / wall}, {"source": "os.wait4 ru_utime + ru_stime"}))
        rec.add(Row("report", f"{what} peak RSS (the child process)", rss, "MiB", None, 1, {}, {"source": "os.wait4 ru_maxrss"}))
