"""Observation curves measured on rendered frames (``startrack_jax.sensor.curves``)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate
from scipy.special import ndtr

from startrack_jax import observe as ob
from startrack_jax.presets import named_curves
from startrack_jax.sensor import curves as cv


@pytest.fixture(scope="module")
def measured():
    """4 magnitude bins × 98 stars (2 frames of 49 per bin): ~10 s on 2 cores."""
    s = cv.CurveSimulation(
        magx_min=0.0, magx_max=6.0, magx_step=2.0, stars_per_bin=98, frames_per_batch=8
    )
    return cv.image_curves(s, seed=3)


def test_detection_saturation_and_bias(measured):
    m = measured
    np.testing.assert_array_equal(m.magx, [0.0, 2.0, 4.0, 6.0])
    assert m.detection[0] == 1.0 and m.detection[1] == 1.0  # far above threshold
    assert m.detection[3] <= 0.05  # magx 6: ~1.2 mag below the 50 % point
    # linear regime (magx 2): B_ref is the mean window of a V = 0 star, so the bias is the
    # Jensen term −(2.5/ln 10)·var/2 (rel. window scatter ~5 % → ~1e-3 mag) ± 0.03/√98
    assert abs(m.magnitude_bias[1]) < 0.02
    # magx 0 saturates the central pixel (≈ 4.9e5 e⁻ > 135 ke⁻ full well): observed fainter
    assert m.magnitude_bias[0] > 0.2
    assert m.centroid_rms_px[1] < m.centroid_rms_px[2]  # fainter → noisier (SNR)


def test_observation_curves_apply_floors(measured):
    c = measured.observation_curves()
    assert isinstance(c, ob.ObservationCurves)
    p, sc, sm, b = (float(x) for x in c.at(jnp.asarray(2.0)))
    assert p == pytest.approx(measured.detection[1])
    assert sc == pytest.approx(math.hypot(measured.centroid_rms_px[1], 0.05))
    assert sm == pytest.approx(math.hypot(measured.magnitude_sd[1], 0.25))
    assert b == pytest.approx(measured.magnitude_bias[1])


def test_anchor_interpolation():
    m = cv.ImageCurves(
        np.array([3.0, 4.0, 5.0]),
        np.full(3, 10),
        np.array([10, 5, 0]),
        np.array([1.0, 0.5, 0.0]),
        np.zeros(3),
        np.ones(3),
        np.ones(3),
        np.zeros(3),
        1.0,
        cv.CurveSimulation(),
    )
    assert m.magx_at_detection(0.5) == pytest.approx(4.0)
    assert m.magx_at_detection(0.25) == pytest.approx(4.5)
    assert m.magx_at_detection(0.99) == pytest.approx(3.02)


def test_b_ref_matches_quadrature():
    """B_ref = N₀/e_per_ADU · (E_u Σ_{j=−1..1} f_j(u))², u ~ U(−½, ½) (separable, x ⟂ y);
    4096 Monte Carlo positions: the window fraction varies by ~10 %, so the mean is good to
    ~0.2 %: tolerance 1 %."""
    cam = cv.CurveSimulation().camera()
    b = cv.window_b_ref(cam, jax.random.PRNGKey(0))
    h, s = math.sqrt(0.7) / 2, 0.4065

    def frac(u):
        j = np.arange(-1, 2)
        return float(np.sum(ndtr((j + h - u) / s) - ndtr((j - h - u) / s)))

    mean, _ = integrate.quad(frac, -0.5, 0.5)
    want = float(cam.electrons_v0()[0]) * mean**2 / cam.electrons_per_adu
    assert b == pytest.approx(want, rel=0.01)


def test_named_curves_and_bad_settings():
    a = named_curves("analytic")
    assert float(a.at(jnp.asarray(4.886))[0]) == pytest.approx(0.5, abs=1e-3)
    with pytest.raises(ValueError, match="curve source"):
        named_curves("bogus")
    with pytest.raises(ValueError, match="frame"):
        cv.CurveSimulation(frame=20)
    with pytest.raises(ValueError, match="magx_max"):
        cv.CurveSimulation(magx_min=3.0, magx_max=2.0)
