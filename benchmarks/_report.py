"""What every benchmark records beside its printout: the machine and its load, and its numbers
as JSON under ``results/benchmarks/`` (written atomically)."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import jax

from startrack_jax.files import atomic_write

ROOT = Path(__file__).resolve().parents[1]


def machine() -> dict:
    """The CPU, its cores (all, and those this process may use), the 1-minute load, jax."""
    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "processor": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "cores_this_process_may_use": allowed,
        "load_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "jax": jax.__version__,
        "device": f"{jax.devices()[0].platform} {jax.devices()[0].device_kind}",
    }


def best_of(f, repeat: int) -> float:
    """Shortest of ``repeat`` wall-clock times [s] of ``f()``, waited on with
    ``jax.block_until_ready``."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(f())
        times.append(time.perf_counter() - t)
    return min(times)


def write(name: str, numbers: dict, out: str | os.PathLike | None = None) -> Path:
    """Write ``{"machine": machine(), **numbers}`` to ``out`` (default
    ``results/benchmarks/NAME.json``) atomically; print and return the path."""
    path = Path(out) if out else ROOT / "results" / "benchmarks" / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps({"machine": machine(), **numbers}, indent=1, default=float))
    print(f"wrote {path}")
    return path
