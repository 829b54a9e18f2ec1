"""Stellar aberration of catalogue directions for a moving observer (thesis app. B.1.1).

``aberrate`` turns catalogue (barycentric) unit vectors into the apparent directions seen by an
observer moving with velocity v relative to the catalogue origin: a catalogue "distorted" for
aberration, the thesis' most accurate way of correcting it (app. B.1.1). Table B.1 sizes the
effect: up to 26.18″ for the 38.06 km/s of a low Earth orbit, and at most 0.00083″ between the
first-order Eq. (B.1) and the exact Eq. (B.2) at that speed.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

SPEED_OF_LIGHT = 299_792_458.0  # c [m/s], exact (app. B.1.1)


def aberrate(
    unit_vectors: Float[ArrayLike, "... 3"],
    velocity_m_s: Float[ArrayLike, "... 3"],
    exact: bool = True,
) -> Float[Array, "... 3"]:
    """Apparent directions R′ of catalogue directions R for an observer moving at v.

    ``exact=True`` is Rindler's relativistic aberration, Eq. (B.2),
    tan(θ′/2) = √((c − v)/(c + v)) · tan(θ/2), with θ (θ′) the angle between v and the true
    (apparent) direction, written in vector form (as in IAU SOFA ``iauAb``, without its solar
    potential term):

        R′ = (R/γ + (1 + (R·β)/(1 + 1/γ)) β) / (1 + R·β),   β = v/c, 1/γ = √(1 − β²),

    whose components along and across v are cos θ′ = (cos θ + β)/(1 + β cos θ) and
    sin θ′ = sin θ / (γ(1 + β cos θ)), i.e. Eq. (B.2). ``exact=False`` is the first-order
    classical Eq. (B.1), R′ = (R + v/c)/‖R + v/c‖; the two differ by (β²/4) sin 2θ at most
    (0.00083″ at 38.06 km/s, Table B.1). Both are computed unnormalised and then scaled to unit
    length (so the scalar 1 + R·β never needs dividing out).

    Args:
        unit_vectors: catalogue directions R, float64 unit vectors ``(..., 3)``.
        velocity_m_s: observer velocity relative to the catalogue origin [m/s], ``(3,)`` or
            broadcastable against ``unit_vectors``; its speed must be below c.
        exact: Eq. (B.2) (default) or Eq. (B.1). Static under ``jax.jit``.

    Returns:
        Apparent unit vectors R′, shape of the broadcast inputs, jax float64 array.
    """
    r = jnp.asarray(unit_vectors, dtype=jnp.float64)
    beta = jnp.asarray(velocity_m_s, dtype=jnp.float64) / SPEED_OF_LIGHT
    if exact:
        inv_gamma = jnp.sqrt(1.0 - jnp.sum(beta * beta, axis=-1, keepdims=True))
        r_dot_beta = jnp.sum(r * beta, axis=-1, keepdims=True)
        apparent = inv_gamma * r + (1.0 + r_dot_beta / (1.0 + inv_gamma)) * beta
    else:
        apparent = r + beta
    return apparent / jnp.linalg.norm(apparent, axis=-1, keepdims=True)
