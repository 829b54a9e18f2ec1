"""astropy Quantities and SkyCoords at the public edges: converted, or refused by name.

Plain floats and arrays must behave exactly as before, so each Quantity result is compared with
the same call in SI numbers. The only difference allowed is the rounding of astropy's unit scale
(one multiplication, ≤ 1 ulp of the input, so rtol = 4 ε after the few operations that follow).
"""

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import SkyCoord

import bound
import photometry as ph
from photometry.units import value_in

RTOL = 4 * np.finfo(float).eps


def test_plain_values_pass_through_untouched():
    x = np.array([1.0, 2.0])
    assert value_in(x, "m", "x") is x and value_in(3.0, "K", "t") == 3.0


def test_passband_from_table_reads_nanometres_as_nanometres():
    wl_nm = np.linspace(400.0, 700.0, 31)
    r = np.exp(-0.5 * ((wl_nm - 550.0) / 40.0) ** 2)
    in_nm = ph.passband_from_table(wl_nm * u.nm, r * 100 * u.percent, name="g")
    in_m = ph.passband_from_table(wl_nm * 1e-9, r, name="g")
    np.testing.assert_allclose(in_nm.wavelength, in_m.wavelength, rtol=RTOL)
    np.testing.assert_allclose(in_nm.response, in_m.response, rtol=RTOL)
    m = ph.blackbody_magnitudes(np.array([4000.0, 9000.0]), (in_nm,))
    assert np.isfinite(m).all()  # was NaN: 400 "m" bands see no black-body flux


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: ph.passband_from_table([1, 2] * u.K, [1, 1]), "wavelength"),
        (lambda: ph.passband_from_table([1, 2] * u.nm, [1, 1] * u.m), "response"),
        (lambda: ph.blackbody_magnitudes(5 * u.m, ("V",)), "temperature"),
        (lambda: ph.spectral_exitance(500 * u.s, 5000.0), "wavelength"),
        (lambda: bound.centroid_fisher(5000.0, 1e-9, 10 * u.kg, 1.0), "diameter"),
        (lambda: ph.dilution_factor(3.0 * u.m, "V", 5000.0), "magnitude"),
    ],
)
def test_wrong_physical_type_is_refused_by_name(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_temperatures_wavelengths_and_tracker_quantities_convert():
    t = np.array([3500.0, 5772.0, 20000.0])
    np.testing.assert_allclose(
        ph.blackbody_magnitudes(t * u.K, ("B", "V")),
        ph.blackbody_magnitudes(t, ("B", "V")),
        rtol=RTOL,
    )
    celsius = (t - 273.15) * u.deg_C
    np.testing.assert_allclose(
        ph.colour_index(celsius, "B", "V"), ph.colour_index(t, "B", "V"), atol=1e-9
    )  # °C offset rounding
    wl = np.array([450e-9, 650e-9])
    np.testing.assert_allclose(
        ph.spectral_exitance(wl * 1e9 * u.nm, 5000 * u.K),
        ph.spectral_exitance(wl, 5000.0),
        rtol=RTOL * 8,
    )
    band = ph.passband("V")
    np.testing.assert_allclose(band(wl * 1e6 * u.um), band(wl), rtol=RTOL)
    f_si = bound.centroid_fisher(t, 1e-9, 0.05, 0.2)
    f_q = bound.centroid_fisher(t * u.K, 1e-9, 5 * u.cm, 200 * u.ms)
    np.testing.assert_allclose(f_q, f_si, rtol=RTOL * 8)  # D⁴ t: rounding of 4 scale products
    qe = ph.layer_quantum_efficiency(wl * 1e9 * u.nm, [0.0, 400.0, 1300.0, 5000.0] * u.nm)
    np.testing.assert_allclose(qe, ph.layer_quantum_efficiency(wl), rtol=1e-13)


def _sky(n=4000, seed=2):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v, rng.uniform(1.0, 5.0, n)


def test_fov_bound_takes_skycoords_and_angle_quantities():
    v, f = _sky()
    ra, dec = np.array([0.3, 2.0]), np.array([-0.4, 1.1])
    theta, count = bound.fov_bound(v, f, (ra, dec), fov=np.deg2rad(12.0))
    c = SkyCoord(ra=ra * u.rad, dec=dec * u.rad)
    theta_c, count_c = bound.fov_bound(v, f, c, fov=12 * u.deg)
    np.testing.assert_array_equal(count_c, count)
    np.testing.assert_allclose(theta_c, theta, rtol=1e-12)  # deg→rad of the FOV: 1 ulp
    # the bug of issue 14: SkyCoord.ra/.dec in degrees, now converted instead of read as rad
    theta_q, count_q = bound.fov_bound(v, f, (c.ra, c.dec), fov=12 * u.deg)
    np.testing.assert_array_equal(count_q, count)
    # star positions as a SkyCoord in another frame: transformed to ICRS first
    stars = SkyCoord(
        x=v[:, 0], y=v[:, 1], z=v[:, 2], representation_type="cartesian", frame="icrs"
    ).galactic
    theta_s, count_s = bound.fov_bound(stars, f, c, fov=12 * u.deg)
    np.testing.assert_array_equal(count_s, count)
    np.testing.assert_allclose(theta_s, theta, rtol=1e-9)  # frame round trip: ~1e-15 rad


def test_fov_in_degrees_by_mistake_is_refused():
    v, f = _sky(50)
    with pytest.raises(ValueError, match="degrees"):
        bound.fov_bound(v, f, (0.0, 0.0), fov=20.0)
    with pytest.raises(ValueError, match="fov"):
        bound.fov_bound(v, f, (0.0, 0.0), fov=20 * u.m)


def test_bound_functions_take_quantities():
    v, f = _sky(200)
    t = np.full(200, 6000.0)
    c = np.full(200, 1e-9)
    g = bound.g_constant(v, t * u.K, c)
    np.testing.assert_allclose(g, bound.g_constant(v, t, c), rtol=RTOL)
    np.testing.assert_allclose(
        bound.theta_from_g(g, 50 * u.mm, 0.2 * u.s), bound.theta_from_g(g, 0.05, 0.2), rtol=RTOL * 4
    )
    per_arcsec2 = (f / u.rad**2).to(1 / u.arcsec**2)
    np.testing.assert_allclose(
        bound.attitude_fisher(v, per_arcsec2), bound.attitude_fisher(v, f), rtol=1e-13
    )
