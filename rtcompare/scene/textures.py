"""Decoding UsdUVTexture images into :class:`~rtcompare.scene.model.Texture` arrays.

An image file is read once, and colour-decoded once per (file, effective colour
space) into a (H, W, 4) RGBA float32 array; each material input that samples it then gets
its own :class:`Texture` with the output channel(s) selected and the node's
``scale`` and ``bias`` applied. Identical requests share one ``Texture`` object,
so a renderer that uploads by identity uploads each one once.

Channel expansion (as UsdUVTexture specifies): a 1-channel image is (L, L, L, 1),
a 2-channel image is (L, L, L, A), a 3-channel image is (R, G, B, 1).

``sourceColorSpace``: ``sRGB`` decodes R, G, B (never alpha) with the sRGB curve;
``raw`` keeps the stored values; ``auto`` (and an unauthored value) means sRGB for
8-bit images with three or four channels and raw otherwise (single-channel
masks, 16-bit and float images), which is the rule Hydra's image loader applies.
``ACEScg`` (``acescg``, ``lin_ap1``, ``ACES - ACEScg``: from ``sourceColorSpace``, the
file attribute's ``colorSpace`` metadata or a MaterialX ``colorspace``) is read raw and
converted to linear Rec.709 primaries with :data:`rtcompare.color.ACESCG_TO_REC709`,
negative (out-of-gamut) results clipped to 0; :func:`canonical_color_space` maps the
MaterialX / OCIO names (``lin_rec709`` → raw, ``srgb_texture`` → sRGB, ...) and says
None for a space it does not know (the loader warns and uses ``auto``).

Size: a texture is held as float32 RGBA (16 bytes a texel, in the scene and again
on the GPU), so an image with a side longer than :data:`MAX_TEXTURE_SIZE` is
box-filtered down by the smallest integer factor that fits while it is decoded,
on its stored 8/16-bit values (for sRGB images that is a filter in encoded
space, which only differs from a linear one where the texture has detail the
reduced size cannot show anyway); the loader warns. A 16384² PNG then costs about
its 8-bit decode (805 MB for RGB) for a moment, not 6 GB of floats. Images above
:data:`rtcompare.imageio.MAX_DECODE_PIXELS` are not read (a warning and the input's
fallback, like any unreadable texture).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..color import acescg_to_rec709, srgb_decode
from ..errors import ImageFileError
from .model import Texture

CHANNEL_OUTPUTS = {"r": (0,), "g": (1,), "b": (2,), "a": (3,), "rgb": (0, 1, 2), "rgba": (0, 1, 2, 3)}
COLOR_SPACES = ("auto", "raw", "sRGB", "ACEScg")
#: Authored colour-space names (lower case, as USD, MaterialX and OCIO's ACES configs spell
#: them) → the decoding used.
_COLOR_SPACE_NAMES = {
    **dict.fromkeys(("", "auto"), "auto"),
    **dict.fromkeys(("raw", "lin_rec709", "lin_rec709_scene", "lin_srgb", "linear", "srgb_linear", "scene_linear",
                     "data", "non-color", "utility - raw", "utility - linear - srgb", "utility - linear - rec.709",
                     "linear rec.709 (srgb)"), "raw"),
    **dict.fromkeys(("srgb", "srgb_texture", "srgb_rec709_scene", "srgb_rec709_display", "utility - srgb - texture",
                     "srgb - texture", "srgb encoded rec.709 (srgb)"), "sRGB"),
    **dict.fromkeys(("acescg", "lin_ap1", "lin_ap1_scene", "aces - acescg", "aces_acescg", "acescg (ap1)"), "ACEScg"),
}
#: Longest texture side kept, in texels; larger images are reduced while decoded.
#: Images are scored at 512², so 2048 texels a side is 4× more than a texture filling
#: the frame can show; 2048² float32 RGBA is 64 MB (4096² would be 256 MB, and 4 s of
#: sRGB decoding on this 2-core machine). Every built-in and shared texture is far smaller.
MAX_TEXTURE_SIZE = 2048


def expand_to_rgba(encoded: np.ndarray) -> np.ndarray:
    """(H, W, C) with C in 1..4 → (H, W, 4) following UsdUVTexture's channel rules."""
    a = np.asarray(encoded, dtype=np.float32)
    if a.ndim == 2:
        a = a[:, :, None]
    c = a.shape[2]
    h, w = a.shape[:2]
    ones = np.ones((h, w, 1), np.float32)
    if c == 1:
        return np.concatenate([a, a, a, ones], axis=2)
    if c == 2:
        return np.concatenate([a[:, :, :1]] * 3 + [a[:, :, 1:2]], axis=2)
    if c == 3:
        return np.concatenate([a, ones], axis=2)
    return np.ascontiguousarray(a[:, :, :4])


def canonical_color_space(name: str | None) -> str | None:
    """The decoding (one of :data:`COLOR_SPACES`) for an authored colour-space name; None if unknown.

    Case and surrounding spaces are ignored: ``"ACES - ACEScg"``, ``"lin_ap1"`` → ``"ACEScg"``;
    ``"lin_rec709"``, ``"raw"`` → ``"raw"``; ``"srgb_texture"`` → ``"sRGB"``; None or ``""`` → ``"auto"``.
    """
    return _COLOR_SPACE_NAMES.get(" ".join(str(name or "").split()).lower())


def resolve_color_space(color_space: str, channels: int, eight_bit: bool) -> str:
    """The effective colour space ("sRGB", "raw" or "ACEScg") for an authored ``sourceColorSpace``.

    ``auto`` is sRGB for 8-bit images with three or four channels, raw otherwise.
    """
    if color_space in ("sRGB", "raw", "ACEScg"):
        return color_space
    return "sRGB" if channels >= 3 and eight_bit else "raw"


def read_encoded(path: str, max_size: int | None = MAX_TEXTURE_SIZE) -> tuple[np.ndarray, bool]:
    """((H, W, C) float32 encoded values, is_8bit) of an image file or a USDZ package member.

    Package members (``archive.usdz[textures/a.png]``, as USD's resolver names
    them) are read through USD's asset resolver. Images with a side over
    ``max_size`` are reduced while decoded (see the module docstring).
    """
    from ..imageio import read_image

    if "[" in path and path.endswith("]") and not Path(path).is_file():
        return _read_packaged(path, max_size)
    p = Path(path)
    data = read_image(p, max_size=max_size)
    return data, _file_is_8bit(p)


def _file_is_8bit(path: Path) -> bool:
    if path.suffix.lower() == ".exr":
        return False
    from PIL import Image

    from ..imageio import pillow_without_pixel_limit

    with pillow_without_pixel_limit(), Image.open(path) as im:
        return im.mode in ("L", "LA", "RGB", "RGBA", "P", "PA", "1")


def _read_packaged(path: str, max_size: int | None = MAX_TEXTURE_SIZE) -> tuple[np.ndarray, bool]:
    import io

    from PIL import Image, UnidentifiedImageError
    from pxr import Ar

    asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(path))
    if asset is None:
        raise ImageFileError(f"{path}: no such file in the package")
    data = bytes(asset.GetBuffer())
    from ..imageio import MAX_DECODE_PIXELS, reduce_factor

    try:
        with Image.open(io.BytesIO(data)) as im:
            if im.size[0] * im.size[1] > MAX_DECODE_PIXELS:
                raise ImageFileError(f"{path}: {im.size[0]}x{im.size[1]} pixels is more than rtcompare decodes ({MAX_DECODE_PIXELS}); downscale the file")
            im.load()
            factor = reduce_factor(*im.size, max_size) if max_size is not None else 1
            if factor > 1 and im.mode in ("L", "LA", "RGB", "RGBA", "I", "F"):
                im = im.reduce(factor)
            eight_bit = im.mode in ("L", "LA", "RGB", "RGBA", "P", "PA", "1")
            if im.mode not in ("L", "LA", "RGB", "RGBA", "I;16", "I", "F"):
                im = im.convert("RGBA" if "A" in im.getbands() or im.mode == "P" else "RGB")
            arr = np.asarray(im, dtype=np.float64)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise ImageFileError(f"{path}: not a readable image ({exc.__class__.__name__}: {exc})") from None
    if arr.ndim == 2:
        arr = arr[:, :, None]
    scale = 255.0 if eight_bit else (65535.0 if arr.max() > 1.0 else 1.0)
    return (arr / scale).astype(np.float32), eight_bit


def _is_packaged(path: str) -> bool:
    return "[" in path and path.endswith("]") and not Path(path).is_file()


class TextureCache:
    """Decodes each image file once and hands out :class:`Texture` objects.

    Errors reading a file are raised as :class:`~rtcompare.errors.ImageFileError`
    (the loader turns them into a warning and the input's fallback value).
    """

    def __init__(self, max_size: int | None = MAX_TEXTURE_SIZE) -> None:
        self.max_size = max_size
        #: path → ((width, height) of the file, (width, height) kept) for every reduced image.
        self.reduced: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {}
        self._encoded: dict[str, tuple[np.ndarray, bool]] = {}
        self._decoded: dict[tuple[str, str], np.ndarray] = {}
        self._textures: dict[tuple, Texture] = {}
        #: Number of image files read (each file is read once, whatever its uses).
        self.decode_count = 0

    def decoded(self, path: str | os.PathLike, color_space: str = "auto") -> tuple[np.ndarray, str]:
        """Return ((H, W, 4) float32 linear RGBA, effective colour space) for ``path``."""
        path = str(path)
        if color_space not in COLOR_SPACES:
            raise ValueError(f"unknown colour space {color_space!r}")
        if path not in self._encoded:
            self._encoded[path] = read_encoded(path, self.max_size)
            self.decode_count += 1
            data = self._encoded[path][0]
            if self.max_size is not None and not _is_packaged(path):
                from ..imageio import image_size

                size, kept = image_size(path), (data.shape[1], data.shape[0])
                if size != kept:
                    self.reduced[path] = (size, kept)
        encoded, eight_bit = self._encoded[path]
        cs = resolve_color_space(color_space, encoded.shape[2], eight_bit)
        key = (path, cs)
        rgba = self._decoded.get(key)
        if rgba is None:
            rgba = expand_to_rgba(encoded)
            if cs == "sRGB":
                rgba[:, :, :3] = srgb_decode(rgba[:, :, :3]).astype(np.float32)
            elif cs == "ACEScg":
                # Both renderers work in linear Rec.709: convert once; the gamut Rec.709
                # lacks (negative components) is clipped, a base colour cannot be negative.
                rgba[:, :, :3] = np.maximum(acescg_to_rec709(rgba[:, :, :3]), 0.0).astype(np.float32)
            rgba.setflags(write=False)
            self._decoded[key] = rgba
        return rgba, cs

    def texture(
        self,
        path: str | os.PathLike,
        *,
        channels: str = "rgb",
        color_space: str = "auto",
        scale=(1.0, 1.0, 1.0, 1.0),
        bias=(0.0, 0.0, 0.0, 0.0),
        wrap_s: str = "repeat",
        wrap_t: str = "repeat",
        uv_set: str = "st",
    ) -> Texture:
        """A :class:`Texture` for one UsdUVTexture output.

        Parameters
        ----------
        channels : {"r", "g", "b", "a", "rgb", "rgba"}
            The UsdUVTexture output the material reads.
        scale, bias : (4,) float
            Applied per RGBA channel after decoding: ``value * scale + bias``.
        """
        if channels not in CHANNEL_OUTPUTS:
            raise ValueError(f"unknown texture output {channels!r}")
        scale = tuple(float(x) for x in scale)
        bias = tuple(float(x) for x in bias)
        key = (str(path), color_space, channels, scale, bias, wrap_s, wrap_t, uv_set)
        hit = self._textures.get(key)
        if hit is not None:
            return hit
        rgba, cs = self.decoded(path, color_space)
        sel = list(CHANNEL_OUTPUTS[channels])
        data = rgba[:, :, sel] * np.asarray(scale, np.float32)[sel] + np.asarray(bias, np.float32)[sel]
        tex = Texture(data, source=str(path), channels=channels, color_space=cs, wrap_s=wrap_s, wrap_t=wrap_t, uv_set=uv_set)
        self._textures[key] = tex
        return tex


__all__ = ["CHANNEL_OUTPUTS", "COLOR_SPACES", "TextureCache", "canonical_color_space", "expand_to_rgba", "read_encoded",
           "resolve_color_space"]


def black_border(data: np.ndarray, wrap_s: str, wrap_t: str) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Texels and st mapping that give the ``black`` wrap mode with clamp-to-edge addressing.

    ``black`` is GL's CLAMP_TO_BORDER with a black border (as Storm does): bilinear
    lookups blend the edge texels with black over the outer half texel and read 0 beyond.
    Both renderers get it the same way: one black texel is added on each side of an axis
    whose wrap is ``black``, and st is mapped into the inner texels, ``s' = (s·W + 1)/(W + 2)``;
    clamping then reads the black border anywhere outside [0, 1].

    Parameters
    ----------
    data : (H, W, C) float32, row 0 = top
    wrap_s, wrap_t : str

    Returns
    -------
    padded : (H', W', C) float32
    mapping : (scale_s, offset_s, scale_t, offset_t)
        ``s' = s·scale_s + offset_s`` (same for t); (1, 0, 1, 0) when neither axis is black.
    """
    data = np.asarray(data, dtype=np.float32)
    ps, pt = int(wrap_s == "black"), int(wrap_t == "black")
    mapping = black_border_mapping(data.shape[0], data.shape[1], wrap_s, wrap_t)
    if not (ps or pt):
        return data, mapping
    return np.pad(data, ((pt, pt), (ps, ps), (0, 0))), mapping


def binary_mask(tex: Texture, threshold: float) -> np.ndarray:
    """An alpha-tested opacity texture as both renderers' shadow rays test it: (H', W', 1) float32, 1 = solid.

    ``opacity >= threshold`` on the first channel, with :func:`black_border`'s
    border on ``black`` axes; row 0 = top. The reference's ``mask`` BSDF reads
    it nearest-filtered, and so do the GL ray-traced shadows.
    """
    data = (np.asarray(tex.data[:, :, :1], dtype=np.float32) >= threshold).astype(np.float32)
    return black_border(data, tex.wrap_s, tex.wrap_t)[0]


def black_border_mapping(height: int, width: int, wrap_s: str, wrap_t: str) -> tuple[float, float, float, float]:
    """The ``mapping`` of :func:`black_border` for a ``height`` × ``width`` texture."""
    ps, pt = int(wrap_s == "black"), int(wrap_t == "black")
    return (width / (width + 2 * ps), ps / (width + 2 * ps), height / (height + 2 * pt), pt / (height + 2 * pt))
