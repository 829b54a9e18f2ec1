"""The triad's prior (``acceptance`` module docstring): on a catalogue spread evenly over the sky,
the expected number E of catalogue triangles matching an observed triad within ±δθ is what the
reference's triangle search finds on random triads — the sum of the counts over many triads is
Poisson with mean ΣE, so it must lie within 4 standard deviations of ΣE (two-sided
p ≈ 6e-5 for a right formula). Checked with no filter, with a magnitude filter (E scales with
the fraction f of catalogue stars each triad star's filter passes) and without the mirror test
on every triad (both crossings of the bands: c = 2)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from startrack_jax.starid import PyramidConfig, build_database
from startrack_jax.starid.acceptance import spurious_triangle_scale, spurious_triangles
from startrack_jax.starid.reference import _Scene

from .test_starid_reference import _working

FOV = 20.0  # [deg]


def _sphere(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _triads(rng, n_triads):
    """Random triads in a 20° FOV about random directions, kept only where every angle of the
    triangle has sin > 0.3 and every side is 2°–14° (the bands cross cleanly: the closed
    form's small-δθ geometry holds)."""
    out = []
    while len(out) < n_triads:
        centre = _sphere(rng, 1)[0]
        e1 = np.cross(centre, [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(centre, e1)
        xy = rng.uniform(-1, 1, (3, 2)) * math.tan(math.radians(FOV / 2))
        b = centre + xy[:, :1] * e1 + xy[:, 1:] * e2
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        sides = np.degrees(np.arccos(np.clip([b[0] @ b[1], b[0] @ b[2], b[1] @ b[2]], -1, 1)))
        if not np.all((sides > 2.0) & (sides < 14.0)):
            continue
        volume = abs(b[0] @ np.cross(b[1], b[2]))
        s = np.radians(sides)
        # sin of the angle at each vertex: |triple| / (product of the sines of its two sides)
        sin_angles = volume / np.array(
            [np.sin(s[0]) * np.sin(s[1]), np.sin(s[0]) * np.sin(s[2]), np.sin(s[1]) * np.sin(s[2])]
        )
        if np.all(sin_angles > 0.3):
            out.append(b)
    return out


@pytest.mark.parametrize(
    "magnitude_tolerance, handed, n_stars",
    [(None, True, 2000), (0.9, True, 4000), (None, False, 2000)],
)
def test_expected_spurious_triangles_match_the_search(magnitude_tolerance, handed, n_stars):
    rng = np.random.default_rng(31 + n_stars + handed)
    magnitudes = rng.uniform(0.0, 6.0, n_stars)
    db = build_database(_working(_sphere(rng, n_stars), magnitudes), FOV)
    config = dataclasses.replace(
        PyramidConfig(),
        tolerance_arcsec=300.0,
        magnitude_tolerance=magnitude_tolerance,
        mirror_check_all_triads=handed,
    )
    scale = spurious_triangle_scale(db.n_stars, config.tolerance_arcsec, handed)
    found = expected = 0.0
    for b in _triads(rng, 400):
        observed = rng.uniform(0.0, 6.0, 3)
        sc = _Scene(db, b, observed, np.full((3, 1), np.nan), config)
        found += len(sc.triangles(0, 1, 2))
        expected += spurious_triangles(scale, sc.fractions((0, 1, 2)), b)
    assert expected > 100  # enough events for the Poisson test to mean something
    assert abs(found - expected) <= 4 * math.sqrt(expected), (found, expected)
