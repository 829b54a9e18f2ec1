"""Synthetic photometry: Vega zero points and black-body magnitudes (Eq. 7.3–7.8, C.2–C.4).

The magnitude of a black body of temperature T seen from its surface in band X is

    m_BB,X(T) = −2.5 log10(φ_BB,X(T) / φ_REF,X)                           (Eq. 7.5–7.6)
    φ_BB,X(T) = ∫ M_e,λ(T, λ) R_X(λ) dλ                                   (Eq. 7.3–7.4)
    φ_REF,X  = 10^(0.4 m_Vega,X) ∫ E_Vega(λ) R_X(λ) dλ                    (Eq. 7.7–7.8, C.4)

``PhotometricSystem`` precomputes, for a set of bands, Gauss–Legendre nodes and weights on every
pchip interval of every band (padded to one length) and log10 φ_REF,X, so that magnitudes for any
batch of temperatures are one fused, jit-compiled array expression.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cache

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .bands import passband, registry_generation, vega_magnitude
from .passbands import Passband
from .planck import spectral_exitance
from .precision import require_x64
from .spectra import Spectrum, band_flux, reference_spectrum
from .units import NumberLike, value_in

BandsLike = Sequence[str | Passband]


class PhotometricSystem(eqx.Module):
    """A set of bands ready for black-body magnitudes.

    Attributes:
        names: band labels, in output order.
        nodes: quadrature nodes λ [m], shape ``(n_bands, m)`` (zero-weight padding).
        weights: quadrature weights × R_X(node) [m], shape ``(n_bands, m)``.
        log_reference_flux: log10 φ_REF,X [log10 W m⁻²], shape ``(n_bands,)`` (Eq. 7.7–7.8).
    """

    names: tuple[str, ...] = eqx.field(static=True)
    nodes: Float[Array, "n_bands m"]
    weights: Float[Array, "n_bands m"]
    log_reference_flux: Float[Array, " n_bands"]

    def index(self, name: str) -> int:
        """Position of band ``name`` in the system's outputs."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"band {name!r} not in system {self.names}") from None


def photometric_system(
    bands: BandsLike,
    vega_magnitudes: Mapping[str, float] | None = None,
    vega: Spectrum | None = None,
    order: int = 3,
) -> PhotometricSystem:
    """Build a ``PhotometricSystem`` from band names (see ``photometry.passband``) or Passbands.

    Args:
        bands: names (packaged or ``register_band``-ed) or ``Passband`` objects, mixed freely.
        vega_magnitudes: m_Vega,X overrides by band name; defaults are the packaged choices
            (``photometry.vega_magnitude``), 0.03 for a user band not in the registry (§C.3).
        vega: the Vega spectrum; default CALSPEC alpha_lyr_stis_008.
        order: Gauss–Legendre nodes per knot interval.

    Traceable: a system built inside ``jax.grad`` from traced responses stays differentiable.
    """
    require_x64("photometric_system")
    resolved = _resolve(bands)
    quad = [b.quadrature(order) for b in resolved]
    width = max(n.shape[0] for n, _ in quad)
    # Padding nodes sit at the band's first knot with zero weight: finite, and inert.
    nodes = jnp.stack([jnp.pad(n, (0, width - n.shape[0]), mode="edge") for n, _ in quad])
    weights = jnp.stack([jnp.pad(w, (0, width - w.shape[0])) for _, w in quad])
    log_ref = _log_reference_flux(resolved, vega_magnitudes, vega)
    return PhotometricSystem(tuple(b.name for b in resolved), nodes, weights, log_ref)


def _resolve(bands: BandsLike) -> list[Passband]:
    if isinstance(bands, str):
        raise TypeError("bands must be a sequence of band names, e.g. ('B', 'V'), not a string")
    bad = [b for b in bands if not isinstance(b, str | Passband)]
    if bad:
        raise TypeError(f"a band is a name or a Passband, got {type(bad[0]).__name__}")
    resolved = [passband(b) if isinstance(b, str) else b for b in bands]
    names = [b.name for b in resolved]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate band names {names}")
    return resolved


def _log_reference_flux(
    bands: list[Passband], vega_magnitudes: Mapping[str, float] | None, vega: Spectrum | None
) -> Float[Array, " n_bands"]:
    """log10 φ_REF,X = 0.4 m_Vega,X + log10 ∫ E_Vega R_X dλ (Eq. 7.7–7.8, C.4)."""
    overrides = dict(vega_magnitudes or {})
    vega = reference_spectrum("vega") if vega is None else vega
    m_vega = jnp.array([overrides.get(b.name, vega_magnitude(b.name)) for b in bands])
    vega_flux = jnp.stack([band_flux(vega, b) for b in bands])
    return 0.4 * m_vega + jnp.log10(vega_flux)


def system_magnitudes(
    system: PhotometricSystem, temperature: NumberLike
) -> Float[Array, "... n_bands"]:
    """Black-body surface magnitudes m_BB,X(T) for every band of ``system`` (Eq. 7.5–7.6).

    Args:
        system: the bands.
        temperature: T [K] or a temperature Quantity, any shape. A concrete T ≤ 0, infinite
            or NaN raises ``ValueError`` on the host, before compiled code runs; under a
            caller's ``jit`` (a traced T) the compiled check (``equinox.error_if``) raises at
            run time instead.

    Returns:
        magnitudes, shape ``temperature.shape + (n_bands,)``.
    """
    require_x64("system_magnitudes")
    temperature = value_in(temperature, "K", "temperature")
    check_temperature(temperature)
    return _system_magnitudes(system, temperature)


def check_temperature(temperature: object, name: str = "temperature") -> None:
    """``ValueError`` unless every entry of a concrete ``temperature`` is finite and > 0 K (a
    traced value under ``jit`` is left to the compiled check)."""
    try:
        t = np.asarray(temperature, dtype=float)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a number or array of numbers [K], got {temperature!r}"
        ) from None
    bad = ~(np.isfinite(t) & (t > 0))
    if bad.any():
        raise ValueError(
            f"{name} must be finite and > 0 K; got {t[bad].flat[0]!r} "
            f"({int(bad.sum())} of {t.size} values)"
        )


@jax.jit
def _system_magnitudes(
    system: PhotometricSystem, temperature: Float[ArrayLike, "..."]
) -> Float[Array, "... n_bands"]:
    t = jnp.asarray(temperature, dtype=system.nodes.dtype)
    t = eqx.error_if(t, ~(jnp.isfinite(t) & (t > 0)), "temperature must be finite and > 0 K")
    exitance = spectral_exitance(system.nodes, t[..., None, None])  # Eq. 7.2
    flux = jnp.sum(exitance * system.weights, axis=-1)  # Eq. 7.3–7.4
    return -2.5 * (jnp.log10(flux) - system.log_reference_flux)  # Eq. 7.5–7.6


def spectrum_magnitudes(
    spectrum: Spectrum,
    bands: BandsLike,
    vega_magnitudes: Mapping[str, float] | None = None,
    vega: Spectrum | None = None,
) -> Float[Array, " n_bands"]:
    """Synthetic magnitudes m_X of a tabulated spectrum in every band (Eq. C.2–C.4), with the
    same zero points as ``photometric_system(bands, vega_magnitudes, vega)``."""
    resolved = _resolve(bands)
    flux = jnp.stack([band_flux(spectrum, b) for b in resolved])
    return -2.5 * (jnp.log10(flux) - _log_reference_flux(resolved, vega_magnitudes, vega))


def blackbody_magnitudes(
    temperature: NumberLike, bands: PhotometricSystem | BandsLike
) -> Float[Array, "... n_bands"]:
    """Black-body surface magnitudes m_BB,X(T), shape ``[..., len(bands)]`` (Eq. 7.5–7.6).

    ``temperature``: T [K] or a temperature Quantity. ``bands``: names such as
    ``("B", "V", "I")`` (packaged or registered), Passbands (mixing allowed), or a
    ``PhotometricSystem``. One compiled call for the whole batch; systems built from names are
    cached. A concrete temperature ≤ 0 K, infinite or NaN raises ``ValueError`` before compiled
    code runs.
    """
    return system_magnitudes(as_system(bands), temperature)


def as_system(bands: PhotometricSystem | BandsLike) -> PhotometricSystem:
    """A ``PhotometricSystem`` for ``bands`` (cached when given only registered band names)."""
    if isinstance(bands, PhotometricSystem):
        return bands
    if not isinstance(bands, str) and all(isinstance(b, str) for b in bands):
        return _named_system(tuple(bands), registry_generation())
    return photometric_system(bands)


@cache
def _named_system(names: tuple[str, ...], generation: int) -> PhotometricSystem:
    """``generation`` (``registry_generation``) keys the cache: a re-registered name rebuilds."""
    return photometric_system(names)
