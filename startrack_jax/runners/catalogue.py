"""Runners for the catalogue and observation experiments: catalogue statistics, Eq. 3.1 /
Table 3.1 / Fig. 3.1, Fig. 5.11, and the observation model of Figs 4.6–4.9."""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from scipy.spatial import cKDTree

from startrack_jax import observe as ob
from startrack_jax.catalog import load_hipparcos2, merge_close_stars, star_count_fit, table_3_1
from startrack_jax.catalog.star_counts import TABLE_3_1_TOLERANCES

from ..results import RunResult


def _merged_hip2(radius_deg: float):
    merged, stats = merge_close_stars(load_hipparcos2(), radius_deg)
    return merged, stats


@dataclass(frozen=True)
class CatalogueStatistics:
    """Merged Hipparcos-2 (PROC_CAT, §4.2.2): stars to the observation and identification
    limits, and star pairs of the identification catalogue within the FOV diagonal (§5.4.2)."""

    radius_deg: float = 0.05
    observation_limit: float = 7.0
    identification_limit: float = 5.0
    fov_deg: float = 25.457


def run_catalogue_statistics(p: CatalogueStatistics, seed: int) -> RunResult:
    merged, stats = _merged_hip2(p.radius_deg)
    v = merged.magnitude("V")
    ident = merged.select(v <= p.identification_limit)
    diagonal = math.atan(math.sqrt(2) * math.tan(math.radians(p.fov_deg) / 2)) * 2
    tree = cKDTree(ident.unit_vectors())
    pairs = tree.query_pairs(2 * math.sin(diagonal / 2), output_type="ndarray")
    q = {
        f"stars to V = {p.observation_limit:g} (merged)": float(np.sum(v <= p.observation_limit)),
        f"stars to V = {p.identification_limit:g} (merged)": float(len(ident)),
        "star pairs within the FOV diagonal": float(len(pairs)),
        "FOV diagonal [deg]": math.degrees(diagonal),
        "input stars": float(stats.input_stars),
        "output stars": float(stats.output_stars),
        "groups merged": float(stats.groups_merged),
        "merge iterations": float(stats.iterations),
        "largest group": float(stats.largest_group),
        "stars flagged V outside Bessell table": float(np.sum(merged.flags["v_outside_table"])),
    }
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(v[np.isfinite(v)], bins=np.arange(-2, 13, 0.25))
    ax.set(xlabel="V (merged Hipparcos-2)", ylabel="stars per 0.25 mag", yscale="log")
    return RunResult(q, {}, {"magnitude_histogram": fig})


@dataclass(frozen=True)
class StarCounts:
    """Eq. 3.1 fit N(<V) = a 10^(bV) on merged Hipparcos-2, Fig. 3.1 and Table 3.1 (Eq. 3.2)."""

    radius_deg: float = 0.05
    fit_min: float = 3.0
    fit_max: float = 7.0
    catalogue_limit: float = 7.0


def run_star_counts(p: StarCounts, seed: int) -> RunResult:
    merged, _ = _merged_hip2(p.radius_deg)
    v = np.sort(merged.magnitude("V")[np.isfinite(merged.magnitude("V"))])
    a, b = star_count_fit(v, p.fit_min, p.fit_max)
    q = {"Eq. 3.1 a": a, "Eq. 3.1 b": b}
    fractions = table_3_1(b)
    for tol, frac in zip(TABLE_3_1_TOLERANCES, fractions, strict=True):
        q[f"Table 3.1 retained fraction, tol_mag = {tol:g}"] = float(frac)
    v_cat = v[v <= p.catalogue_limit]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(np.arange(1, len(v_cat) + 1), v_cat, label="merged Hipparcos-2, sorted")
    m = np.linspace(-1.5, p.catalogue_limit, 100)
    ax.plot(a * 10 ** (b * m), m, "--", label=f"Eq. 3.1: a = {a:.3f}, b = {b:.4f}")
    ax.set(xlabel="position in the catalogue (N)", ylabel="V", xscale="log")
    ax.legend()
    return RunResult(q, {}, {"fig_3_1": fig})


@dataclass(frozen=True)
class ColourColour:
    """Fig. 5.11: B−V versus V−I of the N brightest merged stars."""

    n_brightest: int = 5000
    radius_deg: float = 0.05


def run_colour_colour(p: ColourColour, seed: int) -> RunResult:
    merged, _ = _merged_hip2(p.radius_deg)
    order = np.argsort(merged.magnitude("V"))[: p.n_brightest]
    bv, vi = merged.colour("B", "V")[order], merged.colour("V", "I")[order]
    ok = np.isfinite(bv) & np.isfinite(vi)
    q = {
        "stars plotted": float(ok.sum()),
        "correlation B-V, V-I": float(np.corrcoef(bv[ok], vi[ok])[0, 1]),
        "median B-V": float(np.median(bv[ok])),
        "median V-I": float(np.median(vi[ok])),
    }
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(bv[ok], vi[ok], ".", ms=2)
    ax.set(xlabel="B−V", ylabel="V−I", title=f"{p.n_brightest} brightest (merged Hipparcos-2)")
    return RunResult(q, {}, {"fig_5_11": fig})


@dataclass(frozen=True)
class ObservationModel:
    """Figs 4.6–4.9: the observation-model curves, and a Monte Carlo check that simulated
    scenes reproduce the detection anchors and the availability that fixed m_offset (§5.4.2)."""

    n_scenes: int = 20000
    m_offset: float = -0.42
    resolution: int = 1024
    fov_deg: float = 25.457
    anchors: tuple[float, ...] = (3.37, 4.466, 5.20)
    anchor_halfwidth: float = 0.05
    catalogue_limit: float = 7.0


def run_observation_model(p: ObservationModel, seed: int) -> RunResult:
    hip = load_hipparcos2()
    cat = hip.select(hip.magnitude("V") <= p.catalogue_limit)
    cfg = ob.ObservationConfig(fov_deg=p.fov_deg, resolution=p.resolution, m_offset=p.m_offset)
    index = ob.build_sky_index(cat, cfg)
    curves = ob.analytic_curves()
    key = jax.random.PRNGKey(seed)
    scenes, truth = ob.simulate(index, cfg, key, p.n_scenes)
    mask, ids = np.asarray(scenes.mask), np.asarray(truth.ids)
    n_obs = mask.sum(axis=1)
    q = {
        "pixel angle at the centre [arcsec]": math.degrees(cfg.pixel_pitch) * 3600,
        "mean stars per scene": float(n_obs.mean()),
        "fraction of scenes with >= 3 stars": float(np.mean(n_obs >= 3)),
        "fraction of scenes with >= 4 stars": float(np.mean(n_obs >= 4)),
        "fraction of scenes truncated": float(np.asarray(truth.truncated).mean()),
    }
    # detection rate of catalogue stars near each anchor: detected / inside the FOV
    vec, mag = cat.unit_vectors(), np.asarray(cat.magnitude("V"))
    att = np.asarray(truth.attitudes)
    t = cfg.tan_half_fov
    detected_ids = ids[mask]
    for m0 in p.anchors:
        near = np.flatnonzero(np.abs(mag - m0) <= p.anchor_halfwidth)
        local = np.einsum("bij,nj->bni", att, vec[near])
        z = local[..., 2]
        inside = (z > 0) & (np.abs(local[..., 0]) <= t * z) & (np.abs(local[..., 1]) <= t * z)
        hits = np.isin(detected_ids, near).sum()
        q[f"simulated detection rate at V = {m0:g} +- {p.anchor_halfwidth:g}"] = float(
            hits / max(int(inside.sum()), 1)
        )
        q[f"stars in the FOV at V = {m0:g} +- {p.anchor_halfwidth:g}"] = float(inside.sum())
        # what the simulator should give over these events: the curve averaged over the bin's
        # stars, each weighted by its scenes in the FOV (the bin is not a point)
        weights = inside.sum(axis=0)
        p_curve = np.asarray(curves.at(jnp.asarray(mag[near] - p.m_offset))[0])
        q[
            f"analytic curve averaged over the same events at V = {m0:g} +- {p.anchor_halfwidth:g}"
        ] = float(np.sum(weights * p_curve) / max(int(weights.sum()), 1))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    magx = curves.magx
    p_det, s_c, s_m, _ = (np.asarray(a) for a in curves.at(jnp.asarray(magx)))
    axes[0].plot(magx, s_c)
    axes[0].set(xlabel="magx", ylabel="centroid σ per axis [px]", yscale="log")
    axes[1].plot(magx, s_m)
    axes[1].set(xlabel="magx", ylabel="magnitude σ [mag]")
    axes[2].plot(magx, p_det)
    axes[2].plot(np.array(p.anchors) - p.m_offset, [0.99, 0.5, 0.01], "rx", label="thesis anchors")
    axes[2].set(xlabel="magx", ylabel="detection probability")
    axes[2].legend()
    fig.tight_layout()
    return RunResult(q, {}, {"observation_model": fig})
