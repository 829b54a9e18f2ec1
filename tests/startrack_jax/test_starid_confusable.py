"""Confusable catalogue stars (``acceptance.confusable_stars``, ``withhold_confusable``): the
close-neighbour table equals a brute-force search, the rule equals its definition written out
with numpy, and an observed star beside a catalogue star it is not — a star below the
identification catalogue's limit, 120″ from one — is identified as that star without the rule
and left unidentified with it, by both identifiers, the scene still identified."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from startrack_jax import observe as ob
from startrack_jax.starid import PyramidConfig, Status, build_database, identify, identify_reference
from startrack_jax.starid import pyramid as pyr
from startrack_jax.starid.acceptance import withheld_stars
from startrack_jax.starid.config import ARCSEC, POSITION_FACTOR
from startrack_jax.starid.pairs import CLOSE_NEIGHBOURS, CLOSE_RADIUS_DEG, SAME_STAR_ARCSEC

from .test_starid_acceptance import _tangent
from .test_starid_reference import _working


def _nearest(v, star, k=CLOSE_NEIGHBOURS):
    """Brute force: the k nearest rows of v to v[star] within [SAME_STAR_ARCSEC,
    CLOSE_RADIUS_DEG], and all separations [rad]."""
    sep = np.arctan2(np.linalg.norm(np.cross(v, v[star]), axis=1), v @ v[star])
    inside = (sep >= SAME_STAR_ARCSEC * ARCSEC) & (sep <= math.radians(CLOSE_RADIUS_DEG))
    near = np.flatnonzero(inside)
    return near[np.argsort(sep[near], kind="stable")][:k], sep


def _clustered_sky(n: int, seed: int):
    """Stars in a 6° square with companions at 0.3″–0.6° (so every table slot is exercised)."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-3.0, 3.0, (n, 2))
    companion = xy[: n // 2] + rng.normal(0, 0.15, (n // 2, 2)) * rng.uniform(0, 1, (n // 2, 1))
    companion[:5] = xy[:5] + 0.3 / 3600  # 0.3″: the same star
    xy = np.concatenate([xy, companion])
    return _tangent(xy[:, 0], xy[:, 1]), rng.uniform(2.0, 7.0, len(xy))


def test_close_neighbours_equal_brute_force():
    v, mag = _clustered_sky(400, 3)
    ident = np.flatnonzero(mag <= 5.0)
    db = build_database(_working(v[ident], mag[ident]), 20.0, neighbours=_working(v, mag))
    for row, star in enumerate(ident):
        near, sep = _nearest(v, star)
        want = np.full(CLOSE_NEIGHBOURS, np.inf)
        want[: len(near)] = sep[near]
        np.testing.assert_allclose(db.close_separations[row], want, rtol=1e-9, atol=1e-12)
        got = np.isfinite(db.close_separations[row])
        np.testing.assert_array_equal(db.close_magnitudes[row][got], mag[near])
        assert np.all(np.isnan(db.close_magnitudes[row][~got]))
    assert np.isfinite(db.close_separations).all(axis=1).any()  # some star fills the table
    alone = build_database(_working(v[ident], mag[ident]), 20.0)  # default: the catalogue
    assert np.all(alone.close_separations[:, 0] >= db.close_separations[:, 0])


@pytest.mark.parametrize("magnitude_tolerance", [None, 0.9])
def test_rule_is_its_definition(magnitude_tolerance):
    v, mag = _clustered_sky(400, 4)
    ident = np.flatnonzero(mag <= 5.0)
    db = build_database(_working(v[ident], mag[ident]), 20.0, neighbours=_working(v, mag))
    cfg = PyramidConfig(
        tolerance_arcsec=170.0, magnitude_tolerance=magnitude_tolerance, withhold_confusable=True
    )
    radius = (POSITION_FACTOR + 1) * 170.0 * ARCSEC
    want = np.zeros(len(ident), bool)
    for row, star in enumerate(ident):
        near, sep = _nearest(v, star)  # the rule reads the table: the nearest few
        close = sep[near] < radius
        if magnitude_tolerance is not None:
            close &= np.abs(mag[near] - mag[star]) < 2 * magnitude_tolerance
        want[row] = close.any()
    assert 0 < want.sum() < len(want)
    np.testing.assert_array_equal(withheld_stars(db, cfg), want)
    off = dataclasses.replace(cfg, withhold_confusable=False)
    assert not withheld_stars(db, off).any()


def test_a_star_below_the_limit_beside_a_catalogue_star_is_withheld():
    """Catalogue: a triad I, J, K, a confirming star C, stars D, E and R. Seen: all but R, and
    X, a star fainter than the identification catalogue, 120″ from R: X's separations to the
    triad match R's within 120″ < δθ, so without the rule X is identified as R."""
    x = np.array([-5.0, 0.0, 6.0, -2.0, 3.0, -4.0, 2.0])  # I, J, K, C, D, E, R
    y = np.array([0.0, 4.0, -1.0, -4.0, 5.0, 3.0, 3.0])
    sky = _tangent(x, y)
    off = 120.0 / 3600
    faint = _tangent(np.array([2.0 + off]), np.array([3.0]))  # X
    db = build_database(_working(sky), 25.457, neighbours=_working(np.concatenate([sky, faint])))
    seen = np.concatenate([sky[:6], faint])
    scenes = ob.Scenes.from_arrays(seen[None], np.full((1, 7), 4.0), np.ones((1, 7), bool))
    base = PyramidConfig(max_kernels=15, position_check=True)
    for rule, want_x in ((False, 6), (True, -1)):
        cfg = dataclasses.replace(base, withhold_confusable=rule)
        for out in (pyr.as_numpy(identify(db, scenes, cfg)), identify_reference(db, scenes, cfg)):
            out = out if isinstance(out, dict) else dataclasses.asdict(out)
            assert out["status"][0] == Status.IDENTIFIED
            np.testing.assert_array_equal(out["ids"][0], [0, 1, 2, 3, 4, 5, want_x])


def test_bad_input():
    v, mag = _clustered_sky(20, 5)
    v[3] = np.nan
    with pytest.raises(ValueError, match="neighbour catalogue positions"):
        build_database(_working(v[:3], mag[:3]), 20.0, neighbours=_working(v, mag))
    limit = CLOSE_RADIUS_DEG * 3600 / (POSITION_FACTOR + 1)  # 600″: the table's reach
    PyramidConfig(tolerance_arcsec=limit, withhold_confusable=True)
    with pytest.raises(ValueError, match="withhold_confusable"):
        PyramidConfig(tolerance_arcsec=limit * 1.01, withhold_confusable=True)
    PyramidConfig(tolerance_arcsec=limit * 1.01)  # the table is not read
