"""Real-frame solving: ours against cedar-solve on the eight shipped frames, in one run.

    python benchmarks/bench_solve.py [--quick] [--cedar-python PATH]

Ours: ``solve_image`` per frame (image already in memory), end to end and per stage, with
``--fov 11.4`` and with ``--fov-range 8 25``; the database load/build and the first-call
compile are reported apart. cedar-solve pins numpy < 2 and Pillow < 9, which this project
cannot share an environment with (it needs numpy ≥ 2), so it runs in its own interpreter
(``--cedar-python``, or ``$CEDAR_PYTHON``; make one with
``python3 -m venv .cedar && .cedar/bin/pip install cedar-solve``), timed inside that process
on the same frames with ``solve_from_image(image, fov_estimate=11.4)`` and without a hint.
Writes ``results/benchmarks/bench_solve.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FRAMES = ROOT / "tests" / "data" / "real_images"
EPOCH = 2019.57

CEDAR_SCRIPT = r"""
import json, sys, time, statistics
import numpy as np
from PIL import Image
import tetra3
t3 = tetra3.Tetra3()
out = {}
reps = int(sys.argv[1])
for path in sys.argv[2:]:
    img = Image.open(path)
    img.load()
    row = {}
    for label, kw in (("fov", {"fov_estimate": 11.4}), ("nohint", {})):
        t3.solve_from_image(img, **kw)  # warm
        times, solve = [], []
        for _ in range(reps):
            t0 = time.perf_counter()
            r = t3.solve_from_image(img, **kw)
            times.append(time.perf_counter() - t0)
            solve.append(r.get("T_solve", float("nan")) / 1e3)
        row[label] = {"median_s": statistics.median(times),
                      "solve_step_s": statistics.median(solve),
                      "ra": r.get("RA"), "dec": r.get("Dec")}
    out[path] = row
print(json.dumps(out))
"""


def _load():
    sys.path.insert(0, str(ROOT))
    from startrack_jax.solve import read_image, solve_image, solver_databases

    return read_image, solve_image, solver_databases


def ours(reps: int, cache: str) -> dict:
    read_image, solve_image, solver_databases = _load()
    names = sorted(p.name for p in FRAMES.glob("*.png"))
    frames = {n: read_image(FRAMES / n) for n in names}
    out = {}
    for label, kw in (("fov", {"fov_deg": 11.4}), ("range", {"fov_range_deg": (8.0, 25.0)})):
        t0 = time.perf_counter()
        dbs = solver_databases((768, 1024), epoch=EPOCH, cache_dir=cache, **kw)
        t_db = time.perf_counter() - t0
        t0 = time.perf_counter()
        for n in names:  # first calls: compilation of every shape used
            solve_image(frames[n].pixels, dbs, saturation=frames[n].saturation)
        t_first = time.perf_counter() - t0
        per_frame, stages, solved = {}, {}, 0
        for n in names:
            times = []
            for _ in range(reps):
                t0 = time.perf_counter()
                sol = solve_image(frames[n].pixels, dbs, saturation=frames[n].saturation)
                times.append(time.perf_counter() - t0)
                for k, v in sol.timings.items():
                    stages.setdefault(k, []).append(v)
            solved += sol.solved
            per_frame[n] = statistics.median(times)
        out[label] = {
            "database_s": t_db,
            "first_calls_s": t_first,
            "solved": solved,
            "median_s": statistics.median(per_frame.values()),
            "per_frame_s": per_frame,
            "stage_median_s": {k: statistics.median(v) for k, v in stages.items()},
        }
    return out


def cedar(python: str | None, reps: int) -> dict | None:
    if python is None:
        return None
    paths = sorted(str(p) for p in FRAMES.glob("*.png"))
    res = subprocess.run(
        [python, "-c", CEDAR_SCRIPT, str(reps), *paths], capture_output=True, text=True, check=True
    )
    rows = json.loads(res.stdout.strip().splitlines()[-1])
    return {
        label: {
            "median_s": statistics.median(r[label]["median_s"] for r in rows.values()),
            "solve_step_median_s": statistics.median(
                r[label]["solve_step_s"] for r in rows.values()
            ),
            "solved": sum(r[label]["ra"] is not None for r in rows.values()),
        }
        for label in ("fov", "nohint")
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="1 repetition per frame (default 5)")
    ap.add_argument("--cedar-python", default=os.environ.get("CEDAR_PYTHON"))
    ap.add_argument("--cache", default=str(ROOT / "results" / "benchmarks" / "solver-cache"))
    args = ap.parse_args()
    reps = 1 if args.quick else 5
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    mine = ours(reps, args.cache)
    theirs = cedar(args.cedar_python, reps)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {load:.2f}; {reps} repetitions per frame, 8 frames"
    )
    print(f"{'':28s}{'ours [ms]':>12s}{'cedar-solve [ms]':>18s}{'ratio':>8s}")
    for label, c_label, what in (
        ("fov", "fov", "hint 11.4 deg"),
        ("range", "nohint", "ours 8-25 deg / cedar no hint"),
    ):
        o = 1e3 * mine[label]["median_s"]
        c = None if theirs is None else 1e3 * theirs[c_label]["median_s"]
        ratio = "" if c is None else f"{o / c:8.2f}"
        cs = "not run" if c is None else f"{c:.1f}"
        print(f"{what:28s}{o:12.1f}{cs:>18s}{ratio}")
    for label in ("fov", "range"):
        m = mine[label]
        st = ", ".join(f"{k} {1e3 * v:.1f}" for k, v in m["stage_median_s"].items())
        print(
            f"ours {label}: solved {m['solved']}/8; stages [ms]: {st}; database "
            f"{m['database_s']:.1f} s; first calls (compile) {m['first_calls_s']:.1f} s"
        )
    if theirs is not None:
        print(
            f"cedar-solve solve step alone (after its extraction), hint: "
            f"{1e3 * theirs['fov']['solve_step_median_s']:.1f} ms; solved "
            f"{theirs['fov']['solved']}/8 (hint), {theirs['nohint']['solved']}/8 (no hint)"
        )
    out = ROOT / "results" / "benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_solve.json").write_text(
        json.dumps({"ours": mine, "cedar_solve": theirs, "load": load, "reps": reps}, indent=1)
    )


if __name__ == "__main__":
    main()
