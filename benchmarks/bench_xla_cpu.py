"""Benchmark: each ``startrack_jax.xla_cpu`` kernel against jax's own, inside the simulator.

    python benchmarks/bench_xla_cpu.py [--scenes 20000] [--repeats 3]

Default ``ObservationConfig()`` (1024 px, raster order), Hipparcos-2 V ≤ 7. For each variant one
kernel of ``xla_cpu`` is swapped for jax's own (the rest unchanged), the simulator re-traced and
timed on two call sizes: 100 scenes (a Monte Carlo block, ``montecarlo``) and ``--scenes``
scenes (sub-batched by ``map_batches``); best of ``--repeats`` after a compiling call. Each row
says whether the scenes are identical to ours to the bit. Writes
``results/benchmarks/bench_xla_cpu.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from startrack_jax import observe as ob
from startrack_jax import xla_cpu as xc
from startrack_jax.catalog import load_hipparcos2

ROOT = Path(__file__).resolve().parents[1]


def _wrap(k):
    return jax.random.wrap_key_data(k, impl="threefry2x32")


def _rbg(k):
    return jax.random.wrap_key_data(jnp.concatenate([k, k])[:4], impl="rbg")


def _sign_ndtri(b):
    t, _, negative = xc.normal_inputs(b)
    z = jax.scipy.special.ndtri(t)
    return jnp.where(negative, -z, z)


VARIANTS = {  # name: (what replaces ours, {xla_cpu attribute: replacement})
    "ours": ("all xla_cpu kernels", {}),
    "jax_threefry": (
        "jax.random.split / bits / uniform (same bits)",
        {
            "split": lambda k, n: jax.random.key_data(jax.random.split(_wrap(k), n)),
            "bits": lambda k, shape: jax.random.bits(_wrap(k), shape, jnp.uint64),
            "uniform_at": lambda k, c: jax.random.uniform(_wrap(k), c.shape)[c],
        },
    ),
    "rbg_bits": (
        "jax.random.bits of 'rbg' keys (another stream)",
        {
            "split": lambda k, n: jax.random.key_data(jax.random.split(_rbg(k), n))[:, :2],
            "bits": lambda k, shape: jax.random.bits(_rbg(k), shape, jnp.uint64),
            "uniform_at": lambda k, c: jax.random.uniform(_rbg(k), c.shape)[c],
        },
    ),
    "ndtri": (
        "jax.scipy.special.ndtri of the same t (last-bit differences)",
        {
            "normal_from_bits": _sign_ndtri,
        },
    ),
    "jax_normal": (
        "jax.random.normal (erf_inv; another stream)",
        {
            "normal": lambda k, shape: jax.random.normal(_wrap(k), shape),
        },
    ),
    "jnp_log": ("jnp.log in AS241's tails", {"log": jnp.log}),
    "jnp_cumsum_nonzero": (
        "jnp.cumsum and jnp.nonzero(size=)",
        {
            "rank": lambda m: (jnp.cumsum(m) - m, jnp.sum(m)),
            "first_true": lambda m, n: (
                jnp.nonzero(m, size=n, fill_value=0)[0].astype(jnp.int32),
                jnp.sum(m),
            ),
        },
    ),
    "jnp_sort": ("jnp.sort of the raster keys", {"sort_rows": lambda k: jnp.sort(k, axis=1)}),
    "one_batch": ("one vmap over the whole call (no sub-batches)", {"SUB_BATCH": 10**9}),
}


@contextlib.contextmanager
def swapped(replacements):
    old = {name: getattr(xc, name) for name in replacements}
    for name, f in replacements.items():
        setattr(xc, name, f)
    jax.clear_caches()  # re-trace the simulator with the swapped kernel
    try:
        yield
    finally:
        for name, f in old.items():
            setattr(xc, name, f)
        jax.clear_caches()


def digest(out) -> str:
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(out):
        h.update(np.ascontiguousarray(np.asarray(leaf)).tobytes())
    return h.hexdigest()[:16]


def time_call(f, repeats: int) -> tuple[float, object]:
    out = jax.block_until_ready(f())  # compile
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", nargs="*", default=None, help="variant names")
    args = ap.parse_args()
    hip = load_hipparcos2()
    cfg = ob.ObservationConfig()
    index = ob.build_sky_index(hip.select(hip.magnitude("V") <= 7.0), cfg)
    key = jax.random.PRNGKey(0)
    rows, ref = [], {}
    for name, (what, repl) in VARIANTS.items():
        if args.only and name not in args.only and name != "ours":
            continue
        row = {"variant": name, "replaces_ours_with": what}
        with swapped(repl):
            for n in (100, args.scenes):
                sec, out = time_call(lambda n=n: ob.simulate(index, cfg, key, n), args.repeats)
                d = digest(out)
                ref.setdefault(n, d)
                row[f"seconds_{n}"] = sec
                row[f"scenes_per_s_{n}"] = n / sec
                row[f"identical_to_ours_{n}"] = d == ref[n]
        rows.append(row)
        print(row, flush=True)
    base = rows[0]
    for r in rows:
        for n in (100, args.scenes):
            r[f"time_vs_ours_{n}"] = r[f"seconds_{n}"] / base[f"seconds_{n}"]
    out = ROOT / "results" / "benchmarks" / "bench_xla_cpu.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "jax": jax.__version__,
        "cpus": os.cpu_count(),
        "platform": jax.devices()[0].platform,
        "command": "python benchmarks/bench_xla_cpu.py " + f"--scenes {args.scenes} "
        f"--repeats {args.repeats}",
        "config": repr(cfg),
    }
    out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(
        f"{'variant':20s} {'100 scenes [ms]':>16s} {'x ours':>7s} "
        f"{f'{args.scenes} scenes [s]':>18s} {'x ours':>7s}  identical"
    )
    for r in rows:
        print(
            f"{r['variant']:20s} {1e3 * r['seconds_100']:16.2f} {r['time_vs_ours_100']:7.2f} "
            f"{r[f'seconds_{args.scenes}']:18.3f} {r[f'time_vs_ours_{args.scenes}']:7.2f}  "
            f"{r['identical_to_ours_100'] and r[f'identical_to_ours_{args.scenes}']}"
        )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
