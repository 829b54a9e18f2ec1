import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import bound
import photometry as ph
from photometry.constants import PLANCK, SPEED_OF_LIGHT


@pytest.mark.parametrize("t", [2000.0, 5772.0, 13231.0, 30000.0])
def test_closed_form_equals_numeric_integral_of_blackbody(t):
    # Eq. 7.19 against Eq. 7.17 integrated numerically (scipy quad in x = hc/λkT, where the
    # integrand is smooth): agreement to 1e-6 relative (issue 5).
    c, d, texp = 3e-17, 1.0, 1.0
    closed = float(bound.centroid_fisher(t, c, d, texp))
    wl = lambda x: PLANCK * SPEED_OF_LIGHT / (x * 1.380649e-23 * t)  # noqa: E731

    def integrand(x):
        lam = wl(x)
        e = c * float(ph.spectral_exitance(lam, t))
        return e / lam * lam / x  # dλ = −λ/x dx

    val, _ = quad(integrand, 1e-6, 80.0, epsabs=0, epsrel=1e-11, limit=200)
    numeric = np.pi**3 * d**4 * texp / (4 * PLANCK * SPEED_OF_LIGHT) * val
    np.testing.assert_allclose(closed, numeric, rtol=1e-6)


def test_tabulated_spectrum_integration_converges_to_closed_form():
    t, c = 9000.0, 1e-16
    wl = np.geomspace(50e-9, 500e-6, 200_000)
    e = c * np.asarray(ph.spectral_exitance(wl, t))
    numeric = float(bound.centroid_fisher_spectrum(wl, e, 0.5, 2.0))
    np.testing.assert_allclose(numeric, float(bound.centroid_fisher(t, c, 0.5, 2.0)), rtol=1e-6)


def test_scaling_with_diameter_and_exposure():
    f1 = bound.centroid_fisher(6000.0, 1e-18, 1.0, 1.0)
    np.testing.assert_allclose(bound.centroid_fisher(6000.0, 1e-18, 0.1, 0.01), f1 * 1e-4 * 1e-2)


def test_expected_photons_closed_form():
    # ι = ∫ C t πD²/4 · photon_exitance dλ; numeric check on a fine log grid.
    t, c, d, texp = 4000.0, 2e-20, 0.3, 0.5
    wl = np.geomspace(30e-9, 0.1, 400_000)  # the λ⁻³ tail beyond 1 mm would be ~1e-6
    n = np.trapezoid(c * texp * np.pi * d**2 / 4 * np.asarray(ph.photon_exitance(wl, t)), wl)
    np.testing.assert_allclose(float(bound.expected_photons(t, c, d, texp)), n, rtol=1e-6)


def test_band_limited_information_is_a_fraction_and_matches_numeric():
    band = ph.passband("V")
    t, c = 6000.0, 1e-18
    fb = float(bound.centroid_fisher_band(t, c, 1.0, 1.0, band))
    full = float(bound.centroid_fisher(t, c, 1.0, 1.0))
    assert 0 < fb < full
    wl = np.linspace(float(band.wavelength[0]), float(band.wavelength[-1]), 200_001)
    q = np.asarray(band.photon_response(wl))
    e = c * np.asarray(ph.spectral_exitance(wl, t))
    np.testing.assert_allclose(
        fb, float(bound.centroid_fisher_spectrum(wl, e, 1.0, 1.0, q)), rtol=1e-7
    )


def test_fisher_is_differentiable():
    g = jax.grad(lambda t: bound.centroid_fisher(t, 1e-18, 1.0, 1.0))(5000.0)
    np.testing.assert_allclose(g, 5 * bound.centroid_fisher(5000.0, 1e-18, 1.0, 1.0) / 5000.0)
    assert jnp.isfinite(g)
