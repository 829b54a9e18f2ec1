"""The attitude conventions (``startrack_jax.attitude`` docstring) and ``scoring.score``."""

from __future__ import annotations

from types import SimpleNamespace

import jax
import numpy as np
from scipy.spatial.transform import Rotation

import bound
from startrack_jax.attitude import (
    attitude_error,
    pointing_attitude,
    quaternion_to_matrix,
    random_rotations,
)
from startrack_jax.scoring import score
from startrack_jax.starid.config import Status


def test_quaternions_are_scalar_first_and_passive():
    # reference: scipy (scalar last, active); ours is the transpose of scipy's matrix
    q = np.random.default_rng(0).normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ours = np.asarray(quaternion_to_matrix(q))
    scipy_active = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(ours, np.swapaxes(scipy_active, 1, 2), atol=1e-15)


def test_pointing_attitude_is_bound_boresight_frames_in_degrees():
    ra, dec, roll = 305.0, 40.0, 20.0
    a = pointing_attitude(ra, dec, roll)
    np.testing.assert_array_equal(
        a, np.asarray(bound.boresight_frames(*np.radians([ra, dec, roll])))[0]
    )
    z = [
        np.cos(np.radians(dec)) * np.cos(np.radians(ra)),
        np.cos(np.radians(dec)) * np.sin(np.radians(ra)),
        np.sin(np.radians(dec)),
    ]
    np.testing.assert_allclose(a[2], z, atol=1e-15)  # boresight
    east = pointing_attitude(ra, dec)[0]
    np.testing.assert_allclose(
        east, [-np.sin(np.radians(ra)), np.cos(np.radians(ra)), 0], atol=1e-15
    )  # roll 0: x east
    np.testing.assert_allclose(a @ a.T, np.eye(3), atol=1e-15)


def test_attitude_error_numpy_is_batch_independent_and_matches_jax():
    t = np.asarray(random_rotations(jax.random.PRNGKey(0), 300))
    e = t + np.random.default_rng(1).normal(size=t.shape) * 1e-5
    for exact in (False, True):
        whole = attitude_error(t, e, exact)
        assert isinstance(whole, np.ndarray)
        parts = np.concatenate(
            [attitude_error(t[i : i + 7], e[i : i + 7], exact) for i in range(0, 300, 7)]
        )
        np.testing.assert_array_equal(parts, whole)
        jx = np.asarray(attitude_error(jax.numpy.asarray(t), e, exact))
        np.testing.assert_allclose(jx, whole, rtol=1e-6 if exact else 1e-14)


def test_score_definitions():
    # scene 0: identified, star 0 right, star 1 a false star given an id, star 2 not in the
    # identification catalogue and unidentified; scene 1: truncated; scene 2: overflow
    eye = np.broadcast_to(np.eye(3), (3, 3, 3))
    scenes = SimpleNamespace(mask=np.array([[1, 1, 1, 0]] * 3, bool))
    truth = SimpleNamespace(
        ids=np.array([[4, -1, 2, -1]] * 3), attitudes=eye, truncated=np.array([False, True, False])
    )
    result = SimpleNamespace(
        ids=np.array([[7, 3, -1, -1]] * 3),
        attitudes=eye,
        status=np.array([Status.IDENTIFIED, Status.IDENTIFIED, Status.OVERFLOW]),
    )
    id_map = np.array([0, 1, -1, 3, 7])  # observation row → identification row
    s = score(scenes, truth, result, id_map)
    np.testing.assert_array_equal(s.scored, [True, False, False])
    np.testing.assert_array_equal(s.overflow, [False, False, True])
    np.testing.assert_array_equal(s.identified, [True, True, False])
    np.testing.assert_array_equal(s.error, [0.0, 0.0, np.nan])
    np.testing.assert_array_equal(s.true_ids[0], [7, -1, -1, -1])
    np.testing.assert_array_equal(s.correct[0], [True, False, False, False])
    np.testing.assert_array_equal(s.incorrect[0], [False, True, False, False])
    np.testing.assert_array_equal(s.false_star[0], [False, True, False, False])
    np.testing.assert_array_equal(s.not_in_catalogue[0], [False, False, True, False])
    assert jax.tree.structure(s).num_leaves == len(s._fields)  # a named pytree
