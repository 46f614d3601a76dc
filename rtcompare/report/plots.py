"""Bar charts of SSIM by technique, one per effect across scenes (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ..effects import Effect
from ..fsutil import atomic_path
from ..scoring import Score


def ssim_bar_chart(effect: Effect, scenes: Sequence[str], scores: Sequence[Score], path: Path) -> bool:
    """Write a grouped bar chart (x: scenes, bars: techniques) of ``effect``'s SSIM; False if nothing to plot."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np

    by = {(s.scene, s.technique): s.ssim for s in scores if s.effect == effect.name}
    if not by:
        return False
    scenes = [sc for sc in scenes if any((sc, t.name) in by for t in effect.techniques)]
    techs = [t for t in effect.techniques if any((sc, t.name) in by for sc in scenes)]
    n = len(techs)
    width = 0.8 / max(n, 1)
    x = np.arange(len(scenes))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(scenes) + 2.5), 3.4), dpi=100)
    colors = plt.get_cmap("tab10")
    lo = 1.0
    for i, t in enumerate(techs):
        vals = [by.get((sc, t.name), np.nan) for sc in scenes]
        lo = min([lo] + [v for v in vals if v == v])
        ax.bar(x + (i - (n - 1) / 2) * width, vals, width * 0.92, label=t.name, color=colors(i % 10))
    ax.set_xticks(x)
    ax.set_xticklabels(scenes, rotation=15 if len(scenes) > 5 else 0, ha="right" if len(scenes) > 5 else "center")
    ax.set_ylabel("masked SSIM")
    bottom = max(-1.0, min(0.9, np.floor((lo - 0.05) * 10) / 10))
    ax.set_ylim(bottom, 1.0)
    ax.set_title(f"{effect.name}: SSIM by technique")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return True
