"""The XLA-CPU kernels equal what they replace (``startrack_jax.xla_cpu`` module docstring).

References: ``jax.random`` (same key → same bits, to the bit), ``jnp.cumsum``/``jnp.nonzero``
and ``jnp.sort`` (to the integer), and for the inverse normal CDF both
``jax.scipy.special.ndtri`` and ``scipy.special.ndtri`` (Cephes), with the bound below.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.special

from startrack_jax import xla_cpu as xc

KEYS = [jax.random.PRNGKey(s) for s in (0, 1, 12345, 2**31 - 1)]


@pytest.mark.parametrize("key", KEYS)
def test_split_bits_and_uniform_are_jax_random_to_the_bit(key):
    raw = jax.random.key_data(key)
    np.testing.assert_array_equal(xc.split(raw, 5), jax.random.split(key, 5))
    np.testing.assert_array_equal(xc.bits(raw, (3, 70)), jax.random.bits(key, (3, 70), jnp.uint64))
    u = jax.random.uniform(key, (256,))
    np.testing.assert_array_equal(xc.uniform_at(raw, jnp.arange(256, dtype=jnp.uint32)), u)
    counters = jnp.array([7, 0, 255, 7], jnp.uint32)  # any order, repeats
    np.testing.assert_array_equal(xc.uniform_at(raw, counters), u[np.asarray(counters)])


def test_key_data_of_typed_raw_and_rbg_keys():
    typed = jax.random.key(4)
    np.testing.assert_array_equal(xc.threefry_key_data(typed), jax.random.key_data(typed))
    np.testing.assert_array_equal(
        xc.threefry_key_data(jax.random.PRNGKey(4)), jax.random.PRNGKey(4)
    )
    rbg = jax.random.key(4, impl="rbg")
    got = xc.threefry_key_data(rbg[None])
    assert got.shape == (1, 2) and got.dtype == jnp.uint32
    np.testing.assert_array_equal(got[0], jax.random.bits(rbg, (2,), jnp.uint32))


def _ndtri_inputs(n: int, seed: int):
    t, q, negative = xc.normal_inputs(xc.bits(jax.random.key_data(jax.random.PRNGKey(seed)), (n,)))
    return np.asarray(t), np.asarray(q), np.asarray(negative)


def test_normal_inputs_are_exact():
    t, q, _ = _ndtri_inputs(100_000, 0)
    assert np.all((t > 0) & (t <= 0.5))
    np.testing.assert_array_equal(q, t - 0.5)  # exact in numpy: both on the 2⁻⁵³ grid


def test_normal_is_as241_of_the_same_bits_within_its_published_accuracy():
    # AS241 (PPND16) is accurate to ~1e-16 relative (Wichura 1988); Cephes ndtri to a few ulp.
    # Our tails use a table log (abs. error ≤ ~3e-16) under a square root, so the bound is
    # stated relative: |z − ndtri(t)| ≤ 1e-14·max(1, |z|) (≈ 45 ulp), met with room.
    key = jax.random.key_data(jax.random.PRNGKey(0))
    z = np.asarray(xc.normal(key, (200_000,)))
    t, _, negative = _ndtri_inputs(200_000, 0)
    ref = np.where(negative, -1.0, 1.0) * np.asarray(jax.scipy.special.ndtri(jnp.asarray(t)))
    np.testing.assert_array_less(np.abs(z - ref), 1e-14 * np.maximum(1, np.abs(z)))
    np.testing.assert_array_less(
        np.abs(z - np.where(negative, -1, 1) * scipy.special.ndtri(t)),
        1e-14 * np.maximum(1, np.abs(z)),
    )
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1) < 0.01


def test_normal_far_tail_and_region_switches():
    # t = (2a + 1)·2⁻⁵³ from a = bits 12…62: the smallest t (z ≈ −8.29, far tail), the
    # near/far switch (r = 5: t ≈ 1.4e-11) and the central/tail switch (q = −0.425: t = 0.075)
    a = np.array([0, 1, 2**9, 2**30, 6300, 63_000, 2**50 - 1, 2**51 - 1], np.uint64)
    a = np.concatenate(
        [
            a,
            np.round(
                (np.array([1.39e-11, 1.4e-11, 0.075 - 2**-40, 0.075, 0.075 + 2**-40]) * 2.0**53 - 1)
                / 2
            ).astype(np.uint64),
        ]
    )
    b = jnp.asarray(a << np.uint64(12))
    t = np.asarray(xc.normal_inputs(b)[0])
    np.testing.assert_array_equal(t, (2 * a.astype(float) + 1) * 2.0**-53)
    z = np.asarray(xc.normal_from_bits(b))
    np.testing.assert_array_less(
        np.abs(z - scipy.special.ndtri(t)), 1e-14 * np.maximum(1, np.abs(z))
    )
    neg = np.asarray(xc.normal_from_bits(b | jnp.uint64(1 << 63)))
    np.testing.assert_array_equal(neg, -z)  # the sign bit flips z exactly


def test_table_log_against_jnp_log():
    x = np.concatenate(
        [
            np.exp(np.linspace(-745 + 37, 700, 50_001)),
            np.random.default_rng(0).uniform(2.0**-53, 0.5, 50_000),
        ]
    )
    x = x[np.isfinite(x) & (x >= np.finfo(float).tiny)]
    ours, ref = np.asarray(xc.log(jnp.asarray(x))), np.log(x)
    np.testing.assert_array_less(np.abs(ours - ref), 4e-16 + np.spacing(np.abs(ref)))


@pytest.mark.parametrize("n", [1, 63, 64, 65, 256, 300])
def test_rank_and_first_true_are_cumsum_and_nonzero(n):
    rng = np.random.default_rng(n)
    for p in (0.0, 0.1, 0.5, 1.0):
        mask = jnp.asarray(rng.random(n) < p)
        r, total = xc.rank(mask)
        np.testing.assert_array_equal(r, jnp.cumsum(mask) - mask)
        assert int(total) == int(mask.sum())
        for size in (1, 17, n):
            pos, count = xc.first_true(mask, size)
            np.testing.assert_array_equal(pos, jnp.nonzero(mask, size=size, fill_value=0)[0])
            assert int(count) == int(mask.sum())


@pytest.mark.parametrize("n", [4096, 5000])  # a whole number of rows of 1024, and not
def test_first_true_long_is_nonzero(n):
    mask = jnp.asarray(np.random.default_rng(n).random(n) < 0.05)  # ≈ 200-250 True
    for m in (1, 40, 400):
        expected = jnp.nonzero(mask, size=m, fill_value=n)[0]
        np.testing.assert_array_equal(xc.first_true_long(mask, m), expected)


@pytest.mark.parametrize("shape", [(1, 1), (3, 5), (40, 64), (7, 72), (2, 129)])
def test_sort_rows_is_jnp_sort(shape):
    rng = np.random.default_rng(shape[1])
    keys = rng.integers(-(2**62), 2**62, shape)
    keys[:, ::3] = keys[:, :1]  # ties
    np.testing.assert_array_equal(xc.sort_rows(jnp.asarray(keys)), jnp.sort(keys, axis=1))


def test_map_batches_equals_one_call():
    f = jax.jit(lambda x, y: (x * 2.0 + y.sum(-1), jnp.cumsum(y, -1)), static_argnums=())
    for n in (10, 2 * xc.SUB_BATCH + 1, 4 * xc.SUB_BATCH + 3):
        x = jnp.arange(n, dtype=float)
        y = jnp.ones((n, 3))
        for got, want in zip(xc.map_batches(f, (x, y), n), f(x, y), strict=True):
            np.testing.assert_array_equal(got, want)
