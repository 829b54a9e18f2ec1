"""§5.4.4, §5.4.5 and §5.4.7: where the identifier's run time goes when one switch of a
Tables 5.3–5.9 configuration changes, and why.

Two configs (``baseline`` and ``variant``, e.g. Table 5.5 and Table 5.6, which differ only in
the order of the observed stars) identify the same scenes (one seed: the same stars, in each
config's order), chunk by chunk, the two alternating which goes first so that a drift of the
machine's speed falls on both. Simulation and identification are timed apart, as the thesis
separated its simulator's overhead (a dummy identifier: 38.67 s per 10⁶ scenes for
gen_sia_input6, §5.4.4; 40.81 s for gen_sia_input8, §5.4.5).

The thesis' explanation of §5.4.7's slow-down: a pixel-row order puts the first kernel's stars
close together, brightest first spreads them over the field, and a longer observed pair
matches more catalogue pairs — for stars spread uniformly over the sphere a fraction
sin θ · δθ of all pairs lie within δθ of a separation θ (Mortari et al. 2004, Eq. 7: the
separation's density is sin θ / 2). So the runner measures, per config, the first kernel's
three separations θ, their catalogue pairs (exact k-vector counts) and the kernels tried, and
the ratio a uniform sky predicts from the separations alone, E[sin θ] variant / baseline.
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class RunTimeComparison:
    """Attributes:
    baseline, variant: the two configs (names in ``experiments_dir``, kind
        ``pyramid_monte_carlo``); their own ``n_scenes`` and checkpoints are not used.
    n_scenes: scenes per config. chunk: scenes per simulate/identify call (timed).
    """

    baseline: str = "table_5_5_max_15_kernels"
    variant: str = "table_5_6_sorted_by_magnitude"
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


def run_run_time_comparison(p: RunTimeComparison, seed: int) -> RunResult:
    names = (p.baseline, p.variant)
    setups, deltas = {}, {}
    for name in names:
        cfg = load_config(Path(p.experiments_dir) / f"{name}.toml")
        mc = parse_params(PyramidMonteCarlo, cfg.params, name)
        setups[name], deltas[name] = mc.setup(), mc.tolerance_arcsec * ARCSEC
    key = jax.random.PRNGKey(seed)
    sim: dict[str, list[float]] = {c: [] for c in names}
    ident: dict[str, list[float]] = {c: [] for c in names}
    kernels: dict[str, list[int]] = {c: [] for c in names}
    sides: dict[str, list[np.ndarray]] = {c: [] for c in names}
    for c, start in enumerate(range(0, p.n_scenes, p.chunk)):
        n = min(p.chunk, p.n_scenes - start)
        for name in names if c % 2 == 0 else names[::-1]:
            s = setups[name]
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
            sim[name].append(t1 - t0)
            ident[name].append(t2 - t1)
            kernels[name].append(int(np.sum(np.asarray(res.n_kernels))))
            sides[name].append(_first_kernel_sides(scenes, s.pyramid.kernel_kind))
    q: dict[str, float] = {}
    rows = []
    pairs, sines = {}, {}
    fig, ax = plt.subplots(figsize=(7, 4))
    bins = np.linspace(0.0, float(setups[p.baseline].database.max_sep_deg), 60)
    for name in names:
        theta = np.concatenate(sides[name])
        ax.hist(np.degrees(theta.ravel()), bins, histtype="step", label=name)
        cosines = setups[name].database.kvector.values
        pairs[name] = float(np.mean(_catalogue_pairs(cosines, theta, deltas[name])))
        sines[name] = float(np.mean(np.sin(theta)))
        values = {
            "simulation time per scene [us]": sum(sim[name]) / p.n_scenes * 1e6,
            "identification time per scene [us]": sum(ident[name]) / p.n_scenes * 1e6,
            "kernels tried per scene": sum(kernels[name]) / p.n_scenes,
            "first-kernel pair separation, mean [deg]": float(np.degrees(np.mean(theta))),
            "catalogue pairs per first-kernel side, mean": pairs[name],
        }
        rows.append(dict(config=name) | values)
        q |= {f"{quantity}, {name}": value for quantity, value in values.items()}
    t = {c: np.array(ident[c]) for c in names}  # per chunk [s]
    per_kernel = {c: t[c] / np.array(kernels[c], np.float64) for c in names}
    base, var = names
    for quantity, per_chunk, total in (
        ("identification time", t, {c: t[c].sum() for c in names}),
        (
            "identification time per kernel tried",
            per_kernel,
            {c: t[c].sum() / sum(kernels[c]) for c in names},
        ),
    ):
        ratio = per_chunk[var] / per_chunk[base]
        q[f"{quantity}, variant / baseline"] = float(total[var] / total[base])
        # 1σ from the chunks' scatter (the machine's, not counting statistics); NaN: one chunk
        q[f"{quantity}, variant / baseline, 1-sigma"] = (
            float(np.std(ratio, ddof=1) / np.sqrt(len(ratio))) if len(ratio) > 1 else np.nan
        )
    q["catalogue pairs per first-kernel side, variant / baseline"] = pairs[var] / pairs[base]
    q["the same ratio predicted by a uniform sky, E[sin theta] variant / baseline"] = (
        sines[var] / sines[base]
    )
    ax.set(
        xlabel="first-kernel pair separation [deg]",
        ylabel="pairs",
        title=f"{p.n_scenes} scenes per config; catalogue pairs per side "
        f"×{pairs[var] / pairs[base]:.3f} (uniform sky ×{sines[var] / sines[base]:.3f})",
    )
    ax.title.set_fontsize(8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return RunResult(q, {"configs": rows}, {"first_kernel_separations": fig})


__all__ = ["RunTimeComparison", "run_run_time_comparison"]
