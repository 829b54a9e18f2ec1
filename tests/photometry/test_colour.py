import jax
import jax.numpy as jnp
import numpy as np
import pytest

import photometry as ph

PAIRS = [("B", "V"), ("V", "I"), ("BT", "VT"), ("J", "H"), ("J", "Ks"), ("H", "Ks"), ("b", "r")]


@pytest.mark.parametrize("pair", PAIRS)
def test_round_trip_temperature(pair):
    # Issue 2: T(CI(T)) = T to 1e-8 relative over the clamp range.
    rel = ph.colour_temperature_relation(*pair)
    t = jnp.geomspace(2000.0, 30000.0, 101)
    back = rel.temperature(rel.colour(t))
    np.testing.assert_allclose(back, t, rtol=1e-8)


def test_clamp_interval_matches_thesis():
    # §7.2.5: B−V ∈ [−0.2357, +2.7028] ↔ 30000 K, 2000 K. Curve transcription and the Vega
    # version move B−V by a few mmag (issue 2); 0.005 mag allowed.
    ci = np.asarray(ph.colour_index(jnp.array([30000.0, 2000.0]), "B", "V"))
    np.testing.assert_allclose(ci, [-0.2357, 2.7028], atol=0.005)


def test_out_of_range_colours_clamp_or_nan():
    lo_hi = ph.colour_index(jnp.array([30000.0, 2000.0]), "B", "V")
    t = ph.temperature_from_colour(jnp.array([-1.0, 5.0, jnp.nan]), "B", "V")
    np.testing.assert_allclose(t[:2], [30000.0, 2000.0], rtol=1e-10)
    assert np.isnan(t[2])
    t = ph.temperature_from_colour(
        jnp.array([-1.0, 5.0, float(lo_hi[0]) + 0.01]), "B", "V", clamp=False
    )
    assert np.isnan(t[0]) and np.isnan(t[1]) and np.isfinite(t[2])


def test_custom_limits_and_invalid_limits():
    t = ph.temperature_from_colour(jnp.array([-1.0]), "B", "V", t_min=500.0, t_max=100000.0)
    np.testing.assert_allclose(t, [100000.0], rtol=1e-10)
    with pytest.raises(ValueError, match="t_min"):
        ph.colour_temperature_relation("B", "V", 3000.0, 2000.0)


def test_non_monotonic_colour_is_refused():
    v = ph.passband("V")
    twin = ph.Passband(v.wavelength, v.response, "V2")  # the same curve: CI(T) ≡ 0
    system = ph.photometric_system([v, twin])
    with pytest.raises(ValueError, match="not monotonic"):
        ph.colour_temperature_relation("V", "V2", system=system)


def test_inverse_gradient_is_reciprocal_of_forward_gradient():
    # Implicit differentiation through the root find: dT/dCI = 1 / (dCI/dT).
    rel = ph.colour_temperature_relation("B", "V")
    ci0 = 0.65
    dt_dci = jax.grad(lambda c: rel.temperature(c))(ci0)
    t0 = rel.temperature(ci0)
    dci_dt = jax.grad(lambda t: rel.colour(t))(t0)
    np.testing.assert_allclose(dt_dci * dci_dt, 1.0, rtol=1e-8)
    h = 1e-5
    fd = (rel.temperature(ci0 + h) - rel.temperature(ci0 - h)) / (2 * h)
    np.testing.assert_allclose(dt_dci, fd, rtol=1e-6)


def test_discrimination_power_matches_finite_difference():
    t = jnp.array([3500.0, 6000.0, 15000.0])
    d = ph.discrimination_power(t, "B", "V")
    u, h = 1.0 / t, 1e-9
    fd = (ph.colour_index(1 / (u + h), "B", "V") - ph.colour_index(1 / (u - h), "B", "V")) / (2 * h)
    np.testing.assert_allclose(d, fd, rtol=1e-6)


def test_ranking_orders_by_power_and_uses_sigma():
    ranks = ph.rank_colour_indices(("B", "V", "I"))
    assert [r.bands for r in ranks][0] == ("B", "I")
    assert all(a.merit >= b.merit for a, b in zip(ranks, ranks[1:], strict=False))
    # §3.6.6: b−g and g−r beat b−r only if measured with < half its noise.
    noisy = ph.rank_colour_indices(
        ("b", "g", "r"), sigma={("b", "r"): 0.1, ("b", "g"): 0.04, ("g", "r"): 0.04}
    )
    assert noisy[0].bands != ("b", "r")
    with pytest.raises(ValueError, match="sigma"):
        ph.rank_colour_indices(("b", "g", "r"), sigma={("b", "r"): 0.1})


def test_dilution_factor_round_trip():
    # C·M_BB(T) seen through V must give back the star's magnitude (Eq. 7.9 inverted).
    t = ph.temperature_from_colour(0.65, "B", "V")
    c = ph.dilution_factor(-26.75, "V", t)
    m_bb = ph.blackbody_magnitudes(t, ("V",))[0]
    np.testing.assert_allclose(m_bb - 2.5 * np.log10(c), -26.75, atol=1e-10)
    # Table 7.1: the Sun's C = 2.42e-5 with the thesis' curves; ours within 5 %.
    np.testing.assert_allclose(c, 2.42e-5, rtol=0.05)
