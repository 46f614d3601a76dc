"""Image files: EXR (OpenEXR's Python bindings), PNG and the texture formats Pillow reads.

All writes are atomic (see :mod:`rtcompare.fsutil`). Arrays are (H, W) or
(H, W, C) with row 0 at the top of the image.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import ImageFileError
from .fsutil import atomic_path

_EXR_NAMES = {1: "Y", 3: "RGB", 4: "RGBA"}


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
        with OpenEXR.File(header, channels) as f:
            f.write(str(tmp))


def read_exr(path: str | os.PathLike) -> np.ndarray:
    """Read an EXR written by :func:`write_exr` (or any RGB/RGBA/Y EXR) as (H, W, C) float32."""
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise ImageFileError(f"{path}: no such file")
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
    return np.concatenate(planes, axis=2)


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write display values in [0, 1] ((H, W) or (H, W, 1/3/4)) as an 8-bit PNG."""
    from PIL import Image

    arr = np.asarray(image, dtype=np.float64)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    u8 = np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)
    with atomic_path(path) as tmp:
        Image.fromarray(u8).save(tmp, format="PNG")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as (H, W, C) float32 of its *encoded* values.

    8- and 16-bit integer formats are scaled to [0, 1]; EXR is returned as
    stored. No colour-space conversion happens here: the caller decides
    (UsdUVTexture's ``sourceColorSpace``).

    Raises
    ------
    ImageFileError
        The file is missing or is not an image Pillow or OpenEXR can read.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise ImageFileError(f"{path}: no such file")
    if path.suffix.lower() == ".exr":
        return read_exr(path)
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                arr = np.asarray(im, dtype=np.float64)
                scale = 65535.0
                arr = arr[:, :, None]
            elif im.mode == "F":
                arr = np.asarray(im, dtype=np.float64)[:, :, None]
                scale = 1.0
            else:
                if im.mode not in ("L", "LA", "RGB", "RGBA"):
                    im = im.convert("RGBA" if "A" in im.getbands() or im.mode == "P" else "RGB")
                arr = np.asarray(im, dtype=np.float64)
                if arr.ndim == 2:
                    arr = arr[:, :, None]
                scale = 255.0
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise ImageFileError(f"{path}: not a readable image ({exc.__class__.__name__}: {exc})") from None
    return (arr / scale).astype(np.float32)
