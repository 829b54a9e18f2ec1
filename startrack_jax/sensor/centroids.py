"""Centroids in a fixed window, and the Cramér–Rao bound of a pixelated PSF's centroid.

- ``window_centroid``: §4.4 centre of mass over a fixed 3 × 3 (or ``size``) window;
- ``pixelated_centroid_fisher`` / ``pixelated_centroid_crb``: Cramér–Rao bound for the centroid
  of a pixelated Gaussian PSF under shot noise (not in the thesis; its §7.2.9 bound is the
  diffraction limit, ``bound.centroid_fisher``).

Pixel convention as ``processing``: pixel ``(i, j)`` has its centre at ``x = j, y = i``.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import erf
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .processing import _as_image

__all__ = [
    "WindowCentroids",
    "pixelated_centroid_crb",
    "pixelated_centroid_fisher",
    "window_centroid",
]


class WindowCentroids(NamedTuple):
    """``window_centroid`` output, leading shape ``(...)`` of the guesses.

    Attributes:
        x, y: centre of mass over the window [pixels].
        brightness: Σ (b_i − background) over the window [ADU].
        centre_x, centre_y: the window's central pixel (column, row).
        inside: the window lies wholly inside the image (else it was clipped to the edge
            and the centroid is not the centred one).
    """

    x: Float[Array, "..."]
    y: Float[Array, "..."]
    brightness: Float[Array, "..."]
    centre_x: Int[Array, "..."]
    centre_y: Int[Array, "..."]
    inside: Bool[Array, "..."]


def window_centroid(
    image: ArrayLike,  # (rows, cols) and guesses (..., 2): checked in the body (Raises)
    guesses: ArrayLike,
    size: int = 3,
    background: float | ArrayLike = 0.0,
    recentre: bool = False,
) -> WindowCentroids:
    """§4.4 centroid: centre of mass over a ``size × size`` window around each guess.

    The window is centred on the pixel containing the guess ``(x, y)`` (the true position in
    the thesis' simulations); with ``recentre`` it is moved once to the brightest pixel of that
    first window ("in a real application … centred on the brightest pixel", §4.4). All pixels of
    the window count (no threshold), with ``background`` subtracted first (Eq. 3.3–3.7 over the
    window). A window reaching past the edge is shifted inside and flagged ``inside = False``.

    Args:
        image: ``(rows, cols)`` [ADU]; for a batch of frames, vmap this function.
        guesses: ``(..., 2)`` positions (x = column, y = row) [pixels].
        size: odd window size (static), 3 in the thesis, ``<= min(rows, cols)``.
        background: value subtracted from every pixel [ADU] (scalar or broadcastable to
            the guesses' leading shape).
        recentre: recentre on the window's brightest pixel before the centroid.

    Raises:
        ValueError: image not 2-D or empty, guesses without a trailing axis of 2, even or
            too large ``size``.
    """
    image = _as_image(image)
    if image.ndim != 2:
        raise ValueError(
            f"window_centroid takes one (rows, cols) image (vmap for a batch), "
            f"got shape {image.shape}"
        )
    guesses = jnp.asarray(guesses, jnp.float64)
    if guesses.ndim < 1 or guesses.shape[-1] != 2:
        raise ValueError(f"guesses must be (..., 2) positions (x, y), got {guesses.shape}")
    if size < 1 or size % 2 == 0 or size > min(image.shape):
        raise ValueError(f"size must be odd and <= {min(image.shape)}, got {size}")
    bkg = jnp.broadcast_to(jnp.asarray(background, jnp.float64), guesses.shape[:-1])
    return _window(image, guesses, bkg, int(size), bool(recentre))


@functools.partial(jax.jit, static_argnums=(3, 4))
def _window(image: Array, guesses: Array, bkg: Array, size: int, recentre: bool):
    h, w = image.shape
    half = size // 2
    d = jnp.arange(-half, half + 1)
    cx = jnp.round(guesses[..., 0]).astype(jnp.int32)
    cy = jnp.round(guesses[..., 1]).astype(jnp.int32)

    def clip(cx, cy):
        return jnp.clip(cx, half, w - 1 - half), jnp.clip(cy, half, h - 1 - half)

    def patch(cx, cy):  # (..., size, size), rows then columns
        return image[(cy[..., None] + d)[..., :, None], (cx[..., None] + d)[..., None, :]]

    ccx, ccy = clip(cx, cy)
    if recentre:
        p = patch(ccx, ccy).reshape(*ccx.shape, -1)
        k = jnp.argmax(p, axis=-1)
        cx, cy = ccx + k % size - half, ccy + k // size - half
        ccx, ccy = clip(cx, cy)
    inside = (ccx == cx) & (ccy == cy)
    v = patch(ccx, ccy) - bkg[..., None, None]
    b = jnp.sum(v, axis=(-2, -1))  # Eq. 3.3
    xs = jnp.sum(v * (ccx[..., None, None] + d[None, :]), axis=(-2, -1))  # Eq. 3.4
    ys = jnp.sum(v * (ccy[..., None, None] + d[:, None]), axis=(-2, -1))  # Eq. 3.5
    return WindowCentroids(xs / b, ys / b, b, ccx, ccy, inside)  # Eq. 3.6, 3.7


# --------------------------------------------------------------------------- CRB


def pixelated_centroid_fisher(
    flux: float | ArrayLike,
    sigma_psf: float,
    x0: float | ArrayLike = 0.0,
    y0: float | ArrayLike = 0.0,
    background: float | ArrayLike = 0.0,
    half_width: int | None = None,
) -> Float[Array, "... 2 2"]:
    """Fisher information of (x0, y0) for a pixelated Gaussian PSF with Poisson noise only.

    Pixel (i, j) (centre x = j, y = i, unit square) expects
    μ_ij = N·P_x(j)·P_y(i) + b, with P_x(j) = ½[erf((j + ½ − x0)/(√2 σ)) − erf((j − ½ − x0)/(√2 σ))]
    (the Gaussian integrated over the pixel), and for independent Poisson pixels
    F = Σ_ij ∇μ_ij ∇μ_ijᵀ / μ_ij, where
    ∂P_x/∂x0 = [φ((j − ½ − x0)/σ) − φ((j + ½ − x0)/σ)]/σ (φ the standard normal density).
    The sum runs over ``(2·half_width + 1)²`` pixels centred on the pixel containing the star.

    Args:
        flux: expected detected signal N of the star [electrons] (Poisson: electrons, not ADU).
        sigma_psf: PSF standard deviation per axis [pixels].
        x0, y0: star position [pixels]; broadcast with ``flux`` and ``background``.
        background: expected background per pixel b [electrons] (sky, dark current), Poisson.
        half_width: pixels on each side (static); default ⌈6σ⌉ + 1 (needs a concrete σ).

    Returns:
        ``(..., 2, 2)`` Fisher matrix [pixel⁻²] (order x, y).
    """
    if half_width is None:
        half_width = int(math.ceil(6.0 * float(sigma_psf))) + 1
    flux, x0, y0, background = jnp.broadcast_arrays(
        *(jnp.asarray(a, jnp.float64) for a in (flux, x0, y0, background))
    )
    return _fisher(flux, jnp.float64(sigma_psf), x0, y0, background, int(half_width))


@functools.partial(jax.jit, static_argnums=5)
def _fisher(flux, sigma, x0, y0, bkg, half_width):
    k = jnp.arange(-half_width, half_width + 1, dtype=jnp.float64)

    def axis(c):  # pixel probabilities and their derivatives along one axis, (..., K)
        centre = jnp.round(c)[..., None] + k
        lo, hi = (centre - 0.5 - c[..., None]) / sigma, (centre + 0.5 - c[..., None]) / sigma
        p = 0.5 * (erf(hi / math.sqrt(2)) - erf(lo / math.sqrt(2)))
        phi = lambda z: jnp.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)  # noqa: E731
        return p, (phi(lo) - phi(hi)) / sigma

    px, dpx = axis(x0)
    py, dpy = axis(y0)
    mu = flux[..., None, None] * py[..., :, None] * px[..., None, :] + bkg[..., None, None]
    gx = flux[..., None, None] * py[..., :, None] * dpx[..., None, :]
    gy = flux[..., None, None] * dpy[..., :, None] * px[..., None, :]
    inv = jnp.where(mu > 0, 1.0 / jnp.where(mu > 0, mu, 1.0), 0.0)
    f = lambda a, b: jnp.sum(a * b * inv, axis=(-2, -1))  # noqa: E731
    fxx, fxy, fyy = f(gx, gx), f(gx, gy), f(gy, gy)
    return jnp.stack([jnp.stack([fxx, fxy], -1), jnp.stack([fxy, fyy], -1)], -2)


def pixelated_centroid_crb(
    flux: float | ArrayLike,
    sigma_psf: float,
    x0: float | ArrayLike = 0.0,
    y0: float | ArrayLike = 0.0,
    background: float | ArrayLike = 0.0,
    half_width: int | None = None,
) -> tuple[Array, Array]:
    """Cramér–Rao lower bound on the per-axis centroid error of a pixelated Gaussian PSF.

    σ_x ≥ √[(F⁻¹)_xx], σ_y ≥ √[(F⁻¹)_yy] for any unbiased estimator, F from
    ``pixelated_centroid_fisher`` (same arguments) [pixels]. Limits: for σ_psf ≫ 1 pixel and no
    background, σ_x → σ_psf/√N (the continuous Gaussian); pixelation raises it, most for a star
    at a pixel centre when σ_psf ≲ 0.5 pixel; background raises it further.
    """
    f = pixelated_centroid_fisher(flux, sigma_psf, x0, y0, background, half_width)
    cov = jnp.linalg.inv(f)
    return jnp.sqrt(cov[..., 0, 0]), jnp.sqrt(cov[..., 1, 1])
