"""Reading camera frames: 8/16-bit TIFF, PNG, JPEG (Pillow) and FITS (astropy.io.fits).

A frame comes back as a float64 ``(rows, cols)`` array of the stored values (no rescaling: a
12-bit sensor stored ×16 in 16 bits keeps its ×16) with its saturation level, the largest
value the format can hold (``2^bits − 1`` for integer data; for FITS float data the frame's own
maximum, since no limit is stored).

Colour frames become luminance as Y = 0.2126 R + 0.7152 G + 0.0722 B (ITU-R BT.709 weights)
applied to the stored values as they are (no gamma decoding: star-tracker work wants the
linear sensor signal, and a gamma-encoded JPEG has none to recover). An alpha plane is dropped.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UsageError

LUMINANCE_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])  # ITU-R BT.709
FITS_SUFFIXES = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz")
MIN_SIDE = 16  # [px] smaller frames cannot hold a background mesh cell


class ImageError(UsageError):
    """A file that is not a usable frame (unreadable, empty, wrong dimensions, non-finite)."""


@dataclass(frozen=True)
class FrameData:
    """A frame as read: ``pixels`` float64 ``(rows, cols)``, ``saturation`` [same units] and
    the ``path`` it came from."""

    pixels: np.ndarray
    saturation: float
    path: str


def _luminance(a: np.ndarray, path: Path) -> np.ndarray:
    if a.ndim == 3 and a.shape[-1] in (3, 4):
        return a[..., :3].astype(np.float64) @ LUMINANCE_WEIGHTS
    if a.ndim == 3 and a.shape[-1] == 2:  # grey + alpha
        return a[..., 0].astype(np.float64)
    if a.ndim != 2:
        raise ImageError(
            f"{path}: expected a 2-D (rows, cols) frame or colour planes, got shape {a.shape}"
        )
    return a.astype(np.float64)


def _read_pillow(path: Path) -> tuple[np.ndarray, float]:
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                mode = im.mode
                a = np.asarray(im)
    except UnidentifiedImageError:
        raise ImageError(f"{path}: not an image Pillow can read") from None
    except (OSError, SyntaxError, ValueError) as e:  # truncated or corrupt files
        raise ImageError(f"{path}: unreadable image ({e})") from None
    if mode in ("I;16", "I;16B", "I;16L", "I;16N") or a.dtype == np.uint16:
        sat = 65535.0
    elif mode == "I":  # Pillow reads 16-bit PNG as 32-bit signed
        sat = 65535.0 if a.size and a.max() <= 65535 and a.min() >= 0 else float(2**31 - 1)
    elif mode == "F":
        sat = float(np.nanmax(a)) if a.size else 0.0
    elif mode == "1":
        sat = 1.0
    else:
        sat = 255.0
    return a, sat


def _read_fits(path: Path) -> tuple[np.ndarray, float]:
    from astropy.io import fits

    try:
        with fits.open(path, memmap=False) as hdus:
            for hdu in hdus:
                if hdu.data is not None and getattr(hdu, "is_image", False):
                    a = np.asarray(hdu.data)
                    break
            else:
                raise ImageError(f"{path}: no image data in any HDU")
    except ImageError:
        raise
    except (OSError, ValueError, TypeError, EOFError) as e:
        raise ImageError(f"{path}: unreadable FITS file ({e})") from None
    if a.ndim == 3 and a.shape[0] in (3, 4):  # FITS colour: planes first
        a = np.moveaxis(a, 0, -1)
    if np.issubdtype(a.dtype, np.integer):
        sat = float(np.iinfo(a.dtype).max)
    else:
        finite = a[np.isfinite(a)]
        sat = float(finite.max()) if finite.size else 0.0
    return a, sat


def read_image(path: str | Path) -> FrameData:
    """Read a frame (module docstring).

    Raises:
        ImageError: missing, unreadable or truncated file; not 2-D (or colour planes); a side
            under ``MIN_SIDE`` pixels; non-finite pixels (FITS NaN: a frame with blank pixels
            is refused rather than guessed at).
    """
    path = Path(path)
    if not path.is_file():
        raise ImageError(f"{path}: no such file")
    name = path.name.lower()
    a, sat = _read_fits(path) if name.endswith(FITS_SUFFIXES) else _read_pillow(path)
    pixels = _luminance(a, path)
    if pixels.size == 0:
        raise ImageError(f"{path}: empty image")
    if min(pixels.shape) < MIN_SIDE:
        raise ImageError(
            f"{path}: {pixels.shape[1]} x {pixels.shape[0]} pixels is too small "
            f"(at least {MIN_SIDE} per side)"
        )
    if not np.all(np.isfinite(pixels)):
        raise ImageError(f"{path}: {int(np.sum(~np.isfinite(pixels)))} non-finite pixels")
    return FrameData(pixels=pixels, saturation=float(sat), path=str(path))


__all__ = ["FrameData", "ImageError", "LUMINANCE_WEIGHTS", "read_image"]
