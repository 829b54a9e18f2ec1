"""Background (§3.6.3), star extraction (Eq. 3.3–3.8), 3 × 3 window centroid (§4.4), CRB.

References: a numpy + scipy.ndimage pipeline (label, sum, center_of_mass), ``sep`` (SExtractor's
library), truncated-normal moments (scipy.stats), closed-form Cramér–Rao limits and numpy
finite differences.
"""

import functools

import jax
import numpy as np
import pytest
import scipy.ndimage as ndi
from scipy import stats
from scipy.special import erf

from startrack_jax.sensor.centroids import (
    pixelated_centroid_crb,
    pixelated_centroid_fisher,
    window_centroid,
)
from startrack_jax.sensor.processing import estimate_background, extract_stars, sample_positions

from .synthetic_frames import pixel_gaussian, spots, star_frame

EIGHT = np.ones((3, 3), dtype=int)


# ------------------------------------------------------------------ numpy oracle


def numpy_background(img, grid=(32, 34), n_drop=64, k=5.0):
    r = sample_positions(img.shape[0], grid[0])
    c = sample_positions(img.shape[1], grid[1])
    s = np.sort(img[np.ix_(r, c)].ravel())[: grid[0] * grid[1] - n_drop]
    return s.mean(), s.std(ddof=1), s.mean() + k * s.std(ddof=1)


def numpy_extract(img, min_pixels=3, max_pixels=200, b_ref=1.0):
    """§3.6.3 with scipy.ndimage: rows ordered by each cluster's first raster pixel."""
    mu, _, thr = numpy_background(img)
    labels, n = ndi.label(img > thr, structure=EIGHT)
    idx = np.arange(1, n + 1)
    npix = ndi.sum_labels(np.ones_like(img), labels, idx).astype(int)
    ok = (npix >= min_pixels) & (npix <= max_pixels)
    keep = idx[ok]
    b = ndi.sum_labels(img - mu, labels, keep)
    com = np.array(ndi.center_of_mass(img - mu, labels, keep)).reshape(-1, 2)  # (row, col)
    first = np.array([np.flatnonzero(labels.ravel() == k)[0] for k in keep], dtype=int)
    return dict(
        x=com[:, 1],
        y=com[:, 0],
        brightness=b,
        n_pixels=npix[ok],
        magnitude=-2.5 * np.log10(b / b_ref),
        first_pixel=first,
        n_clusters=n,
    )


def valid(stars, name):
    return np.asarray(getattr(stars, name))[np.asarray(stars.mask)]


# ------------------------------------------------------------------ background


def test_background_matches_numpy():
    img = np.random.default_rng(0).gamma(4.0, 5.0, (300, 410))
    bkg = estimate_background(img, k_sigma=4.0)
    np.testing.assert_allclose(
        [float(bkg.mean), float(bkg.std), float(bkg.threshold)],
        numpy_background(img, k=4.0),
        rtol=1e-12,
    )


def test_background_of_gaussian_noise_is_its_truncated_moments():
    # keeping the 1024 darkest of 1088 samples ≈ truncating N(μ, σ) at its 1024/1088 quantile
    mu, sigma = 100.0, 3.0
    z = stats.norm.ppf(1024 / 1088)
    t = stats.truncnorm(-np.inf, z, loc=mu, scale=sigma)
    ours = [
        estimate_background(np.random.default_rng(s).normal(mu, sigma, (1024, 1024)))
        for s in range(8)
    ]
    m = np.mean([float(b.mean) for b in ours])
    s = np.mean([float(b.std) for b in ours])
    # standard errors over 8 × 1024 samples: σ_t/√8192 for the mean, ≈ σ_t/√16384 for the std;
    # 5 of them, plus the O(1/n) difference between order statistics and the quantile cut
    se = t.std() / np.sqrt(8 * 1024)
    assert abs(m - t.mean()) < 5 * se + 0.01 * sigma
    assert abs(s - t.std()) < 5 * se + 0.01 * sigma
    assert 0.87 < t.std() / sigma < 0.91  # the docstring's "σ_bkg ≈ 0.89 σ_noise"


def test_background_is_robust_to_stars_and_hot_pixels():
    rng = np.random.default_rng(1)
    clean = star_frame(rng, shape=(512, 512), n_stars=0)
    busy = clean.image + spots((512, 512), rng.uniform(20, 490, (100, 2)), np.full(100, 5e3), 1.5)
    busy[rng.integers(0, 512, 2000), rng.integers(0, 512, 2000)] += 1000.0
    a, b = estimate_background(clean.image), estimate_background(busy)
    # 100 stars and 2000 hot pixels light ~3.4 % of the pixels (> 1 σ above the level); the 64
    # dropped samples (5.9 %) absorb most of it: the estimate moves by < 0.2 σ of the noise
    # (3 ADU) — the faint wings that stay in the sample account for what is left (~0.2 ADU)
    assert abs(float(a.mean - b.mean)) < 0.6 and abs(float(a.std - b.std)) < 0.6
    naive = estimate_background(busy, n_drop=0)  # without the drop: hot pixels dominate σ
    assert float(naive.std) > 3 * float(b.std)


# ------------------------------------------------------------------ extraction vs scipy


def _busy_frame(seed):
    rng = np.random.default_rng(seed)
    f = star_frame(rng, shape=(300, 320), n_stars=45, sigma=1.3, n_hot=40, hot_value=300.0)
    img = f.image
    img[20:40, 250:262] += 400.0  # a 240-pixel extended object: rejected (> 200 pixels)
    img[60:70, 280:300] += 400.0  # exactly 200 pixels: accepted
    img[100, 100:102] += 400.0  # 2 pixels: rejected; (hot pixels are 1-pixel clusters)
    img[150, 150:153] += 400.0  # 3 pixels: accepted
    return img


@pytest.mark.parametrize("seed", [0, 1])
def test_extraction_matches_a_scipy_pipeline(seed):
    img = _busy_frame(seed)
    ref = numpy_extract(img, b_ref=1e4)
    got = extract_stars(img, b_ref=1e4)
    assert int(got.n_stars) == len(ref["x"]) and not bool(got.overflow)
    assert int(got.n_clusters) == ref["n_clusters"]
    np.testing.assert_array_equal(valid(got, "first_pixel"), ref["first_pixel"])
    np.testing.assert_array_equal(valid(got, "n_pixels"), ref["n_pixels"])
    assert {200, 3} <= set(ref["n_pixels"]) and 240 not in ref["n_pixels"]
    # float64 sums in a different order: agreement to rounding
    for name in ("x", "y", "brightness", "magnitude"):
        np.testing.assert_allclose(valid(got, name), ref[name], rtol=1e-10, atol=1e-9, err_msg=name)
    # padding is zero, not garbage
    pad = ~np.asarray(got.mask)
    assert pad.any() and not np.asarray(got.x)[pad].any()


def test_extraction_finds_the_true_centroids():
    rng = np.random.default_rng(7)
    f = star_frame(
        rng,
        shape=(256, 256),
        n_stars=25,
        sigma=1.2,
        flux=(2e4, 5e4),
        noise=2.0,
        margin=10,
        min_separation=12.0,
    )
    got = extract_stars(f.image)
    xy = np.c_[valid(got, "x"), valid(got, "y")]
    assert len(xy) == 25
    d = np.hypot(*(xy[:, None, :] - f.xy[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    # thresholded CoM on bright (S/N > 1000), well-sampled spots: noise and the pixel-phase
    # bias of a thresholded Gaussian, measured ≤ 0.005 px; 0.02 px still catches any x/y swap,
    # half-pixel convention error or wrong background subtraction
    assert d.max() < 0.02
    # Eq. 3.8 with B_ref = 1: m_obs = −2.5 log10(B). The threshold cuts the faint wings, so B
    # is a little below the true flux (measured 0.1–0.5 %): m_obs − m_true in (0, 0.01) mag
    match = np.argmin(np.hypot(*(xy[:, None, :] - f.xy[None, :, :]).transpose(2, 0, 1)), axis=1)
    dm = valid(got, "magnitude") + 2.5 * np.log10(f.flux[match])
    assert np.all((dm > 0) & (dm < 0.01))


def test_sep_agrees_on_isolated_stars():
    sep = pytest.importorskip("sep")
    rng = np.random.default_rng(11)
    f = star_frame(
        rng,
        shape=(400, 400),
        n_stars=60,
        sigma=1.2,
        flux=(300.0, 3e4),
        noise=3.0,
        min_separation=15.0,
    )
    got = extract_stars(f.image)
    mu, thr = float(got.background.mean), float(got.background.threshold)
    # sep on the background-subtracted frame, same absolute threshold, no filtering, no
    # deblending, no cleaning, minarea 3: SExtractor's isophotal barycentre = Eq. 3.6/3.7
    objs = sep.extract(
        np.ascontiguousarray(f.image - mu),
        thr - mu,
        minarea=3,
        filter_kernel=None,
        deblend_cont=1.0,
        clean=False,
    )
    objs = objs[objs["npix"] <= 200]
    ours = np.c_[valid(got, "x"), valid(got, "y")]
    assert len(objs) == len(ours) >= 40
    theirs = np.c_[objs["x"], objs["y"]]
    d = np.hypot(*(ours[:, None, :] - theirs[None, :, :]).transpose(2, 0, 1))
    j = d.argmin(axis=1)
    assert len(set(j)) == len(j)  # one-to-one
    # sep accumulates in float32: ~1e-7 relative on coordinates of a few hundred pixels
    assert d.min(axis=1).max() < 1e-4
    np.testing.assert_array_equal(objs["npix"][j], valid(got, "n_pixels"))
    np.testing.assert_allclose(objs["flux"][j], valid(got, "brightness"), rtol=1e-4)


# ------------------------------------------------------------------ capacities, batches, jit


def test_overflow_flags_and_counts():
    img = _busy_frame(0)
    full = extract_stars(img)
    n = int(full.n_stars)
    few = extract_stars(img, max_stars=10)
    assert bool(few.overflow) and int(few.n_stars) == n and int(few.mask.sum()) == 10
    np.testing.assert_array_equal(np.asarray(few.first_pixel), valid(full, "first_pixel")[:10])
    tight = extract_stars(img, max_lit_pixels=int(full.n_lit) - 1)
    assert bool(tight.overflow) and not bool(full.overflow)


def test_batch_equals_single_and_jit_wraps_the_whole_call():
    frames = np.stack([_busy_frame(s) for s in (3, 4)])
    batch = extract_stars(frames, max_stars=64)
    fn = jax.jit(functools.partial(extract_stars, max_stars=64))
    for i in range(2):
        single = extract_stars(frames[i], max_stars=64)
        jitted = fn(frames[i])
        for a, b, c in zip(
            jax.tree.leaves(single), jax.tree.leaves(batch), jax.tree.leaves(jitted), strict=True
        ):
            np.testing.assert_allclose(np.asarray(b)[i], np.asarray(a), rtol=1e-12)
            np.testing.assert_allclose(np.asarray(c), np.asarray(a), rtol=1e-12)


def test_bias_option_runs_the_thesis_pipeline():
    rng = np.random.default_rng(3)
    f = star_frame(
        rng, shape=(256, 256), n_stars=20, column_sigma=6.0, noise=2.0, flux=(100.0, 3000.0)
    )
    from startrack_jax.sensor.processing import correct_column_bias

    a = extract_stars(f.image, bias=(128, 8))
    b = extract_stars(correct_column_bias(f.image, 128, 8))
    np.testing.assert_array_equal(np.asarray(a.x), np.asarray(b.x))
    # 6 ADU column FPN on 2 ADU noise: uncorrected, σ_bkg triples and faint stars are lost
    raw = extract_stars(f.image)
    assert float(raw.background.std) > 2 * float(a.background.std)
    assert int(a.n_stars) > int(raw.n_stars)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(image=np.zeros(10)), "rows, cols"),
        (dict(image=np.zeros((0, 10))), "empty"),
        (dict(image=np.zeros((64, 64)) + 1j), "real"),
        (dict(image=np.zeros((64, 64)), min_pixels=0), "min_pixels"),
        (dict(image=np.zeros((64, 64)), min_pixels=5, max_pixels=4), "min_pixels"),
        (dict(image=np.zeros((64, 64)), bias=(10, 10)), "n_reject"),
        (dict(image=np.zeros((16, 64))), "grid"),  # a 32-row grid on 16 rows
        (dict(image=np.zeros((64, 64)), n_drop=1087), "n_drop"),
    ],
)
def test_bad_input_raises(kwargs, match):
    image = kwargs.pop("image")
    with pytest.raises(ValueError, match=match):
        extract_stars(image, **kwargs)


# ------------------------------------------------------------------ §4.4 window centroid


def test_window_centroid_matches_numpy_and_flags_edges():
    rng = np.random.default_rng(2)
    img = rng.gamma(3.0, 10.0, (40, 50))
    guesses = np.array([[10.3, 20.6], [0.2, 5.0], [49.4, 39.2], [25.0, 17.49]])
    got = window_centroid(img, guesses, size=5, background=3.0)
    for k, (gx, gy) in enumerate(guesses):
        cx = int(np.clip(np.round(gx), 2, 47))
        cy = int(np.clip(np.round(gy), 2, 37))
        p = img[cy - 2 : cy + 3, cx - 2 : cx + 3] - 3.0
        yy, xx = np.mgrid[cy - 2 : cy + 3, cx - 2 : cx + 3]
        np.testing.assert_allclose(
            [float(got.x[k]), float(got.y[k]), float(got.brightness[k])],
            [(p * xx).sum() / p.sum(), (p * yy).sum() / p.sum(), p.sum()],
            rtol=1e-12,
        )
    np.testing.assert_array_equal(np.asarray(got.inside), [True, False, False, True])


def test_window_recentre_moves_to_the_brightest_pixel():
    img = np.zeros((20, 20))
    img[8, 11] = 10.0
    img[8, 12] = 5.0
    c = window_centroid(img, np.array([[10.0, 9.0]]), size=3, recentre=True)
    assert (int(c.centre_x[0]), int(c.centre_y[0])) == (11, 8)
    np.testing.assert_allclose([float(c.x[0]), float(c.y[0])], [11 + 1 / 3, 8.0])


@pytest.mark.parametrize(
    "image, guesses, size",
    [
        (np.zeros((3, 10, 10)), np.zeros((1, 2)), 3),
        (np.zeros((10, 10)), np.zeros((1, 3)), 3),
        (np.zeros((10, 10)), np.zeros((1, 2)), 4),
        (np.zeros((10, 10)), np.zeros((1, 2)), 11),
    ],
)
def test_window_bad_input_raises(image, guesses, size):
    with pytest.raises(ValueError):
        window_centroid(image, guesses, size=size)


# ------------------------------------------------------------------ Cramér–Rao bound


def numpy_fisher_xx(n, sigma, x0, y0, b, k=12, h=1e-6):
    """F_xx = Σ (∂μ/∂x0)² / μ with a central finite difference (independent of the code's
    analytic derivative)."""

    def mu(x):
        return (
            n
            * np.outer(
                pixel_gaussian(2 * k + 1, y0 + k, sigma), pixel_gaussian(2 * k + 1, x + k, sigma)
            )
            + b
        )

    d = (mu(x0 + h) - mu(x0 - h)) / (2 * h)
    m = mu(x0)
    return np.sum(d[m > 0] ** 2 / m[m > 0])


@pytest.mark.parametrize(
    "sigma, x0, y0, b",
    [
        (0.4065, 0.0, 0.0, 0.0),
        (0.4065, 0.37, -0.2, 5.0),
        (1.0, 0.5, 0.5, 20.0),
        (2.5, -0.1, 0.3, 1.0),
    ],
)
def test_fisher_matches_finite_differences(sigma, x0, y0, b):
    f = np.asarray(pixelated_centroid_fisher(1e4, sigma, x0, y0, b, half_width=12))
    # finite differences with h = 1e-6 on O(1e4) values: ~1e-7 relative
    np.testing.assert_allclose(f[0, 0], numpy_fisher_xx(1e4, sigma, x0, y0, b), rtol=1e-6)
    np.testing.assert_allclose(f[1, 1], numpy_fisher_xx(1e4, sigma, y0, x0, b), rtol=1e-6)


def test_crb_limits():
    # σ ≫ pixel, no background: the continuous Gaussian bound σ/√N, plus the pixel's 1/12
    # variance (Sheppard): σ_x ≈ √(σ² + 1/12)/√N; the next terms in 1/σ² are measured at
    # 4e-6 (σ = 1) and 2e-8 (σ = 2) relative
    for sigma, rtol in ((1.0, 1e-5), (2.0, 1e-7), (3.0, 1e-8)):
        sx, sy = pixelated_centroid_crb(1e4, sigma, 0.21, -0.33)
        np.testing.assert_allclose(
            [float(sx), float(sy)], np.sqrt(sigma**2 + 1 / 12) / 100, rtol=rtol
        )
    # scaling: ∝ 1/√N without background
    a = float(pixelated_centroid_crb(1e3, 0.5)[0])
    b = float(pixelated_centroid_crb(1e5, 0.5)[0])
    np.testing.assert_allclose(a / b, 10.0, rtol=1e-12)
    # background only adds noise: the bound rises
    assert float(pixelated_centroid_crb(1e3, 0.5, background=50.0)[0]) > a
    # undersampled PSF: a star on a pixel boundary is located better than one at a centre
    edge, centre = (float(pixelated_centroid_crb(1e4, 0.3, x0)[0]) for x0 in (0.5, 0.0))
    assert edge < centre


def _mc_window_errors(rng, n, sigma, b, size, m=3000, k=7):
    """Monte Carlo x errors of ``window_centroid`` on Poisson stamps, random sub-pixel
    positions; returns (errors, CRB per star)."""
    x0, y0 = rng.uniform(-0.5, 0.5, m), rng.uniform(-0.5, 0.5, m)
    s = np.sqrt(2) * sigma
    kk = np.arange(-k, k + 1)
    px = 0.5 * (erf((kk + 0.5 - x0[:, None]) / s) - erf((kk - 0.5 - x0[:, None]) / s))
    py = 0.5 * (erf((kk + 0.5 - y0[:, None]) / s) - erf((kk - 0.5 - y0[:, None]) / s))
    imgs = rng.poisson(n * py[:, :, None] * px[:, None, :] + b).astype(float)
    guess = np.c_[x0, y0] + k
    wc = jax.vmap(lambda im, g: window_centroid(im, g, size=size, background=b))(imgs, guess)
    err = np.asarray(wc.x) - guess[:, 0]
    crb = np.asarray(pixelated_centroid_crb(n, sigma, x0, y0, b)[0])
    return err, crb


def rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


def test_window_centroid_is_efficient_for_a_sampled_psf_without_background():
    # Poisson pixels, no background, a window holding the PSF (σ = 1 px, 9 × 9): the centre
    # of mass is the continuous Gaussian's ML estimate and its variance (σ² + 1/12)/N equals
    # the pixelated bound (test_crb_limits); window truncation at ≥ 4σ adds < 1 %.
    # MC: 3000 stars → the RMS is known to 1/√6000 ≈ 1.3 %; tolerance 3 of those + truncation
    err, crb = _mc_window_errors(np.random.default_rng(0), 1e4, 1.0, 0.0, 9)
    ratio = rms(err) / rms(crb)
    assert 0.96 < ratio < 1.05


def test_window_centroid_is_not_efficient_with_background():
    # with background the CoM weights far pixels (pure noise) like near ones: a small window is
    # within 1.5× of the bound for a faint well-sampled star (measured 1.19 at 5 × 5), a large
    # window is much worse (2.7 at 9 × 9) — the bound itself does not depend on the window.
    rng = np.random.default_rng(1)
    small, crb = _mc_window_errors(rng, 1e3, 0.7, 10.0, 5)
    large, crb_l = _mc_window_errors(rng, 1e3, 0.7, 10.0, 9)
    r_small, r_large = rms(small) / rms(crb), rms(large) / rms(crb_l)
    assert 1.0 < r_small < 1.5
    assert r_large > 1.3 * r_small


def test_3x3_window_on_the_thesis_psf_is_bias_limited_for_bright_stars():
    # §4.4's PSF (σ = 0.4065 px) is undersampled: the 3 × 3 CoM has a pixel-phase (S-curve)
    # bias. At N = 1e4 the MC error is ≈ 2.5× the bound, and the excess is that bias: the
    # noise-free bias alone, added in quadrature to the bound, explains the MC error to 15 %.
    rng = np.random.default_rng(2)
    err, crb = _mc_window_errors(rng, 1e4, 0.4065, 0.0, 3)
    ratio = rms(err) / rms(crb)
    assert 1.5 < ratio < 3.5
    x0 = np.linspace(-0.5, 0.5, 201)
    k = np.arange(-1, 2)
    p = 0.5 * (
        erf((k + 0.5 - x0[:, None]) / (np.sqrt(2) * 0.4065))
        - erf((k - 0.5 - x0[:, None]) / (np.sqrt(2) * 0.4065))
    )
    bias = (p * k).sum(axis=1) / p.sum(axis=1) - x0  # separable: x bias of the 3-pixel rows
    predicted = np.sqrt(np.mean(bias**2) + np.mean(crb**2))
    np.testing.assert_allclose(rms(err), predicted, rtol=0.15)
