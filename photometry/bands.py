"""The band registry: ``passband(name)``, ``vega_magnitude(name)`` and user bands.

Packaged bands come from ``data/bands.toml``. ``register_band`` adds a user's band (a camera's
measured curve, a speclite or synphot filter) under a name, for the session: from then on the
name works wherever a band name does (``blackbody_magnitudes``, ``colour_index``,
``rank_colour_indices``, ``StarModel``, ...).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from functools import cache
from importlib import resources

from .passbands import Passband, passband_from_csv

DEFAULT_VEGA_MAGNITUDE = 0.03  # a band outside the registry (§C.3: "usually chosen 0.03")

_user_bands: dict[str, tuple[Passband, float]] = {}
_generation = [0]  # bumped on every registration: keys the caches of systems built from names


@cache
def _registry() -> dict[str, dict]:
    text = (resources.files("photometry") / "data" / "bands.toml").read_text()
    return tomllib.loads(text)


def band_names() -> tuple[str, ...]:
    """Names of the packaged bands, then of the bands registered in this session."""
    return tuple(_registry()) + tuple(n for n in _user_bands if n not in _registry())


def registry_generation() -> int:
    """A counter that changes whenever ``register_band`` changes what a name means."""
    return _generation[0]


def passband(name: str) -> Passband:
    """A registered passband (peak-normalised energy response): a user band, else packaged.

    Packaged names: ``B V I`` (Bessell & Murphy 2012 Table 1), ``BT VT Hp`` (Bessell & Murphy
    2012), ``J H Ks`` (2MASS, Cohen et al. 2003), ``G`` (Gaia DR3, Riello et al. 2021) and the
    Foveon F13 ``b g r`` model (``photometry.foveon``). Sources: ``photometry/data/README.md``.
    """
    if name in _user_bands:
        return _user_bands[name][0]
    return _packaged_passband(name)


@cache
def _packaged_passband(name: str) -> Passband:
    entry = _registry().get(name)
    if entry is None:
        raise ValueError(f"unknown band {name!r}; known: {', '.join(band_names())}")
    if entry.get("model") == "foveon":
        from .foveon import foveon_passbands

        return foveon_passbands()[name]
    path = resources.files("photometry") / "data" / entry["file"]
    return passband_from_csv(path, entry["column"], name)


def vega_magnitude(name: str) -> float:
    """m_Vega,X adopted for band ``name`` (Eq. 7.7–7.8, C.4); 0.03 for an unregistered band."""
    if name in _user_bands:
        return _user_bands[name][1]
    return float(_registry().get(name, {}).get("vega_magnitude", DEFAULT_VEGA_MAGNITUDE))


def register_band(
    name: str,
    band: Passband,
    vega_magnitude: float = DEFAULT_VEGA_MAGNITUDE,
    replace: bool = False,
) -> Passband:
    """Make ``band`` available as ``name`` for the rest of the session.

    Args:
        name: the band's name from now on (the returned Passband carries it).
        band: its energy response (``passband_from_table``, ``Passband.from_speclite`` ...).
        vega_magnitude: m_Vega,X, the magnitude Vega has in this band, which fixes the zero
            point (Eq. 7.7–7.8, C.4); default 0.03 (§C.3).
        replace: allow ``name`` to shadow a packaged band or an earlier registration.

    Raises:
        ValueError: an empty name, a non-finite ``vega_magnitude``, or a name already taken
            (without ``replace``).
    """
    if not isinstance(band, Passband):
        raise TypeError(f"band must be a Passband, got {type(band).__name__}")
    if not name or not isinstance(name, str):
        raise ValueError(f"band name must be a non-empty string, got {name!r}")
    if not math.isfinite(vega_magnitude):
        raise ValueError(f"vega_magnitude must be finite, got {vega_magnitude!r}")
    if not replace and (name in _user_bands or name in _registry()):
        raise ValueError(f"band {name!r} is already registered; pass replace=True to shadow it")
    named = Passband(band.wavelength, band.response, name)
    _user_bands[name] = (named, float(vega_magnitude))
    _generation[0] += 1
    return named


def register_bands(
    bands: Mapping[str, Passband] | Sequence[Passband],
    vega_magnitudes: Mapping[str, float] | None = None,
    replace: bool = False,
) -> tuple[str, ...]:
    """Register a camera's bands in one call, e.g.
    ``register_bands(passbands_from_qe_table("camera.csv"), replace=True)``.

    ``bands``: name → Passband, or Passbands named by their ``name``; ``vega_magnitudes``: m_Vega
    by name (default 0.03 each). Returns the names, in order.
    """
    items = bands.items() if isinstance(bands, Mapping) else ((b.name, b) for b in bands)
    mags = dict(vega_magnitudes or {})
    return tuple(
        register_band(n, b, mags.get(n, DEFAULT_VEGA_MAGNITUDE), replace).name for n, b in items
    )


def unregister_band(name: str) -> None:
    """Forget a registered user band (a shadowed packaged band becomes visible again)."""
    if _user_bands.pop(name, None) is None:
        raise ValueError(f"no user band {name!r}; user bands: {sorted(_user_bands)}")
    _generation[0] += 1
