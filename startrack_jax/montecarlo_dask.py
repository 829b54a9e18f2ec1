"""The Monte Carlo's chunks on Dask (``dask.distributed``): chunks as tasks, tallies merged
exactly by the caller.

``chunk_results`` yields ``((start, stop), (counts, histogram, seconds))`` for each chunk as it
finishes: in order in this process when no client is given, or as tasks of a
``dask.distributed.Client`` (the setup scattered to every worker once) in completion order;
``task_results`` does the same for any function of (setup, *job) (the false-match
calibration's chunk records).
``run_monte_carlo`` writes each finished chunk's checkpoint at once (in the calling process,
which holds the folder's lock) and sums the integer tallies in plan order, so the totals of a
seeded run are bit-for-bit those of one process whatever the number of workers: a chunk's
scenes depend only on the seed and their indices (``fold_in``), never on where they ran.

``client_for(scheduler, workers)`` opens a client on a running scheduler's address (a real
cluster: dask-jobqueue, dask-kubernetes, ``dask scheduler`` + ``dask worker``) or on a local
cluster of ``workers`` single-threaded worker processes, worker *i* pinned to core *i*
(``cores.pin_to_one_core``: XLA's CPU runtime measured 2× faster per process on one core).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from .cores import pin_to_one_core
from .errors import UsageError


def task_results(
    fn: Callable, setup: Any, jobs: Sequence[tuple], client: Any = None
) -> Iterator[tuple[tuple, Any]]:
    """``(job, fn(setup, *job))`` for every job: in order in this process when no client is
    given, or as tasks of ``client`` (``setup`` scattered to every worker once) in completion
    order. The caller writes its records and merges its tallies (module docstring)."""
    if client is None:
        for job in jobs:
            yield job, fn(setup, *job)
        return
    from distributed import as_completed

    if not jobs:
        return
    remote = client.scatter(setup, broadcast=True)
    futures = {client.submit(fn, remote, *job, pure=False): job for job in jobs}
    try:
        for future in as_completed(futures):
            yield futures[future], future.result()
    finally:
        for future in futures:
            future.cancel()


def _timed(setup: Any, run: Callable, key: Any, start: int, stop: int):
    t0 = time.perf_counter()
    counts, hist = run(setup, key, start, stop)
    return counts, hist, time.perf_counter() - t0


def chunk_results(
    run: Callable, setup: Any, key: Any, ranges: Sequence[tuple[int, int]], client: Any = None
) -> Iterator[tuple[tuple[int, int], tuple]]:
    """Run ``run(setup, key, start, stop)`` for every range (module docstring)."""
    jobs = [(run, key, s, e) for s, e in ranges]
    for (_, _, s, e), result in task_results(_timed, setup, jobs, client):
        yield (s, e), result


QUIET_SCHEDULER = {"dashboard_address": "127.0.0.1:0"}
"""The scheduler's HTTP routes (its health and metrics, no dashboard) on a free local port:
with ``dashboard_address=None`` alone, distributed still binds them to port 8787 and warns when
another cluster (a second run, a parallel test) holds it."""


@contextlib.contextmanager
def client_for(scheduler: str | None = None, workers: int | None = None):
    """A ``distributed.Client`` (module docstring), closed on exit; None when neither is
    given (run in this process)."""
    if not scheduler and not workers:
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UsageError(
            "--scheduler/--workers need dask.distributed: pip install 'startrack-jax[dist]'"
        ) from None
    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    if not isinstance(workers, int) or workers < 1:
        raise UsageError(f"--workers must be a positive integer, got {workers!r}")
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            scheduler_kwargs=QUIET_SCHEDULER,
        ) as cluster,
        Client(cluster) as client,
    ):
        for i, address in enumerate(sorted(client.scheduler_info()["workers"])):
            client.run(pin_to_one_core, i, workers=[address])
        yield client


__all__ = ["QUIET_SCHEDULER", "chunk_results", "client_for", "task_results"]
