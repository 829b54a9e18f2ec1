"""The chance-identification model behind a Pyramid identification's false-match probability
(``false_match``'s binomial model applied to the identifier's own step 7).

After a confirmed pyramid (triad + fourth star) the identifier assigns every other observed
star the unique catalogue star whose separations to the triad's three stars all match within
δθ (``reference`` step 7). Under a wrong attitude an observed direction gets such a star by
chance when one lies in the intersection of three annuli of half-width δθ around the triad's
stars: a region of area ≈ (2δθ)² (the bands cross at the predicted position; two of them at a
right angle bound a 2δθ × 2δθ square, the third only trims it). With the identification
catalogue's mean density ρ = N / 4π a tested star is identified by chance with probability

    p = 1 − exp(−ρ (2δθ)²),

and with k of the n observed stars beyond the pyramid identified the false-match probability
is P = T · P(X ≥ k), X ~ Binomial(n, p), T the kernels tried (a Bonferroni bound over the
hypotheses the search looked at), 1 when k = 0 (nothing beyond the pyramid checked it). The
model ignores the clustering of catalogue stars and the real intersection's shape; the
calibration experiment measures how far that moves it. Plain Python: the reference identifier
(numpy, scipy: ``pyramid_false_match``) and the batched one (JAX) both take p from here.

The reference's other trust rules live here too, in numpy: the whole match's handedness
(``proper_match``, the mirror test of step 8) and the position check of step 7
(``near_prediction``: a candidate within ``POSITION_FACTOR`` δθ of where the triad's attitude
puts it). The position check keeps the (2δθ)² region above honest: without it a star is also
matched at the second crossing of the three bands, the reflection of the first through the
triad, which for a nearly collinear triad lies within δθ of all three separations too.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from .config import ARCSEC, COLLINEAR, POSITION_FACTOR


def chance_identification_probability(n_catalogue: int, tolerance_arcsec: float) -> float:
    """p = 1 − exp(−ρ (2δθ)²), ρ = N/4π (module docstring)."""
    rho = n_catalogue / (4 * math.pi)
    d = 2 * tolerance_arcsec * ARCSEC
    return -math.expm1(-rho * d * d)


def pyramid_false_match(
    local: np.ndarray,
    n: int,
    confirmed: bool,
    n_catalogue: int,
    tolerance_arcsec: float,
    n_tried: int,
) -> float:
    """Step 8's P for a confirmed kernel's identities ``local`` (scipy's binomial: the
    oracle the batched identifier's jax.scipy betainc is checked against)."""
    n_pyr = 4 if confirmed else 3
    k = int(np.sum(local >= 0)) - n_pyr
    if k <= 0:
        return 1.0
    p = chance_identification_probability(n_catalogue, tolerance_arcsec)
    return float(min(1.0, n_tried * stats.binom.sf(k - 1, n - n_pyr, p)))


def proper_match(v: np.ndarray, catalog_vectors: np.ndarray, local: np.ndarray) -> bool:
    """Whether the identified stars fit the sky with a rotation, not a reflection:
    det(Σ b rᵀ) > ``COLLINEAR`` over the identified entries (``reference`` step 8)."""
    got = local >= 0
    return bool(np.linalg.det(v[got].T @ catalog_vectors[local[got]]) > COLLINEAR)


def near_prediction(
    observed: np.ndarray, attitude: np.ndarray, catalog_vectors: np.ndarray, delta: float
) -> np.ndarray:
    """``reference`` step 7's position check: whether each catalogue star ``(m, 3)`` lies
    within ``POSITION_FACTOR`` · δθ [rad] of the observed direction ``(3,)`` under the
    attitude ``(3, 3)`` (rows: tracker axes in the catalogue frame); ``(m,)`` bool."""
    cosine = (catalog_vectors @ attitude.T) @ observed
    return cosine >= math.cos(min(POSITION_FACTOR * delta, math.pi))


__all__ = [
    "chance_identification_probability",
    "near_prediction",
    "proper_match",
    "pyramid_false_match",
]
