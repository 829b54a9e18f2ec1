"""The binomial false-match model against scipy and a Monte Carlo of random fields."""

import numpy as np
import pytest
from scipy import stats

from startrack_jax.starid.false_match import (
    binomial_tail,
    chance_match_probability,
    false_match_probability,
)


@pytest.mark.parametrize(
    "k,n,p", [(1, 10, 0.01), (5, 20, 0.1), (12, 30, 2e-4), (0, 5, 0.3), (6, 5, 0.3), (40, 60, 1e-3)]
)
def test_binomial_tail_against_scipy(k, n, p):
    assert float(binomial_tail(k, n, p)) == pytest.approx(
        stats.binom.sf(k - 1, n, p), rel=1e-9, abs=1e-300
    )


def test_chance_probability_matches_random_points():
    # Monte Carlo: a unit square with Poisson catalogue stars of density rho; the fraction of
    # random probes with a star within r is 1 − exp(−rho π r²). 20000 probes: binomial σ.
    rng = np.random.default_rng(3)
    rho, r, probes = 400.0, 0.02, 20000
    stars = rng.uniform(0, 1, (rng.poisson(rho * 1.44), 2)) * 1.2 - 0.1  # margin 0.1
    pts = rng.uniform(0, 1, (probes, 2))
    d = np.min(np.hypot(*(pts[:, None, :] - stars[None]).transpose(2, 0, 1)), axis=1)
    hit = np.mean(d < r)
    p = float(chance_match_probability(rho, r))
    assert abs(hit - p) < 4 * np.sqrt(p * (1 - p) / probes)


def test_trials_and_cap():
    p1 = float(false_match_probability(3, 10, 1e4, 1e-3, 1))
    assert float(false_match_probability(3, 10, 1e4, 1e-3, 7)) == pytest.approx(7 * p1)
    assert float(false_match_probability(0, 10, 1e4, 1e-3, 7)) == 1.0
