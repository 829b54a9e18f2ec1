"""Tracking mode (``starid.tracking``): the JAX tracker against its numpy oracle, calibration of
its false-match probability on hostile scenes, bad input, reacquisition and the slew runner."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from startrack_jax import observe as ob
from startrack_jax.attitude import attitude_error
from startrack_jax.presets import thesis_setup
from startrack_jax.sky_cells import cell_of, cube_cells
from startrack_jax.starid import (
    PyramidConfig,
    Status,
    build_database,
    identify,
    prepare_database,
)
from startrack_jax.starid import tracking as tr
from startrack_jax.starid.config import ARCSEC
from startrack_jax.starid.false_match import binomial_tail

from .compile_count import compiles
from .test_starid_acceptance import _tangent
from .test_starid_reference import _working
from .tracking_oracle import track_scene

SIGMA = 100.0  # [″] centroid noise taken by the tracker (the Table 5.9 model's, V <= 6)


@pytest.fixture(scope="module")
def setup():
    s = thesis_setup("magnitude", PyramidConfig.v03(), false_star_rate=2.0)
    return s, tr.prepare_tracking(s.database, 2.0)


def _perturbed(rng, attitudes, angle_deg):
    axes = rng.normal(size=(len(attitudes), 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turn = Rotation.from_rotvec(axes * math.radians(angle_deg)).as_matrix()
    return np.einsum("bij,bjk->bik", np.asarray(attitudes), turn)


def _scenes(setup, n, seed):
    s, _ = setup
    return ob.simulate(s.index, s.observation, jax.random.PRNGKey(seed), n)


@pytest.mark.parametrize("withhold", [False, True])
def test_tracker_equals_numpy_oracle(setup, withhold):
    s, tdb = setup
    scenes, truth = _scenes(setup, 400, 3)
    rng = np.random.default_rng(0)
    # even scenes: 1° off, told 1.0–1.8°; odd: 0.05° off, told 0–0.8° (some told too little)
    even = np.arange(400) % 2 == 0
    error = rng.uniform(0.0, 0.8, 400) + 1.0 * even
    prior = np.where(
        even[:, None, None],
        _perturbed(rng, truth.attitudes, 1.0),
        _perturbed(rng, truth.attitudes, 0.05),
    )
    cfg = tr.TrackingConfig(centroid_sigma_arcsec=SIGMA, withhold_confusable=withhold)
    got = tr.track(tdb, scenes, prior, error, cfg)
    cat = np.asarray(s.database.vectors)
    # the rule written out: a close neighbour within 2 k σ (no magnitude filter here)
    near = np.asarray(s.database.close_separations) < 2 * 5.0 * SIGMA * ARCSEC
    withheld = near.any(axis=1) if withhold else None

    def density_at(boresight):
        return float(tdb.cell_density[int(cell_of(jnp.asarray(boresight), tdb.grid))])

    v = np.where(np.asarray(scenes.mask)[..., None], np.asarray(scenes.vectors), np.nan)
    for i in range(400):
        e = math.radians(error[i])
        ids, status, att, prob, k = track_scene(
            v[i], None, cat, None, prior[i], e, SIGMA, density_at=density_at, withheld=withheld
        )
        assert int(got.status[i]) == status, i
        np.testing.assert_array_equal(np.asarray(got.ids[i]), ids, err_msg=str(i))
        assert int(got.n_matched[i]) == k
        # binomial tail: summed terms vs scipy's, rounding only
        np.testing.assert_allclose(float(got.false_match[i]), prob, rtol=1e-9, atol=1e-300)
        if status == Status.IDENTIFIED:
            # two Gauss–Newton steps per pass vs the SVD optimum (module docstring)
            assert np.max(np.abs(np.asarray(got.attitudes[i]) - att)) < 1e-9
    status = np.asarray(got.status)
    assert np.mean(status[~even] == Status.IDENTIFIED) > 0.9  # the oracle saw real work
    assert np.any(status[even] == Status.REJECTED)  # wide windows: chance too likely
    if withhold:  # the rule was exercised, and no withheld star is an id
        ids = np.asarray(got.ids)
        assert not withheld[ids[ids >= 0]].any()
        plain = np.asarray(tr.track(tdb, scenes, prior, error, tr.TrackingConfig(SIGMA)).ids)
        assert withheld[plain[plain >= 0]].any()


def test_a_star_beside_a_catalogue_star_it_is_not_is_withheld():
    """Catalogue: stars A–F and R. Seen: A–F and X, a star fainter than the identification
    catalogue, 300″ from R (R itself not detected): X is the only star near its prediction, so
    without the rule it is associated with R; with it R (a neighbour within 2 k σ = 1000″) is
    never associated, and the scene is still identified from A–F."""
    x = np.array([-5.0, 0.0, 6.0, -2.0, 3.0, -4.0, 2.0])  # A–F, R [deg]
    y = np.array([0.0, 4.0, -1.0, -4.0, 5.0, 3.0, 3.0])
    sky = _tangent(x, y)
    faint = _tangent(np.array([2.0 + 300.0 / 3600]), np.array([3.0]))  # X
    db = build_database(_working(sky), 25.457, neighbours=_working(np.concatenate([sky, faint])))
    tdb = tr.prepare_tracking(db, 1.0)
    seen = np.concatenate([sky[:6], faint])
    scenes = ob.Scenes.from_arrays(seen[None], np.full((1, 7), 4.0), np.ones((1, 7), bool))
    for rule, want_x in ((False, 6), (True, -1)):
        cfg = tr.TrackingConfig(SIGMA, withhold_confusable=rule)
        out = tr.track(tdb, scenes, np.eye(3), 0.05, cfg)
        assert int(out.status[0]) == Status.IDENTIFIED
        np.testing.assert_array_equal(np.asarray(out.ids[0]), [0, 1, 2, 3, 4, 5, want_x])
    with pytest.raises(ValueError, match="withhold_confusable"):  # 2 k σ beyond the table
        tr.track(tdb, scenes, np.eye(3), 0.05, tr.TrackingConfig(200.0, withhold_confusable=True))


def test_cell_table_holds_every_star_within_the_window(setup):
    s, tdb = setup
    cat = np.asarray(s.database.vectors)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(5000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    window = tdb.max_window
    cells = np.asarray(jax.vmap(lambda x: cell_of(x, tdb.grid))(jnp.asarray(d)))
    table = np.asarray(tdb.cell_stars)
    for x, c in zip(d, cells, strict=True):
        near = set(np.flatnonzero(cat @ x >= math.cos(window)))
        assert near <= set(table[c])
    # the density: stars within the radius of each cell centre, counted by brute force
    centres, _ = cube_cells(tdb.grid)
    r = math.radians(s.database.max_sep_deg / 2)
    for c in rng.integers(0, len(centres), 50):
        count = np.sum(cat @ centres[c] >= math.cos(r))
        want = max(count / (2 * math.pi * (1 - math.cos(r))), 1 / (4 * math.pi))
        assert float(tdb.cell_density[c]) == pytest.approx(want, rel=1e-12)


def test_binomial_tail_sum_equals_incomplete_beta():
    k, n, p = np.meshgrid(
        np.arange(-1, 18), np.arange(0, 17), [0.0, 1e-9, 1e-3, 0.3, 1.0], indexing="ij"
    )
    want = np.where(k <= 0, 1.0, stats.binom.sf(k - 1, n, p))
    for got in (binomial_tail(k, n, p), binomial_tail(k, n, p, n_max=16)):
        np.testing.assert_allclose(np.asarray(got), want, rtol=1e-12, atol=1e-15)


def _calibration_counts(p_values, alphas):
    return np.array([np.sum(p_values <= a) for a in alphas])


def test_false_match_probability_is_calibrated_on_hostile_scenes(setup):
    """1e5 hostile scenes: random points under random priors (every answer is wrong), and
    real-sky scenes whose prior is 3° off while the tracker is told 0.3° (an answer is wrong
    when its attitude is > 1° off; near the rotation axis the prior can still be good enough).
    The rate of wrong answers with P ≤ α must not exceed 2α (issue 11: not optimistic by more
    than 2×) beyond binomial fluctuation (one-sided, at 1e-3) in any decade."""
    s, tdb = setup
    rng = np.random.default_rng(2)
    n = 50_000
    half = math.tan(math.radians(s.observation.fov_deg / 2))
    v = np.concatenate([rng.uniform(-half, half, (n, 12, 2)), np.ones((n, 12, 1))], -1)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    points = ob.Scenes.from_arrays(
        v, np.sort(rng.uniform(1, 5, (n, 12)), 1), np.ones((n, 12), bool)
    )
    cfg = tr.TrackingConfig(centroid_sigma_arcsec=SIGMA, max_false_match=1.0)
    p_points = tr.track(tdb, points, Rotation.random(n, random_state=rng).as_matrix(), 0.5, cfg)
    sky, truth = _scenes(setup, n, 4)
    p_sky = tr.track(tdb, sky, _perturbed(rng, truth.attitudes, 3.0), 0.3, cfg)
    err_deg = np.degrees(attitude_error(np.asarray(truth.attitudes), np.asarray(p_sky.attitudes)))
    wrong_points = np.asarray(p_points.status) == Status.IDENTIFIED
    wrong_sky = (np.asarray(p_sky.status) == Status.IDENTIFIED) & ~(err_deg <= 1.0)
    alphas = 10.0 ** -np.arange(1, 6)
    for result, wrong in ((p_points, wrong_points), (p_sky, wrong_sky)):
        counts = _calibration_counts(np.asarray(result.false_match)[wrong], alphas)
        for a, c in zip(alphas, counts, strict=True):
            assert stats.binom.sf(c - 1, n, min(1.0, 2 * a)) > 1e-3, (a, c)


def test_bad_input(setup):
    s, tdb = setup
    scenes, truth = _scenes(setup, 8, 5)
    att = np.asarray(truth.attitudes)
    cfg = tr.TrackingConfig(centroid_sigma_arcsec=SIGMA)
    clean = tr.track(tdb, scenes, att, 0.1, cfg)
    # NaN / inf in masked entries and in unmasked ones (treated as masked)
    v = np.asarray(scenes.vectors).copy()
    mask = np.asarray(scenes.mask).copy()
    v[~mask] = np.nan
    dirty = tr.track(tdb, ob.Scenes(v, scenes.magnitudes, scenes.colours, mask), att, 0.1, cfg)
    np.testing.assert_array_equal(np.asarray(dirty.ids), np.asarray(clean.ids))
    np.testing.assert_array_equal(np.asarray(dirty.attitudes), np.asarray(clean.attitudes))
    first = int(np.flatnonzero(mask[0])[0])
    v2, m2 = v.copy(), mask.copy()
    v2[0, first] = np.inf
    m2[0, first] = False
    a = tr.track(tdb, ob.Scenes(v2, scenes.magnitudes, scenes.colours, mask), att, 0.1, cfg)
    b = tr.track(tdb, ob.Scenes(v2, scenes.magnitudes, scenes.colours, m2), att, 0.1, cfg)
    np.testing.assert_array_equal(np.asarray(a.ids), np.asarray(b.ids))
    # no prior: a defined status, never an attitude
    none = tr.track(tdb, scenes, np.full((8, 3, 3), np.nan), 0.1, cfg)
    assert np.all(np.asarray(none.status) == Status.NO_MATCH)
    assert np.all(np.isnan(np.asarray(none.attitudes)))
    with pytest.raises(ValueError, match="rotation"):
        tr.track(tdb, scenes, att * 1.01, 0.1, cfg)
    with pytest.raises(ValueError, match="rotation"):
        tr.track(tdb, scenes, att * np.array([-1.0, 1.0, 1.0]), 0.1, cfg)
    with pytest.raises(ValueError, match=">= 0"):
        tr.track(tdb, scenes, att, -0.1, cfg)
    with pytest.raises(ValueError, match="max_window"):
        tr.track(tdb, scenes, att, 5.0, cfg)
    with pytest.raises(ValueError, match="shape|must be"):
        tr.track(tdb, scenes, att[:3], 0.1, cfg)
    for bad in (
        dict(centroid_sigma_arcsec=-1.0),
        dict(k_sigma=np.nan),
        dict(max_false_match=2.0),
        dict(min_matches=1),
    ):
        with pytest.raises(ValueError, match="TrackingConfig"):
            tr.TrackingConfig(**bad)
    with pytest.raises(ValueError, match="max_window_deg"):
        tr.prepare_tracking(s.database, 0.0)


def test_sweep_compiles_once(setup):
    _, tdb = setup
    scenes, truth = _scenes(setup, 16, 6)
    tr.track(tdb, scenes, truth.attitudes, 0.1, tr.TrackingConfig(SIGMA, k_sigma=2.0))
    before = compiles()
    for k in np.linspace(3.0, 8.0, 6):
        tr.track(tdb, scenes, truth.attitudes, 0.1, tr.TrackingConfig(SIGMA, k_sigma=k))
    assert compiles() == before


def test_reacquire_runs_lost_in_space_on_the_failed_scenes(setup):
    s, tdb = setup
    scenes, truth = _scenes(setup, 64, 7)
    prior = np.asarray(truth.attitudes).copy()
    prior[::4] = np.nan  # no prior for a quarter of the scenes
    pyramid = dataclasses.replace(PyramidConfig.v03(), mirror_test=True)
    db = prepare_database(s.database, pyramid.tolerance_arcsec)
    cfg = tr.TrackingConfig(centroid_sigma_arcsec=SIGMA)
    out = tr.track(tdb, scenes, prior, 0.1, cfg, fallback=(db, pyramid))
    lis = identify(db, scenes, pyramid)
    lost = np.asarray(out.lost_in_space)
    assert lost[::4].all()
    np.testing.assert_array_equal(np.asarray(out.ids)[lost], np.asarray(lis.ids)[lost])
    np.testing.assert_array_equal(np.asarray(out.status)[lost], np.asarray(lis.status)[lost])


def test_slew_runner_quick(tmp_path):
    from startrack_jax.runners.tracking import TrackingSequences, run_tracking_sequences

    p = TrackingSequences(n_sequences=200, n_frames=6, lost_frame_rate=0.05)
    q = run_tracking_sequences(p, seed=3).quantities
    assert q["frames"] == 1200
    assert q["gross misidentifications (> 1 deg), tracking"] == 0
    assert q["frames answered by tracking"] > 0.7 * q["frames"]
    # tracking answers at least as often as lost in space on the same frames (the prior helps)
    assert q["success rate, tracking"] >= q["success rate, lost in space"] - 3 * math.sqrt(
        0.01 / q["frames"]
    )
