"""Attitude from identified stars: the SVD solution of Wahba's problem (Markley 1988).

Convention as ``observe.Truth`` and ``geometry``: rows of A are the tracker axes in the catalogue
frame, so an observed (tracker-frame) vector b ≈ A @ r for its catalogue vector r.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


def estimate_attitude(observed, reference, weights=None) -> np.ndarray:
    """The rotation A minimising Σ wᵢ ‖bᵢ − A rᵢ‖² (Wahba's problem), via SVD.

    With B = Σ wᵢ bᵢ rᵢᵀ = U S Vᵀ, A = U diag(1, 1, det U · det V) Vᵀ: always a proper rotation,
    even where the best orthogonal fit would be a reflection. Batched over leading dimensions.

    Args:
        observed: tracker-frame unit vectors b, ``(..., n, 3)``.
        reference: catalogue-frame unit vectors r, ``(..., n, 3)``.
        weights: ``(..., n)`` non-negative weights (e.g. 1/σ²; 0 drops a star); default 1.

    Returns:
        A, ``(..., 3, 3)``, with observed ≈ A @ reference. Needs two non-parallel vectors
        with non-zero weight for a unique answer.
    """
    b = np.asarray(observed, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if b.shape != r.shape or b.shape[-1] != 3:
        raise ValueError(f"observed {b.shape} and reference {r.shape} must both be (..., n, 3)")
    w = np.ones(b.shape[:-1]) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != b.shape[:-1]:
        raise ValueError(f"weights must have shape {b.shape[:-1]}, got {w.shape}")
    m = np.einsum("...n,...ni,...nj->...ij", w, b, r)
    u, _, vt = np.linalg.svd(m)
    d = np.linalg.det(u) * np.linalg.det(vt)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def wahba_svd(observed: Float[Array, "n 3"], reference: Float[Array, "n 3"],
              weights: Float[Array, " n"]) -> Float[Array, "3 3"]:
    """``estimate_attitude`` for one set of vectors in JAX (jit/vmap-able, differentiable):
    A = U diag(1, 1, det U · det V) Vᵀ of B = Σ wᵢ bᵢ rᵢᵀ = U S Vᵀ, so observed ≈ A @ reference."""
    m = jnp.einsum("n,ni,nj->ij", weights, observed, reference)
    u, _, vt = jnp.linalg.svd(m)
    d = jnp.linalg.det(u) * jnp.linalg.det(vt)
    return (u.at[:, 2].multiply(d)) @ vt
