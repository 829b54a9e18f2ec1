"""The batched JAX Pyramid against the sequential numpy reference (the oracle): identical
identities, statuses, kernel counts and pyramids, scene by scene, on > 10^4 scenes."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from startrack_jax import observe as ob
from startrack_jax.catalog import load_hipparcos2, merge_close_stars
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import (
    PyramidConfig,
    Status,
    build_database,
    expected_time_to_discovery,
    identify,
    identify_reference,
    kernel_sequence,
    kvector_window,
    prepare_database,
    worst_case_failure_count_sum,
)
from startrack_jax.starid import pyramid as pyr
from startrack_jax.starid import pyramid_steps as steps
from startrack_jax.starid.config import ARCSEC
from startrack_jax.starid.device_database import band_capacity, device_kvector_window


def assert_same(ref, out, where=""):
    """Per-scene equality of the two identifiers' outputs."""
    got = pyr.as_numpy(out)
    bad = np.flatnonzero(
        (ref.status != got["status"])
        | np.any(ref.ids != got["ids"], axis=1)
        | (ref.n_kernels != got["n_kernels"])
        | np.any(ref.kernels != got["kernels"], axis=1)
    )
    assert len(bad) == 0, (
        f"{where}: {len(bad)} scenes differ, e.g. {bad[:5]}: status "
        f"{ref.status[bad[:5]]} vs {got['status'][bad[:5]]}"
    )
    ok = ref.status == Status.IDENTIFIED
    assert np.all(np.isnan(got["attitudes"][~ok]))
    # two SVD implementations of the same 3×3 problem: agreement to rounding
    np.testing.assert_allclose(got["attitudes"][ok], ref.attitudes[ok], rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def magnitude_setup():
    return thesis_setup("magnitude", PyramidConfig.v03(), false_star_rate=2.0)


@pytest.fixture(scope="module")
def position_setup():
    return thesis_setup("position")


def _scenes(setup, n, seed, **changes):
    cfg = dataclasses.replace(setup.observation, **changes)
    return ob.simulate(setup.index, cfg, jax.random.PRNGKey(seed), n)


# --------------------------------------------------------------------------- building blocks


def test_kernel_counter_follows_kernel_sequence():
    for kind in ("PS", "EPS"):
        for n in range(3, 22):
            want = kernel_sequence(kind, n)

            def step(state, _, n=n, kind=kind):
                return steps.next_kernel(state, jnp.int32(n), kind == "EPS"), jnp.stack(
                    steps.kernel_stars(state)
                )

            _, got = jax.lax.scan(step, steps.first_kernel(), None, length=len(want))
            np.testing.assert_array_equal(np.asarray(got), want, err_msg=f"{kind} n={n}")


def test_device_kvector_window_equals_numpy(magnitude_setup):
    db = magnitude_setup.database
    dd = prepare_database(db)
    rng = np.random.default_rng(3)
    lo = rng.uniform(0.80, 1.0, 500)
    hi = lo + rng.uniform(-1e-4, 3e-3, 500)  # some empty (lo > hi)
    want = kvector_window(db.kvector, lo, hi)
    got = device_kvector_window(dd, jnp.asarray(lo), jnp.asarray(hi))
    for w, g in zip(want, got, strict=True):
        np.testing.assert_array_equal(np.asarray(g), w)


def test_neighbour_table_covers_every_band(magnitude_setup):
    # the θ-bin range of star s around θ holds every neighbour of s within θ ± δθ (brute force
    # over the pair list), and never more than the capacity
    db = magnitude_setup.database
    dd = prepare_database(db, 170.0)
    pairs = db.pair_indices()
    theta = np.arccos(np.clip(db.cosines, -1, 1))
    rng = np.random.default_rng(4)
    stars = rng.integers(0, db.n_stars, 300)
    obs = rng.uniform(math.radians(db.min_sep_deg), math.radians(db.max_sep_deg), 300)
    first, count = steps.neighbours(dd, jnp.asarray(stars), jnp.asarray(obs), True)
    first, count = np.asarray(first), np.asarray(count)
    assert count.max() <= dd.capacity
    delta = 170 * ARCSEC
    nbr = np.asarray(dd.nbr_stars)
    for s, t, f, c in zip(stars, obs, first, count, strict=True):
        near = (np.abs(theta - t) <= delta) & ((pairs[:, 0] == s) | (pairs[:, 1] == s))
        want = set(np.where(pairs[near, 0] == s, pairs[near, 1], pairs[near, 0]).tolist())
        assert want <= set(nbr[f : f + c].tolist())
    # the capacity is the table's own maximum: a band somewhere reaches it
    assert dd.capacity == band_capacity(db, 170.0) >= 2


# --------------------------------------------------------------------------- equivalence


def test_identical_on_thesis_scenes_with_false_stars(magnitude_setup):
    # Table 5.9 configuration (v03, filters on) plus two false stars per scene on average
    setup = magnitude_setup
    scenes, truth = _scenes(setup, 4000, 21)
    spikes = (np.asarray(truth.ids) < 0) & np.asarray(scenes.mask)
    assert spikes.sum() > 4000
    cfg = setup.pyramid
    ref = identify_reference(setup.database, scenes, cfg)
    assert_same(ref, identify(setup.database, scenes, cfg), "v03 + false stars")
    counts = np.bincount(ref.status, minlength=6)
    assert counts[Status.IDENTIFIED] > 3000 and counts[Status.GAVE_UP] > 0


def test_identical_in_raster_order_v01_behaviour(position_setup):
    # Tables 5.3-5.4: raster order, mirror test skipped for a unique triangle when n > 3
    # (limited to 300 kernels so that the reference's no-match scenes stay cheap)
    setup = position_setup
    scenes, _ = _scenes(setup, 3000, 22)
    for cfg in (
        dataclasses.replace(PyramidConfig.v01(), max_kernels=300),
        PyramidConfig(max_kernels=15, mirror_check_all_triads=True),
    ):
        ref = identify_reference(setup.database, scenes, cfg)
        assert_same(ref, identify(setup.database, scenes, cfg), repr(cfg))


def test_identical_with_ps_kernels_and_many_spikes(magnitude_setup):
    # PS kernels, no kernel limit, magnitude filter, 10 brightest of which ~3 are spikes
    setup = magnitude_setup
    scenes, _ = _scenes(
        setup,
        2000,
        23,
        n_brightest=10,
        false_stars=ob.FalseStars(rate=3.0, magnitude_range=(1.0, 4.5)),
    )
    cfg = PyramidConfig(
        kernel_kind="PS", max_kernels=None, magnitude_tolerance=0.9, mirror_check_all_triads=False
    )
    ref = identify_reference(setup.database, scenes, cfg)
    assert_same(ref, identify(setup.database, scenes, cfg), "PS")
    assert np.any(ref.status == Status.NO_MATCH) and np.any(ref.status == Status.IDENTIFIED)


def _rotate(vectors, rng):
    """Catalogue vectors into a random tracker frame that has their mean on the boresight."""
    mean = vectors.mean(0)
    mean /= np.linalg.norm(mean)
    align, _ = Rotation.align_vectors([[0, 0, 1]], [mean])
    spin = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))
    return (spin * align).apply(vectors)


def _near_collinear_triads(db, count, rng):
    """Catalogue triads (all three pairs in the database) whose triple product is tiny."""
    p = db.pair_indices()
    out = []
    for a, b in p[rng.permutation(len(p))[:20000]]:
        mid = db.vectors[a] + db.vectors[b]
        mid /= np.linalg.norm(mid)
        dist = db.vectors @ mid
        for c in np.flatnonzero(dist > math.cos(math.radians(3.0))):
            if c in (a, b):
                continue
            tri = db.vectors[[a, b, c]]
            t = abs(np.linalg.det(tri))
            cos = [tri[0] @ tri[1], tri[0] @ tri[2], tri[1] @ tri[2]]
            ok = all(
                math.cos(math.radians(db.max_sep_deg))
                <= x
                <= math.cos(math.radians(db.min_sep_deg))
                for x in cos
            )
            if ok and t < 2e-4:
                out.append((a, b, c))
        if len(out) >= count:
            break
    return out[:count]


def test_identical_on_edge_cases(magnitude_setup):
    # < 3 stars, duplicated stars (an unusable pair), near-collinear and exactly collinear
    # triads (mirror sign ≈ 0 or exactly 0), stars of mixed validity, all in one batch
    db = magnitude_setup.database
    rng = np.random.default_rng(5)
    n_max = 8
    vec = np.zeros((0, n_max, 3))
    mag = np.zeros((0, n_max))
    mask = np.zeros((0, n_max), bool)

    def add(v, m, keep=None):
        nonlocal vec, mag, mask
        k = len(v)
        row_v = np.zeros((1, n_max, 3))
        row_v[0, :, 2] = 1.0
        row_v[0, :k] = v
        row_m = np.full((1, n_max), 4.0)
        row_m[0, :k] = m
        row_k = np.zeros((1, n_max), bool)
        row_k[0, :k] = True if keep is None else keep
        vec, mag, mask = (
            np.concatenate([vec, row_v]),
            np.concatenate([mag, row_m]),
            np.concatenate([mask, row_k]),
        )

    for k in range(3):  # 0, 1, 2 stars
        add(_rotate(db.vectors[: max(k, 1)], rng)[:k], db.magnitudes[:k])
    triads = _near_collinear_triads(db, 25, rng)
    assert len(triads) >= 10
    for a, b, c in triads:
        v = _rotate(db.vectors[[a, b, c]], rng)
        add(v, db.magnitudes[[a, b, c]])  # near-collinear, 3 stars
        v4 = np.vstack([v, v[0] * 0.8 + v[1] * 0.2])  # exactly between two: collinear
        v4[3] /= np.linalg.norm(v4[3])
        add(v4, np.append(db.magnitudes[[a, b, c]], 4.0))
        flat = v.copy()  # exactly collinear on a great circle through the first two
        normal = np.cross(v[0], v[1])
        normal /= np.linalg.norm(normal)
        flat[2] -= (flat[2] @ normal) * normal
        flat[2] /= np.linalg.norm(flat[2])
        add(flat, db.magnitudes[[a, b, c]])
    for _ in range(30):  # a true scene with a duplicated star and masked entries
        s = rng.integers(0, db.n_stars)
        near = np.flatnonzero(db.vectors @ db.vectors[s] > math.cos(math.radians(10)))[:6]
        v = _rotate(db.vectors[near], rng)
        v = np.vstack([v, v[:1]])
        keep = rng.random(len(v)) < 0.8
        add(v, np.append(db.magnitudes[near], db.magnitudes[near[0]]), keep)
    scenes = ob.Scenes.from_arrays(vec, mag, mask)
    for cfg in (PyramidConfig(), PyramidConfig.v01(), PyramidConfig(kernel_kind="PS")):
        ref = identify_reference(db, scenes, cfg)
        assert_same(ref, identify(db, scenes, cfg), repr(cfg))
        assert np.all(ref.status[:3] == Status.TOO_FEW_STARS)


def test_noise_free_scenes_are_never_misidentified(magnitude_setup):
    # observation catalogue = identification catalogue, no centroid or magnitude noise, no
    # false stars: every identified star must be the true one
    db = magnitude_setup.database
    cfg = ob.ObservationConfig(
        resolution=128,
        m_offset=0.0,
        n_max=64,
        curves=ob.plain_curves(sigma_px=0.0, magnitude_limit=5.0),
    )
    merged = merge_close_stars(load_hipparcos2(), 0.05)[0]
    table = merged.select(np.flatnonzero(merged.magnitude("V") <= 5.0))  # the database's rows
    np.testing.assert_array_equal(table.ids, db.ids)
    index = ob.build_sky_index(table, cfg)
    scenes, truth = ob.simulate(index, cfg, jax.random.PRNGKey(31), 3000)
    out = pyr.as_numpy(identify(db, scenes, PyramidConfig()))
    ids = np.asarray(truth.ids)
    got = out["ids"] >= 0
    assert got.sum() > 20000
    np.testing.assert_array_equal(out["ids"][got], ids[got])
    enough = np.asarray(scenes.mask).sum(1) >= 3
    assert np.mean(out["status"][enough] == Status.IDENTIFIED) > 0.97


# --------------------------------------------------------------------------- capacities


def test_a_forced_overflow_is_reported_never_truncated(magnitude_setup):
    setup = magnitude_setup
    scenes, _ = _scenes(setup, 1500, 24)
    cfg = setup.pyramid
    ref = identify_reference(setup.database, scenes, cfg)
    out = pyr.as_numpy(identify(setup.database, scenes, cfg, capacity=4))  # default 10
    over = out["status"] == Status.OVERFLOW
    assert 0 < over.sum() < len(over)
    assert np.all(out["ids"][over] == -1) and np.all(np.isnan(out["attitudes"][over]))
    keep = ~over
    for key in ("ids", "kernels"):
        np.testing.assert_array_equal(out[key][keep], getattr(ref, key)[keep])
    np.testing.assert_array_equal(out["status"][keep], ref.status[keep])


def test_prepared_database_must_cover_the_tolerance(magnitude_setup):
    dd = prepare_database(magnitude_setup.database, 100.0)
    scenes, _ = _scenes(magnitude_setup, 4, 1)
    with pytest.raises(ValueError, match="prepared for"):
        identify(dd, scenes, PyramidConfig(tolerance_arcsec=170.0))
    with pytest.raises(ValueError, match="capacity"):
        prepare_database(magnitude_setup.database, 170.0, capacity=0)


def test_same_outcome_whatever_the_batch(magnitude_setup):
    setup = magnitude_setup
    scenes, _ = _scenes(setup, 900, 25)
    cfg = setup.pyramid
    full = pyr.as_numpy(identify(setup.database, scenes, cfg))
    for size in (317, 1):
        head = jax.tree.map(lambda x, size=size: x[:size], scenes)
        part = pyr.as_numpy(identify(setup.database, head, cfg))
        for key, value in part.items():
            np.testing.assert_array_equal(value, full[key][:size], err_msg=key)


def test_public_api():
    assert expected_time_to_discovery("EPS", 6) > 0
    assert worst_case_failure_count_sum("PS", 5) >= 0
    assert callable(build_database) and callable(identify)


def test_empty_batches_and_tiny_scenes(magnitude_setup):
    db = magnitude_setup.database
    for b, n in ((0, 5), (3, 2), (2, 5)):
        v = np.zeros((b, n, 3))
        v[..., 2] = 1.0  # all entries at the boresight: every pair unusable
        scenes = ob.Scenes.from_arrays(v, np.zeros((b, n)), np.ones((b, n), bool))
        out = pyr.as_numpy(identify(db, scenes))
        ref = identify_reference(db, scenes)
        assert out["ids"].shape == (b, n) and out["attitudes"].shape == (b, 3, 3)
        np.testing.assert_array_equal(out["status"], ref.status)
        assert np.all(out["ids"] == -1)
