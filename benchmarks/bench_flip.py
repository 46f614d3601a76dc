"""Cost of LDR-ꟻLIP per 512² image beside SSIM and PSNR (what ꟻLIP adds to a report).

    python benchmarks/bench_flip.py [--repeat N] [--scene box_on_plane]

Scores the committed ``full`` reference (display values) of a built-in scene
against a perturbed copy of itself (a 10 % exposure drop and a little noise, so
nothing short-circuits) with :func:`rtcompare.metrics.masked_flip`,
``masked_ssim`` and ``masked_psnr``, interleaved, and prints the median
milliseconds of each and ꟻLIP's ratio to SSIM; JSON in
``benchmarks/results/bench_flip.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--scene", default="box_on_plane")
    args = ap.parse_args()

    import numpy as np

    from rtcompare import metrics
    from rtcompare.color import to_display
    from rtcompare.reference.store import ReferenceStore

    ref = ReferenceStore(REPO / "references").load(args.scene, "color")
    b = to_display(ref.image).astype(np.float32)
    rng = np.random.default_rng(0)
    a = np.clip(b * 0.9 + 0.01 * rng.standard_normal(b.shape), 0, 1).astype(np.float32)
    kw = dict(data_range=1.0, channel_axis=-1)
    funcs = {
        "flip": lambda: metrics.masked_flip(a, b, full=True, **kw),
        "ssim": lambda: metrics.masked_ssim(a, b, full=True, **kw),
        "psnr": lambda: metrics.masked_psnr(a, b, **kw),
    }
    for f in funcs.values():
        f()  # warm-up (imports, OpenMP threads)
    times: dict[str, list[float]] = {k: [] for k in funcs}
    for _ in range(args.repeat):
        for k, f in funcs.items():
            t0 = time.perf_counter()
            f()
            times[k].append((time.perf_counter() - t0) * 1e3)
    med = {k: statistics.median(v) for k, v in times.items()}
    h, w = b.shape[:2]
    for k, v in med.items():
        print(f"{k:5s} median {v:8.1f} ms per {w}x{h} image ({args.repeat} runs)")
    print(f"flip / ssim = {med['flip'] / med['ssim']:.2f}")
    out = REPO / "benchmarks" / "results" / "bench_flip.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"median_ms": med, "runs_ms": times, "resolution": [w, h], "scene": args.scene,
                               "cpus": os.cpu_count(), "machine": platform.platform(), "python": platform.python_version()}, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
