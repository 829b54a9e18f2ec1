"""READCAT (thesis §4.2.1, app. B.1.3): drop binary/multiple entries on request, propagate
positions to the mission epoch with the proper motions, add the instrumental magnitude of
Eq. (4.1) as band ``"mi"`` and cut at a limiting visual magnitude."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .table import StarTable
from .tangent import proper_motion_vectors, ra_dec, tangent_components

INSTRUMENTAL_BAND = "mi"  # band name of m_i, Eq. (4.1) (two letters: fits the storage header)


def propagate_proper_motion(table: StarTable, epoch: float) -> StarTable:
    """Positions, proper motions and parallaxes at Julian ``epoch`` (app. B.1.3).

    Rigorous space motion with zero radial velocity (``StarTable`` carries none): the star moves
    on a straight line at constant velocity, so its direction at Δt = epoch − table.epoch is
    u(Δt) = (u₀ + Δt μ)/s, s = ‖u₀ + Δt μ‖, with μ = μ_α* p + μ_δ q the proper motion as a tangent
    vector [rad/yr]. The distance grows by s, so the parallax becomes ϖ/s and the proper motion
    (μ − (μ·u)u)/s, resolved on the local (α, δ) axes at the new position. The direction does not
    depend on the parallax, which may be missing. Stars with NaN proper motion keep their
    position, proper motion and parallax (only the table's epoch changes).
    """
    dt = float(epoch) - table.epoch
    moving = np.isfinite(table.pm_ra) & np.isfinite(table.pm_dec)
    mu = proper_motion_vectors(table)
    w = table.unit_vectors() + dt * mu
    s = np.linalg.norm(w, axis=1)
    u = w / s[:, None]
    ra, dec = ra_dec(u)
    pm_ra, pm_dec = tangent_components(mu / s[:, None], u, ra, dec)
    keep = lambda new, old: np.where(moving, new, old)  # noqa: E731
    return replace(
        table,
        epoch=float(epoch),
        ra=keep(ra, table.ra),
        dec=keep(dec, table.dec),
        pm_ra=keep(pm_ra, table.pm_ra),
        pm_dec=keep(pm_dec, table.pm_dec),
        parallax=keep(table.parallax / s, table.parallax),
    )


def instrumental_magnitude(table: StarTable, k_bv: float = 0.0, k_vi: float = 0.0) -> np.ndarray:
    """m_i = m_V + k_bv (B − V) + k_vi (V − I) [mag], Eq. (4.1).

    A term with a zero factor is left out, so with the thesis' k_bv = k_vi = 0 m_i is V even
    where a colour is missing.
    """
    m = np.array(table.magnitude("V"), dtype=np.float64)
    if k_bv:
        m = m + k_bv * table.colour("B", "V")
    if k_vi:
        m = m + k_vi * table.colour("V", "I")
    return m


def readcat_steps(
    table: StarTable, epoch: float | None, exclude_multiple: bool, k_bv: float, k_vi: float
) -> StarTable:
    """READCAT without the magnitude cut: multiple-star flags, epoch, Eq. (4.1)."""
    if exclude_multiple:
        if "multiple" not in table.flags:
            raise KeyError(f"{table.catalog} has no 'multiple' flag; flags {sorted(table.flags)}")
        table = table.select(~table.flags["multiple"])
    if epoch is not None:
        table = propagate_proper_motion(table, epoch)
    mi = instrumental_magnitude(table, k_bv, k_vi)
    return replace(table, magnitudes={**table.magnitudes, INSTRUMENTAL_BAND: mi})


def read_catalog(
    table: StarTable,
    magnitude_limit: float,
    epoch: float | None = None,
    exclude_multiple: bool = False,
    k_bv: float = 0.0,
    k_vi: float = 0.0,
    limit_band: str = "V",
) -> StarTable:
    """READCAT (§4.2.1): the stars of ``table`` a star tracker catalogue starts from.

    Args:
        table: the source catalogue (Hipparcos in the thesis).
        magnitude_limit: stars fainter than this in ``limit_band`` (or without a magnitude
            there) are dropped.
        epoch: mission epoch [Julian year] to propagate positions to (``propagate_proper_motion``);
            None keeps the catalogue epoch.
        exclude_multiple: drop entries flagged ``multiple`` (binary/multiple systems).
        k_bv, k_vi: factors of Eq. (4.1); m_i is added as band ``INSTRUMENTAL_BAND`` ("mi").
        limit_band: band of the cut; the thesis cuts in visual magnitude V.

    Returns:
        The selected stars in catalogue order (PROC_CAT sorts them).
    """
    table = readcat_steps(table, epoch, exclude_multiple, k_bv, k_vi)
    return table.select(table.magnitude(limit_band) <= magnitude_limit)
