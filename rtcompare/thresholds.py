"""Regression thresholds: ``references/thresholds.toml``.

One entry per (scene, effect, technique) that the report scores: the minimum
SSIM and the minimum PSNR a render must reach, and where those numbers came
from (the score they were derived from, the margin subtracted, the date and the
commit), so that a reader of the file can tell why every number is what it is.
An entry of a display-space effect (shading, direct, full) may also carry
``max_flip``, the largest mean LDR-ꟻLIP a render may have (lower is better);
entries without it are not held to ꟻLIP. ``thresholds update`` does not derive
``max_flip``: it keeps an entry's ``max_flip`` as it was.

The file is written by ``rtcompare thresholds update`` only. Raising a
threshold is routine; lowering one is a deliberate act (``--allow-lower``) and
is listed as such, so a regression cannot be waved through by re-deriving the
thresholds from worse scores.

The maths here is pure (no GL, no Mitsuba): :func:`derive`, :func:`check` and
:func:`plan_update` take plain score records, so they are tested without
rendering anything.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import subprocess
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from .errors import RtcompareError
from .fsutil import write_text

#: Where the project's thresholds live, relative to the repository root.
DEFAULT_PATH = Path(__file__).resolve().parents[1] / "references" / "thresholds.toml"

#: Default margins: a threshold is the score it was derived from minus these.
#: SSIM 0.005 and PSNR 0.5 dB are several times the run-to-run spread of a
#: deterministic llvmpipe render (zero) and well below the gap between two
#: techniques, so a real regression of a technique trips them.
MARGIN_SSIM = 0.005
MARGIN_PSNR = 0.5

Key = tuple[str, str, str]  # (scene, effect, technique)


class ThresholdsError(RtcompareError):
    """The thresholds file is malformed or an update is refused."""


@dataclass(frozen=True)
class Threshold:
    """Minimum scores for one (scene, effect, technique).

    Attributes
    ----------
    min_ssim : float
        Masked SSIM (Wang et al.) a render must reach, in [-1, 1].
    min_psnr : float
        Masked PSNR in dB a render must reach (``inf`` only if derived from
        identical images).
    derived_ssim, derived_psnr : float
        The scores the minimums were derived from.
    margin_ssim, margin_psnr : float
        What was subtracted from the derived scores.
    date : str
        ISO date of the update that wrote this entry.
    commit : str
        Short git commit the scores were measured on (``+dirty`` when the tree
        had uncommitted changes), or ``unknown``.
    max_flip : float or None
        Largest mean LDR-ꟻLIP (in [0, 1], lower is better) a render may have;
        None (absent from the file): not checked. Only for display-space effects.
    """

    min_ssim: float
    min_psnr: float
    derived_ssim: float
    derived_psnr: float
    margin_ssim: float = MARGIN_SSIM
    margin_psnr: float = MARGIN_PSNR
    date: str = ""
    commit: str = ""
    max_flip: float | None = None


@dataclass(frozen=True)
class Measured:
    """One measured score, the input of :func:`check` and :func:`plan_update`.

    ``flip`` is the mean LDR-ꟻLIP (None for linear-space effects).
    """

    scene: str
    effect: str
    technique: str
    ssim: float
    psnr: float
    flip: float | None = None

    @property
    def key(self) -> Key:
        return (self.scene, self.effect, self.technique)


@dataclass(frozen=True)
class Shortfall:
    """A score on the wrong side of its threshold; ``by`` (> 0) is how far.

    For ``ssim`` and ``psnr`` (minimums) ``by`` is threshold − score; for
    ``flip`` (a maximum) it is score − threshold. A missing ꟻLIP is NaN.
    """

    key: Key
    metric: str  # "ssim" | "psnr" | "flip"
    score: float
    threshold: float

    @property
    def by(self) -> float:
        if self.metric == "flip":
            return self.score - self.threshold
        return self.threshold - self.score


@dataclass(frozen=True)
class Move:
    """A threshold that an update changes (``old`` None: a new entry)."""

    key: Key
    metric: str
    old: float | None
    new: float

    @property
    def lowered(self) -> bool:
        return self.old is not None and self.new < self.old

    def describe(self) -> str:
        name = "/".join(self.key)
        if self.old is None:
            return f"{name} {self.metric}: new {self.new:.4f}"
        arrow = "lowered" if self.lowered else "raised"
        return f"{name} {self.metric}: {self.old:.4f} -> {self.new:.4f} ({arrow} by {abs(self.new - self.old):.4f})"


@dataclass(frozen=True)
class UpdatePlan:
    """What an update would write: the new table and every move."""

    thresholds: dict[Key, Threshold]
    moves: tuple[Move, ...] = field(default_factory=tuple)

    @property
    def lowered(self) -> tuple[Move, ...]:
        return tuple(m for m in self.moves if m.lowered)


#: The precision thresholds are stored at (``derive`` rounds to it): one unit of the
#: last stored digit, the smallest change an update treats as a move.
_SSIM_DIGITS, _PSNR_DIGITS = 6, 4
ROUNDING = {"ssim": 10.0 ** -_SSIM_DIGITS, "psnr": 10.0 ** -_PSNR_DIGITS}


def derive(m: Measured, *, margin_ssim: float = MARGIN_SSIM, margin_psnr: float = MARGIN_PSNR,
           date: str = "", commit: str = "") -> Threshold:
    """The threshold a measured score implies: score − margin (PSNR inf stays inf)."""
    if not (margin_ssim >= 0 and margin_psnr >= 0 and math.isfinite(margin_ssim) and math.isfinite(margin_psnr)):
        raise ThresholdsError(f"margins must be finite and >= 0 (got ssim {margin_ssim}, psnr {margin_psnr})")
    return Threshold(
        min_ssim=round(m.ssim - margin_ssim, _SSIM_DIGITS),
        min_psnr=m.psnr if math.isinf(m.psnr) else round(m.psnr - margin_psnr, _PSNR_DIGITS),
        derived_ssim=round(m.ssim, _SSIM_DIGITS),
        derived_psnr=m.psnr if math.isinf(m.psnr) else round(m.psnr, _PSNR_DIGITS),
        margin_ssim=margin_ssim,
        margin_psnr=margin_psnr,
        date=date,
        commit=commit,
    )


def check(thresholds: Mapping[Key, Threshold], scores: Iterable[Measured]) -> list[Shortfall]:
    """Every score that falls short of its threshold (scores without one are ignored)."""
    out: list[Shortfall] = []
    for m in scores:
        t = thresholds.get(m.key)
        if t is None:
            continue
        if not m.ssim >= t.min_ssim:  # written so that NaN counts as short
            out.append(Shortfall(m.key, "ssim", m.ssim, t.min_ssim))
        if not m.psnr >= t.min_psnr:
            out.append(Shortfall(m.key, "psnr", m.psnr, t.min_psnr))
        if t.max_flip is not None:
            flip = math.nan if m.flip is None else m.flip
            if not flip <= t.max_flip:
                out.append(Shortfall(m.key, "flip", flip, t.max_flip))
    return out


def plan_update(current: Mapping[Key, Threshold], scores: Iterable[Measured], *,
                margin_ssim: float = MARGIN_SSIM, margin_psnr: float = MARGIN_PSNR,
                date: str = "", commit: str = "", raise_only: bool = False) -> UpdatePlan:
    """The thresholds after re-deriving the given scores; entries not scored are kept.

    An entry's ``max_flip`` is carried over unchanged (it is not derived).
    ``raise_only``: a metric whose re-derived threshold is lower keeps its old value (and
    is not a move), so an update can ratchet up what improved without loosening the rest.
    """
    table = dict(current)
    moves: list[Move] = []
    for m in scores:
        new = derive(m, margin_ssim=margin_ssim, margin_psnr=margin_psnr, date=date, commit=commit)
        old = current.get(m.key)
        if old is not None and old.max_flip is not None:
            new = dataclasses.replace(new, max_flip=old.max_flip)
        for metric in ("ssim", "psnr"):
            o = None if old is None else getattr(old, f"min_{metric}")
            n = getattr(new, f"min_{metric}")
            if o is not None and (abs(n - o) < 1.5 * ROUNDING[metric] or (raise_only and n < o)):  # 1.5: a step in float arithmetic
                # one step of the stored rounding is not a move: a score re-measured
                # as 0.9517915 against 0.9517916 must neither "lower" nor churn the entry
                new = dataclasses.replace(new, **{f"min_{metric}": o, f"derived_{metric}": getattr(old, f"derived_{metric}")})
            elif o is None or n != o:
                moves.append(Move(m.key, metric, o, n))
        if old is not None and old.min_ssim == new.min_ssim and old.min_psnr == new.min_psnr:
            continue  # unchanged: keep its provenance as it was
        table[m.key] = new
    return UpdatePlan(table, tuple(moves))


def match(key: Key, pattern: str) -> bool:
    """Whether ``key`` matches ``SCENE/EFFECT/TECHNIQUE``, each part a name or ``*``."""
    parts = pattern.split("/")
    if len(parts) > 3 or not all(parts):
        raise ThresholdsError(f"--only {pattern!r}: expected SCENE[/EFFECT[/TECHNIQUE]] (parts may be *)")
    return all(p == "*" or p == k for p, k in zip(parts, key))


# --------------------------------------------------------------------- where they hold

#: The GL renderer the committed thresholds were derived on (a substring of GL_RENDERER).
DERIVED_ON = "llvmpipe"
#: Environment variable that holds any GL renderer to the thresholds.
ANY_GL_ENV = "RTCOMPARE_ANY_GL"


def renderer_skip_reason(renderer: str, environ: Mapping[str, str] | None = None) -> str | None:
    """Why the threshold tests should not judge this GL renderer, or None when they should.

    The thresholds were derived from renders on Mesa llvmpipe, the software
    rasterizer; a GPU rasterizes, filters and rounds differently (coverage rules,
    texture filtering, float precision), so its scores may sit a little above or
    below them without anything being wrong. ``$RTCOMPARE_ANY_GL=1`` judges any
    renderer anyway.

    Parameters
    ----------
    renderer : str
        The context's GL_RENDERER, e.g. ``"llvmpipe (LLVM 15.0.6, 256 bits)"``.
    environ : mapping, optional
        Defaults to ``os.environ``.
    """
    environ = os.environ if environ is None else environ
    if environ.get(ANY_GL_ENV, "").strip() not in ("", "0"):
        return None
    if DERIVED_ON in renderer.lower():
        return None
    return (f"GL renderer {renderer!r} is not Mesa {DERIVED_ON}: the thresholds were derived on the software "
            f"rasterizer and do not transfer to other rasterizers; set {ANY_GL_ENV}=1 to apply them anyway")


# --------------------------------------------------------------------- file I/O


def load(path: str | os.PathLike = DEFAULT_PATH) -> dict[Key, Threshold]:
    """Read a thresholds file; a missing file is an empty table."""
    path = Path(path)
    if not path.exists():
        return {}
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ThresholdsError(f"{path}: not valid TOML ({exc})") from None
    known = set(Threshold.__dataclass_fields__)
    required = {"min_ssim", "min_psnr", "derived_ssim", "derived_psnr"}
    table: dict[Key, Threshold] = {}
    for scene, effects in data.items():
        for effect, techniques in _table(effects, path, scene).items():
            for technique, entry in _table(techniques, path, f"{scene}.{effect}").items():
                name = f"{scene}.{effect}.{technique}"
                entry = _table(entry, path, name)
                unknown = set(entry) - known
                if unknown:
                    raise ThresholdsError(f"{path}: [{name}] has unknown key(s) {', '.join(sorted(unknown))}")
                missing = required - set(entry)
                if missing:
                    raise ThresholdsError(f"{path}: [{name}] lacks {', '.join(sorted(missing))}")
                try:
                    t = Threshold(**{k: (str(v) if k in ("date", "commit") else float(v)) for k, v in entry.items()})
                except (TypeError, ValueError):
                    raise ThresholdsError(f"{path}: [{name}] has a non-numeric value") from None
                if t.max_flip is not None and not 0.0 <= t.max_flip <= 1.0:  # NaN fails too
                    raise ThresholdsError(f"{path}: [{name}] max_flip must be in [0, 1] (mean LDR-FLIP), got {t.max_flip!r}")
                if t.max_flip is not None and effect in _LINEAR_EFFECTS:
                    raise ThresholdsError(f"{path}: [{name}] has max_flip, but effect {effect!r} is scored in linear space (no FLIP)")
                table[(scene, effect, technique)] = t
    return table


def _linear_effects() -> frozenset[str]:
    from .effects import EFFECTS, SPACE_DISPLAY

    return frozenset(e.name for e in EFFECTS if e.space != SPACE_DISPLAY)


_LINEAR_EFFECTS = _linear_effects()


def _table(value, path: Path, name: str) -> dict:
    if not isinstance(value, dict):
        raise ThresholdsError(f"{path}: {name} must be a table of tables, got {type(value).__name__}")
    return value


def _num(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(float(x))


def dumps(thresholds: Mapping[Key, Threshold]) -> str:
    """Serialise to TOML, sorted, with a header that says how the file is made."""
    lines = [
        "# Regression thresholds: minimum masked SSIM and PSNR per scene, effect and technique.",
        "# Written by `rtcompare thresholds update` (never by hand): min = derived score - margin.",
        "# Lowering a threshold needs `--allow-lower`; see README, \"Regression thresholds\".",
        "",
    ]
    for key in sorted(thresholds):
        t = thresholds[key]
        lines.append(f"[{'.'.join(_toml_key(k) for k in key)}]")
        lines.append(f"min_ssim = {_num(t.min_ssim)}")
        lines.append(f"min_psnr = {_num(t.min_psnr)}")
        lines.append(f"derived_ssim = {_num(t.derived_ssim)}")
        lines.append(f"derived_psnr = {_num(t.derived_psnr)}")
        lines.append(f"margin_ssim = {_num(t.margin_ssim)}")
        lines.append(f"margin_psnr = {_num(t.margin_psnr)}")
        lines.append(f'date = "{t.date}"')
        lines.append(f'commit = "{t.commit}"')
        if t.max_flip is not None:
            lines.append(f"max_flip = {_num(t.max_flip)}")
        lines.append("")
    return "\n".join(lines)


def _toml_key(k: str) -> str:
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return '"' + k.replace("\\", "\\\\").replace('"', '\\"') + '"'


def save(thresholds: Mapping[Key, Threshold], path: str | os.PathLike = DEFAULT_PATH) -> None:
    """Atomically write the thresholds file."""
    write_text(path, dumps(thresholds))


def provenance(repo: Path | None = None) -> tuple[str, str]:
    """Today's ISO date and the short commit of ``repo`` (``+dirty`` if modified)."""
    repo = repo or DEFAULT_PATH.parents[1]
    date = _dt.date.today().isoformat()
    try:
        commit = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        if dirty:
            commit += "+dirty"
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    return date, commit


__all__ = [
    "DEFAULT_PATH", "MARGIN_SSIM", "MARGIN_PSNR", "Threshold", "Measured", "Shortfall", "Move",
    "UpdatePlan", "ThresholdsError", "derive", "check", "plan_update", "match", "load", "dumps",
    "save", "provenance",
]
