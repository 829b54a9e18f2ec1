"""Refinement: least squares over attitude, focal length and radial distortion on all matched
stars (Levenberg–Marquardt, optimistix).

Parameters: a small rotation φ (3,) applied to the hypothesis attitude A₀ as A = R(φ) A₀, R(φ)
= exp(−[φ]×) (to first order I − [φ]×), the focal length as f = f₀·e^λ, and k₁ (k₂ too with
``fit_k2``); the principal point stays at the image centre (over ≲ 15° fields it is degenerate
with the attitude). Residual of matched star m: the tracker-frame ray of its centroid minus the
predicted ray R A₀ r_m (3 components, radians; the one along the ray is second order). Stars
are padded to a fixed count with zero weight so that one compiled solver serves every frame.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from ..attitude import rotation_matrix
from ..projection import CameraGeometry, pixel_to_vector

ARCSEC = jnp.pi / (180 * 3600)


class Refined(eqx.Module):
    """Refined attitude ``(3, 3)``, focal length [px], k1, k2; per-axis residuals of each
    star ``(n, 2)`` [rad] (tracker x, y) and the weighted RMS per axis and total [″]."""

    attitude: Float[Array, "3 3"]
    focal_px: Float[Array, ""]
    k1: Float[Array, ""]
    k2: Float[Array, ""]
    residuals: Float[Array, "n 2"]
    rmse_xy_arcsec: Float[Array, "2"]
    rmse_arcsec: Float[Array, ""]


def rotation(phi: Float[ArrayLike, "3"]) -> Float[Array, "3 3"]:
    """exp(−[φ]×) (``attitude.rotation_matrix`` of −φ)."""
    return rotation_matrix(-phi)


def _model(params, width, height, f0):
    phi, lam, k1, k2 = params
    return rotation(phi), CameraGeometry(width, height, f0 * jnp.exp(lam), k1=k1, k2=k2)


@functools.partial(jax.jit, static_argnames=("width", "height", "fit_k1", "fit_k2"))
def refine(
    attitude: Float[ArrayLike, "3 3"],
    focal_px: Array,
    xy: Float[ArrayLike, "n 2"],
    catalog_vectors: Float[ArrayLike, "n 3"],
    weights: Float[ArrayLike, " n"],
    *,
    width: int,
    height: int,
    fit_k1: bool = True,
    fit_k2: bool = False,
) -> Refined:
    """Least-squares refinement (module docstring) of matched stars ``xy`` ↔ ``catalog_vectors``
    (weight 0: padding)."""
    w = jnp.sqrt(weights)[:, None]

    def residual(params, _):
        phi, lam, k1, k2 = params
        k1 = k1 if fit_k1 else jnp.zeros_like(k1)
        k2 = k2 if fit_k2 else jnp.zeros_like(k2)
        rot, g = _model((phi, lam, k1, k2), width, height, focal_px)
        pred = catalog_vectors @ (rot @ attitude).T
        return (pixel_to_vector(g, xy) - pred) * w

    zero = jnp.zeros(())
    init = (jnp.zeros(3), zero, zero, zero)
    solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-11)
    sol = optx.least_squares(residual, solver, init, max_steps=30, throw=False)
    phi, lam, k1, k2 = sol.value
    k1 = k1 if fit_k1 else zero
    k2 = k2 if fit_k2 else zero
    rot, g = _model((phi, lam, k1, k2), width, height, focal_px)
    att = rot @ attitude
    # per-axis residuals on the tracker's x and y axes (small angles)
    d = pixel_to_vector(g, xy) - catalog_vectors @ att.T
    res = d[:, :2]
    wsum = jnp.maximum(jnp.sum(weights), 1.0)
    rmse_xy = jnp.sqrt(jnp.sum(weights[:, None] * res * res, axis=0) / wsum) / ARCSEC
    return Refined(att, g.focal_px, g.k1, g.k2, res, rmse_xy, jnp.sqrt(jnp.sum(rmse_xy**2)))


def pad(n_max: int, xy, vectors, weights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pad matched stars to ``n_max`` rows (weight 0, ray +z); keeps the first ``n_max``."""
    n = min(len(xy), n_max)
    out_xy = np.zeros((n_max, 2))
    out_v = np.tile([0.0, 0.0, 1.0], (n_max, 1))
    out_w = np.zeros(n_max)
    out_xy[:n], out_v[:n], out_w[:n] = xy[:n], vectors[:n], weights[:n]
    return out_xy, out_v, out_w


__all__ = ["Refined", "pad", "refine", "rotation"]
