"""A real frame's own bound (chapter 7 meets a real camera): per-star centroid Cramér–Rao
bounds from the measured star fluxes and background, the attitude bound they imply, and the
measured residuals beside them.

Model, and what is assumed:

* **Gain from the sky** (photon transfer on one frame): the background's robust σ² [ADU²]
  and level μ [ADU] give g = σ²/μ [ADU per e⁻], assuming the sky background is shot-noise
  limited and the black level is ≈ 0 (both make g an upper bound: read noise adds variance,
  a black level adds to μ). Star fluxes and the background become electrons with it.
* **PSF**: a Gaussian whose σ [px] is the median second moment of the brighter half of the
  unsaturated matched stars in a 7 × 7 window (each star's local background — the median of
  a 13 × 13 window's border — subtracted, pixelation's 1/12 px² removed).
* **Centroid bound**: ``sensor.centroids.pixelated_centroid_crb`` (Poisson, pixelated
  Gaussian PSF, the star's local background b) for each matched star at its position; the
  star's information per axis is F_i = 1/(σ_CRB,i · α)² with α the pixel angle [rad].
* **Attitude bound**: θ_rms,min = √tr F⁻¹ with F = Σ F_i (I − r_i r_iᵀ) (Eq. 7.20–7.22,
  ``bound.attitude_fisher``), over the matched stars.
* **Measured**: the solution's per-star residuals, and the attitude error their scatter
  implies for the least-squares fit, θ_fit = σ_res √tr (Σ (I − r_i r_iᵀ))⁻¹ (the same
  formula with the measured per-axis σ_res in place of each star's bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .extraction import ExtractedStars, background_mesh
from .solution import Solution

WINDOW = 7  # [px] PSF moment window
RING = 13  # [px] window whose border gives a star's local background


@dataclass(frozen=True)
class FrameBound:
    """Bounds and measurements of one solved frame (module docstring).

    Attributes:
        gain_adu_per_e: g. background_e: sky level per pixel [e⁻]. psf_sigma_px: PSF σ.
        flux_e: matched stars' fluxes [e⁻] ``(m,)``. crb_arcsec: their per-axis centroid
        bound [″] (RMS of x and y) ``(m,)``. residual_arcsec: their measured residual
        (RMS of x and y) ``(m,)``. attitude_bound_arcsec: θ_rms,min. attitude_fit_arcsec:
        θ_fit. ratio: measured per-star RMS / bound per-star RMS.
    """

    gain_adu_per_e: float
    background_e: float
    psf_sigma_px: float
    flux_e: np.ndarray
    crb_arcsec: np.ndarray
    residual_arcsec: np.ndarray
    attitude_bound_arcsec: float
    attitude_fit_arcsec: float
    ratio: float


def local_background(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Median of the border ring of an ``RING`` × ``RING`` window around each star [ADU]."""
    h, w = image.shape
    half = RING // 2
    out = np.full(len(xy), np.nan)
    for s, (x, y) in enumerate(xy):
        cx = min(max(int(round(x)), half), w - 1 - half)
        cy = min(max(int(round(y)), half), h - 1 - half)
        win = image[cy - half : cy + half + 1, cx - half : cx + half + 1]
        out[s] = np.median(np.concatenate([win[0], win[-1], win[1:-1, 0], win[1:-1, -1]]))
    return out


def psf_sigma(image: np.ndarray, xy: np.ndarray, background: np.ndarray) -> float:
    """Median Gaussian σ [px] of the stars at ``xy`` from second moments in a ``WINDOW``-wide
    window, each star's local ``background`` subtracted, pixelation's 1/12 px² removed."""
    h, w = image.shape
    half = WINDOW // 2
    d = np.arange(-half, half + 1)
    out = []
    for (x, y), b in zip(xy, background):
        cx, cy = int(round(x)), int(round(y))
        if not (half <= cx < w - half and half <= cy < h - half):
            continue
        patch = image[cy - half : cy + half + 1, cx - half : cx + half + 1] - b
        total = patch.sum()
        if total <= 0:
            continue
        mx, my = (patch.sum(0) @ d) / total, (patch.sum(1) @ d) / total
        var = (patch.sum(0) @ (d - mx) ** 2 + patch.sum(1) @ (d - my) ** 2) / (2 * total)
        out.append(var - 1 / 12)
    good = [v for v in out if v > 0]
    if not good:
        raise ValueError("no unsaturated star to measure the PSF on")
    return float(math.sqrt(np.median(good)))


def frame_bound(image: np.ndarray, solution: Solution, stars: ExtractedStars) -> FrameBound:
    """The frame's own bound (module docstring) for a solved frame: ``image`` [ADU], its
    ``solution`` and the extracted ``stars`` it was solved from."""
    import bound
    from startrack_jax.sensor.centroids import pixelated_centroid_crb

    from ..projection import CameraGeometry, pixel_to_vector

    if not solution.solved:
        raise ValueError(f"no bound for a frame that is {solution.status}")
    img = np.asarray(image, np.float64)
    mu, sigma = background_mesh(img.astype(np.float32))
    level, noise = float(np.median(mu)), float(np.median(sigma))
    gain = noise * noise / level
    ok = ~stars.saturated[solution.matched_index]
    xy = solution.matched_xy
    local = local_background(img, xy)
    bright = ok & (
        stars.flux[solution.matched_index] >= np.median(stars.flux[solution.matched_index][ok])
    )
    sigma_psf = psf_sigma(img, xy[bright], local[bright])
    flux_e = stars.flux[solution.matched_index] / gain
    sx, sy = pixelated_centroid_crb(flux_e, sigma_psf, xy[:, 0], xy[:, 1], local / gain)
    crb_px = np.sqrt((np.asarray(sx) ** 2 + np.asarray(sy) ** 2) / 2)
    alpha = 1.0 / solution.focal_px  # pixel angle at the centre [rad]
    crb_arcsec = np.degrees(crb_px * alpha) * 3600
    g = CameraGeometry(
        solution.width, solution.height, solution.focal_px, k1=solution.k1, k2=solution.k2
    )
    rays = np.asarray(pixel_to_vector(g, xy)) @ np.asarray(solution.attitude)  # sky frame
    info = 1.0 / (crb_px * alpha) ** 2
    theta_min = float(bound.theta_rms(bound.attitude_fisher(rays[ok], info[ok])))
    geometry = np.asarray(bound.attitude_fisher(rays, np.ones(len(rays))))
    res = solution.matched_residuals_arcsec
    sigma_res = float(np.sqrt(np.mean(res**2)))  # per axis [″]
    theta_fit = sigma_res * float(np.sqrt(np.trace(np.linalg.inv(geometry))))
    residual = np.sqrt(np.mean(res**2, axis=1))
    ratio = float(np.sqrt(np.mean(residual[ok] ** 2)) / np.sqrt(np.mean(crb_arcsec[ok] ** 2)))
    return FrameBound(
        gain,
        level / gain,
        sigma_psf,
        flux_e,
        crb_arcsec,
        residual,
        math.degrees(theta_min) * 3600,
        theta_fit,
        ratio,
    )


__all__ = ["FrameBound", "frame_bound", "psf_sigma"]
