"""Monte Carlo scaling: one process (on all cores, and pinned to one core) against Dask with 1
and 2 local workers (each pinned to its own core), same seeded scenes (Table 5.9
configuration), identical totals checked.

    python benchmarks/bench_montecarlo_dask.py [--scenes 40000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import _report

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _setup():
    from startrack_jax.presets import thesis_setup
    from startrack_jax.starid import PyramidConfig

    return thesis_setup("magnitude", PyramidConfig.v03())


def _one_process(setup, scenes: int, chunk: int) -> tuple[float, dict[str, int]]:
    """(scenes/s, the totals) of one process, compilation excluded."""
    from startrack_jax import montecarlo as mc

    mc.run_monte_carlo(setup, chunk, seed=1, chunk=chunk, progress=False)  # compile
    t0 = time.perf_counter()
    one = mc.run_monte_carlo(setup, scenes, seed=5, chunk=chunk, progress=False)
    return scenes / (time.perf_counter() - t0), one.counts


def main() -> None:
    from startrack_jax import montecarlo as mc
    from startrack_jax.montecarlo_dask import client_for

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=40_000)
    ap.add_argument("--chunk", type=int, default=2000)
    ap.add_argument("--pinned-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.pinned_child:  # the pinned single process, run as a child (pinning precedes jax)
        from startrack_jax.cores import pin_to_one_core

        pin_to_one_core()
        rate, counts = _one_process(_setup(), args.scenes, args.chunk)
        print(json.dumps({"rate": rate, "counts": counts}))
        return
    child = subprocess.run(
        [sys.executable, __file__, "--pinned-child", "--scenes", str(args.scenes)]
        + ["--chunk", str(args.chunk)],
        capture_output=True,
        text=True,
        check=True,
    )
    pinned = json.loads(child.stdout.strip().splitlines()[-1])
    setup = _setup()
    rate, counts = _one_process(setup, args.scenes, args.chunk)
    if pinned["counts"] != counts:
        raise SystemExit("totals differ between the pinned and the unpinned process")
    rows = {"one process": rate, "one process, 1 core": pinned["rate"]}
    for workers in (1, 2):
        with client_for(workers=workers) as client:
            mc.run_monte_carlo(
                setup, args.chunk * workers, seed=1, chunk=args.chunk, progress=False, client=client
            )  # compile on every worker
            t0 = time.perf_counter()
            res = mc.run_monte_carlo(
                setup, args.scenes, seed=5, chunk=args.chunk, progress=False, client=client
            )
            rows[f"dask, {workers} worker(s)"] = args.scenes / (time.perf_counter() - t0)
            if res.counts != counts:
                raise SystemExit(f"totals differ with {workers} workers")
    load = os.getloadavg()[0]
    print(
        f"{os.cpu_count()} cores, load {load:.2f}; {args.scenes} scenes, chunk {args.chunk}; "
        "totals identical to one process"
    )
    for name, rate in rows.items():
        print(f"  {name:20s} {rate:9.0f} scenes/s  ({rate / rows['one process']:.2f}x)")
    _report.write("bench_montecarlo_dask", {"scenes_per_s": rows, "scenes": args.scenes})


if __name__ == "__main__":
    main()
