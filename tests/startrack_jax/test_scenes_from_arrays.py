"""``observe.Scenes.from_arrays``, the identifiers' entry point for user data (property-based):
what it accepts is returned unchanged, and a non-finite or non-unit vector, an infinite
magnitude or colour where mask is True, or a mask that is not boolean, is an error naming the
entry. Masked entries are never checked (the identifiers never read them)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from startrack_jax.errors import UsageError
from startrack_jax.observe import Scenes

BAD = (np.nan, np.inf, -np.inf)


@st.composite
def user_arrays(draw):
    """Valid (vectors, magnitudes, colours, mask), with garbage in the masked entries."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    b, n, k = draw(st.integers(1, 4)), draw(st.integers(0, 12)), draw(st.integers(0, 2))
    v = rng.normal(size=(b, n, 3))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    m = rng.uniform(-1.0, 8.0, (b, n))
    c = rng.uniform(-0.5, 2.0, (b, n, k))
    m[rng.random((b, n)) < 0.2] = np.nan  # unknown magnitudes and colours are allowed
    c[rng.random((b, n, k)) < 0.2] = np.nan
    mask = rng.random((b, n)) < draw(st.floats(0.0, 1.0))
    garbage = draw(st.sampled_from([*BAD, 0.0, 7.5]))
    v[~mask], m[~mask], c[~mask] = garbage, garbage, garbage
    return v, m, c, mask


@settings(max_examples=60, deadline=None)
@given(user_arrays())
def test_valid_arrays_are_kept_exactly(arrays):
    v, m, c, mask = arrays
    s = Scenes.from_arrays(v, m, mask, c)
    for got, want in zip((s.vectors, s.magnitudes, s.colours, s.mask), arrays, strict=True):
        np.testing.assert_array_equal(np.asarray(got), want)
    assert np.asarray(s.mask).dtype == bool


@settings(max_examples=80, deadline=None)
@given(user_arrays().filter(lambda a: a[3].any()), st.data())
def test_a_bad_value_where_mask_is_true_is_refused(arrays, data):
    v, m, c, mask = (x.copy() for x in arrays)
    scenes, entries = np.nonzero(mask)
    pick = data.draw(st.integers(0, len(scenes) - 1))
    b, n = int(scenes[pick]), int(entries[pick])
    what = data.draw(
        st.sampled_from(
            ["vector", "scale", "magnitude", "colour"]
            if c.shape[-1]
            else ["vector", "scale", "magnitude"]
        )
    )
    if what == "vector":
        v[b, n, data.draw(st.integers(0, 2))] = data.draw(st.sampled_from(BAD))
        match = "vectors must be finite"
    elif what == "scale":  # not a unit vector, by more than rounding
        v[b, n] *= data.draw(st.sampled_from([0.0, 0.5, 1 + 1e-6, 1e300]))
        match = "vectors must be unit vectors"
    elif what == "magnitude":
        m[b, n] = data.draw(st.sampled_from([np.inf, -np.inf]))
        match = "magnitudes must be finite or NaN"
    else:
        c[b, n, data.draw(st.integers(0, c.shape[-1] - 1))] = data.draw(
            st.sampled_from([np.inf, -np.inf])
        )
        match = "colours must be finite or NaN"
    with pytest.raises(UsageError, match=f"{match}.* where mask is True: scene {b}, entry {n} "):
        Scenes.from_arrays(v, m, mask, c)
    mask[b, n] = False  # the same value in a masked entry is never read: accepted
    Scenes.from_arrays(v, m, mask, c)


@pytest.mark.parametrize("mask", [[[2, 1]], [[0.5, 1.0]], [[np.nan, 1.0]], [["yes", "no"]]])
def test_mask_must_be_boolean(mask):
    v = np.tile([0.0, 0.0, 1.0], (1, 2, 1))
    with pytest.raises(UsageError, match="mask must be boolean"):
        Scenes.from_arrays(v, np.zeros((1, 2)), mask)
    Scenes.from_arrays(v, np.zeros((1, 2)), [[1, 0]])  # 0/1 integers are fine


@pytest.mark.parametrize(
    "shapes",
    [
        ((2, 3, 3), (2, 3), (2, 4)),
        ((2, 3, 2), (2, 3), (2, 3)),
        ((3, 3), (3,), (3,)),
        ((2, 3, 3), (3, 2), (2, 3)),
    ],
)
def test_shapes_are_checked(shapes):
    sv, sm, sk = shapes
    v = np.zeros(sv)
    v[..., -1] = 1.0
    with pytest.raises(UsageError, match="need vectors"):
        Scenes.from_arrays(v, np.zeros(sm), np.ones(sk, bool))
    with pytest.raises(UsageError, match="colours must be"):
        Scenes.from_arrays(
            np.tile([0.0, 0, 1], (2, 3, 1)),
            np.zeros((2, 3)),
            np.ones((2, 3), bool),
            np.zeros((2, 3)),
        )
