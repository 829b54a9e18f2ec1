"""Attitude Fisher matrix, covariance, θ_rms,min and the G constant (§7.2.10–7.2.11).

    F = Σ_i F_i (I₃ − r_i r_iᵀ)                                               (Eq. 7.21)
    P = F⁻¹,  θ²_rms,min = tr P                                               (Eq. 7.20, 7.22)
    θ_rms,min = G D⁻² t^−½,
    G = sqrt( h⁵c⁴ / (12 ζ(5) π⁴ k⁵) · tr[(Σ C_i T_i⁵ (I₃ − r_i r_iᵀ))⁻¹] )     (Eq. 7.23–7.24)

A Fisher matrix of rank < 3 (no stars, one star, all stars on one line of sight) gives
θ = +inf: attitude is unobservable about some axis, and that is the defined result.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from photometry.units import NumberLike, SkyCoordLike, value_in
from photometry.units import unit_vectors as as_unit_vectors

from .fisher import FISHER_CONSTANT


def attitude_fisher(
    unit_vectors: Float[ArrayLike, "n 3"] | SkyCoordLike,
    fisher: Float[ArrayLike, " n"],
    mask: ArrayLike | None = None,
) -> Float[Array, "3 3"]:
    """F = Σ F_i (I₃ − r_i r_iᵀ) [rad⁻²] (Eq. 7.21).

    Args:
        unit_vectors: true star directions r_i, unit vectors of shape ``(n, 3)`` or a ``SkyCoord``.
        fisher: per-star centroid information F_i [rad⁻²] (or a Quantity in angle⁻²), shape
            ``(n,)``; NaN entries must be masked out (they would poison the sum).
        mask: optional boolean ``(n,)``; False rows are ignored.
    """
    r = jnp.asarray(as_unit_vectors(unit_vectors))
    f = jnp.asarray(value_in(fisher, "rad-2", "fisher"))
    if mask is not None:
        f = jnp.where(mask, f, 0.0)
    outer = jnp.einsum("n,ni,nj->ij", f, r, r)
    return jnp.sum(f) * jnp.eye(3, dtype=outer.dtype) - outer


def trace_of_covariance(fisher_matrix: Float[ArrayLike, "... 3 3"]) -> Float[Array, "..."]:
    """tr P = tr F⁻¹ [rad²] (Eq. 7.20, 7.22); +inf when F is singular to rounding."""
    eig = jnp.linalg.eigvalsh(jnp.asarray(fisher_matrix))
    tiny = 1e-12 * jnp.max(jnp.abs(eig), axis=-1, keepdims=True)
    return jnp.where(jnp.all(eig > tiny, axis=-1), jnp.sum(1.0 / eig, axis=-1), jnp.inf)


def theta_rms(fisher_matrix: Float[ArrayLike, "... 3 3"]) -> Float[Array, "..."]:
    """θ_rms,min = sqrt(tr F⁻¹) [rad] (Eq. 7.22)."""
    return jnp.sqrt(trace_of_covariance(fisher_matrix))


def g_constant(
    unit_vectors: Float[ArrayLike, "n 3"] | SkyCoordLike,
    temperature: NumberLike,
    dilution: NumberLike,
    mask: ArrayLike | None = None,
) -> Float[Array, ""]:
    """G [rad m² s^½] of Eq. 7.24 for black-body stars (T_i [K] or a temperature Quantity,
    C_i), shape ``(n,)``, at directions r_i (unit vectors ``(n, 3)`` or a ``SkyCoord``)."""
    temperature = value_in(temperature, "K", "temperature")
    weights = jnp.asarray(dilution) * jnp.asarray(temperature) ** 5
    matrix = attitude_fisher(unit_vectors, weights, mask)
    return jnp.sqrt(trace_of_covariance(matrix) / FISHER_CONSTANT)


def theta_from_g(g: ArrayLike, diameter: NumberLike, exposure: NumberLike) -> Array:
    """θ_rms,min = G D⁻² t^−½ [rad] (Eq. 7.23); G [rad m² s^½], D [m], t [s] (or length and
    time Quantities)."""
    diameter, exposure = value_in(diameter, "m", "diameter"), value_in(exposure, "s", "exposure")
    return jnp.asarray(g) / jnp.asarray(diameter) ** 2 / jnp.sqrt(exposure)
