"""The cube-map cells against a per-cell loop over the module docstring's layout (centre and
the four corners of each cell, projected onto the sphere one at a time), and ``cell_of``
against the cells' centres."""

import jax
import jax.numpy as jnp
import numpy as np

from startrack_jax.sky_cells import cell_of, cube_cells


def _loop_cells(grid: int) -> tuple[np.ndarray, np.ndarray]:
    edges = np.linspace(-1, 1, grid + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])

    def point(face, u, w):
        p = np.empty(3)
        axis = face // 2
        p[axis] = 1.0 if face % 2 == 0 else -1.0
        rest = [i for i in range(3) if i != axis]
        p[rest[0]], p[rest[1]] = u, w
        return p / np.linalg.norm(p)

    centres, radii = [], []
    for face in range(6):
        for a in range(grid):
            for b in range(grid):
                c = point(face, mid[a], mid[b])
                corners = [point(face, edges[a + i], edges[b + j]) for i in (0, 1) for j in (0, 1)]
                centres.append(c)
                radii.append(max(np.arccos(np.clip(c @ k, -1, 1)) for k in corners))
    return np.array(centres), np.array(radii)


def test_cells_equal_the_per_cell_loop():
    for grid in (1, 3, 16):
        centres, radii = cube_cells(grid)
        want_c, want_r = _loop_cells(grid)
        np.testing.assert_array_equal(centres, want_c)  # same operations: bit for bit
        np.testing.assert_array_equal(radii, want_r)


def test_each_centre_lies_in_its_own_cell():
    grid = 16
    centres, _ = cube_cells(grid)
    cells = np.asarray(jax.vmap(lambda d: cell_of(d, grid))(jnp.asarray(centres)))
    np.testing.assert_array_equal(cells, np.arange(6 * grid * grid))
