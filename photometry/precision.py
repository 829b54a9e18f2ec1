"""float64 for ``photometry`` and ``bound``: switched on at import, checked at call time.

Both packages compute in float64: the colour-temperature Newton solve converges to 1e-13, the
attitude Fisher matrix is declared singular below 1e-12 of its largest eigenvalue, and the
thesis' magnitudes are reproduced to 1e-4 mag. Importing either package therefore runs
``jax.config.update("jax_enable_x64", True)``, which is process-wide: it also makes JAX's
default dtypes 64-bit for the rest of the user's session (the package docstrings say so).

If a user turns x64 off afterwards (``jax.config.update("jax_enable_x64", False)``), the kernels
would silently run in float32; instead every public entry point that builds or evaluates arrays
calls ``require_x64`` and raises a ``RuntimeError`` that says how to turn it back on.
"""

from __future__ import annotations

import jax
import numpy as np


def enable_x64() -> None:
    """Turn on JAX's float64 (``jax_enable_x64``), process-wide; run when a package is imported."""
    jax.config.update("jax_enable_x64", True)


def require_x64(where: str) -> None:
    """``RuntimeError`` unless JAX's float64 is on (globally, or in the current context)."""
    if jax.dtypes.canonicalize_dtype(np.float64) != np.float64:
        raise RuntimeError(
            f"{where} needs JAX float64, but jax_enable_x64 is off (it was turned off after "
            "photometry/bound was imported, which turns it on); run "
            'jax.config.update("jax_enable_x64", True) before calling it'
        )
