"""User bands: Passband objects and names alike, register_band, and speclite / synphot /
colour-science passbands checked against those libraries' own photometry.

Where two codes integrate the same tabulated response, the difference that is allowed comes
from one stated source: speclite and synphot interpolate the response *linearly* between its
knots, we interpolate with pchip. ``_interp_gap`` measures that gap independently (scipy's pchip
against numpy's linear interpolant, on a 0.1 Å grid) as a relative change of the integral; the
tolerance is twice it (the second factor covers the same-order trapezoid error of their
integrators on their grids).
"""

import astropy.units as u
import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

import photometry as ph

LOG = 2.5 / np.log(10)  # d(mag) / d(ln flux)


def _interp_gap(knots, values, weight):
    """∫ |pchip − linear| w dλ / ∫ linear · w dλ on a 0.1 Å grid (knots [m])."""
    grid = np.arange(knots[0], knots[-1], 1e-11)
    lin = np.interp(grid, knots, values)
    gap = np.abs(PchipInterpolator(knots, values)(grid) - lin)
    return np.trapezoid(gap * weight(grid), grid) / np.trapezoid(lin * weight(grid), grid)


def _gaussian_band(name, centre_nm, width_nm):
    wl = np.linspace(centre_nm - 4 * width_nm, centre_nm + 4 * width_nm, 41)
    return ph.passband_from_table(
        wl * u.nm, np.exp(-0.5 * ((wl - centre_nm) / width_nm) ** 2), name=name
    )


def test_colour_functions_take_passbands_and_names_alike():
    b, v = ph.passband("B"), ph.passband("V")
    t = np.array([3500.0, 6000.0, 15000.0])
    ref = ph.colour_index(t, "B", "V")
    np.testing.assert_array_equal(ph.colour_index(t, b, v), ref)
    np.testing.assert_array_equal(ph.colour_index(t, "B", v), ref)  # mixed
    np.testing.assert_array_equal(
        ph.blackbody_magnitudes(t, [b, "V"]), ph.blackbody_magnitudes(t, ("B", "V"))
    )
    np.testing.assert_allclose(ph.temperature_from_colour(ref, b, v), t, rtol=1e-10)
    mine = _gaussian_band("mine", 800.0, 40.0)
    ranked = ph.rank_colour_indices([b, "V", mine])
    assert {r.bands for r in ranked} == {("B", "V"), ("B", "mine"), ("V", "mine")}
    by_name = {r.bands: r.mean_power for r in ph.rank_colour_indices(("B", "V"))}
    assert by_name[("B", "V")] == pytest.approx(
        next(r.mean_power for r in ranked if r.bands == ("B", "V")), rel=1e-12
    )


def test_register_band_makes_a_camera_one_line():
    camera = {"cam_b": _gaussian_band("x", 460.0, 30.0), "cam_r": _gaussian_band("y", 640.0, 30.0)}
    try:
        assert ph.register_bands(camera, {"cam_b": 0.0}) == ("cam_b", "cam_r")
        assert "cam_b" in ph.band_names() and ph.vega_magnitude("cam_b") == 0.0
        t = np.array([4000.0, 10000.0])
        np.testing.assert_array_equal(
            ph.colour_index(t, "cam_b", "cam_r"),
            ph.colour_index(t, ph.passband("cam_b"), ph.passband("cam_r")),
        )
        with pytest.raises(ValueError, match="already registered"):
            ph.register_band("V", camera["cam_b"])
        before = ph.colour_index(t, "cam_b", "cam_r")
        ph.register_band("cam_r", _gaussian_band("z", 700.0, 30.0), replace=True)
        assert not np.allclose(ph.colour_index(t, "cam_b", "cam_r"), before)  # cache renewed
    finally:
        for name in ("cam_b", "cam_r"):
            ph.unregister_band(name)
    with pytest.raises(ValueError, match="unknown band"):
        ph.passband("cam_b")


def test_speclite_filter_matches_speclite_magnitudes():
    filters = pytest.importorskip("speclite.filters")
    response = filters.load_filter("sdss2010-r")
    band = ph.Passband.from_speclite(response)
    assert band.name == "sdss2010-r"
    sun, vega = ph.reference_spectrum("sun"), ph.reference_spectrum("vega")
    flam = u.erg / (u.s * u.cm**2 * u.AA)

    def maggies(s):
        wl, fl = np.asarray(s.wavelength) * 1e10, np.asarray(s.flux) / 1e7  # Å, FLAM
        keep = (wl > response.wavelength[0] - 50) & (wl < response.wavelength[-1] + 50)
        return response.get_ab_maggies(fl[keep] * flam, wl[keep] * u.AA)

    # m_AB(sun) − m_AB(vega) is the Sun's magnitude on a Vega system with m_Vega = 0
    theirs = -2.5 * np.log10(maggies(sun) / maggies(vega))
    ours = float(ph.spectrum_magnitudes(sun, [band], {band.name: 0.0})[0])
    knots, photon = response.wavelength * 1e-10, response.response
    gap = sum(
        _interp_gap(knots, photon, lambda w, s=s: np.interp(w, s.wavelength, s.flux) * w)
        for s in (sun, vega)
    )
    assert abs(ours - theirs) <= 2 * LOG * gap
    np.testing.assert_allclose(
        float(band.pivot_wavelength()) * 1e10, _pivot_numpy(knots, photon) * 1e10, rtol=2 * gap
    )


def _pivot_numpy(knots, photon):
    grid = np.arange(knots[0], knots[-1], 1e-11)
    r = np.interp(grid, knots, photon)
    return np.sqrt(np.trapezoid(r * grid, grid) / np.trapezoid(r / grid, grid))


def test_synphot_bandpass_matches_synphot_pivot_wavelength():
    synphot = pytest.importorskip("synphot")
    wl_aa = np.linspace(4800.0, 6600.0, 61)
    throughput = np.exp(-0.5 * ((wl_aa - 5500.0) / 300.0) ** 2)
    bp = synphot.SpectralElement(synphot.Empirical1D, points=wl_aa, lookup_table=throughput)
    band = ph.Passband.from_synphot(bp, name="gauss")
    theirs = bp.pivot().to_value(u.m)
    knots = wl_aa * 1e-10
    # λ_p² = N / D: the relative gap of each integral, halved for the square root, summed
    gap = 0.5 * (
        _interp_gap(knots, throughput, lambda w: w)
        + _interp_gap(knots, throughput, lambda w: 1 / w)
    )
    np.testing.assert_allclose(float(band.pivot_wavelength()), theirs, rtol=2 * gap)


def test_spectral_distributions_in_and_out():
    colour = pytest.importorskip("colour")
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    ybar = cmfs.signals["y_bar"]
    band = ph.Passband.from_spectral_distribution(colour.SpectralDistribution(ybar, name="ybar"))
    assert band.name == "ybar" and float(np.max(band.response)) == 1.0
    back = band.to_spectral_distribution()
    np.testing.assert_allclose(back.values, ybar.values / ybar.values.max(), rtol=1e-15)
    np.testing.assert_allclose(back.wavelengths, ybar.wavelengths, rtol=1e-15)


def test_missing_optional_package_is_a_clear_import_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "synphot", None)  # import synphot → ImportError
    with pytest.raises(ImportError, match="pip install synphot"):
        ph.Passband.from_synphot(object())
