"""The report's "tuned vs defaults" section (``rtcompare report --compare-profile P``).

Every (scene, effect, technique) the report scored with its profile is scored
again with the compare profile (typically a ``rtcompare tune`` result) against
the same references; the section lists both scores and their difference, and
counts where the compare profile wins and loses. A pair whose settings are the
same under both profiles (the profile does not touch what it renders) reuses
the report's score instead of rendering again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from ..effects import EFFECTS, Effect
from ..scoring import SceneScorer, Score, Skipped, select
from ..settings import RenderSettings
from .pipeline import ReportData, SceneSpec

#: |ΔSSIM| at or under this counts as a tie (the scores' own run-to-run noise is 0: GL renders are bit-identical).
TIE_SSIM = 1e-5


@dataclass(frozen=True)
class CompareRow:
    """One pair scored with both profiles."""

    scene: str
    effect: str
    technique: str
    base: Score
    other: Score
    rendered: bool  # False: same settings under both profiles, the report's score reused

    @property
    def d_ssim(self) -> float:
        return self.other.ssim - self.base.ssim

    @property
    def d_psnr(self) -> float:
        if self.other.identical or self.base.identical:
            return 0.0 if self.other.identical == self.base.identical else float("inf") if self.other.identical else float("-inf")
        return self.other.psnr - self.base.psnr

    @property
    def verdict(self) -> str:
        """``better`` / ``worse`` / ``same`` by SSIM."""
        if abs(self.d_ssim) <= TIE_SSIM:
            return "same"
        return "better" if self.d_ssim > 0 else "worse"

    def to_dict(self) -> dict[str, Any]:
        from ..scoring import _json_float

        return {
            "scene": self.scene, "effect": self.effect, "technique": self.technique,
            "ssim": _json_float(self.base.ssim), "psnr": _json_float(self.base.psnr),
            "compare_ssim": _json_float(self.other.ssim), "compare_psnr": _json_float(self.other.psnr),
            "d_ssim": _json_float(self.d_ssim), "d_psnr": _json_float(self.d_psnr),
            "verdict": self.verdict, "rendered": self.rendered,
        }


@dataclass
class ProfileComparison:
    """The report's profile against the compare profile, pair by pair."""

    source: str
    profile: RenderSettings
    rows: list[CompareRow] = field(default_factory=list)
    skipped: list[Skipped] = field(default_factory=list)

    def count(self, verdict: str) -> int:
        return sum(r.verdict == verdict for r in self.rows)

    def by_effect(self) -> list[tuple[str, list[CompareRow]]]:
        out: dict[str, list[CompareRow]] = {}
        for r in self.rows:
            out.setdefault(r.effect, []).append(r)
        return list(out.items())

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source, "digest": self.profile.digest(), "settings": self.profile.to_dict(),
            "better": self.count("better"), "worse": self.count("worse"), "same": self.count("same"),
            "rows": [r.to_dict() for r in self.rows], "skipped": [s.to_dict() for s in self.skipped],
        }


def compare_profiles(
    data: ReportData,
    specs: Sequence[SceneSpec],
    other: RenderSettings,
    source: str,
    *,
    store: Any,
    load_scene: Callable[[Any], Any],
    renderer_factory: Callable[[Any], Any],
    effects: Sequence[Effect] = EFFECTS,
) -> ProfileComparison:
    """Score every pair ``data`` scored again with ``other``.

    Parameters
    ----------
    data : ReportData
        The report (scored with ``data.profile``); ``data.scenes`` are in the order of ``specs``.
    specs : sequence of SceneSpec
    other : RenderSettings
        The compare profile.
    source : str
        Its file, for the page.
    """
    comp = ProfileComparison(source=source, profile=other)
    base = {(s.scene, s.effect, s.technique): s for s in data.scores}
    pairs = select(effects=effects)
    for spec, rep in zip(specs, data.scenes):
        if rep.skipped:
            continue
        scored = [(e, t) for e, t in pairs if (rep.name, e.name, t.name) in base]
        differ = [(e, t) for e, t in scored if t.apply(data.profile).digest() != t.apply(other).digest()]
        new: dict[tuple[str, str], Score] = {}
        if differ:
            scene = load_scene(spec.name_or_path)
            scorer = SceneScorer(scene, None, store)
            with renderer_factory(scene) as r:
                scorer.renderer = r
                got, skipped = scorer.score_available(differ, other)
            new = {(s.effect, s.technique): s for s in got}
            comp.skipped.extend(skipped)
        for e, t in scored:
            b = base[(rep.name, e.name, t.name)]
            if (e, t) in differ:
                o = new.get((e.name, t.name))
                if o is None:
                    continue
                comp.rows.append(CompareRow(rep.name, e.name, t.name, b, o, True))
            else:
                comp.rows.append(CompareRow(rep.name, e.name, t.name, b, b, False))
    return comp


def markdown(comp: ProfileComparison, base_source: str) -> list[str]:
    """The section of ``summary.md``."""
    lines = [f"## Tuned vs defaults: {comp.source} against {base_source}", "",
             f"{comp.count('better')} better, {comp.count('worse')} worse, {comp.count('same')} the same (by SSIM).", "",
             "| scene | effect | technique | SSIM | SSIM (compare) | ΔSSIM | PSNR | PSNR (compare) | ΔPSNR |", "|---" * 9 + "|"]
    for r in comp.rows:
        lines.append(f"| {r.scene} | {r.effect} | {r.technique} | {r.base.ssim:.4f} | {r.other.ssim:.4f} | {r.d_ssim:+.4f} | "
                     f"{r.base.psnr:.2f} | {r.other.psnr:.2f} | {r.d_psnr:+.2f} |")
    lines.append("")
    return lines
