"""startrack-jax: star-tracker science after Fialho (2017).

Library: ``catalog`` (readers, preparation), ``observe`` (the batched observation simulator),
``starid`` (pair database, k-vector, the reference and the batched Pyramid, false-match
probability), ``montecarlo`` (chunked, resumable, optionally on Dask), ``sensor`` (image-level
camera model and processing), ``projection`` (the camera geometry) and ``solve`` (real frames
end to end). Application: ``config``, ``results``, ``runners`` and the ``startrack`` CLI.
Importing the package turns on JAX's float64 (``jax_enable_x64``): geometry and bounds are
float64 by default.
"""

import importlib.metadata

import jax

jax.config.update("jax_enable_x64", True)

__version__ = importlib.metadata.version("startrack-jax")
