"""Attitude sequences of a tracker in flight, for tracking-mode simulations: a slew at a
constant angular rate about a fixed axis, sampled at a frame rate, with attitude jitter.

Frame t of sequence s: A_st = J_st · A_s0 · R(a_s, ω t / f)ᵀ, where A_s0 is uniform on SO(3),
a_s a uniform random axis (catalogue frame), ω the rate, f the frame rate, R(a, θ) the
rotation by θ about a, and J_st a small rotation with independent Gaussian rotation-vector
components of σ_jitter per axis (tracker frame; jitter is not known to the tracker). Rows of A
are the tracker axes in the catalogue frame (``observe.Truth``). numpy, seeded by a Generator.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

ARCSEC = math.pi / (180 * 3600)


def slew_sequences(
    rng: np.random.Generator,
    n_sequences: int,
    n_frames: int,
    rate_deg_s: float,
    frame_rate_hz: float,
    jitter_arcsec: float = 0.0,
) -> np.ndarray:
    """Attitudes ``(n_sequences, n_frames, 3, 3)`` (module docstring).

    Raises:
        ValueError: non-positive counts or frame rate, a negative rate or jitter.
    """
    if n_sequences < 1 or n_frames < 1:
        raise ValueError("n_sequences and n_frames must be >= 1")
    if not frame_rate_hz > 0 or not rate_deg_s >= 0 or not jitter_arcsec >= 0:
        raise ValueError("frame_rate_hz must be > 0, rate_deg_s and jitter_arcsec >= 0")
    start = Rotation.random(n_sequences, random_state=rng).as_matrix()
    axis = rng.normal(size=(n_sequences, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.radians(rate_deg_s) / frame_rate_hz * np.arange(n_frames)
    slew = Rotation.from_rotvec((axis[:, None, :] * angle[None, :, None]).reshape(-1, 3))
    slew = slew.as_matrix().reshape(n_sequences, n_frames, 3, 3)
    att = np.einsum("sij,stkj->stik", start, slew)  # A_s0 · R(a, θ_t)ᵀ
    if jitter_arcsec > 0:
        jit = rng.normal(scale=jitter_arcsec * ARCSEC, size=(n_sequences * n_frames, 3))
        att = np.einsum(
            "stij,stjk->stik", Rotation.from_rotvec(jit).as_matrix().reshape(att.shape), att
        )
    return att


__all__ = ["slew_sequences"]
