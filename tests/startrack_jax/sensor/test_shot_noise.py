"""The frame Poisson sampler against the Poisson law (scipy's pmf) and its own structure.

Each χ² test compares a seeded sample with scipy.stats.poisson's probabilities; it fails with
probability 1e-4 under the law (a fixed seed makes it deterministic), so a sampler off the
law by more than the counting noise of 2·10⁵ draws fails it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from startrack_jax.sensor import shot_noise
from startrack_jax.sensor.shot_noise import log_factorial, poisson

P_FAIL = 1e-4


def chi2_p_value(x: np.ndarray, lam: float) -> float:
    """p-value of Pearson's χ² of ``x`` against Poisson(λ), bins with ≥ 20 expected counts
    (the tails pooled)."""
    n = x.size
    lo, hi = int(stats.poisson.ppf(20 / n, lam)), int(stats.poisson.isf(20 / n, lam))
    edges = np.arange(lo, hi + 1)  # bins (-inf, lo], lo+1, ..., (hi-1, inf)
    observed = np.bincount(np.clip(x, lo, hi).astype(int) - lo, minlength=hi - lo + 1)
    cdf = stats.poisson.cdf(edges, lam)
    expected = n * np.diff(np.concatenate([[0.0], cdf[:-1], [1.0]]))
    chi2 = np.sum((observed - expected) ** 2 / expected)
    return float(stats.chi2.sf(chi2, len(expected) - 1))


@pytest.mark.parametrize("lam", [0.3, 3.0, 9.99, 10.0, 37.5, 1000.0, 1e5])
def test_counts_follow_the_poisson_law(lam):
    x = np.asarray(poisson(jax.random.PRNGKey(7), jnp.full(200_000, lam)))
    assert np.all(x == np.round(x)) and x.min() >= 0
    assert chi2_p_value(x, lam) > P_FAIL


def test_a_mixed_frame_over_several_chunks_follows_the_law_per_level():
    # chunks of a frame larger than CHUNK, λ alternating between a small value (inversion),
    # λ = 10 (the most PTRS rejects) and a star-core value; each λ's counts tested apart
    levels = np.array([0.0, 2.5, 10.0, 4.0e4])
    lam = np.tile(levels, 3 * shot_noise.CHUNK // len(levels) + 7)
    x = np.asarray(poisson(jax.random.PRNGKey(11), jnp.asarray(lam)))
    assert x.shape == lam.shape and np.all(x[lam == 0] == 0)
    for level in levels[1:]:
        assert chi2_p_value(x[lam == level], level) > P_FAIL


def test_the_buffer_overflow_path_keeps_the_law():
    # λ just above 10: 25 % PTRS rejects, so most of the deepest buffers overflow and rely on
    # the in-place draw; and a frame of λ < 10 only, drawn in place by inversion
    x = np.asarray(poisson(jax.random.PRNGKey(5), jnp.full(100_000, 10.0)))
    assert chi2_p_value(x, 10.0) > P_FAIL
    lam = jnp.full(2 * shot_noise.CHUNK, 6.0)
    assert chi2_p_value(np.asarray(poisson(jax.random.PRNGKey(6), lam)), 6.0) > P_FAIL


def test_in_place_draw_alone_follows_the_law_and_leaves_the_rest():
    lam = jnp.concatenate([jnp.full(50_000, 4.0), jnp.full(50_000, 300.0)])
    todo = jnp.arange(100_000) % 2 == 0
    value = jnp.full(100_000, -1.0)
    x = np.asarray(shot_noise._draw_in_place(jax.random.PRNGKey(3), lam, value, todo))
    assert np.all(x[1::2] == -1)
    assert chi2_p_value(x[0:50_000:2], 4.0) > P_FAIL
    assert chi2_p_value(x[50_000::2], 300.0) > P_FAIL


def test_log_factorial_matches_the_c_library():
    # the series' truncation (6e-14 at k = 0) plus float64 rounding of values up to 1e7
    k = np.concatenate([np.arange(0, 60), np.geomspace(60, 2e6, 200).round()])
    ours = np.asarray(log_factorial(jnp.asarray(k)))
    ref = np.array([math.lgamma(v + 1) for v in k])
    assert np.all(np.abs(ours - ref) <= 1e-13 + 8 * np.finfo(float).eps * np.abs(ref))


def test_vmap_equals_loop_and_shape_dtype_and_no_gradient():
    keys = jax.random.split(jax.random.PRNGKey(2), 3)
    lam = jnp.asarray(np.random.default_rng(0).uniform(0, 2000, (3, 1, 40, 50)))
    batched = jax.jit(jax.vmap(poisson))(keys, lam)
    assert batched.shape == lam.shape and batched.dtype == lam.dtype
    for i in range(3):
        assert np.array_equal(batched[i], poisson(keys[i], lam[i]))
    grad = jax.grad(lambda x: jnp.sum(poisson(keys[0], x)))(lam[0])
    assert np.all(grad == 0)
