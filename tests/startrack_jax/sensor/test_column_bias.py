"""§6.2 column-bias (and §3.6.3 row-bias) correction."""

import numpy as np
import pytest

from startrack_jax.sensor.processing import correct_column_bias, line_bias, sample_positions

from .synthetic_frames import star_frame


def numpy_line_bias(img: np.ndarray, n_sample: int, n_reject: int) -> np.ndarray:
    """Independent re-implementation of §6.2, one column at a time."""
    h, w = img.shape
    rows = [int((k + 0.5) * h / n_sample) for k in range(n_sample)]
    out = np.empty(w)
    for j in range(w):
        s = np.sort(img[rows, j])
        out[j] = s[: n_sample - n_reject].mean()
    return out


def test_matches_a_plain_numpy_implementation():
    img = np.random.default_rng(0).normal(50, 4, (120, 90))
    got = correct_column_bias(img, 40, 5, return_bias=True)
    col = numpy_line_bias(img, 40, 5)
    after_col = img - col[None, :]
    row = numpy_line_bias(after_col.T, 40, 5)
    # same arithmetic in another order: agreement to float64 rounding
    np.testing.assert_allclose(np.asarray(got.column_bias), col, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(got.row_bias), row, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(got.image), after_col - row[:, None], atol=1e-12)
    only_cols = correct_column_bias(img, 40, 5, rows=False)
    np.testing.assert_allclose(np.asarray(only_cols), after_col, atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(line_bias(img, 40, 5, axis=-1)), numpy_line_bias(img.T, 40, 5), atol=1e-12
    )


@pytest.mark.parametrize("n_reject", [0, 1, 16, 17, 60])
def test_both_trimming_paths_match_numpy(n_reject):
    # n_reject <= 16 removes maxima one by one, more sorts: both equal the numpy sort
    img = np.random.default_rng(n_reject).gamma(2.0, 10.0, (200, 30))
    img[::7, ::3] = 5000.0  # ties among the largest
    np.testing.assert_allclose(
        np.asarray(line_bias(img, 100, n_reject)), numpy_line_bias(img, 100, n_reject), rtol=1e-12
    )


def test_samples_cover_the_column_at_regular_intervals():
    pos = sample_positions(1024, 136)
    assert len(set(pos)) == 136 and pos[0] == 3 and pos[-1] == 1020
    assert set(np.diff(pos)) <= {7, 8}  # 1024/136 = 7.53


def test_recovers_column_offsets_in_a_star_field():
    rng = np.random.default_rng(5)
    sigma, n_sample, n_reject = 1.5, 136, 8
    f = star_frame(
        rng,
        shape=(1024, 256),
        n_stars=150,
        sigma=1.0,
        noise=sigma,
        column_sigma=2.0,
        n_hot=300,
        hot_value=500.0,
    )
    est = np.asarray(
        correct_column_bias(f.image, n_sample, n_reject, rows=False, return_bias=True).column_bias
    )
    err = est - f.column_offsets
    err -= err.mean()  # the common level (background, and the trimming's low bias) is not FPN
    # the trimmed mean of 128 of 136 Gaussian samples has σ ≈ σ_noise/√128 (slightly less: the
    # brightest are gone); 1.15 allows the 4.4 % sampling error of an RMS over 256 columns
    # plus stars and hot pixels that the rejection leaves in
    assert np.sqrt(np.mean(err**2)) < 1.15 * sigma / np.sqrt(n_sample - n_reject)
    # and the correction removes the column pattern: column means of the corrected frame
    corrected = np.asarray(correct_column_bias(f.image, n_sample, n_reject, rows=False))
    before = np.std(np.median(f.image, axis=0))
    after = np.std(np.median(corrected, axis=0))
    assert after < 0.15 * before


def test_rejection_protects_against_stars_and_hot_pixels():
    rng = np.random.default_rng(2)
    h, w, n_sample = 512, 64, 64
    img = 100 + rng.normal(0, 1.0, (h, w))
    rows = np.array(sample_positions(h, n_sample))
    hit = np.arange(0, w, 2)
    for k, j in enumerate(hit):  # 3 bright sampled pixels in every other column
        img[rows[[k % n_sample, (k + 20) % n_sample, (k + 40) % n_sample]], j] += 2000.0
    no_rej = np.asarray(line_bias(img, n_sample, 0))
    rej = np.asarray(line_bias(img, n_sample, 4))
    # without rejection 3 × 2000 / 64 ≈ 94 ADU of bias in the hit columns
    assert np.all(no_rej[hit] - 100 > 80)
    # with 4 rejected the hit columns look like the others (trimmed-mean noise ~ 0.13 ADU;
    # the clean columns lose 4 ordinary samples, the hit ones 3 bright + 1 ordinary)
    clean = np.setdiff1d(np.arange(w), hit)
    assert abs(rej[hit].mean() - rej[clean].mean()) < 0.15
    assert np.all(np.abs(rej - 100) < 1.0)


def test_row_pass_removes_row_offsets():
    rng = np.random.default_rng(9)
    rows_off, cols_off = rng.normal(0, 3, 300), rng.normal(0, 3, 200)
    img = 40 + rng.normal(0, 1, (300, 200)) + rows_off[:, None] + cols_off[None, :]
    out = np.asarray(correct_column_bias(img, 100, 6))
    # a rank-one offset pattern is removed down to the estimator noise (~1/√94 = 0.10 per line,
    # twice: columns then rows)
    resid = out - out.mean()
    assert np.std(resid.mean(axis=0)) < 0.15 and np.std(resid.mean(axis=1)) < 0.15
    assert np.std(out) < 1.1


def test_batch_equals_single_frames():
    imgs = np.random.default_rng(4).normal(10, 2, (3, 64, 48))
    batch = np.asarray(correct_column_bias(imgs, 32, 3))
    for i in range(3):
        np.testing.assert_allclose(
            batch[i], np.asarray(correct_column_bias(imgs[i], 32, 3)), atol=1e-12
        )


@pytest.mark.parametrize(
    "image, n_sample, n_reject, match",
    [
        (np.zeros((64, 64)), 10, 10, "n_reject"),
        (np.zeros((64, 64)), 10, 12, "n_reject"),
        (np.zeros((64, 64)), 10, -1, "n_reject"),
        (np.zeros((64, 64)), 65, 2, "n_sample"),
        (np.zeros((64, 64)), 0, 0, "n_reject|n_sample"),
        (np.zeros(64), 10, 1, "rows, cols"),
        (np.zeros((2, 2, 8, 8)), 4, 1, "rows, cols"),
        (np.zeros((0, 8)), 4, 1, "empty"),
    ],
)
def test_bad_input_raises(image, n_sample, n_reject, match):
    with pytest.raises(ValueError, match=match):
        correct_column_bias(image, n_sample, n_reject)


def test_row_pass_needs_enough_columns():
    with pytest.raises(ValueError, match="n_sample"):
        correct_column_bias(np.zeros((200, 50)), 100, 4)
    correct_column_bias(np.zeros((200, 50)), 100, 4, rows=False)  # columns alone are fine
