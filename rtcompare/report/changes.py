"""What changed since the last report: Δ per cell, regressions, and a short run history.

``rtcompare report --baseline OLD/report.json`` compares every (scene, effect,
technique) SSIM of this run with the baseline's. Without ``--baseline`` the
baseline is the report the run is about to replace (``OUT/report.json``), else, when
``OUT`` is in a folder named ``reports`` (``reports/latest`` by default), the
newest other ``*/report.json`` there.

"Within noise" rule: a cell's noise band is the larger, over the two reports,
of its reference's ``1 − SSIM ceiling`` (:func:`rtcompare.metrics.ssim_ceiling`:
how far from 1 a converged image is expected to land against that reference),
or ``1 − floor SSIM`` where a report has no ceiling. A Δ strictly inside the band
(``|Δ| < band``, the rule :func:`rtcompare.metrics.within_noise` uses for ties)
cannot be told from reference noise and is shown grey; outside it, up is green
and down is red. Δ = 0 exactly is "same" and not listed.

``--fail-on-regression DELTA`` fails (exit status 1) on every cell whose SSIM
dropped by more than DELTA, noise or not: DELTA is the caller's own tolerance.

The history (``reports/history.jsonl`` for a folder in ``reports/``, else
``OUT/history.jsonl``) keeps one line per run,
the newest :data:`HISTORY_CAP`: per effect and scene the best SSIM and its
technique; the index plots it (:func:`history_svg`).
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

from ..errors import RtcompareError
from ..fsutil import write_text

#: Lines kept in history.jsonl (the oldest are dropped).
HISTORY_CAP = 30
HISTORY_NAME = "history.jsonl"
REPORTS_FOLDER = "reports"

Key = tuple[str, str, str]


class BaselineError(RtcompareError):
    """A --baseline file that is missing or is not a report.json."""


@dataclass(frozen=True)
class BaselineCell:
    ssim: float
    ceiling_ssim: float | None
    floor_ssim: float | None


@dataclass(frozen=True)
class Baseline:
    """The scores of an earlier report.json, by (scene, effect, technique)."""

    path: str
    created: str
    profile_digest: str
    cells: dict[Key, BaselineCell]


def _num(x: Any) -> float | None:
    if x is None:
        return None
    if x == "inf":
        return math.inf
    if x == "-inf":
        return -math.inf
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def load_baseline(path: str | Path) -> Baseline:
    """Read a report.json written by ``rtcompare report``.

    Raises
    ------
    BaselineError
        No such file, not JSON, or not an rtcompare report (one line naming the file).
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BaselineError(f"--baseline {p}: no such file") from None
    except IsADirectoryError:
        raise BaselineError(f"--baseline {p}: is a folder (give its report.json)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BaselineError(f"--baseline {p}: not a readable report.json ({type(exc).__name__})") from None
    if not isinstance(doc, dict) or not str(doc.get("format", "")).startswith("rtcompare-report/") or not isinstance(doc.get("scores"), list):
        raise BaselineError(f"--baseline {p}: not an rtcompare report.json (no 'format': 'rtcompare-report/...' with 'scores')")
    cells: dict[Key, BaselineCell] = {}
    for s in doc["scores"]:
        try:
            key = (str(s["scene"]), str(s["effect"]), str(s["technique"]))
        except (KeyError, TypeError):
            raise BaselineError(f"--baseline {p}: a score without scene/effect/technique") from None
        ssim = _num(s.get("ssim"))
        if ssim is None:
            continue
        cells[key] = BaselineCell(ssim, _num(s.get("ceiling_ssim")), _num(s.get("floor_ssim")))
    profile = doc.get("profile") if isinstance(doc.get("profile"), dict) else {}
    return Baseline(str(p), str(doc.get("created", "")), str(profile.get("digest", "")), cells)


def _in_reports_folder(out: Path) -> bool:
    """``out`` sits in a folder named ``reports`` (``reports/latest``, ``reports/2026-12-15``): its siblings are reports too."""
    return out.resolve().parent.name == REPORTS_FOLDER


def default_history(out: Path) -> Path:
    """``reports/history.jsonl`` for a report folder inside ``reports/``, else ``DIR/history.jsonl``.

    A report written to, say, ``/tmp/x`` must not drop a history file into ``/tmp``.
    """
    return out.parent / HISTORY_NAME if _in_reports_folder(out) else out / HISTORY_NAME


def default_baseline(out: Path) -> Path | None:
    """The report ``out`` is about to replace, else (inside ``reports/``) the newest other ``*/report.json`` beside it."""
    own = out / "report.json"
    if own.is_file():
        return own
    if not _in_reports_folder(out):
        return None
    try:
        others = [p for p in out.parent.glob("*/report.json") if p.parent.resolve() != out.resolve() and p.is_file()]
    except OSError:
        return None
    return max(others, key=lambda p: p.stat().st_mtime, default=None)


def noise_band(ceiling: float | None, floor: float | None) -> float:
    """``1 − ceiling`` (else ``1 − floor``, else 0): SSIM differences under it are reference noise."""
    for x in (ceiling, floor):
        if x is not None and math.isfinite(x):
            return max(0.0, 1.0 - x)
    return 0.0


@dataclass(frozen=True)
class Delta:
    """One cell's SSIM now against the baseline."""

    scene: str
    effect: str
    technique: str
    old: float
    new: float
    noise: float

    @property
    def d(self) -> float:
        return self.new - self.old

    @property
    def verdict(self) -> str:
        """``same`` (Δ = 0), ``noise`` (|Δ| < band), ``up`` or ``down``."""
        if self.d == 0:
            return "same"
        if abs(self.d) < self.noise:
            return "noise"
        return "up" if self.d > 0 else "down"

    @property
    def key(self) -> str:
        return f"{self.scene}/{self.effect}/{self.technique}"

    def to_dict(self) -> dict[str, Any]:
        return {"scene": self.scene, "effect": self.effect, "technique": self.technique, "ssim": self.new,
                "baseline_ssim": self.old, "d_ssim": self.d, "noise": self.noise, "verdict": self.verdict}


@dataclass
class ChangeSet:
    """This run against a baseline."""

    baseline: Baseline
    deltas: dict[Key, Delta] = field(default_factory=dict)
    added: list[Key] = field(default_factory=list)  # scored now, not in the baseline
    removed: list[Key] = field(default_factory=list)  # in the baseline, not scored now

    def delta(self, scene: str, effect: str, technique: str) -> Delta | None:
        return self.deltas.get((scene, effect, technique))

    @property
    def changes(self) -> list[Delta]:
        """Cells that moved by more than noise, worst drop first."""
        return sorted((d for d in self.deltas.values() if d.verdict in ("up", "down")), key=lambda d: d.d)

    @property
    def n_noise(self) -> int:
        return sum(d.verdict == "noise" for d in self.deltas.values())

    def regressions(self, delta: float) -> list[Delta]:
        """Cells whose SSIM dropped by more than ``delta``, worst first."""
        return [d for d in sorted(self.deltas.values(), key=lambda d: d.d) if d.old - d.new > delta]

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.baseline.path, "created": self.baseline.created, "profile_digest": self.baseline.profile_digest,
            "changes": [d.to_dict() for d in self.changes], "within_noise": self.n_noise,
            "added": ["/".join(k) for k in self.added], "removed": ["/".join(k) for k in self.removed],
        }


def compare_to_baseline(scores: Iterable[Any], baseline: Baseline) -> ChangeSet:
    """Δ SSIM of every score (``rtcompare.scoring.Score``-like) that the baseline has too."""
    cs = ChangeSet(baseline)
    seen = set()
    for s in scores:
        key = (s.scene, s.effect, s.technique)
        seen.add(key)
        old = baseline.cells.get(key)
        if old is None:
            cs.added.append(key)
            continue
        band = max(noise_band(s.ceiling_ssim, s.floor_ssim), noise_band(old.ceiling_ssim, old.floor_ssim))
        cs.deltas[key] = Delta(*key, old=old.ssim, new=float(s.ssim), noise=band)
    cs.removed = [k for k in baseline.cells if k not in seen]
    return cs


def parse_delta(text: str) -> float:
    """``--fail-on-regression`` value: a finite SSIM difference ≥ 0 (argparse ``type=``)."""
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number (an SSIM drop such as 0.01)") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number >= 0 (an SSIM drop such as 0.01)")
    return v


# --- history ------------------------------------------------------------------------------------


def history_entry(data: Any) -> dict[str, Any]:
    """One history line for a :class:`ReportData`: per effect and scene, the best SSIM and its technique."""
    best: dict[str, dict[str, list[Any]]] = {}
    for s in data.scores:
        cur = best.setdefault(s.effect, {}).get(s.scene)
        if cur is None or s.ssim > cur[1]:
            best[s.effect][s.scene] = [s.technique, float(s.ssim)]
    return {"created": data.created, "profile": data.profile.digest(), "best": best}


def read_history(path: Path) -> list[dict[str, Any]]:
    """The lines of history.jsonl that parse (a torn or hand-edited line is skipped, not fatal)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (FileNotFoundError, IsADirectoryError, UnicodeDecodeError):
        return []
    out = []
    for line in text.splitlines():
        try:
            d = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(d, dict) and isinstance(d.get("best"), dict):
            out.append(d)
    return out


def with_entry(path: Path, entry: dict[str, Any], cap: int = HISTORY_CAP) -> list[dict[str, Any]]:
    """The history at ``path`` with ``entry`` appended, the newest ``cap`` kept (nothing written)."""
    return (read_history(path) + [entry])[-cap:]


def write_history(path: Path, runs: Sequence[dict[str, Any]]) -> None:
    """Write the history lines atomically (a reader never sees half a file)."""
    write_text(path, "".join(json.dumps(r, allow_nan=False, separators=(",", ":")) + "\n" for r in runs))


def append_history(path: Path, entry: dict[str, Any], cap: int = HISTORY_CAP) -> list[dict[str, Any]]:
    """Append ``entry``, keep the newest ``cap`` lines, write atomically; returns the kept entries."""
    runs = with_entry(path, entry, cap)
    write_history(path, runs)
    return runs


_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def history_svg(effect: str, runs: Sequence[dict[str, Any]], width: int = 520, height: int = 170) -> str:
    """Inline SVG: ``effect``'s best SSIM per scene over ``runs`` (oldest left); "" with under two runs."""
    runs = [r for r in runs if effect in r.get("best", {})]
    if len(runs) < 2:
        return ""
    scenes = list(dict.fromkeys(sc for r in runs for sc in r["best"][effect]))
    vals = [v[1] for r in runs for v in r["best"][effect].values() if isinstance(v, list) and len(v) == 2 and _num(v[1]) is not None]
    if not vals:
        return ""
    lo, hi = min(vals), max(vals)
    pad = max((hi - lo) * 0.1, 1e-3)
    lo, hi = lo - pad, (min(1.0, hi + pad) if hi < 1.0 else hi + pad)  # SSIM tops out at 1: no axis above it
    left, right, top, bottom = 48, 130, 10, 22
    pw, ph = width - left - right, height - top - bottom

    def x(i: int) -> float:
        return left + pw * i / (len(runs) - 1)

    def y(v: float) -> float:
        return top + ph * (1 - (v - lo) / (hi - lo))

    e = html.escape
    parts = [f'<svg class="history" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img" '
             f'aria-label="{e(effect)}: best SSIM per scene over the last {len(runs)} runs">',
             f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="#f7f8fb" stroke="#d9dde5"/>']
    for v in (lo, (lo + hi) / 2, hi):
        parts.append(f'<text x="{left - 4}" y="{y(v) + 4:.1f}" text-anchor="end" font-size="10" fill="#5b6475">{v:.3f}</text>')
    parts.append(f'<text x="{left}" y="{height - 6}" font-size="10" fill="#5b6475">{e(runs[0].get("created", ""))}</text>')
    parts.append(f'<text x="{left + pw}" y="{height - 6}" text-anchor="end" font-size="10" fill="#5b6475">{e(runs[-1].get("created", ""))}</text>')
    for i, sc in enumerate(scenes):
        color = _PALETTE[i % len(_PALETTE)]
        pts = []
        for j, r in enumerate(runs):
            v = r["best"][effect].get(sc)
            val = _num(v[1]) if isinstance(v, list) and len(v) == 2 else None
            if val is not None:
                pts.append((x(j), y(val), str(v[0]), val, r.get("created", "")))
        if not pts:
            continue
        path = " ".join(f"{px:.1f},{py:.1f}" for px, py, *_ in pts)
        parts.append(f'<polyline fill="none" stroke="{color}" stroke-width="1.6" points="{path}"/>')
        for px, py, tech, val, when in pts:
            parts.append(f'<circle cx="{px:.1f}" cy="{py:.1f}" r="2.4" fill="{color}"><title>{e(sc)} · {e(when)}: {e(tech)} {val:.4f}</title></circle>')
        parts.append(f'<text x="{left + pw + 6}" y="{top + 12 + 13 * i}" font-size="11" fill="{color}">{e(sc[:18])}</text>')
    parts.append("</svg>")
    return "".join(parts)
