"""Photometric passbands: the ``Passband`` pytree, photon→energy conversion, pchip resampling.

A passband is an *energy* response R_X(λ) tabulated on knots and interpolated between them with
the shape-preserving piecewise-cubic Hermite interpolant (pchip, Fritsch & Carlson 1980), as the
thesis did with MATLAB's ``interp1(..., "pchip")`` (§7.2.5). Outside the knots the response is 0.
"""

from __future__ import annotations

import csv
import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import equinox as eqx
import interpax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .constants import ANGSTROM, NANOMETRE
from .precision import require_x64
from .units import NumberLike, value_in

_UNITS = {"angstrom": ANGSTROM, "nm": NANOMETRE, "um": 1e-6, "m": 1.0}


class Passband(eqx.Module):
    """Energy response of one band, pchip-interpolated between strictly increasing knots.

    Attributes:
        wavelength: knots λ_k [m], shape ``(n,)``, strictly increasing.
        response: energy response R_X(λ_k), shape ``(n,)``, dimensionless, peak 1.
        name: label used in tables and figures.
    """

    wavelength: Float[Array, " n"]
    response: Float[Array, " n"]
    name: str = eqx.field(static=True, default="")

    def __call__(self, wavelength: ArrayLike) -> Float[Array, "..."]:
        """R_X(λ) at ``wavelength`` [m] or a length Quantity (pchip inside the knots, 0
        outside), shape of ``wavelength``."""
        return pchip(value_in(wavelength, "m", "wavelength"), self.wavelength, self.response)

    def photon_response(self, wavelength: ArrayLike) -> Float[Array, "..."]:
        """Photon-counting response R_X(λ)/λ at ``wavelength`` [m] or a length Quantity,
        peak-normalised on the knots (inverse of Bessell & Murphy 2012 eq. A9)."""
        wavelength = value_in(wavelength, "m", "wavelength")
        scale = jnp.max(self.response / self.wavelength)
        return self(wavelength) / jnp.asarray(wavelength) / scale

    def pivot_wavelength(self) -> Float[Array, ""]:
        """Pivot wavelength λ_p [m]: λ_p² = ∫ R_ph λ dλ / ∫ R_ph/λ dλ with the photon response
        R_ph = R_X/λ, i.e. ∫ R_X dλ / ∫ R_X/λ² dλ (Tokunaga & Vacca 2005, eq. A16; synphot's
        ``pivot``). Gauss–Legendre on the pchip knots, exact for the cubic pieces."""
        nodes, weights = self.quadrature(order=3)
        return jnp.sqrt(jnp.sum(weights) / jnp.sum(weights / nodes**2))

    def quadrature(
        self, order: int = 3, subdivisions: int = 1
    ) -> tuple[Float[Array, " m"], Float[Array, " m"]]:
        """Gauss–Legendre nodes and weights on every knot interval, response folded in.

        The pchip interpolant is one cubic per knot interval, so ``sum(w * f(nodes))`` integrates
        ∫ f(λ) R_X(λ) dλ for any smooth f (a Planck spectrum) to high order with ``order`` nodes
        per interval. ``subdivisions`` splits every knot interval further, for integrands that
        are not smooth on the knot scale (tabulated spectra). ``m = order·subdivisions·(n − 1)``.

        Returns:
            nodes [m] and weights [m·(response)], both shape ``(m,)``.
        """
        x, w = np.polynomial.legendre.leggauss(order)
        frac = np.linspace(0.0, 1.0, subdivisions + 1)
        span = self.wavelength[1:] - self.wavelength[:-1]
        edges = self.wavelength[:-1, None] + span[:, None] * frac[None, :]
        lo, hi = edges[:, :-1].reshape(-1), edges[:, 1:].reshape(-1)
        half = 0.5 * (hi - lo)
        nodes = (0.5 * (hi + lo))[:, None] + half[:, None] * x[None, :]
        weights = half[:, None] * w[None, :]
        nodes, weights = nodes.reshape(-1), weights.reshape(-1)
        return nodes, weights * self(nodes)

    def resample(self, wavelength: ArrayLike) -> Passband:
        """The same curve on new knots ``wavelength`` [m] or a length Quantity (shape-preserving
        pchip resampling)."""
        grid = jnp.asarray(value_in(wavelength, "m", "wavelength"))
        return Passband(grid, self(grid), self.name)

    @classmethod
    def from_speclite(cls, response: object, name: str | None = None) -> Passband:
        """A speclite ``FilterResponse`` (photon-counting response on its wavelengths [Å]) as an
        energy passband (R_E ∝ λ R_ph, peak 1). ``name``: default the filter's name, e.g.
        ``"sdss2010-r"``. Needs the optional package speclite."""
        filters = _optional("speclite.filters", "speclite", "Passband.from_speclite")
        if not isinstance(response, filters.FilterResponse):
            raise TypeError(f"expected a speclite FilterResponse, got {type(response).__name__}")
        wl = response.wavelength * filters.default_wavelength_unit
        label = response.name if name is None else name
        return passband_from_table(wl, response.response, "photon", label)

    @classmethod
    def from_synphot(
        cls, bandpass: object, name: str = "", wavelength: ArrayLike | None = None
    ) -> Passband:
        """A synphot ``SpectralElement`` (photon-counting throughput) as an energy passband,
        sampled on its ``waveset`` or on ``wavelength`` [m] / a length Quantity (needed for
        analytic models without a waveset). Needs the optional package synphot."""
        synphot = _optional("synphot", "synphot", "Passband.from_synphot")
        if not isinstance(bandpass, synphot.SpectralElement):
            raise TypeError(f"expected a synphot SpectralElement, got {type(bandpass).__name__}")
        if wavelength is None:
            if bandpass.waveset is None:
                raise ValueError("this synphot bandpass has no waveset: pass wavelength=")
            wl_m = bandpass.waveset.to_value("m")
        else:
            wl_m = np.asarray(value_in(wavelength, "m", "wavelength"), dtype=float)
        throughput = np.asarray(bandpass(wl_m * 1e10).value)  # synphot's default unit: Å
        return passband_from_table(wl_m, throughput, "photon", name)

    @classmethod
    def from_spectral_distribution(
        cls, sd: object, kind: str = "energy", name: str | None = None
    ) -> Passband:
        """A colour-science ``SpectralDistribution`` (wavelengths [nm], colour's convention) as
        a passband; ``kind`` says whether its values are an energy (default: CIE colour-matching
        functions, camera sensitivities) or a photon-counting response. ``name``: default the
        distribution's name."""
        colour = _optional("colour", "colour-science", "Passband.from_spectral_distribution")
        if not isinstance(sd, colour.SpectralDistribution):
            raise TypeError(f"expected a colour SpectralDistribution, got {type(sd).__name__}")
        label = sd.name if name is None else name
        return passband_from_table(sd.wavelengths * NANOMETRE, sd.values, kind, label)

    def to_spectral_distribution(self) -> object:
        """The energy response on the knots as a colour-science ``SpectralDistribution``
        (wavelengths [nm]); colour interpolates it with its own default interpolator."""
        colour = _optional("colour", "colour-science", "Passband.to_spectral_distribution")
        return colour.SpectralDistribution(
            np.asarray(self.response), np.asarray(self.wavelength) / NANOMETRE, name=self.name
        )


def _optional(module: str, package: str, feature: str):
    """Import an optional dependency, or say which package ``feature`` needs."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"{feature} needs the optional package {package!r}: pip install {package} "
            '(or pip install "startrack-jax[interop]")'
        ) from None


def pchip(x: ArrayLike, knots: ArrayLike, values: ArrayLike) -> Float[Array, "..."]:
    """Shape-preserving piecewise-cubic Hermite interpolation, 0 outside ``[knots[0], knots[-1]]``.

    Identical to ``scipy.interpolate.PchipInterpolator`` and MATLAB ``pchip`` (tested);
    differentiable in ``values`` and ``x``.
    """
    x, knots = jnp.asarray(x), jnp.asarray(knots)
    y = interpax.interp1d(x.reshape(-1), knots, values, method="monotonic", extrap=True)
    inside = (x >= knots[0]) & (x <= knots[-1])
    return jnp.where(inside, y.reshape(x.shape), 0.0)


def passband_from_table(
    wavelength: NumberLike, response: NumberLike, kind: str = "energy", name: str = ""
) -> Passband:
    """Validate a tabulated response and return it as a peak-normalised energy ``Passband``.

    Args:
        wavelength: knots [m] or a length Quantity (e.g. in nm), shape ``(n,)``, strictly
            increasing, finite.
        response: response at the knots, shape ``(n,)``, finite, ≥ 0, not all zero; a
            dimensionless Quantity (e.g. in percent) is accepted.
        kind: ``"energy"`` or ``"photon"``; a photon-counting response is converted with
            R_E ∝ λ R_ph and renormalised to peak 1 (Bessell & Murphy 2012, eq. A9).
        name: band label.

    Raises:
        ValueError: on a non-monotonic or non-finite grid, a negative or all-zero response,
            an unknown ``kind``, or a Quantity of the wrong physical type.
    """
    require_x64("passband_from_table")
    wl = np.asarray(value_in(wavelength, "m", "wavelength"), dtype=np.float64)
    r = np.asarray(value_in(response, "", "response"), dtype=np.float64)
    if wl.ndim != 1 or wl.shape != r.shape or wl.size < 2:
        raise ValueError(f"passband {name!r}: need 1-D wavelength and response of equal length ≥ 2")
    if not (np.all(np.isfinite(wl)) and np.all(np.isfinite(r))):
        raise ValueError(f"passband {name!r}: wavelength and response must be finite")
    if np.any(np.diff(wl) <= 0):
        bad = int(np.argmax(np.diff(wl) <= 0))
        raise ValueError(
            f"passband {name!r}: wavelength grid not strictly increasing at index {bad + 1}"
        )
    if np.any(wl <= 0):
        raise ValueError(f"passband {name!r}: wavelengths must be positive")
    if np.any(r < 0):
        raise ValueError(f"passband {name!r}: negative response at index {int(np.argmax(r < 0))}")
    if not np.any(r > 0):
        raise ValueError(f"passband {name!r}: response is zero everywhere")
    if kind == "photon":
        r = r * wl  # Bessell & Murphy (2012) eq. A9
    elif kind != "energy":
        raise ValueError(f"passband {name!r}: kind must be 'energy' or 'photon', not {kind!r}")
    return Passband(jnp.asarray(wl), jnp.asarray(r / r.max()), name)


@dataclass(frozen=True)
class CurveFile:
    """A tabulated curve from ``photometry/data``: columns plus its ``# key: value`` metadata."""

    columns: Mapping[str, np.ndarray]
    meta: Mapping[str, str]

    def wavelength_m(self) -> np.ndarray:
        """The first column converted to metres using the ``wavelength_unit`` metadata."""
        unit = self.meta.get("wavelength_unit")
        if unit not in _UNITS:
            raise ValueError(f"curve file needs '# wavelength_unit:' one of {sorted(_UNITS)}")
        return next(iter(self.columns.values())) * _UNITS[unit]


def read_curve_file(path: str | Path) -> CurveFile:
    """Read a CSV whose leading ``# key: value`` lines are metadata and whose first row names
    the columns; blank cells become NaN. Raises ``ValueError`` with the line number on a bad row.
    """
    meta: dict[str, str] = {}
    rows: list[list[str]] = []
    header: list[str] | None = None
    with open(path, newline="") as fh:
        for lineno, line in enumerate(fh, start=1):
            if line.startswith("#"):
                key, sep, value = line[1:].partition(":")
                if sep and header is None and " " not in key.strip():
                    meta[key.strip()] = value.strip()
                continue
            if not line.strip():
                continue
            fields = next(csv.reader([line]))
            if header is None:
                header = [f.strip() for f in fields]
                continue
            if len(fields) != len(header):
                raise ValueError(
                    f"{path}:{lineno}: expected {len(header)} fields, got {len(fields)}"
                )
            rows.append(fields)
    if header is None or not rows:
        raise ValueError(f"{path}: no data rows")
    try:
        data = np.array([[float(f) if f.strip() else np.nan for f in r] for r in rows])
    except ValueError as err:
        raise ValueError(f"{path}: non-numeric field ({err})") from None
    return CurveFile({h: data[:, i] for i, h in enumerate(header)}, meta)


def passband_from_csv(path: str | Path, column: str | None = None, name: str = "") -> Passband:
    """Load a band from a curve file; ``# response: photon|energy`` gives the convention.

    Rows where ``column`` is blank are dropped (tables that tabulate several bands on one grid).
    """
    curve = read_curve_file(path)
    names = list(curve.columns)
    column = column or names[1]
    if column not in curve.columns:
        raise ValueError(f"{path}: no column {column!r}; have {names}")
    wl, r = curve.wavelength_m(), curve.columns[column]
    keep = np.isfinite(r)
    kind = curve.meta.get("response", "energy")
    return passband_from_table(wl[keep], r[keep], kind, name or column)
