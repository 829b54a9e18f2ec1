"""Renderer tests: PSF integrals against closed forms and a scipy double-integral oracle, noise
statistics against the camera parameters, the ADC, gradients, vmap, bad input.

Reference values come from independent computations (scipy.special.ndtr / scipy.integrate,
numpy sums, published photometry); statistical tolerances are stated where they are used.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate
from scipy.special import ndtr

from startrack_jax.sensor import camera as cm
from startrack_jax.sensor import fixed_pattern as fp
from startrack_jax.sensor import rendering as rd


@pytest.fixture(scope="module")
def cam():
    """A small §4.4 camera (64 × 48 px keeps every test fast)."""
    return cm.star1000_camera(nx=64, ny=48)


def _replace(camera, **kw):
    return dataclasses.replace(camera, **kw)


def _axis_fractions(first, centre, sigma, fill, size):
    """Independent numpy/scipy: light fraction on the active width of each pixel."""
    h = math.sqrt(fill) / 2
    j = first + np.arange(size)
    return ndtr((j + h - centre) / sigma) - ndtr((j - h - centre) / sigma)


def test_stamp_equals_separable_ndtr_product(cam):
    x, y, n_e = np.array([10.3, 30.71]), np.array([20.45, 12.02]), np.array([1e4, 3e5])
    stamps, r0, c0 = rd.star_stamps(cam, jnp.asarray(x), jnp.asarray(y), jnp.asarray(n_e)[None])
    for k in range(2):
        fx = _axis_fractions(int(c0[k]), x[k], 0.4065, 0.7, cam.stamp)
        fy = _axis_fractions(int(r0[k]), y[k], 0.4065, 0.7, cam.stamp)
        np.testing.assert_allclose(
            np.asarray(stamps[0, k]), n_e[k] * np.outer(fy, fx), rtol=1e-12, atol=1e-9
        )
        assert int(c0[k]) == round(x[k]) - cam.stamp // 2


def test_pixel_values_match_double_integral(cam):
    """erf differences vs scipy dblquad of the 2-D Gaussian over the active square."""
    x0, y0, s = 20.37, 15.81, 0.4065
    h = math.sqrt(0.7) / 2
    img = np.asarray(
        rd.expected_image_pixels(cam, jnp.array([x0]), jnp.array([y0]), jnp.array([[1.0]]))
    )[0]

    def psf(yy, xx):
        return math.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / (2 * s * s)) / (2 * math.pi * s * s)

    for i, j in [(16, 20), (15, 21), (16, 21), (17, 19), (14, 20)]:
        ref, _ = integrate.dblquad(psf, j - h, j + h, i - h, i + h, epsabs=1e-14, epsrel=1e-11)
        # quadrature error ~1e-11 relative; the erf (ndtr) differences are exact to ~1e-15
        assert img[i, j] == pytest.approx(ref, rel=1e-8, abs=1e-14)


def test_flux_conservation_fill_one_closed_form(cam):
    """fill = 1: the stamp sum telescopes to N [Φ(b − x) − Φ(a − x)]_x [·]_y exactly."""
    c = _replace(cam, fill_factor=1.0)
    x, y = 30.2, 22.9
    stamps, r0, c0 = rd.star_stamps(c, jnp.array([x]), jnp.array([y]), jnp.array([[5e4]]))
    s, half = 0.4065, c.stamp // 2

    def frac(first, centre):
        return ndtr((first + c.stamp - 0.5 - centre) / s) - ndtr((first - 0.5 - centre) / s)

    want = 5e4 * frac(round(x) - half, x) * frac(round(y) - half, y)
    assert float(jnp.sum(stamps)) == pytest.approx(want, rel=1e-12)


def test_flux_conservation_fill_factor(cam):
    """σ = 1 px: Σ_j over a wide stamp of the active-width fractions = √fill × (stamp
    fraction) up to the aliasing ripple ~exp(−2π²σ²) ≈ 3e-9; the stamp (±7σ) holds all but
    ~1e-12 of the light. So the sum is N · fill to 1e-7."""
    c = _replace(cam, psf_sigma_px=jnp.array([1.0]), stamp=15)
    stamps, _, _ = rd.star_stamps(c, jnp.array([31.37]), jnp.array([20.61]), jnp.array([[1e5]]))
    assert float(jnp.sum(stamps)) == pytest.approx(1e5 * 0.70, rel=1e-7)


def test_frame_sum_equals_truth_and_drops_outside(cam):
    """A star near the corner: only its in-frame pixels land; truth counts the whole stamp."""
    field_x, field_y = jnp.array([0.2, 40.0]), jnp.array([1.1, 30.0])
    e = jnp.array([[1e4, 2e4]])
    img = rd.expected_image_pixels(cam, field_x, field_y, e)
    stamps, r0, c0 = rd.star_stamps(cam, field_x, field_y, e)
    # star 0: rows/cols below 0 are dropped
    s0 = np.asarray(stamps[0, 0])
    rows = np.arange(7) + int(r0[0])
    cols = np.arange(7) + int(c0[0])
    keep = np.outer(rows >= 0, cols >= 0)
    want = s0[keep].sum() + float(jnp.sum(stamps[0, 1]))
    assert float(jnp.sum(img)) == pytest.approx(want, rel=1e-12)
    assert not keep.all()  # the corner star really lost pixels


def test_centroid_of_noiseless_image(cam):
    """Centre of mass of the noiseless image vs the closed-form moment sum (numpy), exact
    at symmetric positions (pixel centre, pixel edge), and → x for a well-sampled PSF."""

    def com(c, x, y):
        img = np.asarray(
            rd.expected_image_pixels(c, jnp.array([x]), jnp.array([y]), jnp.array([[1.0]]))
        )[0]
        yy, xx = np.mgrid[: c.ny, : c.nx]
        return (img * xx).sum() / img.sum(), (img * yy).sum() / img.sum()

    for x, y in [(20.0, 15.0), (20.5, 15.5), (20.13, 15.77)]:
        cx, cy = com(cam, x, y)
        j = round(x) - 3 + np.arange(7)
        f = _axis_fractions(j[0], x, 0.4065, 0.7, 7)
        assert cx == pytest.approx((j * f).sum() / f.sum(), abs=1e-12)
        i = round(y) - 3 + np.arange(7)
        g = _axis_fractions(i[0], y, 0.4065, 0.7, 7)
        assert cy == pytest.approx((i * g).sum() / g.sum(), abs=1e-12)
        if x in (20.0, 20.5):  # symmetric: no sampling bias
            assert (cx, cy) == pytest.approx((x, y), abs=1e-12)
    # σ = 1.2 px: sampling ripple ~ exp(−2π²·1.44) ≈ 5e-13; a 21-px stamp cuts at ≥ 8.3σ
    # (a 15-px one, at 5.4σ, biases it by ~6e-9) → centroid = truth to 1e-9
    wide = _replace(cam, psf_sigma_px=jnp.array([1.2]), stamp=21)
    assert com(wide, 30.31, 20.87) == pytest.approx((30.31, 20.87), abs=1e-9)


def test_v0_photon_rate_matches_published_zero_point():
    """The Sun scaled to V = 0 gives ≈ 995.5 photons s⁻¹ cm⁻² Å⁻¹ near 545 nm (Bessell,
    Castelli & Plez 1998, Table A2: V = 0 ↔ 3.63e-9 erg s⁻¹ cm⁻² Å⁻¹ at λ_eff 545 nm, for
    Vega-like spectra). A solar-type spectrum's slope across V shifts λ_eff by ~10 nm, so we
    compare the mean over 530–560 nm within 7 %."""
    wl, n = cm._solar_v0_photon_density()
    band = (wl >= 530e-9) & (wl <= 560e-9)
    per_cm2_per_angstrom = n[band].mean() * 1e-4 * 1e-10
    assert per_cm2_per_angstrom == pytest.approx(995.5, rel=0.07)


def test_electrons_v0_matches_hand_calculation(cam):
    """A τ t QE ∫ n_λ dλ over 400–1000 nm by trapezoid on the same photon density."""
    wl, n = cm._solar_v0_photon_density()
    band = (wl >= 400e-9) & (wl <= 1000e-9)
    want = 4.6e-4 * 0.8 * 0.35 * 0.1438 * np.trapezoid(n[band], wl[band])
    assert float(cam.electrons_v0()[0]) == pytest.approx(want, rel=2e-3)  # window-edge trapezoid


def _quiet(c, **kw):
    base = dict(
        read_noise_e=0.0,
        pixel_fpn_e=0.0,
        column_fpn_e=0.0,
        prnu=0.0,
        dark_log_sigma=0.0,
        pixel_nonlinearity=0.0,
        full_well_e=1e9,
        adc_nonlinearity_adu=0.0,
    )
    base.update(kw)
    return _replace(c, **base)


def _electrons(c, state, n_frames=8, signal=None, seed=0):
    sig = jnp.zeros((1, c.ny, c.nx)) if signal is None else signal
    keys = jax.random.split(jax.random.PRNGKey(seed), n_frames)
    return np.asarray(jax.vmap(lambda k: rd.sample_electrons(c, state, sig, k))(keys))


def test_dark_shot_noise_statistics(cam):
    """Dark electrons ~ Poisson(μ t): mean and variance μ t. N = 8·64·48 = 24576 pixels;
    standard errors: mean sqrt(λ/N) ≈ 0.21 e⁻, variance λ·sqrt(2/N) ≈ 9.9 e⁻² (λ ≈ 1097):
    5 standard errors."""
    c = _quiet(cam)
    e = _electrons(c, fp.ideal_state(c))
    lam, n = 3135.0 * 0.35, e.size
    assert e.mean() == pytest.approx(lam, abs=5 * math.sqrt(lam / n))
    assert e.var(ddof=1) == pytest.approx(lam, abs=5 * lam * math.sqrt(2 / n))


def test_read_noise_statistics(cam):
    """No dark: electrons ~ N(0, σ_r²); variance standard error σ²·sqrt(2/N) (5 of them)."""
    c = _quiet(cam, dark_current_e_s=0.0, read_noise_e=50.0)
    e = _electrons(c, fp.ideal_state(c))
    n = e.size
    assert e.mean() == pytest.approx(0.0, abs=5 * 50 / math.sqrt(n))
    assert e.std(ddof=1) ** 2 == pytest.approx(2500.0, abs=5 * 2500 * math.sqrt(2 / n))


def test_shot_noise_of_signal_with_prnu(cam):
    """Uniform signal S with PRNU gain a: per-pixel temporal variance = a S (Poisson), and
    the frame mean is S·mean(a). 8 frames per pixel: the pooled variance over 3072 pixels has
    relative standard error sqrt(2/(7·3072)) ≈ 0.9 %: tolerance 5 %."""
    c = _quiet(cam, dark_current_e_s=0.0, prnu=0.0134)
    state = fp.sensor_state(c, jax.random.PRNGKey(4))
    s = 2.0e4
    e = _electrons(c, state, signal=jnp.full((1, c.ny, c.nx), s))
    g = np.asarray(state.gain)
    var_ratio = e.var(axis=0, ddof=1) / (g * s)
    assert var_ratio.mean() == pytest.approx(1.0, rel=0.05)
    np.testing.assert_allclose(e.mean(axis=0), g * s, atol=5 * math.sqrt(s * 1.1 / 8))


def test_fixed_pattern_statistics_and_sharing(cam):
    """The state's maps have the camera's σ (3072 px: σ relative standard error ≈ 1.3 %,
    tolerance 6 %; 64 columns: 9 %, tolerance 40 %); log-normal dark has mean μ and
    σ(ln c) = s. Two frames of one state differ by temporal noise only."""
    c = _replace(cm.star1000_camera(nx=64, ny=48, column_fpn_e=240.0), dark_log_sigma=0.5)
    st = fp.sensor_state(c, jax.random.PRNGKey(7))
    assert float(jnp.std(st.offset_e)) == pytest.approx(300.0, rel=0.06)
    assert float(jnp.std(st.column_e)) == pytest.approx(240.0, rel=0.4)
    assert float(jnp.std(st.gain)) == pytest.approx(0.0134, rel=0.06)
    assert float(jnp.std(jnp.log(st.dark_e_s))) == pytest.approx(0.5, rel=0.06)
    # mean of a log-normal: relative standard error s_lin/sqrt(N) ≈ 0.53/55 ≈ 1 %: 5 %
    assert float(jnp.mean(st.dark_e_s)) == pytest.approx(3135.0, rel=0.05)
    assert float(jnp.std(st.adc_error_adu)) == pytest.approx(1.4, rel=0.15)  # 1024 codes
    e = _electrons(c, st, n_frames=2)
    diff = e[1] - e[0]
    # temporal only: var = 2 (dark shot ≈ mean dark · t + read²); FPN (300², 240²) cancels
    temporal = 2 * (float(jnp.mean(st.dark_e_s)) * 0.35 + 2500.0)
    assert diff.var() == pytest.approx(temporal, rel=0.1)  # 3072 px: 2.6 % standard error


def test_adc_gain_quantisation_and_saturation(cam):
    c = _replace(cam, adc_nonlinearity_adu=0.0)
    st = fp.ideal_state(c)
    epa = c.electrons_per_adu
    assert epa == pytest.approx(1 / (11.4e-6 * 1024 / 2.0))  # 171.33 e⁻/ADU
    e = jnp.array([0.0, 10 * epa, 100.4 * epa, 100.6 * epa, -1e6, 1e9])
    adu = np.asarray(rd.digitise(c, st, e))
    np.testing.assert_array_equal(adu, [21, 31, 121, 121, 0, 1023])  # bias 20.6 rounds to 21
    assert np.all(adu == np.round(adu))
    # full well: a huge signal clips at FW before the ADC (135 ke⁻ → 20.6 + 788.0 ADU)
    q = _quiet(c, full_well_e=135_000.0, dark_current_e_s=0.0)
    big = rd.sample_electrons(
        q, fp.ideal_state(q), jnp.full((1, c.ny, c.nx), 1e7), jax.random.PRNGKey(0)
    )
    assert float(jnp.max(big)) == 135_000.0
    assert float(jnp.max(rd.digitise(q, st, big))) == round(20.6 + 135_000 / epa)


def test_adc_transfer_error_is_fixed_per_code(cam):
    st = fp.sensor_state(cam, jax.random.PRNGKey(3))
    e = (jnp.arange(50.0, 60.0) - cam.adc_bias_adu) * cam.electrons_per_adu
    adu = np.asarray(rd.digitise(cam, st, e))
    want = np.clip(np.round(np.arange(50.0, 60.0) + np.asarray(st.adc_error_adu)[50:60]), 0, 1023)
    np.testing.assert_array_equal(adu, want)


def test_gradient_matches_finite_differences(cam):
    """d/dx, d/dy, d/dN of a weighted sum of the expected image: central differences with
    step 1e-5 px have truncation error ~ f''' h² ≈ 1e-10 relative: rtol 1e-6."""
    w = jax.random.normal(jax.random.PRNGKey(0), (1, cam.ny, cam.nx))

    def f(p):
        return jnp.sum(w * rd.expected_image_pixels(cam, p[:1], p[1:2], p[2:3][None]))

    p = jnp.array([30.37, 20.61, 1e4])
    g = np.asarray(jax.grad(f)(p))
    for i, h in enumerate([1e-5, 1e-5, 1.0]):
        d = jnp.zeros(3).at[i].set(h)
        fd = (float(f(p + d)) - float(f(p - d))) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-6)


def _rotation(angle, axis):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def test_render_vmap_over_attitudes_equals_loop(cam):
    rng = np.random.default_rng(5)
    v = rng.normal(size=(12, 3)) * [0.08, 0.08, 1.0]
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    field = rd.StarField.from_arrays(v, rng.uniform(1, 6, 12), n_max=16)
    atts = jnp.asarray(np.stack([_rotation(a, [1, 2, 0]) for a in (0.0, 0.01, 0.02)]))
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    st = fp.sensor_state(cam, jax.random.PRNGKey(2))
    batched, btruth = jax.vmap(lambda a, k: rd.render(cam, field, a, k, st))(atts, keys)
    for i in range(3):
        one, truth = rd.render(cam, field, atts[i], keys[i], st)
        np.testing.assert_array_equal(np.asarray(batched.adu[i]), np.asarray(one.adu))
        np.testing.assert_allclose(np.asarray(btruth.x[i]), np.asarray(truth.x), rtol=1e-13)
    # projection: the boresight star lands on the optical axis
    cam_axis = rd.StarField.from_arrays([[0.0, 0.0, 1.0]], [3.0])
    _, t = rd.render(cam, cam_axis, jnp.eye(3), keys[0], st)
    assert (float(t.x[0]), float(t.y[0])) == pytest.approx(((64 - 1) / 2, (48 - 1) / 2))


def test_render_truth_and_frame_consistency(cam):
    field = rd.StarField.from_arrays([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], [2.0, 2.0])
    frame, truth = rd.render(cam, field, jnp.eye(3), jax.random.PRNGKey(0))
    assert frame.adu.shape == (1, 48, 64)
    assert bool(truth.visible[0]) and not bool(truth.visible[1])  # behind the camera
    assert float(jnp.sum(frame.expected)) == pytest.approx(float(truth.electrons[0, 0]))
    want = float(cam.electrons_v0()[0]) * 10 ** (-0.8)
    assert float(truth.electrons[0, 0]) < 0.7 * want  # the fill factor takes ≥ 30 %


def test_multiband_foveon_planes():
    """Foveon b, g, r: three planes, hot stars brighter in b relative to r than cool ones."""
    c = cm.foveon_camera(nx=64, ny=48)
    e = np.asarray(rd.star_electrons(c, jnp.array([3.0, 3.0]), jnp.array([20000.0, 3500.0])))
    assert e.shape == (3, 2)
    assert e[0, 0] / e[2, 0] > 2 * e[0, 1] / e[2, 1]
    frame = rd.render_pixels(
        c,
        jnp.array([30.0]),
        jnp.array([20.0]),
        jnp.array([4.0]),
        jax.random.PRNGKey(0),
        fp.ideal_state(c),
        temperature=jnp.array([6000.0]),
    )
    assert frame.adu.shape == (3, 48, 64)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(exposure_s=-0.35), "exposure_s"),
        (dict(nx=5), "at least one stamp"),
        (dict(stamp=6), "odd"),
        (dict(fill_factor=1.3), "fill_factor"),
        (dict(read_noise_e=-1.0), "read_noise_e"),
    ],
)
def test_bad_camera_raises(kw, match):
    with pytest.raises(ValueError, match=match):
        cm.star1000_camera(**kw)


def test_bad_inputs_raise(cam):
    with pytest.raises(ValueError, match="3 x 3"):
        rd.render(
            cam, rd.StarField.from_arrays([[0.0, 0, 1]], [3.0]), jnp.eye(2), jax.random.PRNGKey(0)
        )
    with pytest.raises(ValueError, match="unit vectors"):
        rd.StarField.from_arrays([[0.0, 0, 2]], [3.0])
    with pytest.raises(ValueError, match="n_max"):
        rd.StarField.from_arrays([[0.0, 0, 1]] * 3, [3.0] * 3, n_max=2)


def test_no_recompile_across_keys_and_attitudes(cam):
    field = rd.StarField.from_arrays([[0.0, 0.0, 1.0]], [3.0], n_max=4)
    st = fp.ideal_state(cam)
    f = eqx.debug.assert_max_traces(lambda a, k: rd.render(cam, field, a, k, st), max_traces=1)
    g = jax.jit(f)
    for i in range(3):
        g(jnp.asarray(_rotation(0.01 * i, [0, 1, 0])), jax.random.PRNGKey(i))
