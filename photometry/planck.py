"""Black-body spectral exitance (Eq. 7.2) and photon exitance (Eq. 7.11)."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .constants import BOLTZMANN, PLANCK, SPEED_OF_LIGHT
from .units import value_in


def _bose_einstein(wavelength: ArrayLike, temperature: ArrayLike) -> Array:
    """1 / (exp(hc / λkT) − 1); expm1 keeps precision in the Rayleigh–Jeans limit, and for
    hc/λkT > 709 (λT < 2e-5 m K, far outside stellar use) it gives 0 exactly, not NaN."""
    x = PLANCK * SPEED_OF_LIGHT / (jnp.asarray(wavelength) * BOLTZMANN * temperature)
    return 1.0 / jnp.expm1(x)


def spectral_exitance(wavelength: ArrayLike, temperature: ArrayLike) -> Float[Array, "..."]:
    """Spectral radiant exitance of a black body, M_e,λ(T, λ) [W m⁻² m⁻¹] (Eq. 7.2).

    Args:
        wavelength: λ [m] or a length Quantity, broadcastable against ``temperature``.
        temperature: T [K] or a temperature Quantity.

    Returns:
        2πhc²/λ⁵ / (exp(hc/λkT) − 1) [W m⁻² m⁻¹] as a plain array, broadcast shape of the
        inputs. Non-positive or NaN temperatures give NaN (callers validate at the edge).
    """
    wavelength = jnp.asarray(value_in(wavelength, "m", "wavelength"))
    temperature = value_in(temperature, "K", "temperature")
    t = jnp.where(temperature > 0, temperature, jnp.nan)
    return 2.0 * jnp.pi * PLANCK * SPEED_OF_LIGHT**2 / wavelength**5 * _bose_einstein(wavelength, t)


def photon_exitance(wavelength: ArrayLike, temperature: ArrayLike) -> Float[Array, "..."]:
    """Spectral photon exitance of a black body [photons s⁻¹ m⁻² m⁻¹] (Eq. 7.11 with C = 1).

    M_e,λ / (hc/λ) = 2πc/λ⁴ / (exp(hc/λkT) − 1); multiply by the dilution factor C (Eq. 7.9)
    for the photon flux density received from a star. Units of the arguments as
    ``spectral_exitance`` (plain [m], [K] or Quantities).
    """
    wavelength = jnp.asarray(value_in(wavelength, "m", "wavelength"))
    temperature = value_in(temperature, "K", "temperature")
    t = jnp.where(temperature > 0, temperature, jnp.nan)
    return 2.0 * jnp.pi * SPEED_OF_LIGHT / wavelength**4 * _bose_einstein(wavelength, t)
