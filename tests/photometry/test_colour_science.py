"""colour-science as an independent implementation of Planck's law (photometry/planck.py) and
of colorimetric integration (our synthetic photometry on CIE colour-matching functions).

colour's ``planck_law`` returns spectral radiance with its own (rounded) radiation constants;
given the exact CODATA 2018 c1 = 2πhc² and c2 = hc/k it must equal our exitance / π to float
rounding. Both evaluate 1/expm1(x), x = c2/(λT); a relative rounding δ of x changes the result
by ≈ x·δ, so the tolerance is 16 ε (1 + x_max): a few ulps of each product, amplified by x.
"""

import numpy as np
import pytest

import photometry as ph
from photometry.constants import BOLTZMANN, PLANCK, SPEED_OF_LIGHT

colour = pytest.importorskip("colour")


def test_spectral_exitance_matches_colour_planck_law():
    wl = np.linspace(200e-9, 2500e-9, 47)
    t = np.array([2000.0, 3500.0, 5772.0, 12000.0, 30000.0])
    c1 = 2 * np.pi * PLANCK * SPEED_OF_LIGHT**2
    c2 = PLANCK * SPEED_OF_LIGHT / BOLTZMANN
    theirs = np.pi * colour.colorimetry.planck_law(wl, t, c1=c1, c2=c2)  # shape (n_wl, n_t)
    ours = np.asarray(ph.spectral_exitance(wl[:, None], t[None, :]))
    x_max = c2 / (wl.min() * t.min())
    np.testing.assert_allclose(ours, theirs, rtol=16 * np.finfo(float).eps * (1 + x_max))


def test_blackbody_chromaticity_matches_colour_colorimetry():
    """Our synthetic photometry (``Passband.from_spectral_distribution`` on the CIE 1931 2°
    colour-matching functions, Gauss–Legendre on their pchip interpolant, Planck exitance)
    against colour's ``sd_to_XYZ`` (a 1 nm sum of its own black body, exact constants), as CIE
    xy chromaticities from 2000 K to 20000 K.

    The two integrate the same tabulated curves by different rules. Per band, their difference
    is bounded by the trapezoid error estimate h·Σ|Δ²f|/12 (f = x̄·B on the 1 nm knots), the
    same again for the pchip-versus-linear interpolation, and the rectangle sum's end terms
    h(f₀ + f_n)/2; x = X/(X + Y + Z) then moves by at most twice the largest relative bound.
    The bound ignores cancellation between intervals, so it is loose (≈ 6e-4 in xy); it still
    fails reading the curves as photon-counting (Δx ≈ 8e-3, tried).
    """
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    wl_nm = cmfs.wavelengths
    h = float(np.diff(wl_nm)[0])
    c1 = 2 * np.pi * PLANCK * SPEED_OF_LIGHT**2
    c2 = PLANCK * SPEED_OF_LIGHT / BOLTZMANN
    bands, peaks = [], []
    for i, name in enumerate(cmfs.labels):
        sd = colour.SpectralDistribution(cmfs.values[:, i], wl_nm, name=name)
        bands.append(ph.Passband.from_spectral_distribution(sd))
        peaks.append(cmfs.values[:, i].max())
    system = ph.photometric_system(bands)
    t = np.array([2000.0, 2856.0, 4000.0, 5772.0, 6500.0, 10000.0, 20000.0])
    m = np.asarray(ph.system_magnitudes(system, t))  # (T, 3)
    xyz = 10.0 ** (np.asarray(system.log_reference_flux) - 0.4 * m) * np.array(peaks)
    ours = xyz[:, :2] / xyz.sum(axis=1, keepdims=True)
    for k, temperature in enumerate(t):
        sd = colour.sd_blackbody(temperature, cmfs.shape, c1=c1, c2=c2)
        theirs = colour.XYZ_to_xy(colour.sd_to_XYZ(sd, cmfs, method="Integration", k=1))
        f = sd.values[:, None] * cmfs.values  # (n, 3) on the 1 nm knots
        second = np.abs(np.diff(f, n=2, axis=0)).sum(axis=0)
        bound = (2 * h * second / 12 + h * (np.abs(f[0]) + np.abs(f[-1])) / 2) / (h * f.sum(0))
        np.testing.assert_allclose(ours[k], theirs, rtol=0, atol=2 * bound.max())
