"""A numpy oracle of ``starid.tracking`` (its module docstring is the specification), written
independently of the JAX kernel: association by brute force over the whole catalogue (no cell
table), Wahba by SVD (``attitude.estimate_attitude``) after each pass, the binomial tail by
scipy. One scene at a time."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from startrack_jax.attitude import estimate_attitude
from startrack_jax.starid.config import ARCSEC, Status


def track_scene(
    vectors,
    magnitudes,
    catalogue,
    densities,
    prior,
    error_rad,
    sigma_arcsec,
    k_sigma=5.0,
    max_false_match=1e-6,
    min_matches=3,
    max_stars=16,
    magnitude_tolerance=None,
    catalogue_magnitudes=None,
    density_at=None,
    withheld=None,
):
    """(ids, status, attitude, P, k) of one scene; ``density_at(boresight)`` gives ρ [sr⁻¹];
    ``withheld``: ``(N,)`` bool, catalogue stars never associated (None: none)."""
    v = np.asarray(vectors, np.float64)
    valid = np.all(np.isfinite(v), axis=1)
    if magnitude_tolerance is not None:
        valid &= np.isfinite(magnitudes)
    use = np.flatnonzero(valid)[:max_stars]
    b = v[use]
    n = len(use)
    tight = k_sigma * sigma_arcsec * ARCSEC
    wide = error_rad + tight
    att = np.asarray(prior, np.float64)
    ids = np.full(n, -1)
    for window in (wide, math.sqrt(wide * tight), tight):
        r = b @ att  # Aᵀ b
        cos = r @ catalogue.T  # (n, N)
        inside = cos >= math.cos(window)
        if magnitude_tolerance is not None:
            diff = np.abs(np.asarray(magnitudes)[use][:, None] - catalogue_magnitudes[None])
            inside &= ~(diff >= magnitude_tolerance)
        nearest = np.argmax(np.where(inside, cos, -2), 1)
        unique = inside.sum(1) == 1
        if withheld is not None:
            unique &= ~withheld[nearest]
        ids = np.where(unique, nearest, -1)
        if np.sum(ids >= 0) >= 2:
            att = estimate_attitude(b[ids >= 0], catalogue[ids[ids >= 0]])
    k = int(np.sum(ids >= 0))
    rho = density_at(prior[2])
    p = -math.expm1(-rho * math.pi * wide**2)
    prob = min(1.0, float(stats.binom.sf(k - 1, n, p))) if k > 0 else 1.0
    jump = math.acos(min(1.0, max(-1.0, (np.trace(att @ np.asarray(prior).T) - 1) / 2)))
    ok = k >= min_matches and prob <= max_false_match and jump <= wide
    status = (
        Status.IDENTIFIED
        if ok
        else Status.TOO_FEW_STARS
        if n < min_matches
        else Status.REJECTED
        if k >= min_matches
        else Status.NO_MATCH
    )
    out = np.full(len(v), -1)
    if ok:
        out[use] = ids
    return out, int(status), att if ok else np.full((3, 3), np.nan), prob, k
