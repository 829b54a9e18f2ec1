"""The simulated §3.6 night test on a small sub-frame around Deneb."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from startrack_jax.catalog import load_hipparcos2
from startrack_jax.sensor import foveon_camera, night_test, pointing_attitude, project


def test_pointing_attitude_orientation():
    cam = foveon_camera(nx=301, ny=201)
    att = pointing_attitude(305.0, 40.0)
    d = math.radians(40.0)

    def vec(ra, dec):
        a, e = math.radians(ra), math.radians(dec)
        return [math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]

    x, y, front = (
        np.asarray(q)
        for q in project(
            cam,
            jnp.asarray([vec(305.0, 40.0), vec(305.1, 40.0), vec(305.0, 40.1)]),
            jnp.asarray(att),
        )
    )
    assert front.all()
    assert (x[0], y[0]) == pytest.approx((150.0, 100.0), abs=1e-9)  # boresight: the centre
    scale = 35e-3 / 7.8e-6 * math.radians(0.1)
    assert x[1] - 150 == pytest.approx(scale * math.cos(d), rel=1e-3)  # east → +x
    assert y[2] - 100 == pytest.approx(scale, rel=1e-3)  # north → +y
    np.testing.assert_allclose(att @ att.T, np.eye(3), atol=1e-14)


def test_night_test_small_frame():
    hip = load_hipparcos2()
    deneb = int(np.flatnonzero(hip.ids == 102098)[0])
    ra, dec = math.degrees(hip.ra[deneb]), math.degrees(hip.dec[deneb])
    cam = foveon_camera(nx=160, ny=140)
    res = night_test(
        cam,
        hip,
        {"Deneb": 102098},
        pointing_attitude(ra, dec),
        jax.random.PRNGKey(0),
        n_frames=2,
        magnitude_limit=7.0,
        jitter_px=2.0,
        extinction_sigma_mag=0.0,
    )
    assert res.found[0] == 2
    (t3,), (t4,) = res.table_3_3(), res.table_3_4()
    for plane in "bgr":
        assert 3 <= t3[f"n_{plane} mean"] <= 200  # the §3.6.3 accepted cluster sizes
        # the cluster holds part of the light: instrumental magnitude fainter than the
        # total-light zero point gives, but by less than 1 mag for a bright star
        assert -0.3 < t4[plane] - res.v_mag[0] < 1.0
    # no chromatic aberration in the model: inter-band x differences are noise only
    assert abs(t3["dx b-r mean"]) < 0.2
    assert t4["V"] == pytest.approx(1.2567, abs=1e-3)
    assert np.all(res.b_ref > 0)
    # §3.6.7's light capture: a bright star's cluster holds most of its light and never more
    # than all of it (shot noise on ~2.5e5 e⁻ and the background fit aside: 2 %); a unit slip
    # (ADU against 16-bit units: a factor 16) would put it far outside
    assert np.all((res.captured > 0.5) & (res.captured <= 1.02))


def test_night_test_refuses_missing_star():
    hip = load_hipparcos2()
    cam = foveon_camera(nx=64, ny=64)
    with pytest.raises(ValueError, match="not in the rendered field"):
        night_test(
            cam,
            hip,
            {"Deneb": 102098},
            pointing_attitude(0.0, -60.0),
            jax.random.PRNGKey(0),
            n_frames=2,
        )
