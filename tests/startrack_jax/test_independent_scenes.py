"""The independent scene generator (``runners.independent_scenes.pinhole_scenes``): scenes do
not depend on their chunk, hold the brightest stars of the field brightest first, carry the
stated noise (statistical tolerances from the sample size), and the attitudes are uniform."""

from __future__ import annotations

import math

import numpy as np

from startrack_jax.runners.independent_scenes import pinhole_scenes, score_chunk
from startrack_jax.starid import Status

FOV, SIGMA, N_BRIGHT = 25.457, 60.0, 10


def _sky(n: int = 6000, seed: int = 2):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True), rng.uniform(0.0, 6.0, n)


def test_a_scene_does_not_depend_on_its_chunk():
    sky, mag = _sky()
    whole = pinhole_scenes(4, 0, 30, sky, mag, FOV, SIGMA, N_BRIGHT)
    part = pinhole_scenes(4, 10, 20, sky, mag, FOV, SIGMA, N_BRIGHT)
    np.testing.assert_array_equal(whole[0].vectors[10:], part[0].vectors)
    np.testing.assert_array_equal(whole[1][10:], part[1])
    np.testing.assert_array_equal(whole[2][10:], part[2])


def test_the_brightest_stars_of_the_field_with_the_stated_noise():
    sky, mag = _sky()
    n = 400
    scenes, rows, att = pinhole_scenes(5, 0, n, sky, mag, FOV, SIGMA, N_BRIGHT)
    v, mask = np.asarray(scenes.vectors), np.asarray(scenes.mask)
    half = math.radians(FOV / 2)
    sigma = math.radians(SIGMA / 3600)
    offsets, radial, across = [], [], []
    for s in range(n):
        b = sky @ att[s].T
        # in the field: both angles off the boresight within half the width (brute force)
        field = (b[:, 2] > 0) & (np.abs(np.arctan2(b[:, 0], b[:, 2])) <= half)
        field &= np.abs(np.arctan2(b[:, 1], b[:, 2])) <= half
        want = np.flatnonzero(field)[np.argsort(mag[field], kind="stable")][:N_BRIGHT]
        np.testing.assert_array_equal(rows[s][mask[s]], want)
        assert not mask[s, len(want) :].any()
        np.testing.assert_array_equal(np.asarray(scenes.magnitudes)[s][mask[s]], mag[want])
        true = b[want]
        d = v[s][mask[s]] - true  # small: the offset in the tangent plane at the true star
        offsets.append(np.sum(d * d, axis=1))
        out = true[:, 2:] * true - [0.0, 0.0, 1.0]  # away from the boresight, tangent plane
        out /= np.linalg.norm(out, axis=1, keepdims=True)
        radial.append(np.sum(d * out, axis=1))
        across.append(np.sum(d * np.cross(true, out), axis=1))
    assert np.isnan(np.asarray(scenes.colours)).all()
    r2 = np.concatenate(offsets) / (2 * sigma**2)  # Exp(1) for σ per axis: mean 1, sd 1
    m = len(r2)
    assert abs(r2.mean() - 1) < 5 / math.sqrt(m)
    ratio = np.var(np.concatenate(radial)) / np.var(np.concatenate(across))
    assert abs(ratio - 1) < 5 * math.sqrt(4 / m)  # isotropic: two variances, sd √(2/m) each
    # uniform attitudes: each boresight component has mean 0 and variance 1/3
    assert np.all(np.abs(att[:, 2].mean(axis=0)) < 5 / math.sqrt(3 * n))
    np.testing.assert_allclose(
        np.einsum("sij,skj->sik", att, att), np.eye(3)[None].repeat(n, 0), atol=1e-12
    )
    assert np.all(np.linalg.det(att) > 0)


def test_scoring_counts_wrong_stars_and_gross_answers():
    """Three scenes scored by hand: right; one star given its neighbour 0.1° away and the
    attitude 2° off about the boresight; not identified (its ids and attitude never read)."""
    sky = np.array([[0.0, 0.0, 1.0], [math.sin(math.radians(0.1)), 0.0, 0.0], [0.0, 1.0, 0.0]])
    sky[1, 2] = math.cos(math.radians(0.1))
    truth = np.repeat(np.eye(3)[None], 3, axis=0)
    rows = np.array([[0, 2, -1], [0, 2, -1], [0, 2, -1]])
    ids = np.array([[0, 2, -1], [1, 2, -1], [5, 5, 5]])
    c, s = math.cos(math.radians(2.0)), math.sin(math.radians(2.0))
    off = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    attitudes = np.stack([np.eye(3), off, np.full((3, 3), np.nan)])
    status = np.array([Status.IDENTIFIED, Status.IDENTIFIED, Status.NO_MATCH])
    counts, error, swaps = score_chunk(ids, status, attitudes, rows, truth, sky)
    assert counts == dict(scenes=3, identified=2, stars=4, wrong=1, strict=1, gross=1)
    np.testing.assert_allclose(error, [0.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(swaps, [360.0], rtol=1e-9)
