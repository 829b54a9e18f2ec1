"""Unit vectors, RA/Dec and the local tangent plane (east, north) of catalogue positions, and
proper motions as tangent vectors (app. B.1.3): the spherical geometry READCAT and PROC_CAT
share."""

from __future__ import annotations

import numpy as np

from .table import StarTable


def tangent_basis(ra: np.ndarray, dec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors towards increasing α (p) and δ (q) at (α, δ), each ``(n, 3)``."""
    sa, ca, sd, cd = np.sin(ra), np.cos(ra), np.sin(dec), np.cos(dec)
    p = np.stack([-sa, ca, np.zeros_like(ra)], axis=1)
    q = np.stack([-sd * ca, -sd * sa, cd], axis=1)
    return p, q


def ra_dec(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(α in [0, 2π], δ) [rad] of vectors ``(n, 3)`` (Eq. 4.4–4.6 inverted)."""
    ra = np.mod(np.arctan2(u[:, 1], u[:, 0]), 2.0 * np.pi)
    return ra, np.arctan2(u[:, 2], np.hypot(u[:, 0], u[:, 1]))


def proper_motion_vectors(table: StarTable) -> np.ndarray:
    """Proper motion as tangent vectors μ_α* p + μ_δ q [rad/yr], ``(n, 3)``, NaN if not given."""
    p, q = tangent_basis(table.ra, table.dec)
    return table.pm_ra[:, None] * p + table.pm_dec[:, None] * q


def tangent_components(
    mu: np.ndarray, u: np.ndarray, ra: np.ndarray, dec: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(μ_α*, μ_δ) of the part of ``mu`` perpendicular to the unit vectors ``u`` at (α, δ)."""
    mu = mu - np.sum(mu * u, axis=1, keepdims=True) * u
    p, q = tangent_basis(ra, dec)
    return np.sum(mu * p, axis=1), np.sum(mu * q, axis=1)
