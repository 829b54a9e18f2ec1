"""Benchmark: XLA's CPU compile flags (``cores.CPU_COMPILER_FLAGS``) against XLA's defaults —
compile seconds and run time of the simulator and the identifier, and whether the outcomes are
the same, each in a fresh process pinned to one core, one after the other in one run.

    python benchmarks/bench_compile.py [--scenes 20000] [--repeat 3] [--quick]

The workload is the Table 5.9 setup (v03, false stars at 2 per scene, all detected stars in
magnitude order); the persistent compilation cache is off, so every program is compiled.
--quick: 2000 scenes, best of 2.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import _report

from startrack_jax.cores import CPU_COMPILER_FLAGS

_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


def _child(n_scenes: int, repeat: int) -> dict:
    """One measurement in this (fresh) process: compile seconds by program, run times."""
    import hashlib

    import jax
    import numpy as np

    from startrack_jax import observe as ob
    from startrack_jax.cores import pin_to_one_core
    from startrack_jax.presets import thesis_setup
    from startrack_jax.starid import PyramidConfig, identify

    pin_to_one_core()
    compiled: dict[str, float] = {}

    def listen(name: str, secs: float, **kw) -> None:
        if name == _COMPILE_EVENT:
            fun = str(kw.get("fun_name", ""))
            compiled[fun] = compiled.get(fun, 0.0) + secs

    jax.monitoring.register_event_duration_secs_listener(listen)
    setup = thesis_setup("magnitude", PyramidConfig.v03(), false_star_rate=2.0)
    db, cfg = setup.identifier_database, setup.pyramid

    def sim():
        return ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(0), n_scenes)[0]

    scenes = jax.block_until_ready(sim())
    out = identify(db, scenes, cfg)
    t_sim = _report.best_of(sim, repeat)
    t_id = _report.best_of(lambda: identify(db, scenes, cfg).status, repeat)
    status, ids = np.asarray(out.status), np.asarray(out.ids)
    digest = hashlib.sha256(status.tobytes() + ids.tobytes()).hexdigest()[:16]
    return {
        "compile_s": {
            "simulate": compiled.get("jit(_simulate_batch)", 0.0),
            "identify": compiled.get("jit(_identify_batch)", 0.0),
            "all programs": sum(compiled.values()),
        },
        "us_per_scene": {"simulate": 1e6 * t_sim / n_scenes, "identify": 1e6 * t_id / n_scenes},
        "identified_fraction": float(np.mean(status == 0)),
        "outcomes_sha256": digest,
        "status": status.tolist(),
    }


def _measure(flags: str, n_scenes: int, repeat: int) -> dict:
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_ENABLE_COMPILATION_CACHE": "false"}
    cmd = [sys.executable, __file__, "--child", "--scenes", str(n_scenes), "--repeat", str(repeat)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="2000 scenes, best of 2")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.quick:
        args.scenes, args.repeat = 2000, 2
    if args.child:
        print(json.dumps(_child(args.scenes, args.repeat)))
        return
    runs = {
        "XLA defaults": _measure("", args.scenes, args.repeat),
        "CPU_COMPILER_FLAGS": _measure(" ".join(CPU_COMPILER_FLAGS), args.scenes, args.repeat),
    }
    base, ours = runs["XLA defaults"], runs["CPU_COMPILER_FLAGS"]
    print(f"{args.scenes} scenes, Table 5.9 setup; flags: {' '.join(CPU_COMPILER_FLAGS)}")
    print(f"{'':28s} {'XLA defaults':>14s} {'flags':>10s} {'ratio':>7s}")
    for group, unit in (("compile_s", "s"), ("us_per_scene", "µs/scene")):
        for name, b in base[group].items():
            o = ours[group][name]
            print(f"{group[:7]} {name:20s} {b:12.2f} {unit:>2s} {o:9.2f} {o / b:7.2f}")
    differ = sum(a != b for a, b in zip(base.pop("status"), ours.pop("status"), strict=True))
    print(f"scenes whose status differs: {differ} of {args.scenes}")
    print(f"outcome digests: {base['outcomes_sha256']} vs {ours['outcomes_sha256']}")
    _report.write(
        "bench_compile",
        {"scenes": args.scenes, "flags": list(CPU_COMPILER_FLAGS), "runs": runs, "differ": differ},
    )


if __name__ == "__main__":
    main()
