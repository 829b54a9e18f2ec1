# x64 everywhere (the packages enable it on import; tests may import jax first).
# jax_numpy_rank_promotion="raise" is not set: interpax's pchip relies on implicit promotion.
#
# The suite runs on pytest-xdist workers (pyproject's addopts: -n auto, at most 4, a test file
# per worker at a time, but `spread` cases one by one: pytest_collection_modifyitems below).
# Each worker pins itself to its own core before jax starts: one process
# per core is the layout XLA's CPU runtime runs fastest (startrack_jax/cores.py), and the
# notebooks' kernels and the CLI's subprocesses inherit the worker's core. The suite compiles
# with XLA flags that halve compile time (``cores.set_cpu_compiler_flags``; the library keeps
# XLA's defaults), inherited the same way; test_cores.py checks they leave outcomes unchanged.
import os

import pytest

from tests.typecheck import install

install()  # jaxtyping + beartype checks on every annotated call (tests/typecheck.py)

import jax  # noqa: E402

from startrack_jax.cores import pin_to_one_core, set_cpu_compiler_flags  # noqa: E402

set_cpu_compiler_flags()  # compile 2× faster, run slower (cores module docstring)
if os.environ.get("PYTEST_XDIST_WORKER", "").startswith("gw"):
    pin_to_one_core(int(os.environ["PYTEST_XDIST_WORKER"][2:]))

jax.config.update("jax_enable_x64", True)


@pytest.fixture(scope="session", autouse=True)
def shared_compilation_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """One jax compilation cache for the whole run: a program one worker compiled is read, not
    compiled again, by the others (and by the notebooks' kernels and the CLI's subprocesses,
    through the environment). It lives in this run's pytest temporary folder (shared by the
    xdist workers, removed by pytest's retention of old runs), so every run starts empty: no
    result depends on an earlier run. A size limit turns on jax's file lock, which makes
    concurrent reads and writes safe; only programs that took ≥ 0.1 s to compile are stored.
    ``STARTRACK_TEST_COMPILE_CACHE=0`` turns it off (to time the suite without it)."""
    if os.environ.get("STARTRACK_TEST_COMPILE_CACHE", "1") == "0":
        return
    base = tmp_path_factory.getbasetemp()
    run = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    path = str(run / "jax-compilation-cache")
    settings = {
        "jax_compilation_cache_dir": path,
        "jax_persistent_cache_min_compile_time_secs": 0.1,
        "jax_compilation_cache_max_size": 4 * 2**30,
    }
    for name, value in settings.items():
        jax.config.update(name, value)
        os.environ[name.upper()] = str(value)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """``--dist loadgroup`` (pyproject's addopts) sends a group to one worker: a test file is one
    group (its module fixtures are built once), except that each case of a test marked
    ``spread`` is a group of its own (the quick experiments: long, independent, 40 of them).
    Runs before xdist's own hook, which reads the groups."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            group = item.nodeid if item.get_closest_marker("spread") else item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(str(group)))
