"""The batched Pyramid against the reference on adversarial scenes (property-based), and the
rule for non-finite entries: an entry whose vector (or, under the magnitude filter, magnitude)
is NaN or ±inf counts as masked, in both identifiers, and masked entries never poison a result
(``starid.reference`` module docstring)."""

from __future__ import annotations

import dataclasses
import functools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from startrack_jax.catalog import load_hipparcos2
from startrack_jax.starid import PyramidConfig, Status, build_database, identify
from startrack_jax.starid import pyramid as pyr
from startrack_jax.starid.reference import identify_reference, valid_entries

FOV = 25.0
B, N_MAX = 4, 32  # one batch shape for every example: each config compiles once
CONFIGS = {
    "core": PyramidConfig(),
    "v01": PyramidConfig(max_kernels=60, mirror_check_all_triads=False),
    "v03": PyramidConfig.v03(),
    "ps": PyramidConfig(kernel_kind="PS", max_kernels=40, magnitude_tolerance=0.9),
    "trusted": dataclasses.replace(
        PyramidConfig.v03(), max_false_match=1e-3, mirror_test=True, position_check=True
    ),
}


@functools.cache
def database():
    """Hipparcos-2, V ≤ 4 (525 stars, ~14,000 pairs in a 25° FOV): small and real."""
    table = load_hipparcos2()
    return build_database(table.select(table.magnitude("V") <= 4.0), FOV)


@pytest.fixture(autouse=True, scope="module")
def _database_built_before_any_strategy_runs():
    # built outside hypothesis' strategies: the type-checked build (tests/typecheck.py) must
    # not run inside one, where hypothesis watches the ``random`` module's state
    database()


def _batch(vec, mag, col, mask):
    return SimpleNamespace(vectors=vec, magnitudes=mag, colours=col, mask=mask)


def _both(scenes, cfg):
    db = database()
    return identify_reference(db, scenes, cfg), pyr.as_numpy(identify(db, scenes, cfg))


def _assert_same(ref, got, what):
    for key in ("status", "ids", "n_kernels", "kernels"):
        np.testing.assert_array_equal(got[key], getattr(ref, key), err_msg=f"{what}: {key}")
    ok = ref.status == Status.IDENTIFIED
    assert np.all(np.isfinite(got["attitudes"][ok])), f"{what}: non-finite attitude"
    assert np.all(np.isfinite(ref.attitudes[ok]))
    assert np.all(np.isnan(got["attitudes"][~ok])) and np.all(np.isnan(ref.attitudes[~ok]))
    np.testing.assert_allclose(
        got["attitudes"][ok], ref.attitudes[ok], rtol=0, atol=1e-9, err_msg=what
    )


def _with_rule_applied(scenes, cfg):
    """The same scenes with every entry the rule calls invalid masked explicitly, and every
    masked value replaced by a harmless one."""
    valid = valid_entries(scenes.vectors, scenes.magnitudes, scenes.mask, cfg)
    vec = np.where(valid[..., None], scenes.vectors, [0.0, 0.0, 1.0])
    mag = np.where(valid, scenes.magnitudes, 5.0)
    col = np.where(valid[..., None], scenes.colours, 0.0)
    return _batch(vec, mag, col, valid)


# ----------------------------------------------------------------------------- scenes


def _true_stars(rng, count, radius_deg=15.0):
    """Up to ``count`` catalogue stars around a random one, in a random tracker frame."""
    db = database()
    centre = db.vectors[rng.integers(db.n_stars)]
    near = np.flatnonzero(db.vectors @ centre > math.cos(math.radians(radius_deg)))
    near = rng.permutation(near)[:count]
    rot = Rotation.random(random_state=rng).as_matrix()
    noise = rng.normal(0, 5e-6, (len(near), 3))  # ~1″ centroid noise
    v = db.vectors[near] @ rot.T + noise
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    mag = db.magnitudes[near] + rng.normal(0, 0.1, len(near))
    col = db.colours[near] + rng.normal(0, 0.1, (len(near), 2))
    return v, mag, col


def _false_stars(rng, count):
    t = math.tan(math.radians(FOV / 2))
    v = np.column_stack([rng.uniform(-t, t, (count, 2)), np.ones(count)])
    return (
        v / np.linalg.norm(v, axis=1, keepdims=True),
        rng.uniform(1.0, 5.0, count),
        rng.uniform(-0.5, 2.0, (count, 2)),
    )


def _onto_great_circle(v, rng):
    """Move some stars onto the great circle through the first two (collinear triads)."""
    if len(v) < 3:
        return v
    normal = np.cross(v[0], v[1])
    normal /= np.linalg.norm(normal)
    for i in rng.choice(np.arange(2, len(v)), size=min(3, len(v) - 2), replace=False):
        v[i] -= (v[i] @ normal) * normal
        v[i] /= np.linalg.norm(v[i])
    return v


BAD_VALUES = (np.nan, np.inf, -np.inf)
FIELDS = ("vector", "magnitude", "colour")


@st.composite
def scene(draw):
    """One adversarial scene of N_MAX entries: (vectors, magnitudes, colours, mask)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(
        st.sampled_from(["true", "true", "mirror", "collinear", "crowded", "false", "empty"])
    )
    n_true = 0 if kind in ("false", "empty") else draw(st.integers(3, 24))
    v, m, c = _true_stars(rng, n_true)
    if kind == "mirror":
        v[:, 0] = -v[:, 0]
    elif kind == "collinear":
        v = _onto_great_circle(v, rng)
    n_false = {"empty": 0, "crowded": draw(st.integers(10, 24))}.get(kind, draw(st.integers(0, 4)))
    fv, fm, fc = _false_stars(rng, n_false)
    v, m, c = np.vstack([v, fv]), np.concatenate([m, fm]), np.vstack([c, fc])
    n_dup = min(draw(st.integers(0, 3)), len(v))
    if n_dup:  # exact and near-exact copies (pairs closer than min_sep: unusable)
        src = rng.choice(len(v), n_dup)
        dup = v[src] + rng.normal(0, 1e-7, (n_dup, 3)) * draw(st.booleans())
        v = np.vstack([v, dup / np.linalg.norm(dup, axis=1, keepdims=True)])
        m, c = np.concatenate([m, m[src]]), np.vstack([c, c[src]])
    order = rng.permutation(len(v)) if draw(st.booleans()) else np.arange(len(v))
    n = min(len(v), N_MAX)
    vec = np.tile([0.0, 0.0, 1.0], (N_MAX, 1))
    mag, col = np.full(N_MAX, 4.0), np.zeros((N_MAX, 2))
    vec[:n], mag[:n], col[:n] = v[order][:n], m[order][:n], c[order][:n]
    mask = np.zeros(N_MAX, bool)
    mask[:n] = rng.random(n) >= draw(st.sampled_from([0.0, 0.0, 0.2]))
    # padding holds garbage: the identifiers must never read it
    pad = ~mask
    garbage = draw(st.sampled_from(["zeros", "nan", "inf", "random"]))
    if garbage == "random":
        vec[pad] = rng.normal(size=(pad.sum(), 3)) * 1e3
    elif garbage != "zeros":
        fill = np.nan if garbage == "nan" else np.inf
        vec[pad], mag[pad], col[pad] = fill, fill, fill
    # non-finite values in any entry, masked or not
    for _ in range(draw(st.integers(0, 4))):
        at = draw(st.integers(0, N_MAX - 1))
        value = draw(st.sampled_from(BAD_VALUES))
        field = draw(st.sampled_from(FIELDS))
        if field == "vector":
            vec[at, draw(st.integers(0, 2))] = value
        elif field == "magnitude":
            mag[at] = value
        else:
            col[at, draw(st.integers(0, 1))] = value
    return vec, mag, col, mask


batches = st.lists(scene(), min_size=B, max_size=B).map(
    lambda xs: _batch(*(np.stack(a) for a in zip(*xs, strict=True)))
)


# ----------------------------------------------------------------------------- properties


@settings(max_examples=60, deadline=None)
@given(batches, st.sampled_from(sorted(CONFIGS)))
def test_batched_equals_reference_on_adversarial_scenes(scenes, name):
    cfg = CONFIGS[name]
    ref, got = _both(scenes, cfg)
    _assert_same(ref, got, name)
    valid = valid_entries(scenes.vectors, scenes.magnitudes, scenes.mask, cfg)
    assert np.all(got["ids"][~valid] == -1)
    # the rule itself: a non-finite entry is exactly a masked one, whatever it held
    ref2, got2 = _both(_with_rule_applied(scenes, cfg), cfg)
    _assert_same(ref2, got2, name + " (rule applied)")
    for key in ("status", "ids", "n_kernels", "kernels"):
        np.testing.assert_array_equal(got2[key], got[key], err_msg=key)
    ok = got["status"] == Status.IDENTIFIED
    np.testing.assert_allclose(got2["attitudes"][ok], got["attitudes"][ok], atol=1e-12)


# ----------------------------------------------------------------------------- examples


def _identified_scenes(seed):
    """B scenes of 8 true stars each, padded to N_MAX, all identified by both."""
    rng = np.random.default_rng(seed)
    vec = np.tile([0.0, 0.0, 1.0], (B, N_MAX, 1))
    mag, col = np.full((B, N_MAX), 4.0), np.zeros((B, N_MAX, 2))
    mask = np.zeros((B, N_MAX), bool)
    for b in range(B):
        v, m, c = _true_stars(rng, 8)
        vec[b, : len(v)], mag[b, : len(v)], col[b, : len(v)], mask[b, : len(v)] = v, m, c, True
    return _batch(vec, mag, col, mask)


@pytest.mark.parametrize("value", BAD_VALUES)
def test_non_finite_padding_leaves_the_attitude_finite(value):
    # the reported failure: NaN in masked padding made the batched attitude NaN (0 · NaN)
    cfg = CONFIGS["core"]
    clean = _identified_scenes(3)
    ref, got = _both(clean, cfg)
    assert np.all(ref.status == Status.IDENTIFIED)
    dirty = _batch(clean.vectors.copy(), clean.magnitudes.copy(), clean.colours.copy(), clean.mask)
    pad = ~clean.mask
    dirty.vectors[pad], dirty.magnitudes[pad], dirty.colours[pad] = value, value, value
    ref2, got2 = _both(dirty, cfg)
    _assert_same(ref2, got2, "padding")
    for key in ("status", "ids", "kernels"):
        np.testing.assert_array_equal(got2[key], got[key])
    np.testing.assert_allclose(got2["attitudes"], got["attitudes"], atol=1e-12)


@pytest.mark.parametrize("name", ["core", "v03"])
@pytest.mark.parametrize("field", FIELDS)
def test_a_non_finite_real_entry_counts_as_masked(name, field):
    cfg = CONFIGS[name]
    clean = _identified_scenes(4)
    dirty = _batch(clean.vectors.copy(), clean.magnitudes.copy(), clean.colours.copy(), clean.mask)
    for b, value in zip(range(B), (np.nan, np.inf, -np.inf, np.nan), strict=True):
        if field == "vector":
            dirty.vectors[b, b, b % 3] = value
        elif field == "magnitude":
            dirty.magnitudes[b, b] = value
        else:
            dirty.colours[b, b, b % 2] = value
    ref, got = _both(dirty, cfg)
    _assert_same(ref, got, f"{name} {field}")
    masked = _batch(clean.vectors, clean.magnitudes, dirty.colours, clean.mask.copy())
    filtered = cfg.magnitude_tolerance is not None
    if field == "vector" or (field == "magnitude" and filtered):
        masked.mask[np.arange(B), np.arange(B)] = False
        assert np.all(got["ids"][np.arange(B), np.arange(B)] == -1)
    # without the filter a magnitude is never read: the same as the clean scenes
    ref2, got2 = _both(masked, cfg)
    _assert_same(ref2, got2, f"{name} {field} masked")
    for key in ("status", "ids", "n_kernels", "kernels"):
        np.testing.assert_array_equal(got[key], got2[key], err_msg=key)
    np.testing.assert_allclose(got["attitudes"], got2["attitudes"], atol=1e-12)
    assert np.sum(ref.status == Status.IDENTIFIED) >= B - 1
