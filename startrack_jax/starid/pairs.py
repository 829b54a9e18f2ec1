"""Pyramid's databases: the catalogue, the list of star pairs and its k-vector (§5.2.3, §5.3.3).

The list of pairs holds every pair of catalogue stars whose separation θ satisfies
min_sep ≤ θ ≤ FOV diagonal, ordered by cos θ (ascending, ties by star indices), stored as one
interleaved index array [i₀, j₀, i₁, j₁, …] (§5.3.3: pair p is at positions 2p, 2p + 1, i < j).
The cosines are kept next to it (the thesis recomputes them from the catalogue; storing them
makes the exact purge of k-vector outliers a binary search) with the k-vector over them.

Beside them, each catalogue star's *close neighbours*: the ``CLOSE_NEIGHBOURS`` nearest stars
of a neighbour catalogue (the stars that may be observed: by default the catalogue itself,
better the deeper one the scenes are drawn from) within ``CLOSE_RADIUS_DEG``, with their
separations and magnitudes. A star nearer than ``SAME_STAR_ARCSEC`` is the star itself (or a
companion no tracker resolves) and is not its neighbour. The identifiers decide from them which
catalogue stars an observed star cannot be told from (``acceptance.confusable_stars``).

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
CLOSE_NEIGHBOURS = 8  # close neighbours kept per catalogue star (module docstring)
CLOSE_RADIUS_DEG = 0.5  # farthest close neighbour kept [deg]
SAME_STAR_ARCSEC = 1.0  # a neighbour nearer than this is the star itself [″]
SAME_STAR_SLACK = 4  # entries of that kind a star may have and still get a full table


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
        close_separations: separations [rad] of each star's close neighbours (module
            docstring), ascending, +inf where it has fewer, ``(N, CLOSE_NEIGHBOURS)``.
        close_magnitudes: their magnitudes (NaN: unknown or none), ``(N, CLOSE_NEIGHBOURS)``.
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
    close_separations: np.ndarray
    close_magnitudes: np.ndarray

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
    neighbours: WorkingCatalog | StarTable | None = None,
) -> PairDatabase:
    """Pyramid's databases for ``catalog`` (in its order: index = row) and a square FOV.

    Args:
        catalog: a ``WorkingCatalog``, or a ``StarTable`` (converted by ``working_catalog``:
            band V if it has several, all its colours).
        fov_deg: full width of the square FOV [deg] (thesis 25.457).
        min_sep_deg: smallest separation of a usable pair [deg], for catalogue and observed
            pairs alike; default 0.03 × FOV diagonal (§5.4.2).
        size_ratio: k-vector elements per pair (§5.3.1; thesis 1.5).
        neighbours: the catalogue the close neighbours come from (module docstring; as
            ``catalog``, same band); default ``catalog`` itself.

    Raises:
        ValueError: non-finite catalogue positions, or a bad FOV / min_sep.
    """
    if isinstance(catalog, StarTable):
        catalog = working_catalog(catalog)
    if isinstance(neighbours, StarTable):
        neighbours = working_catalog(neighbours)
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
    near = catalog if neighbours is None else neighbours
    close_sep, close_mag = _close_neighbours(
        vec, np.asarray(near.vectors, np.float64), np.asarray(near.magnitudes, np.float64)
    )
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
        close_separations=close_sep,
        close_magnitudes=close_mag,
    )


def _close_neighbours(vec: np.ndarray, near: np.ndarray, near_mag: np.ndarray):
    """Separations [rad] and magnitudes of the ``CLOSE_NEIGHBOURS`` nearest rows of ``near``
    (``(M, 3)``, ``(M,)``) to each row of ``vec`` (``(N, 3)``) between ``SAME_STAR_ARCSEC``
    and ``CLOSE_RADIUS_DEG``: ``(N, CLOSE_NEIGHBOURS)`` each, +inf / NaN padded."""
    if not np.all(np.isfinite(near)):
        raise ValueError("neighbour catalogue positions must be finite")
    sep = np.full((len(vec), CLOSE_NEIGHBOURS), np.inf)
    mag = np.full((len(vec), CLOSE_NEIGHBOURS), np.nan)
    if len(vec) == 0 or len(near) == 0:
        return sep, mag
    k = min(CLOSE_NEIGHBOURS + SAME_STAR_SLACK, len(near))
    chord, rows = cKDTree(near).query(
        vec, k=k, distance_upper_bound=2 * math.sin(math.radians(CLOSE_RADIUS_DEG) / 2)
    )
    chord, rows = chord.reshape(len(vec), k), rows.reshape(len(vec), k)
    found = np.isfinite(chord)  # cKDTree: inf chord (and row M) where fewer lie in range
    theta = 2 * np.arcsin(np.minimum(np.where(found, chord, 0.0), 2.0) / 2)  # read where kept
    keep = found & (theta >= SAME_STAR_ARCSEC * math.pi / (180 * 3600))
    slot = np.cumsum(keep, axis=1) - 1  # rank among the kept
    star, col = np.nonzero(keep & (slot < CLOSE_NEIGHBOURS))
    sep[star, slot[star, col]] = theta[star, col]
    mag[star, slot[star, col]] = near_mag[rows[star, col]]
    return sep, mag
