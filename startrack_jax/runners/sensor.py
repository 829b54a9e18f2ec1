"""Runners for the image-level simulation: Figs 4.6–4.9 measured on rendered STAR-1000 frames,
and the §3.6 colour night test (Tables 3.3–3.4) on rendered Foveon frames."""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import matplotlib.pyplot as plt
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.attitude import pointing_attitude
from startrack_jax.catalog import load_hipparcos2
from startrack_jax.sensor.camera import foveon_camera
from startrack_jax.sensor.curves import ANALYTIC_ANCHOR_MAGX, CurveSimulation, image_curves
from startrack_jax.sensor.night_test import night_test

from ..results import RunResult


@dataclass(frozen=True)
class ImageObservationModel:
    """Figs 4.6–4.9 from images: the curves measured on rendered §4.4 frames
    (``startrack_jax.sensor.curves``), their detection anchors beside the analytic model's
    (§5.4.2), and the observation simulator run with them on Hipparcos-2 scenes.

    Attributes:
        simulation: the image Monte Carlo's settings (TOML table ``[params.simulation]``;
            a ``[quick.simulation]`` table replaces it whole, unset keys at their defaults).
        n_scenes: simulator scenes with the image curves (0: skip).
        m_offset, resolution, fov_deg, catalogue_limit: simulator settings (§5.4.2).
    """

    simulation: CurveSimulation = CurveSimulation()
    n_scenes: int = 20000
    m_offset: float = -0.42
    resolution: int = 1024
    fov_deg: float = 25.457
    catalogue_limit: float = 7.0


def run_image_observation_model(p: ImageObservationModel, seed: int) -> RunResult:
    sim = p.simulation
    measured = image_curves(sim, seed)
    curves = measured.observation_curves()
    analytic = ob.analytic_curves()
    q: dict[str, float] = {"B_ref of the 3x3 window, V = 0 [ADU]": measured.b_ref_adu}
    for frac, magx_analytic in ANALYTIC_ANCHOR_MAGX.items():
        ours = measured.magx_at_detection(frac)
        q[f"V at {frac:.0%} detection (m_offset {p.m_offset:g})"] = ours + p.m_offset
        q[f"magx at {frac:.0%} detection, image minus analytic"] = ours - magx_analytic
    for m in (2.0, 4.0, 4.886):
        i = int(np.argmin(np.abs(measured.magx - m)))
        q[f"centroid sigma at magx {measured.magx[i]:g} [px] (floor incl.)"] = float(
            np.hypot(measured.centroid_rms_px[i], sim.centroid_floor_px)
        )
        q[f"magnitude bias at magx {measured.magx[i]:g}"] = float(measured.magnitude_bias[i])
    q["magnitude bias at magx -1 (saturation)"] = float(measured.magnitude_bias[0])
    if p.n_scenes > 0:
        hip = load_hipparcos2()
        cat = hip.select(hip.magnitude("V") <= p.catalogue_limit)
        cfg = ob.ObservationConfig(
            fov_deg=p.fov_deg, resolution=p.resolution, m_offset=p.m_offset, curves=curves
        )
        scenes, truth = ob.simulate(
            ob.build_sky_index(cat, cfg), cfg, jax.random.PRNGKey(seed), p.n_scenes
        )
        n_obs = np.asarray(scenes.mask).sum(axis=1)
        q["mean stars per scene (image curves)"] = float(n_obs.mean())
        q["fraction of scenes with >= 3 stars (image curves)"] = float(np.mean(n_obs >= 3))
        q["fraction of scenes with >= 4 stars (image curves)"] = float(np.mean(n_obs >= 4))
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    grid = np.asarray(curves.magx)
    a_p, a_c, a_m, a_b = (np.asarray(x) for x in analytic.at(grid))
    i_p, i_c, i_m, i_b = (np.asarray(x) for x in curves.at(grid))
    panels = [
        (axes[0, 0], a_c, i_c, "per-axis centroid σ [px] (Fig. 4.6)"),
        (axes[0, 1], a_m, i_m, "magnitude σ [mag] (Fig. 4.7)"),
        (axes[1, 0], a_b, i_b, "observed − catalogued magnitude (Fig. 4.8)"),
        (axes[1, 1], a_p, i_p, "detection probability (Fig. 4.9)"),
    ]
    for ax, a, i, label in panels:
        ax.plot(grid, a, "--", label="analytic stand-in")
        ax.plot(grid, i, label="measured on rendered frames")
        ax.set(xlabel="magx = m_cat − m_offset", ylabel=label)
    axes[1, 1].errorbar(
        measured.magx, measured.detection, measured.detection_se, fmt=".", color="C1"
    )
    axes[0, 0].set_yscale("log")
    axes[0, 1].set_yscale("log")
    axes[0, 0].legend()
    fig.tight_layout()
    return RunResult(q, {"image_curves": measured.rows()}, {"figs_4_6_to_4_9_images": fig})


@dataclass(frozen=True)
class NightTest:
    """§3.6 night test simulated: Tables 3.3–3.4 from rendered Foveon frames of Cygnus.

    Attributes:
        stars: names of the tabulated stars; hip: their Hipparcos numbers (same order).
        ra_deg, dec_deg, roll_deg: pointing (boresight) [deg].
        nx, ny: frame size [px] (2652 × 1768 in the thesis; smaller = a centred sub-frame).
        n_frames: frames analysed (thesis: 8). magnitude_limit: faintest V rendered.
        psf_sigma_px: b, g, r PSF σ [px] (assumed: manual focus). sky_e_s: sky per pixel
            [e⁻/s] per plane (light pollution, assumed). efficiency: Foveon collection
            efficiency (assumed).
        extinction_sigma_mag: grey transparency jitter per star and frame [mag].
        jitter_px: pointing jitter between frames [px]. match_radius_px: match radius [px].
        n_sample, n_reject: column/row bias correction (§6.2, 136 and 8 in §6.3).
    """

    stars: tuple[str, ...] = ()
    hip: tuple[int, ...] = ()
    ra_deg: float = 305.3
    dec_deg: float = 40.6
    roll_deg: float = 0.0
    nx: int = 2652
    ny: int = 1768
    n_frames: int = 8
    magnitude_limit: float = 8.0
    psf_sigma_px: tuple[float, ...] = (1.6, 1.7, 1.8)
    sky_e_s: tuple[float, ...] = (6000.0, 9000.0, 9000.0)
    efficiency: float = 0.5
    extinction_sigma_mag: float = 0.0
    jitter_px: float = 5.0
    match_radius_px: float = 3.0
    n_sample: int = 136
    n_reject: int = 8


def run_night_test(p: NightTest, seed: int) -> RunResult:
    if len(p.stars) != len(p.hip) or not p.stars:
        raise ValueError("stars and hip must be non-empty and of the same length")
    camera = foveon_camera(
        nx=p.nx, ny=p.ny, psf_sigma_px=p.psf_sigma_px, sky_e_s=p.sky_e_s, efficiency=p.efficiency
    )
    res = night_test(
        camera,
        load_hipparcos2(),
        dict(zip(p.stars, p.hip, strict=True)),
        pointing_attitude(p.ra_deg, p.dec_deg, p.roll_deg),
        jax.random.PRNGKey(seed),
        n_frames=p.n_frames,
        magnitude_limit=p.magnitude_limit,
        jitter_px=p.jitter_px,
        match_radius_px=p.match_radius_px,
        bias=(p.n_sample, p.n_reject),
        extinction_sigma_mag=p.extinction_sigma_mag,
    )
    t33, t34 = res.table_3_3(), res.table_3_4()
    q: dict[str, float] = {}
    for plane, b, s in zip(res.planes, res.b_ref, res.background_sigma, strict=True):
        q[f"B_ref {plane} [16-bit DU]"] = float(b)
        q[f"sigma_bkg {plane} [16-bit DU]"] = float(s)
    for row in t33:
        q[f"{row['star']} frames found"] = float(row["frames"])
        for k, v in row.items():
            if k not in ("star", "V", "frames"):
                q[f"{row['star']} {k}"] = v
    for row in t34:
        for k, v in row.items():
            if k in ("b", "g", "r") or k.startswith("sigma_"):
                q[f"{row['star']} {k}"] = v
        q[f"{row['star']} catalogue V"] = row["V"]
    for name, share in res.light_captured().items():
        q[f"{name} light captured in the cluster"] = share
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    v = res.v_mag
    for i, plane in enumerate(res.planes):
        axes[0].plot(v, [r[f"n_{plane} mean"] for r in t33], "o-", label=plane)
        axes[1].plot(v, [r[plane] - r["V"] for r in t34], "o-", label=plane)
    axes[0].set(xlabel="V", ylabel="pixels in the cluster (Table 3.3)", yscale="log")
    axes[1].set(xlabel="V", ylabel="instrumental − V [mag] (Table 3.4)")
    axes[0].legend()
    fig.tight_layout()
    return RunResult(
        {k: float(x) if x is not None else math.nan for k, x in q.items()},
        {"table_3_3": t33, "table_3_4": t34},
        {"night_test": fig},
    )
