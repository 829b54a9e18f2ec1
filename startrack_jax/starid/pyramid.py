"""The batched, jit-compiled Pyramid identifier (thesis ch. 5, Fig. 5.1, every switch of §5.3).

Semantics are those of ``reference.py`` (its module docstring is the specification: kernel order,
triangle rules, mirror check, confirmation, remaining stars, conflicts, statuses), and the tests
check identical per-star identities and statuses on large batches of scenes. What differs is how
the work is laid out for XLA (on CPU every executed op costs a fixed overhead, so the design
keeps the op count per scene small and the arrays dense):

* **Scenes** run through ``lax.map``, so each scene's kernel loop stops at its own first
  confirmed kernel: a scene that exhausts thousands of kernels does not make the others wait
  (vmapping scenes was measured slower on CPU: every while loop then runs to the batch's
  longest). ``identify`` runs ``threads`` parts of the batch concurrently (one per core).
* **Kernels** come from the PS/EPS nested loops (Figs 5.8–5.9) advanced as a small counter
  state, in exactly ``kernel_sequence`` order: no table of C(n, 3) kernels is stored.
* **Triangles** are streamed, never stored. The catalogue pairs of the side with the smallest
  k-vector window (§5.2.4) are read in chunks, the window's outliers purged pair by pair
  (§5.3.1.2). For each orientation (P, Q) of a pair the candidates for the third star R are
  P's neighbours in the separation band p–r: the *neighbour table* (the pair list regrouped by
  star, each group ordered by θ, with a per-star index of θ bins of width δθ — a k-vector per
  star) gives a superset in two lookups, purged exactly by cosine. The candidates of all
  orientations are packed densely (prefix sums), the side Q–R is checked by its cosine
  (computed exactly as the database computed it), then the filters and the mirror test.
  Only the number of surviving triangles (with and without the mirror test) and the first one
  are kept, and the stream stops as soon as two survive (ambiguous either way).
* **Confirmation and remaining stars** test every other observed star at once against the
  identified triad, with the same neighbour table.

The one fixed capacity is ``capacity``: neighbours read from one θ-bin range of the table.
``prepare_database`` sizes it from the database and δθ (the most neighbours any star has in any
run of bins a query can touch), so with the default it cannot overflow; a smaller value trades
exactness for speed, and a scene where a range exceeds it gets ``Status.OVERFLOW`` (its outcome
is not computed, never silently truncated).
"""

from __future__ import annotations

import math
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, Float, Int

from ..attitude import wahba_svd
from .acceptance import chance_identification_probability
from .false_match import binomial_tail
from .pairs import PairDatabase
from .reference import ARCSEC, COLLINEAR, PyramidConfig, Status

RUNNING = -1  # loop state: no outcome yet
BIN_MARGIN = 1e-9  # [rad] widening of a θ-bin query (arccos rounding is ~1e-16 rad)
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
        tolerance: δθ [″] the table was built for; static.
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


def prepare_database(database: PairDatabase, tolerance_arcsec: float = 170.0,
                     capacity: int | None = None) -> DeviceDatabase:
    """Device arrays and capacity for ``identify`` (which caches this itself).

    Args:
        database: ``build_database(...)``.
        tolerance_arcsec: δθ the identifier will be run with [″].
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
        vectors=jnp.asarray(database.vectors), magnitudes=jnp.asarray(database.magnitudes),
        colours=jnp.asarray(database.colours),
        pairs=jnp.asarray(database.pair_indices().astype(np.int32)),
        cosines=jnp.asarray(database.cosines), kv_k=jnp.asarray(kv.k.astype(np.int32)),
        kv_a=jnp.asarray(kv.a), kv_b=jnp.asarray(kv.b), nbr_stars=jnp.asarray(nbr_stars),
        nbr_cosines=jnp.asarray(nbr_cos), bins=jnp.asarray(bins), bin_width=jnp.asarray(width),
        cos_max_sep=jnp.asarray(math.cos(math.radians(database.max_sep_deg))),
        cos_min_sep=jnp.asarray(math.cos(math.radians(database.min_sep_deg))),
        min_sep=jnp.asarray(math.radians(database.min_sep_deg)),
        tolerance=float(tolerance_arcsec), capacity=cap)


# ------------------------------------------------------------------------ array kernels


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


def _passes(obs, cat, tol):
    """Open-interval filter |obs − cat| < tol, NaN passing (reference ``_passes``)."""
    if tol is None:
        return jnp.ones(jnp.broadcast_shapes(jnp.shape(obs), jnp.shape(cat)), bool)
    return ~(jnp.abs(obs - cat) >= tol)


def _triple_sign(a, b, c):
    """``reference.handedness`` of a · (b × c) over the last axis: its sign, 0 if collinear."""
    cross = jnp.stack([b[..., 1] * c[..., 2] - b[..., 2] * c[..., 1],
                       b[..., 2] * c[..., 0] - b[..., 0] * c[..., 2],
                       b[..., 0] * c[..., 1] - b[..., 1] * c[..., 0]], axis=-1)
    t = jnp.sum(a * cross, axis=-1)
    return jnp.where(jnp.abs(t) < COLLINEAR, 0.0, jnp.sign(t))


def _is_pair(db: DeviceDatabase, x, y, lo, hi):
    """Whether catalogue stars x, y form a database pair with cos θ in [lo, hi]."""
    c = jnp.sum(db.vectors[x] * db.vectors[y], axis=-1)  # bitwise the database's einsum
    return (x != y) & (c >= lo) & (c <= hi) & (c >= db.cos_max_sep) & (c <= db.cos_min_sep)


def _neighbours(db: DeviceDatabase, star, theta, usable):
    """Superset range of ``star``'s neighbours within θ ± δθ: (first entry, count); count 0
    where not ``usable``. Broadcast over star/theta."""
    n_bins = db.bins.shape[1] - 1
    b_lo = jnp.clip(jnp.floor((theta - db.bin_width - BIN_MARGIN) / db.bin_width), 0, n_bins)
    b_hi = jnp.clip(jnp.floor((theta + db.bin_width + BIN_MARGIN) / db.bin_width) + 1, 0,
                    n_bins)
    first = db.bins[star, b_lo.astype(jnp.int32)]
    stop = db.bins[star, b_hi.astype(jnp.int32)]
    return first, jnp.where(usable, stop - first, 0)


def _first_kernel():
    return jnp.ones(4, jnp.int32)  # (dj, dk, ii, i), 1-based as Figs 5.8-5.9


def _next_kernel(state, n, enhanced: bool):
    """The kernel after ``state`` in the PS/EPS loop order (``kernels._kernels``, κ = 3)."""
    dj, dk, ii, i = state[0], state[1], state[2], state[3]
    step = 3 if enhanced else 1
    i_max = n - dj - dk
    nxt_i = i + step
    nxt_ii = ii + 1
    same_pass = nxt_i <= i_max
    new_pass = enhanced & (nxt_ii <= 3) & (nxt_ii <= i_max)
    new_dk = dk + 1 <= n - dj - 1
    return jnp.where(same_pass, jnp.stack([dj, dk, ii, nxt_i]),
                     jnp.where(new_pass, jnp.stack([dj, dk, nxt_ii, nxt_ii]),
                               jnp.where(new_dk, jnp.stack([dj, dk + 1, 1, 1]),
                                         jnp.stack([dj + 1, jnp.ones_like(dj), 1, 1]))))


def _kernel_stars(state):
    i = state[3] - 1
    return i, i + state[0], i + state[0] + state[1]


@dataclass(frozen=True)
class _Scene:
    """One scene's observed stars, compacted (the n valid entries first), and the band rule."""

    v: Array  # (n_max, 3)
    m: Array  # (n_max,)
    c: Array  # (n_max, k)
    n: Array  # ()
    min_sep: Array | float  # [rad]
    delta: float  # δθ [rad]

    def band(self, a, b):
        """(θ, usable, lo, hi) of observed pair(s) a–b: the catalogue pairs matching it have
        cos θ in [lo, hi]; lo > hi where unusable (closer than min_sep, or an entry beyond n).
        Computed only for the rows a kernel needs (broadcast over a, b)."""
        cosine = jnp.sum(self.v[a] * self.v[b], axis=-1)
        theta = jnp.arccos(jnp.clip(cosine, -1.0, 1.0))
        usable = (theta >= self.min_sep) & (a < self.n) & (b < self.n)
        lo = jnp.where(usable, jnp.cos(jnp.minimum(theta + self.delta, math.pi)), 2.0)
        hi = jnp.where(usable, jnp.cos(jnp.maximum(theta - self.delta, 0.0)), -2.0)
        return theta, usable, lo, hi


def _scene(db: DeviceDatabase, config: PyramidConfig, v, m, c, mask) -> tuple[_Scene, Array]:
    n_max = mask.shape[0]
    # non-finite entries count as masked (reference ``valid_entries``); every masked value is
    # replaced before any arithmetic, so that padding can never poison a sum (0 · NaN = NaN)
    mask = mask & jnp.all(jnp.isfinite(v), axis=-1)
    if config.magnitude_tolerance is not None:
        mask = mask & jnp.isfinite(m)
    v = jnp.where(mask[:, None], v, 0.0)
    m = jnp.where(mask, m, 0.0)
    c = jnp.where(mask[:, None], c, 0.0)
    n = jnp.sum(mask, dtype=jnp.int32)
    # compaction without a sort: valid entries keep their order, padding goes after them
    slot = jnp.where(mask, jnp.cumsum(mask) - 1, n + jnp.cumsum(~mask) - 1)
    order = jnp.zeros(n_max, jnp.int32).at[slot].set(jnp.arange(n_max, dtype=jnp.int32))
    min_sep = db.min_sep if config.min_sep_deg is None else math.radians(config.min_sep_deg)
    sc = _Scene(v[order], m[order], c[order], n, min_sep, config.tolerance_arcsec * ARCSEC)
    return sc, order


def _filters(db: DeviceDatabase, config: PyramidConfig, sc: _Scene, o, star):
    """Magnitude and colour filters (§5.3.6–5.3.7) of scene star o against catalogue star(s)
    ``star``."""
    ok = _passes(sc.m[o], db.magnitudes[star], config.magnitude_tolerance)
    for col, tol in enumerate(config.colour_tolerances or ()):
        if tol is not None:
            ok &= _passes(sc.c[o, col], db.colours[star, col], tol)
    return ok


def _triangles(db: DeviceDatabase, config: PyramidConfig, chunk: int, sc: _Scene, i, j, k):
    """Candidate triangles of kernel (i, j, k): counts without and with the mirror test, the
    first of each as catalogue stars of (i, j, k), and the overflow flag (module docstring)."""
    # sides ij, ik, jk; stream the one with the smallest window: base (p, q), third r, with
    # (p, q, r) = (i, j, k), (i, k, j) or (j, k, i)
    theta3, use3, lo3, hi3 = sc.band(jnp.stack([i, i, j]), jnp.stack([j, k, k]))
    start3, stop3 = device_kvector_window(db, lo3, hi3)
    pick = jnp.argmin(stop3 - start3)
    p = jnp.stack([i, i, j])[pick]
    q = jnp.stack([j, k, k])[pick]
    r = jnp.stack([k, j, i])[pick]
    start, stop, lo_pq, hi_pq = start3[pick], stop3[pick], lo3[pick], hi3[pick]
    pr = jnp.array([1, 0, 0])[pick]  # sides p–r and q–r among (ij, ik, jk)
    qr = jnp.array([2, 2, 1])[pick]
    th_pr, use_pr, lo_pr, hi_pr = theta3[pr], use3[pr], lo3[pr], hi3[pr]
    lo_qr, hi_qr = lo3[qr], hi3[qr]
    # handedness in the reference's order (i, j, k) / (I, J, K), so that a triad collinear to
    # rounding gets the same sign from both implementations
    s_obs = _triple_sign(sc.v[i], sc.v[j], sc.v[k])
    n_lanes = 2 * chunk * 2  # packed candidates per step (≥ 2·capacity guarantees progress)
    if n_lanes < 2 * db.capacity:
        n_lanes = 2 * db.capacity
    lane = jnp.arange(n_lanes, dtype=jnp.int32)
    none3 = jnp.full(3, -1, jnp.int32)

    def body(st):
        pos, n_all, n_nm, first_all, first_nm, over = st
        idx = pos + jnp.arange(chunk, dtype=jnp.int32)
        pq = db.pairs.at[idx].get(mode="clip")
        cpq = db.cosines.at[idx].get(mode="clip")
        live = (idx < stop) & (cpq >= lo_pq) & (cpq <= hi_pq)  # purge k-vector outliers
        big_p = pq.reshape(-1)  # orientations pair-major: (P0, P1), (P1, P0), ...
        big_q = pq[:, ::-1].reshape(-1)
        live2 = jnp.repeat(live, 2)
        first, count = _neighbours(db, big_p, th_pr, use_pr & live2)
        over = over | jnp.any(count > db.capacity)
        ends = jnp.cumsum(count)
        # whole pairs whose candidates fit in the lanes (all of them, usually)
        pair_end = ends[1::2]
        n_take = jnp.sum(pair_end <= n_lanes, dtype=jnp.int32)
        used = jnp.where(n_take > 0, pair_end[jnp.maximum(n_take - 1, 0)], 0)
        owner = jnp.sum(lane[:, None] >= ends[None, :], axis=1, dtype=jnp.int32)
        owner = jnp.minimum(owner, 2 * chunk - 1)
        entry = first[owner] + lane - (ends[owner] - count[owner])
        ok = lane < used
        big_r = db.nbr_stars.at[entry].get(mode="clip")
        c_pr = db.nbr_cosines.at[entry].get(mode="clip")
        bp, bq = big_p[owner], big_q[owner]
        ok &= (c_pr >= lo_pr) & (c_pr <= hi_pr) & _is_pair(db, bq, big_r, lo_qr, hi_qr)
        ok &= (_filters(db, config, sc, p, bp) & _filters(db, config, sc, q, bq)
               & _filters(db, config, sc, r, big_r))
        big_i = jnp.where(pick == 2, big_r, bp)  # (I, J, K) from (P, Q, R), per side
        big_j = jnp.where(pick == 0, bq, jnp.where(pick == 1, big_r, bp))
        big_k = jnp.where(pick == 0, big_r, bq)
        s_cat = _triple_sign(db.vectors[big_i], db.vectors[big_j], db.vectors[big_k])
        mirror_ok = (s_cat == s_obs) & (s_cat != 0)
        ok_nm = ok & mirror_ok
        # one variadic reduction for counts and first hits (separate reductions would each
        # recompute the flags)
        big = jnp.int32(n_lanes)
        c_all, c_nm, at_all, at_nm = lax.reduce(
            (ok.astype(jnp.int32), ok_nm.astype(jnp.int32), jnp.where(ok, lane, big),
             jnp.where(ok_nm, lane, big)),
            (jnp.int32(0), jnp.int32(0), big, big),
            lambda x, y: (x[0] + y[0], x[1] + y[1], jnp.minimum(x[2], y[2]),
                          jnp.minimum(x[3], y[3])), (0,))

        def first_of(at, count, prev, n_prev):
            at = jnp.minimum(at, n_lanes - 1)
            got = jnp.stack([bp[at], bq[at], big_r[at]])
            return jnp.where((n_prev == 0) & (count > 0), got, prev)

        first_all = first_of(at_all, c_all, first_all, n_all)
        first_nm = first_of(at_nm, c_nm, first_nm, n_nm)
        return pos + n_take, n_all + c_all, n_nm + c_nm, first_all, first_nm, over

    def cond(st):
        pos, _, n_nm, _, _, over = st
        return (pos < stop) & (n_nm < 2) & ~over

    zero = jnp.zeros((), jnp.int32)
    _, n_all, n_nm, first_all, first_nm, over = lax.while_loop(
        cond, body, (start, zero, zero, none3, none3, jnp.zeros((), bool)))
    # back from (p, q, r) to (i, j, k): position in (p, q, r) of i, j and k for each side
    perm = jnp.array([[0, 1, 2], [0, 2, 1], [2, 0, 1]])[pick]
    return n_all, n_nm, first_all[perm], first_nm[perm], over


def _confirm(db: DeviceDatabase, config: PyramidConfig, sc: _Scene, kernel, tri):
    """Steps 6–7 of the reference: every other star's unique candidate against the triad.
    Returns (local ids (n_max,), confirmation star or −1, overflow)."""
    n_max = sc.m.shape[0]
    i, j, k = kernel
    big_i, big_j, big_k = tri[0], tri[1], tri[2]
    rows = jnp.arange(n_max)
    lanes = jnp.arange(db.capacity)
    th_i, use_i, lo_i, hi_i = sc.band(i, rows)
    _, _, lo_j, hi_j = sc.band(j, rows)
    _, _, lo_k, hi_k = sc.band(k, rows)
    others = (rows < sc.n) & (rows != i) & (rows != j) & (rows != k)
    first, count = _neighbours(db, big_i, th_i, use_i & others)  # (n_max,)
    over = jnp.any(count > db.capacity)
    entry = first[:, None] + lanes
    cand = db.nbr_stars.at[entry].get(mode="clip")  # (n_max, D)
    c_ir = db.nbr_cosines.at[entry].get(mode="clip")
    ok = (lanes < count[:, None]) & (c_ir >= lo_i[:, None]) & (c_ir <= hi_i[:, None])
    ok &= _is_pair(db, big_j, cand, lo_j[:, None], hi_j[:, None])
    ok &= _is_pair(db, big_k, cand, lo_k[:, None], hi_k[:, None])
    ok &= _passes(sc.m[:, None], db.magnitudes[cand], config.magnitude_tolerance)
    unique = jnp.sum(ok, axis=1) == 1
    pick = jnp.take_along_axis(cand, jnp.argmax(ok, axis=1)[:, None], 1)[:, 0]
    found = jnp.where(unique, pick, -1).astype(jnp.int32)
    r_conf = jnp.where(jnp.any(unique), jnp.argmax(unique), -1).astype(jnp.int32)
    local = found.at[jnp.stack([i, j, k])].set(tri)
    pyramid = (rows == i) | (rows == j) | (rows == k) | (rows == r_conf)
    shared = jnp.sum((local[:, None] == local[None, :]) & (local[:, None] >= 0), axis=1) > 1
    local = jnp.where(shared & ~pyramid, -1, local)
    return local, r_conf, over


def _identify_scene(db: DeviceDatabase, config: PyramidConfig, chunk: int, v, m, c, mask):
    """One scene → (ids (n_max,), status, kernels tried, attitude (3, 3), kernel (4,))."""
    n_max = mask.shape[0]
    sc, order = _scene(db, config, v, m, c, mask)
    n = sc.n
    total = jnp.maximum(n * (n - 1) * (n - 2) // 6, 0)
    limit = total if config.max_kernels is None else jnp.minimum(total, config.max_kernels)
    enhanced = config.kernel_kind == "EPS"
    none_ids = jnp.full(n_max, -1, jnp.int32)
    p_chance = chance_identification_probability(db.vectors.shape[0], db.tolerance)

    def body(st):
        t, gen, saw_amb, saw_rej, status, local, pyr, prob = st
        i, j, k = _kernel_stars(gen)
        n_all, n_nm, first_all, first_nm, over = _triangles(db, config, chunk, sc, i, j, k)
        if config.mirror_check_all_triads:
            cnt, tri = n_nm, first_nm
        else:
            purge = (n == 3) | (n_all > 1)
            cnt, tri = jnp.where(purge, n_nm, n_all), jnp.where(purge, first_nm, first_all)
        saw_amb = saw_amb | (cnt > 1)
        status = jnp.where(over, Status.OVERFLOW,
                           jnp.where((n == 3) & (cnt > 1), Status.AMBIGUOUS, status))
        unique = (cnt == 1) & ~over

        def confirm(_):
            return _confirm(db, config, sc, (i, j, k), tri)

        def skip(_):
            return none_ids, jnp.int32(-1), jnp.zeros((), bool)

        conf_ids, r_conf, c_over = lax.cond(unique & (n > 3), confirm, skip, None)
        three = none_ids.at[jnp.stack([i, j, k])].set(tri)
        done3 = unique & (n == 3)
        done4 = unique & (n > 3) & (r_conf >= 0) & ~c_over
        # step 8 (reference): acceptance by the false-match probability
        n_pyr = jnp.where(done3, 3, 4)
        found = jnp.sum(jnp.where(done3, three, conf_ids) >= 0) - n_pyr
        p_kernel = jnp.minimum(1.0, (t + 1) * binomial_tail(found, n - n_pyr, p_chance))
        p_kernel = jnp.where(found > 0, p_kernel, 1.0)
        if config.mirror_test:  # reference proper_match: the whole match's handedness
            cand = jnp.where(done3, three, conf_ids)
            b_r = jnp.einsum("n,ni,nj->ij", (cand >= 0).astype(sc.v.dtype), sc.v,
                             db.vectors[jnp.maximum(cand, 0)])
            proper = jnp.linalg.det(b_r) > COLLINEAR
            saw_rej = saw_rej | ((done3 | done4) & ~proper)
            done3, done4 = done3 & proper, done4 & proper
        if config.max_false_match is not None:
            accept = p_kernel < config.max_false_match
            saw_rej = saw_rej | ((done3 | done4) & ~accept)
            done3, done4 = done3 & accept, done4 & accept
        prob = jnp.where(done3 | done4, p_kernel, prob)
        status = jnp.where(unique & c_over, Status.OVERFLOW, status)
        status = jnp.where(done3 | done4, Status.IDENTIFIED, status)
        local = jnp.where(done3, three, jnp.where(done4, conf_ids, local))
        pyr = jnp.where(done3 | done4, jnp.stack([i, j, k, jnp.where(done3, -1, r_conf)]), pyr)
        return (t + 1, _next_kernel(gen, n, enhanced), saw_amb, saw_rej, status, local, pyr,
                prob)

    def cond(st):
        t, status = st[0], st[4]
        return (status == RUNNING) & (t < limit)

    no = jnp.zeros((), bool)
    init = (jnp.zeros((), jnp.int32), _first_kernel(), no, no, jnp.asarray(RUNNING, jnp.int32),
            none_ids, jnp.full(4, -1, jnp.int32), jnp.ones(()))
    t, _, saw_amb, saw_rej, status, local, pyr, prob = lax.while_loop(cond, body, init)
    exhausted = jnp.where(saw_amb, Status.AMBIGUOUS, Status.NO_MATCH)
    ended = jnp.where(saw_rej, Status.REJECTED,
                      jnp.where(limit < total, Status.GAVE_UP, exhausted))
    status = jnp.where(status == RUNNING, ended, status)
    status = jnp.where(n < 3, Status.TOO_FEW_STARS, status).astype(jnp.int32)
    identified = status == Status.IDENTIFIED
    local = jnp.where(identified, local, -1)
    got = local >= 0
    att = wahba_svd(sc.v, db.vectors[jnp.maximum(local, 0)], got.astype(sc.v.dtype))
    att = jnp.where(identified, att, jnp.nan)
    ids = jnp.full(n_max, -1, jnp.int32).at[order].set(local)
    kernel = jnp.where(identified & (pyr >= 0), order[jnp.maximum(pyr, 0)], -1)
    return ids, status, t, att, kernel, jnp.where(identified, prob, 1.0)


class Identification(eqx.Module):
    """``identify`` output for B scenes of n entries.

    Attributes:
        ids: catalogue row (database index) of every scene entry, −1 = not identified (and for
            masked entries), ``(B, n)`` int32.
        status: ``Status`` values, ``(B,)`` int32.
        n_kernels: kernels tried, ``(B,)``.
        attitudes: ``(B, 3, 3)``, rows = tracker axes in the catalogue frame; NaN unless
            identified.
        kernels: scene entries (i, j, k, r) of the confirmed pyramid (r = −1 for n = 3), −1
            unless identified, ``(B, 4)``.
        false_match: the identification's false-match probability (``reference`` step 8), 1
            unless identified (a mirror-image scene: its mirror's), ``(B,)``.
    """

    ids: Int[Array, "B n"]
    status: Int[Array, " B"]
    n_kernels: Int[Array, " B"]
    attitudes: Float[Array, "B 3 3"]
    kernels: Int[Array, "B 4"]
    false_match: Float[Array, " B"]


@eqx.filter_jit
def _identify_batch(db: DeviceDatabase, config: PyramidConfig, chunk: int, v, m, c, mask,
                    vectorise: bool = False):
    def one(*x):
        return _identify_scene(db, config, chunk, *x)

    out = jax.vmap(one)(v, m, c, mask) if vectorise else lax.map(lambda x: one(*x),
                                                                  (v, m, c, mask))
    return Identification(*out)


_PREPARED: dict[tuple[int, float, int | None], tuple[weakref.ref, DeviceDatabase]] = {}


def _prepared(database: PairDatabase, tolerance: float, capacity: int | None) -> DeviceDatabase:
    key = (id(database), float(tolerance), capacity)
    hit = _PREPARED.get(key)
    if hit is not None and hit[0]() is database:
        return hit[1]
    dd = prepare_database(database, tolerance, capacity)
    _PREPARED[key] = (weakref.ref(database), dd)
    weakref.finalize(database, _PREPARED.pop, key, None)
    return dd


def identify(database: PairDatabase | DeviceDatabase, scenes,
             config: PyramidConfig = PyramidConfig(), *, capacity: int | None = None,
             chunk: int = 64, threads: int = 2, vectorise: bool | None = None
             ) -> Identification:
    """Identify a batch of scenes with the batched Pyramid (module docstring; the rules are
    ``reference.py``'s).

    Args:
        database: ``build_database(...)`` (prepared and cached on first use) or the result
            of ``prepare_database`` (its tolerance must be the config's).
        scenes: ``observe.Scenes`` or anything with vectors ``(B, n, 3)`` (tracker frame),
            magnitudes ``(B, n)``, colours ``(B, n, k)`` and mask ``(B, n)``. An entry with a
            non-finite vector (or magnitude, under the magnitude filter) counts as masked, and
            masked values are never read (``reference`` module docstring).
        config: the switches (``PyramidConfig``).
        capacity: band capacity (module docstring); default: never overflows.
        chunk: catalogue pairs per triangle-stream step.
        threads: the batch is cut into this many equal parts (the last padded with empty
            scenes), run concurrently from host threads — XLA's CPU runtime runs one program
            on one core, so this is how a CPU's cores are used. Every scene is computed by
            the same compiled per-scene loop, so results do not depend on the batch.
        vectorise: vmap the scenes (every while loop then runs to the batch's longest: the
            accelerator layout) instead of ``lax.map`` + host threads (the CPU layout, where
            vmapped scenes measured 2–10× slower); default: vmap unless the default backend
            is the CPU. Outcomes are identical either way (tested).

    Raises:
        ValueError: shapes that disagree, more colour tolerances than colour columns, or a
            prepared database sized for another tolerance.
    """
    if isinstance(database, PairDatabase):
        db = _prepared(database, config.tolerance_arcsec, capacity)
    else:
        db = database
        if db.tolerance != config.tolerance_arcsec:
            raise ValueError(f"database prepared for δθ = {db.tolerance}″, config has "
                             f"{config.tolerance_arcsec}″")
    v = jnp.asarray(scenes.vectors, dtype=jnp.float64)
    mask = jnp.asarray(scenes.mask, dtype=bool)
    m = jnp.asarray(scenes.magnitudes, dtype=jnp.float64)
    k_db = db.colours.shape[1]
    col = getattr(scenes, "colours", None)
    if col is None:
        c = jnp.full(mask.shape + (k_db,), jnp.nan)
    else:
        c = jnp.asarray(col, dtype=jnp.float64)
        c = c[..., None] if c.ndim == mask.ndim else c
    if v.shape != mask.shape + (3,) or m.shape != mask.shape:
        raise ValueError(f"vectors {v.shape}, magnitudes {m.shape} and mask {mask.shape} "
                         "disagree")
    tols = config.colour_tolerances
    if tols is not None and len(tols) > min(c.shape[-1], k_db):
        raise ValueError(f"{len(tols)} colour tolerances for {c.shape[-1]} observed and "
                         f"{k_db} catalogue colour columns")
    if chunk < 1 or threads < 1:
        raise ValueError("chunk and threads must be >= 1")
    b = mask.shape[0]
    if b == 0:
        n = mask.shape[1]
        return Identification(jnp.zeros((0, n), jnp.int32), jnp.zeros(0, jnp.int32),
                              jnp.zeros(0, jnp.int32), jnp.zeros((0, 3, 3)),
                              jnp.zeros((0, 4), jnp.int32), jnp.zeros(0))
    if vectorise is None:
        vectorise = jax.default_backend() != "cpu"
    common = (db, config, int(chunk), int(threads), bool(vectorise))
    out = _identify_parts(*common, v, m, c, mask)
    if not config.mirror_test:
        return out
    # mirror test (reference module docstring): the same scenes with x negated
    flipped = _identify_parts(*common, v * jnp.array([-1.0, 1.0, 1.0]), m, c, mask)
    failed = ((out.status != Status.IDENTIFIED) & (out.status != Status.TOO_FEW_STARS)
              & (out.status != Status.OVERFLOW))
    mirror = failed & (flipped.status == Status.IDENTIFIED)
    return Identification(
        out.ids, jnp.where(mirror, Status.MIRROR_IMAGE, out.status).astype(jnp.int32),
        out.n_kernels + jnp.where(failed, flipped.n_kernels, 0), out.attitudes, out.kernels,
        jnp.where(mirror, flipped.false_match, out.false_match))


def _identify_parts(db: DeviceDatabase, config: PyramidConfig, chunk: int, threads: int,
                    vectorise: bool, v, m, c, mask) -> Identification:
    """One pass of the batched identifier, the batch cut into ``threads`` parts (one part
    when vectorised)."""
    b = mask.shape[0]
    parts = 1 if vectorise else max(1, min(int(threads), b))
    if parts == 1:
        return _identify_batch(db, config, int(chunk), v, m, c, mask, vectorise)
    per = -(-b // parts)
    pad = per * parts - b

    def padded(x, fill):
        return jnp.concatenate([x, jnp.full((pad,) + x.shape[1:], fill, x.dtype)]) if pad else x

    xs = (padded(v, 0.0), padded(m, 0.0), padded(c, jnp.nan), padded(mask, False))

    def run(s: int) -> Identification:
        part = tuple(x[s * per:(s + 1) * per] for x in xs)
        return jax.block_until_ready(_identify_batch(db, config, int(chunk), *part))

    with ThreadPoolExecutor(parts) as pool:
        outs = list(pool.map(run, range(parts)))
    return jax.tree.map(lambda *ys: jnp.concatenate(ys)[:b], *outs)


def as_numpy(result: Identification) -> dict[str, np.ndarray]:
    """The fields of an ``Identification`` as numpy arrays (ids and kernels int64)."""
    return {"ids": np.asarray(result.ids, np.int64), "status": np.asarray(result.status),
            "n_kernels": np.asarray(result.n_kernels), "attitudes": np.asarray(result.attitudes),
            "kernels": np.asarray(result.kernels, np.int64),
            "false_match": np.asarray(result.false_match)}


__all__ = ["DeviceDatabase", "Identification", "as_numpy", "band_capacity",
           "device_kvector_window", "identify", "prepare_database"]
