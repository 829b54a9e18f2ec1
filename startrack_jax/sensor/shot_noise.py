"""Poisson photo-electron counts for whole frames (Eq. B.7, B.11: the shot noise of signal, sky
and dark current), with the sampler chosen by backend.

- ``"numpy"`` — numpy's ``Generator.poisson`` (float64: inversion below λ = 10, Hörmann's
  transformed rejection above) called through ``jax.pure_callback``, its generator seeded
  from the JAX key, so a key gives the same frame every time, under ``jit`` and ``vmap``
  alike. The default on a CPU: one 1024² frame at the STAR-1000's ≈ 1000 e⁻ background
  takes 74 ms against ``jax.random.poisson``'s 514 ms here (``benchmarks/bench_sensor.py``).
  The gap is XLA-CPU's elementwise cost, not the algorithm: ``jax.random.poisson`` runs its
  rejection loop over the whole array until the last pixel is accepted (about eight rounds),
  and even one complete rejection trial over a frame in XLA (two threefry uniforms, two logs
  and a log-factorial per pixel) takes 123 ms, more than numpy's whole sampler; a compacted
  float64 JAX sampler written for this (retries gathered into small buffers) reached only
  375 ms, so it was not kept.
- ``"jax"`` — ``jax.random.poisson``: the default on accelerators, where a callback would
  copy every frame to the host. It draws in float32, which shows at the brightest pixels: on
  10⁶ draws its counts fail a χ² test against the Poisson law at λ = 10⁵ e⁻ (p ≈ 1e-36) and
  its variance is 2.5 % high at λ = 10⁶, while the numpy sampler passes both
  (``tests/startrack_jax/sensor/test_shot_noise.py``); up to λ = 10⁴ both pass.

A negative, NaN or infinite mean gives NaN there (both samplers), never a count.
"""

from __future__ import annotations

from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

Sampler = Literal["numpy", "jax"]


def default_sampler() -> Sampler:
    """``"numpy"`` on a CPU backend, ``"jax"`` on any other (module docstring)."""
    return "numpy" if jax.default_backend() == "cpu" else "jax"


def _numpy_counts(seed: ArrayLike, lam: ArrayLike) -> np.ndarray:
    """Host side of the ``"numpy"`` sampler: Poisson(λ) as float64, NaN where λ is bad."""
    lam = np.asarray(lam, dtype=np.float64)
    bad = ~np.isfinite(lam) | (lam < 0)
    rng = np.random.default_rng(np.random.SeedSequence(np.asarray(seed).tolist()))
    counts = rng.poisson(np.where(bad, 0.0, lam)).astype(np.float64)
    return np.where(bad, np.nan, counts)


def poisson_counts(
    key: jax.Array, mean: Float[ArrayLike, "..."], sampler: Sampler | None = None
) -> Float[Array, "..."]:
    """Poisson variates of mean ``mean`` [e⁻] (any shape), as float64 integers of that shape.

    ``sampler``: ``"numpy"`` or ``"jax"`` (module docstring); None picks by backend
    (``default_sampler``). Deterministic in ``key`` for a given sampler; the two samplers'
    streams differ. Not differentiable (counts are discrete)."""
    lam = jnp.asarray(mean, dtype=float)
    sampler = default_sampler() if sampler is None else sampler
    if sampler == "numpy":
        seed = jax.random.bits(key, (4,), jnp.uint32)
        out = jax.ShapeDtypeStruct(lam.shape, jnp.float64)
        return jax.pure_callback(_numpy_counts, out, seed, lam, vmap_method="sequential")
    if sampler != "jax":
        raise ValueError(f"sampler must be 'numpy' or 'jax', not {sampler!r}")
    bad = ~jnp.isfinite(lam) | (lam < 0)
    counts = jax.random.poisson(key, jnp.where(bad, 0.0, lam), lam.shape).astype(float)
    return jnp.where(bad, jnp.nan, counts)
