"""Cube-map cells of the sphere: a cube's 6 faces, each cut into grid × grid cells, projected
onto the unit sphere. The cell of a direction is found in closed form (a few comparisons), so
"which catalogue stars can be near this direction?" becomes a table lookup — used by the
observation simulator (stars that can fall in a FOV whose boresight lies in a cell) and by the
tracker (stars that can lie within the association window of a predicted direction).

Layout: cell index = face · grid² + a · grid + b; face = 2 · axis + (1 if the axis component is
negative), (a, b) the cell of the two other components (ascending axis order) divided by the
major one, each in [−1, 1] cut into ``grid`` equal steps.
"""

from __future__ import annotations

import numpy as np
from jax import numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int


def face_point(
    face: int, u: Float[ArrayLike, "*shape"], v: Float[ArrayLike, "*shape"]
) -> Float[np.ndarray, "*shape 3"]:
    """Unit vectors of face coordinates (u, v) ∈ [−1, 1]² on ``face`` (module docstring);
    numpy, any matching shapes of ``u`` and ``v``."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
    axis, sign = face // 2, 1.0 if face % 2 == 0 else -1.0
    others = [i for i in range(3) if i != axis]
    p = np.empty(u.shape + (3,))
    p[..., axis] = sign
    p[..., others[0]], p[..., others[1]] = u, v
    return p / np.sqrt(p[..., None, :] @ p[..., None])[..., 0]  # rounds as np.linalg.norm(p)


def cube_cells(grid: int) -> tuple[np.ndarray, np.ndarray]:
    """Centres (unit vectors, ``(6 grid², 3)``) and angular radii [rad] (centre to the farthest
    corner, ``(6 grid²,)``) of the cells, in index order."""
    edges = np.linspace(-1, 1, grid + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    a, b = np.meshgrid(np.arange(grid), np.arange(grid), indexing="ij")  # index a · grid + b
    centres, radii = [], []
    for face in range(6):
        c = face_point(face, mid[a], mid[b])  # (grid, grid, 3)
        corners = [face_point(face, edges[a + i], edges[b + j]) for i in (0, 1) for j in (0, 1)]
        # c · k as a stack of 1 × 3 @ 3 × 1 products (rounds as the dot of two vectors)
        angles = [
            np.arccos(np.clip((c[..., None, :] @ k[..., None])[..., 0, 0], -1, 1)) for k in corners
        ]
        centres.append(c.reshape(-1, 3))
        radii.append(np.max(angles, axis=0).reshape(-1))
    return np.concatenate(centres), np.concatenate(radii)


def cell_of(direction: Float[ArrayLike, "3"], grid: int) -> Int[Array, ""]:
    """Cell index of a (not necessarily unit) direction; JAX, vmap-able."""
    a = jnp.abs(direction)
    axis = jnp.argmax(a)
    sign_neg = direction[axis] < 0
    face = 2 * axis + sign_neg
    others = jnp.array([[1, 2], [0, 2], [0, 1]])[axis]
    major = jnp.maximum(a[axis], 1e-300)
    u = direction[others[0]] / major
    v = direction[others[1]] / major
    iu = jnp.clip(jnp.floor((u + 1) / 2 * grid), 0, grid - 1).astype(jnp.int32)
    iv = jnp.clip(jnp.floor((v + 1) / 2 * grid), 0, grid - 1).astype(jnp.int32)
    return face * grid * grid + iu * grid + iv


__all__ = ["cell_of", "cube_cells", "face_point"]
