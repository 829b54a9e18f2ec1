"""Plain-numpy, sequential reference of the observation model (no sky index, no padding)."""

import numpy as np


def simulate_reference(vectors, magnitudes, curves, config, attitudes, rng):
    """Per scene: list of (catalogue index, u, v, m_obs) of detected stars."""
    grid = np.asarray(curves.magx)
    det, s_c, s_m, bias = (
        np.asarray(a)
        for a in (
            curves.detection,
            curves.centroid_sigma_px,
            curves.magnitude_sigma,
            curves.magnitude_bias,
        )
    )
    t = config.tan_half_fov
    out = []
    for a in attitudes:
        local = vectors @ np.asarray(a).T
        z = local[:, 2]
        inside = (z > 0) & (np.abs(local[:, 0]) <= t * z) & (np.abs(local[:, 1]) <= t * z)
        scene = []
        for i in np.flatnonzero(inside):
            magx = magnitudes[i] - config.m_offset
            if rng.uniform() >= np.interp(magx, grid, det):
                continue
            sc = np.interp(magx, grid, s_c) * config.pixel_pitch
            u = local[i, 0] / z[i] + rng.normal() * sc
            v = local[i, 1] / z[i] + rng.normal() * sc
            m = (
                magnitudes[i]
                + np.interp(magx, grid, bias)
                + rng.normal() * np.interp(magx, grid, s_m)
            )
            scene.append((i, u, v, m))
        out.append(scene)
    return out
