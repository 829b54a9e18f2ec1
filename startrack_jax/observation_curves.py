"""Observation-model curves versus magx = m_cat − m_offset (thesis Figs 4.6–4.9), as data.

The thesis' curves came from a pixel-level simulation of a STAR-1000 camera and are only drawn,
not tabulated. ``analytic_curves`` is a documented stand-in pinned to the anchors the thesis
states (99 %, 50 %, 1 % detection at m_V = 3.37, 4.466, 5.20 for m_offset = −0.42, §5.4.2)
with the 0.05 px and 0.25 mag floors added in quadrature (§4.4); ``sensor.curves`` measures
image-derived ones on rendered frames. This module is a floor: it imports nothing of the
project, so both ``observe`` and ``sensor`` build on it.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax.scipy.stats import norm
from jaxtyping import Array, ArrayLike, Float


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

    def at(self, magx: ArrayLike) -> tuple[Array, Array, Array, Array]:
        """(p_detect, σ_c [px], σ_m [mag], bias [mag]) at ``magx``."""
        k = self.detection.shape[0]
        pos = jnp.clip((magx - self.magx0) / self.step, 0.0, k - 1.0)
        i = jnp.clip(jnp.floor(pos).astype(jnp.int32), 0, k - 2)
        w = pos - i
        f = lambda y: (1 - w) * y[i] + w * y[i + 1]  # noqa: E731
        return (
            f(self.detection),
            f(self.centroid_sigma_px),
            f(self.magnitude_sigma),
            f(self.magnitude_bias),
        )

    def with_centroid_scale(self, scale: float) -> ObservationCurves:
        """These curves with the centroid σ (floor included) multiplied by ``scale``; detection
        and magnitude noise unchanged. ``scale`` = 1 returns ``self`` (bit-for-bit)."""
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"centroid noise scale must be finite and > 0, got {scale!r}")
        if scale == 1.0:
            return self
        return eqx.tree_at(lambda c: c.centroid_sigma_px, self, self.centroid_sigma_px * scale)

    @classmethod
    def from_table(
        cls,
        magx,
        detection,
        centroid_sigma_px,
        magnitude_sigma,
        magnitude_bias=None,
        step: float = 0.01,
    ) -> ObservationCurves:
        """Curves from tabulated data (any increasing grid), resampled linearly onto a uniform
        grid of ``step`` mag — e.g. curves derived from rendered images."""
        magx = np.asarray(magx, dtype=float)
        if magx.ndim != 1 or magx.size < 2 or np.any(np.diff(magx) <= 0):
            raise ValueError("magx must be a strictly increasing 1-D grid")
        cols = [np.asarray(c, dtype=float) for c in (detection, centroid_sigma_px, magnitude_sigma)]
        cols.append(
            np.zeros_like(magx)
            if magnitude_bias is None
            else np.asarray(magnitude_bias, dtype=float)
        )
        if any(c.shape != magx.shape or not np.all(np.isfinite(c)) for c in cols):
            raise ValueError("curves must be finite and match magx")
        if np.any(cols[0] < 0) or np.any(cols[0] > 1) or np.any(cols[1] < 0) or np.any(cols[2] < 0):
            raise ValueError("detection must be in [0, 1] and sigmas non-negative")
        grid = np.arange(magx[0], magx[-1] + step / 2, step)
        return cls(
            float(grid[0]), float(step), *(jnp.asarray(np.interp(grid, magx, c)) for c in cols)
        )


def analytic_curves(
    m50: float = 4.886,
    width_bright: float = 0.4712,
    width_faint: float = 0.3156,
    snr50: float = 5.0,
    psf_sigma_px: float = 0.4065,
    centroid_floor_px: float = 0.05,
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
def default_curves() -> ObservationCurves:
    """``analytic_curves()``, built once per process (~10 ms), not per call."""
    return analytic_curves()


def plain_curves(
    sigma_px: float,
    magnitude_limit: float,
    magnitude_sigma: float = 0.0,
    m_offset: float = 0.0,
    step: float = 1e-4,
) -> ObservationCurves:
    """The usual benchmark setting: fixed Gaussian σ [px] per axis, every star brighter than
    ``magnitude_limit`` detected (give the same ``m_offset`` as the config), none fainter than
    ``magnitude_limit + step``."""
    edge = magnitude_limit - m_offset
    k = 64
    det = np.zeros(2 * k)
    det[:k] = 1.0
    return ObservationCurves(
        float(edge - (k - 1) * step),
        float(step),
        jnp.asarray(det),
        jnp.full(2 * k, float(sigma_px)),
        jnp.full(2 * k, float(magnitude_sigma)),
        jnp.zeros(2 * k),
    )
