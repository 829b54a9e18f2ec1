"""The linear, memory-adaptive k-vector (thesis §5.2.4, §5.3.1, Figs 5.5–5.6).

A k-vector indexes an ascending database y₀ ≤ y₁ ≤ … ≤ y_{n−1} with a support (mapping) function
z(j) = a·j + b, j = 0 … m−1 (0-based), whose ends bracket the data: z(0) = y₀ − ξ and
z(m−1) = y_{n−1} + ξ, ξ a few ulps of the data's magnitude. Element K[j] counts the values
strictly below z(j) (§5.3.1), so K[0] = 0 and K[m−1] = n and no query needs end logic.

Memory adaptive (§5.3.1): the number of bins m is free; ``size_ratio`` = m / n (thesis 1.5:
129,678 pairs → 194,517 elements). A query for [lo, hi] maps the bounds to bins with one bin of
margin each side, j_lo = ⌊(lo − b)/a⌋ − 1 and j_hi = ⌈(hi − b)/a⌉ + 1 (clipped to 0 … m−1); the
window K[j_lo] … K[j_hi] is then a superset of the wanted values whatever the rounding. The
values in it that are outside [lo, hi] are the k-vector's *outliers* (Fig. 5.6); the thesis'
Pyramid purges them (§5.3.1.2), which ``kvector_query`` does by default with two binary searches
inside the window, so its answer equals ``np.searchsorted`` exactly (the tests check this).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KVector:
    """A linear k-vector over ascending ``values``.

    Attributes:
        values: the ordered database y, float64, shape ``(n,)``.
        k: K[j] = #{y < z(j)}, int64, shape ``(m,)``, K[0] = 0, K[m−1] = n.
        a, b: support function z(j) = a·j + b (a > 0).
    """

    values: np.ndarray
    k: np.ndarray
    a: float
    b: float

    def __len__(self) -> int:
        return len(self.values)

    @property
    def size(self) -> int:
        """Number of k-vector elements m."""
        return len(self.k)

    def z(self, j) -> np.ndarray | np.generic:
        """Support function at bin(s) ``j``."""
        return self.a * np.asarray(j, dtype=np.float64) + self.b


def build_kvector(values, size_ratio: float = 1.5) -> KVector:
    """The k-vector of ascending ``values`` with round(size_ratio · n) elements (at least 2).

    Raises:
        ValueError: values not 1-D, not finite or not ascending; size_ratio not positive.
    """
    y = np.asarray(values, dtype=np.float64)
    if y.ndim != 1 or not np.all(np.isfinite(y)):
        raise ValueError("values must be a finite 1-D array")
    if np.any(np.diff(y) < 0):
        raise ValueError("values must be ascending")
    if not size_ratio > 0:
        raise ValueError(f"size_ratio must be positive, got {size_ratio}")
    n = len(y)
    m = max(2, int(round(size_ratio * n)))
    if n == 0:
        return KVector(y, np.zeros(m, np.int64), 1.0, 0.0)
    lo, hi = float(y[0]), float(y[-1])
    xi = 8 * np.finfo(np.float64).eps * max(1.0, abs(lo), abs(hi))
    a = (hi - lo + 2 * xi) / (m - 1)
    b = lo - xi
    z = a * np.arange(m) + b
    k = np.searchsorted(y, z, side="left").astype(np.int64)
    k[0], k[-1] = 0, n  # guaranteed by ξ; pinned against the last ulp of a·(m−1) + b
    return KVector(y, k, float(a), float(b))


def kvector_window(kv: KVector, lo, hi) -> tuple[np.ndarray | np.generic, np.ndarray | np.generic]:
    """The raw k-vector window (outliers kept): index ranges [start, stop) that contain every
    value in [lo, hi] and at most about two bins more at each end. Vectorised over ``lo``,
    ``hi``; an empty interval (lo > hi) gives start = stop."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    m = kv.size
    with np.errstate(invalid="ignore", over="ignore"):
        j_lo = np.floor((lo - kv.b) / kv.a) - 1
        j_hi = np.ceil((hi - kv.b) / kv.a) + 1
    j_lo = np.clip(np.nan_to_num(j_lo, nan=0.0), 0, m - 1).astype(np.int64)
    j_hi = np.clip(np.nan_to_num(j_hi, nan=0.0), 0, m - 1).astype(np.int64)
    start, stop = kv.k[j_lo], kv.k[j_hi]
    stop = np.where(lo > hi, start, stop)
    return start, stop


def kvector_query(kv: KVector, lo: float, hi: float, purge: bool = True) -> tuple[int, int]:
    """Index range (start, stop) of the values in the closed interval [lo, hi].

    The k-vector gives the superset window (as ``kvector_window``); with ``purge`` (the thesis'
    choice, §5.3.1.2) its outliers are trimmed exactly, so values[start:stop] are exactly the
    values in [lo, hi], and start = stop when there are none (lo > hi or NaN included).
    ``purge=False`` returns the raw window.
    """
    lo, hi = float(lo), float(hi)
    m = kv.size
    x_lo, x_hi = (lo - kv.b) / kv.a, (hi - kv.b) / kv.a
    j_lo = 0 if x_lo != x_lo else min(max(math.floor(min(max(x_lo, -2.0), m)) - 1, 0), m - 1)
    j_hi = 0 if x_hi != x_hi else min(max(math.ceil(min(max(x_hi, -2.0), m)) + 1, 0), m - 1)
    s, e = int(kv.k[j_lo]), int(kv.k[j_hi])
    if not lo <= hi:
        e = s
    if not purge or s >= e:
        return s, e
    part = kv.values[s:e]
    start = s + int(part.searchsorted(lo, "left"))
    return start, max(start, s + int(part.searchsorted(hi, "right")))
