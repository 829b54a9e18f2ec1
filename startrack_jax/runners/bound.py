"""Runners for the lower-bound experiments: Table 7.1 σ rows, Fig. 7.7 and its extrapolation,
the G interval, the temperature-limit study (§7.3.2.1)."""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import bound
import photometry as ph
from startrack_jax.catalog.registry import catalog_chunks
from startrack_jax.plots import plot_sky_map

from ..results import RunResult
from .photometry import Star


@dataclass(frozen=True)
class CentroidBoundTable:
    """σ_min,BB (Eq. 7.19) of Table 7.1 stars from (m_V, B−V) and (m_H, H−Ks), and σ_min,num
    (Eq. 7.17 over a tabulated spectrum) for the packaged spectra, for D = 1 m, t = 1 s."""

    stars: tuple[Star, ...]
    diameter: float = 1.0
    exposure: float = 1.0
    t_min: float = 2000.0
    t_max: float = 30000.0
    spectra: tuple[tuple[str, str], ...] = (("Vega", "vega"), ("Sun", "sun"))  # (star, spectrum)


def run_centroid_bound_table(p: CentroidBoundTable, seed: int) -> RunResult:
    q, rows = {}, []
    for b1, b2, band, ci_key, mag_key, label in (
        ("B", "V", "V", "B_V", "m_V", "B-V"),
        ("H", "Ks", "H", "H_Ks", "m_H", "H-Ks"),
    ):
        ci = jnp.array([getattr(s, ci_key) for s in p.stars])
        t = ph.temperature_from_colour(ci, b1, b2, p.t_min, p.t_max)
        c = ph.dilution_factor(jnp.array([getattr(s, mag_key) for s in p.stars]), band, t)
        sigma = 1 / np.sqrt(np.asarray(bound.centroid_fisher(t, c, p.diameter, p.exposure)))
        for s, sig in zip(p.stars, sigma, strict=True):
            q[f"sigma_BB({label}) {s.name} [rad]"] = float(sig)
            rows.append(dict(star=s.name, colour=label, sigma_rad=float(sig)))
    for star, spectrum in p.spectra:
        sp = ph.reference_spectrum(spectrum)
        f = bound.centroid_fisher_spectrum(sp.wavelength, sp.flux, p.diameter, p.exposure)
        q[f"sigma_num {star} [rad]"] = float(1 / np.sqrt(f))
    fig, ax = plt.subplots(figsize=(6, 4))
    for label in ("B-V", "H-Ks"):
        sel = [r for r in rows if r["colour"] == label]
        ax.plot(
            [r["star"] for r in sel],
            [r["sigma_rad"] for r in sel],
            "o-",
            label=f"σ_min,BB from {label}",
        )
    for star, _ in p.spectra:
        ax.plot([star], [q[f"sigma_num {star} [rad]"]], "k*", ms=10)
    ax.set(yscale="log", ylabel="σ_min [rad] (D = 1 m, t = 1 s)")
    ax.legend()
    return RunResult(q, {"sigma_min": rows}, {"table_7_1_sigma": fig})


@dataclass(frozen=True)
class Curve:
    """One curve of Fig. 7.7: a catalogue and the photometry that gives T and C."""

    label: str
    catalog: str  # hip2, gaia, hip_main, tycho2, 2mass (see catalog_chunks)
    magnitude: str
    colour: tuple[str, ...] = ()  # empty: one fixed temperature for every star
    path: str = ""  # empty: the packaged file (hip2, gaia); other catalogues are skipped
    fixed_temperature: float = 5772.0


@dataclass(frozen=True)
class InformationCurves:
    """1/tr P versus the N brightest stars (Fig. 7.7), the extrapolation to ``n_target`` stars
    with and without the ι ≥ 1 cut (§7.3.3), G (Eq. 7.24) and the Poisson treatment (§7.4 d)."""

    curves: tuple[Curve, ...]
    extrapolate: str  # label of the curve to extrapolate
    n_target: float = 3e11
    fit_decades: float = 1.0
    t_min: float = 2000.0
    t_max: float = 30000.0
    photon_cut_diameter: float = 0.1
    photon_cut_exposure: float = 0.01
    bin_width: float = 0.01


def _power_law_fit(n: np.ndarray, y: np.ndarray, decades: float) -> tuple[float, float]:
    sel = n >= n[-1] / 10**decades
    slope, intercept = np.polyfit(np.log10(n[sel]), np.log10(y[sel]), 1)
    return float(slope), float(intercept)


def run_information_curves(p: InformationCurves, seed: int) -> RunResult:
    q, fig = {}, plt.figure(figsize=(7, 5))
    ax = fig.gca()
    edges = np.arange(-2.0, 25.0 + p.bin_width / 2, p.bin_width)
    cut = (p.photon_cut_diameter, p.photon_cut_exposure)
    results = {}
    for c in p.curves:
        if c.catalog not in ("hip2", "gaia") and not c.path:
            q[f"{c.label}: skipped (no path to {c.catalog} files)"] = float("nan")
            continue
        model = bound.StarModel(
            c.magnitude, tuple(c.colour) or None, p.t_min, p.t_max, c.fixed_temperature
        )
        acc = bound.accumulate(
            catalog_chunks(c.catalog, c.path or None), model, bound.FisherAccumulator(edges, cut)
        )
        mag, n, info = acc.curve()
        results[c.label] = (acc, mag, n, info, model)
        q[f"{c.label} N stars"] = float(n[-1])
        q[f"{c.label} 1/tr(P) [rad^-2]"] = float(info[-1])
        q[f"{c.label} G [rad m^2 s^0.5]"] = float(1 / np.sqrt(info[-1]))
        ax.loglog(n, info, label=c.label)
    if p.extrapolate not in results:
        raise ValueError(f"extrapolate: no computed curve labelled {p.extrapolate!r}")
    acc, mag, n, info, model = results[p.extrapolate]
    slope, intercept = _power_law_fit(n, info, p.fit_decades)
    upper = 10 ** (intercept + slope * np.log10(p.n_target))
    # Where does ι fall below 1 (§7.3.3)? At the magnitude where a typical star gives one
    # photon; N(< m) there from a power-law fit of the star counts (the form of Eq. 3.1).
    m_cut = acc.iota_magnitude()
    sel = n >= n[-1] / 10**p.fit_decades  # N(<m) = a 10^(b m), fitted on the same stars
    b, log_a = np.polyfit(mag[sel], np.log10(n[sel]), 1)
    n_cut = float(10 ** (log_a + b * m_cut))
    lower = 10 ** (intercept + slope * np.log10(min(p.n_target, n_cut)))
    q.update(
        {
            f"extrapolation slope d log(1/trP) / d log N ({p.extrapolate})": slope,
            "extrapolated 1/tr(P) at n_target, all stars (upper curve) [rad^-2]": float(upper),
            "magnitude where iota = 1 (typical star, photon-cut tracker)": m_cut,
            "N stars with iota >= 1 (star-count fit)": n_cut,
            "extrapolated 1/tr(P) at n_target, iota >= 1 only (lower curve) [rad^-2]": float(lower),
            "G from upper curve [rad m^2 s^0.5]": float(1 / np.sqrt(upper)),
            "G from lower curve [rad m^2 s^0.5]": float(1 / np.sqrt(lower)),
            "Poisson (exact E[F] = iota x per-photon F) / iota-cut, at n_target": float(
                upper / lower
            ),
        }
    )
    nn = np.geomspace(n[0], p.n_target, 50)
    ax.loglog(
        nn,
        10 ** (intercept + slope * np.log10(nn)),
        "k--",
        lw=0.8,
        label="extrapolation (Poisson: all stars)",
    )
    ax.loglog(
        nn,
        10 ** (intercept + slope * np.log10(np.minimum(nn, n_cut))),
        "k:",
        lw=0.8,
        label="extrapolation, ι ≥ 1 only",
    )
    ax.set(xlabel="N brightest stars", ylabel="1/tr(P) [rad⁻²] (D = 1 m, t = 1 s)")
    ax.legend(fontsize=8)
    table = [
        dict(
            label=k,
            n=v[2][:: max(1, len(v[2]) // 50)].tolist(),
            info=v[3][:: max(1, len(v[3]) // 50)].tolist(),
        )
        for k, v in results.items()
    ]
    return RunResult(q, {"curves": table}, {"fig_7_7": fig})


@dataclass(frozen=True)
class TemperatureLimits:
    """θ_rms,min of a catalogue for several temperature clamps (§7.3.2.1)."""

    catalog: str = "hip2"
    magnitude: str = "V"
    colour: tuple[str, str] = ("B", "V")
    limits: tuple[tuple[float, float], ...] = ((2000.0, 30000.0),)
    reference: tuple[float, float] = (2000.0, 30000.0)


def run_temperature_limits(p: TemperatureLimits, seed: int) -> RunResult:
    table = next(iter(catalog_chunks(p.catalog)))
    theta = {
        lim: bound.catalog_bound(table, p.magnitude, p.colour, t_min=lim[0], t_max=lim[1])
        for lim in (p.reference, *p.limits)
    }
    q = {}
    for (lo, hi), th in theta.items():
        q[f"theta_rms [rad], T in {lo:g}-{hi:g} K"] = th
        q[f"theta ratio to {p.reference[0]:g}-{p.reference[1]:g} K, T in {lo:g}-{hi:g} K"] = (
            th / theta[p.reference]
        )
    fig, ax = plt.subplots(figsize=(6, 4))
    labels = [f"{lo:g}-{hi:g}" for lo, hi in theta]
    ax.bar(labels, [theta[k] for k in theta])
    ax.set(ylabel="θ_rms,min [rad] (D = 1 m, t = 1 s)", xlabel="temperature clamp [K]")
    plt.setp(ax.get_xticklabels(), rotation=30)
    return RunResult(q, {}, {"temperature_limits": fig})


@dataclass(frozen=True)
class SkyMap:
    """Beyond the thesis: θ_rms,min of a finite-FOV tracker over the sky, its photon-limited
    band version, and the autodiff uncertainty from catalogue errors (§7.4 c)."""

    catalog: str = "hip2"
    magnitude: str = "V"
    colour: tuple[str, str] = ("B", "V")
    diameter: float = 0.05
    exposure: float = 0.2
    fov_deg: float = 20.0
    n_pointings: int = 768
    detector_band: str = ""  # e.g. "V": only photons inside this band are detected
    uncertainty_stars: int = 20000  # brightest stars used for the uncertainty (0: skip)


def run_sky_map(p: SkyMap, seed: int) -> RunResult:
    table = next(iter(catalog_chunks(p.catalog)))
    model = bound.StarModel(p.magnitude, p.colour)
    t, c, ok = bound.star_parameters(table, model)
    r = table.unit_vectors()[ok]
    f = np.asarray(bound.centroid_fisher(t[ok], c[ok], p.diameter, p.exposure))
    ra, dec, theta, count = bound.sky_map(
        r, f, fov=np.deg2rad(p.fov_deg), n_pointings=p.n_pointings
    )
    arcsec = np.rad2deg(theta) * 3600
    q = {
        "stars used": float(ok.sum()),
        "4pi bound theta_rms [arcsec]": float(
            np.rad2deg(bound.theta_rms(bound.attitude_fisher(r, f))) * 3600
        ),
        "FOV bound median theta_rms [arcsec]": float(np.median(arcsec)),
        "FOV bound best theta_rms [arcsec]": float(np.min(arcsec)),
        "FOV bound worst theta_rms [arcsec]": float(np.max(arcsec)),
        "stars in FOV, median": float(np.median(count)),
    }
    if p.detector_band:
        fb = np.asarray(
            bound.centroid_fisher_band(
                t[ok], c[ok], p.diameter, p.exposure, ph.passband(p.detector_band)
            )
        )
        q[f"4pi bound, {p.detector_band}-band detector [arcsec]"] = float(
            np.rad2deg(bound.theta_rms(bound.attitude_fisher(r, fb))) * 3600
        )
        q[f"information fraction inside {p.detector_band}"] = float(fb.sum() / f.sum())
    if p.uncertainty_stars:
        sig_m = table.magnitude_errors.get(p.magnitude, table.magnitude_errors.get("Hp"))
        sig_c = table.colour_errors.get(tuple(p.colour))
        if sig_m is not None and sig_c is not None:
            mag, ci = table.magnitude(p.magnitude), table.colour(*p.colour)
            good = ok & np.isfinite(sig_m) & np.isfinite(sig_c)
            idx = np.flatnonzero(good)[np.argsort(mag[good])][: p.uncertainty_stars]
            th, s, _, _ = bound.theta_with_uncertainty(
                table.unit_vectors()[idx],
                mag[idx],
                ci[idx],
                sig_m[idx],
                sig_c[idx],
                model,
                p.diameter,
                p.exposure,
            )
            q[f"theta_rms of {len(idx)} brightest [arcsec]"] = float(np.rad2deg(th) * 3600)
            q["its 1-sigma uncertainty from catalogue errors [arcsec]"] = float(
                np.rad2deg(s) * 3600
            )
            q["relative uncertainty"] = s / th
    fig = plt.figure(figsize=(8, 4.5))
    ax = fig.add_subplot(111, projection="mollweide")
    plot_sky_map(ra, dec, np.log10(arcsec), ax, label="log10 θ_rms,min [arcsec]")
    ax.set_title(
        f"D = {p.diameter:g} m, t = {p.exposure:g} s, {p.fov_deg:g}° FOV, {p.catalog}", fontsize=9
    )
    return RunResult(q, {}, {"sky_map": fig})


MIN_PRODUCTS = 5  # Fig. 7.8 is drawn with products only from this many (issue 12)


@dataclass(frozen=True)
class CommercialTrackers:
    """Fig. 7.8: reported accuracy of commercial trackers against θ = G D⁻² t^−½.

    A product is placed only where its sources publish all three of D, the exposure time and
    the accuracy (``bound/data/commercial_trackers.csv``): nothing is assumed. With fewer than
    ``MIN_PRODUCTS`` such products the figure shows the bound lines alone and the run says so
    (the quantity "products placed"), with no median gap.
    """

    g_lower: float  # G of the lower-bound line [rad m² s^½], e.g. from fig_7_7
    g_upper: float


def run_commercial_trackers(p: CommercialTrackers, seed: int) -> RunResult:
    rows = bound.load_trackers()
    placed = [
        r
        for r in rows
        if np.isfinite(r.diameter) and np.isfinite(r.exposure) and np.isfinite(r.theta_rms_arcsec)
    ]
    q = {"products in the table": float(len(rows)), "products placed": float(len(placed))}
    fig, ax = plt.subplots(figsize=(7, 5))
    x = np.geomspace(1e-4, 1.0, 50)
    for g, style in ((p.g_lower, "k-"), (p.g_upper, "k--")):
        ax.loglog(x, np.rad2deg(g / x) * 3600, style, lw=1, label=f"bound, G = {g:.2g}")
    table = []
    if len(placed) >= MIN_PRODUCTS:
        gaps = []
        for row in placed:
            at = row.diameter**2 * np.sqrt(row.exposure)
            ax.plot([at], [row.theta_rms_arcsec], "o", ms=4, label=row.product)
            gap = float(np.log10(row.theta_rms_arcsec / (np.rad2deg(p.g_upper / at) * 3600)))
            gaps.append(gap)
            q[f"{row.product}: log10(reported / bound)"] = gap
            table.append(dict(product=row.product, log10_gap=gap))
        q["median log10(reported / bound)"] = float(np.median(gaps))
    else:
        ax.set_title(
            f"{len(placed)} of {len(rows)} products have a published D, exposure and accuracy "
            f"(fewer than {MIN_PRODUCTS}): bound lines only",
            fontsize=8,
        )
    ax.set(xlabel="D² t^½ [m² s^½]", ylabel="θ_rms [arcsec]")
    ax.legend(fontsize=7)
    return RunResult(q, {"trackers": table}, {"fig_7_8": fig})
