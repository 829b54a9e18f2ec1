"""§7.2.9's Poisson-count ratio and App. E's photon-level estimators, against closed forms and
independent Monte Carlo draws (numpy): tolerances are 4σ of each draw's own spread."""

import numpy as np
import pytest
from scipy import special

from startrack_jax.runners.centroid_estimation import (
    FIRST_DARK_RING,
    _airy_loglike,
    _airy_terms,
    airy_centre_fit,
    airy_photons,
    poisson_rms_ratio,
    windowed_centre_of_mass,
)


@pytest.mark.parametrize("iota", [1.0, 3.0, 10.0])
def test_poisson_ratio_matches_a_monte_carlo_of_the_thesis_procedure(iota):
    # §7.2.9's procedure, drawn: N ~ Poisson(ι), a star with N = 0 not detected, a Gaussian
    # error of variance 1/N for the N detected photons; its rms over Eq. 7.14's 1/√ι
    rng = np.random.default_rng(3)
    n = rng.poisson(iota, 400_000)
    n = n[n >= 1]
    squared = rng.standard_normal(n.size) ** 2 / n * iota
    rms = np.sqrt(squared.mean())
    sigma = squared.std() / (2 * rms * np.sqrt(n.size))  # delta method on √mean
    assert abs(poisson_rms_ratio(np.array(iota)) - rms) < 4 * sigma


def test_poisson_ratio_approaches_one_as_one_over_two_iota():
    # E[1/N] = (1/ι)(1 + 1/ι + O(ι⁻²)) for large ι, so r = 1 + 1/(2ι) + O(ι⁻²)
    iota = np.array([1e3, 1e4])
    assert np.allclose(poisson_rms_ratio(iota) - 1, 1 / (2 * iota), rtol=0, atol=4 / iota**2)


def test_airy_photons_follow_the_encircled_energy():
    photons = airy_photons(np.random.default_rng(4), (200_000,))
    radius = np.linalg.norm(photons, axis=-1)
    for v in (1.0, FIRST_DARK_RING, 10.0, 500.0):
        expected = 1 - special.j0(v) ** 2 - special.j1(v) ** 2
        sigma = np.sqrt(expected * (1 - expected) / radius.size)
        assert abs(np.mean(radius <= v) - expected) < 4 * sigma, v


def test_airy_score_has_unit_information_per_photon():
    # Eq. 7.14 in v = πDθ/λ: E[(∂ log p / ∂x)²] = 4 ∫ J₂²/v dv = 1, the score being the fit's
    photons = airy_photons(np.random.default_rng(5), (1, 400_000))
    offset, _, ratio = _airy_terms(photons, np.zeros((1, 2)))
    score = 2 * ratio[0] * offset[0, :, 0]
    sigma = np.std(score**2) / np.sqrt(score.size)
    assert abs(np.mean(score**2) - 1) < 4 * sigma


def test_fit_is_a_maximum_no_lower_than_its_starts():
    photons = airy_photons(np.random.default_rng(6), (50, 300))
    centre, step = airy_centre_fit(photons)
    fitted = _airy_loglike(photons, centre)
    assert np.all(fitted >= _airy_loglike(photons, windowed_centre_of_mass(photons)))
    assert np.all(fitted >= _airy_loglike(photons, np.median(photons, axis=1)))
    # no small move raises the likelihood of a converged fit
    converged = step < 1e-9
    assert converged.mean() > 0.8
    for move in ([1e-4, 0.0], [0.0, -1e-4]):
        moved = _airy_loglike(photons, centre + np.array(move))
        assert np.all(moved[converged] <= fitted[converged] + 1e-9)
