"""One process per CPU core: pin this process to a single core (application layer).

Why. XLA's CPU runtime runs a jitted program's small ops — the identifier's ``lax.map`` over
scenes, its kernel and triangle loops — as tasks handed between its own threads. Spread over
several cores every hand-off is a cross-core wake-up; on one core it is not. Measured on this
project's 2-core CPU (jax 0.10.2, quiet machine, the Table 5.9 setup: v03, all detected stars,
10 000 scenes, best of 3; ``python benchmarks/bench_pyramid.py`` prints the same comparison):

* simulate + identify, one process on both cores: 262 µs per scene;
* the same process pinned to one core: 128 µs per scene (2.0× faster on half the hardware);
* the former default, two host threads in one process on both cores: 140 µs per scene.

So the library starts no threads, and a CPU's cores are used by one pinned process each: the
command line pins itself (``startrack run`` without ``--workers``), and the Dask Monte Carlo's
local cluster pins worker *i* to core *i* (``montecarlo_dask.client_for``). Library callers
(a notebook, a script) choose for themselves: ``pin_to_one_core()`` is one call.

It must happen before jax's first computation: the CPU runtime sizes its thread pool from the
cores the process may use when it starts (pinned after that, the same run measured 267 µs per
scene: no gain), so once jax's backend is up ``pin_to_one_core`` changes nothing and returns
None. Pinning is Linux's ``sched_setaffinity`` applied to every thread of the process (and, by
inheritance, to every thread started later). Where the platform has no affinity call (macOS,
Windows) nothing is changed and None is returned.
"""

from __future__ import annotations

import os


def pin_to_one_core(core: int | None = None) -> int | None:
    """Pin every thread of this process to one CPU core (module docstring).

    Args:
        core: the core's number; default the lowest-numbered core this process may run on
            now. A number outside the process's allowed set is taken modulo the set's size
            (worker *i* of *n* on a machine with fewer than *n* allowed cores shares).

    Returns:
        The core pinned to, or None where nothing was changed: the platform has no affinity
        call, or jax's backend has already started (module docstring).
    """
    if not hasattr(os, "sched_setaffinity"):
        return None
    from jax._src import xla_bridge  # no public query of "has the backend started?"

    if xla_bridge.backends_are_initialized():
        return None
    allowed = sorted(os.sched_getaffinity(0))
    chosen = allowed[0] if core is None else allowed[int(core) % len(allowed)]
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, {chosen})
        except OSError:  # a thread that ended meanwhile
            pass
    return chosen


__all__ = ["pin_to_one_core"]
