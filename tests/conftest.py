# x64 everywhere (the packages enable it on import; tests may import jax first).
# jax_numpy_rank_promotion="raise" is not set: interpax's pchip relies on implicit promotion.
#
# The suite runs on pytest-xdist workers (pyproject's addopts: -n auto, at most 4, one test file
# per worker at a time). Each worker pins itself to its own core before jax starts: one process
# per core is the layout XLA's CPU runtime runs fastest (startrack_jax/cores.py), and the
# notebooks' kernels and the CLI's subprocesses inherit the worker's core.
import os

from tests.typecheck import install

install()  # jaxtyping + beartype checks on every annotated call (tests/typecheck.py)

import jax  # noqa: E402

from startrack_jax.cores import pin_to_one_core  # noqa: E402

if os.environ.get("PYTEST_XDIST_WORKER", "").startswith("gw"):
    pin_to_one_core(int(os.environ["PYTEST_XDIST_WORKER"][2:]))

jax.config.update("jax_enable_x64", True)
