"""Runners for the image-processing experiments: Fig. 6.1 (column-bias correction, §6.3) and the
§6.4 open question (N_sample / N_reject against residual bias, detections and centroid error).

Frames come from the pixel-level renderer (``startrack_jax.sensor.render.render_pixels``) with
the §4.4 STAR-1000 camera (``star1000_camera``) and a column FPN (not in the §4.4 list; the
default 240 e⁻ = 1.40 ADU is what the ch. 6 night frame implies, ``CH6_COLUMN_FPN_ADU``). Stars
are placed at uniform random pixel positions with V drawn from N(<V) ∝ 10^(b V) (Eq. 3.1's form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import matplotlib.pyplot as plt
import numpy as np
from scipy.spatial import cKDTree

from ..results import RunResult
from ..sensor.camera import Camera, star1000_camera
from ..sensor.fixed_pattern import SensorState, sensor_state
from ..sensor.processing import correct_column_bias, extract_stars
from ..sensor.rendering import render_pixels


def _magnitudes(
    rng: np.random.Generator, n: int, v_range: tuple[float, float], slope: float
) -> np.ndarray:
    """V with density ∝ 10^(slope·V) on ``v_range`` (inverse CDF); uniform for slope 0."""
    if slope == 0:
        return rng.uniform(*v_range, n)
    a, b = (10.0 ** (slope * v) for v in v_range)
    return np.log10(a + rng.random(n) * (b - a)) / slope


def _camera(
    nx: int,
    column_fpn_e: float,
    dark_log_sigma: float,
    pixel_fpn_e: float,
    adc_nonlinearity_adu: float,
) -> Camera:
    return star1000_camera(
        nx=nx,
        ny=nx,
        column_fpn_e=column_fpn_e,
        dark_log_sigma=dark_log_sigma,
        pixel_fpn_e=pixel_fpn_e,
        adc_nonlinearity_adu=adc_nonlinearity_adu,
    )


def _frames(
    camera: Camera,
    state: SensorState,
    seed: int,
    n_frames: int,
    n_stars: int,
    v_range: tuple[float, float],
    slope: float,
):
    """``n_frames`` frames (F, ny, nx) [ADU] of random fields and their truth (x, y, V)."""
    rng = np.random.default_rng(seed)
    frames, truth = [], []
    for i in range(n_frames):
        x = rng.uniform(-0.5, camera.nx - 0.5, n_stars)
        y = rng.uniform(-0.5, camera.ny - 0.5, n_stars)
        v = _magnitudes(rng, n_stars, v_range, slope)
        key = jax.random.fold_in(jax.random.PRNGKey(seed), i)
        frames.append(np.asarray(render_pixels(camera, x, y, v, key, state).adu[0]))
        truth.append((x, y, v))
    return np.stack(frames), truth


def _darkest_std(region: np.ndarray, n_darkest: int) -> float:
    """σ of the ``n_darkest`` darkest pixels of a region (§6.3: 600 of 625), ddof = 0."""
    return float(np.std(np.sort(region.ravel())[:n_darkest]))


@dataclass(frozen=True)
class ColumnBiasFigure:
    """Fig. 6.1 / §6.3: σ of the 600 darkest pixels of a 25 × 25 region before and after the
    §6.2 column-bias correction (N_sample = 136, N_reject = 8) of a 1024 × 1024 CMOS frame, the
    ratio and the magnitude gain 2.5 log10(1/ratio). The thesis measured one region of one real
    frame; we report one region (``region_row``, ``region_col``) and the distribution over
    ``n_regions`` random regions, and the ideal (true column offsets removed)."""

    nx: int = 1024
    column_fpn_e: float = 240.3
    dark_log_sigma: float = 0.4
    pixel_fpn_e: float = 300.0
    adc_nonlinearity_adu: float = 1.4
    n_sample: int = 136
    n_reject: int = 8
    row_pass: bool = False
    region: int = 25
    n_darkest: int = 600
    region_row: int = 500
    region_col: int = 500
    n_regions: int = 400
    n_stars: int = 150
    v_range: tuple[float, float] = (1.0, 7.5)
    count_slope: float = 0.5


def run_column_bias_figure(p: ColumnBiasFigure, seed: int) -> RunResult:
    if not 0 < p.n_darkest <= p.region**2:
        raise ValueError(f"n_darkest must be in 1..{p.region**2}")
    cam = _camera(p.nx, p.column_fpn_e, p.dark_log_sigma, p.pixel_fpn_e, p.adc_nonlinearity_adu)
    state = sensor_state(cam, jax.random.PRNGKey(seed))
    raw = _frames(cam, state, seed, 1, p.n_stars, p.v_range, p.count_slope)[0][0]
    fixed = correct_column_bias(raw, p.n_sample, p.n_reject, rows=p.row_pass, return_bias=True)
    after = np.asarray(fixed.image)
    e_adu = cam.electrons_per_adu
    true_cols = np.asarray(state.column_e[0]) / e_adu  # [ADU]; digitisation is linear here
    ideal = raw - true_cols[None, :]
    resid = np.asarray(fixed.column_bias) - true_cols
    resid -= resid.mean()  # the common level is background, not FPN

    r, c, s = p.region_row, p.region_col, p.region
    if not (0 <= r <= p.nx - s and 0 <= c <= p.nx - s):
        raise ValueError("the region must lie inside the frame")
    before1 = _darkest_std(raw[r : r + s, c : c + s], p.n_darkest)
    after1 = _darkest_std(after[r : r + s, c : c + s], p.n_darkest)
    rng = np.random.default_rng(seed + 1)
    corners = rng.integers(0, p.nx - s + 1, (p.n_regions, 2))
    stats = np.array(
        [
            [_darkest_std(im[i : i + s, j : j + s], p.n_darkest) for im in (raw, after, ideal)]
            for i, j in corners
        ]
    )
    ratio, ratio_ideal = stats[:, 1] / stats[:, 0], stats[:, 2] / stats[:, 0]
    # what the estimator should leave: the trimmed mean of N_sample − N_reject samples of the
    # pixel-level noise (σ of the ideally corrected frame's sampled rows, darkest part)
    keep = p.n_sample - p.n_reject
    q = {
        "std of the 600 darkest, before [ADU]": before1,
        "std of the 600 darkest, after [ADU]": after1,
        "std ratio after/before": after1 / before1,
        "sensitivity gain [mag]": 2.5 * math.log10(before1 / after1),
        f"std ratio, mean over {p.n_regions} regions": float(ratio.mean()),
        f"std ratio, 5-95 % over {p.n_regions} regions (5 %)": float(np.quantile(ratio, 0.05)),
        f"std ratio, 5-95 % over {p.n_regions} regions (95 %)": float(np.quantile(ratio, 0.95)),
        "sensitivity gain [mag], mean over regions": float(np.mean(-2.5 * np.log10(ratio))),
        "std ratio with the true column offsets removed (mean)": float(ratio_ideal.mean()),
        "column FPN, true [ADU rms]": float(np.std(true_cols)),
        "pixel-level noise of the 600 darkest, ideal correction [ADU] (mean)": float(
            stats[:, 2].mean()
        ),
        "residual column bias after correction [ADU rms]": float(np.sqrt(np.mean(resid**2))),
        "estimator noise sigma_pixel/sqrt(N_sample - N_reject) [ADU]": float(
            np.std(ideal) / math.sqrt(keep)
        ),
        "approx. ratio s_pix/sqrt(s_pix^2 + s_col^2), region columns (mean)": float(
            np.mean(
                stats[:, 2]
                / np.sqrt(stats[:, 2] ** 2 + [np.var(true_cols[j : j + s]) for _, j in corners])
            )
        ),
    }
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    a, b = raw[r : r + s, c : c + s], after[r : r + s, c : c + s]
    b = b + np.median(a) - np.median(b)  # same level, so one contrast stretch fits both
    lo, hi = np.percentile(np.r_[a.ravel(), b.ravel()], [2, 96])  # same contrast stretch
    for ax, im, title in (
        (axes[0], a, "a) before FPN correction"),
        (axes[1], b, "b) after FPN correction"),
    ):
        ax.imshow(im, cmap="gray", vmin=lo, vmax=hi, interpolation="nearest")
        ax.set(title=title, xticks=[], yticks=[])
    axes[2].hist(ratio, bins=30, alpha=0.7, label="§6.2 correction")
    axes[2].hist(ratio_ideal, bins=30, alpha=0.7, label="true offsets removed")
    axes[2].axvline(0.778, color="k", ls="--", label="thesis (real frame) 0.778")
    axes[2].set(xlabel="σ after / σ before (600 darkest of 25 × 25)", ylabel="regions")
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    return RunResult(q, {}, {"fig_6_1": fig})


@dataclass(frozen=True)
class ColumnBiasSweep:
    """§6.4 open question: how N_sample and N_reject of the §6.2 estimator affect the residual
    column bias, the detection threshold (σ_bkg), the number of stars detected and the
    centre-of-mass centroid error (§3.6.3 extractor), against no correction and against an
    oracle that subtracts the true column offsets. Stars are uniform in V on ``v_range``;
    centroid errors are over detections matched within ``match_radius`` pixels to stars with
    V in ``v_centroid`` (unsaturated and detected in every setting: with the §4.4 camera, stars
    brighter than V ≈ 2 saturate the 10-bit ADC and detection falls from 95 % to 10 % over
    V = 3.5 … 5), and with no other star within ``isolation_px`` (blends are not centroid
    errors)."""

    nx: int = 1024
    column_fpn_e: float = 240.3
    dark_log_sigma: float = 0.4
    pixel_fpn_e: float = 300.0
    adc_nonlinearity_adu: float = 1.4
    n_samples: tuple[int, ...] = (8, 17, 34, 68, 136, 272, 512, 1024)
    n_rejects: tuple[int, ...] = (0, 2, 8, 32)
    row_pass: bool = False
    n_frames: int = 6
    n_stars: int = 300
    v_range: tuple[float, float] = (2.0, 5.0)
    count_slope: float = 0.0
    v_centroid: tuple[float, float] = (2.0, 3.5)
    isolation_px: float = 6.0
    match_radius: float = 1.0
    max_stars: int = 512


def _score(stars, truth, true_cols, est_cols, p: ColumnBiasSweep) -> dict[str, float]:
    """Residual bias, σ_bkg, detections, false detections and bright-star centroid errors,
    pooled over frames."""
    dx, dy, n_det, n_false, sig = [], [], 0, 0, []
    for f, (x, y, v) in enumerate(truth):
        m = np.asarray(stars.mask[f])
        ours = np.c_[np.asarray(stars.x[f])[m], np.asarray(stars.y[f])[m]]
        sig.append(float(stars.background.std[f]))
        if len(ours) == 0:
            continue
        tree = cKDTree(np.c_[x, y])
        d, j = tree.query(ours)
        isolated = tree.query(np.c_[x, y], k=2)[0][:, 1] > p.isolation_px
        hit = d <= p.match_radius
        n_det += int(np.unique(j[hit]).size)
        n_false += int(np.sum(~hit))
        bright = hit & (v[j] >= p.v_centroid[0]) & (v[j] <= p.v_centroid[1]) & isolated[j]
        dx.append(ours[bright, 0] - x[j[bright]])
        dy.append(ours[bright, 1] - y[j[bright]])
    dx, dy = np.concatenate(dx or [np.zeros(0)]), np.concatenate(dy or [np.zeros(0)])
    if est_cols is None:
        resid = -true_cols
    else:
        resid = est_cols - true_cols
    resid = resid - resid.mean(axis=-1, keepdims=True)
    rms = lambda a: float(np.sqrt(np.mean(a**2))) if a.size else float("nan")  # noqa: E731
    return dict(
        residual_bias_adu=rms(resid),
        sigma_bkg_adu=float(np.mean(sig)),
        detected_per_frame=n_det / len(truth),
        false_per_frame=n_false / len(truth),
        centroid_rms_x_px=rms(dx),
        centroid_rms_y_px=rms(dy),
        n_bright=float(dx.size),
    )


def run_column_bias_sweep(p: ColumnBiasSweep, seed: int) -> RunResult:
    cam = _camera(p.nx, p.column_fpn_e, p.dark_log_sigma, p.pixel_fpn_e, p.adc_nonlinearity_adu)
    state = sensor_state(cam, jax.random.PRNGKey(seed))
    frames, truth = _frames(cam, state, seed, p.n_frames, p.n_stars, p.v_range, p.count_slope)
    true_cols = np.asarray(state.column_e[0]) / cam.electrons_per_adu
    extract = lambda im: extract_stars(im, max_stars=p.max_stars)  # noqa: E731
    rows = []
    base = _score(extract(frames), truth, true_cols, None, p)
    rows.append(dict(method="none", n_sample=0, n_reject=0, **base))
    oracle = _score(extract(frames - true_cols[None, None, :]), truth, true_cols, true_cols, p)
    rows.append(dict(method="true offsets", n_sample=0, n_reject=0, **oracle))
    for ns in p.n_samples:
        for nr in p.n_rejects:
            if nr >= ns or ns > p.nx:
                continue
            fixed = correct_column_bias(frames, ns, nr, rows=p.row_pass, return_bias=True)
            est = np.asarray(fixed.column_bias)
            s = _score(extract(fixed.image), truth, true_cols, est, p)
            rows.append(dict(method="§6.2", n_sample=ns, n_reject=nr, **s))
    q = {}
    for name, r in (("no correction", base), ("true offsets removed", oracle)):
        q[f"{name}: sigma_bkg [ADU]"] = r["sigma_bkg_adu"]
        q[f"{name}: stars detected per frame"] = r["detected_per_frame"]
        q[f"{name}: centroid rms x [px]"] = r["centroid_rms_x_px"]
        q[f"{name}: centroid rms y [px]"] = r["centroid_rms_y_px"]
    thesis = [r for r in rows if (r["n_sample"], r["n_reject"]) == (136, 8)]
    for r in thesis:
        q["N=136, R=8: residual column bias [ADU rms]"] = r["residual_bias_adu"]
        q["N=136, R=8: sigma_bkg [ADU]"] = r["sigma_bkg_adu"]
        q["N=136, R=8: stars detected per frame"] = r["detected_per_frame"]
        q["N=136, R=8: centroid rms x [px]"] = r["centroid_rms_x_px"]
        q["N=136, R=8: centroid rms y [px]"] = r["centroid_rms_y_px"]
    q["column FPN, true [ADU rms]"] = float(np.std(true_cols))
    q["stars in the centroid statistics (oracle)"] = oracle["n_bright"]
    sweep = [r for r in rows if r["method"] == "§6.2"]
    if sweep:
        best = min(sweep, key=lambda r: r["residual_bias_adu"])
        q["lowest residual bias [ADU rms]"] = best["residual_bias_adu"]
        q["lowest residual bias at N_sample"] = float(best["n_sample"])
        q["lowest residual bias at N_reject"] = float(best["n_reject"])

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for nr in p.n_rejects:
        sel = [r for r in sweep if r["n_reject"] == nr]
        if not sel:
            continue
        n = [r["n_sample"] for r in sel]
        axes[0].plot(n, [r["residual_bias_adu"] for r in sel], "o-", label=f"N_reject = {nr}")
        axes[1].plot(n, [r["detected_per_frame"] for r in sel], "o-", label=f"N_reject = {nr}")
        axes[2].plot(n, [r["centroid_rms_x_px"] for r in sel], "o-", label=f"x, N_reject = {nr}")
    for ax, key in zip(
        axes, ("residual_bias_adu", "detected_per_frame", "centroid_rms_x_px"), strict=True
    ):
        ax.axhline(base[key], color="r", ls=":", label="no correction")
        ax.axhline(oracle[key], color="k", ls="--", label="true offsets removed")
        ax.set(xscale="log", xlabel="N_sample")
    if sweep:
        n = np.array(sorted({r["n_sample"] for r in sweep}), dtype=float)
        sigma_pix = float(np.std(frames[0] - true_cols[None, :]))
        axes[0].plot(n, sigma_pix / np.sqrt(n), "k:", lw=1, label="σ_pixel/√N_sample")
    axes[0].set(yscale="log", ylabel="residual column bias [ADU rms]")
    axes[1].set(ylabel="stars detected per frame")
    axes[2].axhline(oracle["centroid_rms_y_px"], color="g", ls="--", label="y, true offsets")
    axes[2].set(ylabel=f"centroid rms, V in [{p.v_centroid[0]:g}, {p.v_centroid[1]:g}] [px]")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.tight_layout()
    return RunResult(q, {"sweep": rows}, {"column_bias_sweep": fig})
