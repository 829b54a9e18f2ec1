"""The steps of one scene of the batched Pyramid (``pyramid.py``'s module docstring says how they
are laid out for XLA; ``reference.py``'s states the rules): the filters, the PS/EPS kernel
counter (Figs 5.8–5.9), the compacted scene and its separation bands, the streamed candidate
triangles of a kernel (§5.2.5, §5.3.4) and the confirming star (§5.2.6). Pure array functions
of one scene, jit/vmap-able; ``db`` is a ``device_database.DeviceDatabase``, ``config`` the
switches (``PyramidConfig.switches()``: static) and ``tol`` their values (``Tolerances``:
traced).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
from jax import lax
from jaxtyping import Array

from ..attitude import wahba_svd
from .config import COLLINEAR, POSITION_FACTOR, PyramidConfig, Tolerances
from .device_database import DeviceDatabase, device_kvector_window

BIN_MARGIN = 1e-9  # [rad] widening of a θ-bin query (arccos rounding is ~1e-16 rad)


def passes(obs, cat, tol):
    """Open-interval filter |obs − cat| < tol, NaN passing (reference ``passes``)."""
    if tol is None:
        return jnp.ones(jnp.broadcast_shapes(jnp.shape(obs), jnp.shape(cat)), bool)
    return ~(jnp.abs(obs - cat) >= tol)


def triple_sign(a, b, c):
    """``reference.handedness`` of a · (b × c) over the last axis: its sign, 0 if collinear."""
    cross = jnp.stack(
        [
            b[..., 1] * c[..., 2] - b[..., 2] * c[..., 1],
            b[..., 2] * c[..., 0] - b[..., 0] * c[..., 2],
            b[..., 0] * c[..., 1] - b[..., 1] * c[..., 0],
        ],
        axis=-1,
    )
    t = jnp.sum(a * cross, axis=-1)
    return jnp.where(jnp.abs(t) < COLLINEAR, 0.0, jnp.sign(t))


def is_pair(db: DeviceDatabase, x, y, lo, hi):
    """Whether catalogue stars x, y form a database pair with cos θ in [lo, hi]."""
    c = jnp.sum(db.vectors[x] * db.vectors[y], axis=-1)  # bitwise the database's einsum
    return (x != y) & (c >= lo) & (c <= hi) & (c >= db.cos_max_sep) & (c <= db.cos_min_sep)


def neighbours(db: DeviceDatabase, star, theta, usable):
    """Superset range of ``star``'s neighbours within θ ± δθ: (first entry, count); count 0
    where not ``usable``. Broadcast over star/theta."""
    n_bins = db.bins.shape[1] - 1
    b_lo = jnp.clip(jnp.floor((theta - db.bin_width - BIN_MARGIN) / db.bin_width), 0, n_bins)
    b_hi = jnp.clip(jnp.floor((theta + db.bin_width + BIN_MARGIN) / db.bin_width) + 1, 0, n_bins)
    first = db.bins[star, b_lo.astype(jnp.int32)]
    stop = db.bins[star, b_hi.astype(jnp.int32)]
    return first, jnp.where(usable, stop - first, 0)


def first_kernel():
    return jnp.ones(4, jnp.int32)  # (dj, dk, ii, i), 1-based as Figs 5.8-5.9


def next_kernel(state, n, enhanced: bool):
    """The kernel after ``state`` in the PS/EPS loop order (``kernels._kernels``, κ = 3)."""
    dj, dk, ii, i = state[0], state[1], state[2], state[3]
    step = 3 if enhanced else 1
    i_max = n - dj - dk
    nxt_i = i + step
    nxt_ii = ii + 1
    same_pass = nxt_i <= i_max
    new_pass = enhanced & (nxt_ii <= 3) & (nxt_ii <= i_max)
    new_dk = dk + 1 <= n - dj - 1
    return jnp.where(
        same_pass,
        jnp.stack([dj, dk, ii, nxt_i]),
        jnp.where(
            new_pass,
            jnp.stack([dj, dk, nxt_ii, nxt_ii]),
            jnp.where(
                new_dk, jnp.stack([dj, dk + 1, 1, 1]), jnp.stack([dj + 1, jnp.ones_like(dj), 1, 1])
            ),
        ),
    )


def kernel_stars(state):
    i = state[3] - 1
    return i, i + state[0], i + state[0] + state[1]


@dataclass(frozen=True)
class SceneStars:
    """One scene's observed stars, compacted (the n valid entries first), and the band rule."""

    v: Array  # (n_max, 3)
    m: Array  # (n_max,)
    c: Array  # (n_max, k)
    n: Array  # ()
    min_sep: Array | float  # [rad]
    delta: Array  # δθ [rad]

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


def compact_scene(
    db: DeviceDatabase, config: PyramidConfig, tol: Tolerances, v, m, c, mask
) -> tuple[SceneStars, Array, Array]:
    """The compacted scene, the entry at each compacted position (``order``) and the compacted
    position of each entry (``slot``, its inverse), both ``(n_max,)`` int32."""
    # non-finite entries count as masked (reference ``valid_entries``); every masked value is
    # replaced before any arithmetic, so that padding can never poison a sum (0 · NaN = NaN)
    mask = mask & jnp.all(jnp.isfinite(v), axis=-1)
    if config.magnitude_tolerance is not None:
        mask = mask & jnp.isfinite(m)
    v = jnp.where(mask[:, None], v, 0.0)
    m = jnp.where(mask, m, 0.0)
    c = jnp.where(mask[:, None], c, 0.0)
    n = jnp.sum(mask, dtype=jnp.int32)
    order, slot = compaction(mask)
    min_sep = db.min_sep if config.min_sep_deg is None else tol.min_sep
    sc = SceneStars(v[order], m[order], c[order], n, min_sep, tol.pair)
    return sc, order, slot


def compaction(mask: Array) -> tuple[Array, Array]:
    """The compaction that puts the valid entries first, in their own order, the rest after
    them, without a sort: (``order``: the entry at each position, ``slot``: the position of
    each entry), both ``(n_max,)`` int32."""
    n_max = mask.shape[0]
    n = jnp.sum(mask, dtype=jnp.int32)
    slot = jnp.where(mask, jnp.cumsum(mask) - 1, n + jnp.cumsum(~mask) - 1).astype(jnp.int32)
    return jnp.zeros(n_max, jnp.int32).at[slot].set(jnp.arange(n_max, dtype=jnp.int32)), slot


def with_triad(ids: Array, triad, stars: Array) -> Array:
    """``ids`` with its entries at the distinct positions ``triad`` = (i, j, k) set to
    ``stars`` ``(3,)``: selects, which XLA fuses, where a scatter would be an op of its own."""
    at = jnp.arange(ids.shape[0])
    i, j, k = triad
    return jnp.where(
        at == i, stars[0], jnp.where(at == j, stars[1], jnp.where(at == k, stars[2], ids))
    )


def magnitude_tolerance(config: PyramidConfig, tol: Tolerances):
    """The magnitude filter's tolerance (traced), None when the filter is off."""
    return None if config.magnitude_tolerance is None else tol.magnitude


def filters(db: DeviceDatabase, config: PyramidConfig, tol: Tolerances, sc: SceneStars, o, star):
    """Magnitude and colour filters (§5.3.6–5.3.7) of scene star o against catalogue star(s)
    ``star``."""
    ok = passes(sc.m[o], db.magnitudes[star], magnitude_tolerance(config, tol))
    for col, on in enumerate(config.colour_tolerances or ()):
        if on is not None:
            ok &= passes(sc.c[o, col], db.colours[star, col], tol.colours[col])
    return ok


def triangles(
    db: DeviceDatabase,
    config: PyramidConfig,
    tol: Tolerances,
    chunk: int,
    sc: SceneStars,
    i,
    j,
    k,
):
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
    s_obs = triple_sign(sc.v[i], sc.v[j], sc.v[k])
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
        first, count = neighbours(db, big_p, th_pr, use_pr & live2)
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
        ok &= (c_pr >= lo_pr) & (c_pr <= hi_pr) & is_pair(db, bq, big_r, lo_qr, hi_qr)
        ok &= (
            filters(db, config, tol, sc, p, bp)
            & filters(db, config, tol, sc, q, bq)
            & filters(db, config, tol, sc, r, big_r)
        )
        big_i = jnp.where(pick == 2, big_r, bp)  # (I, J, K) from (P, Q, R), per side
        big_j = jnp.where(pick == 0, bq, jnp.where(pick == 1, big_r, bp))
        big_k = jnp.where(pick == 0, big_r, bq)
        s_cat = triple_sign(db.vectors[big_i], db.vectors[big_j], db.vectors[big_k])
        mirror_ok = (s_cat == s_obs) & (s_cat != 0)
        ok_nm = ok & mirror_ok
        # one variadic reduction for counts and first hits (separate reductions would each
        # recompute the flags)
        big = jnp.int32(n_lanes)
        c_all, c_nm, at_all, at_nm = lax.reduce(
            (
                ok.astype(jnp.int32),
                ok_nm.astype(jnp.int32),
                jnp.where(ok, lane, big),
                jnp.where(ok_nm, lane, big),
            ),
            (jnp.int32(0), jnp.int32(0), big, big),
            lambda x, y: (
                x[0] + y[0],
                x[1] + y[1],
                jnp.minimum(x[2], y[2]),
                jnp.minimum(x[3], y[3]),
            ),
            (0,),
        )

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
        cond, body, (start, zero, zero, none3, none3, jnp.zeros((), bool))
    )
    # back from (p, q, r) to (i, j, k): position in (p, q, r) of i, j and k for each side
    perm = jnp.array([[0, 1, 2], [0, 2, 1], [2, 0, 1]])[pick]
    return n_all, n_nm, first_all[perm], first_nm[perm], over


def confirm(
    db: DeviceDatabase,
    config: PyramidConfig,
    tol: Tolerances,
    sc: SceneStars,
    kernel,
    tri,
    withheld: Array | None,
):
    """Steps 6–7 of the reference: every other star's unique candidate against the triad, but
    none that is ``withheld`` (``(N,)`` bool or None). Returns (local ids (n_max,),
    confirmation star or −1, overflow)."""
    n_max = sc.m.shape[0]
    i, j, k = kernel
    big_i, big_j, big_k = tri[0], tri[1], tri[2]
    rows = jnp.arange(n_max)
    lanes = jnp.arange(db.capacity)
    th_i, use_i, lo_i, hi_i = sc.band(i, rows)
    _, _, lo_j, hi_j = sc.band(j, rows)
    _, _, lo_k, hi_k = sc.band(k, rows)
    others = (rows < sc.n) & (rows != i) & (rows != j) & (rows != k)
    first, count = neighbours(db, big_i, th_i, use_i & others)  # (n_max,)
    over = jnp.any(count > db.capacity)
    entry = first[:, None] + lanes
    cand = db.nbr_stars.at[entry].get(mode="clip")  # (n_max, D)
    c_ir = db.nbr_cosines.at[entry].get(mode="clip")
    ok = (lanes < count[:, None]) & (c_ir >= lo_i[:, None]) & (c_ir <= hi_i[:, None])
    ok &= is_pair(db, big_j, cand, lo_j[:, None], hi_j[:, None])
    ok &= is_pair(db, big_k, cand, lo_k[:, None], hi_k[:, None])
    ok &= passes(sc.m[:, None], db.magnitudes[cand], magnitude_tolerance(config, tol))
    if config.position_check:  # reference step 7: near the direction the triad predicts
        triad = jnp.stack([i, j, k])
        att = wahba_svd(sc.v[triad], db.vectors[tri], jnp.ones(3, sc.v.dtype))
        cosine = jnp.einsum("ndj,ij,ni->nd", db.vectors[cand], att, sc.v)
        ok &= cosine >= jnp.cos(jnp.minimum(POSITION_FACTOR * tol.pair, math.pi))
    unique = jnp.sum(ok, axis=1) == 1
    pick = jnp.take_along_axis(cand, jnp.argmax(ok, axis=1)[:, None], 1)[:, 0]
    if withheld is not None:
        unique &= ~withheld[pick]
    found = jnp.where(unique, pick, -1).astype(jnp.int32)
    r_conf = jnp.where(jnp.any(unique), jnp.argmax(unique), -1).astype(jnp.int32)
    local = with_triad(found, (i, j, k), tri)
    pyramid = (rows == i) | (rows == j) | (rows == k) | (rows == r_conf)
    shared = jnp.sum((local[:, None] == local[None, :]) & (local[:, None] >= 0), axis=1) > 1
    local = jnp.where(shared & ~pyramid, -1, local)
    return local, r_conf, over
