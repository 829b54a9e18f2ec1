"""Acceptance by the false-match probability and the mirror test (reference steps 8 and the
mirror test), the position check and the confusable stars withheld (step 7): the batched
identifier equals the reference and gives no withheld identity, P matches scipy's binomial,
a mirrored sky is reported as MIRROR_IMAGE exactly where the true sky is identified,
random-point scenes are not accepted more often than the threshold allows, and a star at the
reflected crossing of the separation bands is identified only without the check."""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
import pytest
from scipy import stats

from startrack_jax import observe as ob
from startrack_jax.attitude import estimate_attitude
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, Status, build_database, identify, identify_reference
from startrack_jax.starid import pyramid as pyr
from startrack_jax.starid.acceptance import withheld_stars
from startrack_jax.starid.config import ARCSEC, POSITION_FACTOR

from .test_starid_pyramid import assert_same
from .test_starid_reference import _working

CONFIG = dataclasses.replace(
    PyramidConfig.v03(), colour_tolerances=None, max_false_match=1e-3, mirror_test=True
)


@pytest.fixture(scope="module")
def setup():
    return thesis_setup("magnitude", CONFIG)


def _random_points(n_scenes: int, n: int, seed: int) -> ob.Scenes:
    rng = np.random.default_rng(seed)
    half = math.tan(math.radians(25.457 / 2))
    uv = rng.uniform(-half, half, (n_scenes, n, 2))
    v = np.concatenate([uv, np.ones((n_scenes, n, 1))], -1)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    m = np.sort(rng.uniform(1.0, 5.0, (n_scenes, n)), axis=1)
    return ob.Scenes.from_arrays(v, m, np.ones((n_scenes, n), bool))


def _mirrored(scenes: ob.Scenes) -> ob.Scenes:
    return ob.Scenes(
        scenes.vectors * np.array([-1.0, 1.0, 1.0]), scenes.magnitudes, scenes.colours, scenes.mask
    )


@pytest.mark.parametrize("position_check, withhold", [(False, False), (True, False), (True, True)])
def test_batched_equals_reference(setup, position_check, withhold):
    cfg = dataclasses.replace(CONFIG, position_check=position_check, withhold_confusable=withhold)
    withheld = np.flatnonzero(withheld_stars(setup.database, cfg))
    assert (len(withheld) > 0) == withhold  # the rule's own oracle: test_starid_confusable
    sc, _ = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(5), 120)
    false_stars = dataclasses.replace(setup.observation, false_stars=ob.FalseStars(rate=3.0))
    fs, _ = ob.simulate(setup.index, false_stars, jax.random.PRNGKey(8), 120)
    for scenes in (sc, fs, _mirrored(sc), _random_points(60, 10, 1)):
        out = identify(setup.database, scenes, cfg)
        ref = identify_reference(setup.database, scenes, cfg)
        assert_same(ref, out)
        assert not np.isin(ref.ids, withheld).any()
        np.testing.assert_allclose(
            pyr.as_numpy(out)["false_match"], ref.false_match, rtol=1e-9, atol=1e-300
        )
        if position_check:  # every non-triad identity lies near the triad's prediction
            got = pyr.as_numpy(out)
            for s in np.flatnonzero(got["status"] == Status.IDENTIFIED):
                triad = got["kernels"][s, :3]
                ids = got["ids"][s]
                v = np.asarray(scenes.vectors[s])
                att = estimate_attitude(v[triad], setup.database.vectors[ids[triad]])
                rest = np.setdiff1d(np.flatnonzero(ids >= 0), triad)
                cos = np.einsum("ni,ij,nj->n", v[rest], att, setup.database.vectors[ids[rest]])
                assert np.all(cos >= math.cos(POSITION_FACTOR * cfg.tolerance_arcsec * ARCSEC))


def _tangent(x_deg, y_deg):
    v = np.stack([np.tan(np.radians(x_deg)), np.tan(np.radians(y_deg)), np.ones(len(x_deg))], 1)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_position_check_refuses_the_reflected_crossing():
    """A nearly collinear triad I, J, K (J 36″ off the line through I and K) and a confirming
    star C are seen where they are; the one other observed star F sits at the reflection of
    catalogue star R through the triad's line, so F's separations to the triad match R's within
    60″ (< δθ = 170″) though F is 6° from R's direction. Without the check F is identified as
    R and the attitude pulled by degrees; with it F is left unidentified and the attitude is
    the truth (the identity here)."""
    x = np.array([-5.0, 0.0, 6.0, -2.0, 2.0])  # I, J, K, C, R
    y = np.array([0.0, 0.01, 0.0, -4.0, 3.0])
    db = build_database(_working(_tangent(x, y)), 25.457)
    seen = _tangent(x, y * np.array([1.0, 1.0, 1.0, 1.0, -1.0]))  # F: R reflected in y = 0
    scenes = ob.Scenes.from_arrays(seen[None], np.full((1, 5), 4.0), np.ones((1, 5), bool))
    base = PyramidConfig(max_kernels=15, mirror_check_all_triads=True)
    for check, want_f, gross in ((False, 4, True), (True, -1, False)):
        cfg = dataclasses.replace(base, position_check=check)
        for out in (pyr.as_numpy(identify(db, scenes, cfg)), identify_reference(db, scenes, cfg)):
            out = out if isinstance(out, dict) else dataclasses.asdict(out)
            assert out["status"][0] == Status.IDENTIFIED
            np.testing.assert_array_equal(out["ids"][0], [0, 1, 2, 3, want_f])
            error = np.degrees(np.arccos(np.clip((np.trace(out["attitudes"][0]) - 1) / 2, -1, 1)))
            assert (error > 1.0) == gross


def test_mirror_image_exactly_where_the_true_sky_is_identified(setup):
    sc, _ = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(6), 400)
    true = pyr.as_numpy(identify(setup.database, sc, CONFIG))
    mirror = pyr.as_numpy(identify(setup.database, _mirrored(sc), CONFIG))
    # the mirror pass of a mirrored scene is the true scene: MIRROR_IMAGE exactly where the
    # true sky is identified, unless the mirrored scene itself is identified ...
    own = mirror["status"] == Status.IDENTIFIED
    np.testing.assert_array_equal(
        (mirror["status"] == Status.MIRROR_IMAGE)[~own], (true["status"] == Status.IDENTIFIED)[~own]
    )
    # ... which happens only for a star pattern that is its own mirror image to within δθ:
    # most of the catalogue stars it finds are those of the true sky
    for s in np.flatnonzero(own):
        got = set(mirror["ids"][s][mirror["ids"][s] >= 0].tolist())
        assert len(got & set(true["ids"][s].tolist())) >= 0.5 * len(got)
    assert np.mean(true["status"] == Status.IDENTIFIED) > 0.9  # identifiable thesis scenes


def test_false_match_probability_formula(setup):
    sc, _ = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(7), 50)
    out = pyr.as_numpy(
        identify(
            setup.database, sc, dataclasses.replace(CONFIG, max_false_match=None, mirror_test=False)
        )
    )
    from startrack_jax.starid.acceptance import chance_identification_probability

    p = chance_identification_probability(setup.database.n_stars, CONFIG.tolerance_arcsec)
    for s in np.flatnonzero(out["status"] == Status.IDENTIFIED)[:10]:
        n = int(np.sum(np.asarray(sc.mask[s])))
        k = int(np.sum(out["ids"][s] >= 0)) - 4
        want = 1.0 if k <= 0 else min(1.0, out["n_kernels"][s] * stats.binom.sf(k - 1, n - 4, p))
        assert out["false_match"][s] == pytest.approx(want, rel=1e-9)


def test_random_points_accepted_no_more_than_the_threshold_allows(setup):
    # calibration in the conservative direction: among N scenes with no true star, accepted
    # answers are all wrong; their number must stay within the binomial 99.9 % bound of
    # N × threshold (a P that is not optimistic)
    n_scenes, alpha = 3000, 1e-2
    cfg = dataclasses.replace(CONFIG, max_false_match=alpha, mirror_test=False)
    out = identify(setup.database, _random_points(n_scenes, 10, 2), cfg)
    accepted = int(np.sum(np.asarray(out.status) == Status.IDENTIFIED))
    assert accepted <= stats.binom.ppf(0.999, n_scenes, alpha)


def test_bad_threshold():
    with pytest.raises(ValueError, match="max_false_match"):
        PyramidConfig(max_false_match=0.0)
    with pytest.raises(ValueError, match="max_false_match"):
        PyramidConfig(max_false_match=1.5)


def test_tolerance_from_the_noise():
    """δθ = k √2 σ (``PyramidConfig.for_noise``): at the thesis' σ ≈ 70″ the sweep's k gives a
    δθ between the thesis' 170″ and our sweep's best 190″."""
    from startrack_jax.starid.config import K_PAIR

    cfg = PyramidConfig.v03().for_noise(70.0)
    assert cfg.tolerance_arcsec == pytest.approx(K_PAIR * math.sqrt(2) * 70.0, rel=1e-15)
    assert 170.0 <= cfg.tolerance_arcsec <= 190.0
    assert cfg.magnitude_tolerance == PyramidConfig.v03().magnitude_tolerance
    with pytest.raises(ValueError, match="positive"):
        PyramidConfig.v03().for_noise(-1.0)
