import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from startrack_jax import observe as ob
from startrack_jax.attitude import attitude_error, random_rotations
from startrack_jax.catalog import load_hipparcos2
from tests.typecheck import unchecked

from .compile_count import compiles
from .observe_oracle import simulate_reference


@pytest.fixture(scope="module")
def catalogue():
    hip = load_hipparcos2()
    return hip.select(hip.magnitude("V") <= 7.0)


@pytest.fixture(scope="module")
def index(catalogue):
    return ob.build_sky_index(catalogue, ob.ObservationConfig())


def test_detection_curve_hits_thesis_anchors():
    # §5.4.2: 99 %, 50 %, 1 % at m_V = 3.37, 4.466, 5.20 with m_offset = −0.42.
    p = ob.analytic_curves().at(jnp.array([3.37, 4.466, 5.20]) + 0.42)[0]
    np.testing.assert_allclose(p, [0.99, 0.50, 0.01], atol=2e-4)


def test_centroid_scale_touches_the_centroid_sigma_only():
    c = ob.analytic_curves()
    assert c.with_centroid_scale(1.0) is c  # the default keeps every result bit-for-bit
    s = c.with_centroid_scale(1.25)
    np.testing.assert_allclose(s.centroid_sigma_px, 1.25 * c.centroid_sigma_px, rtol=1e-12)
    for name in ("detection", "magnitude_sigma", "magnitude_bias"):
        np.testing.assert_array_equal(getattr(s, name), getattr(c, name))
    with pytest.raises(ValueError, match="> 0"):
        c.with_centroid_scale(0.0)


def test_same_seed_same_scenes_whatever_the_chunking(index):
    cfg, key = ob.ObservationConfig(), jax.random.PRNGKey(3)
    whole, truth = ob.simulate(index, cfg, key, 50)
    a, ta = ob.simulate(index, cfg, key, 20)
    b, tb = ob.simulate(index, cfg, key, 30, start=20)
    # identical draws: the same stars, detections and noise; floats equal to rounding only,
    # since XLA may vectorise a batch of 20 and of 50 differently (1 ulp)
    np.testing.assert_array_equal(np.concatenate([ta.ids, tb.ids]), truth.ids)
    np.testing.assert_array_equal(np.concatenate([a.mask, b.mask]), whole.mask)
    np.testing.assert_allclose(
        np.concatenate([a.vectors, b.vectors]), whole.vectors, rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        np.concatenate([a.magnitudes, b.magnitudes]), whole.magnitudes, rtol=0, atol=1e-14
    )


def test_calls_of_many_sizes_share_a_program_and_give_the_block_scenes(index):
    # simulate pads n > 128 to a power of two up to SIMULATE_BLOCK and runs larger calls in
    # blocks of it: 2100 scenes are blocks [0, 2048) and [2048, 4096) cut to 2100, the same
    # scenes as the kernel called for each block directly (bit for bit: the same program)
    cfg, key = ob.ObservationConfig(), jax.random.PRNGKey(8)
    block = ob.SIMULATE_BLOCK
    whole, truth = ob.simulate(index, cfg, key, block + 52)
    compiled = compiles("_simulate_batch")
    for n in (block + 300, 2 * block, 300, 400):  # blocks of 2048; 512 for 300 and 400
        ob.simulate(index, cfg, key, n)
    # at most the 512-scene program is new (none, if the shared compilation cache had it)
    assert compiles("_simulate_batch") <= compiled + 1
    static = dataclasses.replace(cfg, m_offset=0.0, fov_deg=1.0, curves=None)
    values, curves = ob.ObservationValues.of(cfg), ob.default_curves()
    for first in (0, block):
        direct, t = ob._simulate_batch(
            index, curves, static, values, key, jnp.asarray(first), block, None
        )
        rows = slice(first, min(first + block, block + 52))
        n = rows.stop - rows.start
        np.testing.assert_array_equal(np.asarray(direct.vectors)[:n], whole.vectors[rows])
        np.testing.assert_array_equal(np.asarray(t.ids)[:n], truth.ids[rows])


def test_observed_vectors_are_noisy_true_directions(index, catalogue):
    cfg = ob.ObservationConfig()
    scenes, truth = ob.simulate(index, cfg, jax.random.PRNGKey(0), 200)
    mask, ids = np.asarray(scenes.mask), np.asarray(truth.ids)
    b, n = np.nonzero(mask)
    r = catalogue.unit_vectors()[ids[b, n]]
    predicted = np.einsum("bij,bj->bi", np.asarray(truth.attitudes)[b], r)
    err = np.arccos(np.clip(np.sum(predicted * np.asarray(scenes.vectors)[b, n], 1), -1, 1))
    # σ ≤ ~1.1 px per axis for detectable stars: 6 px (≈ 9′ at 1024 px) bounds every error
    assert np.max(err) < 6 * cfg.pixel_pitch and np.median(err) > 0


def test_statistics_match_numpy_reference(index, catalogue):
    # Same attitudes, independent random streams: mean detections per scene and the detection
    # rate of 4.3–4.6 mag stars must agree within sampling error (4σ).
    cfg = ob.ObservationConfig()
    n = 400
    att = np.asarray(random_rotations(jax.random.PRNGKey(9), n))
    scenes, truth = ob.simulate(index, cfg, jax.random.PRNGKey(1), n, attitudes=att)
    ref = simulate_reference(
        catalogue.unit_vectors(),
        catalogue.magnitude("V"),
        ob.analytic_curves(),
        cfg,
        att,
        np.random.default_rng(0),
    )
    ours = np.asarray(scenes.mask).sum(1)
    theirs = np.array([len(s) for s in ref])
    se = np.sqrt(ours.var() / n + theirs.var() / n)
    assert abs(ours.mean() - theirs.mean()) < 4 * se
    mags = np.asarray(catalogue.magnitude("V"))
    ours_ids = np.asarray(truth.ids)[np.asarray(scenes.mask)]
    theirs_ids = np.array([i for s in ref for i, *_ in s])
    band = lambda ids: np.sum((mags[ids] > 4.3) & (mags[ids] < 4.6))  # noqa: E731
    a, b = band(ours_ids), band(theirs_ids)
    assert abs(a - b) < 4 * np.sqrt(a + b)


def test_plain_mode_is_exact_and_complete(index, catalogue):
    # σ = 0, hard limit V < 4: every inside star brighter than 4 is there, exactly projected.
    cfg = ob.ObservationConfig(m_offset=0.0, curves=ob.plain_curves(0.0, 4.0))
    idx = ob.build_sky_index(catalogue, cfg)
    att = np.asarray(random_rotations(jax.random.PRNGKey(5), 30))
    scenes, truth = ob.simulate(idx, cfg, jax.random.PRNGKey(2), 30, attitudes=att)
    v, mags = catalogue.unit_vectors(), np.asarray(catalogue.magnitude("V"))
    t = cfg.tan_half_fov
    for k in range(30):
        local = v @ att[k].T
        z = local[:, 2]
        inside = (z > 0) & (abs(local[:, 0]) <= t * z) & (abs(local[:, 1]) <= t * z) & (mags < 4)
        got = np.asarray(truth.ids[k])[np.asarray(scenes.mask[k])]
        assert set(got) == set(np.flatnonzero(inside))
        np.testing.assert_allclose(
            np.asarray(scenes.vectors[k])[np.asarray(scenes.mask[k])], local[got], atol=1e-12
        )


def test_orders_brightest_false_stars_and_truncation(index):
    key = jax.random.PRNGKey(4)
    s, t = ob.simulate(index, ob.ObservationConfig(order="magnitude"), key, 40)
    m, mask = np.asarray(s.magnitudes), np.asarray(s.mask)
    for row, mk in zip(m, mask, strict=True):
        assert np.all(np.diff(row[mk]) >= 0) and np.all(mk[: mk.sum()])
    s, t = ob.simulate(index, ob.ObservationConfig(n_brightest=5), key, 40)
    assert np.all(np.asarray(s.mask).sum(1) <= 5)
    fs = ob.FalseStars(rate=3.0, max_count=10)
    s, t = ob.simulate(index, ob.ObservationConfig(false_stars=fs), key, 300)
    n_false = np.sum((np.asarray(t.ids) == -1) & np.asarray(s.mask), axis=1)
    assert abs(n_false.mean() - 3.0) < 0.4
    s, t = ob.simulate(index, ob.ObservationConfig(n_max=3), key, 40)
    assert np.all(np.asarray(t.truncated) == (np.asarray(t.n_detected) > 3))


def test_pixels_and_from_arrays(index):
    cfg = ob.ObservationConfig(resolution=128)
    s, t = ob.simulate(index, cfg, jax.random.PRNGKey(8), 10)
    px = ob.to_pixels(s, t, cfg)
    assert np.all((px["x"] > -1) & (px["x"] < 129) & (px["y"] > -1) & (px["y"] < 129))
    assert len(px) == int(np.asarray(s.mask).sum())
    again = ob.Scenes.from_arrays(s.vectors, s.magnitudes, s.mask, s.colours)
    np.testing.assert_array_equal(again.vectors, s.vectors)
    with pytest.raises(ValueError, match="unit vectors"):
        ob.Scenes.from_arrays(2 * np.asarray(s.vectors), s.magnitudes, s.mask)
    with pytest.raises(ValueError, match="order"):
        ob.ObservationConfig(order="random")


def test_attitude_error_exact_and_first_order_agree_for_small_angles():
    a = np.asarray(random_rotations(jax.random.PRNGKey(0), 5))
    small = np.asarray(random_rotations(jax.random.PRNGKey(1), 5))
    # a tiny rotation about z
    th = 1e-4
    rz = np.array([[np.cos(th), np.sin(th), 0], [-np.sin(th), np.cos(th), 0], [0, 0, 1]])
    e = rz @ a
    np.testing.assert_allclose(attitude_error(a, e, exact=True), th, rtol=1e-6)
    np.testing.assert_allclose(attitude_error(a, e), th, rtol=1e-6)
    assert np.all(np.asarray(attitude_error(a, small, exact=True)) > 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_scenes=2.5), "n_scenes must be an integer"),
        (dict(n_scenes=-1), "n_scenes must be an integer"),
        (dict(n_scenes=True), "n_scenes must be an integer"),
        (dict(n_scenes=ob.MAX_SCENES_PER_CALL + 1), "run_monte_carlo"),
        (dict(n_scenes=10**8), "run_monte_carlo"),
        (dict(n_scenes=2, start=-3), "start must be an integer"),
        (dict(n_scenes=2, start=1.0), "start must be an integer"),
        (dict(n_scenes=2, attitudes=np.eye(3)[None]), "attitudes must have shape"),
    ],
)
def test_simulate_checks_its_integers_before_building_anything(index, kwargs, match):
    with pytest.raises(ValueError, match=match):
        unchecked(ob.simulate)(index, ob.ObservationConfig(), jax.random.PRNGKey(0), **kwargs)


def test_simulate_accepts_numpy_integers(index):
    scenes, _ = ob.simulate(index, ob.ObservationConfig(), jax.random.PRNGKey(0), np.int64(3))
    assert scenes.mask.shape[0] == 3
