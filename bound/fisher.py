"""Per-star centroid Fisher information for the ideal spherical star tracker (§7.2.7–7.2.9).

A star is a diluted black body (Eq. 7.1): E_λ = C M_e,λ(T, λ). The tracker of diameter D collects
every photon for an exposure t; per photon of wavelength λ the centroid information along any
axis is π²D²/λ² (Eq. 7.14, Lindegren 2013), so the information is the photon-weighted integral

    F = ∫ π²D²/λ² n_ph,λ dλ,   n_ph,λ = E_λ λ/(hc) · πD²/4 · t                (Eq. 7.12, 7.17)

which for a black body is F = 12 ζ(5) π⁴ k⁵/(h⁵c⁴) · D⁴ t · C T⁵ (Eq. 7.19). All functions are
elementwise in their array arguments (jit/vmap-able), float64, SI units: F in rad⁻². Physical
arguments may be astropy Quantities (converted to the documented unit; results are plain).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from photometry import Passband
from photometry.constants import BOLTZMANN, PLANCK, SPEED_OF_LIGHT, ZETA_5
from photometry.planck import photon_exitance
from photometry.precision import require_x64
from photometry.units import NumberLike, plain_value, value_in

ZETA_3 = 1.2020569031595942
# 12 ζ(5) π⁴ k⁵ / (h⁵ c⁴) [s⁻¹ m⁻⁴ K⁻⁵] (Eq. 7.19)
FISHER_CONSTANT = 12.0 * ZETA_5 * jnp.pi**4 * BOLTZMANN**5 / (PLANCK**5 * SPEED_OF_LIGHT**4)


def centroid_fisher(
    temperature: NumberLike,
    dilution: NumberLike,
    diameter: float | ArrayLike,
    exposure: float | ArrayLike,
) -> Float[Array, "..."]:
    """Centroid Fisher information F_i = 1/σ²_min,i [rad⁻²] of black-body stars (Eq. 7.19),
    broadcast shape of the arguments.

    Args:
        temperature: black-body temperature T [K] (or a temperature Quantity).
        dilution: geometric dilution factor C (Eq. 7.9), dimensionless.
        diameter: tracker (aperture) diameter D [m] (or a length Quantity).
        exposure: integration time t [s] (or a time Quantity).
    """
    temperature, dilution, diameter, exposure = _si(temperature, dilution, diameter, exposure)
    t = jnp.asarray(temperature)
    return FISHER_CONSTANT * jnp.asarray(diameter) ** 4 * exposure * dilution * t**5


def _si(temperature, dilution, diameter, exposure) -> tuple:
    """(T [K], C, D [m], t [s]) with Quantities converted; plain values unchanged."""
    require_x64("bound's Fisher information")
    return (
        value_in(temperature, "K", "temperature"),
        plain_value(dilution, "dilution"),
        value_in(diameter, "m", "diameter"),
        value_in(exposure, "s", "exposure"),
    )


def expected_photons(
    temperature: NumberLike,
    dilution: NumberLike,
    diameter: float | ArrayLike,
    exposure: float | ArrayLike,
) -> Float[Array, "..."]:
    """Expected number of detected photons ι = ∫ n_ph,λ dλ = C t π² D² c ζ(3) (kT/hc)³.

    Eq. 7.12 integrated over all wavelengths; arguments as ``centroid_fisher``.
    """
    temperature, dilution, diameter, exposure = _si(temperature, dilution, diameter, exposure)
    kt_hc = BOLTZMANN * jnp.asarray(temperature) / (PLANCK * SPEED_OF_LIGHT)
    return (
        dilution
        * exposure
        * jnp.pi**2
        * jnp.asarray(diameter) ** 2
        * SPEED_OF_LIGHT
        * ZETA_3
        * kt_hc**3
    )


def centroid_fisher_spectrum(
    wavelength: Float[ArrayLike, " n"],
    irradiance: Float[ArrayLike, "... n"],
    diameter: float | ArrayLike,
    exposure: float | ArrayLike,
    detection: Float[ArrayLike, "... n"] | None = None,
) -> Float[Array, "..."]:
    """Centroid Fisher information from a tabulated spectrum by numeric integration (Eq. 7.17).

    F = π³ D⁴ t / (4hc) ∫ E_λ(λ) q(λ) / λ dλ (trapezoid rule on the given grid), where q is the
    probability that a photon is detected (1: the ideal tracker; a passband's photon response for
    a band-limited detector).

    Args:
        wavelength: λ [m], shape ``(n,)``, increasing.
        irradiance: E_λ [W m⁻² m⁻¹] at the tracker, shape ``(..., n)``.
        diameter, exposure: D [m], t [s].
        detection: optional photon detection probability q(λ) ∈ [0, 1], shape ``(..., n)``.

    Each may be a Quantity of its physical type (irradiance per unit wavelength, e.g.
    erg s⁻¹ cm⁻² Å⁻¹; per unit frequency is refused).
    """
    wavelength = value_in(wavelength, "m", "wavelength")
    irradiance = value_in(irradiance, "W m-3", "irradiance")
    diameter, exposure = value_in(diameter, "m", "diameter"), value_in(exposure, "s", "exposure")
    detection = None if detection is None else plain_value(detection, "detection")
    wl = jnp.asarray(wavelength)
    integrand = jnp.asarray(irradiance) / wl
    if detection is not None:
        integrand = integrand * detection
    scale = jnp.pi**3 * jnp.asarray(diameter) ** 4 * exposure / (4.0 * PLANCK * SPEED_OF_LIGHT)
    return scale * jnp.trapezoid(integrand, wl, axis=-1)


def centroid_fisher_band(
    temperature: NumberLike,
    dilution: NumberLike,
    diameter: float | ArrayLike,
    exposure: float | ArrayLike,
    band: Passband,
    efficiency: float = 1.0,
) -> Float[Array, "..."]:
    """Fisher information [rad⁻²] when only photons inside ``band`` are detected; arguments as
    ``centroid_fisher``.

    The detection probability is ``efficiency`` × the band's photon response (peak 1), so
    F = ∫ q(λ) π²D²/λ² n_ph,λ dλ; Gauss–Legendre on the band's pchip knots (exact for the
    pchip pieces). Never exceeds ``centroid_fisher`` for ``efficiency`` ≤ 1.
    """
    temperature, dilution, diameter, exposure = _si(temperature, dilution, diameter, exposure)
    nodes, weights = band.quadrature(order=3)  # weights fold in the energy response R_E
    # photon response q = R_E / λ, normalised to peak 1 on the knots
    q_scale = jnp.max(band.response / band.wavelength)
    t = jnp.asarray(temperature)[..., None]
    n_ph = photon_exitance(nodes, t)  # per unit C: photons s⁻¹ m⁻² m⁻¹ (Eq. 7.11)
    per_star = jnp.sum(weights / nodes / q_scale * n_ph / nodes**2, axis=-1)
    return (
        efficiency
        * jnp.pi**3
        * jnp.asarray(diameter) ** 4
        * exposure
        / 4.0
        * jnp.asarray(dilution)
        * per_star
    )
