"""What every figure shares: the budget table, medians, PASS/MISS rows and their printing.

A figure is a function ``run(opts, rec)`` that measures something and hands
:class:`Recorder` one :class:`Row` per number (``rec.add(...)``); the recorder prints
the row at once and keeps it for the JSON. A row with a ``budget`` key is judged
against :data:`BUDGETS_FILE` (PASS/MISS); one without is printed as "no budget".
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

REPO = Path(__file__).resolve().parents[1]
BUDGETS_FILE = Path(__file__).resolve().parent / "budgets.toml"
RESULTS_DIR = Path(__file__).resolve().parent / "results"


@dataclass(frozen=True)
class Budget:
    """One entry of :data:`BUDGETS_FILE`.

    Attributes
    ----------
    key : str
    what : str
    value : float
        In ``unit``.
    unit : str
    kind : {"at_most", "at_least"}
    source : str
        Where the number is stated (DESIGN.md, an issue).
    extra : dict
        Further fields of the entry (e.g. ``floor_db``).
    """

    key: str
    what: str
    value: float
    unit: str
    kind: str
    source: str
    extra: dict = field(default_factory=dict)

    def met(self, measured: float) -> bool:
        """Whether ``measured`` (in :attr:`unit`) meets the budget; NaN never does."""
        if not math.isfinite(measured):
            return False
        return measured <= self.value if self.kind == "at_most" else measured >= self.value


def load_budgets(path: Path = BUDGETS_FILE) -> dict[str, Budget]:
    """Parse the budget table; raises ``ValueError`` naming the file and entry when one is malformed."""
    with open(path, "rb") as f:
        raw = tomllib.load(f)
    out = {}
    for key, entry in raw.items():
        try:
            value = float(entry["value"])
            kind = entry["kind"]
            if kind not in ("at_most", "at_least"):
                raise ValueError(f"kind {kind!r} is neither 'at_most' nor 'at_least'")
            known = {"what", "value", "unit", "kind", "source"}
            out[key] = Budget(key, entry["what"], value, entry["unit"], kind, entry["source"], {k: v for k, v in entry.items() if k not in known})
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: [{key}]: {exc}") from None
    return out


def median(values: Sequence[float]) -> float:
    """Median, NaN for no values."""
    return float(statistics.median(values)) if values else float("nan")


def interleaved(jobs: dict[str, Callable[[], float]], repeats: int) -> dict[str, list[float]]:
    """Run every job once per round, ``repeats`` rounds; each job returns its own measurement.

    Interleaving is what makes the medians comparable on a busy machine: a burst of
    load from elsewhere slows every job of that round alike, instead of all the
    samples of one job.
    """
    out: dict[str, list[float]] = {k: [] for k in jobs}
    for _ in range(repeats):
        for k, job in jobs.items():
            out[k].append(float(job()))
    return out


@dataclass
class Row:
    """One printed figure.

    Attributes
    ----------
    figure : str
        The figure it belongs to (``gl``, ``tune``, ...).
    name : str
        What was measured, e.g. ``box_on_plane 512² frame``.
    value : float
        The median (or the single measurement, see ``samples``), in ``unit``.
    unit : str
    budget : str or None
        Key into the budget table.
    samples : int
        How many measurements the median is of.
    ratios : dict of str -> float
        Ratios to other rows of the same run (named by what they divide by).
    info : dict
        Anything else worth keeping in the JSON (per-pass medians, spp, ...).
    """

    figure: str
    name: str
    value: float
    unit: str
    budget: str | None = None
    samples: int = 1
    ratios: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    status: str | None = None  # PASS / MISS, filled in by the recorder
    budget_value: float | None = None


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "nan"
    a = abs(v)
    if a >= 1000:
        return f"{v:,.0f}"
    if a >= 100:
        return f"{v:.1f}"
    if a >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


class Recorder:
    """Collects, judges and prints rows as they come."""

    def __init__(self, budgets: dict[str, Budget], stream=None) -> None:
        self.budgets = budgets
        self.rows: list[Row] = []
        self.errors: list[dict] = []
        self.skipped: list[dict] = []
        self.stream = stream or sys.stdout

    def say(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def add(self, row: Row) -> Row:
        if row.budget is not None:
            b = self.budgets[row.budget]
            if b.unit != row.unit:
                raise ValueError(f"row {row.name!r} is in {row.unit}, its budget {b.key} in {b.unit}")
            row.status = "PASS" if b.met(row.value) else "MISS"
            row.budget_value = b.value
            row.ratios = {"budget": row.value / b.value if b.value else float("nan"), **row.ratios}
        self.rows.append(row)
        self.say(self.line(row))
        return row

    def line(self, row: Row) -> str:
        value = f"{_fmt(row.value)} {row.unit}"
        n = f"(median of {row.samples})" if row.samples > 1 else ""
        if row.budget is not None:
            b = self.budgets[row.budget]
            sign = "<=" if b.kind == "at_most" else ">="
            judged = f"budget {sign} {_fmt(b.value)} {b.unit}  {row.status}"
        else:
            judged = "no budget"
        ratios = "  ".join(f"{_fmt(v)}x {k}" for k, v in row.ratios.items())
        return f"  {row.name:<44} {value:>14} {n:<16} {judged:<24} {ratios}".rstrip()

    def error(self, figure: str, exc: BaseException) -> None:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        self.errors.append({"figure": figure, "error": f"{type(exc).__name__}: {msg}"})
        self.say(f"  {figure}: not measured: {type(exc).__name__}: {msg}")

    def skip(self, figure: str, what: str, reason: str) -> None:
        """Something a figure leaves out on purpose (e.g. McUsd without ../shared): said, not an error."""
        self.skipped.append({"figure": figure, "what": what, "reason": reason})
        self.say(f"  {figure}: skipped {what}: {reason}")

    def summary(self) -> list[str]:
        """One line per budgeted row: status, name, value against budget."""
        out = []
        for r in self.rows:
            if r.budget is None:
                continue
            b = self.budgets[r.budget]
            sign = "<=" if b.kind == "at_most" else ">="
            out.append(f"  {r.status:<4}  {r.name:<44} {_fmt(r.value):>10} {r.unit:<3} (budget {sign} {_fmt(b.value)} {b.unit}; {b.source})")
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "rows": [asdict(r) for r in self.rows],
            "errors": self.errors,
            "skipped": self.skipped,
            "budgets": {k: asdict(b) for k, b in self.budgets.items()},
        }


def missing_shared_scene(name: str) -> str | None:
    """Why ``name`` cannot be measured here when it is McUsd and ../shared/scenes lacks it, else None.

    McUsd is in the default scene lists; a checkout without ../shared measures the rest.
    """
    if name != "McUsd":
        return None
    from rtcompare.scene.builtin import shared_scene_paths

    return None if name in shared_scene_paths() else "not in ../shared/scenes (RTCOMPARE_SHARED_SCENES)"


def machine_info() -> dict[str, Any]:
    """CPU count, load average, Python and platform: what a reader needs to weigh the numbers."""
    import platform

    return {
        "cpu_count": os.cpu_count(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        "platform": platform.platform(),
        "machine": platform.machine(),
    }


def json_safe(x: Any) -> Any:
    """``x`` with NaN/inf floats as None (strict JSON has neither), recursively."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    return x
