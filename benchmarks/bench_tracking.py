"""Benchmark: tracking (``starid.track``) beside lost in space (``starid.identify``) on the same
frames and the same batch, and one-scene calls of each (per-call latency).

    python benchmarks/bench_tracking.py [--scenes 20000] [--calls 300] [--cores all]

Pinned to one core first unless ``--cores all`` (``startrack_jax.cores``).

Frames: the Table 5.9 observation model (all detected stars, magnitude order); the tracker's
prior is the true attitude turned by 0.1° about a random axis, its bound 0.2° (one frame of a
1°/s slew at 10 Hz, with margin), centroid noise taken as 100″ (``runners/tracking.py``).
Lost in space: v03 + mirror test, prepared database. Compilation is excluded from every
number (each shape is called once first). Writes results/benchmarks/bench_tracking.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import _report
import jax
import numpy as np
from scipy.spatial.transform import Rotation

from startrack_jax import observe as ob
from startrack_jax.cores import pin_to_one_core
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, Status, identify, prepare_database
from startrack_jax.starid.tracking import TrackingConfig, prepare_tracking, track


def _median_call(f, calls: int) -> float:
    jax.block_until_ready(f())
    times = []
    for _ in range(calls):
        t = time.perf_counter()
        jax.block_until_ready(f())
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20000)
    ap.add_argument("--calls", type=int, default=300, help="one-scene calls timed")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="results/benchmarks/bench_tracking.json")
    ap.add_argument("--cores", choices=("one", "all"), default="one", help="pin to one core?")
    args = ap.parse_args()
    if args.cores == "one":
        pin_to_one_core()
    print("machine:", _report.machine())
    pyramid = dataclasses.replace(PyramidConfig.v03(), mirror_test=True)
    setup = thesis_setup("magnitude", pyramid)
    db = prepare_database(setup.database, pyramid.tolerance_arcsec)
    tdb = prepare_tracking(setup.database, 1.0)
    cfg = TrackingConfig(centroid_sigma_arcsec=100.0)
    scenes, truth = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(0), args.scenes)
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(args.scenes, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turn = Rotation.from_rotvec(axes * math.radians(0.1)).as_matrix()
    prior = np.einsum("bij,bjk->bik", np.asarray(truth.attitudes), turn)
    out = {"scenes": args.scenes}
    t_track = _report.best_of(lambda: track(tdb, scenes, prior, 0.2, cfg).status, args.repeat)
    t_lis = _report.best_of(lambda: identify(db, scenes, pyramid).status, args.repeat)
    res_t = track(tdb, scenes, prior, 0.2, cfg)
    res_l = identify(db, scenes, pyramid)
    out["batched_us_per_frame"] = {
        "track": t_track / args.scenes * 1e6,
        "identify": t_lis / args.scenes * 1e6,
    }
    out["batched_speed_up"] = t_lis / t_track
    out["identified_fraction"] = {
        "track": float(np.mean(np.asarray(res_t.status) == Status.IDENTIFIED)),
        "identify": float(np.mean(np.asarray(res_l.status) == Status.IDENTIFIED)),
    }
    one = ob.Scenes(scenes.vectors[:1], scenes.magnitudes[:1], scenes.colours[:1], scenes.mask[:1])
    empty = ob.Scenes(one.vectors, one.magnitudes, one.colours, one.mask & False)
    p1 = prior[:1]
    out["one_scene_call_ms"] = {
        "track": _median_call(lambda: track(tdb, one, p1, 0.2, cfg).status, args.calls) * 1e3,
        "track, empty scene": _median_call(
            lambda: track(tdb, empty, p1, 0.2, cfg).status, args.calls
        )
        * 1e3,
        "identify": _median_call(lambda: identify(db, one, pyramid).status, args.calls) * 1e3,
        "identify, empty scene": _median_call(
            lambda: identify(db, empty, pyramid).status, args.calls
        )
        * 1e3,
    }
    b = out["batched_us_per_frame"]
    print(
        f"batched, {args.scenes} frames: track {b['track']:.2f} µs/frame, identify "
        f"{b['identify']:.2f} µs/frame → track {out['batched_speed_up']:.1f}× faster; "
        f"identified {out['identified_fraction']}"
    )
    for k, v in out["one_scene_call_ms"].items():
        print(f"one-scene call, {k}: {v:.3f} ms (median of {args.calls})")
    _report.write("bench_tracking", out, args.out)


if __name__ == "__main__":
    main()
