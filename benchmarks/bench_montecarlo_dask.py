"""Monte Carlo scaling: one process against Dask with 1 and 2 local workers, same seeded
scenes (Table 5.9 configuration), identical totals checked.

    python benchmarks/bench_montecarlo_dask.py [--scenes 40000]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    from startrack_jax import montecarlo as mc
    from startrack_jax.montecarlo_dask import client_for
    from startrack_jax.presets import thesis_setup
    from startrack_jax.starid import PyramidConfig

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=40_000)
    ap.add_argument("--chunk", type=int, default=2000)
    args = ap.parse_args()
    setup = thesis_setup("magnitude", PyramidConfig.v03())
    mc.run_monte_carlo(setup, args.chunk, seed=1, chunk=args.chunk, progress=False)  # compile
    t0 = time.perf_counter()
    one = mc.run_monte_carlo(setup, args.scenes, seed=5, chunk=args.chunk, progress=False)
    rows = {"one process": args.scenes / (time.perf_counter() - t0)}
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
            if res.counts != one.counts:
                raise SystemExit(f"totals differ with {workers} workers")
    load = os.getloadavg()[0]
    print(
        f"{os.cpu_count()} cores, load {load:.2f}; {args.scenes} scenes, chunk {args.chunk}; "
        "totals identical to one process"
    )
    for name, rate in rows.items():
        print(f"  {name:20s} {rate:9.0f} scenes/s  ({rate / rows['one process']:.2f}x)")
    out = ROOT / "results" / "benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_montecarlo_dask.json").write_text(
        json.dumps({"scenes_per_s": rows, "load": load, "scenes": args.scenes}, indent=1)
    )


if __name__ == "__main__":
    main()
