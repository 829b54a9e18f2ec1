"""Runners for the star-identification experiments: Tables 5.1 and 5.2 (kernel generators),
Fig. 5.7 (k-vector size), Fig. 5.10 (feature reductions) and a per-star accuracy study."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.catalog import WorkingCatalog
from startrack_jax.config import load_config, parse_params
from startrack_jax.files import under
from startrack_jax.montecarlo import HIST_EDGES_ARCSEC, run_monte_carlo
from startrack_jax.plots import plot_error_histogram
from startrack_jax.presets import thesis_setup
from startrack_jax.scoring import score
from startrack_jax.starid import (
    PyramidConfig,
    build_database,
    identify,
    identify_reference,
    prepare_database,
)
from startrack_jax.starid.config import ARCSEC
from startrack_jax.starid.kernels import expected_time_to_discovery, worst_case_failure_count_sum

from ..results import RunResult


@dataclass(frozen=True)
class KernelMetrics:
    """Expected time to discovery (Table 5.1) and worst-case failure count sum (Table 5.2) of
    the PS and EPS kernel generators (Figs 5.8–5.9, Arnas, Fialho & Mortari 2017)."""

    n_min: int = 3
    n_max: int = 20
    kappa: int = 3
    kinds: tuple[str, ...] = ("PS", "EPS")


def run_kernel_metrics(p: KernelMetrics, seed: int) -> RunResult:
    q, rows = {}, []
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for kind in p.kinds:
        ns = list(range(max(p.n_min, p.kappa), p.n_max + 1))
        etd = [expected_time_to_discovery(kind, n, p.kappa) for n in ns]
        wcf = [worst_case_failure_count_sum(kind, n, p.kappa) for n in ns]
        for n, e, w in zip(ns, etd, wcf, strict=True):
            q[f"{kind} expected time to discovery, n = {n}"] = float(e)
            q[f"{kind} worst-case failure count sum, n = {n}"] = float(w)
            rows.append(
                dict(kind=kind, n=n, expected_time_to_discovery=e, worst_case_failure_count_sum=w)
            )
        a1.plot(ns, etd, "o-", label=kind)
        a2.plot(ns, wcf, "o-", label=kind)
    a1.set(xlabel="observed stars n", ylabel="expected time to discovery (kernels)")
    a2.set(xlabel="observed stars n", ylabel="worst-case failure count sum")
    a1.legend()
    return RunResult(q, {"kernel_metrics": rows}, {"tables_5_1_5_2": fig})


# ----------------------------------------------------------------------------- Fig. 5.7


@dataclass(frozen=True)
class KvectorSizeTiming:
    """Pyramid run time versus k-vector size (Fig. 5.7, §5.3.1.2): the §5.4.2 setup with
    m_offset −0.3 (the thesis' setting for this test), v03 switches, identical scenes for
    every size ratio m / n_pairs.

    Attributes:
        ratios: k-vector elements per pair (thesis 0.004 … 1024).
        n_scenes: scenes timed with the batched identifier (best of ``repeat``).
        reference_scenes: of them, timed with the numpy reference too (0: skip).
        repeat: timing repeats.
        m_offset: observation sensitivity shift.
    """

    ratios: tuple[float, ...] = (
        0.004,
        0.0156,
        0.0625,
        0.25,
        1.0,
        1.5,
        4.0,
        16.0,
        64.0,
        256.0,
        1024.0,
    )
    n_scenes: int = 20000
    reference_scenes: int = 1000
    repeat: int = 3
    m_offset: float = -0.3


def _best_time(f, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(f())
        best = min(best, time.perf_counter() - t)
    return best


def run_kvector_size_timing(p: KvectorSizeTiming, seed: int) -> RunResult:
    setup = thesis_setup("magnitude", PyramidConfig.v03(), m_offset=p.m_offset)
    base = setup.database
    ident = _identification_catalogue(setup)
    scenes, _ = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(seed), p.n_scenes)
    scenes = jax.tree.map(np.asarray, scenes)
    sub = jax.tree.map(lambda x: x[: p.reference_scenes], scenes)
    q, rows = {}, []
    first = None
    for r in p.ratios:
        db = build_database(ident, base.fov_deg, min_sep_deg=base.min_sep_deg, size_ratio=r)
        ddb = prepare_database(db, setup.pyramid.tolerance_arcsec)
        out = identify(ddb, scenes, setup.pyramid)  # compiles (the k-vector length is a shape)
        status = np.asarray(out.status)
        first = status if first is None else first
        if not np.array_equal(status, first):
            raise AssertionError(f"k-vector ratio {r} changed the outcomes")  # it must not
        t_jax = _best_time(lambda d=ddb: identify(d, scenes, setup.pyramid).status, p.repeat)
        us = t_jax / p.n_scenes * 1e6
        t_ref = math.nan
        if p.reference_scenes:
            t0 = time.perf_counter()
            identify_reference(db, sub, setup.pyramid)
            t_ref = (time.perf_counter() - t0) / p.reference_scenes * 1e6
        q[f"batched run time per identification, ratio {r:g} [us]"] = us
        q[f"reference run time per identification, ratio {r:g} [us]"] = t_ref
        rows.append(
            dict(ratio=r, kvector_elements=db.kvector.size, batched_us=us, reference_us=t_ref)
        )
    ratios = [row["ratio"] for row in rows]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ratios, [row["batched_us"] for row in rows], "o-", label="batched JAX (one stream)")
    if p.reference_scenes:
        ax.plot(ratios, [row["reference_us"] for row in rows], "s-", label="numpy reference")
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="k-vector size / number of pairs",
        ylabel="µs per identification",
        title=f"{base.n_pairs} pairs, {p.n_scenes} scenes",
    )
    ax.legend()
    return RunResult(q, {"kvector_size_timing": rows}, {"fig_5_7": fig})


def _identification_catalogue(setup):
    """The identification catalogue of a ``thesis_setup`` as a ``WorkingCatalog``."""
    db = setup.database
    return WorkingCatalog(
        catalog="identification catalogue of thesis_setup",
        epoch=math.nan,
        ids=db.ids,
        vectors=db.vectors,
        band="V",
        magnitudes=db.magnitudes,
        colour_bands=db.colour_bands,
        colours=db.colours,
    )


# ----------------------------------------------------------------------------- Fig. 5.10


@dataclass(frozen=True)
class FeatureReductions:
    """Fig. 5.10: the factor by which each added feature (one Table 5.3–5.9 row to the next)
    reduces the rate of incorrect attitudes (> 30°, the thesis' proxy for misidentification,
    and > 1°). The rows are the Monte Carlo configs named in ``tables`` (their parameters and
    checkpoints: a finished full run is reused, not recomputed).

    Attributes:
        tables: experiment config names, in the order features are added.
        experiments_dir: where the configs are.
        n_scenes: scenes per row (overrides the configs').
        reuse_checkpoints: use the configs' checkpoint folders (False: compute afresh).
        output_root: the run's ``--out`` folder, under which the configs' ``checkpoint_dir``
            lie (set by ``startrack run``; ``results.place_outputs``).
    """

    tables: tuple[str, ...] = (
        "table_5_3_v01_position",
        "table_5_4_mirror_all_triads",
        "table_5_5_max_15_kernels",
        "table_5_6_sorted_by_magnitude",
        "table_5_7_magnitude_filter",
        "table_5_8_bv_filter",
        "table_5_9_vi_filter",
    )
    experiments_dir: str = "experiments"
    n_scenes: int = 1_000_000
    reuse_checkpoints: bool = True
    output_root: str = "results"


def run_feature_reductions(p: FeatureReductions, seed: int) -> RunResult:
    from .montecarlo import PyramidMonteCarlo

    q, rows = {}, []
    prev = None
    for name in p.tables:
        cfg = load_config(Path(p.experiments_dir) / f"{name}.toml")
        mc = parse_params(PyramidMonteCarlo, cfg.params, name)
        setup = mc.setup()
        out = (
            under(p.output_root, mc.checkpoint_dir, f"{name}: checkpoint_dir")
            if p.reuse_checkpoints and mc.checkpoint_dir
            else None
        )
        res = run_monte_carlo(
            setup, p.n_scenes, cfg.seed, chunk=mc.chunk, out_dir=out, progress=False
        )
        c = res.counts
        row = dict(table=name, scored=c["scored"], gt1=c["error_gt_1deg"], gt30=c["error_gt_30deg"])
        if prev is not None:
            for key, label in (("gt30", "> 30 deg"), ("gt1", "> 1 deg")):
                # ratio of rates (same scored count up to overflow): inf when no event left
                a, b = prev[key] / max(prev["scored"], 1), row[key] / max(row["scored"], 1)
                factor = a / b if b > 0 else math.inf
                row[f"reduction {key}"] = factor
                q[f"reduction of rate {label}: {prev['table']} -> {name}"] = factor
                # Poisson σ of the ratio's log10 from our own event counts (inf: no event yet)
                k_a, k_b = prev[key], row[key]
                q[f"reduction of rate {label}: {prev['table']} -> {name}, 1-sigma [decades]"] = (
                    math.sqrt(1 / k_a + 1 / k_b) / math.log(10) if k_a and k_b else math.inf
                )
        rows.append(row)
        prev = row
    fig, ax = plt.subplots(figsize=(8, 4))
    rates = [max(r["gt30"], 0.5) / max(r["scored"], 1) for r in rows]
    ax.semilogy(range(1, len(rows) + 1), rates, "o-", label="rate of error > 30° (0 → ½ event)")
    ax.set(
        xticks=range(1, len(rows) + 1),
        xlabel="feature set (1 = Table 5.3 … 7 = 5.9)",
        ylabel="rate",
        title=f"{p.n_scenes} scenes per row",
    )
    ax.legend()
    return RunResult(q, {"feature_reductions": rows}, {"fig_5_10": fig})


# ----------------------------------------------------------------------------- accuracy


@dataclass(frozen=True)
class IdentificationAccuracy:
    """Per-star accuracy beyond the thesis' attitude proxy: scenes with a fixed centroid noise
    (σ per axis, no magnitude noise unless set), the N brightest detections, every detected
    star to ``magnitude_limit`` (observation catalogue V ≤ 7, identification V ≤ 5, §5.4.2
    geometry), identified with the v03 switches or the basic Pyramid's.

    A wrong star is a *close-double swap* when the catalogue star it got lies within
    ``double_radius_arcsec`` of its true star (two stars the measurement cannot tell apart);
    other wrong stars are *misidentifications*; a scene is a *gross misidentification* when its
    attitude error exceeds 1°.

    Attributes:
        n_scenes: scenes (the reference figure is for 10^5).
        sigma_arcsec: centroid σ per axis [″] (60 = 1′).
        n_brightest: stars kept per scene.
        magnitude_limit: detection limit [V] (hard, no probability curve).
        tolerance_arcsec: δθ [″].
        double_radius_arcsec: close-double radius [″].
        chunk: scenes per simulate/identify call.
        max_false_match, mirror_test, position_check: the trust layer (``PyramidConfig``'s;
            max_false_match 0 = off).
        switches: "v03" (``PyramidConfig.v03``: EPS, 15 kernels, magnitude and colour
            filters) or "basic" (the original Pyramid of §5.2 with the mirror test of every
            triad: PS kernels, no kernel limit, no filters; §5.3.6's "basic version").
    """

    n_scenes: int = 100_000
    sigma_arcsec: float = 60.0
    n_brightest: int = 10
    magnitude_limit: float = 6.0
    tolerance_arcsec: float = 170.0
    double_radius_arcsec: float = 340.0
    chunk: int = 10000
    max_false_match: float = 0.0
    mirror_test: bool = False
    position_check: bool = False
    switches: str = "v03"

    def __post_init__(self) -> None:
        if self.switches not in ("v03", "basic"):
            raise ValueError(f"switches must be 'v03' or 'basic', not {self.switches!r}")
        if not 0 <= self.max_false_match <= 1:
            raise ValueError(f"max_false_match must be in [0, 1], not {self.max_false_match}")


def run_identification_accuracy(p: IdentificationAccuracy, seed: int) -> RunResult:
    base = (
        PyramidConfig.v03()
        if p.switches == "v03"
        else PyramidConfig(kernel_kind="PS", max_kernels=None, mirror_check_all_triads=True)
    )
    cfg = dataclasses.replace(
        base,
        tolerance_arcsec=p.tolerance_arcsec,
        max_false_match=p.max_false_match or None,
        mirror_test=p.mirror_test,
        position_check=p.position_check,
    )
    setup = thesis_setup("magnitude", cfg, tolerance_arcsec=p.tolerance_arcsec)
    pitch_arcsec = setup.observation.pixel_pitch * 180 * 3600 / math.pi
    curves = ob.plain_curves(
        sigma_px=p.sigma_arcsec / pitch_arcsec, magnitude_limit=p.magnitude_limit
    )
    obs = dataclasses.replace(
        setup.observation, m_offset=0.0, n_brightest=p.n_brightest, curves=curves
    )
    db, id_map = setup.database, setup.id_map
    prepared = setup.identifier_database  # prepared once (montecarlo.MonteCarloSetup)
    key = jax.random.PRNGKey(seed)
    tot = dict.fromkeys(
        (
            "scenes",
            "identified",
            "stars_identified",
            "stars_wrong",
            "swaps",
            "misids",
            "scenes_wrong",
            "scenes_swap_only",
            "scenes_misid",
            "gross",
            "wrong_not_in_catalogue",
        ),
        0,
    )
    cos_double = math.cos(p.double_radius_arcsec * ARCSEC)
    hist = np.zeros(len(HIST_EDGES_ARCSEC) - 1, np.int64)
    for start in range(0, p.n_scenes, p.chunk):
        n = min(p.chunk, p.n_scenes - start)
        scenes, truth = ob.simulate(setup.index, obs, key, n, start=start)
        res = identify(prepared, scenes, cfg)
        sc = score(scenes, truth, res, id_map)
        ids, true_id, wrong = np.asarray(res.ids, np.int64), sc.true_ids, sc.incorrect
        near = np.zeros_like(wrong)
        w = np.argwhere(wrong & (true_id >= 0))
        if len(w):
            a = db.vectors[ids[w[:, 0], w[:, 1]]]
            b = db.vectors[true_id[w[:, 0], w[:, 1]]]
            near[w[:, 0], w[:, 1]] = np.einsum("ij,ij->i", a, b) >= cos_double
        swap, misid = wrong & near, wrong & ~near
        ok, err = sc.identified, sc.error
        hist += np.histogram(np.degrees(err[ok]) * 3600, HIST_EDGES_ARCSEC)[0]
        tot["scenes"] += n
        tot["identified"] += int(ok.sum())
        tot["stars_identified"] += int(sc.got.sum())
        tot["stars_wrong"] += int(wrong.sum())
        tot["swaps"] += int(swap.sum())
        tot["misids"] += int(misid.sum())
        tot["wrong_not_in_catalogue"] += int(np.sum(wrong & (true_id < 0)))
        tot["scenes_wrong"] += int(wrong.any(1).sum())
        tot["scenes_swap_only"] += int((swap.any(1) & ~misid.any(1)).sum())
        tot["scenes_misid"] += int(misid.any(1).sum())
        tot["gross"] += int(np.sum(ok & (np.degrees(err) > 1.0)))
    s, ident = tot["scenes"], max(tot["identified"], 1)
    q = {
        "scenes": float(s),
        "identified scenes": float(tot["identified"]),
        "identification rate": tot["identified"] / s,
        "strict misidentification rate (scenes with any wrong star, per identified scene)": tot[
            "scenes_wrong"
        ]
        / ident,
        "scenes whose only wrong stars are close-double swaps (per identified scene)": tot[
            "scenes_swap_only"
        ]
        / ident,
        "scenes with a wrong star that is not a close-double swap (per identified scene)": tot[
            "scenes_misid"
        ]
        / ident,
        "gross misidentifications (attitude error > 1 deg)": float(tot["gross"]),
        "rate of attitude error > 1 deg (per identified scene)": tot["gross"] / ident,
        "per-star wrong rate (per identified star)": tot["stars_wrong"]
        / max(tot["stars_identified"], 1),
        "close-double swaps (stars)": float(tot["swaps"]),
        "other wrong stars": float(tot["misids"]),
        "of which stars not in the identification catalogue": float(tot["wrong_not_in_catalogue"]),
    }
    ax = plot_error_histogram(hist, HIST_EDGES_ARCSEC, marks_deg=(1,))
    ax.set(title=f"σ = {p.sigma_arcsec:g}″ per axis, {p.n_brightest} brightest, {s} scenes")
    return RunResult(
        q,
        {"counts": [dict(count=k, value=v) for k, v in tot.items()]},
        {"attitude_errors": ax.figure},
    )
