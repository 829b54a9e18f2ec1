import numpy as np
import pytest

import bound


def _random_unit(n, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_isotropic_stars_closed_form():
    # N equal stars uniform on the sphere: E[I − r rᵀ] = (2/3) I, so F → (2/3) N f I and
    # tr P → 9 / (2 N f). Checked with the six ±axis directions, where it is exact.
    r = np.vstack([np.eye(3), -np.eye(3)])
    f = np.full(6, 4.0)
    fm = np.asarray(bound.attitude_fisher(r, f))
    np.testing.assert_allclose(fm, (2 / 3) * 6 * 4.0 * np.eye(3), atol=1e-12)
    np.testing.assert_allclose(bound.theta_rms(fm) ** 2, 9 / (2 * 6 * 4.0), rtol=1e-12)


def test_matches_explicit_sum_and_inverse():
    r, f = _random_unit(50), np.random.default_rng(1).uniform(1, 2, 50)
    ref = sum(fi * (np.eye(3) - np.outer(ri, ri)) for ri, fi in zip(r, f, strict=True))
    fm = np.asarray(bound.attitude_fisher(r, f))
    np.testing.assert_allclose(fm, ref, rtol=1e-12)
    np.testing.assert_allclose(
        bound.theta_rms(fm), np.sqrt(np.trace(np.linalg.inv(ref))), rtol=1e-10
    )


@pytest.mark.parametrize(
    "r", [np.array([[0, 0, 1.0]]), np.array([[0, 0, 1.0], [0, 0, -1.0]]), np.zeros((0, 3))]
)
def test_degenerate_geometry_is_infinite(r):
    # one line of sight leaves rotation about it unobservable: θ = inf, not a garbage number
    assert np.isinf(float(bound.theta_rms(bound.attitude_fisher(r, np.ones(len(r))))))


def test_mask_and_g_constant():
    r, f = _random_unit(20), np.ones(20)
    mask = np.arange(20) < 10
    np.testing.assert_allclose(
        bound.attitude_fisher(r, f, mask), bound.attitude_fisher(r[:10], f[:10])
    )
    t, c = np.full(20, 6000.0), np.full(20, 1e-18)
    g = float(bound.g_constant(r, t, c))
    theta = float(bound.theta_rms(bound.attitude_fisher(r, bound.centroid_fisher(t, c, 0.2, 0.5))))
    np.testing.assert_allclose(float(bound.theta_from_g(g, 0.2, 0.5)), theta, rtol=1e-12)
