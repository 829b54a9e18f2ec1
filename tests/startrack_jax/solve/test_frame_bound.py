"""The frame's own bound: its gain and PSF estimates on a synthetic frame of known gain and
PSF, and the bound on a real frame."""

import numpy as np
import pytest

from startrack_jax.solve import extract_real_stars, solve_stars
from startrack_jax.solve.extraction import background_mesh
from startrack_jax.solve.frame_bound import frame_bound, local_background, psf_sigma

from .conftest import REFERENCE


def _synthetic(gain=5.0, sky_e=400.0, sigma=0.9, seed=0):
    rng = np.random.default_rng(seed)
    h, w = 256, 320
    yy, xx = np.mgrid[0:h, 0:w]
    xy = rng.uniform(20, [w - 20, h - 20], (25, 2))
    e = np.full((h, w), sky_e)
    for x, y in xy:
        e += (
            3e4 / (2 * np.pi * sigma**2) * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))
        )
    return gain * rng.poisson(e).astype(float), xy


def test_gain_and_psf_recovered():
    # Tolerances: 5 % on g (the quantile σ estimate over 80 cells of 256 samples scatters by
    # ≈ 1 %, squared 2 %) and on σ_PSF (pixel sampling of a 0.9 px Gaussian; 25 stars).
    img, xy = _synthetic()
    mu, sig = background_mesh(img.astype(np.float32))
    g = float(np.median(sig)) ** 2 / float(np.median(mu))
    assert g == pytest.approx(5.0, rel=0.05)
    s = psf_sigma(img, xy, local_background(img, xy))
    assert s == pytest.approx(0.9, rel=0.05)


def test_bound_on_a_real_frame(frames, fov_databases):
    name = sorted(REFERENCE)[2]
    f = frames[name]
    stars = extract_real_stars(f.pixels, f.saturation)
    sol = solve_stars(stars, 1024, 768, fov_databases)
    b = frame_bound(f.pixels, sol, stars)
    assert len(b.crb_arcsec) == sol.n_matches
    assert np.all(np.isfinite(b.crb_arcsec)) and np.all(b.crb_arcsec > 0)
    assert 0 < b.attitude_bound_arcsec < b.attitude_fit_arcsec * 10
    # brighter stars have smaller bounds (CRB ∝ 1/√N at fixed background, roughly)
    order = np.argsort(b.flux_e)
    assert b.crb_arcsec[order[-1]] < b.crb_arcsec[order[0]]
