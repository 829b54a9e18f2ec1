"""Runners for the appendix tables: residual stellar aberration (Table B.1, Eqs B.1–B.2),
gravitational light deflection (Eq. B.5, Table B.2) and the magnitude scale (Eq. C.1,
Table C.1). Each row's input (a velocity error, an escape velocity, a magnitude) is the thesis'
own; the output is computed here, by ``catalog.aberrate`` for Table B.1."""

from __future__ import annotations

import math
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np

from photometry.bands import vega_magnitude
from startrack_jax.catalog.aberration import SPEED_OF_LIGHT, aberrate

from ..results import RunResult

ARCSEC_PER_RAD = 180 * 3600 / math.pi


def _angles_arcsec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles between unit vectors ``(n, 3)`` [″], by atan2 (exact at small angles)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)) * (
        ARCSEC_PER_RAD
    )


@dataclass(frozen=True)
class AberrationResiduals:
    """Table B.1: the largest residual aberration left by an error in the observer's velocity.

    Attributes:
        rows: (label, velocity error [km/s]) for each row of Table B.1 with a velocity error.
        orbit_speed_km_s: the row "no correction" speed, at which Eq. (B.1) and Eq. (B.2) are
            compared (the table's last row).
        n_directions: star directions per half-plane, spread over angles 0–180° from the
            velocity (the largest displacement lies at 90°, the largest B.1/B.2 gap at 45°).
    """

    rows: tuple[tuple[str, float], ...] = ()
    orbit_speed_km_s: float = 38.06
    n_directions: int = 20001


def run_aberration_residuals(p: AberrationResiduals, seed: int) -> RunResult:
    theta = np.linspace(0.0, math.pi, p.n_directions)
    stars = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)
    q, speeds, residuals = {}, [], []
    for label, speed in p.rows:
        # a velocity error Δv leaves R′(v) − R′(v − Δv) ≈ the aberration of Δv alone (Eq. B.2)
        moved = np.asarray(aberrate(stars, np.array([speed * 1e3, 0.0, 0.0])))
        residual = float(_angles_arcsec(stars, moved).max())
        q[f"Table B.1 maximum residual aberration [arcsec]: {label}"] = residual
        speeds.append(speed)
        residuals.append(residual)
    v = np.array([p.orbit_speed_km_s * 1e3, 0.0, 0.0])
    exact = np.asarray(aberrate(stars, v, exact=True))
    first_order = np.asarray(aberrate(stars, v, exact=False))
    q["Table B.1 maximum difference Eq. (B.1) - Eq. (B.2) [arcsec]"] = float(
        _angles_arcsec(exact, first_order).max()
    )
    fig, ax = plt.subplots(figsize=(6, 4))
    grid = np.geomspace(min(speeds, default=0.01), max(speeds, default=40.0), 50)
    ax.plot(grid, grid * 1e3 / SPEED_OF_LIGHT * ARCSEC_PER_RAD, "-", lw=0.8, label="v/c")
    ax.plot(speeds, residuals, "o", label="ours (catalog.aberrate, Eq. B.2)")
    ax.set(
        xlabel="velocity error [km/s]",
        ylabel="maximum residual aberration [″]",
        xscale="log",
        yscale="log",
        title="Table B.1",
    )
    ax.legend()
    return RunResult(q, {}, {"table_b_1": fig})


@dataclass(frozen=True)
class GravitationalDeflection:
    """Eq. (B.5) for a grazing ray, δ = 2 (v_esc/c)² (d = R), at the bodies of Table B.2; at a
    closest approach d = 1 AU · sin(elongation) from the Sun, δ = 4GM/(c²d) with astropy's GM☉
    (the text after Table B.2); and the escape velocities √(2GM/R) of the bodies astropy has
    constants for, an independent check of the table's inputs.

    Attributes:
        bodies: (name, escape velocity [km/s]) as Table B.2 lists them.
        elongation_deg: the Sun–star angle of the elongation case [deg].
    """

    bodies: tuple[tuple[str, float], ...] = ()
    elongation_deg: float = 22.5


def run_gravitational_deflection(p: GravitationalDeflection, seed: int) -> RunResult:
    from astropy import constants, units

    q, names, deflections = {}, [], []
    for name, escape in p.bodies:
        delta = 2 * (escape * 1e3 / SPEED_OF_LIGHT) ** 2 * ARCSEC_PER_RAD  # Eq. B.5, d = R
        q[f"Table B.2 grazing deflection [arcsec]: {name}"] = delta
        names.append(name)
        deflections.append(delta)
    closest = units.au.to(units.m) * math.sin(math.radians(p.elongation_deg))
    q[f"Eq. B.5 deflection at {p.elongation_deg:g} deg from the Sun [arcsec]"] = (
        4 * constants.GM_sun.si.value / (SPEED_OF_LIGHT**2 * closest) * ARCSEC_PER_RAD
    )
    for name, gm, radius in (
        ("Sun", constants.GM_sun, constants.R_sun),
        ("Jupiter", constants.GM_jup, constants.R_jup),
        ("Earth", constants.GM_earth, constants.R_earth),
    ):
        escape = math.sqrt(2 * gm.si.value / radius.si.value) / 1e3
        q[f"escape velocity from astropy's GM and R [km/s]: {name}"] = escape
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.arange(len(names))
    ax.semilogy(x, deflections, "o", label="ours, Eq. B.5")
    ax.set_xticks(x, names, rotation=45)
    ax.set(ylabel="grazing deflection [″]", title="Table B.2")
    ax.legend()
    fig.tight_layout()
    return RunResult(q, {}, {"table_b_2": fig})


@dataclass(frozen=True)
class MagnitudeScale:
    """Table C.1: brightness relative to Vega, B/B_Vega = 10^(−0.4 (m − m_Vega)) (Eq. C.1), with
    Vega's V magnitude from ``photometry.bands`` (0.03).

    Attributes:
        bodies: (name, visual magnitude) as Table C.1 lists them.
    """

    bodies: tuple[tuple[str, float], ...] = ()


def run_magnitude_scale(p: MagnitudeScale, seed: int) -> RunResult:
    vega = vega_magnitude("V")
    q = {}
    for name, m in p.bodies:
        q[f"Table C.1 brightness relative to Vega: {name}"] = 10 ** (-0.4 * (m - vega))
    fig, ax = plt.subplots(figsize=(6, 4))
    m = np.array([m for _, m in p.bodies])
    ax.semilogy(m, 10 ** (-0.4 * (m - vega)), "o", label=f"ours, Eq. C.1 (m_Vega = {vega:g})")
    ax.set(xlabel="visual magnitude", ylabel="brightness relative to Vega", title="Table C.1")
    ax.legend()
    return RunResult(q, {}, {"table_c_1": fig})
