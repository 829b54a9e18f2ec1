"""Reference Pyramid (thesis ch. 5): k-vector, pair database, the sequential identifier and the
Wahba/SVD attitude."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from startrack_jax import observe as ob
from startrack_jax.attitude import attitude_error, estimate_attitude
from startrack_jax.catalog import WorkingCatalog, load_hipparcos2, merge_close_stars
from startrack_jax.starid.config import ARCSEC, PyramidConfig, Status
from startrack_jax.starid.kvector import build_kvector, kvector_query, kvector_window
from startrack_jax.starid.pairs import build_database, fov_diagonal_deg
from startrack_jax.starid.reference import identify_reference, identify_scene

FOV = 25.457  # §5.4.2


# ----------------------------------------------------------------------------- k-vector


def _check_query(kv, y, lo, hi):
    s, e = kvector_query(kv, lo, hi)
    want = y[(y >= lo) & (y <= hi)]
    np.testing.assert_array_equal(kv.values[s:e], want)
    if len(want):
        assert (s, e) == (np.searchsorted(y, lo, "left"), np.searchsorted(y, hi, "right"))
    else:
        assert s == e
    ws, we = kvector_window(kv, lo, hi)
    rs, re_ = kvector_query(kv, lo, hi, purge=False)
    assert (rs, re_) == (int(ws), int(we))
    assert rs <= s and e <= re_ or s == e  # the raw window is a superset


@pytest.mark.parametrize("ratio", [0.004, 0.7, 1.5, 4.0])
def test_kvector_matches_searchsorted_on_random_data(ratio):
    rng = np.random.default_rng(1)
    y = np.sort(np.round(rng.normal(0.3, 0.2, 3000), 3))  # many duplicates
    kv = build_kvector(y, ratio)
    assert kv.size == max(2, round(ratio * len(y)))
    assert kv.k[0] == 0 and kv.k[-1] == len(y) and np.all(np.diff(kv.k) >= 0)
    # K[j] = #{y < z(j)}, z(0) < y₀ and z(m−1) > y_{n−1}
    np.testing.assert_array_equal(kv.k[1:-1], np.searchsorted(y, kv.z(np.arange(1, kv.size - 1))))
    assert kv.z(0) < y[0] and kv.z(kv.size - 1) > y[-1]
    for _ in range(300):
        lo, hi = np.sort(rng.uniform(-0.5, 1.1, 2))
        _check_query(kv, y, lo, hi)
    for v in y[::97]:  # intervals ending exactly on (duplicated) values
        _check_query(kv, y, v, v)
        _check_query(kv, y, v - 0.01, v)
        _check_query(kv, y, v, v + 0.01)


def test_kvector_edge_cases():
    y = np.array([0.1, 0.2, 0.2, 0.2, 0.5, 0.9])
    kv = build_kvector(y)
    assert kvector_query(kv, 0.3, 0.2)[0] == kvector_query(kv, 0.3, 0.2)[1]  # lo > hi
    assert kvector_query(kv, 0.3, 0.4)[1] - kvector_query(kv, 0.3, 0.4)[0] == 0  # a gap
    assert kvector_query(kv, -5.0, -1.0) == (0, 0)  # below the data
    assert kvector_query(kv, 1.0, 5.0) == (6, 6)  # above
    assert kvector_query(kv, -np.inf, np.inf) == (0, 6)
    assert kvector_query(kv, 0.2, 0.2) == (1, 4)  # duplicates
    assert kvector_query(kv, 0.1, 0.9) == (0, 6)  # the ends, exactly
    s, e = kvector_query(kv, np.nan, 0.5)
    assert s == e
    for lo, hi in [(0.15, 0.55), (0.2, 0.9), (0.0, 0.1), (0.9, 0.9)]:
        _check_query(kv, y, lo, hi)
    const = build_kvector(np.full(5, 0.7))  # all equal
    assert kvector_query(const, 0.7, 0.7) == (0, 5)
    assert kvector_query(const, 0.71, 0.8)[1] - kvector_query(const, 0.71, 0.8)[0] == 0
    single = build_kvector([0.4])
    assert single.size == 2 and kvector_query(single, 0.0, 1.0) == (0, 1)
    empty = build_kvector(np.empty(0))
    assert kvector_query(empty, -1.0, 1.0) == (0, 0)
    with pytest.raises(ValueError):
        build_kvector([0.3, 0.1])
    with pytest.raises(ValueError):
        build_kvector([0.1, np.nan])


def test_kvector_size_of_the_thesis_configuration():
    kv = build_kvector(np.linspace(0.8, 1.0, 129_678), 1.5)
    assert kv.size == 194_517  # §5.4.2


# ----------------------------------------------------------------------------- database


def _sphere(n, rng):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _working(vectors, magnitudes=None, colours=None):
    n = len(vectors)
    return WorkingCatalog(
        catalog="test",
        epoch=2000.0,
        ids=np.arange(n, dtype=np.int64) + 1,
        vectors=np.asarray(vectors, float),
        band="V",
        magnitudes=np.full(n, 4.0) if magnitudes is None else np.asarray(magnitudes, float),
        colour_bands=(("B", "V"),),
        colours=np.zeros((n, 1)) if colours is None else np.asarray(colours, float).reshape(n, 1),
    )


def test_database_equals_brute_force_on_a_small_catalogue():
    rng = np.random.default_rng(5)
    cat = _working(_sphere(400, rng))
    db = build_database(cat, FOV)
    assert db.max_sep_deg == fov_diagonal_deg(FOV) == pytest.approx(35.43175, abs=1e-5)
    assert db.min_sep_deg == pytest.approx(1.06295, abs=1e-5)  # §5.4.2
    g = cat.vectors @ cat.vectors.T
    iu = np.triu_indices(len(cat), 1)
    theta = np.degrees(np.arccos(np.clip(g[iu], -1, 1)))
    use = (theta >= db.min_sep_deg) & (theta <= db.max_sep_deg)
    assert db.n_pairs == np.count_nonzero(use) > 1000
    want = {(int(a), int(b)) for a, b in zip(iu[0][use], iu[1][use], strict=True)}
    pairs = db.pair_indices()
    assert {(int(a), int(b)) for a, b in pairs} == want
    assert db.pairs.ndim == 1 and len(db.pairs) == 2 * db.n_pairs  # interleaved (§5.3.3)
    np.testing.assert_array_equal(db.pairs[0::2], pairs[:, 0])
    assert np.all(pairs[:, 0] < pairs[:, 1]) and np.all(np.diff(db.cosines) >= 0)
    np.testing.assert_allclose(
        db.cosines, np.sum(cat.vectors[pairs[:, 0]] * cat.vectors[pairs[:, 1]], 1), atol=1e-15
    )
    assert db.kvector.size == round(1.5 * db.n_pairs)
    # other min_sep and size ratio
    db2 = build_database(cat, FOV, min_sep_deg=5.0, size_ratio=0.5)
    assert db2.n_pairs == np.count_nonzero((theta >= 5.0) & (theta <= db.max_sep_deg))
    assert db2.kvector.size == round(0.5 * db2.n_pairs)


@pytest.fixture(scope="module")
def merged():
    table, _ = merge_close_stars(load_hipparcos2(), 0.05)
    return table


@pytest.fixture(scope="module")
def table5(merged):
    return merged.select(merged.magnitude("V") <= 5.0)


@pytest.fixture(scope="module")
def database(table5):
    return build_database(table5, FOV)


def test_star_table_input_and_thesis_configuration(table5, database):
    # merged Hipparcos-2, V ≤ 5: 1653 stars → 136,080 pairs (the thesis' catalogue: 1612 stars,
    # 129,678 pairs, §5.4.2); k-vector 1.5 × pairs.
    assert database.n_stars == len(table5) == 1653
    assert database.n_pairs == 136_080
    assert database.kvector.size == round(1.5 * 136_080)
    np.testing.assert_array_equal(database.ids, table5.ids)
    assert database.colour_bands == (("B", "V"), ("V", "I"))
    small = table5.select(table5.magnitude("V") <= 3.0)
    db = build_database(small, FOV)
    v = small.unit_vectors()
    theta = np.degrees(np.arccos(np.clip((v @ v.T)[np.triu_indices(len(v), 1)], -1, 1)))
    assert db.n_pairs == np.count_nonzero((theta >= db.min_sep_deg) & (theta <= db.max_sep_deg))


# ----------------------------------------------------------------------------- attitude


def test_estimate_attitude_recovers_a_known_rotation():
    rng = np.random.default_rng(2)
    a = Rotation.random(random_state=3).as_matrix()
    r = _sphere(12, rng)
    b = r @ a.T
    np.testing.assert_allclose(estimate_attitude(b, r), a, atol=1e-13)
    w = rng.uniform(0.1, 2.0, 12)
    np.testing.assert_allclose(estimate_attitude(b, r, w), a, atol=1e-13)
    np.testing.assert_allclose(estimate_attitude(b[:2], r[:2]), a, atol=1e-12)  # two stars
    # noisy: the weighted least-squares optimum is near the truth; always a proper rotation
    noisy = b + rng.normal(0, 1e-4, b.shape)
    est = estimate_attitude(noisy, r)
    assert np.linalg.det(est) == pytest.approx(1.0) and float(attitude_error(a, est)) < 1e-4
    # batched
    rots = Rotation.random(4, random_state=4).as_matrix()
    rr = np.stack([_sphere(5, rng) for _ in range(4)])
    bb = np.einsum("bij,bnj->bni", rots, rr)
    np.testing.assert_allclose(estimate_attitude(bb, rr), rots, atol=1e-13)


# ----------------------------------------------------------------------------- identifier


def _fov_vectors(n, rng, half=FOV / 2):
    t = math.tan(math.radians(half))
    uv = rng.uniform(-t, t, (n, 2))
    v = np.column_stack([uv, np.ones(n)])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_too_few_stars_and_false_stars(database):
    rng = np.random.default_rng(7)
    res = identify_scene(database, _fov_vectors(2, rng), np.full(2, 3.0))
    assert res.status == Status.TOO_FEW_STARS and res.n_kernels == 0
    assert np.all(res.ids == -1) and np.all(np.isnan(res.attitude))
    padded = identify_scene(
        database, _fov_vectors(5, rng), np.full(5, 3.0), mask=[True, False, False, True, False]
    )
    assert padded.status == Status.TOO_FEW_STARS
    for _ in range(20):  # four spikes: never identified
        res = identify_scene(database, _fov_vectors(4, rng), np.full(4, 3.0))
        assert res.status != Status.IDENTIFIED and np.all(res.ids == -1)
        assert res.n_kernels == 4
    many = _fov_vectors(10, rng)  # C(10, 3) = 120 kernels > 15
    res = identify_scene(database, many, np.full(10, 3.0), config=PyramidConfig(max_kernels=15))
    assert res.status == Status.GAVE_UP and res.n_kernels == 15
    res = identify_scene(database, many, np.full(10, 3.0), config=PyramidConfig(max_kernels=None))
    assert res.status in (Status.NO_MATCH, Status.AMBIGUOUS) and res.n_kernels == 120


def _synthetic_scene(seed=0):
    """A catalogue made of a 4-star pattern P, a congruent copy, a mirror copy and a magnitude-
    distinct congruent copy, placed 90° apart; the observed scene is P in the tracker frame."""
    rng = np.random.default_rng(seed)
    pattern = _fov_vectors(4, rng, half=6.0)
    axes = [
        Rotation.identity(),
        Rotation.from_euler("y", 90, degrees=True),
        Rotation.from_euler("x", 90, degrees=True),
        Rotation.from_euler("y", -90, degrees=True),
    ]
    mirror = pattern * np.array([-1.0, 1.0, 1.0])
    blocks = [
        axes[0].apply(pattern),
        axes[1].apply(pattern),
        axes[2].apply(mirror),
        axes[3].apply(pattern),
    ]
    mags = np.concatenate(
        [[2.0, 3.0, 4.0, 2.5], [2.0, 3.0, 4.0, 2.5], [2.0, 3.0, 4.0, 2.5], [4.5, 1.0, 2.0, 4.8]]
    )
    return pattern, np.vstack(blocks), mags


def test_mirror_ambiguity_and_magnitude_filter():
    pattern, vectors, mags = _synthetic_scene()
    db = build_database(_working(vectors, mags), FOV)
    three = pattern[:3]
    # a mirror copy only: purged (n = 3 always checks handedness) → unique → identified
    db_mirror = build_database(_working(vectors[[0, 1, 2, 3, 8, 9, 10, 11]], mags[:8]), FOV)
    for cfg in (PyramidConfig(), PyramidConfig.v01()):
        res = identify_scene(db_mirror, three, mags[:3], config=cfg)
        assert res.status == Status.IDENTIFIED and list(res.ids) == [0, 1, 2]
        assert res.kernel == (0, 1, 2, -1)
        np.testing.assert_allclose(res.attitude, np.eye(3), atol=1e-12)
    # the mirror image of the scene matches nothing but the mirror copy
    res = identify_scene(db_mirror, three * [-1.0, 1.0, 1.0], mags[:3])
    assert res.status == Status.IDENTIFIED and list(res.ids) == [4, 5, 6]
    # three congruent copies with the same handedness: ambiguous (n = 3)
    res = identify_scene(db, three, mags[:3])
    assert res.status == Status.AMBIGUOUS and res.n_kernels == 1 and np.all(res.ids == -1)
    # the magnitude filter removes the magnitude-distinct copy, not the exact one
    res = identify_scene(db, three, mags[:3], config=PyramidConfig(magnitude_tolerance=0.9))
    assert res.status == Status.AMBIGUOUS
    # n = 4: each kernel ambiguous (copies 0 and 1 agree in magnitude) → AMBIGUOUS
    res = identify_scene(db, pattern, mags[:4], config=PyramidConfig(magnitude_tolerance=0.9))
    assert res.status == Status.AMBIGUOUS and res.n_kernels == 4
    # without copy 1: the magnitude filter makes it unique
    keep = [0, 1, 2, 3, 8, 9, 10, 11, 12, 13, 14, 15]
    db3 = build_database(_working(vectors[keep], mags[keep]), FOV)
    assert identify_scene(db3, pattern, mags[:4]).status == Status.AMBIGUOUS
    res = identify_scene(db3, pattern, mags[:4], config=PyramidConfig(magnitude_tolerance=0.9))
    assert res.status == Status.IDENTIFIED and list(res.ids) == [0, 1, 2, 3]
    assert res.kernel == (0, 1, 2, 3) and res.n_kernels == 1
    # colours: same pattern, colour-distinct copy
    cols = np.where(np.arange(len(keep)) >= 8, 1.5, 0.2)
    db4 = build_database(_working(vectors[keep], np.full(len(keep), 3.0), cols), FOV)
    res = identify_scene(
        db4,
        pattern,
        np.full(4, 3.0),
        np.full((4, 1), 0.2),
        config=PyramidConfig(colour_tolerances=(0.9,)),
    )
    assert res.status == Status.IDENTIFIED and list(res.ids) == [0, 1, 2, 3]


@pytest.fixture(scope="module")
def clean_scenes(table5):
    cfg = ob.ObservationConfig(
        m_offset=0.0, curves=ob.plain_curves(sigma_px=0.0, magnitude_limit=5.0)
    )
    index = ob.build_sky_index(table5, cfg)  # Truth.ids index table5 = the database's rows
    return ob.simulate(index, cfg, jax.random.PRNGKey(11), 240)


def test_noise_free_scenes_are_identified_exactly(database, clean_scenes):
    scenes, truth = clean_scenes
    mask, ids = np.asarray(scenes.mask), np.asarray(truth.ids)
    assert not np.any(np.asarray(truth.truncated))
    enough = mask.sum(1) >= 3
    assert enough.sum() >= 200
    res = identify_reference(database, scenes, PyramidConfig(max_kernels=None))
    assert np.all(res.status[enough] == Status.IDENTIFIED)
    assert np.all(res.status[~enough] == Status.TOO_FEW_STARS)
    got = res.ids >= 0
    np.testing.assert_array_equal(res.ids[got], ids[got])  # no wrong identity
    assert not np.any(got & ~mask)
    # every star left out is one Pyramid cannot name: closer than min_sep to a triad star, or
    # two catalogue stars fit its three separations within δθ (brute force over the catalogue)
    vec, cat = np.asarray(scenes.vectors), database.vectors
    delta = 170 * ARCSEC
    lo, hi = math.radians(database.min_sep_deg), math.radians(database.max_sep_deg)
    missed = np.argwhere(mask & ~got)
    for s, e in missed:
        tri = res.kernels[s, :3]
        obs = np.arccos(np.clip(vec[s, tri] @ vec[s, e], -1, 1))
        if obs.min() < lo:
            continue
        sep = np.arccos(np.clip(cat @ cat[res.ids[s, tri]].T, -1, 1))  # (N, 3)
        fits = np.all((np.abs(sep - obs) <= delta) & (sep >= lo) & (sep <= hi), axis=1)
        assert fits[ids[s, e]] and np.count_nonzero(fits) >= 2
    assert len(missed) < 0.02 * mask.sum()
    err = np.asarray(attitude_error(np.asarray(truth.attitudes), res.attitudes))
    assert np.max(err[enough]) < 1 * ARCSEC
    # the thesis' kernel limit gives up on few of them; PS finds them too
    limited = identify_reference(database, scenes, PyramidConfig(max_kernels=15))
    assert np.mean(limited.status[enough] == Status.IDENTIFIED) > 0.97
    ps = identify_reference(database, scenes, PyramidConfig(kernel_kind="PS", max_kernels=None))
    assert np.all(ps.status[enough] == Status.IDENTIFIED)
    assert np.all((ps.ids == ids) | (ps.ids == -1))


def test_mirrored_triads_are_purged(database, clean_scenes):
    # Three real stars and their mirror image (x → −x): the separations are the same, so only
    # the handedness test (Eq. 5.1) keeps the mirror image from taking the true identities.
    scenes, truth = clean_scenes
    vec, mag, ids = (np.asarray(a) for a in (scenes.vectors, scenes.magnitudes, truth.ids))
    n_true = 0
    for s in range(60):
        three = vec[s, :3]
        for cfg in (PyramidConfig(), PyramidConfig.v01()):
            res = identify_scene(database, three, mag[s, :3], config=cfg)
            assert res.status in (Status.IDENTIFIED, Status.AMBIGUOUS, Status.NO_MATCH)
            if res.status == Status.IDENTIFIED:
                np.testing.assert_array_equal(res.ids, ids[s, :3])
                n_true += 1
            res = identify_scene(database, three * [-1.0, 1.0, 1.0], mag[s, :3], config=cfg)
            assert not np.array_equal(res.ids, ids[s, :3])
    assert n_true > 40


def test_noisy_scenes_thesis_configuration(merged, database):
    # §5.4.2: observed from the V ≤ 7 catalogue (its first 1653 rows are the V ≤ 5 database,
    # both sorted brightest first), 128 px, m_offset −0.42, analytic curves, raster order
    v = merged.magnitude("V")
    table7 = merged.select(v <= 7.0)
    n5 = database.n_stars
    np.testing.assert_array_equal(table7.ids[:n5], database.ids)
    cfg = ob.ObservationConfig(resolution=128)
    scenes, truth = ob.simulate(ob.build_sky_index(table7, cfg), cfg, jax.random.PRNGKey(5), 300)
    ids = np.asarray(truth.ids)
    ids = np.where(ids < n5, ids, -1)  # stars fainter than V 5 are not in the database
    res = identify_reference(database, scenes, PyramidConfig())
    ok = res.status == Status.IDENTIFIED
    assert ok.mean() > 0.90
    wrong = (res.ids >= 0) & (res.ids != ids)
    assert wrong.sum() < 0.01 * (res.ids >= 0).sum()
    assert wrong.any(axis=1).mean() < 0.02
    err = np.degrees(np.asarray(attitude_error(np.asarray(truth.attitudes)[ok], res.attitudes[ok])))
    assert np.mean(err < 1.0) > 0.98
    too_few = np.asarray(scenes.mask).sum(1) < 3
    np.testing.assert_array_equal(res.status[too_few], Status.TOO_FEW_STARS)
    assert np.all(res.n_kernels <= 15)
