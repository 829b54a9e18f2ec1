"""Attitudes: rotations, pointing, the attitude error and Wahba's problem (thesis §4.5, §5.3.8).

Conventions (the whole package):

* An attitude is a 3 × 3 matrix A whose rows are the tracker x, y, z axes in the catalogue
  frame (ICRS), so an observed tracker-frame vector b ≈ A @ r for its catalogue vector r (A is
  the passive, catalogue → tracker transform; ``observe.Truth``, the identifiers, ``solve``).
* The boresight is the tracker z axis; at roll 0, x points east and y north.
* Quaternions are scalar-first, q = (w, x, y, z), and ``quaternion_to_matrix(q)`` is the
  *transpose* of scipy's ``Rotation.from_quat([x, y, z, w]).as_matrix()`` (scipy is
  scalar-last and active; tested in ``tests/startrack_jax/test_attitude.py``).
* Angles in radians, except the ``*_deg`` arguments of ``pointing_attitude``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from bound.sky import boresight_frames as boresight_frames  # RA/Dec/roll → A, one definition


def pointing_attitude(ra_deg: float, dec_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """The attitude with boresight z at (ra, dec) [deg] and roll [deg] about it, as numpy
    ``(3, 3)``: ``bound.boresight_frames`` (radians, batched) for one pointing."""
    return np.asarray(boresight_frames(*np.radians([ra_deg, dec_deg, roll_deg])))[0]


def random_rotations(key: jax.Array, n: int) -> Float[Array, "n 3 3"]:
    """``n`` attitude matrices uniform on SO(3) (normalised Gaussian quaternions)."""
    q = jax.random.normal(key, (n, 4))
    return quaternion_to_matrix(q / jnp.linalg.norm(q, axis=-1, keepdims=True))


def quaternion_to_matrix(q: Float[ArrayLike, "... 4"]) -> Float[Array, "... 3 3"]:
    """Attitude matrix of unit quaternions (w, x, y, z), scalar first (module docstring)."""
    w, x, y, z = jnp.moveaxis(jnp.asarray(q), -1, 0)
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], -1),
        jnp.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], -1),
        jnp.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)  # fmt: skip


def attitude_error(
    true: Float[ArrayLike, "... 3 3"], estimated: Float[ArrayLike, "... 3 3"], exact: bool = False
) -> Float[ArrayLike, "..."]:
    """Attitude error angle [rad] between attitude matrices C_T (true) and C_E (estimated).

    ``exact``: θ = arccos((tr(C_T C_Eᵀ) − 1)/2) (Eq. 4.7); otherwise the first-order
    θ ≈ ‖C_E − C_T‖_F / √2 (Eq. 4.8), the thesis' choice (stable for small θ).

    numpy in, numpy out, computed matrix by matrix, so that a scene's error never depends on
    the batch it is scored in (the Monte Carlo's integer sums rely on it); jax arrays (and
    tracers) in, jax out.
    """
    xp = jnp if isinstance(true, jax.Array) or isinstance(estimated, jax.Array) else np
    t = xp.asarray(true, dtype=xp.float64)
    e = xp.asarray(estimated, dtype=xp.float64)
    t, e = t.reshape(t.shape[:-2] + (9,)), e.reshape(e.shape[:-2] + (9,))
    if exact:
        c = (xp.einsum("...i,...i->...", t, e) - 1) / 2  # tr(C_T C_Eᵀ) = Σ_ij T_ij E_ij
        return xp.arccos(xp.clip(c, -1.0, 1.0))
    d = e - t
    return xp.sqrt(0.5 * xp.einsum("...i,...i->...", d, d))


def estimate_attitude(observed, reference, weights=None) -> np.ndarray:
    """The rotation A minimising Σ wᵢ ‖bᵢ − A rᵢ‖² (Wahba's problem), via SVD (Markley 1988).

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


def rotation_matrix(phi: Float[ArrayLike, "3"]) -> Float[Array, "3 3"]:
    """exp([φ]×), the rotation by the rotation vector φ [rad] (R p = p + φ × p + …), by
    Rodrigues' formula (exact, smooth at φ = 0); JAX, differentiable."""
    theta2 = jnp.sum(phi * phi)
    theta = jnp.sqrt(theta2 + 1e-300)
    small = theta2 < 1e-16
    a = jnp.where(small, 1.0 - theta2 / 6, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta2 / 24, (1 - jnp.cos(theta)) / (theta2 + 1e-300))
    k = jnp.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    return jnp.eye(3) + a * k + b * (k @ k)


def wahba_svd(
    observed: Float[ArrayLike, "n 3"],
    reference: Float[ArrayLike, "n 3"],
    weights: Float[ArrayLike, " n"],
) -> Float[Array, "3 3"]:
    """``estimate_attitude`` for one set of vectors in JAX (jit/vmap-able, differentiable):
    A = U diag(1, 1, det U · det V) Vᵀ of B = Σ wᵢ bᵢ rᵢᵀ = U S Vᵀ, so observed ≈ A @ reference."""
    m = jnp.einsum("n,ni,nj->ij", weights, observed, reference)
    u, _, vt = jnp.linalg.svd(m)
    d = jnp.linalg.det(u) * jnp.linalg.det(vt)
    return (u.at[:, 2].multiply(d)) @ vt
