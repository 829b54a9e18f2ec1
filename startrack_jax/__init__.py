"""startrack-jax: star-tracker science after Fialho (2017).

Library: ``catalog`` (readers, preparation), ``observe`` (the batched observation simulator;
``scenes``, ``observation_curves`` its data types), ``attitude`` (the one attitude module),
``starid`` (pair database, k-vector, the reference and the batched Pyramid, false-match
probability, tracking mode), ``scoring`` (what a correct identification is), ``montecarlo``
(chunked, resumable, optionally on Dask), ``sensor`` (image-level camera model and processing),
``projection`` (the camera geometry), ``sequences`` (attitude sequences) and ``solve`` (real
frames end to end). Application: ``presets``, ``config``, ``results``, ``report``, ``runners``
and the ``startrack`` CLI. ``ARCHITECTURE.md`` draws the layers.
Importing the package turns on JAX's float64 (``jax_enable_x64``): geometry and bounds are
float64 by default.
"""

import importlib.metadata

import jax

jax.config.update("jax_enable_x64", True)

__version__ = importlib.metadata.version("startrack-jax")
