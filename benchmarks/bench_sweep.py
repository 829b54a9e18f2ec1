"""Benchmark: a δθ sweep compiled once (traced tolerances, one database prepared at the largest
δθ) beside the old layout (a database prepared per value: another neighbour table and capacity,
so another compile each), and a FOV sweep of the simulator, on the same scenes.

    python benchmarks/bench_sweep.py [--scenes 2000] [--values 110,130,...,260] [--quick]

Pinned to one core first (``startrack_jax.cores``). Table 5.3's setup (v01, position order);
each value identifies the same simulated scenes; outcomes are checked identical between the
two layouts. Times are wall seconds per value: the first value of each layout includes its
compile. Writes results/benchmarks/bench_sweep.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import _report
import jax
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.cores import pin_to_one_core
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, identify, prepare_database

_COMPILES = [0]
jax.monitoring.register_event_duration_secs_listener(
    lambda name, *a, **k: _COMPILES.__setitem__(
        0, _COMPILES[0] + (name == "/jax/core/compile/backend_compile_duration")
    )
)


def compiles() -> int:
    return _COMPILES[0]


def _timed(f):
    before, t = compiles(), time.perf_counter()
    out = jax.block_until_ready(f())
    return out, time.perf_counter() - t, compiles() - before


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=2000)
    ap.add_argument("--values", default="110,130,150,170,190,220,260")
    ap.add_argument("--quick", action="store_true", help="300 scenes, three values")
    args = ap.parse_args()
    if args.quick:
        args.scenes, args.values = 300, "130,170,220"
    pinned = pin_to_one_core()
    values = [float(x) for x in args.values.split(",")]
    setup = thesis_setup("position", PyramidConfig.v01())
    scenes, _ = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(5), args.scenes)
    shared = prepare_database(setup.database, max(values))
    rows = []
    for value in values:
        cfg = dataclasses.replace(setup.pyramid, tolerance_arcsec=value)
        old, t_old, c_old = _timed(
            lambda cfg=cfg: identify(
                prepare_database(setup.database, cfg.tolerance_arcsec), scenes, cfg
            )
        )
        new, t_new, c_new = _timed(lambda cfg=cfg: identify(shared, scenes, cfg))
        same = all(
            np.array_equal(np.asarray(a), np.asarray(b))
            for a, b in zip(
                (old.ids, old.status, old.n_kernels),
                (new.ids, new.status, new.n_kernels),
                strict=True,
            )
        )
        rows.append(
            dict(
                value=value,
                per_value_s=t_old,
                per_value_compiles=c_old,
                shared_s=t_new,
                shared_compiles=c_new,
                same_outcomes=same,
            )
        )
        print(
            f"δθ = {value:5.0f}″  database per value {t_old:6.2f} s ({c_old} compiles)   "
            f"shared database {t_new:6.2f} s ({c_new} compiles)   same outcomes: {same}"
        )
    total_old = sum(r["per_value_s"] for r in rows)
    total_new = sum(r["shared_s"] for r in rows)
    print(
        f"sweep of {len(values)} values × {args.scenes} scenes: per value {total_old:.1f} s, "
        f"shared {total_new:.1f} s (pinned: {pinned is not None})"
    )
    # the simulator: a FOV sweep on one index built at the widest FOV
    fovs = (15.0, 20.0, 25.457, 30.0)
    index = thesis_setup("position", PyramidConfig.v01(), fov_deg=max(fovs)).index
    sim = []
    for fov in fovs:
        cfg = dataclasses.replace(setup.observation, fov_deg=fov)
        _, t, c = _timed(
            lambda cfg=cfg: ob.simulate(index, cfg, jax.random.PRNGKey(1), args.scenes)
        )
        sim.append(dict(fov_deg=fov, seconds=t, compiles=c))
        print(f"simulate, FOV {fov:6.3f}°: {t:6.2f} s ({c} compiles)")
    _report.write(
        "bench_sweep",
        dict(
            scenes=args.scenes,
            tolerance_sweep=rows,
            fov_sweep=sim,
            total_per_value_s=total_old,
            total_shared_s=total_new,
        ),
    )


if __name__ == "__main__":
    main()
