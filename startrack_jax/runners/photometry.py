"""Runners for the photometry experiments: Figs 3.10–3.12, 7.3–7.5 and Table 7.1's T and C rows."""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import photometry as ph

from ..results import RunResult


def _inverse_temperature_grid(t_min: float, t_max: float, n: int) -> np.ndarray:
    """Temperatures [K] uniform in 1/T from t_max down to t_min (the thesis' plotting axis)."""
    return 1.0 / np.linspace(1.0 / t_max, 1.0 / t_min, n)


@dataclass(frozen=True)
class PassbandCurves:
    """Energy responses of ``bands`` (solid) and ``reference_bands`` (dashed): Figs 3.10, 7.3."""

    bands: tuple[str, ...]
    reference_bands: tuple[str, ...] = ()
    n_grid: int = 2000


def run_passband_curves(p: PassbandCurves, seed: int) -> RunResult:
    quantities, rows = {}, []
    fig, ax = plt.subplots(figsize=(7, 4))
    for names, style in ((p.bands, "-"), (p.reference_bands, "--")):
        for name in names:
            band = ph.passband(name)
            wl = np.linspace(float(band.wavelength[0]), float(band.wavelength[-1]), p.n_grid)
            r = np.asarray(band(wl))
            mean = np.trapezoid(wl * r, wl) / np.trapezoid(r, wl)
            quantities[f"{name} mean wavelength [nm]"] = mean * 1e9
            quantities[f"{name} peak wavelength [nm]"] = wl[np.argmax(r)] * 1e9
            rows.append(dict(band=name, mean_nm=mean * 1e9, lo_nm=wl[0] * 1e9, hi_nm=wl[-1] * 1e9))
            ax.plot(wl * 1e9, r, style, label=name)
    ax.set(xlabel="wavelength [nm]", ylabel="normalised energy response")
    ax.legend(ncol=2)
    return RunResult(quantities, {"bands": rows}, {"passbands": fig})


@dataclass(frozen=True)
class BlackbodyMagnitudes:
    """m_BB,X(T) at the black body's surface versus 1/T: Figs 3.11a, 7.4."""

    bands: tuple[str, ...]
    t_min: float = 3000.0
    t_max: float = 250000.0
    n_points: int = 400
    report_temperatures: tuple[float, ...] = (5772.0, 10000.0)
    between: tuple[str, ...] = ()  # bands expected to lie between the first two of ``bands``


def run_blackbody_magnitudes(p: BlackbodyMagnitudes, seed: int) -> RunResult:
    t = _inverse_temperature_grid(p.t_min, p.t_max, p.n_points)
    m = np.asarray(ph.blackbody_magnitudes(t, p.bands))
    quantities = {}
    ref = np.asarray(ph.blackbody_magnitudes(np.asarray(p.report_temperatures), p.bands))
    for i, temp in enumerate(p.report_temperatures):
        for j, name in enumerate(p.bands):
            quantities[f"m_{name} at {temp:g} K"] = float(ref[i, j])
    if p.between:
        lo_hi = np.sort(m[:, :2], axis=1)
        for name in p.between:
            x = m[:, p.bands.index(name)]
            inside = (x >= lo_hi[:, 0] - 1e-9) & (x <= lo_hi[:, 1] + 1e-9)
            quantities[f"fraction of T with m_{name} between m_{p.bands[0]} and m_{p.bands[1]}"] = (
                float(np.mean(inside))
            )
    fig, ax = plt.subplots(figsize=(7, 4))
    for j, name in enumerate(p.bands):
        ax.plot(1.0 / t, m[:, j], label=name)
    ax.invert_yaxis()
    ax.set(xlabel="1/T [K⁻¹]", ylabel="surface magnitude")
    ax.legend()
    table = [
        dict(T=float(a), **{n: float(v) for n, v in zip(p.bands, row, strict=True)})
        for a, row in zip(t[:: max(1, len(t) // 20)], m[:: max(1, len(t) // 20)], strict=True)
    ]
    return RunResult(quantities, {"magnitudes": table}, {"blackbody_magnitudes": fig})


@dataclass(frozen=True)
class ColourTemperature:
    """Colour index versus T and 1/T, and the clamp interval of §7.2.5: Figs 3.11b, 7.5."""

    colours: tuple[tuple[str, str], ...]
    t_min: float = 2000.0
    t_max: float = 30000.0
    plot_t_min: float = 2000.0
    plot_t_max: float = 30000.0
    n_points: int = 400


def run_colour_temperature(p: ColourTemperature, seed: int) -> RunResult:
    t = _inverse_temperature_grid(p.plot_t_min, p.plot_t_max, p.n_points)
    quantities = {}
    fig, (ax_t, ax_u) = plt.subplots(1, 2, figsize=(10, 4))
    for b1, b2 in p.colours:
        rel = ph.colour_temperature_relation(b1, b2, p.t_min, p.t_max)
        ci = np.asarray(rel.colour(t))
        label = f"{b1}-{b2}"
        limits = np.asarray(rel.colour(jnp.array([p.t_max, p.t_min])))
        quantities[f"{label} at {p.t_max:g} K"] = float(limits[0])
        quantities[f"{label} at {p.t_min:g} K"] = float(limits[1])
        back = np.asarray(rel.temperature(ci[(t >= p.t_min) & (t <= p.t_max)]))
        quantities[f"{label} max |T(CI(T))/T - 1|"] = float(
            np.max(np.abs(back / t[(t >= p.t_min) & (t <= p.t_max)] - 1))
        )
        ax_t.plot(t, ci, label=label)
        ax_u.plot(1.0 / t, ci, label=label)
    ax_t.set(xlabel="T [K]", ylabel="colour index [mag]")
    ax_u.set(xlabel="1/T [K⁻¹]")
    ax_u.legend()
    return RunResult(quantities, {}, {"colour_temperature": fig})


@dataclass(frozen=True)
class DiscriminationPower:
    """dCI/d(1/T) for colour indices, their ranking and ratios: Fig. 3.12."""

    colours: tuple[tuple[str, str], ...]
    ratios: tuple[tuple[str, str], ...] = ()  # (colour, reference colour), e.g. ("b-r", "B-V")
    rank_among: tuple[str, ...] = ()  # colours ranked against each other, e.g. ("B-V", "V-I")
    t_min: float = 3000.0
    t_max: float = 250000.0
    ratio_t_min: float = 3000.0  # ratios are averaged over [ratio_t_min, ratio_t_max]
    ratio_t_max: float = 30000.0
    split_temperature: float = 5000.0
    n_points: int = 400


def run_discrimination_power(p: DiscriminationPower, seed: int) -> RunResult:
    t = _inverse_temperature_grid(p.t_min, p.t_max, p.n_points)
    bands = tuple(dict.fromkeys(b for pair in p.colours for b in pair))
    system = ph.photometric_system(bands)
    power = {f"{a}-{b}": np.asarray(ph.discrimination_power(t, a, b, system)) for a, b in p.colours}
    quantities = {}
    window = (t >= p.ratio_t_min) & (t <= p.ratio_t_max)
    hot = window & (t >= p.split_temperature)
    for name, d in power.items():
        quantities[f"{name} mean dCI/d(1/T) [mag K]"] = float(np.mean(d[window]))
    for a, b in p.ratios:
        quantities[f"{a} / {b} power ratio"] = float(np.mean(power[a][window] / power[b][window]))
        quantities[f"{a} / {b} power ratio, T > {p.split_temperature:g} K"] = float(
            np.mean(power[a][hot] / power[b][hot])
        )
    if p.rank_among:
        order = sorted(p.rank_among, key=lambda c: -np.mean(power[c][window]))
        for c in p.rank_among:
            quantities[f"rank of {c} among {', '.join(p.rank_among)}"] = float(order.index(c) + 1)
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, d in power.items():
        ax.plot(1.0 / t, d, label=name)
    ax.set(xlabel="1/T [K⁻¹]", ylabel="dCI/d(1/T) [mag K]")
    ax.legend()
    ranking = [
        dict(colour=f"{r.bands[0]}-{r.bands[1]}", mean_power=r.mean_power, min_power=r.min_power)
        for r in ph.rank_colour_indices(bands, t[window])
    ]
    return RunResult(quantities, {"ranking": ranking}, {"discrimination_power": fig})


@dataclass(frozen=True)
class Star:
    """A Table 7.1 star: catalogue-style magnitudes and colours (thesis inputs)."""

    name: str
    m_V: float
    B_V: float
    m_H: float
    H_Ks: float


@dataclass(frozen=True)
class BlackbodyParameters:
    """Black-body T (§7.2.5) and dilution C (Eq. 7.9) of Table 7.1 stars, two photometric
    systems, plus synthetic photometry of the packaged Vega and Sun spectra and the effect of the
    B, V passband choice."""

    stars: tuple[Star, ...]
    t_min: float = 2000.0
    t_max: float = 30000.0
    bv_variants: tuple[tuple[str, str], ...] = ()  # other (B, V) curves, e.g. ("B_B90", "V_B90")
    spectra: tuple[str, ...] = ("vega", "sun")


def run_blackbody_parameters(p: BlackbodyParameters, seed: int) -> RunResult:
    quantities, rows = {}, []
    systems = [("B", "V", "V", "B_V", "m_V", "B-V"), ("H", "Ks", "H", "H_Ks", "m_H", "H-Ks")]
    for b1, b2, mag_band, ci_key, mag_key, label in systems:
        ci = jnp.array([getattr(s, ci_key) for s in p.stars])
        mag = jnp.array([getattr(s, mag_key) for s in p.stars])
        t = ph.temperature_from_colour(ci, b1, b2, p.t_min, p.t_max)
        c = ph.dilution_factor(mag, mag_band, t)
        for s, ti, cval in zip(p.stars, np.asarray(t), np.asarray(c), strict=True):
            quantities[f"T({label}) {s.name} [K]"] = float(ti)
            quantities[f"C({mag_band}) {s.name}"] = float(cval)
            rows.append(dict(star=s.name, colour=label, T=float(ti), C=float(cval)))
    for b1, b2 in p.bv_variants:
        ci = jnp.array([s.B_V for s in p.stars])
        t = np.asarray(ph.temperature_from_colour(ci, b1, b2, p.t_min, p.t_max))
        for s, ti in zip(p.stars, t, strict=True):
            quantities[f"T(B-V) {s.name} with {b1},{b2} [K]"] = float(ti)
    for name in p.spectra:
        m = np.asarray(ph.spectrum_magnitudes(ph.reference_spectrum(name), ("B", "V", "H", "Ks")))
        quantities[f"{name} synthetic m_V"] = float(m[1])
        quantities[f"{name} synthetic B-V"] = float(m[0] - m[1])
        quantities[f"{name} synthetic m_H"] = float(m[2])
        quantities[f"{name} synthetic H-Ks"] = float(m[2] - m[3])
    fig, ax = plt.subplots(figsize=(6, 4))
    for label in ("B-V", "H-Ks"):
        sel = [r for r in rows if r["colour"] == label]
        ax.plot([r["star"] for r in sel], [r["T"] for r in sel], "o-", label=f"T from {label}")
    ax.set(ylabel="black-body temperature [K]", yscale="log")
    ax.legend()
    return RunResult(quantities, {"table_7_1": rows}, {"table_7_1_temperatures": fig})
