"""The chance-identification model behind a Pyramid identification's false-match probability
(``false_match``'s binomial model applied to the identifier's own steps 5–8).

**The triad's prior.** A kernel's unique candidate triangle may itself be a coincidence. Mortari
et al. (2004, p. 177) give the frequency of such a spurious polygon match (thesis §5.4.1 d: not
in the thesis' implementation); for a triad it is written out here for a catalogue of N stars
spread evenly over the sky (density ρ = N / 4π). The expected number of catalogue assignments
(I, J, K) whose three separations all match the triad's within ±δθ is

    E = N f_i · [ρ f_j · 2π sin θ_ij · 2δθ] · [ρ f_k · (2δθ)² / sin γ_k]
      = c · (N³ δθ³ / π) · f_i f_j f_k · sin θ_ij sin θ_ik sin θ_jk / |b_i · (b_j × b_k)|:

J lies in the band of width 2δθ around I; K in the parallelogram where the bands around I and
J cross, at the triangle's angle γ_k, sin γ_k = |b_i · (b_j × b_k)| / (sin θ_ik sin θ_jk). f_x is
the fraction of catalogue stars that pass observed star x's magnitude and colour filters; c = 1
when the mirror test drops the mirror triangles of every triad (one crossing of the bands) and 2
otherwise (both). A search meets a spurious unique triad with probability at most E (Markov).

**The stars beyond the triad.** Given a wrong triad, the identifier assigns every other observed
star the unique catalogue star whose separations to the triad's three stars all match within
δθ (``reference`` steps 6–7; the first such star confirms the pyramid). Under a wrong attitude
an observed direction gets such a star by chance when one lies in the intersection of three
annuli of half-width δθ around the triad's stars: a region of area ≈ (2δθ)² (the bands cross
at the predicted position; two of them at a right angle bound a 2δθ × 2δθ square, the third
only trims it). With the identification catalogue's mean density ρ = N / 4π a tested star is
identified by chance with probability

    p = 1 − exp(−ρ (2δθ)²),

and with k of the n − 3 observed stars beyond the triad identified (the confirming star
included) the kernel's false-match probability is

    P = min(1, T · min(1, E) · P(X ≥ k)),   X ~ Binomial(n − 3, p),

T the kernels tried (a Bonferroni bound over the hypotheses the search looked at); n = 3 gives
P = min(1, T · E). The model ignores the clustering of catalogue stars and the real
intersections' shapes; the calibration experiment measures how far that moves it, and
``tests/startrack_jax/test_spurious_triangles.py`` checks E against the triangles the search
finds on random triads. Plain Python: the reference identifier (numpy, scipy:
``pyramid_false_match``) and the batched one (JAX) both take p and the scale c N³ δθ³ / π from
here.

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


def spurious_triangle_scale(n_catalogue: int, tolerance_arcsec: float, handed: bool) -> float:
    """c · N³ δθ³ / π of the triad's prior E (module docstring); ``handed``: the mirror test
    drops mirror triangles of every triad (c = 1; else c = 2)."""
    d = tolerance_arcsec * ARCSEC
    return (1.0 if handed else 2.0) * float(n_catalogue) ** 3 * d**3 / math.pi


def spurious_triangles(scale: float, fractions: np.ndarray, triad: np.ndarray) -> float:
    """E for the observed triad ``triad`` ``(3, 3)`` (unit vectors b_i, b_j, b_k) whose stars
    pass the fractions ``fractions`` ``(3,)`` of the catalogue's filters (module docstring);
    inf for a collinear triad."""
    b_i, b_j, b_k = triad
    sines = (
        np.linalg.norm(np.cross(b_i, b_j))
        * np.linalg.norm(np.cross(b_i, b_k))
        * np.linalg.norm(np.cross(b_j, b_k))
    )
    volume = abs(float(b_i @ np.cross(b_j, b_k)))
    if volume == 0.0:
        return math.inf
    return float(scale * np.prod(fractions) * sines / volume)


def pyramid_false_match(
    local: np.ndarray,
    n: int,
    expected_spurious: float,
    n_catalogue: int,
    tolerance_arcsec: float,
    n_tried: int,
) -> float:
    """Step 8's P for a kernel's identities ``local`` (the triad and, n > 3, the stars beyond
    it) with the triad's prior E = ``expected_spurious`` (scipy's binomial: the oracle the
    batched identifier's jax.scipy betainc is checked against)."""
    k = int(np.sum(local >= 0)) - 3
    p = chance_identification_probability(n_catalogue, tolerance_arcsec)
    tail = float(stats.binom.sf(k - 1, n - 3, p)) if k > 0 else 1.0
    return float(min(1.0, n_tried * min(1.0, expected_spurious) * tail))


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
    "spurious_triangle_scale",
    "spurious_triangles",
]
