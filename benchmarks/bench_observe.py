"""Benchmark: the batched observation simulator (startrack_jax.observe.simulate).

    python benchmarks/bench_observe.py [--scenes 1000000] [--chunk 100000] [--quick]

Default ObservationConfig(), Hipparcos-2 limited to V <= 7. Builds the sky index (timed), warms
up (compiles) every chunk shape used, then simulates --scenes scenes in chunks of --chunk with
``start=`` (scene i depends on (seed, i) only, so the result does not depend on the chunking) and
reports scenes/s, the compile time apart, the mean detections per scene, the fraction of
truncated scenes, and the peak resident memory (bounded by the chunk, not by --scenes).
--quick: 2e5 scenes.
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import _report
import jax
import numpy as np

from startrack_jax.catalog import load_hipparcos2
from startrack_jax.observe import ObservationConfig, build_sky_index, simulate


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=1_000_000)
    ap.add_argument("--chunk", type=int, default=100_000)
    ap.add_argument("--quick", action="store_true", help="2e5 scenes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    n_total = 200_000 if args.quick else args.scenes
    chunk = min(args.chunk, n_total)

    hip = load_hipparcos2()
    cat = hip.select(hip.magnitude("V") <= 7.0)
    cfg = ObservationConfig()
    t0 = time.perf_counter()
    index = build_sky_index(cat, cfg)
    t_index = time.perf_counter() - t0
    key = jax.random.PRNGKey(args.seed)

    # warm-up: one call per distinct chunk size (each is a compiled shape); the compile time is
    # the first call less a steady call of the same size
    sizes = sorted({min(chunk, n_total - s) for s in range(0, n_total, chunk)}, reverse=True)
    t_compile = 0.0
    for m in sizes:
        t0 = time.perf_counter()
        jax.block_until_ready(simulate(index, cfg, key, m))
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        jax.block_until_ready(simulate(index, cfg, key, m))
        t_compile += first - (time.perf_counter() - t0)
    rss_warm = peak_rss_mib()

    n_det = n_trunc = 0
    t0 = time.perf_counter()
    for start in range(0, n_total, chunk):
        m = min(chunk, n_total - start)
        scenes, truth = simulate(index, cfg, key, m, start=start)
        n_det += int(np.asarray(scenes.mask).sum())
        n_trunc += int(np.asarray(truth.truncated).sum())
        del scenes, truth
    t_run = time.perf_counter() - t0

    print(
        f"jax {jax.__version__}, {os.cpu_count()} CPUs, {jax.devices()[0].platform}; "
        f"catalogue {len(cat)} stars (V <= 7), index {index.vectors.shape[0] - 1} stars, "
        f"{index.candidates.shape[0]} cells x {index.candidates.shape[1]} candidates "
        f"(grid {index.grid})"
    )
    print(
        f"index build {t_index:.2f} s; compile {t_compile:.2f} s "
        f"({len(sizes)} shape{'s' if len(sizes) > 1 else ''}); peak RSS after warm-up "
        f"{rss_warm:.0f} MiB"
    )
    print(
        f"observe: {n_total} scenes in {t_run:.2f} s = {n_total / t_run:,.0f} scenes/s "
        f"(chunk {chunk}); mean detections/scene {n_det / n_total:.4f}; truncated "
        f"{n_trunc / n_total:.2e}; peak RSS {peak_rss_mib():.0f} MiB"
    )
    print("baseline: jax's own random/sort kernels in the simulator: bench_xla_cpu.py")
    _report.write(
        "bench_observe",
        {
            "scenes": n_total,
            "chunk": chunk,
            "scenes_per_s": n_total / t_run,
            "compile_s": t_compile,
            "index_build_s": t_index,
            "mean_detections_per_scene": n_det / n_total,
            "truncated_fraction": n_trunc / n_total,
            "peak_rss_mib": peak_rss_mib(),
        },
    )


if __name__ == "__main__":
    main()
