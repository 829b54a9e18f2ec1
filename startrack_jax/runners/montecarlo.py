"""Runner for the Pyramid Monte Carlo simulations (thesis §5.4, Tables 5.3–5.9)."""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib.pyplot as plt

from startrack_jax.montecarlo import MonteCarloSetup, run_monte_carlo
from startrack_jax.montecarlo_dask import client_for
from startrack_jax.plots import plot_error_histogram
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, identify, identify_reference

from ..results import RunResult

IDENTIFIERS = {"jax": identify, "reference": identify_reference}


@dataclass(frozen=True)
class PyramidMonteCarlo:
    """One row of Tables 5.3–5.9: the §5.4.2 configuration with the switches of §5.4.4–5.4.10.

    TOML has no None, so 0 (or an empty list) switches a limit or filter off — the thesis
    "disabled" them with 10,000 mag tolerances and 10⁹ kernels (§5.4.5), the same in effect.

    Attributes:
        n_scenes: Monte Carlo runs (thesis: 10⁶ per row).
        chunk: scenes per checkpoint chunk.
        order: "position" (Tables 5.3–5.5) or "magnitude" (5.6–5.9).
        kernel_kind: "EPS" (mfPyramid v01+) or "PS".
        max_kernels: kernel limit (§5.3.5; 15 from Table 5.5 on); 0: unlimited.
        mirror_check_all_triads: v03 mirror test (§5.3.4; from Table 5.4 on).
        magnitude_tolerance: V filter [mag] (§5.3.6; 0.9 from Table 5.7 on); 0: off.
        colour_tolerances: B−V, V−I filters [mag] (§5.3.7; [0.9] Table 5.8, [0.9, 0.9]
            Table 5.9); a 0 entry is off.
        false_star_rate: mean false stars per scene (the thesis ran none).
        tolerance_arcsec: δθ [″] (§5.4.2: 170).
        max_false_match: accept an identification only if its false-match probability is
            below this (``PyramidConfig.max_false_match``; issue 11); 0: no acceptance test.
        mirror_test: refuse mirror-image skies (``PyramidConfig.mirror_test``).
        position_check: candidates near the triad's prediction (``PyramidConfig.position_check``).
        withhold_confusable: no identity a close neighbour may be mistaken for
            (``PyramidConfig.withhold_confusable``; the neighbours: the observation catalogue).
        checkpoint_dir: folder for the chunk files (resume / extend); "": none.
        identifier: "jax" (``starid.identify``, batched) or "reference" (the numpy oracle;
            same outcomes, ~20× slower).
        curves: observation curves, "analytic" (§5.4.2 anchors) or "image" (measured on
            rendered STAR-1000 frames, ``sensor.curves``).
        centroid_noise_scale: factor on the curves' centroid σ only (``thesis_setup``); the
            Tables 5.3–5.9 configs set the value calibrated on Table 5.3's mean attitude error.
        scheduler: a Dask scheduler's address: chunks run as its tasks (``montecarlo_dask``);
            "": in this process. Set by ``startrack run --scheduler``, not in configs.
        workers: a local Dask cluster of this many worker processes (``--workers``); 0: none.
    """

    n_scenes: int = 1_000_000
    chunk: int = 2000
    order: str = "position"
    kernel_kind: str = "EPS"
    max_kernels: int = 0
    mirror_check_all_triads: bool = False
    magnitude_tolerance: float = 0.0
    colour_tolerances: tuple[float, ...] = ()
    false_star_rate: float = 0.0
    tolerance_arcsec: float = 170.0
    max_false_match: float = 0.0
    mirror_test: bool = False
    position_check: bool = False
    withhold_confusable: bool = False
    checkpoint_dir: str = ""
    identifier: str = "jax"
    curves: str = "analytic"
    centroid_noise_scale: float = 1.0
    scheduler: str = ""
    workers: int = 0

    def __post_init__(self) -> None:
        if self.identifier not in IDENTIFIERS:
            raise ValueError(
                f"identifier must be one of {sorted(IDENTIFIERS)}, not {self.identifier!r}"
            )
        if self.curves not in ("analytic", "image"):
            raise ValueError(f"curves must be 'analytic' or 'image', not {self.curves!r}")
        if not 0 <= self.max_false_match <= 1:
            raise ValueError(f"max_false_match must be in [0, 1], not {self.max_false_match}")
        if not self.centroid_noise_scale > 0:
            raise ValueError(f"centroid_noise_scale must be > 0, not {self.centroid_noise_scale}")
        self.pyramid()  # PyramidConfig's own checks, before anything runs or is written

    def setup(self) -> MonteCarloSetup:
        """``presets.thesis_setup`` with these parameters."""
        return thesis_setup(
            self.order,
            self.pyramid(),
            self.false_star_rate,
            tolerance_arcsec=self.tolerance_arcsec,
            curves=self.curves,
            centroid_noise_scale=self.centroid_noise_scale,
            identifier=IDENTIFIERS[self.identifier],
        )

    def pyramid(self) -> PyramidConfig:
        cols = tuple(t if t > 0 else None for t in self.colour_tolerances)
        return PyramidConfig(
            tolerance_arcsec=self.tolerance_arcsec,
            kernel_kind=self.kernel_kind,
            max_kernels=self.max_kernels if self.max_kernels > 0 else None,
            mirror_check_all_triads=self.mirror_check_all_triads,
            magnitude_tolerance=self.magnitude_tolerance if self.magnitude_tolerance > 0 else None,
            colour_tolerances=cols if any(t is not None for t in cols) else None,
            max_false_match=self.max_false_match if self.max_false_match > 0 else None,
            mirror_test=self.mirror_test,
            position_check=self.position_check,
            withhold_confusable=self.withhold_confusable,
        )


def run_pyramid_monte_carlo(p: PyramidMonteCarlo, seed: int) -> RunResult:
    setup = p.setup()
    with client_for(p.scheduler or None, p.workers or None) as client:
        res = run_monte_carlo(
            setup,
            p.n_scenes,
            seed,
            chunk=p.chunk,
            out_dir=p.checkpoint_dir or None,
            progress=True,
            client=client,
        )
    q = {k: float(v) for k, v in res.rates().items()}
    q["scenes"] = float(res.n_scenes)
    q["scenes scored"] = float(res.counts["scored"])
    q["run time per 1e4 scenes [s]"] = res.seconds / max(res.n_scenes, 1) * 1e4
    counts = [dict(count=k, value=v) for k, v in res.counts.items()]
    edges = res.edges_arcsec
    hist = [
        dict(lower_arcsec=float(a), upper_arcsec=float(b), scenes=int(n))
        for a, b, n in zip(edges[:-1], edges[1:], res.histogram, strict=True)
    ]
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_error_histogram(res.histogram, edges, ax)
    cfg = p.pyramid()
    ax.set(
        title=f"{res.n_scenes} scenes, {p.order} order, {cfg.kernel_kind}, "
        f"max kernels {cfg.max_kernels or '∞'}, mirror all triads "
        f"{cfg.mirror_check_all_triads}, tol V {cfg.magnitude_tolerance}, "
        f"colours {cfg.colour_tolerances}, false stars {p.false_star_rate:g}"
        + (f", accepted at P < {p.max_false_match:g}" if p.max_false_match > 0 else ""),
    )
    ax.title.set_fontsize(7)
    fig.tight_layout()
    return RunResult(
        q, {"counts": counts, "attitude_error_histogram": hist}, {"attitude_error_histogram": fig}
    )
