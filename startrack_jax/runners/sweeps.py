"""The thesis' configuration sweeps (§5.4.2, §5.4.8), rerun on our observation model, and the
tolerance rule δθ = k · σ_pair (issue 11).

* **m_offset** (§5.4.2): the smallest m_offset whose success rate (availability) is ≥ 99 %;
  the thesis found −0.42.
* **δθ** (§5.4.2): the pair tolerance with the best success rate; the thesis found 170″.
* **magnitude tolerance** (§5.4.8, Table 5.7's stage: no colour filter): the success rate
  rises slightly as the tolerance shrinks, down to a turning point (thesis: about ±1.5), then
  falls, with fewer misidentifications.

For each value the result gives z = (best success rate − this one's) / σ (unpaired binomial σ
of the difference; the scenes are paired, so the true σ is smaller and z understates): a
thesis choice agrees with our sweep when no value beats it by more than 3σ.

Each value is one Monte Carlo (``montecarlo.run_monte_carlo``, seed fixed, so every value
sees the same attitudes: a paired comparison). The identifier is the thesis' at that stage
(``pyramid``: "v01", Table 5.3, or "v03"). For δθ the runner also reports k = δθ / σ_pair at
the best value, σ_pair = √2 σ the separation noise of two independent centroids of per-axis
noise σ (``sigma_arcsec``: the observation model's at the magnitudes that dominate a scene).
The continuous parameters are traced, so a δθ sweep prepares the identifier's database once, at
the largest δθ (``prepare_database``: the same outcomes as one per value), and compiles once;
an m_offset sweep builds each value's sky index (its ``p_min`` cut, which changes the detection
draws' ranks) and so compiles per value. The result states the first value's time (compile +
run) and the others' (run only, for δθ).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np

from startrack_jax.montecarlo import run_monte_carlo
from startrack_jax.presets import thesis_setup
from startrack_jax.results import RunResult
from startrack_jax.starid import PyramidConfig

SUCCESS = "success rate (attitude error < 1 deg)"
MISID = "rate of attitude error > 1 deg"
PARAMETERS = ("m_offset", "tolerance_arcsec", "magnitude_tolerance")


@dataclass(frozen=True)
class ConfigurationSweep:
    """Attributes:
    parameter: "m_offset", "tolerance_arcsec" (δθ [″]) or "magnitude_tolerance" [mag].
    values: the values swept. n_scenes: scenes per value. chunk: scenes per chunk.
    order: observed list order ("position" or "magnitude"). pyramid: "v01" or "v03".
    availability: the success rate m_offset must reach (§5.4.2: 0.99).
    sigma_arcsec: per-axis centroid noise for k = δθ / (√2 σ) [″].
    """

    parameter: str = "tolerance_arcsec"
    values: tuple[float, ...] = (110.0, 130.0, 150.0, 170.0, 190.0, 220.0, 260.0)
    n_scenes: int = 200_000
    chunk: int = 10_000
    order: str = "position"
    pyramid: str = "v01"
    availability: float = 0.99
    sigma_arcsec: float = 70.0

    def __post_init__(self) -> None:
        if self.parameter not in PARAMETERS:
            raise ValueError(f"parameter must be one of {PARAMETERS}, got {self.parameter!r}")
        if self.pyramid not in ("v01", "v03"):
            raise ValueError(f"pyramid must be 'v01' or 'v03', got {self.pyramid!r}")
        if len(self.values) < 2:
            raise ValueError("values: at least two")


def _setup(p: ConfigurationSweep, value: float):
    base = PyramidConfig.v01() if p.pyramid == "v01" else PyramidConfig.v03()
    if p.parameter == "m_offset":
        return thesis_setup(p.order, base, m_offset=value)
    if p.parameter == "tolerance_arcsec":
        return thesis_setup(p.order, base, tolerance_arcsec=value)
    # §5.4.8 is Table 5.7's stage: the magnitude filter alone, no colour filters yet
    return thesis_setup(
        p.order, dataclasses.replace(base, magnitude_tolerance=value, colour_tolerances=None)
    )


def _setups(p: ConfigurationSweep):
    """One setup per value; a δθ sweep shares one built at its largest value."""
    if p.parameter != "tolerance_arcsec":
        yield from (_setup(p, value) for value in p.values)
        return
    shared = dataclasses.replace(_setup(p, max(p.values)), database_tolerance_arcsec=max(p.values))
    for value in p.values:
        pyramid = dataclasses.replace(shared.pyramid, tolerance_arcsec=float(value))
        yield dataclasses.replace(shared, pyramid=pyramid)


def run_configuration_sweep(p: ConfigurationSweep, seed: int) -> RunResult:
    rows = []
    t0 = time.perf_counter()
    for value, setup in zip(p.values, _setups(p), strict=True):
        res = run_monte_carlo(setup, p.n_scenes, seed, chunk=p.chunk, progress=False)
        r = res.rates()
        n = res.counts["scored"]
        rows.append(
            dict(
                value=float(value),
                scenes=int(n),
                success=r[SUCCESS],
                success_1sigma=math.sqrt(r[SUCCESS] * (1 - r[SUCCESS]) / max(n, 1)),
                misid_gt_1deg=r[MISID],
                misid_events=int(res.counts["error_gt_1deg"]),
                seconds=time.perf_counter() - t0,
            )
        )
        t0 = time.perf_counter()
    values = np.array([x["value"] for x in rows])
    success = np.array([x["success"] for x in rows])
    q: dict[str, float] = {}
    i_best = int(np.argmax(success))
    best = rows[i_best]
    for x in rows:
        q[f"success rate at {p.parameter} = {x['value']:g}"] = x["success"]
        q[f"misidentification rate (> 1 deg) at {p.parameter} = {x['value']:g}"] = x[
            "misid_gt_1deg"
        ]
        # how far the best value's success rate is above this one's, in counting σ (unpaired
        # binomial: the scenes are paired, so this σ overstates the difference's)
        sd = math.hypot(best["success_1sigma"], x["success_1sigma"])
        q[f"z of the best success rate over that at {p.parameter} = {x['value']:g}"] = (
            (best["success"] - x["success"]) / sd if sd > 0 else 0.0
        )
    if p.parameter == "m_offset":
        ok = values[success >= p.availability]
        q[f"smallest m_offset with success >= {p.availability:g}"] = (
            float(ok.min()) if ok.size else math.nan
        )
    elif p.parameter == "tolerance_arcsec":
        q["delta theta with the best success rate [arcsec]"] = best["value"]
        q["k = delta theta / sigma_pair at the best success rate"] = best["value"] / (
            math.sqrt(2) * p.sigma_arcsec
        )
    else:
        q["magnitude tolerance with the best success rate [mag]"] = best["value"]
    q["seconds for the first value (setup, compile, run)"] = rows[0]["seconds"]
    q["seconds per further value (mean)"] = float(np.mean([x["seconds"] for x in rows[1:]]))
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    err = np.array([x["success_1sigma"] for x in rows])
    ax[0].errorbar(values, success, yerr=err, fmt="o", ms=4, capsize=2)
    ax[0].set(xlabel=p.parameter, ylabel="success rate", title=f"{p.n_scenes} scenes per value")
    ev = np.array([x["misid_events"] for x in rows])
    n = np.array([x["scenes"] for x in rows])
    seen = ev > 0
    ax[1].plot(values[seen], ev[seen] / n[seen], "o", ms=4, label="rate > 1°")
    ax[1].plot(values[~seen], 3.0 / n[~seen], "v", ms=5, label="0 events: 95 % upper limit")
    ax[1].set(xlabel=p.parameter, ylabel="misidentification rate", yscale="log")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    return RunResult(q, {"sweep": rows}, {"sweep": fig})


__all__ = ["ConfigurationSweep", "run_configuration_sweep"]
