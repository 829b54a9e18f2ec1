"""Array kernels that XLA's CPU backend runs faster than jax's own, with the equality each claims.

The observation simulator (``observe``) spends its time in a few generic operations that XLA
lowers slowly on CPU. Each replacement here is tested for the equality it claims
(``tests/startrack_jax/test_xla_cpu.py``) and timed against jax's own inside the simulator
(``benchmarks/bench_xla_cpu.py``, which writes ``results/benchmarks/bench_xla_cpu.json``); the
comment above each states its measured gain on the 2-core CPU of this project (jax 0.6.2;
``python benchmarks/bench_xla_cpu.py --scenes 20000 --repeats 5``, best of 5, default
``ObservationConfig``). Every kernel still pays off; none was removed.

Random numbers. The bits are threefry2x32(key, counter) with jax's counter layout under
``jax_threefry_partitionable`` (jax's default), so ``split``, ``bits`` and ``uniform_at`` equal
``jax.random.split``, ``jax.random.bits(…, uint64)`` and ``jax.random.uniform`` to the bit.
``normal`` is *not* ``jax.random.normal``: it maps the same bits through Wichura's AS241
(PPND16) inverse normal CDF, so a seeded Monte Carlo depends on it to the bit.

Compaction. ``rank`` (exclusive cumsum of a mask), ``first_true`` (``nonzero(size=n)``) and
``first_true_long`` (the same for long masks, n past the last) equal jax's to the integer.
``sort_rows`` equals ``jnp.sort(…, axis=1)`` for int64.
"""

from __future__ import annotations

import decimal
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int, UInt

U32, U64 = jnp.uint32, jnp.uint64

# --- threefry, unrolled ---------------------------------------------------------------------
# Kept: jax's CPU lowering of threefry is a rolled 5-iteration loop that XLA cannot fuse with
# what consumes the bits; unrolled, hash and transform are one vectorised fusion. Measured in
# the simulator (bench_xla_cpu.json): jax.random's threefry (same bits) is 1.2x slower per
# 100-scene block and 1.4x per 2e4 scenes; "rbg" keys (another stream) 1.3x and 1.65x.


def threefry2x32(k0, k1, x0, x1):
    """Threefry-2x32 (20 rounds, Salmon et al. 2011) of counters (x0, x1) under key (k0, k1),
    all uint32 of one shape, as jax's ``threefry_2x32``."""

    def rotl(x, r):
        return (x << U32(r)) | (x >> U32(32 - r))

    rotations = ((13, 15, 26, 6), (17, 29, 16, 24))
    ks = (k0, k1, k0 ^ k1 ^ U32(0x1BD11BDA))
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for i in range(5):
        for r in rotations[i % 2]:
            x0 = x0 + x1
            x1 = rotl(x1, r) ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + U32(i + 1)
    return x0, x1


def split(key: UInt[ArrayLike, " 2"], n: int) -> UInt[Array, "n 2"]:
    """= ``jax.random.split(key, n)`` for a raw threefry key (uint32[2])."""
    c = lax.iota(U32, n)
    a, b = threefry2x32(key[0], key[1], jnp.zeros_like(c), c)
    return jnp.stack([a, b], -1)


def bits_at(key: UInt[ArrayLike, " 2"], counter: UInt[ArrayLike, "*s"]) -> UInt[Array, "*s"]:
    """64 random bits per uint32 counter: ``jax.random.bits(key, (n,), uint64)[counter]``."""
    hi, lo = threefry2x32(key[0], key[1], jnp.zeros_like(counter), counter)
    return (hi.astype(U64) << U64(32)) | lo.astype(U64)


def bits(key: UInt[ArrayLike, " 2"], shape: tuple[int, ...]) -> UInt[Array, "..."]:
    """= ``jax.random.bits(key, shape, uint64)``."""
    return bits_at(key, lax.iota(U32, math.prod(shape))).reshape(shape)


def uniform_at(key: UInt[ArrayLike, " 2"], counter: UInt[ArrayLike, "*s"]) -> Float[Array, "*s"]:
    """= ``jax.random.uniform(key, (n,))[counter]`` (float64 in [0, 1)): only the counters
    needed are hashed."""
    one = np.array(1.0).view(np.uint64)
    f = (bits_at(key, counter) >> U64(12)) | U64(one)
    return lax.bitcast_convert_type(f, jnp.float64) - 1.0


def threefry_key_data(keys: Array) -> UInt[Array, "*b 2"]:
    """Raw threefry keys (…, 2) uint32 for jax keys: typed or raw threefry keys as they are,
    keys of other implementations (e.g. "rbg") through 64 bits drawn from each."""
    if not jnp.issubdtype(keys.dtype, jax.dtypes.prng_key):
        keys = jax.random.wrap_key_data(keys)
    if str(jax.random.key_impl(keys)) == "threefry2x32":
        return jax.random.key_data(keys)
    return jax.vmap(lambda k: jax.random.bits(k, (2,), jnp.uint32))(keys.reshape(-1)).reshape(
        keys.shape + (2,)
    )


# --- inverse normal CDF with a table log ------------------------------------------------------
# Kept: float64 erf_inv (jax.random.normal) and ndtri both need log/log1p, which XLA's CPU
# backend does not vectorise in float64; the table log below has no division, so with the one
# division of AS241 last, XLA keeps hash and transform in a single vectorised fusion (it
# recomputed the hash in every fusion a division split off). Measured (bench_xla_cpu.json):
# jax.scipy.special.ndtri of the same t is 1.6x / 1.9x slower (100 / 2e4 scenes),
# jax.random.normal 1.7x / 1.5x, jnp.log in place of the table log 1.15x / 1.8x.


def poly(c, x):
    """c[0] + c[1] x + … (Horner)."""
    return functools.reduce(lambda acc, a: acc * x + a, c[-2::-1], c[-1])


LN2_HI, LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10  # hi: 32 bits


def _log_table(bits: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """1/c and log c for c at the centres of the 2^bits intervals of the mantissa [1, 2)
    (log c = −log(1/c) of the rounded 1/c, to 40 digits, then rounded)."""
    decimal.getcontext().prec = 40
    inv = 1.0 / (1.0 + (np.arange(2**bits) + 0.5) / 2**bits)
    return inv, np.array([-float(decimal.Decimal(float(c)).ln()) for c in inv])


LOG_INV, LOG_C = _log_table()


def log(x: Float[ArrayLike, "*s"]) -> Float[Array, "*s"]:
    """Natural log of positive normal float64, without a division: x = 2^k m,
    log m = log c + log1p(m/c − 1) with c from a 128-entry table, |m/c − 1| < 2⁻⁸, and log1p
    by its Taylor series to degree 8 (error < 4e-16 plus one ulp of the result, tested)."""
    b = lax.bitcast_convert_type(x, U64)
    i = ((b >> U64(45)) & U64(127)).astype(jnp.int32)
    m = lax.bitcast_convert_type(
        (b & U64(0x000FFFFFFFFFFFFF)) | U64(0x3FF0000000000000), jnp.float64
    )
    k = lax.bitcast_convert_type((b >> U64(52)) | U64(0x4330000000000000), jnp.float64) - (
        2.0**52 + 1023.0
    )
    r = m * jnp.asarray(LOG_INV)[i] - 1.0
    log1p = r * (1.0 + r * poly((-1 / 2, 1 / 3, -1 / 4, 1 / 5, -1 / 6, 1 / 7, -1 / 8), r))
    return (k * LN2_HI + jnp.asarray(LOG_C)[i]) + (log1p + k * LN2_LO)


AS241 = (  # Wichura (1988), Appl. Statist. 37, 477: central, near-tail and far-tail rationals
    (
        (3.3871328727963666080e0, 1.3314166789178437745e2, 1.9715909503065514427e3,
         1.3731693765509461125e4, 4.5921953931549871457e4, 6.7265770927008700853e4,
         3.3430575583588128105e4, 2.5090809287301226727e3),
        (1.0, 4.2313330701600911252e1, 6.8718700749205790830e2, 5.3941960214247511077e3,
         2.1213794301586595867e4, 3.9307895800092710610e4, 2.8729085735721942674e4,
         5.2264952788528545610e3),
    ),
    (
        (1.42343711074968357734e0, 4.63033784615654529590e0, 5.76949722146069140550e0,
         3.64784832476320460504e0, 1.27045825245236838258e0, 2.41780725177450611770e-1,
         2.27238449892691845833e-2, 7.74545014278341407640e-4),
        (1.0, 2.05319162663775882187e0, 1.67638483018380384940e0, 6.89767334985100004550e-1,
         1.48103976427480074590e-1, 1.51986665636164571966e-2, 5.47593808499534494600e-4,
         1.05075007164441684324e-9),
    ),
    (
        (6.65790464350110377720e0, 5.46378491116411436990e0, 1.78482653991729133580e0,
         2.96560571828504891230e-1, 2.65321895265761230930e-2, 1.24266094738807843860e-3,
         2.71155556874348757815e-5, 2.01033439929228813265e-7),
        (1.0, 5.99832206555887937690e-1, 1.36929880922735805310e-1, 1.48753612908506148525e-2,
         7.86869131145613259100e-4, 1.84631831751005468180e-5, 1.42151175831644588870e-7,
         2.04426310338993978564e-15),
    ),
)  # fmt: skip


def normal_inputs(b: UInt[ArrayLike, "*s"]) -> tuple[Array, Array, Array]:
    """From 64-bit words: (t, q, negative). The top bit is the sign, the next 51 bits a give
    t = (2a + 1)·2⁻⁵³ in (0, ½] (never 0), q = t − ½ computed exactly."""
    a = (b >> U64(12)) & U64((1 << 51) - 1)
    one = U64(int(np.array(1.0).view(np.uint64)))
    t = lax.bitcast_convert_type(a | one, jnp.float64) - (1.0 - 2.0**-53)
    # q = t − ½ = −(2^51 − 1 − a)·2⁻⁵², exactly (t − 0.5 would be rounded: XLA folds the constants)
    q = (1.0 - 2.0**-53) - lax.bitcast_convert_type((a ^ U64((1 << 51) - 1)) | one, jnp.float64)
    return t, q, (b >> U64(63)) == U64(1)


def normal(key: UInt[ArrayLike, " 2"], shape: tuple[int, ...]) -> Float[Array, "..."]:
    """Standard normal variates: ``normal_from_bits(bits(key, shape))``."""
    return normal_from_bits(bits(key, shape))


def normal_from_bits(b: UInt[ArrayLike, "*s"]) -> Float[Array, "*s"]:
    """z = ±Φ⁻¹(t) of ``normal_inputs(b)`` by AS241 (relative error ~1e-16 by its author; the
    tests bound it against ``jax.scipy.special.ndtri``). One division, last."""
    t, q, negative = normal_inputs(b)
    central = q >= -0.425
    r = jnp.sqrt(-log(jnp.where(central, 0.5, t)))
    near = r <= 5.0
    x = jnp.where(central, 0.180625 - q * q, jnp.where(near, r - 1.6, r - 5.0))
    num = jnp.where(
        central,
        q * poly(AS241[0][0], x),
        -jnp.where(near, poly(AS241[1][0], x), poly(AS241[2][0], x)),
    )
    den = jnp.where(
        central, poly(AS241[0][1], x), jnp.where(near, poly(AS241[1][1], x), poly(AS241[2][1], x))
    )
    return jnp.where(negative, -num, num) / den


# --- compaction with bit masks ------------------------------------------------------------------
# Kept: XLA lowers cumsum on CPU to an O(n²) reduce_window and nonzero(size=) to cumsum +
# scatter, which dominated a scene. Masks are packed into 64-bit words instead; ranks are
# popcounts of the word below each bit, and the j-th set bit is found by a 6-step binary search
# inside its word. Measured (bench_xla_cpu.json): cumsum + nonzero are 3.0x / 2.0x slower.


def _pack(mask):
    """Bits of a bool vector in 64-bit words (little-endian), with per-word and prefix counts."""
    w = -(-mask.shape[0] // 64)
    if mask.shape[0] % 64:
        mask = jnp.pad(mask, (0, 64 * w - mask.shape[0]))
    b = mask.reshape(w, 64).astype(U64)
    words = jnp.sum(b << lax.iota(U64, 64), axis=1)
    count = lax.population_count(words).astype(jnp.int32)
    iw = lax.iota(jnp.int32, w)
    before = jnp.sum(jnp.where(iw[:, None] > iw, count, 0), axis=1)  # prefix sum of ≤ ~10 words
    return words, count, before


def rank(mask: Bool[ArrayLike, " n"]) -> tuple[Int[Array, " n"], Int[Array, ""]]:
    """Number of True entries before each entry (= ``cumsum(mask) − mask``), and in all."""
    words, count, before = _pack(mask)
    below = (U64(1) << lax.iota(U64, 64)) - U64(1)
    r = before[:, None] + lax.population_count(words[:, None] & below).astype(jnp.int32)
    return r.reshape(-1)[: mask.shape[0]], jnp.sum(count)


def first_true(mask: Bool[ArrayLike, " m"], n: int) -> tuple[Int[Array, " n"], Int[Array, ""]]:
    """Positions of the first n True entries in order, 0 after the last (=
    ``jnp.nonzero(mask, size=n, fill_value=0)[0]``), and the number of True entries."""
    words, count, before = _pack(mask)
    j = lax.iota(jnp.int32, n)
    word = jnp.sum(before + count <= j[:, None], axis=1)  # word holding the j-th set bit
    valid = word < words.shape[0]
    word = jnp.minimum(word, words.shape[0] - 1)
    r, x, pos = j - before[word], words[word], jnp.zeros(n, jnp.int32)
    for s in (32, 16, 8, 4, 2, 1):  # r-th set bit of x: is it above the low s bits?
        low = lax.population_count(x & U64((1 << s) - 1)).astype(jnp.int32)
        up = r >= low
        r, x, pos = jnp.where(up, r - low, r), jnp.where(up, x >> U64(s), x), pos + up * s
    return jnp.where(valid, 64 * word + pos, 0), jnp.sum(count)


def first_true_long(mask: Bool[ArrayLike, " n"], m: int) -> Int[Array, " m"]:
    """Positions of the first ``m`` True entries in order, n after the last (=
    ``jnp.nonzero(mask, size=m, fill_value=n)[0]``), for masks of 10⁴–10⁶ entries: an int32
    count in rows of 1024 (padded), then one scatter. ``first_true``'s word search costs
    O(m × n / 64) there. Measured (shot noise of a 65 536-pixel chunk, m = n/4): 0.37 ms,
    ``rank`` + the same scatter 0.67 ms, ``jnp.nonzero`` 2–4x slower."""
    mask = jnp.asarray(mask)
    n = mask.shape[0]
    rows = -(-n // 1024)
    padded = jnp.pad(mask, (0, 1024 * rows - n)).astype(jnp.int32).reshape(rows, 1024)
    count = jnp.cumsum(padded, axis=1)
    before = jnp.cumsum(count[:, -1]) - count[:, -1]
    slot = jnp.where(mask, (count + before[:, None]).reshape(-1)[:n] - 1, m)
    index = jnp.arange(n, dtype=jnp.int32)
    return jnp.full(m, n, jnp.int32).at[slot].set(index, mode="drop", unique_indices=True)


# --- sorting short rows -------------------------------------------------------------------------
# Kept: XLA's CPU sort runs row by row with a comparator call per comparison; a bitonic network
# with the batch as the vector dimension is branch-free min/max. Measured (bench_xla_cpu.json):
# jnp.sort is 2.05x slower at 2e4 scenes (1.1x at 100 scenes: within that size's ~20 % noise).


def index_bits(n: int) -> int:
    """Bits needed for indices 0 … n − 1 (at least 1)."""
    return max(1, (n - 1).bit_length())


def sort_rows(keys: Int[ArrayLike, "b s"]) -> Int[Array, "b s"]:
    """Each row of an int64 ``(B, S)`` array sorted ascending (= ``jnp.sort(keys, axis=1)``)
    by a bitonic network over the next power of two (padded with the int64 maximum)."""
    b, s = keys.shape
    size = 1 << index_bits(s)
    x = jnp.concatenate([keys.T, jnp.full((size - s, b), jnp.iinfo(jnp.int64).max)])
    k = 2
    while k <= size:
        j = k // 2
        while j >= 1:  # compare i with i + j inside blocks of 2j; ascending where i & k == 0
            y = x.reshape(size // (2 * j), 2, j, b)
            lo, hi = jnp.minimum(y[:, 0], y[:, 1]), jnp.maximum(y[:, 0], y[:, 1])
            up = ((np.arange(size // (2 * j)) * 2 * j) & k == 0)[:, None, None]
            x = jnp.stack([jnp.where(up, lo, hi), jnp.where(up, hi, lo)], 1).reshape(size, b)
            j //= 2
        k *= 2
    return x[:s].T


# --- cache-sized sub-batches on two cores -------------------------------------------------------
# Kept: one vmap over 10⁵ scenes spills every intermediate out of cache; sub-batches of
# SUB_BATCH scenes, CHAINS independent ones per lax.map step (XLA runs them on different cores).
# Measured (bench_xla_cpu.json): one vmap over 2e4 scenes is 3.7x slower. Batches of
# ≤ 2·SUB_BATCH (the Monte Carlo's blocks of 100) run as one call.

SUB_BATCH = 512
CHAINS = 2


def sub_batch(n: int, per_step: int) -> int:
    """Sub-batch size: near SUB_BATCH, with per_step of them dividing n when possible (else
    the remainder is a step of its own and every output is copied once more to join it)."""
    for d in sorted(range(SUB_BATCH // 2, 2 * SUB_BATCH + 1), key=lambda d: abs(d - SUB_BATCH)):
        if n % (d * per_step) == 0:
            return d
    return SUB_BATCH


def map_batches(f, xs: tuple[Array, ...], n: int) -> tuple[Array, ...]:
    """``f`` (batch → tuple of batched arrays) over the leading axis (length n) of ``xs``,
    CHAINS sub-batches per ``lax.map`` step; the same values as ``f(*xs)`` up to XLA's
    batch-size-dependent vectorisation (last bits)."""
    if n <= 2 * SUB_BATCH:
        return f(*xs)
    b = sub_batch(n, CHAINS)
    per = b * CHAINS
    steps = n // per

    def step(a):
        outs = [f(*(x[i] for x in a)) for i in range(CHAINS)]
        return tuple(jnp.stack(ys) for ys in zip(*outs, strict=True))

    main = [x[: steps * per].reshape((steps, CHAINS, b) + x.shape[1:]) for x in xs]
    out = [y.reshape((steps * per,) + y.shape[3:]) for y in jax.lax.map(step, main)]
    if steps * per < n:
        rest = f(*(x[steps * per :] for x in xs))
        out = [jnp.concatenate([y, r]) for y, r in zip(out, rest, strict=True)]
    return tuple(out)
