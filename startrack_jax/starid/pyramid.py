"""The batched, jit-compiled Pyramid identifier (thesis ch. 5, Fig. 5.1, every switch of §5.3).

Semantics are those of ``reference.py`` (its module docstring is the specification: kernel order,
triangle rules, mirror check, confirmation, remaining stars, conflicts, statuses), and the tests
check identical per-star identities and statuses on large batches of scenes. What differs is how
the work is laid out for XLA (on CPU every executed op costs a fixed overhead, so the design
keeps the op count per scene small and the arrays dense):

* **Scenes** run through ``lax.map``, so each scene's kernel loop stops at its own first
  confirmed kernel: a scene that exhausts thousands of kernels does not make the others wait
  (vmapping scenes was measured slower on CPU: every while loop then runs to the batch's
  longest). ``identify`` runs one stream of scenes in the calling thread and starts no
  threads: a CPU's cores are used by one process per core (``startrack_jax.cores``, the Dask
  Monte Carlo's local workers), which on XLA's CPU runtime measured faster than threads.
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

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, Float, Int

from ..attitude import wahba_svd
from .acceptance import chance_identification_probability, confusable_stars
from .config import COLLINEAR, PyramidConfig, Status, Tolerances, confusion_radius
from .device_database import DeviceDatabase, prepare_database
from .false_match import binomial_tail
from .pairs import PairDatabase
from .pyramid_steps import (
    compact_scene,
    confirm,
    first_kernel,
    kernel_stars,
    magnitude_tolerance,
    next_kernel,
    triangles,
    with_triad,
)

RUNNING = -1  # loop state: no outcome yet


def _identify_scene(
    db: DeviceDatabase, config: PyramidConfig, tol: Tolerances, chunk: int, withheld, v, m, c, mask
):
    """One scene → (ids (n_max,), status, kernels tried, attitude (3, 3), kernel (4,)).
    ``config``: the switches (static); ``tol``: their values (traced); ``withheld``: the
    confusable catalogue stars ``(N,)`` (None: ``withhold_confusable`` off)."""
    n_max = mask.shape[0]
    sc, order, slot = compact_scene(db, config, tol, v, m, c, mask)
    n = sc.n
    total = jnp.maximum(n * (n - 1) * (n - 2) // 6, 0)
    limit = total if config.max_kernels is None else jnp.minimum(total, config.max_kernels)
    enhanced = config.kernel_kind == "EPS"
    none_ids = jnp.full(n_max, -1, jnp.int32)
    p_chance = tol.chance_probability

    def body(st):
        t, gen, saw_amb, saw_rej, status, local, pyr, prob = st
        i, j, k = kernel_stars(gen)
        n_all, n_nm, first_all, first_nm, over = triangles(db, config, tol, chunk, sc, i, j, k)
        if config.mirror_check_all_triads:
            cnt, tri = n_nm, first_nm
        else:
            purge = (n == 3) | (n_all > 1)
            cnt, tri = jnp.where(purge, n_nm, n_all), jnp.where(purge, first_nm, first_all)
        saw_amb = saw_amb | (cnt > 1)
        status = jnp.where(
            over, Status.OVERFLOW, jnp.where((n == 3) & (cnt > 1), Status.AMBIGUOUS, status)
        )
        unique = (cnt == 1) & ~over
        if withheld is not None:  # reference: a confusable triad star, next kernel
            unique &= ~jnp.any(withheld[tri])

        def confirmed(_):
            return confirm(db, config, tol, sc, (i, j, k), tri, withheld)

        def skip(_):
            return none_ids, jnp.int32(-1), jnp.zeros((), bool)

        conf_ids, r_conf, c_over = lax.cond(unique & (n > 3), confirmed, skip, None)
        three = with_triad(none_ids, (i, j, k), tri)
        done3 = unique & (n == 3)
        done4 = unique & (n > 3) & (r_conf >= 0) & ~c_over
        # step 8 (reference): acceptance by the false-match probability
        n_pyr = jnp.where(done3, 3, 4)
        found = jnp.sum(jnp.where(done3, three, conf_ids) >= 0) - n_pyr
        p_kernel = jnp.minimum(1.0, (t + 1) * binomial_tail(found, n - n_pyr, p_chance))
        p_kernel = jnp.where(found > 0, p_kernel, 1.0)
        if config.mirror_test:  # reference proper_match: the whole match's handedness
            cand = jnp.where(done3, three, conf_ids)
            b_r = jnp.einsum(
                "n,ni,nj->ij",
                (cand >= 0).astype(sc.v.dtype),
                sc.v,
                db.vectors[jnp.maximum(cand, 0)],
            )
            proper = jnp.linalg.det(b_r) > COLLINEAR
            saw_rej = saw_rej | ((done3 | done4) & ~proper)
            done3, done4 = done3 & proper, done4 & proper
        if config.max_false_match is not None:
            accept = p_kernel < tol.max_false_match
            saw_rej = saw_rej | ((done3 | done4) & ~accept)
            done3, done4 = done3 & accept, done4 & accept
        prob = jnp.where(done3 | done4, p_kernel, prob)
        status = jnp.where(unique & c_over, Status.OVERFLOW, status)
        status = jnp.where(done3 | done4, Status.IDENTIFIED, status)
        local = jnp.where(done3, three, jnp.where(done4, conf_ids, local))
        pyr = jnp.where(done3 | done4, jnp.stack([i, j, k, jnp.where(done3, -1, r_conf)]), pyr)
        return (t + 1, next_kernel(gen, n, enhanced), saw_amb, saw_rej, status, local, pyr, prob)

    def cond(st):
        t, status = st[0], st[4]
        return (status == RUNNING) & (t < limit)

    no = jnp.zeros((), bool)
    init = (
        jnp.zeros((), jnp.int32),
        first_kernel(),
        no,
        no,
        jnp.asarray(RUNNING, jnp.int32),
        none_ids,
        jnp.full(4, -1, jnp.int32),
        jnp.ones(()),
    )
    t, _, saw_amb, saw_rej, status, local, pyr, prob = lax.while_loop(cond, body, init)
    exhausted = jnp.where(saw_amb, Status.AMBIGUOUS, Status.NO_MATCH)
    ended = jnp.where(saw_rej, Status.REJECTED, jnp.where(limit < total, Status.GAVE_UP, exhausted))
    status = jnp.where(status == RUNNING, ended, status)
    status = jnp.where(n < 3, Status.TOO_FEW_STARS, status).astype(jnp.int32)
    identified = status == Status.IDENTIFIED
    local = jnp.where(identified, local, -1)
    got = (local >= 0).astype(sc.v.dtype)

    def attitude(_):
        return wahba_svd(sc.v, db.vectors[jnp.maximum(local, 0)], got)

    # a branch: an unidentified scene skips the SVD (under vmap both sides run, as a select)
    att = lax.cond(identified, attitude, lambda _: jnp.full((3, 3), jnp.nan, sc.v.dtype), None)
    ids = local[slot]  # entry i is compacted star slot[i]
    kernel = jnp.where(identified & (pyr >= 0), order[jnp.maximum(pyr, 0)], -1)
    return ids, status, t, att, kernel, jnp.where(identified, prob, 1.0)


def _retried(status):
    """Whether the mirror test identifies a scene of this first-pass status again."""
    return (
        (status != Status.IDENTIFIED)
        & (status != Status.TOO_FEW_STARS)
        & (status != Status.OVERFLOW)
    )


def _mirror_tested_scene(
    db: DeviceDatabase, config: PyramidConfig, tol: Tolerances, chunk: int, withheld, v, m, c, mask
):
    """``_identify_scene`` with the mirror test (reference module docstring): a scene that
    fails (``_retried``) is identified again with x negated, and if its mirror image
    identifies it is ``MIRROR_IMAGE`` (the mirror's P; kernels tried: both passes'; ids,
    attitude and kernel of the failed first pass). The two passes are a loop of one or two
    steps over one copy of the scene's program; under vmap a scene that needs no second pass
    runs it empty (its mask cleared), so the loop costs what its failed scenes cost."""
    flip = jnp.array([-1.0, 1.0, 1.0], v.dtype)
    scene = functools.partial(_identify_scene, db, config, tol, chunk, withheld)
    shapes = jax.eval_shape(scene, v, m, c, mask)
    blank = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

    def body(st):
        p, first, _ = st
        again = p == 1
        keep = mask & ~(again & ~_retried(first[1]))
        out = scene(jnp.where(again, v * flip, v), m, c, keep)
        first = jax.tree.map(lambda a, b: jnp.where(again, a, b), first, out)
        return p + 1, first, out

    def cond(st):
        p, first, _ = st
        return (p == 0) | ((p == 1) & _retried(first[1]))

    p, first, flipped = lax.while_loop(cond, body, (jnp.zeros((), jnp.int32), blank, blank))
    ids, status, t, att, kernel, prob = first
    retried = p == 2
    mirror = retried & (flipped[1] == Status.IDENTIFIED)
    status = jnp.where(mirror, Status.MIRROR_IMAGE, status).astype(jnp.int32)
    t = t + jnp.where(retried, flipped[2], 0)
    return ids, status, t, att, kernel, jnp.where(mirror, flipped[5], prob)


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


# jax.jit, not eqx.filter_jit: the database and the tolerances are pytrees of arrays (the
# database's two scalars static) and the switches are hashable, so jax's C++ dispatch applies —
# a one-scene call measured 0.24 ms through filter_jit's per-call partitioning
@functools.partial(jax.jit, static_argnums=(1, 3, 8))
def _identify_batch(
    db: DeviceDatabase,
    config: PyramidConfig,
    tol: Tolerances,
    chunk: int,
    v,
    m,
    c,
    mask,
    vectorise: bool = False,
):
    withheld = None
    if config.withhold_confusable:  # once per call, not per scene
        mag = magnitude_tolerance(config, tol)
        radius = confusion_radius(tol.pair)
        withheld = confusable_stars(
            db.close_separations, db.close_magnitudes, db.magnitudes, radius, mag, xp=jnp
        )
    scene = _mirror_tested_scene if config.mirror_test else _identify_scene

    def one(*x):
        return scene(db, config, tol, chunk, withheld, *x)

    out = jax.vmap(one)(v, m, c, mask) if vectorise else lax.map(lambda x: one(*x), (v, m, c, mask))
    return Identification(*out)


_GRANULE = 512  # scenes: batches above it are padded to a multiple of it


def identify(
    database: PairDatabase | DeviceDatabase,
    scenes,
    config: PyramidConfig = PyramidConfig(),
    *,
    capacity: int | None = None,
    chunk: int = 64,
    vectorise: bool | None = None,
) -> Identification:
    """Identify a batch of scenes with the batched Pyramid (module docstring; the rules are
    ``reference.py``'s).

    Args:
        database: the result of ``prepare_database`` (prepared for a δθ at least the
            config's: one prepared at the largest δθ of a sweep serves every value, with the
            same outcomes as one prepared at each), or a ``build_database(...)`` result,
            prepared anew on every call (≈ 0.15 s for Hipparcos-2 at 20°: prepare once for
            repeated calls; nothing is cached).
        scenes: ``observe.Scenes`` or anything with vectors ``(B, n, 3)`` (tracker frame),
            magnitudes ``(B, n)``, colours ``(B, n, k)`` and mask ``(B, n)``. An entry with a
            non-finite vector (or magnitude, under the magnitude filter) counts as masked, and
            masked values are never read (``reference`` module docstring).
        config: the switches (``PyramidConfig``). Its continuous values (δθ, the magnitude
            and colour tolerances, ``max_false_match``, ``min_sep_deg``) are traced: configs
            that differ only in them share one compiled program.
        capacity: band capacity (module docstring); default: never overflows.
        chunk: catalogue pairs per triangle-stream step.
        vectorise: vmap the scenes (every while loop then runs to the batch's longest: the
            accelerator layout) instead of ``lax.map`` (the CPU layout, where
            vmapped scenes measured 2–10× slower); default: vmap unless the default backend
            is the CPU. Outcomes are identical either way (tested).

    A batch of B scenes runs padded with empty scenes to the next power of two (B ≤ 512) or
    multiple of 512, and the outputs are cut back to B; in the CPU layout a padded batch above
    512 runs as blocks of 512, one call each. So batches of nearby sizes, and every batch above
    512, share one compiled program; the outcomes do not depend on padding or blocks (each
    scene is identified on its own).

    Raises:
        ValueError: shapes that disagree, more colour tolerances than colour columns, or a
            prepared database built for a smaller δθ than the config's.
    """
    if isinstance(database, PairDatabase):
        db = prepare_database(database, config.tolerance_arcsec, capacity)
    else:
        db = database
        if config.tolerance_arcsec > db.tolerance:
            raise ValueError(
                f"database prepared for δθ ≤ {db.tolerance}″, config has "
                f"{config.tolerance_arcsec}″: prepare it at the largest δθ it is to serve"
            )
    v = typed_array(scenes.vectors, np.float64)
    mask = typed_array(scenes.mask, np.bool_)
    m = typed_array(scenes.magnitudes, np.float64)
    k_db = db.colours.shape[1]
    col = getattr(scenes, "colours", None)
    if col is None:
        c = np.full(mask.shape + (k_db,), np.nan)
    else:
        c = typed_array(col, np.float64)
        c = c[..., None] if c.ndim == mask.ndim else c
    if v.shape != mask.shape + (3,) or m.shape != mask.shape:
        raise ValueError(f"vectors {v.shape}, magnitudes {m.shape} and mask {mask.shape} disagree")
    tols = config.colour_tolerances
    if tols is not None and len(tols) > min(c.shape[-1], k_db):
        raise ValueError(
            f"{len(tols)} colour tolerances for {c.shape[-1]} observed and "
            f"{k_db} catalogue colour columns"
        )
    if chunk < 1:
        raise ValueError("chunk must be >= 1")
    b = mask.shape[0]
    if b == 0:
        n = mask.shape[1]
        return Identification(
            jnp.zeros((0, n), jnp.int32),
            jnp.zeros(0, jnp.int32),
            jnp.zeros(0, jnp.int32),
            jnp.zeros((0, 3, 3)),
            jnp.zeros((0, 4), jnp.int32),
            jnp.zeros(0),
        )
    if vectorise is None:
        vectorise = jax.default_backend() != "cpu"
    tol = config.tolerances(
        chance_identification_probability(db.vectors.shape[0], config.tolerance_arcsec)
    )
    # padding (docstring): a compile costs ≈ 2.5 s on CPU, an empty scene ≈ 28 µs and a scene
    # ≈ 150 µs, so it costs at most ≈ 19 % on a small batch and 1 % on a large one
    size = 1 << (b - 1).bit_length() if b <= _GRANULE else -(-b // _GRANULE) * _GRANULE
    if size != b:
        v, m, c, mask = (padded_rows(x, size) for x in (v, m, c, mask))
    common = (db, config.switches(), tol, int(chunk))
    out = _in_blocks(common, v, m, c, mask, bool(vectorise))
    return out if size == b else _first_rows(out, b)


def _in_blocks(common: tuple, v, m, c, mask, vectorise: bool) -> Identification:
    """``_identify_batch`` over the padded batch: whole when it is at most ``_GRANULE`` scenes
    or vmapped (an accelerator wants the large batch), else one ``_GRANULE`` block per call —
    the ``lax.map`` program does not grow with the block, so one compile serves every size."""
    size = mask.shape[0]
    if vectorise or size <= _GRANULE:
        return _identify_batch(*common, v, m, c, mask, vectorise)
    parts = [
        _identify_batch(*common, *(x[i : i + _GRANULE] for x in (v, m, c, mask)), vectorise)
        for i in range(0, size, _GRANULE)
    ]
    return jax.tree.map(lambda *p: jnp.concatenate(p), *parts)


def padded_rows(x, size: int):
    """``x`` with rows of zeros (False for a mask: empty scenes) appended up to ``size``."""
    xp = jnp if isinstance(x, jax.Array) else np
    return xp.concatenate([x, xp.zeros((size - x.shape[0],) + x.shape[1:], x.dtype)])


@functools.partial(jax.jit, static_argnums=1)
def _first_rows(out: Identification, b: int) -> Identification:
    return jax.tree.map(lambda x: x[:b], out)


def typed_array(x, dtype):
    """``x`` as an array of ``dtype``: a jax array stays on its device, anything else becomes
    numpy (the jitted call moves it, cheaper than an eager ``jnp.asarray``)."""
    if isinstance(x, jax.Array):
        return x if x.dtype == dtype else x.astype(dtype)
    return np.asarray(x, dtype)


def as_numpy(result: Identification) -> dict[str, np.ndarray]:
    """The fields of an ``Identification`` as numpy arrays (ids and kernels int64)."""
    return {
        "ids": np.asarray(result.ids, np.int64),
        "status": np.asarray(result.status),
        "n_kernels": np.asarray(result.n_kernels),
        "attitudes": np.asarray(result.attitudes),
        "kernels": np.asarray(result.kernels, np.int64),
        "false_match": np.asarray(result.false_match),
    }


__all__ = ["Identification", "as_numpy", "identify"]
