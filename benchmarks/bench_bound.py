"""Benchmark: Fisher accumulation of the catalogue bound, in memory and streamed from 2MASS files.

    python benchmarks/bench_bound.py [--stars 10000000] [--rows 10000000] [--quick]

(a) In memory: random stars (unit vectors, T 2000–30000 K, C 1e-22–1e-16, magnitudes 0–15) in
    chunks of 1e6 through ``FisherAccumulator.add_stars``: stars/s (target ≥ 1e7 stars/s);
    then ``bound.centroid_fisher`` + ``bound.attitude_fisher`` (one jitted JAX function) on the
    same arrays, and the agreement of the two sums.
(b) Streamed: a 2MASS PSC-format gzip file of ``--rows`` rows (and one of rows/10) is generated
    in a temporary folder, then ``bound.accumulate(iter_2mass([path], chunk_rows),
    StarModel("J", ("J", "H")))`` is timed on each: rows/s, and peak memory (tracemalloc's peak
    of Python/numpy allocations, and the growth of the process' ru_maxrss) to show that memory
    does not grow with the file's size; then the time split between parsing and the bound.
    ``--chunk-rows`` defaults to min(1e5, rows/10) so both files span whole chunks: iter_2mass's
    own 1e6 would need ~36 GB in ``star_parameters`` (its vmapped Newton colour → temperature
    solve holds ~36 kB per star). (b) runs first, so that (a)'s arrays do not mask its
    ru_maxrss.

``--quick``: 1e6 stars and 2e5 rows (under a minute).
"""

from __future__ import annotations

import argparse
import gzip
import resource
import tempfile
import time
import tracemalloc
from pathlib import Path

import _report
import jax
import numpy as np

import bound
from bound.fisher import FISHER_CONSTANT
from startrack_jax.catalog import StarTable, iter_2mass, twomass
from startrack_jax.catalog.fixed_width import parse_chunks
from startrack_jax.catalog.twomass import PSC_SAMPLE_RECORD

CHUNK = 1_000_000
MODEL = bound.StarModel("J", ("J", "H"))

# A PSC record (psc_aaa.gz line 1); fields 0 ra, 1 decl, 6 j_m, 10 h_m, 14 k_m are replaced.
_PSC_FIELDS = PSC_SAMPLE_RECORD.split("|")
_VARIABLE = {0: "%.6f", 1: "%.6f", 6: "%.3f", 10: "%.3f", 14: "%.3f"}
_ROW_FORMAT = (
    "|".join(_VARIABLE.get(i, f.replace("%", "%%")) for i, f in enumerate(_PSC_FIELDS)) + "\n"
)
assert len(_PSC_FIELDS) == 60


def _count(text: str) -> int:
    return int(float(text))


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


# ---------------------------------------------------------------------------------------------
# (a) in memory


def random_stars(rng: np.random.Generator, n: int):
    """(unit vectors, magnitude, T [K], C) of n random stars."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    temperature = rng.uniform(2000.0, 30000.0, n)
    dilution = 10.0 ** rng.uniform(-22.0, -16.0, n)
    magnitude = rng.uniform(0.0, 15.0, n)
    return v, magnitude, temperature, dilution


@jax.jit
def _jax_fisher(r, temperature, dilution):
    return bound.attitude_fisher(r, bound.centroid_fisher(temperature, dilution, 1.0, 1.0))


def bench_in_memory(n_stars: int, seed: int) -> dict:
    print(f"(a) in-memory accumulation: {n_stars:.3g} stars in chunks of {CHUNK:.0e}")
    sizes = [min(CHUNK, n_stars - s) for s in range(0, n_stars, CHUNK)]
    rng = np.random.default_rng(seed)
    warm = random_stars(np.random.default_rng(seed + 1), sizes[0])
    t0 = time.perf_counter()
    bound.FisherAccumulator().add_stars(*warm)
    warm_acc = time.perf_counter() - t0
    t0 = time.perf_counter()
    for n in sorted(set(sizes)):
        w = warm if n == sizes[0] else random_stars(np.random.default_rng(seed + 1), n)
        jax.block_until_ready(_jax_fisher(w[0], w[2], w[3]))
    warm_jax = time.perf_counter() - t0
    del warm

    acc = bound.FisherAccumulator()
    t_acc = t_jax = 0.0
    total_jax = np.zeros((3, 3))
    for n in sizes:
        r, m, t, c = random_stars(rng, n)
        t0 = time.perf_counter()
        acc.add_stars(r, m, t, c)
        t_acc += time.perf_counter() - t0
        t0 = time.perf_counter()
        f = jax.block_until_ready(_jax_fisher(r, t, c))
        t_jax += time.perf_counter() - t0
        total_jax += np.asarray(f)
    rel = np.max(np.abs(acc.matrices.sum(axis=0) - total_jax / FISHER_CONSTANT)) / np.max(
        np.abs(total_jax / FISHER_CONSTANT)
    )
    rate = n_stars / t_acc
    print(
        f"    FisherAccumulator.add_stars   : {t_acc:8.3f} s  {rate:10.3g} stars/s  "
        f"(target >= 1e7: {'met' if rate >= 1e7 else 'NOT met'}; first call on a new "
        f"shape {warm_acc:.2f} s, excluded)"
    )
    print(
        f"    centroid_fisher+attitude_fisher (jax jit, one 3x3 sum): {t_jax:8.3f} s  "
        f"{n_stars / t_jax:10.3g} stars/s  (compile {warm_jax:.2f} s, excluded)"
    )
    print(
        f"    sum over bins vs jax sum: max rel. difference {rel:.1e}; "
        f"{acc.counts.sum()} stars binned, {acc.counts_cut.sum()} with iota >= 1"
    )
    return {
        "stars": n_stars,
        "stars_per_s": {
            "FisherAccumulator.add_stars": rate,
            "jax jit, one 3x3 sum": n_stars / t_jax,
        },
        "max_relative_difference": float(rel),
    }


# ---------------------------------------------------------------------------------------------
# (b) streamed from 2MASS files


def _psc_block(rng: np.random.Generator, n: int) -> bytes:
    """n PSC records: random sky positions; J, H, Ks in 5–15 mag with J−H in −0.2..1.0."""
    ra = rng.uniform(0.0, 360.0, n)
    dec = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))
    j = rng.uniform(5.2, 15.0, n)
    h = np.clip(j - rng.uniform(-0.2, 1.0, n), 5.0, 15.0)
    ks = np.clip(h - rng.uniform(-0.1, 0.4, n), 5.0, 15.0)
    values = np.stack([ra, dec, j, h, ks], axis=1).ravel().tolist()
    return ((_ROW_FORMAT * n) % tuple(values)).encode("latin-1")


def write_psc(paths_rows: list[tuple[Path, int]], seed: int, block: int = 100_000) -> None:
    """Write gzip PSC files; the files share their first rows (the same random stream)."""
    rng = np.random.default_rng(seed)
    handles = [gzip.open(p, "wb", compresslevel=1) for p, _ in paths_rows]
    try:
        done = 0
        total = max(n for _, n in paths_rows)
        while done < total:
            k = min(block, total - done)
            data = _psc_block(rng, k)
            for fh, (_, n) in zip(handles, paths_rows, strict=True):
                if done + k <= n:
                    fh.write(data)
                elif done < n:  # the block straddles this file's end
                    cut = 0
                    for _ in range(n - done):
                        cut = data.index(b"\n", cut) + 1
                    fh.write(data[:cut])
            done += k
    finally:
        for fh in handles:
            fh.close()


def _warm_up(sizes: set[int]) -> float:
    """Compile star_parameters and add_stars for the chunk shapes that will occur."""
    t0 = time.perf_counter()
    for n in sorted(sizes):
        nan = np.full(n, np.nan)
        j = np.linspace(5.0, 15.0, n)
        table = StarTable(
            catalog="warm-up",
            ids=np.arange(n),
            ra=np.zeros(n),
            dec=np.zeros(n),
            epoch=2000.0,
            pm_ra=nan,
            pm_dec=nan,
            parallax=nan,
            magnitudes={"J": j, "H": j - 0.4},
        )
        bound.FisherAccumulator().add_table(table, MODEL)
    return time.perf_counter() - t0


def _chunk_sizes(n: int, chunk: int) -> set[int]:
    return {min(n, chunk)} | ({n % chunk} if n > chunk and n % chunk else set())


def bench_streaming(rows: int, chunk_rows: int, seed: int, workdir: Path) -> dict:
    small_rows = max(rows // 10, 1)
    print(
        f"(b) 2MASS stream: iter_2mass(chunk_rows={chunk_rows:.3g}) -> bound.accumulate, "
        f"StarModel('J', ('J', 'H'))"
    )
    small, big = workdir / "psc_small.gz", workdir / "psc_big.gz"
    t0 = time.perf_counter()
    write_psc([(small, small_rows), (big, rows)], seed)
    gen = time.perf_counter() - t0
    print(
        f"    generated {rows:.3g} + {small_rows:.3g} rows in {gen:.1f} s "
        f"(gzip level 1: {big.stat().st_size / 1e6:.0f} MB + "
        f"{small.stat().st_size / 1e6:.0f} MB)"
    )
    warm = _warm_up(_chunk_sizes(small_rows, chunk_rows) | _chunk_sizes(rows, chunk_rows))
    print(
        f"    warm-up (JAX compile + one chunk per shape): {warm:.1f} s (excluded); "
        f"ru_maxrss now {_maxrss_mb():.0f} MB"
    )
    out = {"rows_per_s_under_tracemalloc": {}, "tracemalloc_peak_mb": {}}
    for path, n in ((small, small_rows), (big, rows)):
        before = _maxrss_mb()
        tracemalloc.start()
        t0 = time.perf_counter()
        acc = bound.accumulate(iter_2mass([path], chunk_rows), MODEL)
        dt = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        after = _maxrss_mb()
        assert acc.counts.sum() == n, (acc.counts.sum(), n)
        out["rows_per_s_under_tracemalloc"][str(n)] = n / dt
        out["tracemalloc_peak_mb"][str(n)] = peak
        print(
            f"    {n:9.3g} rows: {dt:7.1f} s {n / dt:9.3g} rows/s (under tracemalloc); "
            f"tracemalloc peak {peak:6.1f} MB; ru_maxrss {before:.0f} -> {after:.0f} MB "
            f"(+{after - before:.0f})"
        )
    # where the time goes, without tracemalloc's per-allocation cost, on the small file
    t0 = time.perf_counter()
    for _ in iter_2mass([small], chunk_rows):
        pass
    parse = time.perf_counter() - t0
    t0 = time.perf_counter()
    bound.accumulate(iter_2mass([small], chunk_rows), MODEL)
    total = time.perf_counter() - t0
    print(
        f"    {small_rows:9.3g} rows, no tracemalloc: {total:7.1f} s {small_rows / total:9.3g} "
        f"rows/s; of which iter_2mass alone {parse:.1f} s ({small_rows / parse:.3g} rows/s), "
        f"star_parameters + add_stars {total - parse:.1f} s"
    )
    out["rows_per_s"] = small_rows / total
    out["iter_2mass_rows_per_s"] = small_rows / parse
    # the record-by-record parser alone (iter_2mass' specification, and its path wherever the
    # block parser declines)
    t0 = time.perf_counter()
    for _ in parse_chunks([small], twomass._parse, twomass._NAMES, chunk_rows, twomass._LIMITS):
        pass
    t_records = time.perf_counter() - t0
    out["record_by_record_rows_per_s"] = small_rows / t_records
    print(
        f"    iter_2mass record by record (no block parser): {small_rows / t_records:.3g} rows/s;"
        f" the block parser (numpy loadtxt) makes iter_2mass {t_records / parse:.1f}x faster"
    )
    # the baseline reader: pandas' C parser on the same file and fields, without iter_2mass's
    # checks (field count, number syntax, ranges) and their file:line errors
    import pandas as pd

    t0 = time.perf_counter()
    n_pd = 0
    for frame in pd.read_csv(
        small,
        sep="|",
        header=None,
        usecols=[0, 1, 6, 8, 10, 12, 14, 16, 18, 21],
        na_values=["\\N"],
        keep_default_na=False,
        chunksize=chunk_rows,
    ):
        n_pd += len(frame)
    t_pd = time.perf_counter() - t0
    assert n_pd == small_rows, (n_pd, small_rows)
    out["pandas_read_csv_rows_per_s"] = small_rows / t_pd
    print(
        f"    baseline pandas.read_csv (C engine, same 10 fields, no checks): "
        f"{small_rows / t_pd:.3g} rows/s = {parse / t_pd:.1f}x iter_2mass"
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--stars", type=_count, default=10_000_000, help="stars for (a) (default 1e7)"
    )
    parser.add_argument(
        "--rows",
        type=_count,
        default=10_000_000,
        help="rows of the generated 2MASS file for (b) (default 1e7)",
    )
    parser.add_argument(
        "--chunk-rows",
        type=_count,
        default=None,
        help="iter_2mass chunk for (b) (default min(1e5, rows/10); iter_2mass's "
        "own 1e6 needs ~36 GB: star_parameters' vmapped Newton colour-"
        "temperature solve holds ~36 kB per star)",
    )
    parser.add_argument("--quick", action="store_true", help="1e6 stars, 2e5 rows")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.quick:
        args.stars, args.rows = 1_000_000, 200_000
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}; numpy {np.__version__}")
    with tempfile.TemporaryDirectory(prefix="bench_bound_") as tmp:
        chunk = args.chunk_rows or max(min(100_000, args.rows // 10), 1)
        streaming = bench_streaming(args.rows, chunk, args.seed, Path(tmp))
    in_memory = bench_in_memory(args.stars, args.seed)
    _report.write("bench_bound", {"in_memory": in_memory, "2mass_stream": streaming})


if __name__ == "__main__":
    main()
