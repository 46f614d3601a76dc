"""Drive a scene page's compare viewer in headless Chromium, as a user would, and say what went wrong.

Used by ``tests/test_browser.py`` and ``rtcompare report --check-browser``. On the
first effect with at least two techniques it:

1. presses the keys 1–4 (and 5 where there is a ꟻLIP map) and checks that both
   techniques then show that layer, and only it (computed visibility);
2. hovers and clicks the labelled buttons (hover previews, click keeps);
3. zooms with the wheel over technique A and checks that the pixel under the
   pointer did not move, that the image is magnified, and that technique B shows
   the same pixel at the same place; pans by dragging over B and checks A followed;
4. reads the pixel readout and checks it against the files: the GL and reference
   values equal the PNG's 8-bit values at that pixel, and the local SSIM maps, through
   the SSIM colour map, onto the SSIM heatmap's colour there.

Pixels under the pointer are measured from the shown layer's on-screen box
(``getBoundingClientRect``), not from the viewer's own zoom state.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .browser import BrowserError, Page, open_page

_LAYER = {"1": "gl", "2": "ref", "3": "err", "4": "ssim", "5": "flip"}
_FILE_PREFIX = {"gl": "/gl_", "ref": "/ref_", "err": "/err_", "ssim": "/ssim_", "flip": "/flip_"}


@dataclass
class ViewerCheck:
    """What :func:`check_viewer` found; ``ok`` when ``problems`` is empty."""

    page: str
    effect: str = ""
    techniques: tuple[str, ...] = ()
    problems: list[str] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def summary(self) -> str:
        if not self.effect:
            return "no viewer"
        return f"{self.effect}: {' vs '.join(self.techniques)}"


def _wait(p: Page, expression: str, timeout: float = 20.0) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        v = p.evaluate(expression)
        if v or time.monotonic() > deadline:
            return v
        time.sleep(0.05)


def check_viewer(page: str | os.PathLike, *, chromium: str | None = None, timeout: float = 60.0, screenshot: str | os.PathLike | None = None) -> ViewerCheck:
    """Drive the compare viewer of one scene page; see the module docstring for the steps."""
    page = Path(page)
    res = ViewerCheck(str(page))
    with open_page(page, chromium=chromium, timeout=timeout) as p:
        try:
            _drive(p, page, res)
        except BrowserError as exc:
            res.problems.append(str(exc))
        if screenshot is not None:
            p.screenshot(screenshot)
        res.problems += [f"page error: {e}" for e in p.errors()]
    return res


def _drive(p: Page, page: Path, res: ViewerCheck) -> None:
    setup = p.evaluate("""(() => {
      if (!window.RTC) return null;
      const g = RTC.groups().find(g => g.viewers.length >= 2);
      if (!g) return {none: true};
      g.el.querySelectorAll('.viewer')[0].id = 'rtc-a'; g.el.querySelectorAll('.viewer')[1].id = 'rtc-b';
      g.el.scrollIntoView({block: 'start'});
      return {effect: g.el.getAttribute('data-effect'), techs: g.viewers.map(v => v.el.getAttribute('data-technique')),
              flip: !!g.el.querySelector('img.layer[data-mode=flip]')};
    })()""")
    if setup is None:
        res.problems.append("viewer.js did not run (no window.RTC)")
        return
    if setup.get("none"):
        res.problems.append("no effect with two scored techniques: nothing to compare")
        return
    res.effect, techs = setup["effect"], setup["techs"]
    res.techniques = (techs[0], techs[1])

    def rect(sel: str) -> dict[str, float]:
        return p.evaluate(f"(() => {{ const r = document.querySelector({json.dumps(sel)}).getBoundingClientRect(); return {{x: r.left, y: r.top, w: r.width, h: r.height}}; }})()")

    def shown(which: str) -> str:
        return p.evaluate(f"""(() => {{ const v = document.getElementById('rtc-{which}');
          const vis = Array.from(v.querySelectorAll('img.layer')).filter(i => getComputedStyle(i).visibility === 'visible');
          return vis.length === 1 ? vis[0].getAttribute('src') : 'visible layers: ' + vis.length; }})()""")

    a, b = rect("#rtc-a .vt-area"), rect("#rtc-b .vt-area")
    ia, ib = rect("#rtc-a img.layer.on"), rect("#rtc-b img.layer.on")
    w, h = p.evaluate("(() => { const g = document.getElementById('rtc-a').closest('.viewer-group'); return [+g.getAttribute('data-w'), +g.getAttribute('data-h')]; })()")
    # Chromium hands pointer events whole CSS pixels (clientX is an integer), so A's pointer goes to
    # whole pixels away from an image-pixel edge; B is compared at the exact same spot of its own
    # area, which only RTC.pixelUnder reads (no event), so it may be fractional.
    ax, ay = _off_edge(ia["x"], ia["w"], w, 0.37), _off_edge(ia["y"], ia["h"], h, 0.61)
    bx, by = ib["x"] + (ax - ia["x"]) * ib["w"] / ia["w"], ib["y"] + (ay - ia["y"]) * ib["h"] / ia["h"]
    p.move(ax, ay)

    # 1. keys
    keys = ["3", "2", "4"] + (["5"] if setup["flip"] else []) + ["1"]
    seen = {}
    for k in keys:
        p.key(k)
        got = (shown("a"), shown("b"))
        seen[k] = got
        want = _FILE_PREFIX[_LAYER[k]]
        if not all(want in g for g in got):
            res.problems.append(f"key {k}: expected the {_LAYER[k]} layer in both techniques, shown: {got[0]!r}, {got[1]!r}")
    res.details["keys"] = seen

    # 2. buttons: hover previews, leaving restores, click keeps
    btn = rect("#rtc-a button[data-mode=ref]")
    p.move(btn["x"] + btn["w"] / 2, btn["y"] + btn["h"] / 2)
    if "/ref_" not in shown("b"):
        res.problems.append(f"hovering the 'reference' button did not show the reference: {shown('b')!r}")
    p.move(ax, ay)
    if "/gl_" not in shown("a"):
        res.problems.append(f"leaving the 'reference' button did not go back to GL: {shown('a')!r}")
    btn = rect("#rtc-b button[data-mode=ssim]")
    p.click(btn["x"] + btn["w"] / 2, btn["y"] + btn["h"] / 2)
    p.move(ax, ay)
    if "/ssim_" not in shown("a"):
        res.problems.append(f"clicking 'SSIM map' did not keep the SSIM map: {shown('a')!r}")
    p.key("1")

    def under(which: str, x: float, y: float) -> list[int]:
        return p.evaluate(f"RTC.pixelUnder(document.getElementById('rtc-{which}'), {x}, {y})")

    # 3. zoom about the pointer, shared; then pan
    p0 = under("a", ax, ay)
    if p0 != under("b", bx, by):
        res.problems.append(f"before zooming, the two techniques show different pixels at the same place: {p0} vs {under('b', bx, by)}")
    for _ in range(4):
        p.wheel(ax, ay, -240)
    zoom = float(p.evaluate("document.getElementById('rtc-a').closest('.viewer-group').getAttribute('data-zoom')") or 1)
    p1, p1b = under("a", ax, ay), under("b", bx, by)
    img = rect("#rtc-a img.layer.on")
    res.details.update(zoom=zoom, pixel_before=p0, pixel_after=p1, pixel_b=p1b)
    if not img["w"] > 1.5 * a["w"]:
        res.problems.append(f"the wheel did not magnify: image {img['w']:.0f} px wide in a {a['w']:.0f} px area (zoom {zoom})")
    if p1 != p0:
        res.problems.append(f"zooming moved the pixel under the pointer: {p0} -> {p1}")
    if p1b != p1:
        res.problems.append(f"after zooming A, B shows pixel {p1b} where A shows {p1}")
    # Pan by dragging over B, by whole CSS pixels (as a pointer would).
    sx, sy = round(b["x"] + b["w"] / 2), round(b["y"] + b["h"] / 2)
    p.drag(sx, sy, sx - 40, sy - 30)
    p2, p2b = under("a", ax, ay), under("b", bx, by)
    res.details.update(pixel_after_pan=p2, pixel_b_after_pan=p2b)
    if p2 == p1:
        res.problems.append("dragging B did not pan")
    if p2 != p2b:
        res.problems.append(f"after panning B, A shows pixel {p2} where B shows {p2b}")

    # 4. readout, checked against the files
    p.move(ax, ay)
    vals = _wait(p, "(() => { const o = document.querySelector('#rtc-a .vt-readout'); return o.getAttribute('data-values'); })()")
    if not vals:
        res.problems.append("no pixel readout (the data scripts did not load?)")
        return
    v = json.loads(vals)
    res.details["readout"] = v
    res.details["readout_text"] = p.evaluate("document.querySelector('#rtc-a .vt-readout').textContent")
    if [v["x"], v["y"]] != p2:
        res.problems.append(f"the readout is of pixel ({v['x']}, {v['y']}), the pointer is over {p2}")
    srcs = p.evaluate("(() => { const o = {}; document.querySelectorAll('#rtc-a img.layer').forEach(i => o[i.getAttribute('data-mode')] = i.getAttribute('src')); return o; })()")
    _check_values(res, page.parent, srcs, v)


def _off_edge(start: float, size: float, n: int, frac: float) -> int:
    """A whole client pixel near ``start + frac·size`` whose image coordinate is not within 0.1 px of an edge."""
    c = round(start + frac * size)
    for k in range(8):
        x = c + k
        t = (x - start) / size * n
        if 0.1 < t - int(t) < 0.9:
            return x
    return c


def _check_values(res: ViewerCheck, base: Path, srcs: dict[str, str], v: dict[str, Any]) -> None:
    import numpy as np
    from PIL import Image

    from . import images

    x, y = int(v["x"]), int(v["y"])
    for kind in ("gl", "ref"):
        with Image.open(base / srcs[kind]) as im:
            arr = np.asarray(im)
        px = np.atleast_1d(arr[y, x]).astype(float) / 255.0
        if len(px) != len(v[kind]) or not np.allclose(px, v[kind], atol=1e-6):
            res.problems.append(f"readout {kind} {v[kind]} at ({x}, {y}) is not the PNG's {px.tolist()} ({srcs[kind]})")
    if v.get("ssim") is None or not math.isfinite(v["ssim"]) or not -1.0 <= v["ssim"] <= 1.0:
        res.problems.append(f"readout SSIM {v.get('ssim')!r} is not a local SSIM")
        return
    if v.get("inMask"):
        with Image.open(base / srcs["ssim"]) as im:
            colour = np.asarray(im.convert("RGB"))[y, x].astype(float) / 255.0
        lut = images.colormap_lut(images.SSIM_CMAP)
        idx = int(np.clip(np.rint((v["ssim"] - images.SSIM_MIN) / (1.0 - images.SSIM_MIN) * 255), 0, 255))
        near = lut[max(0, idx - 1): idx + 2]
        if not np.any(np.abs(near - colour).max(axis=1) <= 1.0 / 255 + 1e-6):
            res.problems.append(f"readout SSIM {v['ssim']:.4f} at ({x}, {y}) does not match the SSIM map's colour {colour.round(3).tolist()}")
