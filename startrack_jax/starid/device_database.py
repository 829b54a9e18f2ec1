"""The pair database as device arrays for the batched identifier (``pyramid.py``) and the
tracker (``tracking.py``): the catalogue, the pair list and its k-vector (§5.2.4), and the
*neighbour table* — the pair list regrouped by star, each group ordered by θ, with a per-star
index of θ bins of width δθ (a k-vector per star), so that the neighbours of a star in a
separation band are found in two lookups.

``prepare_database`` is the explicit, one-time conversion: hold on to its result and pass it to
``identify`` for repeated calls (passing a ``PairDatabase`` prepares it on every call).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .config import ARCSEC
from .pairs import PairDatabase

BINS_PER_QUERY = 4  # a query [θ − δθ − ε, θ + δθ + ε] touches at most 4 bins of width δθ


class DeviceDatabase(eqx.Module):
    """A ``PairDatabase`` as device arrays, with the neighbour table and the capacity.

    Attributes:
        vectors, magnitudes, colours: catalogue, ``(N, 3)``, ``(N,)``, ``(N, k)``.
        pairs: ``(P, 2)`` int32 star indices of the pairs, ordered by ``cosines``.
        cosines: ``(P,)`` ascending cos θ of the pairs.
        kv_k, kv_a, kv_b: the k-vector (``kvector.KVector``: K, slope, intercept).
        nbr_stars, nbr_cosines: ``(2P,)`` neighbour and cos θ of each neighbour-table entry,
            grouped by star, θ ascending within a group.
        bins: ``(N, B + 1)`` int32, entry of star s's first neighbour with θ ≥ b·bin_width.
        bin_width: [rad] (δθ).
        cos_max_sep, cos_min_sep: the database's cosine bounds (pairs have
            cos_max_sep ≤ cos θ ≤ cos_min_sep).
        min_sep: smallest usable separation [rad].
        close_separations, close_magnitudes: ``(N, K)``, as ``PairDatabase``.
        tolerance: the largest δθ [″] the table serves (its bin width); static.
        capacity: neighbours per query (module docstring); static.
    """

    vectors: Float[Array, "N 3"]
    magnitudes: Float[Array, " N"]
    colours: Float[Array, "N k"]
    pairs: Int[Array, "P 2"]
    cosines: Float[Array, " P"]
    kv_k: Int[Array, " m"]
    kv_a: Float[Array, ""]
    kv_b: Float[Array, ""]
    nbr_stars: Int[Array, " P2"]
    nbr_cosines: Float[Array, " P2"]
    bins: Int[Array, "N B1"]
    bin_width: Float[Array, ""]
    cos_max_sep: Float[Array, ""]
    cos_min_sep: Float[Array, ""]
    min_sep: Float[Array, ""]
    close_separations: Float[Array, "N K"]
    close_magnitudes: Float[Array, "N K"]
    tolerance: float = eqx.field(static=True)
    capacity: int = eqx.field(static=True)


def _neighbour_table(database: PairDatabase, bin_width: float):
    """Neighbour table: (stars, cosines, bins) — module docstring."""
    p = database.pair_indices()
    n = database.n_stars
    star = np.concatenate([p[:, 0], p[:, 1]]).astype(np.int64)
    other = np.concatenate([p[:, 1], p[:, 0]]).astype(np.int32)
    cos2 = np.concatenate([database.cosines, database.cosines])
    order = np.lexsort((-cos2, star))  # θ ascending within a star's group
    star, other, cos2 = star[order], other[order], cos2[order]
    theta = np.arccos(np.clip(cos2, -1.0, 1.0))
    n_bins = int(math.ceil(math.radians(database.max_sep_deg) / bin_width)) + 2
    edges = np.arange(n_bins + 1) * bin_width
    # entries before (star s, θ ≥ edge b): searchsorted on the key star·L + θ (L > 2π)
    big = 10.0
    keys = star * big + theta
    bins = np.searchsorted(keys, np.arange(n)[:, None] * big + edges[None, :], side="left")
    return other, cos2, bins.astype(np.int32)


def band_capacity(database: PairDatabase, tolerance_arcsec: float) -> int:
    """Most neighbours any catalogue star has in any ``BINS_PER_QUERY`` consecutive θ bins of
    width δθ: the capacity with which ``identify`` never overflows."""
    if database.n_pairs == 0:
        return 1
    _, _, bins = _neighbour_table(database, tolerance_arcsec * ARCSEC)
    k = min(BINS_PER_QUERY, bins.shape[1] - 1)
    return max(1, int((bins[:, k:] - bins[:, :-k]).max()))


def prepare_database(
    database: PairDatabase, tolerance_arcsec: float = 170.0, capacity: int | None = None
) -> DeviceDatabase:
    """Device arrays and capacity for ``identify`` (hold on to the result: nothing is cached).

    Args:
        database: ``build_database(...)``.
        tolerance_arcsec: the largest δθ the identifier will be run with [″]. Any smaller δθ
            gives the outcomes of a database prepared at that δθ (its neighbour queries
            are then supersets, filtered exactly), only slower per query, unless a
            ``capacity`` below ``band_capacity`` makes a query overflow.
        capacity: neighbours per query (module docstring); default ``band_capacity``
            (never overflows); smaller values may return ``Status.OVERFLOW``.
    """
    if not tolerance_arcsec > 0:
        raise ValueError("tolerance_arcsec must be positive")
    width = tolerance_arcsec * ARCSEC
    cap = band_capacity(database, tolerance_arcsec) if capacity is None else int(capacity)
    if cap < 1:
        raise ValueError(f"capacity must be >= 1, got {capacity}")
    nbr_stars, nbr_cos, bins = _neighbour_table(database, width)
    kv = database.kvector
    return DeviceDatabase(
        vectors=jnp.asarray(database.vectors),
        magnitudes=jnp.asarray(database.magnitudes),
        colours=jnp.asarray(database.colours),
        pairs=jnp.asarray(database.pair_indices().astype(np.int32)),
        cosines=jnp.asarray(database.cosines),
        kv_k=jnp.asarray(kv.k.astype(np.int32)),
        kv_a=jnp.asarray(kv.a),
        kv_b=jnp.asarray(kv.b),
        nbr_stars=jnp.asarray(nbr_stars),
        nbr_cosines=jnp.asarray(nbr_cos),
        bins=jnp.asarray(bins),
        bin_width=jnp.asarray(width),
        cos_max_sep=jnp.asarray(math.cos(math.radians(database.max_sep_deg))),
        cos_min_sep=jnp.asarray(math.cos(math.radians(database.min_sep_deg))),
        min_sep=jnp.asarray(math.radians(database.min_sep_deg)),
        close_separations=jnp.asarray(database.close_separations),
        close_magnitudes=jnp.asarray(database.close_magnitudes),
        tolerance=float(tolerance_arcsec),
        capacity=cap,
    )


def device_kvector_window(db: DeviceDatabase, lo, hi):
    """Raw k-vector window [start, stop) ⊇ the pairs with cos θ in [lo, hi] (§5.2.4;
    ``kvector.kvector_window`` in JAX); empty when lo > hi. Outliers are purged by the caller."""
    m = db.kv_k.shape[0]
    x_lo = jnp.clip((lo - db.kv_b) / db.kv_a, -2.0, m)
    x_hi = jnp.clip((hi - db.kv_b) / db.kv_a, -2.0, m)
    j_lo = jnp.clip(jnp.floor(x_lo).astype(jnp.int32) - 1, 0, m - 1)
    j_hi = jnp.clip(jnp.ceil(x_hi).astype(jnp.int32) + 1, 0, m - 1)
    start = db.kv_k[j_lo]
    return start, jnp.where(lo <= hi, db.kv_k[j_hi], start)


__all__ = ["DeviceDatabase", "band_capacity", "device_kvector_window", "prepare_database"]
