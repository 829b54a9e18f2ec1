"""Star extraction from real frames: mesh background, local threshold, clusters, centroids.

The thesis' extractor (§3.6.3, ``sensor.extract_stars``) takes one background level and one
threshold for the whole frame. Real frames have gradients, vignetting and sky glow, so here
(as SExtractor, sep and photutils do) the background is a mesh:

1. The frame is cut into ``cell × cell`` cells; in each, on every other pixel of every other
   row, the median μ and the robust σ = median − 15.87th percentile (the lower half of the
   distribution, which stars do not reach) are taken.
2. The μ and σ meshes are median-filtered over 3 × 3 cells (a cell dominated by a bright star
   takes its neighbours' values) and interpolated bilinearly to every pixel.
3. Pixels above μ + k σ are lit; 8-connected clusters of at least ``min_pixels`` lit pixels
   are stars. Single hot pixels and two-pixel pairs (cosmic rays, hot pixels: the PSF of a
   real star lights at least 3 pixels at the detection threshold) are rejected by that rule.
4. Centroid: centre of mass of the background-subtracted lit pixels (Eq. 3.3–3.7), flux their
   sum; ``saturated`` flags a cluster whose peak reaches the saturation level (its centroid is
   kept but less accurate: solvers down-weight it).

All numpy/scipy: on a 2-core CPU this is ~10 ms per 1024 × 768 frame. The thesis' own
extractor (§3.6.3, one flat background: ``sensor.extract_stars``, jit-compiled JAX) is kept as
an option: ``thesis_stars`` gives its output in this module's form (``solve_image(...,
extractor="thesis")``, ``startrack solve --extractor thesis``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

LOWER_SIGMA_QUANTILE = 0.15865525393145707  # Φ(−1): median − this quantile = σ for a Gaussian


@dataclass(frozen=True)
class ExtractedStars:
    """Stars of one frame, brightest (largest flux) first. Pixel convention: ``projection``.

    Attributes:
        x, y: centroid [px], ``(n,)``. flux: background-subtracted sum [ADU]. peak: brightest
        pixel [ADU, background included]. n_pixels: lit pixels. saturated: peak at saturation.
        background: median background level of the frame [ADU]. noise: median σ [ADU].
    """

    x: np.ndarray
    y: np.ndarray
    flux: np.ndarray
    peak: np.ndarray
    n_pixels: np.ndarray
    saturated: np.ndarray
    background: float
    noise: float

    def __len__(self) -> int:
        return len(self.x)

    @property
    def xy(self) -> np.ndarray:
        """``(n, 2)`` centroids (x, y)."""
        return np.stack([self.x, self.y], axis=1)

    def select(self, index) -> ExtractedStars:
        return ExtractedStars(
            self.x[index],
            self.y[index],
            self.flux[index],
            self.peak[index],
            self.n_pixels[index],
            self.saturated[index],
            self.background,
            self.noise,
        )


def _interpolation_matrix(n: int, m: int) -> np.ndarray:
    """``(n, m)`` bilinear weights from m cell centres to n pixels (clamped at the ends)."""
    w = np.zeros((n, m), np.float32)
    if m == 1:
        w[:, 0] = 1.0
        return w
    centres = (np.arange(m) + 0.5) * n / m - 0.5
    x = np.arange(n)
    j = np.clip(np.searchsorted(centres, x) - 1, 0, m - 2)
    t = np.clip((x - centres[j]) / (centres[j + 1] - centres[j]), 0.0, 1.0)
    w[x, j] = 1 - t
    w[x, j + 1] = t
    return w


def background_mesh(image: np.ndarray, cell: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """(μ, σ) meshes ``(rows // cell, cols // cell)`` (steps 1–2 of the module docstring)."""
    h, w = image.shape
    gy, gx = max(h // cell, 1), max(w // cell, 1)
    cy, cx = h // gy, w // gx
    sub = image[: gy * cy : 2, : gx * cx : 2]
    s = sub.reshape(gy, sub.shape[0] // gy, gx, sub.shape[1] // gx).transpose(0, 2, 1, 3)
    s = s.reshape(gy, gx, -1)
    n = s.shape[-1]
    lo, mid = int(LOWER_SIGMA_QUANTILE * (n - 1)), (n - 1) // 2
    q = np.partition(s, [lo, mid], axis=-1)
    mu, sigma = q[..., mid], q[..., mid] - q[..., lo]
    if gy >= 3 and gx >= 3:
        mu = ndimage.median_filter(mu, 3, mode="nearest")
        sigma = ndimage.median_filter(sigma, 3, mode="nearest")
    return mu, sigma


def extract_real_stars(
    image: np.ndarray,
    saturation: float = np.inf,
    *,
    k_sigma: float = 4.0,
    min_pixels: int = 3,
    max_pixels: int = 5000,
    cell: int = 32,
    max_stars: int | None = None,
) -> ExtractedStars:
    """Stars of a real frame (module docstring), brightest first.

    Args:
        image: ``(rows, cols)`` frame [ADU], any real dtype.
        saturation: level at and above which a pixel is saturated [ADU].
        k_sigma: detection threshold in local σ. min_pixels, max_pixels: cluster size limits.
        cell: background mesh cell [px]. max_stars: keep at most this many (brightest).

    Raises:
        ValueError: not a 2-D frame at least ``cell`` pixels on each side, non-finite
            pixels, or bad parameters.
    """
    a = np.asarray(image)
    if a.ndim != 2 or min(a.shape) < cell:
        raise ValueError(
            f"image must be (rows, cols) with at least {cell} pixels per side, got shape {a.shape}"
        )
    if not (k_sigma > 0 and 1 <= min_pixels <= max_pixels and cell >= 4):
        raise ValueError("need k_sigma > 0, 1 <= min_pixels <= max_pixels and cell >= 4")
    a = a.astype(np.float32)
    if not np.all(np.isfinite(a)):
        raise ValueError("image has non-finite pixels")
    h, w = a.shape
    mu, sigma = background_mesh(a, cell)
    wy, wx = _interpolation_matrix(h, mu.shape[0]), _interpolation_matrix(w, mu.shape[1])
    # a flat frame (σ = 0 everywhere: blank or saturated) lights nothing: threshold above it
    sigma = np.maximum(sigma, np.float32(np.finfo(np.float32).eps) * np.maximum(np.abs(mu), 1))
    lit = a > wy @ (mu + k_sigma * sigma) @ wx.T
    labels, n = ndimage.label(lit, structure=np.ones((3, 3), bool))
    empty = np.zeros(0)
    if n == 0:
        return ExtractedStars(
            empty,
            empty,
            empty,
            empty,
            np.zeros(0, np.int64),
            np.zeros(0, bool),
            float(np.median(mu)),
            float(np.median(sigma)),
        )
    pix = np.flatnonzero(lit)
    lab = labels.ravel()[pix]
    rows, cols = np.divmod(pix, w)
    value = a.ravel()[pix]
    v = value - (wy[rows] * (wx[cols] @ mu.T)).sum(axis=1)  # background at each lit pixel
    count = np.bincount(lab, minlength=n + 1)[1:]
    flux = np.bincount(lab, weights=v, minlength=n + 1)[1:]  # Eq. 3.3
    sx = np.bincount(lab, weights=v * cols, minlength=n + 1)[1:]  # Eq. 3.4
    sy = np.bincount(lab, weights=v * rows, minlength=n + 1)[1:]  # Eq. 3.5
    peak = np.full(n + 1, -np.inf)
    np.maximum.at(peak, lab, value)
    peak = peak[1:]
    good = (count >= min_pixels) & (count <= max_pixels) & (flux > 0)
    idx = np.flatnonzero(good)
    idx = idx[np.argsort(-flux[idx], kind="stable")]
    if max_stars is not None:
        idx = idx[:max_stars]
    return ExtractedStars(
        x=sx[idx] / flux[idx],
        y=sy[idx] / flux[idx],
        flux=flux[idx],  # Eq. 3.6–3.7
        peak=peak[idx],
        n_pixels=count[idx],
        saturated=peak[idx] >= saturation,
        background=float(np.median(mu)),
        noise=float(np.median(sigma)),
    )


def thesis_stars(
    image: np.ndarray, saturation: float = np.inf, *, k_sigma: float = 5.0, max_stars: int = 256
) -> ExtractedStars:
    """The §3.6.3 extractor (``sensor.extract_stars``: 32 × 34 background samples less the 64
    brightest, μ + 5σ, clusters of 3–200 pixels) as ``ExtractedStars``, brightest first."""
    from ..sensor.processing import extract_stars

    st = extract_stars(np.asarray(image, np.float64), max_stars=max_stars, k_sigma=k_sigma)
    keep = np.asarray(st.mask)
    flux = np.asarray(st.brightness)[keep]
    order = np.argsort(-flux, kind="stable")
    b_r = float(np.asarray(st.background.mean))
    peak = (np.asarray(st.peak)[keep] + b_r)[order]
    return ExtractedStars(
        np.asarray(st.x)[keep][order],
        np.asarray(st.y)[keep][order],
        flux[order],
        peak,
        np.asarray(st.n_pixels)[keep][order],
        peak >= saturation,
        b_r,
        float(np.asarray(st.background.std)),
    )


__all__ = ["ExtractedStars", "background_mesh", "extract_real_stars", "thesis_stars"]
