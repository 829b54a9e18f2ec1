"""Observation-model curves (Figs 4.6–4.9) derived from rendered images of the §4.4 camera.

The thesis' curves came from a pixel simulation of the STAR-1000 camera (Fialho 2007) and are
only drawn. Here they are measured by Monte Carlo over frames rendered by ``render``:

* stars are placed on a regular grid of small frames (``spacing`` px apart, so stamps and
  3 × 3 windows never overlap), each at a uniformly random sub-pixel position, with
  magnitudes magx = V on a grid (the §4.4 camera with m_offset = 0; a simulator run with
  m_offset uses magx = m_cat − m_offset, as ``observe``), shuffled across frames;
* every frame gets its own fixed pattern (a different 128² patch of the device, in effect) and
  noise, and is processed as the thesis does: background from the 32 × 34 sample grid less the
  64 brightest (§3.6.3), 8-connected clusters above μ + 5σ with ≥ ``min_pixels`` pixels
  (``processing.extract_stars``);
* a star is **detected** when a cluster's centroid lies within ``match_radius_px`` of the
  truth (Fig. 4.9);
* centroid and magnitude come from the §4.4 3 × 3 window centred on the pixel nearest the
  truth ("centred on the true position of the star"), background μ_bkg subtracted
  (``centroids.window_centroid``, Eq. 3.3–3.7); m_obs = −2.5 log10(B/B_ref) (Eq. 3.8) with
  B_ref the mean noiseless 3 × 3 window of a V = 0 star over sub-pixel positions, i.e. a
  perfectly calibrated tracker in the linear regime;
* per magnitude bin, over the detected stars: per-axis centroid σ = RMS of the window centroid
  error (both axes pooled) ⊕ 0.05 px (Fig. 4.6), magnitude σ = std(m_obs − V) ⊕ 0.25 mag
  (Fig. 4.7) and bias = mean(m_obs − V) (Fig. 4.8), the floors of §4.4 in quadrature.

``image_curves`` returns the raw table and ``ObservationCurves`` for ``observe``; with
``ObservationConfig(curves=...)`` (or ``presets.named_curves("image")``) the simulator uses
them in place of the analytic stand-in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, UInt

from ..observation_curves import ObservationCurves
from .camera import Camera, star1000_camera
from .centroids import window_centroid
from .fixed_pattern import sensor_state
from .processing import extract_stars
from .rendering import expected_image_pixels, render_pixels, star_electrons

# Fig. 4.9 anchors of the analytic model (§5.4.2): 99 %, 50 %, 1 % at m_V = 3.37, 4.466, 5.20
# for m_offset = −0.42, i.e. at magx = m_V − m_offset:
ANALYTIC_ANCHOR_MAGX = {0.99: 3.37 + 0.42, 0.50: 4.466 + 0.42, 0.01: 5.20 + 0.42}


@dataclass(frozen=True)
class CurveSimulation:
    """Settings of the image Monte Carlo.

    Attributes:
        magx_min, magx_max, magx_step: magnitude grid [mag] (bin centres).
        stars_per_bin: stars rendered per magnitude bin.
        frame: frame side [px]; spacing: star grid pitch [px] (≥ stamp + 3).
        k_sigma: detection threshold μ + kσ (§3.6.3: 5).
        min_pixels, max_pixels: accepted cluster sizes (§3.6.3: 3 and 200).
        match_radius_px: detection = a cluster centroid this close to the truth [px].
        window: §4.4 centroid window size (3).
        centroid_floor_px, magnitude_floor: §4.4 floors added in quadrature.
        column_fpn_e: column FPN of the camera [e⁻] (0 as in §4.4's list).
        frames_per_batch: frames rendered per vmapped call (memory/speed).
        camera_overrides: other ``star1000_camera`` arguments, as (name, value) pairs.
    """

    magx_min: float = -1.0
    magx_max: float = 7.0
    magx_step: float = 0.25
    stars_per_bin: int = 400
    frame: int = 128
    spacing: int = 16
    k_sigma: float = 5.0
    min_pixels: int = 3
    max_pixels: int = 200
    match_radius_px: float = 1.5
    window: int = 3
    centroid_floor_px: float = 0.05
    magnitude_floor: float = 0.25
    column_fpn_e: float = 0.0
    frames_per_batch: int = 32
    camera_overrides: tuple[tuple[str, float], ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.magx_max > self.magx_min or self.magx_step <= 0:
            raise ValueError("need magx_max > magx_min and magx_step > 0")
        if self.stars_per_bin < 2:
            raise ValueError("stars_per_bin must be >= 2")
        if self.frame < 34 or self.spacing < 10 or self.spacing * 2 > self.frame:
            raise ValueError("need frame >= 34 (background grid) and 10 <= spacing <= frame/2")
        if self.match_radius_px <= 0 or self.window < 1 or self.window % 2 == 0:
            raise ValueError("match_radius_px must be > 0 and window odd")

    @property
    def magx(self) -> np.ndarray:
        n = int(round((self.magx_max - self.magx_min) / self.magx_step)) + 1
        return self.magx_min + self.magx_step * np.arange(n)

    def camera(self) -> Camera:
        return star1000_camera(
            nx=self.frame,
            ny=self.frame,
            column_fpn_e=self.column_fpn_e,
            **dict(self.camera_overrides),
        )


@dataclass(frozen=True)
class ImageCurves:
    """Measured curves per magnitude bin (``magx`` [mag], shape ``(K,)``).

    Attributes:
        n_stars: stars rendered per bin; n_detected: detected.
        detection: n_detected / n_stars; detection_se: its binomial standard error.
        centroid_rms_px: RMS per-axis window-centroid error of detected stars [px] (no floor).
        magnitude_sd, magnitude_bias: std and mean of m_obs − V of detected stars [mag].
        b_ref_adu: B_ref of Eq. 3.8 [ADU] (V = 0, 3 × 3 window, noiseless).
        settings: the ``CurveSimulation``.
    """

    magx: np.ndarray
    n_stars: np.ndarray
    n_detected: np.ndarray
    detection: np.ndarray
    detection_se: np.ndarray
    centroid_rms_px: np.ndarray
    magnitude_sd: np.ndarray
    magnitude_bias: np.ndarray
    b_ref_adu: float
    settings: CurveSimulation

    def observation_curves(self, min_detected: int = 10) -> ObservationCurves:
        """``ObservationCurves`` with the §4.4 floors in quadrature; bins with fewer than
        ``min_detected`` detections take the nearest measured bin's noise values (the
        simulator never uses them: p ≈ 0 there)."""
        s = self.settings
        ok = self.n_detected >= min_detected
        if ok.sum() < 2:
            raise ValueError("fewer than two magnitude bins with enough detections")

        def fill(y):
            return np.interp(self.magx, self.magx[ok], y[ok])  # holds end values outside

        return ObservationCurves.from_table(
            self.magx,
            self.detection,
            np.hypot(fill(self.centroid_rms_px), s.centroid_floor_px),
            np.hypot(fill(self.magnitude_sd), s.magnitude_floor),
            fill(self.magnitude_bias),
            step=0.01,
        )

    def magx_at_detection(self, p: float) -> float:
        """magx [mag] where the (binned, linearly interpolated) detection curve crosses ``p``
        coming from the bright side (NaN if it never does)."""
        d = self.detection
        below = np.flatnonzero(d < p)
        if below.size == 0 or below[0] == 0:
            return math.nan
        i = below[0]
        return float(np.interp(p, [d[i], d[i - 1]], [self.magx[i], self.magx[i - 1]]))

    def rows(self) -> list[dict]:
        """The table as rows (for CSV/JSON output)."""
        return [
            dict(
                magx=float(m),
                n_stars=int(n),
                n_detected=int(k),
                detection=float(p),
                detection_se=float(e),
                centroid_rms_px=float(c),
                magnitude_sd=float(sd),
                magnitude_bias=float(b),
            )
            for m, n, k, p, e, c, sd, b in zip(
                self.magx,
                self.n_stars,
                self.n_detected,
                self.detection,
                self.detection_se,
                self.centroid_rms_px,
                self.magnitude_sd,
                self.magnitude_bias,
                strict=True,
            )
        ]


def _grid_positions(frame: int, spacing: int) -> np.ndarray:
    c = np.arange(spacing, frame - spacing // 2, spacing, dtype=float)
    gx, gy = np.meshgrid(c, c)
    return np.stack([gx.ravel(), gy.ravel()], -1)  # (n, 2) x, y


def window_b_ref(camera: Camera, key: jax.Array, n: int = 4096, size: int = 3) -> float:
    """B_ref [ADU]: mean over uniform sub-pixel positions of the noiseless ``size²`` window
    (centred on the nearest pixel) of a V = 0 star, without saturation or PRNU."""
    off = jax.random.uniform(key, (n, 2), minval=-0.5, maxval=0.5)
    e0 = star_electrons(camera, jnp.zeros(1), jnp.full(1, 5772.0))[:, 0]  # (P,)
    c = (camera.nx - 1) // 2

    def one(o):
        img = expected_image_pixels(camera, c + o[:1], c + o[1:], e0[:, None])[0]
        h = size // 2
        return jnp.sum(jax.lax.dynamic_slice(img, (c - h, c - h), (size, size)))

    return float(jnp.mean(jax.vmap(one)(off))) / camera.electrons_per_adu


@eqx.filter_jit
def _frames(
    camera: Camera,
    grid: Float[ArrayLike, "n 2"],
    keys: UInt[ArrayLike, "F 2"],
    magnitudes: Float[ArrayLike, "F n"],
) -> tuple[Array, Array]:
    """ADU frames ``(F, ny, nx)`` of stars at ``grid`` ``(n, 2)`` [px] plus a uniform sub-pixel
    offset, magnitudes ``(F, n)`` (NaN: no star), each frame with its own key ``(F, 2)``
    (sensor state, offsets, noise); and the positions ``(F, n, 2)``."""

    def frame(k, m):
        k_state, k_pos, k_noise = jax.random.split(k, 3)
        state = sensor_state(camera, k_state)
        pos = jnp.asarray(grid) + jax.random.uniform(k_pos, grid.shape, minval=-0.5, maxval=0.5)
        live = jnp.isfinite(m)
        f = render_pixels(
            camera, pos[:, 0], pos[:, 1], jnp.where(live, m, 99.0), k_noise, state, mask=live
        )
        return f.adu[0], pos

    return jax.vmap(frame)(keys, jnp.asarray(magnitudes))


def image_curves(
    settings: CurveSimulation = CurveSimulation(), seed: int = 0, progress: bool = False
) -> ImageCurves:
    """Run the image Monte Carlo (see the module docstring) and tabulate the curves.

    Deterministic in (settings, seed); a few seconds per 10⁴ stars on a 2-core CPU.
    """
    s = settings
    camera = s.camera()
    key = jax.random.PRNGKey(seed)
    k_ref, k_run = jax.random.split(key)
    b_ref = window_b_ref(camera, k_ref, size=s.window)
    grid = _grid_positions(s.frame, s.spacing)
    per_frame = len(grid)
    magx = s.magx
    mags = np.repeat(magx, s.stars_per_bin)
    # whole batches of frames_per_batch frames, the last padded with empty frames (NaN slots
    # hold no star, so they count nowhere): one compiled program serves every batch
    n_frames = -(-mags.size // (per_frame * s.frames_per_batch)) * s.frames_per_batch
    rng = np.random.default_rng(seed)
    slots = np.full(n_frames * per_frame, np.nan)
    slots[: mags.size] = rng.permutation(mags)
    slots = slots.reshape(n_frames, per_frame)
    keys = jax.random.split(k_run, n_frames)
    det, cen_err, mobs = [], [], []
    batches = range(0, n_frames, s.frames_per_batch)
    if progress:
        from tqdm.auto import tqdm

        batches = tqdm(batches, desc="image curves")
    for b0 in batches:
        sl = slice(b0, b0 + s.frames_per_batch)
        adu, pos = _frames(camera, grid, keys[sl], slots[sl])
        stars = extract_stars(
            adu,
            max_stars=2 * per_frame,
            k_sigma=s.k_sigma,
            min_pixels=s.min_pixels,
            max_pixels=s.max_pixels,
            max_lit_pixels=s.frame * s.frame,
        )
        wc = jax.vmap(lambda im, g, bk: window_centroid(im, g, s.window, bk))(
            adu, pos, stars.background.mean[:, None] * jnp.ones(pos.shape[:2])
        )
        sx, sy, sm = (np.asarray(a) for a in (stars.x, stars.y, stars.mask))
        p = np.asarray(pos)
        d2 = (sx[:, None, :] - p[..., :1]) ** 2 + (sy[:, None, :] - p[..., 1:]) ** 2
        d2 = np.where(sm[:, None, :], d2, np.inf)
        det.append(d2.min(axis=2) <= s.match_radius_px**2)
        cen_err.append(np.stack([np.asarray(wc.x) - p[..., 0], np.asarray(wc.y) - p[..., 1]], -1))
        bright = np.asarray(wc.brightness)
        with np.errstate(invalid="ignore", divide="ignore"):
            mobs.append(np.where(bright > 0, -2.5 * np.log10(bright / b_ref), np.inf))
    det = np.concatenate(det).ravel()
    err = np.concatenate(cen_err).reshape(-1, 2)
    mobs = np.concatenate(mobs).ravel()
    m = slots.ravel()
    k = magx.size
    out = {name: np.full(k, np.nan) for name in ("cen", "sd", "bias")}
    n_st, n_det = np.zeros(k, int), np.zeros(k, int)
    for i, mx in enumerate(magx):
        sel = np.isclose(m, mx)
        n_st[i] = sel.sum()
        d = sel & det
        n_det[i] = d.sum()
        if n_det[i] >= 2:
            out["cen"][i] = math.sqrt(np.mean(err[d] ** 2))
            dm = mobs[d] - mx
            dm = dm[np.isfinite(dm)]
            if dm.size >= 2:
                out["sd"][i], out["bias"][i] = dm.std(ddof=1), dm.mean()
    p = n_det / np.maximum(n_st, 1)
    return ImageCurves(
        magx,
        n_st,
        n_det,
        p,
        np.sqrt(p * (1 - p) / np.maximum(n_st, 1)),
        out["cen"],
        out["sd"],
        out["bias"],
        b_ref,
        s,
    )


@cache
def default_image_curves() -> ObservationCurves:
    """The image-derived curves at the default ``CurveSimulation`` and seed 0 (computed once
    per process, ~1 min on 2 cores): what ``presets.named_curves("image")`` returns."""
    return image_curves().observation_curves()
