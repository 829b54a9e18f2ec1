"""Tracking mode: identify a scene from a prior attitude instead of from scratch.

A star tracker that has identified one frame knows the next frame's attitude to within what the
platform turned in between (gyros, or the last rate); searching pair lists again (lost in
space, ``pyramid.py``) throws that away. ``track`` uses it:

1. **Predict.** Each valid observed star b (tracker frame) is carried to the catalogue frame by
   the prior, r = Aᵀ b (A: rows = tracker axes in the catalogue frame, as ``observe.Truth``).
   A prior wrong by a rotation of angle e moves every r by at most e.
2. **Associate** (three passes, windows w₁ > w₂ > w₃). Pass 1 uses w₁ = e + k σ (σ: the
   per-axis centroid noise [rad], k = ``k_sigma``); w₃ = k σ; w₂ = √(w₁ w₃). In each pass an
   observed star is associated with the catalogue star nearest its predicted direction if that
   star is the only one within the window (and passes the magnitude filter, §5.3.6); two or
   more within the window leave it unassociated. The candidates come from a cube-map cell table
   (``sky_cells``): every catalogue star within the cell's radius + ``max_window`` of its
   centre, so one lookup per star finds all candidates.
3. **Refine.** After each pass the attitude is refined to Wahba's solution over the
   associated stars (equal weights) by Gauss–Newton steps from the current one (2, 2, 4;
   proper rotation by construction; ``_refined``); the next pass predicts from it. A pass with
   fewer than 2 associations keeps the previous attitude.
4. **Verify** (``false_match``): if the prior were wrong, an observed star would fall within
   w₁ of some catalogue star by chance with p = 1 − exp(−ρ π w₁²), ρ the catalogue density
   [sr⁻¹] around the prior's boresight (the cell table's cone count); the false-match
   probability is P(X ≥ k), X ~ Binomial(n, p), for the k stars associated in the last pass of
   the n valid ones used (one hypothesis: T = 1). p is taken at w₁, the widest window, the
   conservative choice; ``tests/startrack_jax/test_tracking.py`` checks on 1e5 hostile scenes
   (random points, real skies under wrong priors) that P is not optimistic.
5. **Accept**: k ≥ ``min_matches``, P ≤ ``max_false_match`` and the answer within w₁ of the
   prior (rotation angle, Eq. 4.7: a fit the prior's own bound says is impossible — e.g. a
   roll about two close stars that the noise leaves unconstrained — is no answer) →
   ``Status.IDENTIFIED`` with the last pass's ids and attitude. Otherwise ``REJECTED``
   (k ≥ ``min_matches`` but P too large or the jump too far), ``NO_MATCH`` (fewer
   associations) or ``TOO_FEW_STARS`` (n < ``min_matches``); ids −1 and a NaN attitude.

Valid entries follow ``reference.py``: mask True and a finite vector (and, with the magnitude
filter, a finite magnitude); anything else is treated as masked and never read. A non-finite
prior attitude or prior error makes the scene ``NO_MATCH`` (defined, never a NaN attitude with
``IDENTIFIED``); ``track`` refuses prior matrices that are not rotations and windows beyond
the table's ``max_window``.

``track(..., fallback=(database, pyramid_config))`` runs the lost-in-space identifier on the
scenes the prior failed (its result then says ``lost_in_space``), so a tracker that lost lock
reacquires in the same call.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ..attitude import rotation_matrix
from ..sky_cells import cell_of
from .acceptance import confusable_stars
from .config import ARCSEC, PyramidConfig, Status
from .device_database import DeviceDatabase
from .false_match import false_match_probability
from .pairs import CLOSE_RADIUS_DEG, PairDatabase
from .pyramid import as_numpy, identify, padded_rows, typed_array
from .pyramid_steps import compaction
from .tracking_database import TrackingDatabase, prepare_tracking


def _scalar(x):
    """A float64 numpy scalar array (a traced leaf under jit; cheap to read on the host)."""
    try:
        return np.asarray(x, np.float64)
    except jax.errors.TracerArrayConversionError:  # built inside a traced function
        return x


class TrackingConfig(eqx.Module):
    """Tracking switches; the numbers are traced (a sweep over them compiles once).

    Attributes:
        centroid_sigma_arcsec: per-axis centroid noise σ of the observed directions [″].
        k_sigma: windows in units of σ (module docstring, step 2; 5: a true star falls outside
            a 5σ radius with probability exp(−12.5) ≈ 4e-6 for Gaussian noise per axis).
        max_false_match: acceptance threshold on the false-match probability (step 5).
        min_matches: associations needed for an answer (≥ 2 fix an attitude; default 3).
        max_stars: the first valid entries of a scene that are associated (list order:
            brightest first when the list is sorted by magnitude); the others get id −1.
        magnitude_tolerance: open-interval magnitude filter [mag] (§5.3.6); None: off (static).
        withhold_confusable: never associate a confusable catalogue star (step 2; static).
    """

    centroid_sigma_arcsec: Float[ArrayLike, ""] = eqx.field(converter=_scalar, default=60.0)
    k_sigma: Float[ArrayLike, ""] = eqx.field(converter=_scalar, default=5.0)
    max_false_match: Float[ArrayLike, ""] = eqx.field(converter=_scalar, default=1e-6)
    min_matches: int = eqx.field(static=True, default=3)
    max_stars: int = eqx.field(static=True, default=16)
    magnitude_tolerance: float | None = eqx.field(static=True, default=None)
    withhold_confusable: bool = eqx.field(static=True, default=False)

    def tight_window(self) -> Float[ArrayLike, ""]:
        """w₃ = k σ [rad], the last pass's window (module docstring, step 2)."""
        return self.k_sigma * self.centroid_sigma_arcsec * ARCSEC

    def __check_init__(self) -> None:
        for name in ("centroid_sigma_arcsec", "k_sigma", "max_false_match"):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray):  # traced: checked where it was made
                continue
            if value.shape != () or not np.isfinite(value) or not value > 0:
                raise ValueError(f"TrackingConfig.{name} must be a positive number, got {value}")
            if name == "max_false_match" and not value <= 1:
                raise ValueError(f"TrackingConfig.max_false_match must be in (0, 1], got {value}")
        if self.max_stars < self.min_matches:
            raise ValueError("TrackingConfig.max_stars must be >= min_matches")
        if self.min_matches < 2:
            raise ValueError(f"TrackingConfig.min_matches must be >= 2, got {self.min_matches}")
        if self.magnitude_tolerance is not None and not self.magnitude_tolerance > 0:
            raise ValueError("TrackingConfig.magnitude_tolerance must be None or positive")


class Track(eqx.Module):
    """``track`` output for B scenes of n entries.

    Attributes:
        ids: catalogue row of every entry, −1 = not identified (and masked), ``(B, n)`` int32.
        status: ``Status`` values, ``(B,)`` int32.
        attitudes: ``(B, 3, 3)``, rows = tracker axes in the catalogue frame; NaN unless
            identified.
        false_match: the answer's false-match probability (step 4), ``(B,)``; 1 where no star
            was associated. From the lost-in-space identifier where it answered.
        n_matched: stars associated in the last pass, ``(B,)`` (lost in space: stars
            identified).
        lost_in_space: True where the answer comes from the fallback identifier, ``(B,)``.
    """

    ids: Int[Array, "B n"]
    status: Int[Array, " B"]
    attitudes: Float[Array, "B 3 3"]
    false_match: Float[Array, " B"]
    n_matched: Int[Array, " B"]
    lost_in_space: Bool[Array, " B"]


def _associate(
    tdb: TrackingDatabase, config: TrackingConfig, withheld, b, m, valid, attitude, window
):
    """One pass (module docstring, step 2): ids ``(n,)`` (−1: none) of the unique catalogue star
    within ``window`` [rad] of each predicted direction, unless it is ``withheld`` (``(N + 1,)``
    bool, or None)."""
    r = b @ attitude  # r_i = Aᵀ b_i, (n, 3)
    cand = tdb.cell_stars[jax.vmap(lambda x: cell_of(x, tdb.grid))(r)]  # (n, K)
    cos = jnp.einsum("nkj,nj->nk", tdb.vectors[cand], r)
    inside = cos >= jnp.cos(window)
    if config.magnitude_tolerance is not None:
        inside &= ~(jnp.abs(m[:, None] - tdb.magnitudes[cand]) >= config.magnitude_tolerance)
    inside &= valid[:, None]
    unique = jnp.sum(inside, axis=1) == 1
    nearest = jnp.take_along_axis(cand, jnp.argmax(jnp.where(inside, cos, -2.0), 1)[:, None], 1)
    if withheld is not None:
        unique &= ~withheld[nearest[:, 0]]
    return jnp.where(unique, nearest[:, 0], -1)


def _refined(tdb: TrackingDatabase, b, ids, attitude, steps: int):
    """``steps`` Gauss–Newton steps of Wahba's problem from ``attitude`` over the associated
    stars (``attitude`` if fewer than 2): with p = A r, min Σ |b − R(φ) p|² linearised in the
    small rotation φ gives H φ = Σ p × b, H = Σ (I − p pᵀ) (positive definite for two
    non-parallel stars); A ← R(φ) A by Rodrigues' formula, so A stays a proper rotation. The
    error to the optimum shrinks per step by about max(|φ|, residual [rad]) (Gauss–Newton on a
    small-residual problem), so a few steps reach the SVD solution to rounding."""
    w = (ids >= 0).astype(jnp.float64)
    r = tdb.vectors[jnp.maximum(ids, 0)]

    def step(a):
        p = r @ a.T
        h = jnp.sum(w) * jnp.eye(3) - jnp.einsum("n,ni,nj->ij", w, p, p)
        g = jnp.einsum("n,ni->i", w, jnp.cross(p, b))
        phi = _solve3(h, g)
        return rotation_matrix(phi) @ a

    fitted = attitude
    for _ in range(steps):
        fitted = step(fitted)
    return jnp.where((jnp.sum(w) >= 2) & jnp.all(jnp.isfinite(fitted)), fitted, attitude)


def _solve3(h, g):
    """h⁻¹ g for a symmetric 3 × 3 h by its adjugate (no LAPACK call; NaN if singular)."""
    adj = jnp.stack([jnp.cross(h[1], h[2]), jnp.cross(h[2], h[0]), jnp.cross(h[0], h[1])])
    det = jnp.dot(h[0], adj[0])
    return adj @ g / det


def _track_scene(tdb: TrackingDatabase, config: TrackingConfig, withheld, v, m, mask, prior, error):
    """One scene → (ids (n_max,), status, attitude (3, 3), false-match probability, k)."""
    n_max = mask.shape[0]
    valid = mask & jnp.all(jnp.isfinite(v), axis=-1)
    if config.magnitude_tolerance is not None:
        valid &= jnp.isfinite(m)
    # the first ``max_stars`` valid entries, in list order (``compact_scene``'s compaction)
    use = compaction(valid)[0][: min(config.max_stars, n_max)]
    valid = valid[use]
    b = jnp.where(valid[:, None], v[use], 0.0)
    m = jnp.where(valid, m[use], 0.0)
    n = jnp.sum(valid)
    usable = jnp.all(jnp.isfinite(prior)) & jnp.isfinite(error) & (error >= 0)
    a0 = jnp.where(usable, prior, jnp.eye(3))
    tight = config.tight_window()
    wide = jnp.where(usable, error, 0.0) + tight
    att, ids = a0, jnp.full(use.shape[0], -1, jnp.int32)
    for window, steps in ((wide, 2), (jnp.sqrt(wide * tight), 2), (tight, 4)):
        ids = _associate(tdb, config, withheld, b, m, valid, att, window)
        att = _refined(tdb, b, ids, att, steps)
    k = jnp.sum(ids >= 0)
    boresight_cell = cell_of(a0[2], tdb.grid)
    prob = false_match_probability(k, n, tdb.cell_density[boresight_cell], wide, n_max=use.shape[0])
    prob = jnp.where(k > 0, prob, 1.0)
    enough = k >= config.min_matches
    cos_jump = (jnp.trace(att @ a0.T) - 1) / 2  # Eq. 4.7: cos of the rotation prior → answer
    within = cos_jump >= jnp.cos(wide)
    accepted = usable & enough & (prob <= config.max_false_match) & within
    status = jnp.where(
        accepted,
        Status.IDENTIFIED,
        jnp.where(
            n < config.min_matches,
            Status.TOO_FEW_STARS,
            jnp.where(usable & enough, Status.REJECTED, Status.NO_MATCH),
        ),
    )
    all_ids = jnp.full(n_max, -1, jnp.int32).at[use].set(jnp.where(accepted, ids, -1))
    return (
        all_ids,
        status.astype(jnp.int32),
        jnp.where(accepted, att, jnp.nan),
        jnp.where(usable, prob, 1.0),
        k.astype(jnp.int32),
    )


@jax.jit
def _track_batch(tdb: TrackingDatabase, config: TrackingConfig, v, m, mask, prior, error):
    withheld = None
    if config.withhold_confusable:  # once per call, not per scene
        radius = 2 * config.tight_window()
        withheld = confusable_stars(
            tdb.close_separations,
            tdb.close_magnitudes,
            tdb.magnitudes,
            radius,
            config.magnitude_tolerance,
            xp=jnp,
        )
    ids, status, att, prob, k = lax.map(
        lambda x: _track_scene(tdb, config, withheld, *x),
        (v, m, mask, prior, error),
        batch_size=256,
    )
    return Track(ids, status, att, prob, k, jnp.zeros(status.shape, bool))


def _checked_priors(prior_attitudes, prior_error_deg, b: int, max_window: float, tight: float):
    prior = np.asarray(prior_attitudes, np.float64)
    if prior.shape == (3, 3):
        prior = np.repeat(prior[None], b, axis=0)
    if prior.shape != (b, 3, 3):
        raise ValueError(f"prior_attitudes must be (3, 3) or ({b}, 3, 3), got {prior.shape}")
    err = np.asarray(prior_error_deg, np.float64)  # np.full: broadcast_to costs 5 µs a call
    err = np.full(b, float(err)) if err.ndim == 0 else np.broadcast_to(err, (b,))
    given = prior[np.isfinite(prior).all(axis=(1, 2))]  # matmul, not einsum: 2x faster
    if len(given) and (
        np.abs(given @ given.transpose(0, 2, 1) - np.eye(3)).max() > 1e-6
        or np.linalg.det(given).min() < 0
    ):
        raise ValueError("prior_attitudes must be rotation matrices (orthonormal, det +1)")
    known = err[np.isfinite(err)]
    if (known < 0).any():
        raise ValueError("prior_error_deg must be >= 0")
    widest = (math.radians(known.max()) if len(known) else 0.0) + tight
    if widest > max_window:
        raise ValueError(
            f"prior error + k σ = {math.degrees(widest):.3g}° exceeds the table's max_window "
            f"{math.degrees(max_window):.3g}° (prepare_tracking(max_window_deg=...))"
        )
    return np.ascontiguousarray(prior), np.radians(err)


def track(
    tracking_database: TrackingDatabase,
    scenes,
    prior_attitudes,
    prior_error_deg,
    config: TrackingConfig = TrackingConfig(),
    *,
    fallback: tuple[PairDatabase | DeviceDatabase, PyramidConfig] | None = None,
) -> Track:
    """Identify B scenes from prior attitudes (module docstring); batched, jit-compiled.

    Args:
        tracking_database: ``prepare_tracking(database)``.
        scenes: ``observe.Scenes`` or anything with vectors ``(B, n, 3)`` (tracker frame),
            magnitudes ``(B, n)`` and mask ``(B, n)``.
        prior_attitudes: ``(B, 3, 3)`` or one ``(3, 3)`` for all; rows = tracker axes in the
            catalogue frame. NaN rows: no prior (the scene is ``NO_MATCH``, or goes to the
            fallback).
        prior_error_deg: bound on each prior's rotation error [deg], scalar or ``(B,)``.
        config: ``TrackingConfig``.
        fallback: (database, pyramid config) of the lost-in-space identifier run on the scenes
            not identified from their prior; None: no fallback.

    Raises:
        ValueError: shapes that disagree, priors that are not rotations, a negative prior
            error, a window wider than the table's ``max_window``, or, with
            ``withhold_confusable``, a confusion radius 2 k σ beyond the neighbour table's
            ``pairs.CLOSE_RADIUS_DEG``.
    """
    # numpy or float64 jax arrays go to the compiled kernel as they are (``jnp.asarray`` in
    # Python costs more than a one-scene call's whole computation)
    v, m, mask = (
        typed_array(scenes.vectors, np.float64),
        typed_array(scenes.magnitudes, np.float64),
        typed_array(scenes.mask, np.bool_),
    )
    if v.ndim != 3 or v.shape != mask.shape + (3,) or m.shape != mask.shape:
        raise ValueError(f"vectors {v.shape}, magnitudes {m.shape} and mask {mask.shape} disagree")
    b = mask.shape[0]
    tight = float(config.tight_window())
    if config.withhold_confusable and 2 * tight > math.radians(CLOSE_RADIUS_DEG):
        raise ValueError(
            f"withhold_confusable needs 2 k σ <= {CLOSE_RADIUS_DEG}° (the neighbour table's "
            f"reach), got {math.degrees(2 * tight):.3g}°"
        )
    prior, err = _checked_priors(
        prior_attitudes, prior_error_deg, b, tracking_database.max_window, tight
    )
    out = _track_blocks(tracking_database, config, v, m, mask, prior, err)
    return out if fallback is None else reacquire(out, scenes, *fallback)


_BLOCK = 512  # scenes per compiled call above it; below, batches pad to a power of two


def _track_blocks(tdb: TrackingDatabase, config: TrackingConfig, v, m, mask, prior, err) -> Track:
    """``_track_batch`` on B scenes padded with empty ones (no star: ``NO_MATCH``) to the next
    power of two up to ``_BLOCK``, or run in blocks of ``_BLOCK``; cut back to B. So batches of
    any size share a few compiled programs (a compile ≈ 5 s on CPU); a one-scene call is
    unchanged (no padding)."""
    b = mask.shape[0]
    size = 1 << max(b - 1, 0).bit_length() if b <= _BLOCK else -(-b // _BLOCK) * _BLOCK
    if size == b or b == 0:
        return _track_batch(tdb, config, v, m, mask, prior, err)
    v, m, mask, err = (padded_rows(x, size) for x in (v, m, mask, err))
    prior = np.concatenate([prior, np.broadcast_to(np.eye(3), (size - b, 3, 3))])
    step = min(size, _BLOCK)
    parts = [
        _track_batch(tdb, config, *(x[i : i + step] for x in (v, m, mask, prior, err)))
        for i in range(0, size, step)
    ]
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[:b], *parts)


def reacquire(
    result: Track, scenes, database: PairDatabase | DeviceDatabase, pyramid: PyramidConfig
) -> Track:
    """``result`` with the scenes it did not identify run through the lost-in-space identifier
    (``identify(database, ·, pyramid)``); those get ``lost_in_space`` True, its ids, status,
    attitude and false-match probability, and ``n_matched`` = stars it identified."""
    lost = np.flatnonzero(np.asarray(result.status) != Status.IDENTIFIED)
    if lost.size == 0:
        return result
    # rows picked and merged in numpy: jax would compile a gather and a scatter for every
    # count of lost scenes; identify pads the batch itself (few compiled sizes)
    colours = getattr(scenes, "colours", None)
    sub = _SubScenes(
        np.asarray(scenes.vectors, np.float64)[lost],
        np.asarray(scenes.magnitudes, np.float64)[lost],
        np.asarray(scenes.mask, bool)[lost],
        None if colours is None else np.asarray(colours, np.float64)[lost],
    )
    lis = as_numpy(identify(database, sub, pyramid))
    merged = {f.name: np.array(getattr(result, f.name)) for f in dataclasses.fields(result)}
    merged["ids"][lost] = lis["ids"]
    merged["status"][lost] = lis["status"]
    merged["attitudes"][lost] = lis["attitudes"]
    merged["false_match"][lost] = lis["false_match"]
    merged["n_matched"][lost] = np.sum(lis["ids"] >= 0, axis=1)
    merged["lost_in_space"][lost] = True
    return Track(**{name: jnp.asarray(value) for name, value in merged.items()})


class _SubScenes(NamedTuple):
    vectors: np.ndarray
    magnitudes: np.ndarray
    mask: np.ndarray
    colours: np.ndarray | None


__all__ = ["Track", "TrackingConfig", "TrackingDatabase", "prepare_tracking", "reacquire", "track"]
