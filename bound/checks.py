"""Argument checks of the bound's public functions, done on the host before any compiled code:
a bad argument is a ``UsageError`` (a ``ValueError``) that says what was expected."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from startrack_jax.errors import UsageError


def positive_finite(x: Any, name: str) -> float:
    """``x`` as a float if it is a real number, finite and > 0."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(x) or x <= 0:
        raise UsageError(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


def count_or_none(n: Any, name: str) -> int | None:
    """``n`` if it is None or an integer ≥ 1 (no bool, no float)."""
    if n is None:
        return None
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise UsageError(f"{name} must be a positive integer or None, got {n!r}")
    return int(n)


def finite_in(x: Any, name: str, lo: float, hi: float) -> np.ndarray:
    """``x`` as a float array whose entries are all finite and in [lo, hi]."""
    a = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(a) & (a >= lo) & (a <= hi)):
        raise UsageError(f"{name} must be finite and in [{lo:g}, {hi:g}], got {x!r}")
    return a
