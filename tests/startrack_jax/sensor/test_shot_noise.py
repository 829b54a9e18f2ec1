"""``shot_noise.poisson_counts`` against ``scipy.stats.poisson``: χ² goodness of fit of both
samplers from the smallest means to 10⁴ e⁻ and of the CPU default (numpy's) to 10⁶, where
``jax.random.poisson``'s float32 fails; determinism in the key under jit and vmap; bad means
giving NaN, never a count; the backend's choice.

Each χ² test has a false-alarm probability of 1e-4 (fixed seeds: the outcome is reproducible)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError
from scipy import stats

from startrack_jax.sensor.shot_noise import default_sampler, poisson_counts

ALPHA = 1e-4  # per-test false-alarm probability of the χ² test
draw = jax.jit(poisson_counts, static_argnames="sampler")


def _chi2_p(x: np.ndarray, lam: float) -> float:
    """p-value of the χ² test of ``x`` against Poisson(λ), the support cut into ≤ 40 cells
    between its 1e-6 and 1 − 1e-6 quantiles (the two tails as cells of their own)."""
    lo, hi = stats.poisson.ppf([1e-6, 1 - 1e-6], lam)
    edges = np.unique(np.round(np.linspace(lo, hi, 41)))[1:-1]  # cell k: [edges[k-1], edges[k])
    observed = np.histogram(x, np.r_[-np.inf, edges, np.inf])[0]
    p = np.diff(np.r_[0.0, stats.poisson.cdf(edges - 1, lam), 1.0])
    chi2 = float(((observed - p * x.size) ** 2 / (p * x.size)).sum())
    return float(stats.chi2.sf(chi2, observed.size - 1))


@pytest.mark.parametrize("sampler", ["numpy", "jax"])
@pytest.mark.parametrize("lam", [0.05, 3.0, 9.99, 10.0, 37.0, 1e3, 1e4])
def test_counts_are_poisson(lam, sampler):
    x = np.asarray(draw(jax.random.PRNGKey(7), jnp.full((200_000,), lam), sampler=sampler))
    assert x.dtype == np.float64 and np.all(x == np.round(x)) and x.min() >= 0
    assert _chi2_p(x, lam) > ALPHA


@pytest.mark.parametrize("lam", [1e5, 1e6])
def test_the_cpu_sampler_holds_at_the_brightest_pixels(lam):
    x = np.asarray(draw(jax.random.PRNGKey(3), jnp.full((1_000_000,), lam), sampler="numpy"))
    assert _chi2_p(x, lam) > ALPHA


@pytest.mark.parametrize("sampler", ["numpy", "jax"])
def test_a_key_gives_the_same_counts_under_jit_and_vmap(sampler):
    lam = jnp.array([[0.5, 20.0, 3e3]])
    keys = jax.random.split(jax.random.PRNGKey(5), 4)
    batched = np.asarray(jax.vmap(lambda k: draw(k, lam, sampler=sampler))(keys))
    single = np.stack([np.asarray(poisson_counts(k, lam, sampler)) for k in keys])
    np.testing.assert_array_equal(batched, single)
    assert batched.shape == (4, 1, 3) and len({tuple(b.ravel()) for b in batched}) == 4


@pytest.mark.parametrize("sampler", ["numpy", "jax"])
def test_bad_means_give_nan(sampler):
    x = np.asarray(
        draw(jax.random.PRNGKey(0), jnp.array([-1.0, jnp.nan, jnp.inf, 4.0]), sampler=sampler)
    )
    assert np.all(np.isnan(x[:3])) and np.isfinite(x[3])


def test_sampler_choice():
    assert default_sampler() == ("numpy" if jax.default_backend() == "cpu" else "jax")
    # the test run's type-check hook refuses the name first; without it, the ValueError
    with pytest.raises((ValueError, TypeCheckError)):
        poisson_counts(jax.random.PRNGKey(0), jnp.ones(2), "torch")
