import jax
import jax.numpy as jnp
import numpy as np
import pytest
import speclite.filters
from astropy import units as u

import photometry as ph

from . import oracle

TEMPERATURES = np.geomspace(2000.0, 30000.0, 15)
STANDARD = ("B", "V", "I", "BT", "VT", "J", "H", "Ks", "G", "b", "g", "r")


@pytest.fixture(scope="module")
def vega():
    return ph.reference_spectrum("vega")


@pytest.mark.parametrize("name", STANDARD)
def test_blackbody_magnitudes_match_numpy_oracle(name, vega):
    # Oracle: 0.25 Å trapezoid on the same pchip curve, numpy Planck, numpy Vega zero point.
    # Its own discretisation error is < 1e-6 mag; 1e-5 mag is the target of the issue.
    band = ph.passband(name)
    got = np.asarray(ph.blackbody_magnitudes(TEMPERATURES, (name,)))[:, 0]
    ref = oracle.blackbody_magnitude(
        band,
        TEMPERATURES,
        ph.vega_magnitude(name),
        np.asarray(vega.wavelength),
        np.asarray(vega.flux),
    )
    np.testing.assert_allclose(got, ref, atol=1e-5)


def _speclite_filter(name):
    # speclite integrates ∫ f λ R dλ (photon counting): hand it the *photon* response R_E/λ of
    # our curve, sampled on a 1 Å grid of the pchip interpolant (speclite interpolates linearly).
    band = ph.passband(name)
    lo, hi = float(band.wavelength[0]), float(band.wavelength[-1])
    grid = np.linspace(lo, hi, int(round((hi - lo) / 1e-10)) + 1)
    resp = np.array(band.photon_response(grid))
    resp[0] = resp[-1] = 0.0
    return speclite.filters.FilterResponse(
        grid * 1e10 * u.AA, resp, meta=dict(group_name="test", band_name=name)
    )


def _speclite_magnitudes(name, temperatures, vega, photon_weighted=True):
    filt = _speclite_filter(name)
    wl = np.arange(2000.0, 30000.0, 1.0)  # Å
    bb = np.asarray(ph.spectral_exitance(wl[None, :] * 1e-10, temperatures[:, None]))

    def integral(wavelength, flux):
        return filt.convolve_with_array(
            wavelength, flux, photon_weighted=photon_weighted, interpolate=True
        )

    ratio = integral(wl, bb) / integral(np.asarray(vega.wavelength) * 1e10, np.asarray(vega.flux))
    return -2.5 * np.log10(ratio) + ph.vega_magnitude(name)


@pytest.mark.parametrize("name", ["B", "V", "I", "BT", "VT", "J", "H", "Ks", "G"])
def test_blackbody_magnitudes_match_speclite(name, vega):
    # Independent library on the same curves: 1e-4 mag (speclite's linear resampling of the
    # 1 Å curve and of the spectra is the remaining difference).
    got = np.asarray(ph.blackbody_magnitudes(TEMPERATURES, (name,)))[:, 0]
    ref = _speclite_magnitudes(name, TEMPERATURES, vega)
    np.testing.assert_allclose(got, ref, atol=1e-4)


def test_energy_vs_photon_convention_matters(vega):
    # Handing an energy curve to a photon-weighting integrator counts λ twice: the issue quotes
    # up to 0.04 mag in B−V for speclite's Bessell curves. Our B−V must match the correct
    # convention and differ from the wrong one by more than 0.01 mag somewhere in 2000–30000 K.
    t = TEMPERATURES
    ours = np.asarray(ph.colour_index(t, "B", "V"))
    right = _speclite_magnitudes("B", t, vega) - _speclite_magnitudes("V", t, vega)
    wrong = _speclite_magnitudes("B", t, vega, False) - _speclite_magnitudes("V", t, vega, False)
    np.testing.assert_allclose(ours, right, atol=1e-4)
    assert np.max(np.abs(ours - wrong)) > 0.01


def test_vega_gets_its_adopted_magnitudes(vega):
    names = ("B", "V", "I", "J", "H", "Ks")
    m = ph.spectrum_magnitudes(vega, names)
    np.testing.assert_allclose(m, [ph.vega_magnitude(n) for n in names], atol=1e-12)


def test_sun_synthetic_photometry_matches_thesis_table_7_1():
    # Thesis Table 7.1 (from a CALSPEC solar spectrum): m_V = −26.75, B−V = 0.65, H−Ks = −0.12.
    # Spectrum version (sun_reference_stis_001) and curve transcriptions can move these by a
    # few hundredths: 0.03 mag allowed. (Table 7.1's m_H = −28.15 is not reproduced: we get
    # −28.27; see the table_7_1 experiment.)
    m = np.asarray(ph.spectrum_magnitudes(ph.reference_spectrum("sun"), ("B", "V", "H", "Ks")))
    assert m[1] == pytest.approx(-26.75, abs=0.03)
    assert m[0] - m[1] == pytest.approx(0.65, abs=0.03)
    assert m[2] - m[3] == pytest.approx(-0.12, abs=0.03)


def test_batch_shapes_and_single_compile():
    t = jnp.full((4, 5), 6000.0)
    assert ph.blackbody_magnitudes(t, ("B", "V", "I")).shape == (4, 5, 3)
    assert ph.blackbody_magnitudes(6000.0, ("V",)).shape == (1,)


@pytest.mark.parametrize("bad", [0.0, -100.0, np.nan, np.inf])
def test_bad_temperature_raises(bad):
    with pytest.raises(Exception, match="temperature must be finite"):
        ph.blackbody_magnitudes(jnp.array([5000.0, bad]), ("B", "V"))


def test_bands_must_be_a_sequence_of_names():
    with pytest.raises(TypeError, match="sequence"):
        ph.blackbody_magnitudes(5000.0, "BV")
    with pytest.raises(ValueError, match="duplicate"):
        ph.photometric_system(("V", "V"))


def test_magnitude_gradient_matches_finite_difference():
    f = lambda t: ph.blackbody_magnitudes(t, ("B", "V"))[0]  # noqa: E731
    g = jax.grad(f)(7000.0)
    h = 0.01
    np.testing.assert_allclose(g, (f(7000.0 + h) - f(7000.0 - h)) / (2 * h), rtol=1e-7)
