"""Data and assets of the scene pages' compare viewer (``assets/viewer.js``, ``assets/viewer.css``).

Each technique of an effect gets one image area that flips between GL,
reference, |error|, SSIM map and ꟻLIP map (keys 1–5, hover or click on the
buttons); zoom (wheel) and pan (drag) are shared by every technique of the
effect; a readout shows, at the pixel under the pointer, the GL value, the
reference value, |error| and the local SSIM of every technique.

The readout's numbers come from files written here, never from the colour of a
heatmap: a page opened from ``file://`` cannot read the pixels of its own
``<img>`` files (Chromium gives each file its own origin, so a canvas that drew
one is "tainted"), but it can run ``<script>`` files. So each data file is a
small script, ``RTC.register(path, {...})``, that holds a PNG as a ``data:``
URL (data URLs do not taint a canvas), loaded only when the pointer first enters
that effect's viewer:

- GL / reference: the 8-bit comparison-space values exactly as in the page's
  PNG (display values, or the linear scalar for shadows and ao, × 255);
- SSIM: the local SSIM quantised to 16 bits over [−1, 1] (step 3·10⁻⁵) and the
  effect's mask, as three grey planes stacked (high byte, low byte, mask).
"""

from __future__ import annotations

import base64
import io
import json
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..fsutil import write_text
from . import images

ASSET_DIR = "assets"
ASSETS = ("viewer.js", "viewer.css")
#: The modes of the viewer, in key order (1–5); the JS reads the same list from the page.
MODES = (("gl", "GL"), ("ref", "ref"), ("err", "|err|"), ("ssim", "SSIM"), ("flip", "ꟻLIP"))


def write_assets(out: Path) -> list[Path]:
    """Copy the viewer's JS and CSS into ``out/assets`` (plain files: no CDN, no network)."""
    written = []
    for name in ASSETS:
        text = resources.files("rtcompare.report").joinpath("static", name).read_text(encoding="utf-8")
        write_text(out / ASSET_DIR / name, text)
        written.append(out / ASSET_DIR / name)
    return written


def ssim_planes(ssim: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Local SSIM ``(H, W)`` and mask → ``(3H, W)`` uint8 planes: SSIM high byte, low byte, mask (255 = scored).

    ``q = round((clip(s, −1, 1) + 1) / 2 · 65535)``; :func:`decode_ssim` inverts it. Three grey planes
    stacked compress a quarter smaller, and faster, than the same bytes as RGB (the low byte is noise).
    """
    q = np.rint((np.clip(np.asarray(ssim, dtype=np.float64), -1.0, 1.0) + 1.0) * 0.5 * 65535.0).astype(np.uint32)
    m = np.asarray(mask)
    if m.ndim == 3:
        m = m[:, :, 0]
    return np.concatenate([(q >> 8).astype(np.uint8), (q & 255).astype(np.uint8), np.where(m > 0.5, 255, 0).astype(np.uint8)], axis=0)


def decode_ssim(planes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`ssim_planes`: ``(H, W)`` float SSIM and bool mask (what viewer.js computes)."""
    p = np.asarray(planes, dtype=np.float64)
    h = p.shape[0] // 3
    return (p[:h] * 256 + p[h: 2 * h]) / 65535.0 * 2.0 - 1.0, p[2 * h:] > 127


def _png_data_url(u8: np.ndarray) -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(u8).save(buf, format="PNG", compress_level=images.PNG_COMPRESS_LEVEL)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def write_data_js(out: Path, rel: str, kind: str, u8: np.ndarray) -> None:
    """Write one data script ``out/rel`` registering ``u8`` (``(H, W)`` or ``(H, W, 3)`` uint8) under ``rel``."""
    h, w = u8.shape[:2]
    if kind == "ssim":
        h //= 3  # three planes of the image's height
    channels = 1 if u8.ndim == 2 else int(u8.shape[2])
    payload = {"kind": kind, "w": int(w), "h": int(h), "channels": channels, "png": _png_data_url(u8)}
    write_text(out / rel, f"RTC.register({json.dumps(rel)}, {json.dumps(payload)});\n")


def write_value_js(out: Path, rel: str, image: np.ndarray) -> None:
    """A GL or reference image's data script: the same 8-bit values as its PNG."""
    write_data_js(out, rel, "value", images.to_uint8(image))


def write_ssim_js(out: Path, rel: str, ssim: np.ndarray, mask: np.ndarray) -> None:
    write_data_js(out, rel, "ssim", ssim_planes(ssim, mask))


def js_path(png: str) -> str:
    """The data script beside a PNG (``img/s/gl_x.png`` → ``img/s/gl_x.js``)."""
    return png[: -len(".png")] + ".js" if png.endswith(".png") else png + ".js"


def data_paths(data: Any) -> Iterable[str]:
    """Every data script the report's rows link (relative to the report folder)."""
    for sc in data.scenes:
        if sc.skipped:
            continue
        for sec in sc.effects:
            for r in sec.rows:
                for p in (r.gl_png, r.ref_png, r.ssim_png):
                    if p:
                        yield js_path(p)
