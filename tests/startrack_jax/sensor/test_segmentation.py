"""8-connected segmentation against the scipy.ndimage.label oracle (same partition)."""

import numpy as np
import pytest
import scipy.ndimage as ndi

from startrack_jax.sensor.segmentation import (
    compact_indices,
    label_components,
    lit_pixel_components,
)

from .synthetic_frames import star_frame

EIGHT = np.ones((3, 3), dtype=int)


def canonical(labels: np.ndarray) -> np.ndarray:
    """scipy labels renamed to each component's smallest linear index (-1 background): two
    labellings are the same partition iff their canonical forms are equal."""
    flat = labels.ravel()
    out = np.full(flat.shape, -1)
    fg = np.flatnonzero(flat)
    first = np.full(flat.max() + 1, flat.size)
    np.minimum.at(first, flat[fg], fg)
    out[fg] = first[flat[fg]]
    return out.reshape(labels.shape)


def scipy_oracle(mask: np.ndarray) -> np.ndarray:
    return canonical(ndi.label(mask, structure=EIGHT)[0])


@pytest.mark.parametrize("density", [0.05, 0.3, 0.45, 0.6, 0.95])
def test_random_masks_match_scipy(density):
    # 0.45 is near the 8-connected site-percolation threshold (~0.41): long, branching
    # components, the hardest case for label propagation
    rng = np.random.default_rng(int(density * 100))
    masks = rng.random((6, 48, 61)) < density
    got = np.asarray(label_components(masks).labels)
    for m, g in zip(masks, got, strict=True):
        np.testing.assert_array_equal(g, scipy_oracle(m))


def test_shapes_that_stress_connectivity():
    # a spiral (one component, long path), diagonal-only chains (8- but not 4-connected),
    # single rows / columns, all lit and none lit
    s = np.zeros((21, 21), bool)
    s[1, 1:20] = s[1:20, 19] = s[19, 1:20] = s[3:20, 1] = s[3, 1:17] = s[3:17, 17] = True
    s[17, 3:18] = s[5:18, 3] = s[5, 3:15] = True
    diag = np.eye(15, dtype=bool) | np.eye(15, k=3, dtype=bool)[::-1]
    cases = [
        s,
        diag,
        np.ones((1, 40), bool),
        np.ones((40, 1), bool),
        np.random.default_rng(0).random((1, 50)) < 0.5,
        np.ones((9, 7), bool),
        np.zeros((9, 7), bool),
    ]
    for m in cases:
        np.testing.assert_array_equal(np.asarray(label_components(m).labels), scipy_oracle(m))


def test_star_frames_match_scipy():
    rng = np.random.default_rng(3)
    for _ in range(3):
        f = star_frame(rng, shape=(200, 230), n_stars=40, n_hot=20, noise=3.0)
        mask = f.image > 100 + 4 * 3.0
        np.testing.assert_array_equal(np.asarray(label_components(mask).labels), scipy_oracle(mask))


def test_batch_equals_single_frames():
    masks = np.random.default_rng(1).random((4, 30, 33)) < 0.4
    batch = np.asarray(label_components(masks).labels)
    for m, b in zip(masks, batch, strict=True):
        np.testing.assert_array_equal(b, np.asarray(label_components(m).labels))


def test_capacity_overflow_is_flagged_not_silent():
    mask = np.zeros((10, 10), bool)
    mask[2, 2:8] = True  # 6 pixels, one component
    mask[7, 1:4] = True  # 3 more
    full = label_components(mask, max_pixels=9)
    assert not bool(full.overflow)
    np.testing.assert_array_equal(np.asarray(full.labels), scipy_oracle(mask))
    short = label_components(mask, max_pixels=7)
    assert bool(short.overflow)
    lit = lit_pixel_components(mask, 7)
    assert int(lit.n_lit) == 9 and int(lit.valid.sum()) == 7
    # the first 7 lit pixels in raster order are kept and labelled, the rest are -1
    assert (np.asarray(short.labels) >= 0).sum() == 7


@pytest.mark.parametrize(
    "bad", [np.zeros(5, bool), np.zeros((2, 3, 4, 5), bool), np.zeros((0, 4), bool)]
)
def test_bad_masks_raise(bad):
    with pytest.raises(ValueError):
        label_components(bad)


@pytest.mark.parametrize(
    "n, density, size",
    [
        (1000, 0.01, 64),
        (1000, 0.5, 600),
        (1000, 0.5, 100),
        (77, 1.0, 80),
        (77, 0.0, 5),
        (4096, 0.2, 4096),
    ],
)
def test_compact_indices_equals_flatnonzero(n, density, size):
    flags = np.random.default_rng(n + size).random(n) < density
    idx, total = compact_indices(flags, size)
    ref = np.flatnonzero(flags)
    assert int(total) == len(ref)
    k = min(size, len(ref))
    np.testing.assert_array_equal(np.asarray(idx)[:k], ref[:k])
    assert np.all(np.asarray(idx)[k:] == n)  # padding, as jnp.nonzero(fill_value=n)
