"""Cost of the image metrics per image: masked SSIM, PSNR and LDR-ꟻLIP, interleaved.

Scores the committed ``color`` reference of a built-in scene (display values,
512² as committed) against a perturbed copy of itself (10 % darker plus a little
noise, so that nothing short-circuits on identical images), each metric as the
report calls it (``full=True`` maps for SSIM and ꟻLIP). After one warm-up call each
(imports, OpenMP threads), ``opts.metric_repeats`` rounds of all three.
"""

from __future__ import annotations

import time

from .common import REPO, Recorder, Row, interleaved, median


def run(opts, rec: Recorder) -> None:
    import numpy as np

    from rtcompare import metrics
    from rtcompare.color import to_display
    from rtcompare.reference.store import ReferenceStore

    ref = ReferenceStore(REPO / "references").load(opts.metric_scene, "color")
    b = to_display(ref.image).astype(np.float32)
    if opts.metric_size and opts.metric_size < b.shape[0]:
        b = np.ascontiguousarray(b[: opts.metric_size, : opts.metric_size])  # a crop: the tiny test size
    rng = np.random.default_rng(0)
    a = np.clip(b * 0.9 + 0.01 * rng.standard_normal(b.shape), 0, 1).astype(np.float32)
    kw = dict(data_range=1.0, channel_axis=-1)
    funcs = {
        "ssim": lambda: metrics.masked_ssim(a, b, full=True, **kw),
        "psnr": lambda: metrics.masked_psnr(a, b, **kw),
    }
    if opts.flip:
        funcs["flip"] = lambda: metrics.masked_flip(a, b, full=True, **kw)
    for f in funcs.values():
        f()

    def timed(f):
        def job():
            t0 = time.perf_counter()
            f()
            return (time.perf_counter() - t0) * 1e3
        return job

    times = interleaved({k: timed(f) for k, f in funcs.items()}, opts.metric_repeats)
    med = {k: median(v) for k, v in times.items()}
    h, w = b.shape[:2]
    for k, v in med.items():
        ratios = {} if k == "ssim" else {"ssim": v / med["ssim"]}
        rec.add(Row("metrics", f"{k} per {w}x{h} image ({opts.metric_scene} color)", v, "ms", None, len(times[k]), ratios, {"metric": k, "size": [w, h], "runs_ms": times[k]}))
