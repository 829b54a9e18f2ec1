"""Colour index ↔ black-body temperature, dilution factor, discrimination power.

Thesis §7.2.5–7.2.6 and Fig. 3.12.

Colour temperature is found from the 1/T – colour-index relation (Fig. 7.5), which is nearly
linear: a Newton root find in y = T_ref/T (optimistix), started from a monotone linear
interpolant of a 65-point table. Newton reaches machine precision in a few steps, so
T(CI(T)) = T to ~1e-13; a tabulated interpolant alone would need ~10⁴ knots for 1e-8. The root
find is differentiated by the implicit function theorem (optimistix's ``ImplicitAdjoint``), so
dT/dCI is exact and cheap.

Colour indices are clamped to the colours of black bodies at the temperature limits before
inversion (§7.2.5: B−V ∈ [−0.2357, 2.7028] for 30000–2000 K with the thesis' curves).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from .passbands import Passband
from .synthetic import BandsLike, PhotometricSystem, as_system, system_magnitudes
from .units import NumberLike, plain_value, value_in

T_REF = 1e4  # K, scale of the solver variable y = T_REF / T

BandLike = str | Passband  # a registered band's name or a Passband


class ColourTemperatureRelation(eqx.Module):
    """CI(T) = m_band1 − m_band2 for black bodies and its clamped inverse (§7.2.5).

    Attributes:
        system: a two-band photometric system, band1 then band2.
        t_min, t_max: clamp temperatures [K] (thesis: 2000 K and 30000 K).
        table_y, table_ci: starting-guess table, y = T_REF/T ascending, shape ``(65,)``.
    """

    system: PhotometricSystem
    t_min: Float[Array, ""]
    t_max: Float[Array, ""]
    table_y: Float[Array, " k"]
    table_ci: Float[Array, " k"]

    def colour(self, temperature: NumberLike) -> Float[Array, "..."]:
        """CI(T) [mag] at ``temperature`` [K] or a temperature Quantity, same shape."""
        return self._colour(value_in(temperature, "K", "temperature"))

    def temperature(self, ci: NumberLike, clamp: bool = True) -> Float[Array, "..."]:
        """T(CI) [K] for colour ``ci`` [mag] (plain, or a ``u.mag`` Quantity), same shape.
        ``clamp=True`` clamps CI into the table's range (§7.2.5); ``clamp=False`` returns NaN
        outside it. NaN colours give NaN."""
        return self._temperature(plain_value(ci, "ci"), clamp)

    @eqx.filter_jit
    def _colour(self, temperature: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
        m = system_magnitudes(self.system, temperature)
        return m[..., 0] - m[..., 1]

    @eqx.filter_jit
    def _temperature(self, ci: Float[ArrayLike, "..."], clamp: bool) -> Float[Array, "..."]:
        ci = jnp.asarray(ci, dtype=self.table_ci.dtype)
        lo, hi = jnp.min(self.table_ci), jnp.max(self.table_ci)
        inside = (ci >= lo) & (ci <= hi)
        target = jnp.clip(ci, lo, hi)
        y = jax.vmap(self._solve)(target.reshape(-1)).reshape(ci.shape)
        t = T_REF / y
        return t if clamp else jnp.where(inside, t, jnp.nan)

    def _solve(self, target: Float[Array, ""]) -> Float[Array, ""]:
        ascending = self.table_ci[-1] > self.table_ci[0]
        xp = jnp.where(ascending, self.table_ci, self.table_ci[::-1])
        fp = jnp.where(ascending, self.table_y, self.table_y[::-1])
        missing = jnp.isnan(target)
        safe = jnp.where(missing, self.table_ci[0], target)
        y0 = jnp.interp(safe, xp, fp)
        # Newton iterates stay inside a generous bracket of the table (T > 0 always).
        y_lo, y_hi = 0.5 * self.table_y[0], 2.0 * self.table_y[-1]

        def residual(y, args):
            return self._colour(T_REF / jnp.clip(y, y_lo, y_hi)) - args

        sol = optx.root_find(
            residual, optx.Newton(rtol=1e-13, atol=1e-13), y0, args=safe, throw=False
        )
        return jnp.where(missing, jnp.nan, sol.value)


def _pair(
    band1: BandLike, band2: BandLike, system: PhotometricSystem | BandsLike | None
) -> tuple[PhotometricSystem, int, int]:
    """(system, i, j): the system holding the colour band1 − band2 and the bands' positions."""
    if system is None:
        return as_system((band1, band2)), 0, 1
    system = as_system(system)
    name = lambda b: b if isinstance(b, str) else b.name  # noqa: E731
    return system, system.index(name(band1)), system.index(name(band2))


def colour_temperature_relation(
    band1: BandLike,
    band2: BandLike,
    t_min: float | ArrayLike = 2000.0,
    t_max: float | ArrayLike = 30000.0,
    system: PhotometricSystem | None = None,
) -> ColourTemperatureRelation:
    """Build the CI ↔ T relation for the colour ``band1 − band2`` clamped to [t_min, t_max] K.

    Args:
        band1, band2: band names (e.g. ``"B", "V"``; packaged or registered) or Passbands; with
            ``system``, bands of that system (Passbands are looked up by name).
        t_min, t_max: clamp temperatures [K] or temperature Quantities, 0 < t_min < t_max.
        system: take the bands (and their zero points) from this system instead of the registry.

    Raises:
        ValueError: on bad limits, or if CI(T) is not strictly monotonic on [t_min, t_max].
    """
    t_min = float(value_in(t_min, "K", "t_min"))
    t_max = float(value_in(t_max, "K", "t_max"))
    if not (0 < t_min < t_max and np.isfinite(t_max)):
        raise ValueError(f"need 0 < t_min < t_max < inf, got {t_min}, {t_max}")
    system, i, j = _pair(band1, band2, system)
    if (i, j) != (0, 1) or len(system.names) != 2:
        pick = jnp.array([i, j])
        system = PhotometricSystem(
            (system.names[i], system.names[j]),
            system.nodes[pick],
            system.weights[pick],
            system.log_reference_flux[pick],
        )
    band1, band2 = system.names
    y = jnp.linspace(T_REF / t_max, T_REF / t_min, 65)
    m = system_magnitudes(system, T_REF / y)
    ci = m[:, 0] - m[:, 1]
    steps = np.diff(np.asarray(ci))
    if not (np.all(steps > 0) or np.all(steps < 0)):
        raise ValueError(f"{band1}−{band2} is not monotonic in temperature on [{t_min}, {t_max}] K")
    return ColourTemperatureRelation(system, jnp.asarray(t_min), jnp.asarray(t_max), y, ci)


def colour_index(temperature: NumberLike, band1: BandLike, band2: BandLike) -> Float[Array, "..."]:
    """Black-body colour index m_band1 − m_band2 [mag] at ``temperature`` [K] or a temperature
    Quantity, same shape (Fig. 7.5). Bands: names (packaged or registered) or Passbands."""
    m = system_magnitudes(as_system((band1, band2)), temperature)
    return m[..., 0] - m[..., 1]


def temperature_from_colour(
    ci: NumberLike,
    band1: BandLike,
    band2: BandLike,
    t_min: float | ArrayLike = 2000.0,
    t_max: float | ArrayLike = 30000.0,
    clamp: bool = True,
) -> Float[Array, "..."]:
    """Black-body colour temperature [K] for colour index ``ci`` = m_band1 − m_band2 [mag]
    (§7.2.5); bands and limits as ``colour_temperature_relation``.

    Colours outside [CI(t_max), CI(t_min)] are clamped (thesis) or, with ``clamp=False``, NaN.
    """
    return colour_temperature_relation(band1, band2, t_min, t_max).temperature(ci, clamp)


def dilution_factor(
    magnitude: NumberLike, band: BandLike, temperature: NumberLike
) -> Float[Array, "..."]:
    """Geometric dilution factor C = 10^(0.4 (m_BB,X(T) − m_X)) (Eq. 7.9), broadcast shape.

    Args:
        magnitude: the star's catalogue magnitude m_X in ``band`` [mag] (or a ``u.mag``
            Quantity).
        band: band name or Passband.
        temperature: its black-body colour temperature T [K] or a temperature Quantity.
    """
    m_bb = system_magnitudes(as_system((band,)), temperature)[..., 0]
    return 10.0 ** (0.4 * (m_bb - jnp.asarray(plain_value(magnitude, "magnitude"))))


def discrimination_power(
    temperature: NumberLike,
    band1: BandLike,
    band2: BandLike,
    system: PhotometricSystem | BandsLike | None = None,
) -> Float[Array, "..."]:
    """dCI/d(1/T) [mag K] of the colour ``band1 − band2`` by forward-mode autodiff (Fig. 3.12),
    at ``temperature`` [K] or a temperature Quantity, same shape. Bands: names or Passbands;
    with ``system``, bands of that system."""
    system, i, j = _pair(band1, band2, system)
    temperature = value_in(temperature, "K", "temperature")
    u = 1.0 / jnp.asarray(temperature, dtype=system.nodes.dtype)

    def ci(u):
        m = system_magnitudes(system, 1.0 / u)
        return m[..., i] - m[..., j]

    return jax.jvp(ci, (u,), (jnp.ones_like(u),))[1]


@dataclass(frozen=True)
class ColourRanking:
    """One colour index of a band set ranked by discrimination power (``rank_colour_indices``).

    Attributes:
        bands: (band1, band2), band1 the bluer (its power is positive for black bodies).
        mean_power: mean |dCI/d(1/T)| over the temperature grid [mag K].
        min_power: its minimum over the grid [mag K].
        merit: mean_power / σ_CI when uncertainties were given, else mean_power.
    """

    bands: tuple[str, str]
    mean_power: float
    min_power: float
    merit: float


def rank_colour_indices(
    bands: BandsLike,
    temperature: NumberLike | None = None,
    sigma: Mapping[tuple[str, str], float] | None = None,
) -> list[ColourRanking]:
    """Rank every colour index of ``bands`` by how well it separates black bodies.

    Args:
        bands: band names (packaged or registered) or Passbands, mixed freely, e.g.
            ``("b", "g", "r")`` for the Foveon camera or ``passbands_from_qe_table(...)``
            values; a Passband is named by its ``name`` in the result.
        temperature: grid [K] (or a temperature Quantity) to average over; default 64 points
            uniform in 1/T on 3000–30000 K.
        sigma: optional measurement uncertainty [mag] per colour (keyed by band-name pair,
            either order): the merit is then power/σ (a colour twice as sensitive tolerates
            twice the noise, §3.6.6).

    Returns:
        rankings, best first.
    """
    if temperature is None:
        temperature = 1.0 / jnp.linspace(1 / 30000.0, 1 / 3000.0, 64)
    system = as_system(tuple(bands))
    out = []
    for b1, b2 in itertools.combinations(system.names, 2):
        power = np.asarray(discrimination_power(temperature, b1, b2, system))
        if np.mean(power) < 0:
            b1, b2, power = b2, b1, -power
        s = None
        if sigma is not None:
            s = sigma.get((b1, b2), sigma.get((b2, b1)))
            if s is None or not s > 0:
                raise ValueError(f"sigma needs a positive value for colour {b1}-{b2}")
        mean = float(np.mean(np.abs(power)))
        out.append(ColourRanking((b1, b2), mean, float(np.min(np.abs(power))), mean / (s or 1.0)))
    return sorted(out, key=lambda r: -r.merit)
