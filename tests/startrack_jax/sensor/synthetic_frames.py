"""Plain-numpy synthetic star frames for the image-processing tests (independent of the renderer).

A frame is a sum of pixel-integrated Gaussian spots (erf differences, pixel centre at integer
coordinates, x = column, y = row) on a constant level, plus optional Gaussian pixel noise, column
offsets and hot pixels. Everything is float64 and deterministic given the numpy Generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import erf


def pixel_gaussian(n: int, centre: float, sigma: float) -> np.ndarray:
    """Fraction of a 1-D Gaussian (mean ``centre``, σ ``sigma``) falling in pixels 0..n−1."""
    k = np.arange(n)
    s = np.sqrt(2) * sigma
    return 0.5 * (erf((k + 0.5 - centre) / s) - erf((k - 0.5 - centre) / s))


def spots(shape: tuple[int, int], xy: np.ndarray, flux: np.ndarray, sigma: float) -> np.ndarray:
    """Noise-free image of Gaussian spots: ``xy`` (n, 2) positions, ``flux`` (n,) totals."""
    h, w = shape
    img = np.zeros(shape)
    for (x, y), f in zip(xy, flux, strict=True):
        img += f * np.outer(pixel_gaussian(h, y, sigma), pixel_gaussian(w, x, sigma))
    return img


@dataclass
class Frame:
    image: np.ndarray
    xy: np.ndarray  # true positions (n, 2)
    flux: np.ndarray  # true totals (n,)
    column_offsets: np.ndarray
    hot: np.ndarray  # (k, 2) (row, col) of hot pixels


def star_frame(
    rng: np.random.Generator,
    shape=(256, 256),
    n_stars=30,
    sigma=1.2,
    flux=(300.0, 30000.0),
    level=100.0,
    noise=3.0,
    column_sigma=0.0,
    n_hot=0,
    hot_value=200.0,
    margin=8,
    min_separation=0.0,
) -> Frame:
    """A random star field: log-uniform fluxes, uniform positions ``margin`` px from the edges
    (and at least ``min_separation`` apart when > 0), Gaussian noise, column offsets N(0, σ_c),
    isolated hot pixels of value ``level + hot_value``."""
    h, w = shape
    xy = []
    while len(xy) < n_stars:
        p = rng.uniform([margin, margin], [w - 1 - margin, h - 1 - margin])
        if min_separation <= 0 or all(np.hypot(*(p - q)) >= min_separation for q in xy):
            xy.append(p)
    xy = np.array(xy).reshape(-1, 2)
    f = 10 ** rng.uniform(np.log10(flux[0]), np.log10(flux[1]), n_stars)
    img = spots(shape, xy, f, sigma) + level + rng.normal(0.0, noise, shape)
    cols = rng.normal(0.0, column_sigma, w) if column_sigma > 0 else np.zeros(w)
    img += cols[None, :]
    hot = np.c_[rng.integers(0, h, n_hot), rng.integers(0, w, n_hot)]
    img[hot[:, 0], hot[:, 1]] += hot_value
    return Frame(img, xy, f, cols, hot)
