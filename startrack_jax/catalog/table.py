"""``StarTable``: the one in-memory star catalogue every reader produces (numpy, float64).

Units: positions in radians (ICRS) at ``epoch`` (Julian year), proper motions in radians per
Julian year (``pm_ra`` is μ_α* = μ_α cos δ), parallax in radians. Missing values are NaN.

Astropy and pandas: ``StarTable.from_table`` / ``to_table`` / ``to_pandas``. Column names
follow the CDS/VizieR convention, so a table from VizieR needs at most a rename:

    id                      catalogue identifier (int64); optional (default: row number)
    ra, dec                 position at ``epoch`` (ICRS); required, with an angle unit
    pm_ra, pm_dec           μ_α cos δ, μ_δ, with an angle/time unit; optional (NaN)
    parallax                with an angle unit; optional (NaN)
    {X}mag, e_{X}mag        magnitude in band X and its error [mag] (e.g. ``Vmag``, ``e_Vmag``)
    {X}-{Y}, e_{X}-{Y}      catalogued colour index and its error [mag] (e.g. ``B-V``)
    flag_{name}             boolean flags

``meta["catalog"]`` and ``meta["epoch"]`` (Julian year; an astropy ``Time`` is accepted) carry
the rest; both can be given as arguments instead. Angle columns without a unit are refused (a
degree is never read as a radian); masked entries become NaN.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

MAS = np.pi / (180.0 * 3600.0 * 1000.0)  # one milliarcsecond [rad]


@dataclass(frozen=True)
class StarTable:
    """A star catalogue as columns.

    Attributes:
        catalog: the source's name ("hip2", "hip_main", "tycho2", "2mass", "gaia").
        ids: catalogue identifiers, int64, shape ``(n,)`` (HIP number; Tycho TYC1·10⁶+TYC2·10+
            TYC3; Gaia source_id; 2MASS running row number).
        ra, dec: right ascension and declination [rad] at ``epoch``, shape ``(n,)``.
        epoch: Julian epoch of the positions [yr], e.g. 1991.25.
        pm_ra, pm_dec: proper motion μ_α cos δ and μ_δ [rad/yr] (NaN: not given).
        parallax: [rad] (NaN: not given).
        magnitudes, magnitude_errors: band name → ``(n,)`` array [mag].
        colours, colour_errors: (band1, band2) → ``(n,)`` catalogued colour index [mag].
        flags: name → boolean ``(n,)`` array (e.g. "multiple", "v_outside_table").
    """

    catalog: str
    ids: np.ndarray
    ra: np.ndarray
    dec: np.ndarray
    epoch: float
    pm_ra: np.ndarray
    pm_dec: np.ndarray
    parallax: np.ndarray
    magnitudes: Mapping[str, np.ndarray] = field(default_factory=dict)
    magnitude_errors: Mapping[str, np.ndarray] = field(default_factory=dict)
    colours: Mapping[tuple[str, str], np.ndarray] = field(default_factory=dict)
    colour_errors: Mapping[tuple[str, str], np.ndarray] = field(default_factory=dict)
    flags: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.ids)
        columns = {
            "ra": self.ra,
            "dec": self.dec,
            "pm_ra": self.pm_ra,
            "pm_dec": self.pm_dec,
            "parallax": self.parallax,
        }
        for group in (
            self.magnitudes,
            self.magnitude_errors,
            self.colours,
            self.colour_errors,
            self.flags,
        ):
            columns.update({str(k): v for k, v in group.items()})
        for name, col in columns.items():
            if np.shape(col) != (n,):
                raise ValueError(
                    f"{self.catalog}: column {name} has shape {np.shape(col)}, expected ({n},)"
                )

    def __len__(self) -> int:
        return len(self.ids)

    def magnitude(self, band: str) -> np.ndarray:
        """Magnitudes in ``band`` [mag], NaN where the catalogue has none.

        Raises:
            KeyError: if the catalogue has no such band at all.
        """
        if band not in self.magnitudes:
            raise KeyError(
                f"{self.catalog} has no {band!r} magnitudes; has {sorted(self.magnitudes)}"
            )
        return self.magnitudes[band]

    def colour(self, band1: str, band2: str) -> np.ndarray:
        """Colour index m_band1 − m_band2 [mag]: the catalogued colour if there is one, else
        the difference of catalogued magnitudes; NaN where a star lacks it."""
        if (band1, band2) in self.colours:
            return self.colours[(band1, band2)]
        if (band2, band1) in self.colours:
            return -self.colours[(band2, band1)]
        if band1 in self.magnitudes and band2 in self.magnitudes:
            return self.magnitudes[band1] - self.magnitudes[band2]
        raise KeyError(
            f"{self.catalog} has no {band1}-{band2} colour; colours "
            f"{sorted(self.colours)}, magnitudes {sorted(self.magnitudes)}"
        )

    def select(self, index: np.ndarray) -> StarTable:
        """Rows ``index`` (boolean mask or integer indices) as a new table."""
        take = lambda col: np.asarray(col)[index]  # noqa: E731
        pick = lambda group: {k: take(v) for k, v in group.items()}  # noqa: E731
        return replace(
            self,
            ids=take(self.ids),
            ra=take(self.ra),
            dec=take(self.dec),
            pm_ra=take(self.pm_ra),
            pm_dec=take(self.pm_dec),
            parallax=take(self.parallax),
            magnitudes=pick(self.magnitudes),
            magnitude_errors=pick(self.magnitude_errors),
            colours=pick(self.colours),
            colour_errors=pick(self.colour_errors),
            flags=pick(self.flags),
        )

    @classmethod
    def from_table(cls, table: Any, catalog: str | None = None, epoch: Any = None) -> StarTable:
        """A ``StarTable`` from an astropy ``Table``/``QTable`` with unit-carrying columns
        (names and units: module docstring); ``catalog``/``epoch`` override ``table.meta``
        (``epoch``: a Julian year or an astropy ``Time``).

        Raises:
            ValueError: a required column (``ra``, ``dec``) or the epoch is missing, an angle
                column has no unit or a wrong one, or a magnitude column is not in mag.
        """
        return _from_table(table, catalog, epoch)

    def to_table(self) -> Any:
        """An astropy ``Table``: angles in deg, proper motions in mas/yr, parallax in mas,
        magnitudes in mag (names: module docstring); catalog and epoch in ``meta``.
        ``StarTable.from_table(t.to_table())`` equals ``t`` to the rounding of the unit
        conversions."""
        return _to_table(self)

    def to_pandas(self) -> Any:
        """A pandas ``DataFrame`` of ``to_table()``'s columns; units in ``df.attrs["units"]``,
        catalog and epoch in ``df.attrs``. Needs pandas."""
        return _to_pandas(self)

    def unit_vectors(self) -> np.ndarray:
        """ICRS unit vectors of the positions at ``epoch``, shape ``(n, 3)`` (Eq. 4.4–4.6)."""
        cd = np.cos(self.dec)
        return np.stack([cd * np.cos(self.ra), cd * np.sin(self.ra), np.sin(self.dec)], axis=1)


def concatenate(tables: list[StarTable]) -> StarTable:
    """Stack tables of the same catalogue, epoch and columns (e.g. streamed chunks)."""
    if not tables:
        raise ValueError("nothing to concatenate")
    first = tables[0]
    for t in tables[1:]:
        if (
            t.epoch != first.epoch
            or set(t.magnitudes) != set(first.magnitudes)
            or set(t.colours) != set(first.colours)
            or set(t.flags) != set(first.flags)
        ):
            raise ValueError("tables differ in epoch or columns")
    cat = lambda attr: np.concatenate([getattr(t, attr) for t in tables])  # noqa: E731
    group = lambda attr: {  # noqa: E731
        k: np.concatenate([getattr(t, attr)[k] for t in tables]) for k in getattr(first, attr)
    }
    return replace(
        first,
        ids=cat("ids"),
        ra=cat("ra"),
        dec=cat("dec"),
        pm_ra=cat("pm_ra"),
        pm_dec=cat("pm_dec"),
        parallax=cat("parallax"),
        magnitudes=group("magnitudes"),
        magnitude_errors=group("magnitude_errors"),
        colours=group("colours"),
        colour_errors=group("colour_errors"),
        flags=group("flags"),
    )


_ANGLE_UNITS = {
    "ra": "deg",
    "dec": "deg",
    "pm_ra": "mas / yr",
    "pm_dec": "mas / yr",
    "parallax": "mas",
}
_RADIAN_UNITS = {
    "ra": "rad",
    "dec": "rad",
    "pm_ra": "rad / yr",
    "pm_dec": "rad / yr",
    "parallax": "rad",
}


def _column(table: Any, name: str, unit: str | None) -> np.ndarray:
    """Column ``name`` as float64 in ``unit`` (None: magnitudes, unit None or mag), NaN where
    masked."""
    import astropy.units as u

    col = table[name]
    have = getattr(col, "unit", None)
    values = np.ma.filled(np.ma.asarray(getattr(col, "value", col), dtype=float), np.nan)
    if unit is None:
        if have is not None and have != u.mag:
            raise ValueError(f"column {name!r}: expected magnitudes [mag], got unit {have}")
        return np.asarray(values)
    if have is None:
        raise ValueError(
            f"column {name!r} has no unit; set one (e.g. table[{name!r}].unit = "
            f"'deg'), a plain number is not read as {unit}"
        )
    try:
        return np.asarray(values * u.Unit(have).to(unit))
    except u.UnitConversionError:
        raise ValueError(f"column {name!r}: unit {have} is not convertible to {unit}") from None


def _from_table(table: Any, catalog: str | None = None, epoch: Any = None) -> StarTable:
    """``StarTable.from_table``."""
    names = list(table.colnames)
    for required in ("ra", "dec"):
        if required not in names:
            raise ValueError(f"table lacks required column {required!r}; has {names}")
    epoch = table.meta.get("epoch") if epoch is None else epoch
    if epoch is None:
        raise ValueError("no epoch: pass epoch= (Julian year) or set table.meta['epoch']")
    epoch = float(getattr(epoch, "jyear", epoch))
    n = len(table)
    cols = {
        k: (_column(table, k, _RADIAN_UNITS[k]) if k in names else np.full(n, np.nan))
        for k in _RADIAN_UNITS
    }
    ids = np.asarray(table["id"], dtype=np.int64) if "id" in names else np.arange(n)
    mags = {
        c[:-3]: _column(table, c, None)
        for c in names
        if c.endswith("mag") and not c.startswith("e_") and c != "mag"
    }
    mag_err = {b: _column(table, f"e_{b}mag", None) for b in mags if f"e_{b}mag" in names}
    pairs = [c for c in names if c.count("-") == 1 and not c.startswith(("e_", "flag_"))]
    colours = {tuple(c.split("-")): _column(table, c, None) for c in pairs}
    colour_err = {
        tuple(c.split("-")): _column(table, f"e_{c}", None) for c in pairs if f"e_{c}" in names
    }
    flags = {c[5:]: np.asarray(table[c], dtype=bool) for c in names if c.startswith("flag_")}
    return StarTable(
        catalog=str(table.meta.get("catalog", "table") if catalog is None else catalog),
        ids=ids,
        ra=cols["ra"],
        dec=cols["dec"],
        epoch=epoch,
        pm_ra=cols["pm_ra"],
        pm_dec=cols["pm_dec"],
        parallax=cols["parallax"],
        magnitudes=mags,
        magnitude_errors=mag_err,
        colours=colours,
        colour_errors=colour_err,
        flags=flags,
    )


def _to_table(stars: StarTable) -> Any:
    """``StarTable.to_table``."""
    import astropy.units as u
    from astropy.table import Table

    out = Table(meta={"catalog": stars.catalog, "epoch": stars.epoch})
    out["id"] = np.asarray(stars.ids, dtype=np.int64)
    for name, unit in _ANGLE_UNITS.items():
        rad = getattr(stars, name)
        out[name] = np.asarray(rad) * u.Unit(_RADIAN_UNITS[name]).to(unit)
        out[name].unit = unit
    for band, m in stars.magnitudes.items():
        out[f"{band}mag"] = np.asarray(m, dtype=float)
        out[f"{band}mag"].unit = u.mag
    for band, e in stars.magnitude_errors.items():
        out[f"e_{band}mag"] = np.asarray(e, dtype=float)
        out[f"e_{band}mag"].unit = u.mag
    for prefix, group in (("", stars.colours), ("e_", stars.colour_errors)):
        for (b1, b2), c in group.items():
            out[f"{prefix}{b1}-{b2}"] = np.asarray(c, dtype=float)
            out[f"{prefix}{b1}-{b2}"].unit = u.mag
    for name, flag in stars.flags.items():
        out[f"flag_{name}"] = np.asarray(flag, dtype=bool)
    return out


def _to_pandas(stars: StarTable) -> Any:
    """A pandas ``DataFrame`` of ``to_table(stars)``; ``attrs`` holds catalog, epoch and the
    column units (pandas has no units of its own)."""
    table = _to_table(stars)
    frame = table.to_pandas()
    frame.attrs.update(
        catalog=stars.catalog,
        epoch=stars.epoch,
        units={c: str(table[c].unit) for c in table.colnames if table[c].unit is not None},
    )
    return frame
