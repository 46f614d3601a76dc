"""Write the report folder: index.html, one page per scene, report.json, summary.md.

The HTML comes from Jinja2 templates shipped in ``rtcompare/report/templates``
with autoescaping on for every template, so scene names, prim paths and
warnings from a USD file cannot inject markup. Everything is linked relatively
and nothing is loaded from the network: the folder opens offline and can be
moved or zipped as a whole.
"""

from __future__ import annotations

import json
import math
import platform
from pathlib import Path
from typing import Any

from .. import __version__
from ..fsutil import make_dirs, write_text
from . import images, plots, viewer
from .pipeline import IMG_DIR, ReportData, SceneReport

CHART_DIR = "charts"


def fmt_ssim(x: float | None) -> str:
    return "–" if x is None else f"{x:.4f}"


def fmt_flip(x: float | None) -> str:
    """Mean LDR-ꟻLIP to 4 places; "–" for effects scored in linear space (no ꟻLIP)."""
    return "–" if x is None else f"{x:.4f}"


def fmt_psnr(x: float | None) -> str:
    if x is None:
        return "–"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.2f}"


def fmt_ms(x: Any) -> str:
    try:
        return f"{float(x):.1f}"
    except (TypeError, ValueError):
        return "–"


def fmt_gl(info: Any) -> str:
    """``GL_RENDERER · GL_VERSION · GL_VENDOR`` of a ``Renderer.gl_info`` dict ("–" when no GL ran)."""
    if not info:
        return "–"
    parts = [str(info.get(k) or "") for k in ("renderer", "version", "vendor")]
    return " · ".join(p for p in parts if p) or "–"


def fmt_backends(backends: Any) -> str:
    """``Mitsuba 3.6.0 (llvm_ad_rgb)`` for each reference backend ("–" when no reference was read)."""
    out = []
    for b in backends or ():
        version, variant = b.get("mitsuba_version") or "?", b.get("variant") or "?"
        out.append(f"Mitsuba {version} ({variant})")
    return ", ".join(out) or "–"


def _env():
    from jinja2 import Environment, PackageLoader, StrictUndefined

    env = Environment(loader=PackageLoader("rtcompare.report", "templates"), autoescape=True, undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters.update(ssim=fmt_ssim, psnr=fmt_psnr, flip=fmt_flip, ms=fmt_ms, gl=fmt_gl, backends=fmt_backends)
    return env


def write_report(data: ReportData, out: Path, compare: Any = None) -> dict[str, Path]:
    """Write every file of the report into ``out``; returns the main paths.

    ``compare`` (a :class:`.compare.ProfileComparison`) adds the "tuned vs defaults" section.
    """
    make_dirs(out, "--out")
    env = _env()
    scene_names = [s.name for s in data.scenes if not s.skipped]
    scores = data.scores

    charts = []
    for eff in data.effects:
        rel = f"{CHART_DIR}/ssim_{eff.name}.png"
        if plots.ssim_bar_chart(eff, scene_names, scores, out / rel):
            charts.append({"effect": eff, "png": rel})

    for cmap in (images.ERROR_CMAP, images.SSIM_CMAP, images.FLIP_CMAP):
        images.write_png_fast(out / IMG_DIR / f"colorbar_{cmap}.png", images.colorbar_strip(cmap))

    summary = summary_tables(data)
    glance = at_a_glance(data, out)
    from markupsafe import Markup

    from .changes import history_svg

    history = [{"effect": eff, "svg": Markup(svg)} for eff in data.effects if (svg := history_svg(eff.name, data.history))]
    viewer.write_assets(out)
    common = dict(data=data, version=__version__, error_cmap=images.ERROR_CMAP, ssim_cmap=images.SSIM_CMAP, ssim_min=images.SSIM_MIN, flip_cmap=images.FLIP_CMAP)
    index = env.get_template("index.html.j2").render(charts=charts, summary=summary, glance=glance, history=history, root="", compare=compare,
                                                      slugs={sc.name: sc.slug for sc in data.scenes}, **common)
    write_text(out / "index.html", index)
    for sc in data.scenes:
        if sc.skipped:
            continue
        page = env.get_template("scene.html.j2").render(scene=sc, timing_columns=timing_columns(sc), root="../", modes=viewer.MODES, **common)
        write_text(out / "scenes" / f"{sc.slug}.html", page)
    doc = report_json(data)
    if data.changes is not None:
        doc["baseline"] = data.changes.to_dict()
    md = summary_markdown(data)
    if compare is not None:
        from .compare import markdown

        doc["compare_profile"] = compare.to_dict()
        md += "\n".join(markdown(compare, data.profile_source)) + "\n"
    write_text(out / "report.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    write_text(out / "summary.md", md)
    prune(out, data, charts)
    return {"index": out / "index.html", "json": out / "report.json", "summary": out / "summary.md"}


def prune(out: Path, data: ReportData, charts: list[dict[str, Any]]) -> list[Path]:
    """Remove pictures and scene pages an earlier report left in ``out`` that this one does not link.

    Only files the report itself writes are candidates: ``*.png`` under ``img/``
    and ``charts/``, ``*.html`` under ``scenes/``. Returns what was removed.
    """
    keep = {out / IMG_DIR / f"colorbar_{c}.png" for c in (images.ERROR_CMAP, images.SSIM_CMAP, images.FLIP_CMAP)}
    keep |= {out / p for sc in data.scenes for p in thumbnail_paths(sc).values()}
    keep |= {out / p for p in viewer.data_paths(data)}
    keep |= {out / ch["png"] for ch in charts}
    for sc in data.scenes:
        if sc.skipped:
            continue
        keep.add(out / "scenes" / f"{sc.slug}.html")
        for sec in sc.effects:
            for r in sec.rows:
                keep |= {out / p for p in (r.gl_png, r.ref_png, r.err_png, r.ssim_png, r.flip_png) if p}
    removed = []
    for sub, pattern in ((IMG_DIR, "*.png"), (IMG_DIR, "*.js"), (CHART_DIR, "*.png"), ("scenes", "*.html")):
        for f in sorted((out / sub).rglob(pattern)):
            if f.is_file() and f not in keep:
                f.unlink()
                removed.append(f)
    for d in sorted((out / IMG_DIR).glob("*/"), reverse=True):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()
    return removed


#: Longest side of the index's thumbnails, pixels.
THUMB_PX = 160


def _glance_rows(sc: SceneReport) -> dict[str, Any]:
    """The rows the thumbnails show: the ``full`` effect's ``default`` (else its first scored) row."""
    sec = next((s for s in sc.effects if s.effect.name == "full"), None) or next((s for s in sc.effects if s.scored), None)
    if sec is None or not sec.scored:
        return {}
    row = next((r for r in sec.scored if r.technique == "default"), sec.scored[0])
    return {"gl": row.gl_png, "ref": row.ref_png, "flip": row.flip_png or row.err_png, "effect": sec.effect.name, "technique": row.technique,
            "third": "ꟻLIP map" if row.flip_png else "|error|"}


def thumbnail_paths(sc: SceneReport) -> dict[str, str]:
    """Where the index thumbnails of a scene go (``img/<scene>/thumb_{gl,ref,flip}.png``)."""
    rows = _glance_rows(sc) if not sc.skipped else {}
    return {k: f"{IMG_DIR}/{sc.slug}/thumb_{k}.png" for k in ("gl", "ref", "flip") if rows.get(k)}


def winners(sec: Any) -> tuple[list[str], bool]:
    """An effect section's winning technique(s): ``([best], False)``, ``(tied, True)`` or ``([], False)``.

    Uses the rows' ``best`` / ``tie`` marks (:func:`.pipeline.mark_ties`), so the index says
    what the tables say: within the reference's noise nobody wins alone.
    """
    best = [r.technique for r in sec.rows if r.best]
    if best:
        return best, False
    tied = [r.technique for r in sec.rows if r.tie]
    return tied, bool(tied)


def at_a_glance(data: ReportData, out: Path) -> list[dict[str, Any]]:
    """Per scored scene: thumbnails (GL full / reference / ꟻLIP map, written now) and each effect's winner."""
    from PIL import Image

    from ..fsutil import atomic_path

    cards = []
    for sc in data.scenes:
        if sc.skipped:
            continue
        rows = _glance_rows(sc)
        thumbs = thumbnail_paths(sc)
        for k, rel in thumbs.items():
            with Image.open(out / rows[k]) as im:
                im = im.convert("RGB")
                im.thumbnail((THUMB_PX, THUMB_PX), Image.Resampling.BOX)
                with atomic_path(out / rel) as tmp:
                    im.save(tmp, format="PNG", compress_level=images.PNG_COMPRESS_LEVEL)
        wins = []
        for sec in sc.effects:
            names, tie = winners(sec)
            wins.append({"effect": sec.effect.name, "names": names, "tie": tie, "scored": len(sec.scored)})
        cards.append({"scene": sc, "thumbs": thumbs, "rows": rows, "winners": wins})
    return cards


def timing_columns(sc: SceneReport) -> list[str]:
    """GL pass names in first-seen order, ``total`` last."""
    cols: list[str] = []
    for r in sc.renders:
        for k in r.timings:
            if k != "total" and k not in cols:
                cols.append(k)
    if any("total" in r.timings for r in sc.renders):
        cols.append("total")
    return cols


def summary_tables(data: ReportData) -> list[dict[str, Any]]:
    """Per effect: rows of (scene, cells per technique, best technique, floor)."""
    out = []
    for eff in data.effects:
        rows = []
        for sc in data.scenes:
            sec = next((s for s in sc.effects if s.effect.name == eff.name), None)
            if sec is None:
                continue
            cells = {r.technique: r for r in sec.rows}
            rows.append({"scene": sc, "cells": cells, "floor_ssim": sec.floor_ssim, "floor_psnr": sec.floor_psnr, "ceiling_ssim": sec.ceiling_ssim})
        if rows:
            out.append({"effect": eff, "techniques": eff.techniques, "rows": rows})
    return out


def report_json(data: ReportData) -> dict[str, Any]:
    """Every score with scene, effect, technique, settings hash, reference floor and GL timings.

    Each score has ``flip`` (mean LDR-ꟻLIP over the mask) for shading, direct and
    full, null for the linear-space effects.

    Beside them: ``gl`` (the GL vendor, renderer and version that rendered, or
    null when nothing was rendered), ``reference_backend`` (the Mitsuba variants
    and versions of the references), ``partial`` and ``skipped``: one
    ``{scene, effect, technique, reason, status, command}`` per pair not scored
    (``effect`` and ``technique`` null for a whole scene).
    """
    from ..scoring import _json_float

    return {
        "format": "rtcompare-report/1",
        "rtcompare_version": __version__,
        "created": data.created,
        "wall_s": round(data.wall_s, 3),
        "python": platform.python_version(),
        "profile": {"source": data.profile_source, "digest": data.profile.digest(), "settings": data.profile.to_dict()},
        "gl": data.gl_info,
        "reference_backend": data.reference_backend,
        "partial": bool(data.skipped),
        "skipped": [sk.to_dict() for sk in data.skipped],
        "scenes": [
            {
                "name": sc.name,
                "source": sc.source,
                "skipped": sc.skipped or None,
                "optional": sc.optional,
                "resolution": list(sc.resolution),
                "warnings": sc.warnings,
                "gl_warnings": sc.gl_warnings,
                "reference_warnings": sc.reference_warnings,
                "renders": [{"settings_digest": r.digest, "serves": r.serves, "gl_timings_ms": r.timings, "wall_ms": round(r.wall_ms, 3)} for r in sc.renders],
                "references": [
                    {"aov": ri.aov, "floor_psnr": _json_float(ri.floor_psnr), "floor_ssim": _json_float(ri.floor_ssim), "cost": ri.cost, "resolution": list(ri.shape)}
                    for ri in sc.references
                ],
                "load_s": round(sc.load_s, 3),
                "score_s": round(sc.score_s, 3),
            }
            for sc in data.scenes
        ],
        "scores": [s.to_dict() for s in data.scores],
    }


def summary_markdown(data: ReportData) -> str:
    """One Markdown table per effect: scene × technique SSIM / PSNR, best in bold (ties marked ≈), noise floor and SSIM ceiling last."""
    lines = [
        f"# rtcompare report — {data.created}", "",
        f"Profile: {data.profile_source} (settings {data.profile.digest()}), wall time {data.wall_s:.1f} s.", "",
        f"GL: {_md(fmt_gl(data.gl_info))}; references: {_md(fmt_backends(data.reference_backend))}.", "",
    ]
    cs = data.changes
    if cs is not None:
        lines += [f"## Changes since {_md(cs.baseline.created or cs.baseline.path)}", "",
                  f"Baseline `{_md(cs.baseline.path)}`: {len(cs.changes)} cell(s) moved by more than the reference noise, "
                  f"{cs.n_noise} within noise" + (f", {len(cs.added)} new, {len(cs.removed)} no longer scored" if cs.added or cs.removed else "") + ".", ""]
        lines += [f"- {'▲' if d.d > 0 else '▼'} {_md(d.key)}: SSIM {d.old:.4f} → {d.new:.4f} ({d.d:+.4f}; noise ±{d.noise:.4f})" for d in cs.changes]
        lines += [f"- new: {_md('/'.join(k))}" for k in cs.added] + [f"- gone: {_md('/'.join(k))}" for k in cs.removed]
        lines.append("")
    for table in summary_tables(data):
        eff = table["effect"]
        techs = [t.name for t in table["techniques"]]
        lines += [f"## {eff.name}", "", eff.description, "", "| scene | " + " | ".join(techs) + " | reference floor | SSIM ceiling |", "|---" * (len(techs) + 3) + "|"]
        for row in table["rows"]:
            cells = []
            for t in techs:
                r = row["cells"].get(t)
                if r is None or r.score is None:
                    cells.append("skipped" if r is not None and r.skip is not None else "–")
                    continue
                txt = f"{fmt_ssim(r.score.ssim)} / {fmt_psnr(r.score.psnr)} dB"
                if r.score.flip is not None:
                    txt += f" / ꟻLIP {fmt_flip(r.score.flip)}"
                txt = f"**{txt}**" if r.best else (f"≈ {txt}" if r.tie else txt)
                d = cs.delta(row["scene"].name, eff.name, t) if cs is not None else None
                if d is not None and d.verdict != "same":
                    txt += f" (Δ {d.d:+.4f}{'' if d.verdict != 'noise' else ', noise'})"
                cells.append(txt)
            floor = f"{fmt_ssim(row['floor_ssim'])} / {fmt_psnr(row['floor_psnr'])} dB"
            lines.append(f"| {_md(row['scene'].name)} | " + " | ".join(cells) + f" | {floor} | {fmt_ssim(row['ceiling_ssim'])} |")
        lines.append("")
    lines += [
        "SSIM / PSNR over each effect's mask (and mean LDR-ꟻLIP for the display-space effects, lower is better); **bold**: best SSIM of the row; ≈: tied for best, "
        "within the reference's noise (1 − SSIM ceiling) of each other. SSIM ceiling: the SSIM the "
        "converged image is expected to score against this reference (rtcompare.metrics.ssim_ceiling). "
        "Δ: SSIM change against the baseline report; \"noise\" when smaller than the reference's noise (1 − SSIM ceiling, else 1 − floor SSIM).",
        "",
    ]
    if data.skipped:
        lines += [f"## Skipped ({len(data.skipped)}): this report is partial", ""]
        for sk in data.skipped:
            what = "all effects" if sk.effect is None else f"{sk.effect}/{sk.technique}"
            fix = f" — rebuild: `{_md(sk.command)}`" if sk.command else ""
            lines.append(f"- {_md(sk.scene)} {_md(what)}: {_md(sk.reason)}{fix}")
        lines.append("")
    warns = [(sc.name, kind, w) for sc in data.scenes for kind, w in sc.all_warnings]
    if warns:
        lines += ["## Warnings", ""] + [f"- {_md(n)} ({k}): {_md(w)}" for n, k, w in warns] + [""]
    return "\n".join(lines)


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")
