"""Benchmark: µs per identification, batched JAX Pyramid vs the numpy reference, on identical
scenes (the Table 5.9 configuration, §5.4.2: all detected stars in magnitude order, v03 with
every filter; and the same scenes cut to the 10 brightest stars). Compilation is timed apart.

    python benchmarks/bench_pyramid.py [--scenes 20000] [--reference 2000] [--cores all]

The process pins itself to one core first (``startrack_jax.cores``: XLA's CPU runtime runs the
identifier about 2× faster per process on one core than spread over several); ``--cores all``
measures the unpinned process beside it for the comparison. On N cores, N pinned processes
(the Dask Monte Carlo's local workers) give N times the single-stream rate.

Context printed beside ours (not measured here): the thesis' ≈ 255 µs per identification
(Table 5.9: 295.5 s − 40.8 s of simulation per 10^6 runs, C++ on an i7-4500U) and ≈ 150 µs for an
open-source C++ Pyramid on a machine like this one (one core, 10 brightest, 170″).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import _report
import jax
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.cores import pin_to_one_core
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, identify, identify_reference, prepare_database
from startrack_jax.starid.pyramid import as_numpy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20000)
    ap.add_argument("--reference", type=int, default=2000, help="scenes for the numpy oracle")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cores", choices=("one", "all"), default="one", help="pin to one core?")
    args = ap.parse_args()
    if args.cores == "one":
        pin_to_one_core()
    print(f"cores this process may use: {sorted(os.sched_getaffinity(0))}")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"jax {jax.__version__} on {jax.devices()[0].platform}"
    )
    setup = thesis_setup("magnitude", PyramidConfig.v03())
    db, cfg = setup.database, setup.pyramid
    prepared = prepare_database(db, cfg.tolerance_arcsec)  # once, outside the timings
    print(f"database: {db.n_stars} stars, {db.n_pairs} pairs; config {cfg}")
    rows = {}
    for label, obs in (
        ("all detected stars (Table 5.9)", setup.observation),
        ("10 brightest", dataclasses.replace(setup.observation, n_brightest=10)),
    ):
        scenes, _ = ob.simulate(setup.index, obs, jax.random.PRNGKey(0), args.scenes)
        scenes = jax.tree.map(np.asarray, scenes)
        n_mean = scenes.mask.sum(1).mean()
        print(f"\n{label}: {args.scenes} scenes, {n_mean:.1f} stars per scene on average")
        t0 = time.perf_counter()
        jax.block_until_ready(identify(prepared, scenes, cfg).status)
        compile_1 = time.perf_counter() - t0
        t1 = _report.best_of(lambda: identify(prepared, scenes, cfg).status, args.repeat)
        out = as_numpy(identify(prepared, scenes, cfg))
        sub = jax.tree.map(lambda x: x[: args.reference], scenes)
        t0 = time.perf_counter()
        ref = identify_reference(db, sub, cfg)
        t_ref = time.perf_counter() - t0
        same = np.array_equal(ref.ids, out["ids"][: args.reference]) and np.array_equal(
            ref.status, out["status"][: args.reference]
        )
        per = 1e6 / args.scenes
        print(f"  first call (compile + run): {compile_1:.2f} s")
        print(
            f"  JAX, one stream: {t1 * per:8.1f} µs per identification "
            f"({args.scenes / t1:,.0f} per second)"
        )
        print(
            f"  numpy reference: {t_ref * 1e6 / args.reference:7.1f} µs per identification "
            f"({args.reference} scenes; outcomes identical to JAX: {same})"
        )
        print(
            f"  mean kernels tried {out['n_kernels'].mean():.3f}; identified "
            f"{np.mean(out['status'] == 0):.4f}"
        )
        rows[label] = {
            "scenes": args.scenes,
            "us_per_identification": {
                "jax, one stream": t1 * per,
                "numpy reference": t_ref * 1e6 / args.reference,
            },
            "first_call_s": compile_1,
            "outcomes_identical": bool(same),
            "identified_fraction": float(np.mean(out["status"] == 0)),
        }
    print(
        "\nthesis ≈ 255 µs (C++, i7-4500U); open-source C++ Pyramid ≈ 150 µs (one core, "
        "10 brightest): context figures, not measured here"
    )
    _report.write(f"bench_pyramid_cores_{args.cores}", {"cores": args.cores, "rows": rows})


if __name__ == "__main__":
    main()
