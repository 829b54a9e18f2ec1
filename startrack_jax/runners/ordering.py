"""§5.4.4 and §5.4.7: where the run time goes, and why sorting the observed stars by magnitude
makes identification slower.

The same scenes (one seed, so the same stars) are identified in raster order (Table 5.5's
configuration) and brightest first (Table 5.6's, the only difference), chunk by chunk, the two
orders alternating which goes first so that a drift of the machine's speed falls on both.
Simulation and identification are timed apart (§5.4.4 measured the simulator's overhead with
a dummy identifier: 38.67 s per 10⁶ scenes).

The thesis' explanation (§5.4.7): a pixel-row order puts the first kernel's stars close
together, brightest first spreads them over the field, and a longer observed pair matches more
catalogue pairs — for stars spread uniformly over the sphere a fraction sin θ · δθ of all pairs
lie within δθ of a separation θ (Mortari et al. 2004, Eq. 7: the separation's density is
sin θ / 2). So the runner measures the first kernel's three separations θ and their catalogue
pairs (exact k-vector counts) under both orders, and the ratio that the uniform sky predicts
from the separations alone, E[sin θ] magnitude / E[sin θ] position.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.config import load_config, parse_params
from startrack_jax.results import RunResult
from startrack_jax.starid import identify
from startrack_jax.starid.config import ARCSEC
from startrack_jax.starid.kernels import kernel_sequence

from .montecarlo import PyramidMonteCarlo

ORDERS = ("position", "magnitude")


@dataclass(frozen=True)
class OrderingRunTime:
    """Attributes:
    table: the config (in ``experiments_dir``) whose switches both orders use; its ``order``
        is replaced (Table 5.5: position; Table 5.6 is the same with "magnitude").
    n_scenes: scenes per order. chunk: scenes per simulate/identify call (timed).
    """

    table: str = "table_5_5_max_15_kernels"
    experiments_dir: str = "experiments"
    n_scenes: int = 100_000
    chunk: int = 2000


def _first_kernel_sides(scenes: ob.Scenes, kind: str) -> np.ndarray:
    """Separations [rad] of the first kernel's three pairs of every scene with ≥ 3 stars,
    ``(m, 3)``."""
    v, mask = np.asarray(scenes.vectors), np.asarray(scenes.mask)
    n = mask.sum(axis=1)
    out = []
    for count in np.unique(n[n >= 3]):
        i, j, k = kernel_sequence(kind, int(count))[0]
        rows = v[n == count]
        dots = [np.einsum("sd,sd->s", rows[:, a], rows[:, b]) for a, b in ((i, j), (i, k), (j, k))]
        out.append(np.arccos(np.clip(np.stack(dots, axis=1), -1.0, 1.0)))
    return np.concatenate(out) if out else np.empty((0, 3))


def _catalogue_pairs(cosines: np.ndarray, theta: np.ndarray, delta: float) -> np.ndarray:
    """Catalogue pairs whose separation lies in [θ − δθ, θ + δθ] (sorted pair ``cosines``)."""
    lo = np.cos(np.minimum(theta + delta, np.pi))
    hi = np.cos(np.maximum(theta - delta, 0.0))
    return np.searchsorted(cosines, hi, "right") - np.searchsorted(cosines, lo, "left")


def run_ordering_run_time(p: OrderingRunTime, seed: int) -> RunResult:
    cfg = load_config(Path(p.experiments_dir) / f"{p.table}.toml")
    mc = parse_params(PyramidMonteCarlo, cfg.params, p.table)
    setups = {o: dataclasses.replace(mc, order=o, n_scenes=p.n_scenes).setup() for o in ORDERS}
    key = jax.random.PRNGKey(seed)
    sim: dict[str, list[float]] = {o: [] for o in ORDERS}
    ident: dict[str, list[float]] = {o: [] for o in ORDERS}
    kernels: dict[str, list[int]] = {o: [] for o in ORDERS}
    sides: dict[str, list[np.ndarray]] = {o: [] for o in ORDERS}
    for c, start in enumerate(range(0, p.n_scenes, p.chunk)):
        n = min(p.chunk, p.n_scenes - start)
        for order in ORDERS if c % 2 == 0 else ORDERS[::-1]:
            s = setups[order]
            if c == 0:  # compile outside the timing
                warm, _ = ob.simulate(s.index, s.observation, key, n, start=start)
                identify(s.identifier_database, warm, s.pyramid).status.block_until_ready()
            t0 = time.perf_counter()
            scenes, _ = ob.simulate(s.index, s.observation, key, n, start=start)
            jax.block_until_ready(scenes.vectors)
            t1 = time.perf_counter()
            res = identify(s.identifier_database, scenes, s.pyramid)
            res.status.block_until_ready()
            t2 = time.perf_counter()
            sim[order].append(t1 - t0)
            ident[order].append(t2 - t1)
            kernels[order].append(int(np.sum(np.asarray(res.n_kernels))))
            sides[order].append(_first_kernel_sides(scenes, s.pyramid.kernel_kind))
    database = setups["position"].database
    cosines = database.kvector.values
    delta = mc.tolerance_arcsec * ARCSEC
    q: dict[str, float] = {}
    rows = []
    pairs, sines = {}, {}
    fig, ax = plt.subplots(figsize=(7, 4))
    bins = np.linspace(0.0, float(database.max_sep_deg), 60)
    for order in ORDERS:
        theta = np.concatenate(sides[order])
        ax.hist(np.degrees(theta.ravel()), bins, histtype="step", label=f"{order} order")
        pairs[order] = float(np.mean(_catalogue_pairs(cosines, theta, delta)))
        sines[order] = float(np.mean(np.sin(theta)))
        values = {
            "simulation time per scene [us]": sum(sim[order]) / p.n_scenes * 1e6,
            "identification time per scene [us]": sum(ident[order]) / p.n_scenes * 1e6,
            "kernels tried per scene": sum(kernels[order]) / p.n_scenes,
            "first-kernel pair separation, mean [deg]": float(np.degrees(np.mean(theta))),
            "catalogue pairs per first-kernel side, mean": pairs[order],
        }
        rows.append(dict(order=order) | values)
        q |= {f"{name}, {order} order": value for name, value in values.items()}
    t = {o: np.array(ident[o]) for o in ORDERS}  # per chunk [s]
    per_kernel = {o: t[o] / np.array(kernels[o], np.float64) for o in ORDERS}
    for name, per_chunk, total in (
        ("identification time", t, {o: t[o].sum() for o in ORDERS}),
        (
            "identification time per kernel tried",
            per_kernel,
            {o: t[o].sum() / sum(kernels[o]) for o in ORDERS},
        ),
    ):
        ratio = per_chunk["magnitude"] / per_chunk["position"]
        q[f"{name}, magnitude / position order"] = float(total["magnitude"] / total["position"])
        # 1σ from the chunks' scatter (the machine's, not counting statistics); NaN: one chunk
        q[f"{name}, magnitude / position order, 1-sigma"] = (
            float(np.std(ratio, ddof=1) / np.sqrt(len(ratio))) if len(ratio) > 1 else np.nan
        )
    q["catalogue pairs per first-kernel side, magnitude / position order"] = (
        pairs["magnitude"] / pairs["position"]
    )
    q["the same ratio predicted by a uniform sky, E[sin theta] magnitude / position"] = (
        sines["magnitude"] / sines["position"]
    )
    ax.set(
        xlabel="first-kernel pair separation [deg]",
        ylabel="pairs",
        title=f"{p.n_scenes} scenes per order; catalogue pairs per side "
        f"×{pairs['magnitude'] / pairs['position']:.3f} (uniform sky "
        f"×{sines['magnitude'] / sines['position']:.3f})",
    )
    ax.legend()
    fig.tight_layout()
    return RunResult(q, {"orders": rows}, {"first_kernel_separations": fig})


__all__ = ["OrderingRunTime", "run_ordering_run_time"]
