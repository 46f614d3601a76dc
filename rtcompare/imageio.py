"""Image files: EXR (OpenEXR's Python bindings), PNG and the texture formats Pillow reads.

All writes are atomic (see :mod:`rtcompare.fsutil`). Arrays are (H, W) or
(H, W, C) with row 0 at the top of the image.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import ImageFileError, OutputError
from .fsutil import atomic_path

_EXR_NAMES = {1: "Y", 3: "RGB", 4: "RGBA"}

#: Images with more pixels than this are not decoded at all (ImageFileError): 16384² is
#: 805 MB of 8-bit RGB once decoded, the most a texture may cost before it is reduced.
MAX_DECODE_PIXELS = 16384 * 16384


def write_exr(path: str | os.PathLike, image: np.ndarray, *, half: bool = False) -> None:
    """Write a float image as a ZIP-compressed scanline EXR.

    Parameters
    ----------
    path : path-like
    image : (H, W) or (H, W, C) float
        C of 1 is stored as channel ``Y``, 3 as ``R, G, B``, 4 as ``R, G, B, A``;
        other counts as ``c0, c1, ...``.
    half : bool
        Store 16-bit half floats (enough for display values and most AOVs;
        halves the file size), else 32-bit floats.
    """
    import OpenEXR

    arr = np.asarray(image)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3:
        raise ValueError(f"{path}: expected (H, W) or (H, W, C) image, got {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float16 if half else np.float32)
    c = arr.shape[2]
    if c in _EXR_NAMES:
        channels = {_EXR_NAMES[c]: arr if c > 1 else arr[:, :, 0]}
    else:
        channels = {f"c{i}": np.ascontiguousarray(arr[:, :, i]) for i in range(c)}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        try:
            with OpenEXR.File(header, channels) as f:
                f.write(str(tmp))
        except RuntimeError as exc:  # OpenEXR reports a full disk as RuntimeError
            msg = " ".join(str(exc).replace(f'"{tmp}"', "").replace(str(tmp), "").split()).replace(" .", ".").rstrip(".")
            hint = "free some disk space or write elsewhere" if "space" in msg.lower() else "write elsewhere"
            raise OutputError(f"{path}: cannot write ({msg}); {hint}") from None


def exr_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) of an EXR from its header alone."""
    import OpenEXR

    try:
        with OpenEXR.File(str(path), header_only=True) as f:
            (x0, y0), (x1, y1) = (tuple(int(v) for v in c) for c in f.header()["dataWindow"])
    except Exception as exc:  # OpenEXR raises plain RuntimeError for corrupt files
        raise ImageFileError(f"{path}: not a readable EXR file ({exc})") from None
    return x1 - x0 + 1, y1 - y0 + 1


def read_exr(path: str | os.PathLike, *, max_size: int | None = None) -> np.ndarray:
    """Read an EXR written by :func:`write_exr` (or any RGB/RGBA/Y EXR) as (H, W, C) float32.

    ``max_size``: when given, an image with a side longer than that is box-filtered
    down by the smallest integer factor that fits (see :func:`read_image`).
    """
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise ImageFileError(f"{path}: no such file")
    if max_size is not None:
        w, h = exr_size(path)
        if w * h > MAX_DECODE_PIXELS // 4:  # float pixels: a quarter of the 8-bit budget
            raise ImageFileError(f"{path}: {w}x{h} float pixels is more than rtcompare decodes ({MAX_DECODE_PIXELS // 4}); downscale the file")
    try:
        with OpenEXR.File(str(path)) as f:
            chans = f.channels()
            planes = []
            for name in ("RGBA", "RGB", "Y"):
                if name in chans:
                    p = np.asarray(chans[name].pixels, dtype=np.float32)
                    planes.append(p if p.ndim == 3 else p[:, :, None])
                    break
            else:
                names = sorted(chans, key=lambda n: (len(n), n))
                planes = [np.asarray(chans[n].pixels, dtype=np.float32)[:, :, None] for n in names]
    except ImageFileError:
        raise
    except Exception as exc:  # OpenEXR raises plain RuntimeError for corrupt files
        raise ImageFileError(f"{path}: not a readable EXR file ({exc})") from None
    img = np.concatenate(planes, axis=2)
    if max_size is not None and max(img.shape[:2]) > max_size:
        img = box_reduce(img, reduce_factor(img.shape[1], img.shape[0], max_size))
    return img


def reduce_factor(width: int, height: int, max_size: int) -> int:
    """Smallest integer factor that brings both sides to at most ``max_size`` (1 = no reduction)."""
    return max(1, -(-max(width, height) // max_size))


def box_reduce(img: np.ndarray, factor: int) -> np.ndarray:
    """(H, W, C) float → (ceil(H/f), ceil(W/f), C) float32: the mean of each f×f block (partial at the edges)."""
    if factor <= 1:
        return img
    h, w, c = img.shape
    hh, ww = -(-h // factor), -(-w // factor)
    pad = np.pad(img.astype(np.float64), ((0, hh * factor - h), (0, ww * factor - w), (0, 0)))
    count = np.pad(np.ones((h, w, 1)), ((0, hh * factor - h), (0, ww * factor - w), (0, 0)))
    total = pad.reshape(hh, factor, ww, factor, c).sum(axis=(1, 3))
    n = count.reshape(hh, factor, ww, factor, 1).sum(axis=(1, 3))
    return (total / n).astype(np.float32)


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write display values in [0, 1] ((H, W) or (H, W, 1/3/4)) as an 8-bit PNG."""
    from PIL import Image

    arr = np.asarray(image, dtype=np.float64)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    u8 = np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)
    with atomic_path(path) as tmp:
        Image.fromarray(u8).save(tmp, format="PNG")


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) of an image file, from its header (nothing is decoded)."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if path.suffix.lower() == ".exr":
        return exr_size(path)
    try:
        with pillow_without_pixel_limit(), Image.open(path) as im:
            return im.size
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise ImageFileError(f"{path}: not a readable image ({exc.__class__.__name__}: {exc})") from None


class pillow_without_pixel_limit:
    """Pillow's decompression-bomb guard off inside the block: :func:`read_image` has its own limit
    (:data:`MAX_DECODE_PIXELS`), checked from the header before anything is decoded."""

    def __enter__(self):
        from PIL import Image

        self._saved = Image.MAX_IMAGE_PIXELS
        Image.MAX_IMAGE_PIXELS = None

    def __exit__(self, *exc):
        from PIL import Image

        Image.MAX_IMAGE_PIXELS = self._saved
        return False


def read_image(path: str | os.PathLike, *, max_size: int | None = None) -> np.ndarray:
    """Read an image file as (H, W, C) float32 of its *encoded* values.

    8- and 16-bit integer formats are scaled to [0, 1]; EXR is returned as
    stored. No colour-space conversion happens here: the caller decides
    (UsdUVTexture's ``sourceColorSpace``).

    Parameters
    ----------
    max_size : int, optional
        Longest side wanted, in pixels. A larger image is box-filtered down by the
        smallest integer factor that fits (Pillow's ``reduce`` on the stored
        integers, before anything is converted to float), so memory stays near
        one copy of the decoded file. Without it, the image is read as it is.

    Raises
    ------
    ImageFileError
        The file is missing, is not an image Pillow or OpenEXR can read, or has
        more than :data:`MAX_DECODE_PIXELS` pixels (a decompression bomb, or a
        texture that needs downscaling by hand).
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise ImageFileError(f"{path}: no such file")
    if path.suffix.lower() == ".exr":
        return read_exr(path, max_size=max_size)
    try:
        with pillow_without_pixel_limit(), Image.open(path) as src:
            w, h = src.size
            if w * h > MAX_DECODE_PIXELS:
                raise ImageFileError(f"{path}: {w}x{h} pixels is more than rtcompare decodes ({MAX_DECODE_PIXELS}, 16384x16384); downscale the file")
            src.load()
            factor = reduce_factor(w, h, max_size) if max_size is not None else 1
            if factor == 1:
                arr, scale = _pixels(src)
            else:
                im = src
                if im.mode not in ("L", "LA", "RGB", "RGBA", "I", "F", "I;16", "I;16B", "I;16L"):
                    im = im.convert("RGBA" if "A" in im.getbands() or im.mode in ("P", "PA") else "RGB")
                elif im.mode.startswith("I;16"):
                    im = im.convert("I")
                small = im.reduce(factor)  # a new image: the full-size one is freed on leaving the block
        if factor > 1:
            arr, scale = _pixels(small)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise ImageFileError(f"{path}: not a readable image ({exc.__class__.__name__}: {exc})") from None
    return (arr / scale).astype(np.float32)


def _pixels(im) -> tuple[np.ndarray, float]:
    """((H, W, C) float64 stored values, full-scale value) of a loaded Pillow image."""
    if im.mode in ("I;16", "I;16B", "I;16L", "I"):
        return np.asarray(im, dtype=np.float64)[:, :, None], 65535.0
    if im.mode == "F":
        return np.asarray(im, dtype=np.float64)[:, :, None], 1.0
    if im.mode not in ("L", "LA", "RGB", "RGBA"):
        im = im.convert("RGBA" if "A" in im.getbands() or im.mode == "P" else "RGB")
    arr = np.asarray(im, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    return arr, 255.0
