"""Catalogue errors → uncertainty of θ_rms,min, by autodiff (§7.4 c).

θ depends on every star's magnitude m_i (through C, Eq. 7.9) and colour CI_i (through T, the
root find of §7.2.5, differentiated implicitly). To first order, with independent errors,

    σ_θ² = Σ_i (∂θ/∂m_i)² σ_m,i² + (∂θ/∂CI_i)² σ_CI,i²

and one reverse-mode pass gives all 2N partial derivatives. Colours clamped at the temperature
limits have ∂θ/∂CI = 0.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

import photometry as ph
from photometry.synthetic import as_system
from photometry.units import SkyCoordLike, plain_value, value_in
from photometry.units import unit_vectors as as_unit_vectors

from .attitude import attitude_fisher, theta_rms
from .catalogs import StarModel, _relation
from .fisher import centroid_fisher


def theta_with_uncertainty(
    unit_vectors: Float[ArrayLike, "n 3"] | SkyCoordLike,
    magnitude: Float[ArrayLike, " n"],
    colour: Float[ArrayLike, " n"],
    sigma_magnitude: Float[ArrayLike, " n"],
    sigma_colour: Float[ArrayLike, " n"],
    model: StarModel = StarModel(),
    diameter: float | ArrayLike = 1.0,
    exposure: float | ArrayLike = 1.0,
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """θ_rms,min [rad], its 1-σ uncertainty [rad], and ∂θ/∂m, ∂θ/∂CI [rad/mag] per star.

    Stars: unit vectors ``(n, 3)`` or a ``SkyCoord``; magnitudes, colours and their errors
    [mag], shape ``(n,)`` (``u.mag`` Quantities accepted); D [m], t [s] (or Quantities). All
    inputs must be finite (select usable stars first); ``model.colour`` must not be None.
    """
    unit_vectors = as_unit_vectors(unit_vectors)
    diameter, exposure = value_in(diameter, "m", "diameter"), value_in(exposure, "s", "exposure")
    magnitude, colour, sigma_magnitude, sigma_colour = (
        plain_value(a, n)
        for a, n in (
            (magnitude, "magnitude"),
            (colour, "colour"),
            (sigma_magnitude, "sigma_magnitude"),
            (sigma_colour, "sigma_colour"),
        )
    )
    if model.colour is None:
        raise ValueError("uncertainty propagation needs a colour index (model.colour)")
    arrays = [
        np.asarray(a, dtype=float) for a in (magnitude, colour, sigma_magnitude, sigma_colour)
    ]
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ValueError("magnitudes, colours and their errors must all be finite")
    rel = _relation(model)
    system = as_system((model.magnitude,))
    r = jnp.asarray(unit_vectors)

    def theta(mag, ci):
        t = rel.temperature(ci)
        m_bb = ph.system_magnitudes(system, t)[..., 0]
        c = 10.0 ** (0.4 * (m_bb - mag))  # Eq. 7.9
        return theta_rms(attitude_fisher(r, centroid_fisher(t, c, diameter, exposure)))

    mag, ci, s_mag, s_ci = (jnp.asarray(a) for a in arrays)
    value, (g_mag, g_ci) = jax.value_and_grad(theta, argnums=(0, 1))(mag, ci)
    sigma = jnp.sqrt(jnp.sum((g_mag * s_mag) ** 2) + jnp.sum((g_ci * s_ci) ** 2))
    return float(value), float(sigma), np.asarray(g_mag), np.asarray(g_ci)
