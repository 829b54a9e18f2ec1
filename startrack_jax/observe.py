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
bit or two: XLA may vectorise batches of different sizes differently). Within a scene the
detection uniforms are exactly ``jax.random.uniform``'s; the normal variates come from the same
threefry bits through an inverse normal CDF of our own (see "random numbers" below).

Speed (CPU): the kernel avoids what XLA's CPU backend does slowly — cumsum/nonzero (bit masks and
popcounts instead), jax's rolled threefry loop, float64 erf_inv and small sorts — and runs the
scenes in cache-sized sub-batches, two independent ones per step so that both cores work.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.scipy.stats import norm
from jaxtyping import Array, Float
from scipy.spatial import cKDTree

from .catalog import StarTable
from .errors import UsageError
from .geometry import random_rotations

ARCSEC = math.pi / (180 * 3600)


class ObservationCurves(eqx.Module):
    """Observation-model curves versus magx = m_cat − m_offset, on a uniform grid, linearly
    interpolated (index arithmetic, no search: this sits in the per-star hot loop).

    Attributes:
        magx0, step: the grid is magx0 + step·k [mag], k = 0 … K−1; outside, end values hold.
        detection: detection probability (Fig. 4.9), shape ``(K,)``.
        centroid_sigma_px: per-axis centroid σ [pixels] (Fig. 4.6), floors included.
        magnitude_sigma: σ of the observed magnitude [mag] (Fig. 4.7), floors included.
        magnitude_bias: observed − catalogued magnitude [mag] (Fig. 4.8).
    """

    magx0: float = eqx.field(static=True)
    step: float = eqx.field(static=True)
    detection: Float[Array, " K"]
    centroid_sigma_px: Float[Array, " K"]
    magnitude_sigma: Float[Array, " K"]
    magnitude_bias: Float[Array, " K"]

    @property
    def magx(self) -> np.ndarray:
        """The grid [mag]."""
        return self.magx0 + self.step * np.arange(self.detection.shape[0])

    def at(self, magx: Array) -> tuple[Array, Array, Array, Array]:
        """(p_detect, σ_c [px], σ_m [mag], bias [mag]) at ``magx``."""
        k = self.detection.shape[0]
        pos = jnp.clip((magx - self.magx0) / self.step, 0.0, k - 1.0)
        i = jnp.clip(jnp.floor(pos).astype(jnp.int32), 0, k - 2)
        w = pos - i
        f = lambda y: (1 - w) * y[i] + w * y[i + 1]  # noqa: E731
        return f(self.detection), f(self.centroid_sigma_px), f(self.magnitude_sigma), \
            f(self.magnitude_bias)

    @classmethod
    def from_table(cls, magx, detection, centroid_sigma_px, magnitude_sigma,
                   magnitude_bias=None, step: float = 0.01) -> ObservationCurves:
        """Curves from tabulated data (any increasing grid), resampled linearly onto a uniform
        grid of ``step`` mag — e.g. curves derived from rendered images."""
        magx = np.asarray(magx, dtype=float)
        if magx.ndim != 1 or magx.size < 2 or np.any(np.diff(magx) <= 0):
            raise ValueError("magx must be a strictly increasing 1-D grid")
        cols = [np.asarray(c, dtype=float) for c in (detection, centroid_sigma_px,
                                                     magnitude_sigma)]
        cols.append(np.zeros_like(magx) if magnitude_bias is None
                    else np.asarray(magnitude_bias, dtype=float))
        if any(c.shape != magx.shape or not np.all(np.isfinite(c)) for c in cols):
            raise ValueError("curves must be finite and match magx")
        if np.any(cols[0] < 0) or np.any(cols[0] > 1) or np.any(cols[1] < 0) or \
                np.any(cols[2] < 0):
            raise ValueError("detection must be in [0, 1] and sigmas non-negative")
        grid = np.arange(magx[0], magx[-1] + step / 2, step)
        return cls(float(grid[0]), float(step),
                   *(jnp.asarray(np.interp(grid, magx, c)) for c in cols))


def analytic_curves(
    m50: float = 4.886, width_bright: float = 0.4712, width_faint: float = 0.3156,
    snr50: float = 5.0, psf_sigma_px: float = 0.4065, centroid_floor_px: float = 0.05,
    magnitude_floor: float = 0.25,
) -> ObservationCurves:
    """The default model, pinned to the thesis' anchors.

    Detection: a split-normal CDF in magx, 50 % at ``m50``; its two widths make 99 % and 1 % fall
    1.096 mag brighter and 0.734 mag fainter — exactly the §5.4.2 anchors (m_V 3.37, 4.466, 5.20
    at m_offset = −0.42). Noise: photon-limited SNR = snr50 · 10^(−0.2 (magx − m50)) (SNR 5 at
    the detection threshold, an assumption), centroid σ = psf_sigma/SNR ⊕ 0.05 px, magnitude
    σ = 1.0857/SNR ⊕ 0.25 mag (§4.4). Bias: zero (saturation and faint-end selection bias of
    Fig. 4.8 are not modelled until image-derived curves exist).
    """
    magx = np.arange(-2.0, 9.0 + 5e-4, 1e-3)
    z = (magx - m50) / np.where(magx < m50, width_bright, width_faint)
    detection = np.asarray(norm.sf(z))
    snr = snr50 * 10.0 ** (-0.2 * (magx - m50))
    centroid = np.hypot(psf_sigma_px / snr, centroid_floor_px)
    magnitude = np.hypot(2.5 / math.log(10) / snr, magnitude_floor)
    return ObservationCurves.from_table(magx, detection, centroid, magnitude, step=1e-3)


@functools.cache
def _default_curves() -> ObservationCurves:
    return analytic_curves()  # ~10 ms to build: once, not per call


def plain_curves(sigma_px: float, magnitude_limit: float, magnitude_sigma: float = 0.0,
                 m_offset: float = 0.0, step: float = 1e-4) -> ObservationCurves:
    """The usual benchmark setting: fixed Gaussian σ [px] per axis, every star brighter than
    ``magnitude_limit`` detected (give the same ``m_offset`` as the config), none fainter than
    ``magnitude_limit + step``."""
    edge = magnitude_limit - m_offset
    k = 64
    det = np.zeros(2 * k)
    det[:k] = 1.0
    return ObservationCurves(float(edge - (k - 1) * step), float(step), jnp.asarray(det),
                             jnp.full(2 * k, float(sigma_px)),
                             jnp.full(2 * k, float(magnitude_sigma)), jnp.zeros(2 * k))


def named_curves(name: str) -> ObservationCurves:
    """Curves by source, for configs: ``"analytic"`` (``analytic_curves()``, the default) or
    ``"image"`` (measured on rendered STAR-1000 frames, computed once per process:
    ``startrack_jax.sensor.curves.default_image_curves()``)."""
    if name == "analytic":
        return _default_curves()
    if name == "image":
        from .sensor.curves import default_image_curves

        return default_image_curves()
    raise ValueError(f"unknown curve source {name!r}; known: 'analytic', 'image'")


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
    """Static configuration of the simulator (changes compiled shapes or branches).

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


class Scenes(eqx.Module):
    """Observed scenes, padded: what an identifier sees.

    Attributes:
        vectors: tracker-frame unit vectors, shape ``(B, n_max, 3)``.
        magnitudes: observed magnitudes, ``(B, n_max)``.
        colours: observed colour indices, ``(B, n_max, k)`` (k may be 0).
        mask: True for real entries, ``(B, n_max)``.
    """

    vectors: Float[Array, "B n 3"]
    magnitudes: Float[Array, "B n"]
    colours: Float[Array, "B n k"]
    mask: Array

    @classmethod
    def from_arrays(cls, vectors, magnitudes, mask, colours=None) -> Scenes:
        """Scenes from user arrays (e.g. real centroids converted to unit vectors).

        Where ``mask`` is True, vectors must be finite unit vectors (|‖v‖ − 1| ≤ 1e-9) and
        magnitudes and colours NaN (unknown) or finite, never ±inf. Masked entries are not
        checked: their values are never read (``starid.reference``).

        Raises:
            UsageError (a ``ValueError``): wrong shapes, a mask that is not boolean (0/1), or
                a bad value where mask is True; the message names the first (scene, entry).
        """
        v = np.asarray(vectors, dtype=float)
        m = np.asarray(magnitudes, dtype=float)
        raw = np.asarray(mask)
        if raw.dtype != bool and not (raw.dtype.kind in "iuf" and np.all((raw == 0) | (raw == 1))):
            raise UsageError("mask must be boolean (True for real entries)")
        mask = raw.astype(bool)
        if v.ndim != 3 or v.shape[-1] != 3 or m.shape != v.shape[:2] or mask.shape != m.shape:
            raise UsageError("need vectors (B, n, 3), magnitudes (B, n), mask (B, n), got "
                             f"{v.shape}, {m.shape}, {mask.shape}")
        c = np.zeros(m.shape + (0,)) if colours is None else np.asarray(colours, dtype=float)
        if c.ndim != 3 or c.shape[:2] != m.shape:
            raise UsageError(f"colours must be (B, n, k) with (B, n) = {m.shape}, got {c.shape}")
        with np.errstate(invalid="ignore", over="ignore"):
            norms = np.linalg.norm(v, axis=-1)
        checks = ((~np.all(np.isfinite(v), axis=-1), "vectors must be finite"),
                  (~(np.abs(norms - 1) <= 1e-9), "vectors must be unit vectors"),
                  (np.isinf(m), "magnitudes must be finite or NaN (unknown)"),
                  (np.any(np.isinf(c), axis=-1), "colours must be finite or NaN (unknown)"))
        for bad, what in checks:
            at = np.argwhere(mask & bad)
            if len(at):
                raise UsageError(f"{what} where mask is True: scene {at[0][0]}, entry "
                                 f"{at[0][1]} ({len(at)} such entries)")
        return cls(jnp.asarray(v), jnp.asarray(m), jnp.asarray(c), jnp.asarray(mask))


class Truth(eqx.Module):
    """What the simulator knows and the identifier must not see.

    Attributes:
        ids: catalogue index of each observed star, −1 for false stars and padding, ``(B, n_max)``.
        attitudes: true attitude matrices (rows: tracker axes in the catalogue frame), ``(B,3,3)``.
        n_detected: detections before truncation to n_max / n_brightest, ``(B,)``.
        truncated: True where stars were dropped by a capacity (``n_max`` or ``in_fov_max``),
            not by ``n_brightest``: such scenes must be counted apart, never scored silently.
    """

    ids: Array
    attitudes: Float[Array, "B 3 3"]
    n_detected: Array
    truncated: Array


class SkyIndex(eqx.Module):
    """The observation catalogue with, for every cell of a cube-map, the padded list of stars
    that can fall in a FOV whose boresight lies in that cell."""

    vectors: Float[Array, "N 3"]  # last row: a dummy star (never visible)
    magnitudes: Float[Array, " N"]
    colours: Float[Array, "N k"]
    ids: Array  # catalogue index (row in the input table)
    candidates: Array  # (n_cells, M) rows into the arrays above; N-1 = padding
    grid: int = eqx.field(static=True)


def build_sky_index(table: StarTable, config: ObservationConfig, magnitude: str = "V",
                    colours: tuple[tuple[str, str], ...] = (("B", "V"), ("V", "I")),
                    grid: int = 64, p_min: float = 1e-7) -> SkyIndex:
    """Index ``table`` for ``config``: stars with detection probability p < ``p_min`` everywhere
    are dropped (default 1e-7: fewer than 1e-5 detections per scene are lost); candidates per
    cell are the stars within the cell radius + the FOV's half-diagonal."""
    curves = config.curves or _default_curves()
    mag = np.asarray(table.magnitude(magnitude), dtype=float)
    p = np.asarray(curves.at(jnp.asarray(mag - config.m_offset))[0])
    keep = np.flatnonzero(np.isfinite(mag) & (p >= p_min))
    vec = table.unit_vectors()[keep]
    cols = np.stack([np.asarray(table.colour(*c), dtype=float)[keep] for c in colours], -1) \
        if colours else np.zeros((len(keep), 0))
    centres, radius = _cube_cells(grid)
    half_diag = math.atan(math.sqrt(2) * config.tan_half_fov)
    tree = cKDTree(vec)
    lists = [tree.query_ball_point(c, 2 * math.sin(min(r + half_diag + 1e-6, math.pi) / 2))
             for c, r in zip(centres, radius, strict=True)]
    width = 64 * max(1, -(-max(len(x) for x in lists) // 64))  # whole 64-bit mask words
    pad = len(keep)
    cand = np.full((len(lists), width), pad, dtype=np.int32)
    for i, x in enumerate(lists):
        cand[i, :len(x)] = np.sort(x)
    vectors = np.vstack([vec, [[0.0, 0.0, 0.0]]])  # dummy: z = 0 is never inside
    return SkyIndex(jnp.asarray(vectors), jnp.asarray(np.append(mag[keep], np.inf)),
                    jnp.asarray(np.vstack([np.nan_to_num(cols), np.zeros((1, cols.shape[1]))])),
                    jnp.asarray(np.append(keep, -1)), jnp.asarray(cand), grid)


def _cube_cells(grid: int) -> tuple[np.ndarray, np.ndarray]:
    """Centres (unit vectors) and angular radii of the 6·grid² cube-map cells."""
    edges = np.linspace(-1, 1, grid + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    centres, radii = [], []
    for face in range(6):
        for a in range(grid):
            for b in range(grid):
                c = _face_point(face, mid[a], mid[b])
                corners = [_face_point(face, edges[a + i], edges[b + j])
                           for i in (0, 1) for j in (0, 1)]
                centres.append(c)
                radii.append(max(np.arccos(np.clip(c @ k, -1, 1)) for k in corners))
    return np.array(centres), np.array(radii)


def _face_point(face: int, u: float, v: float) -> np.ndarray:
    axis, sign = face // 2, 1.0 if face % 2 == 0 else -1.0
    p = np.empty(3)
    p[axis] = sign
    others = [i for i in range(3) if i != axis]
    p[others[0]], p[others[1]] = u, v
    return p / np.linalg.norm(p)


def _cell_of(direction: Array, grid: int) -> Array:
    """Cube-map cell index of a unit vector (same layout as ``_cube_cells``)."""
    a = jnp.abs(direction)
    axis = jnp.argmax(a)
    sign_neg = direction[axis] < 0
    face = 2 * axis + sign_neg
    others = jnp.array([[1, 2], [0, 2], [0, 1]])[axis]
    u = direction[others[0]] / a[axis]
    v = direction[others[1]] / a[axis]
    iu = jnp.clip(jnp.floor((u + 1) / 2 * grid), 0, grid - 1).astype(jnp.int32)
    iv = jnp.clip(jnp.floor((v + 1) / 2 * grid), 0, grid - 1).astype(jnp.int32)
    return face * grid * grid + iu * grid + iv


# --- random numbers -------------------------------------------------------------------------
# Scene i of a run draws from fold_in(key, i) (jax), split into five subkeys exactly as
# jax.random.split does. Within a scene the bits are threefry2x32(subkey, counter) — the same
# hash and counter layout as jax.random.bits/uniform with jax_threefry_partitionable (the
# default), so the detection uniforms are jax.random.uniform's to the bit — but unrolled: jax's
# CPU lowering of threefry is a rolled loop that XLA cannot fuse, ~4x slower. Normal variates
# (one (3 + k, n_max) block per scene from one subkey: u, v, m, colours) come from the bits
# through Wichura's AS241 inverse normal CDF (relative error ~1e-15, vs ~5e-13 for erf_inv of
# 2t − 1) with a table-driven log: lax.erf_inv's float64 log1p is not vectorised on CPU and was
# the largest cost of a scene; with one division only, last, XLA keeps hash and transform in a
# single vectorised fusion (it recomputed the hash in every fusion that a division split off).

_U32, _U64 = jnp.uint32, jnp.uint64


def _threefry2x32(k0, k1, x0, x1):
    """Threefry-2x32 (20 rounds) of counters (x0, x1) under key (k0, k1), as jax's."""
    def rotl(x, r):
        return (x << _U32(r)) | (x >> _U32(32 - r))
    rotations = ((13, 15, 26, 6), (17, 29, 16, 24))
    ks = (k0, k1, k0 ^ k1 ^ _U32(0x1BD11BDA))
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for i in range(5):
        for r in rotations[i % 2]:
            x0 = x0 + x1
            x1 = rotl(x1, r) ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + _U32(i + 1)
    return x0, x1


def _split(key, n: int):
    """= jax.random.split(key, n) for a raw threefry key (uint32[2])."""
    c = lax.iota(_U32, n)
    a, b = _threefry2x32(key[0], key[1], jnp.zeros_like(c), c)
    return jnp.stack([a, b], -1)


def _bits_at(key, counter):
    """64 random bits for each (uint32) counter: jax.random.bits(key, (n,), uint64)[counter]."""
    hi, lo = _threefry2x32(key[0], key[1], jnp.zeros_like(counter), counter)
    return (hi.astype(_U64) << _U64(32)) | lo.astype(_U64)


def _bits(key, shape: tuple[int, ...]):
    """= jax.random.bits(key, shape, uint64)."""
    return _bits_at(key, lax.iota(_U32, math.prod(shape))).reshape(shape)


def _uniform_at(key, counter):
    """= jax.random.uniform(key, (n,))[counter] (float64, [0, 1))."""
    one = np.array(1.0).view(np.uint64)
    f = (_bits_at(key, counter) >> _U64(12)) | _U64(one)
    return lax.bitcast_convert_type(f, jnp.float64) - 1.0


def _uniform(key, shape: tuple[int, ...]):
    """= jax.random.uniform(key, shape) (float64, [0, 1))."""
    return _uniform_at(key, lax.iota(_U32, math.prod(shape))).reshape(shape)


def _poly(c, x):
    """c[0] + c[1] x + … (Horner)."""
    return functools.reduce(lambda acc, a: acc * x + a, c[-2::-1], c[-1])


_LN2_HI, _LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10  # hi: 32 bits


def _log_table(bits: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """1/c and log c for c at the centres of the 2^bits intervals of the mantissa [1, 2)
    (log c = −log(1/c) of the rounded 1/c, to 40 digits, then rounded)."""
    import decimal
    decimal.getcontext().prec = 40
    inv = 1.0 / (1.0 + (np.arange(2 ** bits) + 0.5) / 2 ** bits)
    return inv, np.array([-float(decimal.Decimal(float(c)).ln()) for c in inv])


_LOG_INV, _LOG_C = _log_table()


def _log(x):
    """Natural log of positive normal float64 without a division (XLA would split the fusion
    there and recompute the hash): x = 2^k m, log m = log c + log1p(m/c − 1) with c from a
    128-entry table and |m/c − 1| < 2^-8, log1p by its Taylor series to degree 8 (absolute
    error ~2e-16)."""
    b = lax.bitcast_convert_type(x, _U64)
    i = ((b >> _U64(45)) & _U64(127)).astype(jnp.int32)
    m = lax.bitcast_convert_type((b & _U64(0x000FFFFFFFFFFFFF)) | _U64(0x3FF0000000000000),
                                 jnp.float64)
    k = lax.bitcast_convert_type((b >> _U64(52)) | _U64(0x4330000000000000), jnp.float64) \
        - (2.0 ** 52 + 1023.0)
    r = m * jnp.asarray(_LOG_INV)[i] - 1.0
    log1p = r * (1.0 + r * _poly((-1 / 2, 1 / 3, -1 / 4, 1 / 5, -1 / 6, 1 / 7, -1 / 8), r))
    return (k * _LN2_HI + jnp.asarray(_LOG_C)[i]) + (log1p + k * _LN2_LO)


_AS241 = (  # Wichura (1988), Appl. Statist. 37, 477: central, near-tail and far-tail rationals
    ((3.3871328727963666080e0, 1.3314166789178437745e2, 1.9715909503065514427e3,
      1.3731693765509461125e4, 4.5921953931549871457e4, 6.7265770927008700853e4,
      3.3430575583588128105e4, 2.5090809287301226727e3),
     (1.0, 4.2313330701600911252e1, 6.8718700749205790830e2, 5.3941960214247511077e3,
      2.1213794301586595867e4, 3.9307895800092710610e4, 2.8729085735721942674e4,
      5.2264952788528545610e3)),
    ((1.42343711074968357734e0, 4.63033784615654529590e0, 5.76949722146069140550e0,
      3.64784832476320460504e0, 1.27045825245236838258e0, 2.41780725177450611770e-1,
      2.27238449892691845833e-2, 7.74545014278341407640e-4),
     (1.0, 2.05319162663775882187e0, 1.67638483018380384940e0, 6.89767334985100004550e-1,
      1.48103976427480074590e-1, 1.51986665636164571966e-2, 5.47593808499534494600e-4,
      1.05075007164441684324e-9)),
    ((6.65790464350110377720e0, 5.46378491116411436990e0, 1.78482653991729133580e0,
      2.96560571828504891230e-1, 2.65321895265761230930e-2, 1.24266094738807843860e-3,
      2.71155556874348757815e-5, 2.01033439929228813265e-7),
     (1.0, 5.99832206555887937690e-1, 1.36929880922735805310e-1, 1.48753612908506148525e-2,
      7.86869131145613259100e-4, 1.84631831751005468180e-5, 1.42151175831644588870e-7,
      2.04426310338993978564e-15)),
)


def _normal(key, shape: tuple[int, ...]):
    """Standard normal variates: the top bit of each 64-bit word is the sign, the next 51 give
    t = (2a + 1)·2⁻⁵³ in (0, ½] (never 0), and z = ±Φ⁻¹(t) (AS241). One division, last, so
    that XLA keeps the whole chain (hash included) in one fusion."""
    bits = _bits(key, shape)
    a = (bits >> _U64(12)) & _U64((1 << 51) - 1)
    one = _U64(int(np.array(1.0).view(np.uint64)))
    t = lax.bitcast_convert_type(a | one, jnp.float64) - (1.0 - 2.0 ** -53)
    # q = t − ½ = −t(2^51 − 1 − a), exactly (t − 0.5 would be rounded: XLA folds the constants)
    q = (1.0 - 2.0 ** -53) - lax.bitcast_convert_type((a ^ _U64((1 << 51) - 1)) | one,
                                                      jnp.float64)
    central = q >= -0.425
    r = jnp.sqrt(-_log(jnp.where(central, 0.5, t)))
    near = r <= 5.0
    x = jnp.where(central, 0.180625 - q * q, jnp.where(near, r - 1.6, r - 5.0))
    num = jnp.where(central, q * _poly(_AS241[0][0], x),
                    -jnp.where(near, _poly(_AS241[1][0], x), _poly(_AS241[2][0], x)))
    den = jnp.where(central, _poly(_AS241[0][1], x),
                    jnp.where(near, _poly(_AS241[1][1], x), _poly(_AS241[2][1], x)))
    return jnp.where((bits >> _U64(63)) == _U64(1), -num, num) / den


def _threefry_key_data(keys):
    """Raw threefry keys (…, 2) uint32 for jax keys: typed or raw threefry keys as they are,
    other implementations through 64 bits drawn from each key."""
    if not jnp.issubdtype(keys.dtype, jax.dtypes.prng_key):
        keys = jax.random.wrap_key_data(keys)
    if str(jax.random.key_impl(keys)) == "threefry2x32":
        return jax.random.key_data(keys)
    return jax.vmap(lambda k: jax.random.bits(k, (2,), jnp.uint32))(keys.reshape(-1)) \
        .reshape(keys.shape + (2,))


# --- compaction with bit masks ------------------------------------------------------------------
# XLA lowers cumsum on CPU to an O(n²) reduce_window and nonzero(size=) to cumsum + scatter: both
# dominate a scene. Masks are instead packed into 64-bit words; ranks are popcounts of the word
# below each bit, and the j-th set bit is found by a 6-step binary search inside its word.


def _pack(mask):
    """Bits of a bool vector in 64-bit words (little-endian), with per-word and prefix counts."""
    w = -(-mask.shape[0] // 64)
    if mask.shape[0] % 64:
        mask = jnp.pad(mask, (0, 64 * w - mask.shape[0]))
    bits = mask.reshape(w, 64).astype(_U64)
    words = jnp.sum(bits << lax.iota(_U64, 64), axis=1)
    count = lax.population_count(words).astype(jnp.int32)
    before = jnp.sum(jnp.where(lax.iota(jnp.int32, w)[:, None] > lax.iota(jnp.int32, w), count,
                               0), axis=1)  # exclusive prefix sum of w ≤ ~10 words
    return words, count, before


def _rank(mask):
    """Number of True entries before each entry, and in all."""
    words, count, before = _pack(mask)
    below = (_U64(1) << lax.iota(_U64, 64)) - _U64(1)
    r = before[:, None] + lax.population_count(words[:, None] & below).astype(jnp.int32)
    return r.reshape(-1)[: mask.shape[0]], jnp.sum(count)


def _first_true(mask, n: int):
    """Positions of the first n True entries in order (as nonzero(size=n)), and their count."""
    words, count, before = _pack(mask)
    j = lax.iota(jnp.int32, n)
    word = jnp.sum(before + count <= j[:, None], axis=1)  # word holding the j-th set bit
    valid = word < words.shape[0]
    word = jnp.minimum(word, words.shape[0] - 1)
    r, x, pos = j - before[word], words[word], jnp.zeros(n, jnp.int32)
    for s in (32, 16, 8, 4, 2, 1):  # r-th set bit of x: is it above the low s bits?
        low = lax.population_count(x & _U64((1 << s) - 1)).astype(jnp.int32)
        up = r >= low
        r, x, pos = jnp.where(up, r - low, r), jnp.where(up, x >> _U64(s), x), pos + up * s
    return jnp.where(valid, 64 * word + pos, 0), jnp.sum(count)


# --- one scene ----------------------------------------------------------------------------------


def _star_tables(index: SkyIndex, curves: ObservationCurves, config: ObservationConfig):
    """Per-star rows gathered by the kernel: (x, y, z, p_detect) and (m, σ_c, σ_m, bias, x, y, z,
    colours…); the curves are evaluated once per batch instead of once per scene."""
    p, s_c, s_m, bias = curves.at(index.magnitudes - config.m_offset)
    return (jnp.concatenate([index.vectors, p[:, None]], 1),
            jnp.concatenate([jnp.stack([index.magnitudes, s_c, s_m, bias], 1), index.vectors,
                             index.colours], 1))


def _one_scene(key, attitude, cell, index: SkyIndex, tables, config: ObservationConfig):
    """One scene up to its ordering: the rows (detections in candidate order, then false stars)
    and their sort keys. ``key``: the scene's raw threefry key; ``cell``: the cube-map cell of
    the boresight; ``tables``: ``_star_tables``."""
    geometry, photometry = tables
    k_det, k_c, _, _, k_f = _split(key, 5)
    t = config.tan_half_fov
    pad = index.vectors.shape[0] - 1
    cand = index.candidates[cell]
    g = geometry[cand]  # (M, 4): x, y, z, p
    x, y, z = (g[:, 0] * a[0] + g[:, 1] * a[1] + g[:, 2] * a[2] for a in attitude)
    inside = (z > 0) & (jnp.abs(x) <= t * z) & (jnp.abs(y) <= t * z)
    # the first in_fov_max stars inside (candidate order) draw detection with uniforms
    # 0 … in_fov_max − 1 in that order; the first n_max detected take the rows of the scene
    rank, n_inside = _rank(inside)
    u_det = _uniform_at(k_det, rank.astype(_U32))  # = uniform(k_det, (in_fov_max,))[rank]
    detected = inside & (rank < config.in_fov_max) & (u_det < g[:, 3])
    pick, n_real = _first_true(detected, config.n_max)
    real = lax.iota(jnp.int32, config.n_max) < n_real
    star = jnp.where(real, cand[pick], pad)
    ph = photometry[star]
    m_cat, s_c, s_m, bias, col = ph[:, 0], ph[:, 1], ph[:, 2], ph[:, 3], ph[:, 7:]
    # tracker frame again (as above) rather than gathering x, y, z back: they then stay
    # inside one fusion with the FOV test
    x, y, z = (ph[:, 4] * a[0] + ph[:, 5] * a[1] + ph[:, 6] * a[2] for a in attitude)
    u, v = jnp.where(real, x / z, 0.0), jnp.where(real, y / z, 0.0)
    # one normal draw for all (it stays one vectorised fusion): rows u, v, m, colours…
    noise = _normal(k_c, (3 + col.shape[1], config.n_max))
    u = u + noise[0] * s_c * config.pixel_pitch
    v = v + noise[1] * s_c * config.pixel_pitch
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
        fm = jax.random.uniform(kf[2], (fs.max_count,), minval=fs.magnitude_range[0],
                                maxval=fs.magnitude_range[1])
        fc = jax.random.uniform(kf[3], (fs.max_count, col.shape[1]),
                                minval=fs.colour_range[0], maxval=fs.colour_range[1])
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
        row = jnp.floor((v + t) / config.pixel_pitch)
        col_px = jnp.floor((u + t) / config.pixel_pitch)
        shift = _index_bits(keep.shape[0])
        bound = float(2 ** min(53, 61 - shift))
        sort_key = jnp.clip(jnp.nan_to_num(row * (config.resolution + 1) + col_px, nan=bound),
                            -bound, bound)
        sort_key = jnp.where(keep, sort_key.astype(jnp.int64) << shift, 2 ** 62) + \
            lax.iota(jnp.int64, keep.shape[0])
    else:
        sort_key = jnp.where(keep, m_obs, jnp.inf)
    truncated = (n_real > config.n_max) | (jnp.sum(keep) > config.n_max) | \
        (n_inside > config.in_fov_max)
    return (u, v, m_obs, col, ids, keep, n_detected, truncated), sort_key


def _index_bits(n: int) -> int:
    return max(1, (n - 1).bit_length())


def _sort_rows(keys):
    """Each row of an int64 (B, S) array sorted: a bitonic network run with the batch as the
    vector dimension (XLA's sort of short rows is ~3x slower)."""
    b, s = keys.shape
    size = 1 << _index_bits(s)
    x = jnp.concatenate([keys.T, jnp.full((size - s, b), jnp.iinfo(jnp.int64).max)])
    k = 2
    while k <= size:
        j = k // 2
        while j >= 1:  # compare i with i + j inside blocks of 2j; ascending where i & k == 0
            y = x.reshape(size // (2 * j), 2, j, b)
            lo, hi = jnp.minimum(y[:, 0], y[:, 1]), jnp.maximum(y[:, 0], y[:, 1])
            up = ((np.arange(size // (2 * j)) * 2 * j) & k == 0)[:, None, None]
            x = jnp.stack([jnp.where(up, lo, hi), jnp.where(up, hi, lo)], 1).reshape(size, b)
            j //= 2
        k *= 2
    return x[:s].T


def _scenes(kd, attitudes, cells, index: SkyIndex, tables, config: ObservationConfig):
    """A batch of scenes: ``_one_scene`` for each, then ordered, padded and masked."""
    rows, sort_key = jax.vmap(lambda k, a, c: _one_scene(k, a, c, index, tables, config))(
        kd, attitudes, cells)
    u, v, m_obs, col, ids, keep, n_detected, truncated = rows
    if config.order == "position":
        low = (1 << _index_bits(keep.shape[1])) - 1
        order = (_sort_rows(sort_key)[:, : config.n_max] & low).astype(jnp.int32)
    else:
        order = jnp.argsort(sort_key, axis=1)[:, : config.n_max]

    def output(u, v, m_obs, col, ids, keep, order):
        mask = keep[order]
        inv = 1.0 / jnp.sqrt(u * u + v * v + 1.0)  # in row order (a gather must not fuse it)
        vec = jnp.stack([u * inv, v * inv, inv], -1)
        vec = jnp.where(mask[:, None], vec[order], 0.0)
        return (vec, jnp.where(mask, m_obs[order], 0.0),
                jnp.where(mask[:, None], col[order], 0.0), mask, jnp.where(mask, ids[order], -1))

    return jax.vmap(output)(u, v, m_obs, col, ids, keep, order) + (n_detected, truncated)


_SUB_BATCH = 512  # scenes per sub-batch: keeps its intermediates in cache
_CHAINS = 2  # independent sub-batches per loop step, which XLA runs on different cores


def _sub_batch(n: int, per_step: int) -> int:
    """Sub-batch size: near _SUB_BATCH, with per_step of them dividing n when possible (else
    the remainder is a step of its own and every output is copied once more to join it)."""
    for d in sorted(range(_SUB_BATCH // 2, 2 * _SUB_BATCH + 1), key=lambda d: abs(d - _SUB_BATCH)):
        if n % (d * per_step) == 0:
            return d
    return _SUB_BATCH


def _map_batches(f, xs, n: int):
    """f (on a batch) over the leading axis of xs, _CHAINS sub-batches per lax.map step."""
    if n <= 2 * _SUB_BATCH:
        return f(*xs)
    b = _sub_batch(n, _CHAINS)
    per = b * _CHAINS
    steps = n // per

    def step(a):
        outs = [f(*(x[i] for x in a)) for i in range(_CHAINS)]
        return tuple(jnp.stack(ys) for ys in zip(*outs, strict=True))

    main = [x[: steps * per].reshape((steps, _CHAINS, b) + x.shape[1:]) for x in xs]
    out = [y.reshape((steps * per,) + y.shape[3:]) for y in jax.lax.map(step, main)]
    if steps * per < n:
        out = [jnp.concatenate([y, r]) for y, r in zip(out, f(*(x[steps * per:] for x in xs)),
                                                       strict=True)]
    return tuple(out)


@eqx.filter_jit
def _simulate_batch(index, curves, config, key, start, n, attitudes):
    keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(start + jnp.arange(n))
    if attitudes is None:
        attitudes = jax.vmap(lambda k: random_rotations(jax.random.fold_in(k, 7), 1)[0])(keys)
    tables = _star_tables(index, curves, config)
    cells = jax.vmap(lambda a: _cell_of(a[2], index.grid))(attitudes)
    out = _map_batches(lambda k, a, c: _scenes(k, a, c, index, tables, config),
                       (_threefry_key_data(keys), attitudes, cells), n)
    vec, mag, col, mask, ids, n_det, trunc = out
    return Scenes(vec, mag, col, mask), Truth(ids, attitudes, n_det, trunc)


# Scenes one ``simulate`` call may build (all held at once, ~3.7 kB each: ~3.7 GB at this size).
MAX_SCENES_PER_CALL = 1_000_000


def simulate(index: SkyIndex, config: ObservationConfig, key: jax.Array, n_scenes: int,
             attitudes: Float[Array, "B 3 3"] | None = None, start: int = 0,
             ) -> tuple[Scenes, Truth]:
    """Simulate ``n_scenes`` scenes (indices start … start + n − 1 of the run ``key``).

    Args:
        index: ``build_sky_index(catalogue, config)``.
        config: static configuration.
        key: the run's PRNG key.
        n_scenes: batch size, an integer in [0, ``MAX_SCENES_PER_CALL``] (all scenes of a call
            are held at once, ~3.7 kB each: for more, run ``montecarlo.run_monte_carlo``, which
            streams aligned blocks and checkpoints them).
        attitudes: optional true attitudes ``(n_scenes, 3, 3)``; default uniform on SO(3).
        start: index of the first scene (chunked runs give identical scenes), an integer ≥ 0.

    Returns:
        ``(scenes, truth)``.

    Raises:
        UsageError (a ``ValueError``): ``n_scenes`` or ``start`` not an integer in range, or
            ``attitudes`` not of shape ``(n_scenes, 3, 3)``.
    """
    for name, value in (("n_scenes", n_scenes), ("start", start)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise UsageError(f"{name} must be an integer >= 0, got {value!r}")
    if n_scenes > MAX_SCENES_PER_CALL:
        raise UsageError(f"n_scenes = {n_scenes} exceeds {MAX_SCENES_PER_CALL} scenes per "
                         "simulate call (all are held in memory at once): use "
                         "montecarlo.run_monte_carlo, which streams them in chunks")
    if attitudes is not None and np.shape(attitudes) != (n_scenes, 3, 3):
        raise UsageError(f"attitudes must have shape ({n_scenes}, 3, 3), got "
                         f"{np.shape(attitudes)}")
    n_scenes, start = int(n_scenes), int(start)
    curves = config.curves or _default_curves()
    static_cfg = ObservationConfig(config.fov_deg, config.resolution, config.m_offset,
                                   config.n_max, config.in_fov_max, config.order,
                                   config.n_brightest, config.false_stars, None)
    return _simulate_batch(index, curves, static_cfg, key, jnp.asarray(start), n_scenes,
                           None if attitudes is None else jnp.asarray(attitudes))


def to_pixels(scenes: Scenes, truth: Truth, config: ObservationConfig) -> np.ndarray:
    """Scenes as pinhole-camera centroids for other solvers: a structured array per star with
    fields scene, x, y [pixels, origin at the array's corner], magnitude, true_id."""
    v = np.asarray(scenes.vectors)
    mask = np.asarray(scenes.mask)
    b, n = np.nonzero(mask)
    z = v[b, n, 2]
    half = config.resolution / 2
    out = np.empty(len(b), dtype=[("scene", "i8"), ("x", "f8"), ("y", "f8"), ("magnitude", "f8"),
                                  ("true_id", "i8")])
    out["scene"], out["x"] = b, v[b, n, 0] / z / config.pixel_pitch + half
    out["y"] = v[b, n, 1] / z / config.pixel_pitch + half
    out["magnitude"] = np.asarray(scenes.magnitudes)[b, n]
    out["true_id"] = np.asarray(truth.ids)[b, n]
    return out
