"""Units at the public edges of ``photometry`` and ``bound``: astropy in, plain SI numbers out.

Every public function documents the unit of each physical argument (wavelength [m], temperature
[K], angle [rad], diameter [m], exposure [s], ...). A plain float or array is taken in that unit,
unchanged. An ``astropy.units.Quantity`` is converted to it; one of the wrong physical type
raises ``ValueError`` naming the argument, so a value in nm is never read as metres and a
SkyCoord's degrees are never read as radians. Results are plain arrays in the documented units.

Conversion happens here, on the host, when a public function is called; jit-compiled kernels only
ever see plain arrays. astropy is not imported by this module: a value can only be a
``Quantity`` or ``SkyCoord`` if the caller has imported astropy already.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from jaxtyping import ArrayLike

NumberLike = ArrayLike | Sequence[Any]
"""What a public entry point turns into an array itself: numbers, numpy/JAX arrays, (nested)
lists and tuples, astropy Quantities (ndarray subclasses). Annotated where the function converts
with ``np.asarray``; kernels annotate with jaxtyping shapes instead."""


@runtime_checkable
class SkyCoordLike(Protocol):
    """An astropy ``SkyCoord`` or coordinate frame, in annotations (astropy stays unimported)."""

    def transform_to(self, frame: Any) -> Any: ...


def _astropy(module: str) -> Any:
    """The astropy module if the process has imported it, else None (then nothing is astropy)."""
    return sys.modules.get(f"astropy.{module}")


def is_quantity(x: Any) -> bool:
    """True if ``x`` is an ``astropy.units.Quantity`` (incl. ``Angle``, ``Longitude`` ...)."""
    u = _astropy("units")
    return u is not None and isinstance(x, u.Quantity)


def is_skycoord(x: Any) -> bool:
    """True if ``x`` is an ``astropy.coordinates.SkyCoord`` or a coordinate frame."""
    coords = _astropy("coordinates")
    return coords is not None and isinstance(x, coords.SkyCoord | coords.BaseCoordinateFrame)


def value_in(x: Any, unit: str, name: str) -> Any:
    """``x`` in ``unit``: a ``Quantity`` converted (a float, or a float64 ndarray), anything
    else unchanged.

    Args:
        x: a number, array, tracer, or ``astropy.units.Quantity``.
        unit: an astropy unit string such as ``"m" "K" "rad" "s" "um"``, ``""`` for
            dimensionless; temperatures accept °C and °F (astropy's temperature equivalency).
        name: the argument's name, for the error message.

    Raises:
        ValueError: ``x`` is a ``Quantity`` not convertible to ``unit`` (or a ``SkyCoord``).
    """
    if is_skycoord(x):
        raise ValueError(f"{name}: expected a number or Quantity in [{unit}], got a SkyCoord")
    if not is_quantity(x):
        return x
    u = _astropy("units")
    target = u.Unit(unit)
    equivalencies = u.temperature() if unit == "K" else []
    try:
        out = np.asarray(x.to_value(target, equivalencies=equivalencies), dtype=float)
    except u.UnitsError:
        want = target.physical_type
        raise ValueError(
            f"{name}: expected a {want} Quantity (converted to [{unit or 'dimensionless'}]), "
            f"got unit {x.unit}"
        ) from None
    return float(out) if out.ndim == 0 else out


def plain_value(x: Any, name: str) -> Any:
    """``x`` unchanged unless it is a ``Quantity``: then only a dimensionless or magnitude
    (``u.mag``) one is accepted, as its value; any other unit raises ``ValueError``."""
    if is_quantity(x) and str(x.unit) == "mag":
        out = np.asarray(x.value, dtype=float)
        return float(out) if out.ndim == 0 else out
    return value_in(x, "", name)


def radec(pointing: Any, name: str = "pointing") -> tuple[Any, Any]:
    """(ra, dec) [rad] of a ``SkyCoord`` (transformed to ICRS) or of a pair ``(ra, dec)`` of
    numbers/arrays [rad] or angle Quantities."""
    if is_skycoord(pointing):
        icrs = pointing.transform_to("icrs")
        return np.asarray(icrs.ra.rad, dtype=float), np.asarray(icrs.dec.rad, dtype=float)
    try:
        ra, dec = pointing
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: expected a SkyCoord or a pair (ra, dec) [rad], got {type(pointing).__name__}"
        ) from None
    return value_in(ra, "rad", f"{name} ra"), value_in(dec, "rad", f"{name} dec")


def unit_vectors(x: Any, name: str = "unit_vectors") -> Any:
    """ICRS unit vectors, shape ``(n, 3)``: a ``SkyCoord`` of n stars converted (its distance,
    if any, ignored), anything else unchanged (a dimensionless ``Quantity`` as its value)."""
    if not is_skycoord(x):
        return value_in(x, "", name)
    ra, dec = radec(x, name)
    ra, dec = np.atleast_1d(ra), np.atleast_1d(dec)
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)
