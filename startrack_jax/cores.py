"""One process per CPU core, and XLA's CPU compile flags (application layer).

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

Compile flags. On this CPU most of a short run is XLA compiling: the simulator's program takes
≈ 7 s and the identifier's ≈ 3.5 s, one LLVM module per fusion (≈ 120 of each). Two XLA
options halve that (``CPU_COMPILER_FLAGS``): XLA's loop emitters instead of its newer fusion
emitters, and LLVM at -O1 instead of -O2. They cost run time (4–29 %, measured in
``set_cpu_compiler_flags``), so the command line and the library keep XLA's defaults: a full
run is bound by run time. The test suite, bound by compiling, sets them; so may a caller whose
runs are short (``set_cpu_compiler_flags()``, before jax's first computation, like pinning).
"""

from __future__ import annotations

import os
import pkgutil

# XLA_FLAGS entries ``set_cpu_compiler_flags`` adds (module docstring); the second is a generic
# backend option, so it is left out where an accelerator plugin is installed
CPU_COMPILER_FLAGS = ("--xla_cpu_use_fusion_emitters=false", "--xla_backend_optimization_level=1")
# XLA aborts the process on a flag it does not know, and flags come and go between releases:
# they are set only under the jaxlib releases they were measured and tested with
FLAGS_TESTED_WITH_JAXLIB = ("0.10",)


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


def set_cpu_compiler_flags() -> bool:
    """Add ``CPU_COMPILER_FLAGS`` to the ``XLA_FLAGS`` environment variable (module docstring).

    Measured with ``python benchmarks/bench_compile.py`` (2-core CPU, jax 0.10.2, load ≈ 1, a
    fresh process on one core each, the Table 5.9 setup with false stars, 20 000 scenes):
    compiling the simulator 7.2 → 3.3 s, the identifier 3.5 → 1.7 s, every program of the run
    12.8 → 6.2 s (ratio 0.46–0.54 in six runs); run time 25.8 → 28.6 µs per simulated scene
    and 170 → 198 µs per identification — over the six runs +4 to +16 % and +5 to +29 %
    (medians +11 % and +16 %: single-core timings here vary by ±10 %). The same outcomes
    scene by scene in every run. The test suite (2 workers, quiet): 935 → 694 s.

    A flag the variable already names (a user's own choice) is left as it is. XLA reads the
    variable when jax's backend starts, so after that nothing is changed; nothing is changed
    either under a jaxlib outside ``FLAGS_TESTED_WITH_JAXLIB`` (XLA aborts on a flag it does
    not know). Subprocesses started later (Dask local workers, notebook kernels) inherit it.

    Returns:
        Whether the variable was changed.
    """
    import jaxlib
    from jax._src import xla_bridge  # no public query of "has the backend started?"

    release = ".".join(jaxlib.__version__.split(".")[:2])
    if xla_bridge.backends_are_initialized() or release not in FLAGS_TESTED_WITH_JAXLIB:
        return False
    wanted = CPU_COMPILER_FLAGS[:1] if _accelerator_plugins() else CPU_COMPILER_FLAGS
    present = os.environ.get("XLA_FLAGS", "")
    named = {f.split("=")[0] for f in present.split()}
    added = [f for f in wanted if f.split("=")[0] not in named]
    if added:
        os.environ["XLA_FLAGS"] = " ".join([present, *added]).strip()
    return bool(added)


def _accelerator_plugins() -> list[str]:
    """Installed jax accelerator plugins (the ``jax_plugins`` namespace: CUDA, ROCm, …)."""
    try:
        import jax_plugins
    except ImportError:
        return []
    return [m.name for m in pkgutil.iter_modules(jax_plugins.__path__)]


__all__ = ["CPU_COMPILER_FLAGS", "pin_to_one_core", "set_cpu_compiler_flags"]
