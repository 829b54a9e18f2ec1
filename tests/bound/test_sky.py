import numpy as np
import pytest

import bound
from startrack_jax.cli import main


def test_boresight_frames_are_rotations_pointing_at_target():
    ra, dec, roll = np.array([0.3, 2.0]), np.array([-0.5, 1.2]), np.array([0.0, 0.7])
    frames = np.asarray(bound.boresight_frames(ra, dec, roll))
    for f, a, d in zip(frames, ra, dec, strict=True):
        np.testing.assert_allclose(f @ f.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(f) == pytest.approx(1.0)
        np.testing.assert_allclose(f[2], [np.cos(d) * np.cos(a), np.cos(d) * np.sin(a), np.sin(d)])


def test_fov_bound_matches_brute_force_selection():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(5000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = rng.uniform(1, 10, 5000)
    ra, dec, roll = np.array([0.1, 4.0, 1.0]), np.array([0.2, -1.0, 1.5]), np.array([0.0, 0.3, 1])
    theta, count = bound.fov_bound(v, f, (ra, dec), fov=np.deg2rad(15.0), roll=roll, chunk=2)
    frames = np.asarray(bound.boresight_frames(ra, dec, roll))
    tan_half = np.tan(np.deg2rad(7.5))
    for k in range(3):
        loc = v @ frames[k].T
        inside = (
            (loc[:, 2] > 0)
            & (np.abs(loc[:, 0]) <= tan_half * loc[:, 2])
            & (np.abs(loc[:, 1]) <= tan_half * loc[:, 2])
        )
        assert count[k] == inside.sum()
        ref = float(bound.theta_rms(bound.attitude_fisher(v[inside], f[inside])))
        np.testing.assert_allclose(theta[k], ref, rtol=1e-10)


def test_empty_fov_is_infinite_and_nan_information_is_refused():
    v = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    theta, count = bound.fov_bound(v, np.ones(2), (0.0, -np.pi / 2), fov=np.deg2rad(5.0))
    assert count[0] == 0 and np.isinf(theta[0])
    with pytest.raises(ValueError, match="non-finite"):
        bound.fov_bound(v, np.array([1.0, np.nan]), (0.0, 0.0), fov=np.deg2rad(5.0))


def test_cli_bound_prints_theta_and_g(capsys):
    assert (
        main(
            [
                "bound",
                "--diameter",
                "0.05",
                "--exposure",
                "0.2",
                "--catalog",
                "gaia",
                "--fov",
                "20",
                "--dec",
                "45",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "theta_rms,min" in out and "arcsec" in out and "G =" in out
    assert main(["bound", "--diameter", "0", "--exposure", "1"]) == 2
