"""Pyramid's databases: the catalogue, the list of star pairs and its k-vector (§5.2.3, §5.3.3).

The list of pairs holds every pair of catalogue stars whose separation θ satisfies
min_sep ≤ θ ≤ FOV diagonal, ordered by cos θ (ascending, ties by star indices), stored as one
interleaved index array [i₀, j₀, i₁, j₁, …] (§5.3.3: pair p is at positions 2p, 2p + 1, i < j).
The cosines are kept next to it (the thesis recomputes them from the catalogue; storing them
makes the exact purge of k-vector outliers a binary search) with the k-vector over them.

The FOV diagonal of a square FOV of full width w is 2·atan(√2·tan(w/2)) (35.432° for the
thesis' 25.457°; 0.03 of it is the thesis' min_sep = 1.06295°, §5.4.2). Pairs come from a k-d
tree (``cKDTree.query_pairs`` on the chord 2·sin(θ_max/2)): memory O(pairs), never O(N²).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..catalog import StarTable, WorkingCatalog, working_catalog
from .kvector import KVector, build_kvector

MIN_SEP_FRACTION = 0.03  # §5.4.2: min_sep = 0.03 × FOV diagonal


def fov_diagonal_deg(fov_deg: float) -> float:
    """Angular diagonal [deg] of a square pinhole FOV of full width ``fov_deg``."""
    return math.degrees(2 * math.atan(math.sqrt(2) * math.tan(math.radians(fov_deg) / 2)))


@dataclass(frozen=True)
class PairDatabase:
    """Catalogue + list of pairs + k-vector, all numpy.

    Attributes:
        vectors: catalogue unit vectors, ``(N, 3)`` float64 (catalogue frame).
        magnitudes: catalogue magnitudes, ``(N,)`` (NaN: unknown).
        colours: catalogue colour indices, ``(N, k)`` (NaN: unknown).
        ids: catalogue identifiers (e.g. HIP numbers), ``(N,)`` int64.
        colour_bands: (band1, band2) of each colour column.
        pairs: interleaved star indices [i₀, j₀, i₁, j₁, …], ``(2P,)`` int32, i < j in a pair.
        cosines: cos θ of each pair, ascending, ``(P,)`` float64.
        kvector: k-vector over ``cosines``.
        fov_deg: full width of the square FOV [deg].
        min_sep_deg: smallest separation of a usable pair [deg], for catalogue and observed
            pairs alike.
        max_sep_deg: largest separation of a usable pair [deg] (the FOV diagonal).
    """

    vectors: np.ndarray
    magnitudes: np.ndarray
    colours: np.ndarray
    ids: np.ndarray
    colour_bands: tuple[tuple[str, str], ...]
    pairs: np.ndarray
    cosines: np.ndarray
    kvector: KVector
    fov_deg: float
    min_sep_deg: float
    max_sep_deg: float

    @property
    def n_stars(self) -> int:
        return len(self.vectors)

    @property
    def n_pairs(self) -> int:
        return len(self.cosines)

    def pair_indices(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Pairs ``start … stop − 1`` as an ``(m, 2)`` view of the interleaved array."""
        stop = self.n_pairs if stop is None else stop
        return self.pairs[2 * start : 2 * stop].reshape(-1, 2)


def build_database(
    catalog: WorkingCatalog | StarTable,
    fov_deg: float,
    min_sep_deg: float | None = None,
    size_ratio: float = 1.5,
) -> PairDatabase:
    """Pyramid's databases for ``catalog`` (in its order: index = row) and a square FOV.

    Args:
        catalog: a ``WorkingCatalog``, or a ``StarTable`` (converted by ``working_catalog``:
            band V if it has several, all its colours).
        fov_deg: full width of the square FOV [deg] (thesis 25.457).
        min_sep_deg: smallest separation of a usable pair [deg], for catalogue and observed
            pairs alike; default 0.03 × FOV diagonal (§5.4.2).
        size_ratio: k-vector elements per pair (§5.3.1; thesis 1.5).

    Raises:
        ValueError: non-finite catalogue positions, or a bad FOV / min_sep.
    """
    if isinstance(catalog, StarTable):
        catalog = working_catalog(catalog)
    if not 0 < fov_deg < 120:
        raise ValueError(f"fov_deg must be in (0, 120), got {fov_deg}")
    max_sep = fov_diagonal_deg(fov_deg)
    min_sep = MIN_SEP_FRACTION * max_sep if min_sep_deg is None else float(min_sep_deg)
    if not 0 <= min_sep <= max_sep:
        raise ValueError(f"min_sep_deg must be in [0, {max_sep}], got {min_sep}")
    vec = np.asarray(catalog.vectors, dtype=np.float64)
    if not np.all(np.isfinite(vec)):
        raise ValueError("catalogue positions must be finite")
    if len(vec) >= 2:
        chord = 2 * math.sin(math.radians(max_sep) / 2)
        ij = cKDTree(vec).query_pairs(chord * (1 + 1e-9), output_type="ndarray")
        ij = np.sort(ij.reshape(-1, 2), axis=1)
    else:
        ij = np.empty((0, 2), np.int64)
    cos = np.einsum("ij,ij->i", vec[ij[:, 0]], vec[ij[:, 1]])
    keep = (cos >= math.cos(math.radians(max_sep))) & (cos <= math.cos(math.radians(min_sep)))
    ij, cos = ij[keep], cos[keep]
    order = np.lexsort((ij[:, 1], ij[:, 0], cos))
    ij, cos = ij[order], cos[order]
    return PairDatabase(
        vectors=vec,
        magnitudes=np.asarray(catalog.magnitudes, dtype=np.float64),
        colours=np.asarray(catalog.colours, dtype=np.float64).reshape(len(vec), -1),
        ids=np.asarray(catalog.ids, dtype=np.int64),
        colour_bands=tuple(catalog.colour_bands),
        pairs=np.ascontiguousarray(ij, dtype=np.int32).reshape(-1),
        cosines=cos,
        kvector=build_kvector(cos, size_ratio),
        fov_deg=float(fov_deg),
        min_sep_deg=min_sep,
        max_sep_deg=max_sep,
    )
