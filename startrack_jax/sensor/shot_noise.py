"""Exact Poisson shot noise for whole frames: the law of ``jax.random.poisson``, drawn faster.

``jax.random.poisson`` draws an array with a vectorised rejection loop that runs until every
element has been accepted. A frame of 10⁶ pixels waits for its slowest pixel (≈ 7 passes of
two uniforms and a log-gamma over every pixel), and its λ < 10 branch runs beside it over
the whole array. ``poisson`` instead:

1. draws one transformed-rejection proposal (PTRS, Hörmann 1993, "The transformed rejection
   method for generating Poisson random variables", the algorithm ``jax.random.poisson``
   and numpy use for λ ≥ 10) for every pixel with λ ≥ 10; 75 % (λ = 10) to 89 % (λ → ∞) are
   accepted;
2. gathers the rejected pixels into a buffer a quarter of the size and draws them again the
   same way, level by level, until the buffer is small;
3. draws whatever is left — the last small buffer, the λ < 10 pixels, and any rejects a
   buffer had no room for — in place, with loops that run until none is left (none, usually,
   at the top level): PTRS proposals for λ ≥ 10, inversion by sequential search of the
   cumulative distribution for λ < 10 (one uniform per pixel).

The law is exactly Poisson(λ), independently per pixel: an accepted PTRS proposal is
Poisson(λ) whatever happened to other pixels (acceptance and value are drawn from the pixel's
own uniforms), and a rejected pixel is redrawn from independent uniforms by an exact method.
Only the random stream differs from ``jax.random.poisson``'s. λ = 0 gives 0.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ..xla_cpu import first_true_long

PTRS_MIN_LAMBDA = 10.0  # PTRS's domain (Hörmann 1993: λ ≥ 10)
_HALF_LOG_2PI = 0.5 * float(np.log(2 * np.pi))
_MIN_BUFFER = 4096  # buffers smaller than this are drawn in place
CHUNK = 65536  # elements drawn together (fastest on a 2-core XLA-CPU box: 16384-131072)


def log_factorial(k: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """log k! for k ≥ 0: Stirling's series at x = k + 9 less log((k+1)…(k+8)); absolute
    error ≲ 1e-13 (the series' next term at x = 9 is 6e-14), relative ≲ 1e-15 for large k."""
    k = jnp.asarray(k)
    x = k + 9.0
    rising = (k + 1) * (k + 2) * (k + 3) * (k + 4) * (k + 5) * (k + 6) * (k + 7) * (k + 8)
    r = 1.0 / (x * x)
    series = (1 / 12 - r * (1 / 360 - r * (1 / 1260 - r * (1 / 1680 - r / 1188)))) / x
    return (x - 0.5) * jnp.log(x) - x + _HALF_LOG_2PI + series - jnp.log(rising)


def _ptrs_proposal(
    key: jax.Array, lam: Float[Array, " n"]
) -> tuple[Float[Array, " n"], Bool[Array, " n"]]:
    """One PTRS proposal per element (Hörmann 1993, algorithm PTRS): (value, accepted).
    Elements with λ < 10 are never accepted (outside PTRS's domain)."""
    big = lam >= PTRS_MIN_LAMBDA
    lam_r = jnp.where(big, lam, 1e5)
    k_u, k_v = jax.random.split(key)
    u = jax.random.uniform(k_u, lam.shape, lam.dtype) - 0.5
    v = jax.random.uniform(k_v, lam.shape, lam.dtype)
    b = 0.931 + 2.53 * jnp.sqrt(lam_r)
    a = -0.059 + 0.02483 * b
    inv_alpha = 1.1239 + 1.1328 / (b - 3.4)
    v_r = 0.9277 - 3.6224 / (b - 2)
    us = 0.5 - jnp.abs(u)
    k = jnp.floor((2 * a / us + b) * u + lam_r + 0.43)
    squeeze = (us >= 0.07) & (v <= v_r)
    reject = (k < 0) | ((us < 0.013) & (v > us))
    log_hat = jnp.log(v * inv_alpha / (a / (us * us) + b))
    log_pmf = -lam_r + k * jnp.log(lam_r) - log_factorial(jnp.maximum(k, 0.0))
    return k, big & (squeeze | (~reject & (log_hat <= log_pmf)))


def _draw_in_place(
    key: jax.Array, lam: Float[Array, " n"], value: Float[Array, " n"], todo: Bool[Array, " n"]
) -> Float[Array, " n"]:
    """``value`` with the ``todo`` elements drawn exactly from Poisson(λ): PTRS proposals
    until accepted (λ ≥ 10), sequential-search inversion (λ < 10). Each loop runs until
    none of its elements is left; nothing runs when nothing is to do (unbatched)."""
    return jax.lax.cond(jnp.any(todo), _draw_loops, lambda *a: a[2], key, lam, value, todo)


def _draw_loops(key: jax.Array, lam: Array, value: Array, todo: Array) -> Array:
    k_ptrs, k_inv = jax.random.split(key)

    def ptrs_body(carry):
        i, value, todo = carry
        k, ok = _ptrs_proposal(jax.random.fold_in(k_ptrs, i), lam)
        return i + 1, jnp.where(todo & ok, k, value), todo & ~ok

    big = lam >= PTRS_MIN_LAMBDA
    _, value, _ = jax.lax.while_loop(lambda c: jnp.any(c[2]), ptrs_body, (0, value, todo & big))
    small = todo & ~big

    # X = min{k : u < F(k)}, one uniform per element, drawn (with p₀ = e^−λ) on the first
    # pass only, so that a frame with nothing left pays nothing; stop past k = 200
    # (P(X > 200 | λ < 10) < 1e-170) in case F rounds to just below a u within 2⁻⁵³ of 1
    def first(carry):
        _, k, _, _, _, left = carry
        u = jax.random.uniform(k_inv, lam.shape, lam.dtype)
        p0 = jnp.exp(-lam)
        return 1, k, p0, p0, u, left & (u >= p0)

    def step(carry):
        i, k, p, cdf, u, left = carry
        k = k + left
        p = jnp.where(left, p * lam / k, p)
        cdf = cdf + jnp.where(left, p, 0.0)
        return i + 1, k, p, cdf, u, left & (u >= cdf) & (k < 200)

    def inv_body(carry):
        return jax.lax.cond(carry[0] == 0, first, step, carry)

    zero = jnp.zeros_like(lam)
    init = (0, zero, zero, zero, zero, small)
    _, k, *_ = jax.lax.while_loop(lambda c: jnp.any(c[5]), inv_body, init)
    return jnp.where(small, k, value)


def _poisson_flat(key: jax.Array, lam: Float[Array, " n"]) -> Float[Array, " n"]:
    n = lam.shape[0]
    if n < _MIN_BUFFER:
        return _draw_in_place(key, lam, jnp.zeros_like(lam), lam > 0)
    k_here, k_buffer, k_rest = jax.random.split(key, 3)
    value, ok = _ptrs_proposal(k_here, lam)
    rejected = ~ok & (lam >= PTRS_MIN_LAMBDA)
    # PTRS rejects 25 % at λ = 10, 12 % at 10³: a quarter (powers of two, measured fastest:
    # 3/8 and 1/2 cost 1.4x) — what overflows is drawn in place
    idx = first_true_long(rejected, n // 4)
    redrawn = _poisson_flat(k_buffer, lam.at[idx].get(mode="fill", fill_value=0.0))
    # NaN marks a pixel still to draw: a reject the buffer had no room for, or λ in (0, 10)
    value = jnp.where(ok, value, jnp.where(lam <= 0, 0.0, jnp.nan))
    value = value.at[idx].set(redrawn, mode="drop", indices_are_sorted=True, unique_indices=True)
    return _draw_in_place(k_rest, lam, value, jnp.isnan(value))


def poisson(key: jax.Array, lam: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Independent Poisson(λ) counts of λ's shape and float dtype, the law of
    ``jax.random.poisson`` (see the module docstring). λ ≥ 0 finite; jit- and vmap-able;
    no gradient flows to λ (as for ``jax.random.poisson``). Drawn in chunks of ``CHUNK``
    elements one after another (``lax.map``), so that a chunk's working set stays in a CPU
    core's cache; a vmapped call draws its batch one element after another the same way,
    so ``vmap(poisson)(keys, lams)[i] == poisson(keys[i], lams[i])``."""
    lam = jnp.asarray(lam)
    lam = lam if jnp.issubdtype(lam.dtype, jnp.floating) else lam.astype(float)
    return _poisson(key, jax.lax.stop_gradient(lam))


@jax.custom_batching.custom_vmap
def _poisson(key: jax.Array, lam: Float[Array, "..."]) -> Float[Array, "..."]:
    flat = lam.reshape(-1)
    n = flat.shape[0]
    if n <= CHUNK:
        return _poisson_flat(key, flat).reshape(lam.shape)
    n_chunks = -(-n // CHUNK)
    chunks = jnp.pad(flat, (0, n_chunks * CHUNK - n)).reshape(n_chunks, CHUNK)
    keys = jax.random.split(key, n_chunks)
    drawn = jax.lax.map(lambda kc: _poisson_flat(*kc), (keys, chunks))
    return drawn.reshape(-1)[:n].reshape(lam.shape)


@_poisson.def_vmap
def _poisson_batched(axis_size: int, in_batched: list[bool], key: jax.Array, lam: Array):
    # one batch element after another: vmap would turn the buffers' lax.cond into a select
    # that runs both branches (the in-place loops' set-up over every element)
    key_batched, lam_batched = in_batched
    key = key if key_batched else jnp.broadcast_to(key, (axis_size,) + key.shape)
    lam = lam if lam_batched else jnp.broadcast_to(lam, (axis_size,) + lam.shape)
    return jax.lax.map(lambda kl: _poisson(*kl), (key, lam)), True
