"""Reading images the same way everywhere (runtime, dataset readers, training, evaluation).

Three rules, so that boxes stay aligned with pixels and bad files end in a clear error:

* **Orientation.** A phone stores a portrait photo as landscape pixels plus an EXIF
  orientation tag. Pixels are turned upright with ``PIL.ImageOps.exif_transpose`` and
  sizes are reported upright (:func:`image_size`), so an annotation drawn on the upright
  photo fits the pixels the network sees.
* **Bit depth.** 16-bit files (Pillow modes ``I;16*``) are scaled to 8 bits by dividing by
  257 (65535 -> 255, the full 16-bit range); 32-bit integer images (mode ``I``) the same
  when their values fit 0-65535 and as they are when they fit 0-255; float images (mode
  ``F``) from [0, 1] by x255, otherwise by their actual min-max range. Pillow's own
  ``convert("RGB")`` would clip every value above 255 to white.
* **Size.** Images of more than :data:`MAX_IMAGE_PIXELS` pixels are refused before any
  pixel is decoded (raise it with the environment variable ``VINESCOUT_MAX_IMAGE_PIXELS``
  or by setting the module constant); Pillow's own hard stop, twice
  ``PIL.Image.MAX_IMAGE_PIXELS``, still applies above that.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Union

import numpy as np

from vinescout.detection.errors import ImageError

if TYPE_CHECKING:
    from PIL import Image as _PILImage

ImageInput = Union[str, os.PathLike, np.ndarray, "_PILImage.Image"]

MAX_IMAGE_PIXELS = 100_000_000
"""Largest image read, in pixels (100 MP: about 300 MB as 8-bit RGB; a 30000 x 30000 file is refused)."""
PIXEL_LIMIT_ENV = "VINESCOUT_MAX_IMAGE_PIXELS"
ORIENTATION_TAG = 0x0112
_SWAPS_SIDES = {5, 6, 7, 8}  # EXIF orientations that turn the image by 90 degrees
_SIXTEEN_BIT_MODES = {"I;16", "I;16L", "I;16B", "I;16N"}


def max_image_pixels() -> int:
    """The pixel limit now in force: ``VINESCOUT_MAX_IMAGE_PIXELS`` if set, else :data:`MAX_IMAGE_PIXELS`."""
    raw = os.environ.get(PIXEL_LIMIT_ENV)
    if raw is None or not raw.strip():
        return MAX_IMAGE_PIXELS
    try:
        value = int(raw.replace("_", ""))
    except ValueError:
        value = 0
    if value <= 0:
        raise ImageError(f"environment variable {PIXEL_LIMIT_ENV}={raw!r}: expected a positive whole number of pixels")
    return value


def _limit_error(path: Path, size: str, limit: int) -> ImageError:
    return ImageError(f"{path}: image is {size}, more than the limit of {limit:,} pixels; to read it, raise "
                      f"{PIXEL_LIMIT_ENV} (or vinescout.detection.images.MAX_IMAGE_PIXELS)")


def _pillow_stop(path: Path, exc: Exception) -> ImageError:
    """Pillow refused the header itself (more than twice ``PIL.Image.MAX_IMAGE_PIXELS``)."""
    from PIL import Image

    m = re.search(r"\((\d+) pixels\)", str(exc))
    pixels = int(m.group(1)) if m else None
    limit = max_image_pixels()
    if pixels is not None and pixels > limit:
        return _limit_error(path, f"{pixels:,} pixels", limit)
    shown = f"{pixels:,} pixels" if pixels else "too many pixels"
    return ImageError(f"{path}: image is {shown}, past Pillow's own limit (twice PIL.Image.MAX_IMAGE_PIXELS = "
                      f"{2 * (Image.MAX_IMAGE_PIXELS or 0):,}); raise PIL.Image.MAX_IMAGE_PIXELS as well to read it")


def _check_pixels(path: Path, size: tuple[int, int]) -> None:
    limit = max_image_pixels()
    w, h = size
    if w * h > limit:
        raise _limit_error(path, f"{w}x{h} = {w * h:,} pixels", limit)
    if w < 1 or h < 1:
        raise ImageError(f"{path}: image has no pixels ({w}x{h})")


def open_image(path: str | os.PathLike) -> "_PILImage.Image":
    """The file opened lazily (header only) after the size check; the caller closes it.

    Raises ``FileNotFoundError`` for a missing file and :class:`ImageError` for anything
    else that is not a readable image of an acceptable size.
    """
    from PIL import Image

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"image not found: {p}") if not p.exists() else ImageError(f"{p}: not a file")
    try:
        with warnings.catch_warnings():  # our own limit replaces Pillow's "decompression bomb" warning
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(p)
    except Image.DecompressionBombError as exc:
        raise _pillow_stop(p, exc) from None
    except Exception as exc:  # Pillow's decoders raise many types on corrupt files
        raise ImageError(f"{p}: not a readable image ({type(exc).__name__}: {exc})") from None
    try:
        _check_pixels(p, im.size)
    except ImageError:
        im.close()
        raise
    return im


def orientation(im: "_PILImage.Image") -> int:
    """The EXIF orientation (1-8; 1 = upright, also for a missing or invalid tag)."""
    try:
        value = im.getexif().get(ORIENTATION_TAG, 1)
    except Exception:  # unreadable EXIF: Pillow's exif_transpose treats it as upright too
        return 1
    return value if isinstance(value, int) and 1 <= value <= 8 else 1


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) of the upright image, without decoding its pixels."""
    with open_image(path) as im:
        w, h = im.size
        return (h, w) if orientation(im) in _SWAPS_SIDES else (w, h)


def _scale_to_uint8(arr: np.ndarray, mode: str, where: str) -> np.ndarray:
    """8-bit values for a high-bit-depth single-channel image (see the module docstring)."""
    a = arr.astype(np.float64)
    if not np.isfinite(a).all():
        raise ImageError(f"{where}: image holds NaN or infinite values")
    lo, hi = (float(a.min()), float(a.max())) if a.size else (0.0, 0.0)
    if mode in _SIXTEEN_BIT_MODES or (mode == "I" and lo >= 0 and 255 < hi <= 65535):
        out = a / 257.0
    elif mode == "I" and lo >= 0 and hi <= 255:
        out = a
    elif mode == "F" and lo >= 0 and hi <= 1:
        out = a * 255.0
    else:
        out = (a - lo) * (255.0 / (hi - lo)) if hi > lo else np.zeros_like(a)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _pil_to_rgb(im: "_PILImage.Image", where: str) -> np.ndarray:
    from PIL import ImageOps

    try:
        im.load()
        up = ImageOps.exif_transpose(im) or im
        if up.mode in _SIXTEEN_BIT_MODES or up.mode in ("I", "F"):
            gray = _scale_to_uint8(np.asarray(up), up.mode, where)
            return np.repeat(gray[:, :, None], 3, axis=2)
        return np.asarray(up.convert("RGB"))  # grayscale / palette / RGBA / CMYK become RGB
    except ImageError:
        raise
    except Exception as exc:  # truncated data, unsupported mode, corrupt EXIF
        raise ImageError(f"{where}: not a readable image ({type(exc).__name__}: {exc})") from None


def _array_to_rgb(image: np.ndarray) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ImageError(f"expected an RGB image array of shape (H, W, 3), got shape {arr.shape}")
    if arr.dtype == np.uint8:
        return arr
    if arr.dtype == np.uint16:
        return np.round(arr / 257.0).astype(np.uint8)
    if np.issubdtype(arr.dtype, np.floating):
        if not np.isfinite(arr).all():
            raise ImageError("image array contains NaN or inf")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0 or hi > 255:
            raise ImageError(f"float image values must lie in [0, 1] or [0, 255], got {lo:g}..{hi:g}")
        return np.round(arr * (255.0 if hi <= 1.0 else 1.0)).astype(np.uint8)
    if np.issubdtype(arr.dtype, np.integer):
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi > 255:
            raise ImageError(f"{arr.dtype} image values must lie in 0..255 (use uint16 for 16-bit data), got {lo}..{hi}")
        return arr.astype(np.uint8)
    raise ImageError(f"unsupported image dtype {arr.dtype}")


def load_image(image: ImageInput) -> np.ndarray:
    """RGB uint8 (H, W, 3), upright, from a path, PIL image or array; clear errors for bad input."""
    if isinstance(image, (str, os.PathLike)):
        where = str(image)
        with open_image(image) as im:
            rgb = _pil_to_rgb(im, where)
    elif hasattr(image, "convert") and hasattr(image, "size"):
        where = "PIL image"
        _check_pixels(Path("<PIL image>"), image.size)  # type: ignore[union-attr]
        rgb = _pil_to_rgb(image, where)  # type: ignore[arg-type]
    else:
        where = "image array"
        rgb = _array_to_rgb(image)  # type: ignore[arg-type]
    if rgb.shape[0] < 2 or rgb.shape[1] < 2:
        raise ImageError(f"{where}: image too small: {rgb.shape[1]}x{rgb.shape[0]} pixels (at least 2x2)")
    return rgb


def preprocess(image: ImageInput, input_wh: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """(1, 3, H, W) float32 in [0, 1] at the network size, and the original (W, H)."""
    from PIL import Image

    rgb = load_image(image)
    h0, w0 = rgb.shape[:2]
    w, h = input_wh
    if (w0, h0) != (w, h):
        rgb = np.asarray(Image.fromarray(rgb).resize((w, h), Image.BILINEAR))
    x = np.ascontiguousarray(rgb.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
    return x, (w0, h0)
