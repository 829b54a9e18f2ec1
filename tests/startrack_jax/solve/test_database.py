"""Solver databases: the magnitude limit from Eq. 3.1, pairs and neighbour table against a
brute-force count, and the on-disk cache (reused, rebuilt when a parameter changes)."""

import math

import numpy as np
import pytest

from startrack_jax.solve.database import (
    SKY_DEG2,
    diagonal_deg,
    load_solver_database,
    magnitude_for_density,
)

from .conftest import EPOCH


def test_magnitude_limit_for_an_exact_power_law():
    # magnitudes with N(< m) = 10^(0.5 m) exactly: the field holds stars_per_field stars at
    # m = 2 log10(n_sky)
    n = 10**4
    m = 2 * np.log10(np.arange(1, n + 1))
    m_lim = magnitude_for_density(m, 10.0, 11.4, 0.75)
    n_sky = 10.0 * SKY_DEG2 / (11.4 * 11.4 * 0.75)
    assert m_lim == pytest.approx(2 * math.log10(n_sky), abs=0.02)


def test_diagonal():
    # a 4:3 frame of 11.4°: corners at atan(tan(5.7°)·1.25) from the centre
    assert diagonal_deg(11.4, 0.75) == pytest.approx(
        2 * math.degrees(math.atan(math.tan(math.radians(5.7)) * 1.25))
    )


def test_pairs_and_neighbours_brute_force(fov_databases):
    db = fov_databases[0]
    rng = np.random.default_rng(0)
    for star in rng.choice(len(db.vectors), 20, replace=False):
        theta = np.arccos(np.clip(db.vectors @ db.vectors[star], -1, 1))
        want = np.flatnonzero(
            (theta >= math.radians(db.min_sep_deg)) & (theta <= math.radians(db.max_sep_deg))
        )
        want = want[want != star]
        got, got_theta = db.neighbours(star)
        assert sorted(got.tolist()) == sorted(want.tolist())
        assert np.all(np.diff(got_theta) >= 0)
    assert np.all(np.diff(db.pair_theta) >= 0)
    assert np.all(np.diff(db.nbr_key) >= 0)


def test_cache_reused_and_rebuilt(tmp_path):
    a = load_solver_database(11.0, 12.0, 0.75, EPOCH, cache_dir=tmp_path)
    files = sorted(tmp_path.glob("solver-db-*.npz"))
    assert len(files) == 1
    b = load_solver_database(11.0, 12.0, 0.75, EPOCH, cache_dir=tmp_path)
    np.testing.assert_array_equal(a.pair_theta, b.pair_theta)
    assert a.magnitude_limit == b.magnitude_limit
    load_solver_database(11.0, 12.0, 0.75, EPOCH + 10, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("solver-db-*.npz"))) == 2  # another epoch: another database
    files[0].write_bytes(b"damaged")
    c = load_solver_database(11.0, 12.0, 0.75, EPOCH, cache_dir=tmp_path)  # rebuilt
    np.testing.assert_array_equal(a.verify_ids, c.verify_ids)
    assert not list(tmp_path.glob(".solver-db-*"))  # no temporary file left
