"""A simulated colour night test like the thesis' §3.6 (Cygnus, Foveon camera, Tables 3.3–3.4).

Per frame (``n_frames``, the thesis analysed 8): the Hipparcos stars around the pointing are
rendered by the Foveon camera model (``foveon_camera``: 35 mm f/1.4, 7.8 µm, 2652 × 1768 × 3,
400 ms) at the nominal attitude jittered by a few pixels (the sky drifted between the real
exposures), then processed as in §3.6.2–3.6.5:

1. the device's mean dark frame is subtracted (the thesis averaged ~200 dark frames: b_ij and
   c_ij of Eq. B.12), and the frame is scaled × 16 to "16 bits per pixel" (§3.6.5);
2. each plane on its own (§3.6.3): column then row bias (§6.2), background from the 32 × 34
   sample grid less the 64 brightest, clusters of ≥ 3 and ≤ 200 lit pixels above μ + 5σ,
   centre-of-mass centroids (Eq. 3.3–3.7) and m_obs = −2.5 log10(B / B_ref) (Eq. 3.8);
3. B_ref per plane: the ×16 digital units of the total signal of a Vega-like star (V = 0.03,
   B − V = 0, as a black body) — Vega would measure 0.03 if its whole light were summed
   (§3.6.5); clusters hold only part of it, which shows up as the faint-star bias of §3.6.7;
4. the named stars are matched to the nearest cluster within ``match_radius_px`` of their
   projected position, and Table 3.3 (cluster sizes, inter-band centroid differences along x)
   and Table 3.4 (mean magnitudes, their σ and the σ of the colour indices) are computed over
   the frames in which a star was found in all three planes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..catalog import StarTable
from .camera import Camera
from .fixed_pattern import sensor_state
from .processing import extract_stars
from .rendering import StarField, project, render, star_electrons

DIGITAL_UNIT_SCALE = 16.0  # 12-bit frames scaled to 16 bits (§3.6.5)
PAIRS = ((0, 1), (0, 2), (1, 2))  # b−g, b−r, g−r


def _small_rotation(ax: float, ay: float) -> np.ndarray:
    """Rotation by small angles about the tracker x and y axes [rad]."""
    cx, sx, cy, sy = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return ry @ rx


@dataclass(frozen=True)
class NightTestResult:
    """Per named star (``names``, rows) and plane (``planes``, columns), over the frames.

    Attributes:
        v_mag, b_mag, i_mag: catalogue V, B = V + (B−V), I = V − (V−I) [mag].
        found: frames in which the star was found in all planes, ``(n,)``.
        n_pixels: cluster sizes, ``(n, n_frames, P)`` (NaN where not found).
        x, magnitude: centroids x [px] and m_obs [mag], same shape.
        captured: the cluster's share of the star's whole signal in that frame (its mean total
            with that frame's extinction, PRNU mean 1), same shape (§3.6.7's light capture).
        b_ref: B_ref per plane [16-bit digital units].
        background_sigma: mean σ_bkg per plane [16-bit digital units].
    """

    names: tuple[str, ...]
    planes: tuple[str, ...]
    v_mag: np.ndarray
    b_mag: np.ndarray
    i_mag: np.ndarray
    found: np.ndarray
    n_pixels: np.ndarray
    x: np.ndarray
    magnitude: np.ndarray
    captured: np.ndarray
    b_ref: np.ndarray
    background_sigma: np.ndarray

    def table_3_3(self) -> list[dict]:
        """Mean and sample std of cluster sizes per plane; mean and std of x_c,a − x_c,b for
        b−g, b−r, g−r."""
        rows = []
        for k, name in enumerate(self.names):
            row = dict(star=name, V=float(self.v_mag[k]), frames=int(self.found[k]))
            for p, plane in enumerate(self.planes):
                row[f"n_{plane} mean"] = _mean(self.n_pixels[k, :, p])
                row[f"n_{plane} sd"] = _sd(self.n_pixels[k, :, p])
            for i, j in PAIRS:
                d = self.x[k, :, i] - self.x[k, :, j]
                tag = f"{self.planes[i]}-{self.planes[j]}"
                row[f"dx {tag} mean"], row[f"dx {tag} sd"] = _mean(d), _sd(d)
            rows.append(row)
        return rows

    def table_3_4(self) -> list[dict]:
        """Catalogue B, V, I; mean instrumental b, g, r; their σ; σ of b−r, b−g, g−r."""
        rows = []
        for k, name in enumerate(self.names):
            row = dict(
                star=name, B=float(self.b_mag[k]), V=float(self.v_mag[k]), I=float(self.i_mag[k])
            )
            for p, plane in enumerate(self.planes):
                row[plane] = _mean(self.magnitude[k, :, p])
                row[f"sigma_{plane}"] = _sd(self.magnitude[k, :, p])
            for i, j in ((0, 2), (0, 1), (1, 2)):  # Table 3.4 order: b−r, b−g, g−r
                ci = self.magnitude[k, :, i] - self.magnitude[k, :, j]
                row[f"sigma_{self.planes[i]}-{self.planes[j]}"] = _sd(ci)
            rows.append(row)
        return rows

    def light_captured(self) -> dict[str, float]:
        """§3.6.7: each star's mean captured share over planes and frames found."""
        return {name: _mean(self.captured[k]) for k, name in enumerate(self.names)}


def _mean(a) -> float:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else math.nan


def _sd(a) -> float:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.std(ddof=1)) if a.size >= 2 else math.nan


def total_signal(camera: Camera, v_mag, temperature) -> np.ndarray:
    """DIGITAL_UNIT_SCALE × the mean total signal [ADU] of stars of V ``(n,)`` and temperature
    ``(n,)`` [K] (PRNU mean 1, no saturation): ``(n, P)`` [16-bit digital units]."""
    e = np.asarray(star_electrons(camera, jnp.asarray(v_mag), jnp.asarray(temperature)))
    return DIGITAL_UNIT_SCALE * e.T / camera.electrons_per_adu


def vega_b_ref(camera: Camera, vega_v: float = 0.03, vega_bv: float = 0.0) -> np.ndarray:
    """B_ref per plane [16-bit digital units]: the total signal of a black body with Vega's V
    and B−V."""
    from photometry import temperature_from_colour

    t = temperature_from_colour(jnp.asarray([vega_bv]), "B", "V")
    return total_signal(camera, [vega_v], t)[0]


def night_test(
    camera: Camera,
    table: StarTable,
    named: dict[str, int],
    attitude: np.ndarray,
    key: jax.Array,
    *,
    n_frames: int = 8,
    magnitude_limit: float = 8.0,
    jitter_px: float = 5.0,
    match_radius_px: float = 3.0,
    bias: tuple[int, int] | None = (136, 8),
    extinction_sigma_mag: float = 0.0,
    max_stars: int = 2048,
    max_lit_pixels: int = 400_000,
) -> NightTestResult:
    """Render, process and match ``n_frames`` frames (see the module docstring).

    Args:
        camera: the night-test camera (``foveon_camera``, possibly a sub-frame).
        table: the catalogue (Hipparcos-2).
        named: star name → catalogue id (HIP) of the stars to tabulate.
        attitude: nominal attitude (``attitude.pointing_attitude``).
        key: randomness (device pattern, jitter, noise).
        n_frames: frames (thesis: 8). magnitude_limit: faintest catalogue V rendered.
        jitter_px: per-frame pointing jitter, uniform ±jitter_px along x and y [px].
        match_radius_px: match radius of a named star to a cluster [px].
        bias: (N_sample, N_reject) for the column/row bias correction, or None.
        extinction_sigma_mag: grey (all planes alike) transparency changes, an independent
            N(0, σ²) magnitude offset per star and frame — the thesis' explanation of its
            large magnitude σ (cirrus and contrails, §3.6.7); 0: a clear sky.
    """
    if n_frames < 2:
        raise ValueError("n_frames must be >= 2 (sample standard deviations)")
    field = StarField.from_table(
        table,
        magnitude_limit=magnitude_limit,
        camera=camera,
        attitude=attitude,
        margin_px=4 * camera.stamp,
    )
    ids = np.asarray(field.ids)
    names = tuple(named)
    rows = []
    for name in names:
        hit = np.flatnonzero(ids == named[name])
        if hit.size != 1:
            raise ValueError(f"{name} (id {named[name]}) is not in the rendered field")
        rows.append(int(hit[0]))
    rows = np.asarray(rows)
    cat = np.flatnonzero(np.isin(np.asarray(table.ids), [named[n] for n in names]))
    order = [int(np.flatnonzero(np.asarray(table.ids)[cat] == named[n])[0]) for n in names]
    cat = cat[order]
    v = np.asarray(table.magnitude("V"))[cat]
    bmag = v + np.asarray(table.colour("B", "V"))[cat]
    imag = v - np.asarray(table.colour("V", "I"))[cat]

    k_dev, k_jit, k_frames, k_ext = jax.random.split(key, 4)
    ext = extinction_sigma_mag * np.asarray(
        jax.random.normal(k_ext, (n_frames, field.v_mag.shape[0]))
    )
    state = sensor_state(camera, k_dev)
    epa = camera.electrons_per_adu
    dark = (
        camera.adc_bias_adu
        + (state.dark_e_s * camera.exposure_s + state.offset_e + state.column_e[:, None, :]) / epa
    )
    b_ref = vega_b_ref(camera)
    whole = total_signal(camera, field.v_mag[rows], field.temperature[rows])  # no extinction
    p = camera.n_planes
    jit = np.asarray(jax.random.uniform(k_jit, (n_frames, 2), minval=-1, maxval=1)) * jitter_px
    shape = (len(names), n_frames, p)
    n_pix, xs, mags, captured = (np.full(shape, np.nan) for _ in range(4))
    sig = np.zeros((n_frames, p))
    for f, k in enumerate(jax.random.split(k_frames, n_frames)):
        a = (
            _small_rotation(-jit[f, 1] * camera.pixel_angle_rad, jit[f, 0] * camera.pixel_angle_rad)
            @ attitude
        )
        seen = StarField(
            field.vectors, field.v_mag + ext[f], field.temperature, field.mask, field.ids
        )
        frame, _ = render(camera, seen, jnp.asarray(a), k, state)
        img = (frame.adu - dark) * DIGITAL_UNIT_SCALE
        tx, ty, _ = (np.asarray(q) for q in project(camera, field.vectors[rows], jnp.asarray(a)))
        stars = extract_stars(img, max_stars=max_stars, max_lit_pixels=max_lit_pixels, bias=bias)
        sig[f] = np.asarray(stars.background.std)
        sx, sy, sm = (np.asarray(q) for q in (stars.x, stars.y, stars.mask))
        dimmed = whole * 10 ** (-0.4 * ext[f, rows])[:, None]  # this frame's whole signal
        for q in range(p):
            d2 = (sx[q][None] - tx[:, None]) ** 2 + (sy[q][None] - ty[:, None]) ** 2
            d2 = np.where(sm[q][None], d2, np.inf)
            best = np.argmin(d2, axis=1)
            ok = d2[np.arange(len(rows)), best] <= match_radius_px**2
            n_pix[ok, f, q] = np.asarray(stars.n_pixels[q])[best[ok]]
            xs[ok, f, q] = sx[q][best[ok]]
            bright = np.asarray(stars.brightness[q])[best[ok]]
            with np.errstate(invalid="ignore", divide="ignore"):
                mags[ok, f, q] = -2.5 * np.log10(bright / b_ref[q])  # Eq. 3.8
            captured[ok, f, q] = bright / dimmed[ok, q]
    all_planes = np.all(np.isfinite(xs), axis=2)
    for arr in (n_pix, xs, mags, captured):
        arr[~all_planes] = np.nan
    return NightTestResult(
        names,
        camera.planes,
        v,
        bmag,
        imag,
        all_planes.sum(axis=1),
        n_pix,
        xs,
        mags,
        captured,
        b_ref,
        sig.mean(axis=0),
    )
