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

*Confusable* catalogue stars (``confusable_stars``, ``PyramidConfig.withhold_confusable``):
uniqueness among the identification catalogue's candidates does not make an identity safe
when the sky holds another star the observed one may be — a close pair whose other member
was missed or failed a test by noise, or a star below the identification catalogue's limit
beside a catalogue star that was not detected. A catalogue star C is confusable when one of
its close neighbours X (``pairs``: the deeper catalogue the scenes come from) would pass the
tests for C after the largest errors the identifier tolerates: X within (``POSITION_FACTOR``
+ 1) δθ of C (the region a candidate is accepted in reaches ``POSITION_FACTOR`` δθ from the
observed direction, which may itself be δθ from X) and, under the magnitude filter of
tolerance t, |m_X − m_C| < 2t (an observed magnitude t from X's passes within t of C's; a NaN
magnitude passes, as in the filters). A confusable star is never an identity the identifier
gives: a triad holding one is not used (the kernel is not confirmed, the next is tried), and
a confirmation or remaining star whose unique candidate is one is left unidentified (−1; it
does not count among the k identified stars).
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np
from jaxtyping import ArrayLike, Bool
from scipy import stats

from .config import ARCSEC, COLLINEAR, POSITION_FACTOR, PyramidConfig, confusion_radius
from .pairs import PairDatabase


def confusable_stars(
    close_separations: ArrayLike,
    close_magnitudes: ArrayLike,
    magnitudes: ArrayLike,
    radius: ArrayLike,
    magnitude_tol: ArrayLike | None,
    xp: ModuleType = np,
) -> Bool[ArrayLike, " N"]:
    """Which catalogue stars are confusable (module docstring): ``(N,)`` bool.

    Args:
        close_separations, close_magnitudes: ``PairDatabase`` fields, ``(N, K)`` [rad], [mag].
        magnitudes: catalogue magnitudes ``(N,)``.
        radius: the confusion radius [rad]: ``confusion_radius(δθ)`` for the Pyramid, 2 k σ
            for the tracker (``tracking`` step 2); magnitude_tol: the filter's t [mag], None
            when it is off.
        xp: the array module (numpy for the reference, jax.numpy inside the batched one).
    """
    near = xp.asarray(close_separations) < radius
    if magnitude_tol is not None:
        gap = xp.abs(xp.asarray(close_magnitudes) - xp.asarray(magnitudes)[:, None])
        near &= ~(gap >= 2 * magnitude_tol)
    return xp.any(near, axis=1)


def withheld_stars(database: PairDatabase, config: PyramidConfig) -> np.ndarray:
    """The reference's ``(N,)`` bool: ``confusable_stars`` of a ``PairDatabase`` under the
    config's δθ and magnitude filter, or none when ``withhold_confusable`` is off."""
    if not config.withhold_confusable:
        return np.zeros(database.n_stars, bool)
    return confusable_stars(
        database.close_separations,
        database.close_magnitudes,
        database.magnitudes,
        confusion_radius(config.tolerance_arcsec * ARCSEC),
        config.magnitude_tolerance,
    )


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
    "confusable_stars",
    "near_prediction",
    "proper_match",
    "pyramid_false_match",
    "withheld_stars",
]
