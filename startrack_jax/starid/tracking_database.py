"""The identification catalogue indexed for tracking (``tracking``'s step 2): unit vectors and
magnitudes with a dummy row, a cube-map cell table of the stars within reach of each cell, the
local star density per cell (step 4's ρ), and each star's close neighbours (the confusable
stars' rule, ``TrackingConfig.withhold_confusable``). Built once on the host from a
``PairDatabase``; ids are its rows."""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int
from scipy.spatial import cKDTree

from ..sky_cells import cube_cells
from .pairs import PairDatabase


class TrackingDatabase(eqx.Module):
    """The identification catalogue indexed for association (``tracking`` docstring, step 2).

    Attributes:
        vectors: catalogue unit vectors, ``(N + 1, 3)``; the last row is a zero-vector dummy
            (padding: its cosine with any direction is 0, never inside a window < 90°).
        magnitudes: ``(N + 1,)`` (NaN: unknown; the dummy's is NaN).
        cell_stars: ``(6 grid², K)`` int32 rows of the stars within a cell's radius +
            ``max_window`` of its centre, padded with N.
        cell_density: ``(6 grid²,)`` catalogue stars per steradian within ``density_radius``
            of the cell's centre.
        close_separations, close_magnitudes: each star's close neighbours in the deeper
            catalogue (``PairDatabase``'s fields), ``(N + 1, J)`` [rad], [mag]; the dummy's
            row has none (+inf, NaN).
        max_window: [rad] the widest association window the table serves; static (host-side
            checks only).
        grid: cube-map cells per face edge; static.
    """

    vectors: Float[Array, "N1 3"]
    magnitudes: Float[Array, " N1"]
    cell_stars: Int[Array, "C K"]
    cell_density: Float[Array, " C"]
    close_separations: Float[Array, "N1 J"]
    close_magnitudes: Float[Array, "N1 J"]
    max_window: float = eqx.field(static=True)
    grid: int = eqx.field(static=True)


def prepare_tracking(
    database: PairDatabase, max_window_deg: float = 2.0, density_radius_deg: float | None = None
) -> TrackingDatabase:
    """Index ``database``'s catalogue for ``track`` (ids are rows of ``database``, as
    ``identify``'s).

    Args:
        database: ``build_database(...)``.
        max_window_deg: the widest pass-1 window e + k σ that ``track`` will be asked for [deg].
        density_radius_deg: cone radius over which the local density ρ is counted [deg];
            default half the FOV diagonal (``database.max_sep_deg / 2``).

    Raises:
        ValueError: a window outside (0, 20]° or a density radius outside (0, 90]°.
    """
    if not 0 < max_window_deg <= 20:
        raise ValueError(f"max_window_deg must be in (0, 20], got {max_window_deg!r}")
    radius = database.max_sep_deg / 2 if density_radius_deg is None else density_radius_deg
    if not 0 < radius <= 90:
        raise ValueError(f"density_radius_deg must be in (0, 90], got {radius!r}")
    window = math.radians(max_window_deg)
    # cells about as wide as the window: ~ (1 + 2)² window areas of candidates per lookup
    grid = int(min(256, max(4, math.ceil(math.pi / 2 / (2 * window)))))
    centres, cell_radius = cube_cells(grid)
    vec = np.asarray(database.vectors, np.float64)
    n = len(vec)

    def chord(angle: float) -> float:
        return 2 * math.sin(min(angle, math.pi) / 2)

    tree = cKDTree(vec) if n else None
    lists = [
        tree.query_ball_point(c, chord(r + window + 1e-9)) if n else []
        for c, r in zip(centres, cell_radius, strict=True)
    ]
    width = max(1, max(len(x) for x in lists))
    cells = np.full((len(lists), width), n, np.int32)
    for i, x in enumerate(lists):
        cells[i, : len(x)] = np.sort(x)
    r = math.radians(radius)
    counts = (
        tree.query_ball_point(centres, chord(r), return_length=True) if n else np.zeros(len(lists))
    )
    density = np.asarray(counts, np.float64) / (2 * math.pi * (1 - math.cos(r)))
    return TrackingDatabase(
        vectors=jnp.asarray(np.vstack([vec, np.zeros((1, 3))])),
        magnitudes=jnp.asarray(np.append(np.asarray(database.magnitudes, np.float64), np.nan)),
        cell_stars=jnp.asarray(cells),
        cell_density=jnp.asarray(np.maximum(density, 1.0 / (4 * math.pi))),
        close_separations=jnp.asarray(_with_dummy(database.close_separations, np.inf)),
        close_magnitudes=jnp.asarray(_with_dummy(database.close_magnitudes, np.nan)),
        max_window=window,
        grid=grid,
    )


def _with_dummy(table: np.ndarray, fill: float) -> np.ndarray:
    """``table`` ``(N, K)`` with one more row of ``fill`` (the dummy star's)."""
    table = np.asarray(table, np.float64)
    return np.vstack([table, np.full((1, table.shape[1]), fill)])


__all__ = ["TrackingDatabase", "prepare_tracking"]
