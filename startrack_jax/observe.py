"""Batched, jit-compiled simulation of observed star lists (gen_sia_input5–8, thesis §4.4, §5.4.2).

Pipeline per scene: attitude (uniform on SO(3), or given) → catalogue stars inside the square FOV
(pinhole camera, boresight = tracker z axis) → detection with probability p(magx),
magx = m_cat − m_offset (Fig. 4.9) → per-axis centroid noise σ_c(magx) pixels, scaled by the
angular pitch of the central pixel (gen_sia_input6) → observed magnitude m_cat + bias(magx) +
σ_m(magx) noise (Figs 4.7–4.8) and colour indices with the same σ_m (gen_sia_input7/8) → optional
false stars (§4.4.2) → ordered by raster position or by magnitude, optionally the N brightest →
padded to ``n_max`` with a validity mask.

The thesis' curves (Figs 4.6–4.9) came from a pixel-level simulation of a STAR-1000 camera and are
only drawn, not tabulated. ``analytic_curves`` is a documented stand-in pinned to the anchors the
thesis states (99 %, 50 %, 1 % detection at m_V = 3.37, 4.466, 5.20 for m_offset = −0.42, §5.4.2)
with the 0.05 px and 0.25 mag floors added in quadrature (§4.4); curves are data
(``ObservationCurves``), so image-derived ones (the sensor issue) drop in.

Randomness: scene i of a run with key k uses ``fold_in(k, i)`` only, so its random draws
depend on (seed, index) and never on batch size or chunking (floating results agree to the last
bit or two: a call runs in blocks, ``SIMULATE_BLOCK``, and XLA may vectorise blocks of different
sizes differently). Within a scene the detection uniforms are exactly ``jax.random.uniform``'s;
the normal variates come from the same threefry bits through an inverse normal CDF of our own
(see "random numbers" below).

Speed (CPU): the kernel avoids what XLA's CPU backend does slowly — cumsum/nonzero (bit masks and
popcounts instead), jax's rolled threefry loop, float64 erf_inv and small sorts — and runs the
scenes in cache-sized sub-batches, two independent ones per step so that both cores work.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Float
from scipy.spatial import cKDTree

from . import xla_cpu as xc
from .attitude import random_rotations
from .catalog import StarTable
from .errors import UsageError
from .observation_curves import ObservationCurves as ObservationCurves
from .observation_curves import analytic_curves as analytic_curves
from .observation_curves import default_curves
from .observation_curves import plain_curves as plain_curves
from .scenes import Scenes as Scenes
from .scenes import Truth as Truth
from .scenes import to_pixels as to_pixels
from .sky_cells import cell_of, cube_cells

ARCSEC = math.pi / (180 * 3600)


@dataclass(frozen=True)
class FalseStars:
    """False stars (spikes, §4.4.2): Poisson(``rate``) per scene, at most ``max_count``, uniform in
    the FOV, magnitudes uniform in ``magnitude_range``, colours uniform in ``colour_range``."""

    rate: float = 0.0
    max_count: int = 8
    magnitude_range: tuple[float, float] = (2.0, 5.5)
    colour_range: tuple[float, float] = (-0.2, 1.8)


@dataclass(frozen=True)
class ObservationConfig:
    """Configuration of the simulator. ``fov_deg``, ``m_offset`` and the curves (hence the
    centroid-noise scale, ``ObservationCurves.with_centroid_scale``) are traced: a sweep over
    them with one ``SkyIndex`` compiles once (build the index at the sweep's widest FOV and
    most sensitive m_offset: its candidate lists and ``p_min`` cut depend on them; ``simulate``
    refuses a config that would see stars the index lacks). The other fields change compiled
    shapes or branches and are static.

    Attributes:
        fov_deg: full width of the square FOV [deg] (thesis: 25.457).
        resolution: imager width = height [pixels] (1024; the ch. 5 runs use 128).
        m_offset: sensitivity shift (§4.4; −0.42 in ch. 5).
        n_max: padded scene length; a scene with more detections is cut and flagged.
        in_fov_max: capacity for catalogue stars inside the FOV before detection (a scene with
            more is cut and flagged; Hipparcos-2 gives ≤ ~220 stars with p ≥ 1e-7 in 25°).
        order: "position" (raster scan: rows, then columns) or "magnitude" (brightest first).
        n_brightest: keep only the N brightest detections (None: all, up to n_max).
        false_stars: false-star model.
        curves: observation curves (None: ``analytic_curves()``).
    """

    fov_deg: float = 25.457
    resolution: int = 1024
    m_offset: float = -0.42
    n_max: int = 64
    in_fov_max: int = 256
    order: str = "position"
    n_brightest: int | None = None
    false_stars: FalseStars = field(default_factory=FalseStars)
    curves: ObservationCurves | None = field(default=None, hash=False, compare=False)

    def __post_init__(self) -> None:
        if not 0 < self.fov_deg < 120:
            raise ValueError(f"fov_deg must be in (0, 120), got {self.fov_deg}")
        if self.resolution < 1 or self.n_max < 1:
            raise ValueError("resolution and n_max must be positive")
        if self.order not in ("position", "magnitude"):
            raise ValueError(f"order must be 'position' or 'magnitude', not {self.order!r}")
        if self.n_brightest is not None and not 0 < self.n_brightest <= self.n_max:
            raise ValueError("n_brightest must be in 1..n_max")

    @property
    def tan_half_fov(self) -> float:
        return math.tan(math.radians(self.fov_deg) / 2)

    @property
    def pixel_pitch(self) -> float:
        """Focal-plane pitch in units of the focal length: the central pixel's angle [rad]."""
        return 2 * self.tan_half_fov / self.resolution


class SkyIndex(eqx.Module):
    """The observation catalogue with, for every cell of a cube-map, the padded list of stars
    that can fall in a FOV whose boresight lies in that cell."""

    vectors: Float[Array, "N 3"]  # last row: a dummy star (never visible)
    magnitudes: Float[Array, " N"]
    colours: Float[Array, "N k"]
    ids: Array  # catalogue index (row in the input table)
    candidates: Array  # (n_cells, M) rows into the arrays above; N-1 = padding
    grid: int = eqx.field(static=True)
    fov_deg: float = eqx.field(static=True)  # the widest FOV the candidate lists cover
    p_min: float = eqx.field(static=True)  # the detection-probability cut of the build
    brightest_dropped: float = eqx.field(static=True)  # magnitude of the brightest star cut


class ObservationValues(eqx.Module):
    """An ``ObservationConfig``'s traced scalars (``ObservationValues.of``)."""

    m_offset: Float[Array, ""]
    tan_half_fov: Float[Array, ""]
    pixel_pitch: Float[Array, ""]  # [rad]: the central pixel's angle

    @classmethod
    def of(cls, config: ObservationConfig) -> ObservationValues:
        """The values, computed on the host as ``config``'s properties (bit-identical)."""
        return cls(
            *(
                jnp.asarray(x, jnp.float64)
                for x in (config.m_offset, config.tan_half_fov, config.pixel_pitch)
            )
        )


def build_sky_index(
    table: StarTable,
    config: ObservationConfig,
    magnitude: str = "V",
    colours: tuple[tuple[str, str], ...] = (("B", "V"), ("V", "I")),
    grid: int = 64,
    p_min: float = 1e-7,
) -> SkyIndex:
    """Index ``table`` for ``config``: stars with detection probability p < ``p_min`` everywhere
    are dropped (default 1e-7: fewer than 1e-5 detections per scene are lost); candidates per
    cell are the stars within the cell radius + the FOV's half-diagonal."""
    curves = config.curves or default_curves()
    mag = np.asarray(table.magnitude(magnitude), dtype=float)
    p = np.asarray(curves.at(jnp.asarray(mag - config.m_offset))[0])
    keep = np.flatnonzero(np.isfinite(mag) & (p >= p_min))
    dropped = mag[np.isfinite(mag) & (p < p_min)]
    vec = table.unit_vectors()[keep]
    cols = (
        np.stack([np.asarray(table.colour(*c), dtype=float)[keep] for c in colours], -1)
        if colours
        else np.zeros((len(keep), 0))
    )
    centres, radius = cube_cells(grid)
    half_diag = math.atan(math.sqrt(2) * config.tan_half_fov)
    tree = cKDTree(vec)
    lists = [
        tree.query_ball_point(c, 2 * math.sin(min(r + half_diag + 1e-6, math.pi) / 2))
        for c, r in zip(centres, radius, strict=True)
    ]
    width = 64 * max(1, -(-max(len(x) for x in lists) // 64))  # whole 64-bit mask words
    pad = len(keep)
    cand = np.full((len(lists), width), pad, dtype=np.int32)
    for i, x in enumerate(lists):
        cand[i, : len(x)] = np.sort(x)
    vectors = np.vstack([vec, [[0.0, 0.0, 0.0]]])  # dummy: z = 0 is never inside
    return SkyIndex(
        jnp.asarray(vectors),
        jnp.asarray(np.append(mag[keep], np.inf)),
        jnp.asarray(np.vstack([np.nan_to_num(cols), np.zeros((1, cols.shape[1]))])),
        jnp.asarray(np.append(keep, -1)),
        jnp.asarray(cand),
        grid,
        float(config.fov_deg),
        float(p_min),
        float(dropped.min()) if dropped.size else math.inf,
    )


# --- one scene ----------------------------------------------------------------------------------


def _star_tables(index: SkyIndex, curves: ObservationCurves, m_offset: Array):
    """Per-star rows gathered by the kernel: (x, y, z, p_detect) and (m, σ_c, σ_m, bias, x, y, z,
    colours…); the curves are evaluated once per batch instead of once per scene, at the
    traced ``m_offset`` (§4.4)."""
    p, s_c, s_m, bias = curves.at(index.magnitudes - m_offset)
    return (
        jnp.concatenate([index.vectors, p[:, None]], 1),
        jnp.concatenate(
            [jnp.stack([index.magnitudes, s_c, s_m, bias], 1), index.vectors, index.colours], 1
        ),
    )


def _one_scene(key, attitude, cell, index: SkyIndex, tables, config, values: ObservationValues):
    """One scene up to its ordering: the rows (detections in candidate order, then false stars)
    and their sort keys. ``key``: the scene's raw threefry key; ``cell``: the cube-map cell of
    the boresight; ``tables``: ``_star_tables``; ``config`` the static fields, ``values`` the
    traced ones."""
    geometry, photometry = tables
    k_det, k_c, _, _, k_f = xc.split(key, 5)
    t = values.tan_half_fov
    pitch = values.pixel_pitch
    pad = index.vectors.shape[0] - 1
    cand = index.candidates[cell]
    g = geometry[cand]  # (M, 4): x, y, z, p
    x, y, z = (g[:, 0] * a[0] + g[:, 1] * a[1] + g[:, 2] * a[2] for a in attitude)
    inside = (z > 0) & (jnp.abs(x) <= t * z) & (jnp.abs(y) <= t * z)
    # the first in_fov_max stars inside (candidate order) draw detection with uniforms
    # 0 … in_fov_max − 1 in that order; the first n_max detected take the rows of the scene
    rank, n_inside = xc.rank(inside)
    u_det = xc.uniform_at(k_det, rank.astype(jnp.uint32))  # = uniform(k_det, (in_fov_max,))[rank]
    detected = inside & (rank < config.in_fov_max) & (u_det < g[:, 3])
    pick, n_real = xc.first_true(detected, config.n_max)
    real = lax.iota(jnp.int32, config.n_max) < n_real
    star = jnp.where(real, cand[pick], pad)
    ph = photometry[star]
    m_cat, s_c, s_m, bias, col = ph[:, 0], ph[:, 1], ph[:, 2], ph[:, 3], ph[:, 7:]
    # tracker frame again (as above) rather than gathering x, y, z back: they then stay
    # inside one fusion with the FOV test
    x, y, z = (ph[:, 4] * a[0] + ph[:, 5] * a[1] + ph[:, 6] * a[2] for a in attitude)
    u, v = jnp.where(real, x / z, 0.0), jnp.where(real, y / z, 0.0)
    # one normal draw for all (it stays one vectorised fusion): rows u, v, m, colours…
    noise = xc.normal(k_c, (3 + col.shape[1], config.n_max))
    u = u + noise[0] * s_c * pitch
    v = v + noise[1] * s_c * pitch
    m_obs = m_cat + bias + s_m * noise[2]
    col = col + s_m[:, None] * noise[3:].T
    ids = index.ids[star]
    detected = real
    fs = config.false_stars
    if fs.rate > 0:
        kf = jax.random.split(k_f, 4)
        count = jnp.minimum(jax.random.poisson(kf[0], fs.rate), fs.max_count)
        active = jnp.arange(fs.max_count) < count
        fu = jax.random.uniform(kf[1], (2, fs.max_count), minval=-t, maxval=t)
        fm = jax.random.uniform(
            kf[2], (fs.max_count,), minval=fs.magnitude_range[0], maxval=fs.magnitude_range[1]
        )
        fc = jax.random.uniform(
            kf[3],
            (fs.max_count, col.shape[1]),
            minval=fs.colour_range[0],
            maxval=fs.colour_range[1],
        )
        u, v = jnp.concatenate([u, fu[0]]), jnp.concatenate([v, fu[1]])
        m_obs, col = jnp.concatenate([m_obs, fm]), jnp.concatenate([col, fc])
        detected = jnp.concatenate([detected, active])
        ids = jnp.concatenate([ids, jnp.full(fs.max_count, -1)])
    n_detected = n_real + jnp.sum(detected) - jnp.sum(real)  # catalogue + false detections
    if config.n_brightest is not None:
        rank = jnp.argsort(jnp.where(detected, m_obs, jnp.inf))
        keep = jnp.zeros_like(detected).at[rank[: config.n_brightest]].set(True) & detected
    else:
        keep = detected
    if config.order == "position":
        # raster key, an exact integer, with the row index in the low bits: sorting these
        # integers is a stable argsort of the raster keys (keys beyond ±2^53, i.e. centroids
        # ~1e12 pixels off the sensor, would tie)
        row = jnp.floor((v + t) / pitch)
        col_px = jnp.floor((u + t) / pitch)
        shift = xc.index_bits(keep.shape[0])
        bound = float(2 ** min(53, 61 - shift))
        sort_key = jnp.clip(
            jnp.nan_to_num(row * (config.resolution + 1) + col_px, nan=bound), -bound, bound
        )
        sort_key = jnp.where(keep, sort_key.astype(jnp.int64) << shift, 2**62) + lax.iota(
            jnp.int64, keep.shape[0]
        )
    else:
        sort_key = jnp.where(keep, m_obs, jnp.inf)
    truncated = (
        (n_real > config.n_max) | (jnp.sum(keep) > config.n_max) | (n_inside > config.in_fov_max)
    )
    return (u, v, m_obs, col, ids, keep, n_detected, truncated), sort_key


def _scenes(kd, attitudes, cells, index: SkyIndex, tables, config, values):
    """A batch of scenes: ``_one_scene`` for each, then ordered, padded and masked."""
    rows, sort_key = jax.vmap(lambda k, a, c: _one_scene(k, a, c, index, tables, config, values))(
        kd, attitudes, cells
    )
    u, v, m_obs, col, ids, keep, n_detected, truncated = rows
    if config.order == "position":
        low = (1 << xc.index_bits(keep.shape[1])) - 1
        order = (xc.sort_rows(sort_key)[:, : config.n_max] & low).astype(jnp.int32)
    else:
        order = jnp.argsort(sort_key, axis=1)[:, : config.n_max]

    def output(u, v, m_obs, col, ids, keep, order):
        mask = keep[order]
        inv = 1.0 / jnp.sqrt(u * u + v * v + 1.0)  # in row order (a gather must not fuse it)
        vec = jnp.stack([u * inv, v * inv, inv], -1)
        vec = jnp.where(mask[:, None], vec[order], 0.0)
        return (
            vec,
            jnp.where(mask, m_obs[order], 0.0),
            jnp.where(mask[:, None], col[order], 0.0),
            mask,
            jnp.where(mask, ids[order], -1),
        )

    return jax.vmap(output)(u, v, m_obs, col, ids, keep, order) + (n_detected, truncated)


@eqx.filter_jit
def _simulate_batch(index, curves, config, values, key, start, n, attitudes):
    keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(start + jnp.arange(n))
    if attitudes is None:
        attitudes = jax.vmap(lambda k: random_rotations(jax.random.fold_in(k, 7), 1)[0])(keys)
    tables = _star_tables(index, curves, values.m_offset)
    cells = jax.vmap(lambda a: cell_of(a[2], index.grid))(attitudes)
    out = xc.map_batches(
        lambda k, a, c: _scenes(k, a, c, index, tables, config, values),
        (xc.threefry_key_data(keys), attitudes, cells),
        n,
    )
    vec, mag, col, mask, ids, n_det, trunc = out
    return Scenes(vec, mag, col, mask), Truth(ids, attitudes, n_det, trunc)


# n scenes run as they are (n ≤ 128: the Monte Carlo's blocks of 100 unpadded), as one block of
# the next power of two (n ≤ 2048) or as blocks of 2048 (two lax.map steps of two 512-scene
# chains), padding computed and cut: calls of most sizes share a program (a compile ≈ 3 s on
# CPU, a scene ≈ 25 µs)
SIMULATE_BLOCK = 2048

# Scenes one ``simulate`` call may build (all held at once, ~3.7 kB each: ~3.7 GB at this size).
MAX_SCENES_PER_CALL = 1_000_000


def simulate(
    index: SkyIndex,
    config: ObservationConfig,
    key: jax.Array,
    n_scenes: int | np.integer,
    attitudes: Float[ArrayLike, "B 3 3"] | None = None,
    start: int | np.integer = 0,
) -> tuple[Scenes, Truth]:
    """Simulate ``n_scenes`` scenes (indices start … start + n − 1 of the run ``key``).

    Args:
        index: ``build_sky_index(catalogue, config)``.
        config: the configuration (its FOV and m_offset within the index's).
        key: the run's PRNG key.
        n_scenes: batch size, an integer in [0, ``MAX_SCENES_PER_CALL``] (all scenes of a call
            are held at once, ~3.7 kB each: for more, run ``montecarlo.run_monte_carlo``, which
            streams aligned blocks and checkpoints them).
        attitudes: optional true attitudes ``(n_scenes, 3, 3)``; default uniform on SO(3).
        start: index of the first scene (chunked runs give identical scenes), an integer ≥ 0.

    Returns:
        ``(scenes, truth)``.

    Raises:
        UsageError (a ``ValueError``): ``n_scenes`` or ``start`` not an integer in range,
            ``attitudes`` not of shape ``(n_scenes, 3, 3)``, or an index that lacks stars this
            config would see: a FOV wider than the index's, or a star the index cut (p <
            ``p_min`` at its build) detected with p ≥ ``p_min`` under this config's curves
            and m_offset (the brightest cut star is checked: the curves fall with magnitude).
    """
    for name, value in (("n_scenes", n_scenes), ("start", start)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise UsageError(f"{name} must be an integer >= 0, got {value!r}")
    if n_scenes > MAX_SCENES_PER_CALL:
        raise UsageError(
            f"n_scenes = {n_scenes} exceeds {MAX_SCENES_PER_CALL} scenes per "
            "simulate call (all are held in memory at once): use "
            "montecarlo.run_monte_carlo, which streams them in chunks"
        )
    if attitudes is not None and np.shape(attitudes) != (n_scenes, 3, 3):
        raise UsageError(f"attitudes must have shape ({n_scenes}, 3, 3), got {np.shape(attitudes)}")
    curves = config.curves or default_curves()
    _check_index_covers(index, config, curves)
    n_scenes, start = int(n_scenes), int(start)
    # FOV, m_offset and the curves are traced (a sweep over them compiles once): the static
    # part is the rest, replace() keeping every other field
    static_cfg = dataclasses.replace(config, m_offset=0.0, fov_deg=1.0, curves=None)
    size = 1 << (n_scenes - 1).bit_length() if n_scenes > 128 else max(n_scenes, 1)
    size = min(size, SIMULATE_BLOCK)
    if attitudes is not None:  # padded with identities to whole blocks
        eye = np.broadcast_to(np.eye(3), (-n_scenes % size, 3, 3))
        attitudes = jnp.asarray(np.concatenate([np.asarray(attitudes, np.float64), eye]))
    run = functools.partial(
        _simulate_batch, index, curves, static_cfg, ObservationValues.of(config)
    )
    parts = [
        run(
            key,
            jnp.asarray(start + i),
            size,
            None if attitudes is None else attitudes[i : i + size],
        )
        for i in range(0, max(n_scenes, 1), size)
    ]
    return _first_rows(parts, n_scenes)


@functools.partial(jax.jit, static_argnums=1)
def _first_rows(parts: list, n: int):
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[:n], *parts)  # blocks joined, cut to n


@eqx.filter_jit  # one call (≈ 0.1 ms) where the eager curves took 4 ms per simulate call
def _detection(curves: ObservationCurves, magx: Array) -> Array:
    return curves.at(magx)[0]


def _check_index_covers(index: SkyIndex, config: ObservationConfig, curves) -> None:
    """``UsageError`` if ``index`` lacks stars that ``config`` would see (``simulate``)."""
    if config.fov_deg > index.fov_deg:
        raise UsageError(
            f"the sky index covers fov_deg <= {index.fov_deg}, the config has {config.fov_deg}: "
            "build it at the widest FOV it is to serve"
        )
    if math.isfinite(index.brightest_dropped):
        magx = jnp.asarray(float(index.brightest_dropped - config.m_offset), jnp.float64)
        p = float(_detection(curves, magx))  # one dtype whatever the caller's: no recompiles
        if p >= index.p_min:
            raise UsageError(
                f"the sky index cut stars this config detects (V = {index.brightest_dropped:.2f}: "
                f"p = {p:.1e} >= p_min = {index.p_min:g} at m_offset = {config.m_offset}): "
                "build it with the config's curves at the most sensitive m_offset it is to serve"
            )
