"""One short check for an accelerator (or the CPU): throughput of the four kernels and equal
outcomes against the CPU on a fixed seed.

    python benchmarks/device_check.py            # on whatever JAX's default device is (GPU)
    python benchmarks/device_check.py --quick    # a small version (CI runs it on the CPU)

Prints simulated scenes/s (``observe.simulate``), identifications/s (``starid.identify`` in
the default device's layout: vmapped scenes on an accelerator, ``lax.map`` on the
CPU), rendered frames/s (``sensor.render``, STAR-1000, 1024²) and Fisher stars/s
(``bound.catalog_bound`` on Hipparcos-2), each after a warm-up call (compile excluded), and
checks that the default device's identifications equal the CPU layout's on the CPU device,
scene by scene (on a CPU-only machine: the vmapped accelerator layout against the CPU one).
Writes ``device_check.json`` under ``--out`` (default ``results/benchmarks``); exits 1 if the
outcomes differ. Targets on one H100 (issue
15): ≥ 1e6 identifications in < 5 s, ≥ 1e7 simulated scenes/s. Full mode fits in ~5 minutes
on one GPU; the identification count is 1e6 there.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from startrack_jax import observe as ob  # noqa: E402
from startrack_jax.presets import thesis_setup  # noqa: E402
from startrack_jax.starid import PyramidConfig, identify, prepare_database  # noqa: E402
from startrack_jax.starid import pyramid as pyr  # noqa: E402


def _timed(f, *args, **kwargs):
    jax.block_until_ready(f(*args, **kwargs))  # warm-up: compile
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*args, **kwargs))
    return out, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--out", default=str(ROOT / "results" / "benchmarks"), help="folder for device_check.json"
    )
    args = ap.parse_args()
    n_sim, n_id, n_frames, n_check = (
        (2_000, 500, 2, 200) if args.quick else (1_000_000, 1_000_000, 50, 10_000)
    )
    device = jax.devices()[0]
    print(f"device: {device.platform} {device.device_kind}; quick={args.quick}")
    cfg = dataclasses.replace(PyramidConfig.v03(), colour_tolerances=None)
    setup = thesis_setup("magnitude", cfg)
    key = jax.random.PRNGKey(0)
    out = {"device": f"{device.platform} {device.device_kind}"}

    def sim(n):
        return ob.simulate(setup.index, setup.observation, key, n)[0].vectors

    _, dt = _timed(sim, n_sim)
    out["scenes_per_s"] = n_sim / dt
    scenes, _ = ob.simulate(setup.index, setup.observation, key, n_id)
    db = prepare_database(setup.database, cfg.tolerance_arcsec)
    res, dt = _timed(lambda: identify(db, scenes, cfg).status)
    out["identifications_per_s"] = n_id / dt
    out["seconds_for_identifications"] = dt

    # equal outcomes: the default device's layout against the CPU layout on the CPU
    part = jax.tree.map(lambda x: x[:n_check], scenes)
    here = pyr.as_numpy(identify(db, part, cfg))
    with jax.default_device(jax.devices("cpu")[0]):
        cpu = pyr.as_numpy(identify(db, part, cfg, vectorise=False))
        if device.platform == "cpu":  # on the CPU check the accelerator layout instead
            here = pyr.as_numpy(identify(db, part, cfg, vectorise=True))
    same = all(np.array_equal(here[k], cpu[k]) for k in ("ids", "status", "n_kernels"))
    out["outcomes_equal_cpu"] = bool(same)

    import bound
    from startrack_jax.catalog import load_hipparcos2
    from startrack_jax.sensor import StarField, render, star1000_camera

    hip = load_hipparcos2()
    camera = star1000_camera()
    field = StarField.from_table(hip, magnitude_limit=7.0)
    atts = np.asarray(jax.random.orthogonal(jax.random.PRNGKey(1), 3, (n_frames,)))
    atts = atts * np.sign(np.linalg.det(atts))[:, None, None]
    keys = jax.random.split(jax.random.PRNGKey(2), n_frames)

    def frames():
        return [render(camera, field, a, k)[0].adu for a, k in zip(atts, keys)]

    _, dt = _timed(frames)
    out["frames_per_s"] = n_frames / dt
    _, dt = _timed(lambda: np.asarray(bound.catalog_bound(hip, "V", ("B", "V"), 0.05, 0.2)))
    out["fisher_stars_per_s"] = len(hip) / dt

    for k, v in out.items():
        print(f"{k:28s} {v:.4g}" if isinstance(v, float) else f"{k:28s} {v}")
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "device_check.json").write_text(json.dumps(out, indent=1))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
