"""How likely an accepted match is a coincidence: the binomial model of chance matches.

Model (as tetra3's verification, written out so that it can be checked): a wrong attitude puts
the observed stars at positions unrelated to the catalogue. Near the predicted field the
catalogue stars used for matching have a surface density ρ = M / Ω (M stars in a field of
solid angle Ω), so a random observed position has a catalogue star within the match radius r
with probability (Poisson)

    p = 1 − exp(−ρ π r²).

Of the n observed stars not used to fix the attitude, the number X that match by chance is
then Binomial(n, p), and the probability that a wrong attitude matches at least k of them is

    P(X ≥ k) = I_p(k, n − k + 1)     (regularised incomplete beta; 1 for k = 0).

An attitude found after trying T hypotheses (kernels, candidate triangles, scale hypotheses)
gets the Bonferroni bound T · P(X ≥ k) (capped at 1): the *false-match probability* the
identifiers report and accept by. It ignores that catalogue stars cluster (the Milky Way)
and that observed stars cluster around real stars; the calibration experiment measures how
far that moves it.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.scipy.special import betainc, gammaln, xlog1py, xlogy
from jaxtyping import Array, ArrayLike, Float


def chance_match_probability(
    density_per_sr: Float[ArrayLike, "..."], radius_rad: Float[ArrayLike, "..."]
) -> Float[Array, "..."]:
    """p = 1 − exp(−ρ π r²): a random direction has a catalogue star within r (Poisson)."""
    rho = jnp.asarray(density_per_sr, jnp.float64)
    r = jnp.asarray(radius_rad, jnp.float64)
    return -jnp.expm1(-rho * jnp.pi * r * r)


def binomial_tail(
    k: ArrayLike, n: ArrayLike, p: ArrayLike, n_max: int | None = None
) -> Float[Array, "..."]:
    """P(X ≥ k) for X ~ Binomial(n, p): I_p(k, n − k + 1); 1 for k ≤ 0, 0 for k > n.

    With a static ``n_max`` ≥ every n, the tail is summed term by term instead,
    Σ_{j=k}^{n} C(n, j) pʲ (1 − p)ⁿ⁻ʲ (log-space terms, n_max + 1 of them): the same number
    to rounding, and much cheaper than the incomplete beta's continued fraction for small n.
    """
    k = jnp.asarray(k, jnp.float64)
    n = jnp.asarray(n, jnp.float64)
    p = jnp.clip(jnp.asarray(p, jnp.float64), 0.0, 1.0)
    if n_max is not None:
        j = jnp.arange(n_max + 1, dtype=jnp.float64)
        kk, nn, pp = (x[..., None] for x in (k, n, p))
        log_c = gammaln(nn + 1) - gammaln(j + 1) - gammaln(jnp.maximum(nn - j, 0) + 1)
        log_t = log_c + xlogy(j, pp) + xlog1py(nn - j, -pp)
        terms = jnp.where((j >= kk) & (j <= nn), jnp.exp(log_t), 0.0)
        return jnp.where(k <= 0, 1.0, jnp.minimum(jnp.sum(terms, axis=-1), 1.0))
    inside = (k >= 1) & (k <= n)
    tail = betainc(jnp.where(inside, k, 1.0), jnp.where(inside, n - k + 1, 1.0), p)
    return jnp.where(k <= 0, 1.0, jnp.where(k > n, 0.0, tail))


def false_match_probability(
    n_matched: ArrayLike,
    n_tested: ArrayLike,
    density_per_sr: ArrayLike,
    radius_rad: ArrayLike,
    n_trials: ArrayLike = 1,
    n_max: int | None = None,
) -> Float[Array, "..."]:
    """min(1, T · P(X ≥ k)) (module docstring): k = ``n_matched`` of ``n_tested`` observed stars
    matched within ``radius_rad`` of a catalogue of ``density_per_sr`` stars per steradian,
    after ``n_trials`` hypotheses (``n_max``: as ``binomial_tail``)."""
    p = chance_match_probability(density_per_sr, radius_rad)
    tail = binomial_tail(n_matched, n_tested, p, n_max)
    return jnp.minimum(1.0, jnp.asarray(n_trials, jnp.float64) * tail)


__all__ = ["binomial_tail", "chance_match_probability", "false_match_probability"]
