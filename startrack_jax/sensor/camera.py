"""Camera models for the pixel-level image simulation (thesis §4.4, §3.6.2, app. B.2).

A ``Camera`` is the configuration of geometry, optics, PSF, detector noise and an ADC, plus one
small array, the photometric response table (photo-electrons per second per m² of aperture for
a V = 0 star, versus black-body temperature, per image plane). Only what fixes shapes or code
paths is static (pixel counts, planes, stamp, ADC bits, spectral model); every continuous
parameter is a float64 scalar leaf, traced by the jit-compiled renderers, so a sweep of exposure,
read noise, focal length or any other value compiles once. Everything a frame
needs that is *random but fixed* for a device (dark-current map, pixel and column offsets, PRNU,
ADC non-linearity table) lives in a ``SensorState`` drawn once from a key (``sensor_state``), so
a series of frames shares it.

Photometry (how many photo-electrons a star of magnitude V gives):

    N_e = A · τ · t · 10^(−0.4 V) · Q(T),   Q(T) = ∫ n_λ,V=0(λ; T) QE(λ) dλ        [e⁻]

where n_λ,V=0 is the photon flux density [photons s⁻¹ m⁻² m⁻¹] of a star of spectrum S scaled
to synthetic V = 0 in the Vega system of ``photometry`` (Bessell V passband, CALSPEC Vega,
m_Vega,V = 0.03; Eq. 7.3–7.8, C.2–C.4). ``spectral_model = "sun"`` (the §4.4 assumption: every
star has the Sun's spectrum, CALSPEC sun_reference_stis_001) makes Q independent of T;
``"blackbody"`` uses a Planck spectrum of the star's temperature (Eq. 7.2, 7.11), from B−V
(§7.2.5). The fill factor is not in Q: it enters through the pixel's active area in the PSF
integral (``render``).

Units: SI inside (m, s, m², e⁻), pixel coordinates in pixels, ADC levels in ADU.
"""

from __future__ import annotations

import math
from functools import cache

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from photometry import photometric_system, reference_spectrum, spectrum_magnitudes
from photometry.constants import NANOMETRE, PLANCK, SPEED_OF_LIGHT
from photometry.foveon import DEFAULT_BOUNDARIES_UM, FOVEON_BANDS, layer_quantum_efficiency
from photometry.planck import photon_exitance
from photometry.synthetic import system_magnitudes

# Temperature grid of the response table: y = 1e4 K / T, 2000 K … 50000 K (B−V ≈ −0.3 … 2.7).
Y_GRID = np.linspace(0.2, 5.0, 97)
WAVELENGTH_GRID_M = np.arange(300.0, 1100.0 + 0.25, 0.5) * NANOMETRE  # response integrals
SUN_TEMPERATURE_K = 5772.0  # IAU 2015 nominal T_eff: the default for stars without a colour


def _traced_scalar(value):
    """A Python or numpy real number becomes a float64 numpy scalar (still a ``float``, so host
    arithmetic and ``math`` work), which ``eqx.filter_jit`` traces instead of baking in; arrays
    and tracers pass unchanged (a Camera built inside a traced function keeps its tracers)."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return np.float64(value)
    return value


class Camera(eqx.Module):
    """A star camera: pinhole optics (boresight = +z of the tracker frame), a Gaussian PSF, a
    pixel array with a centred square active area, detector noise (Eq. B.7–B.12) and an ADC.

    Pixel convention: pixel (row i, column j) covers [j − ½, j + ½] × [i − ½, i + ½] in pixel
    coordinates (x along a row = column index, y = row index; centre of pixel = integer index,
    as in numpy); the optical axis is at ((nx − 1)/2, (ny − 1)/2). ``observe.to_pixels`` puts
    the origin at the array's corner instead: its x = ours + ½.

    Attributes:
        nx, ny: pixels per row and per column.
        planes: image-plane names (one for a monochrome sensor; ``("b", "g", "r")`` Foveon).
        stamp: side [px] of the square stamp each star is rendered into (odd).
        adc_bits: ADC resolution [bits].
        spectral_model: "sun" (every star has the solar spectrum, §4.4) or "blackbody".
        pitch_m: pixel pitch [m]. focal_length_m: focal length [m].
        psf_sigma_px: per-axis Gaussian PSF σ [px], one per plane, shape ``(P,)``.
        fill_factor: active fraction of the pixel area (a centred square of side √fill·pitch).
        aperture_m2: optics entrance-pupil area [m²]. transmittance: optics transmittance.
        exposure_s: integration time [s].
        dark_current_e_s: mean dark current per pixel [e⁻/s] (c_ij of Eq. B.12, mean).
        dark_log_sigma: σ of ln(dark current) across pixels (log-normal, hot pixels = its tail).
        read_noise_e: temporal read noise [e⁻ rms]. pixel_fpn_e: pixel offset FPN [e⁻ rms]
            (b_ij). column_fpn_e: column-amplifier offset FPN [e⁻ rms] (ch. 6).
        prnu: photo-response non-uniformity, σ of the gain a_ij (relative, Eq. B.12).
        full_well_e: pixel full well [e⁻] (hard clip). pixel_nonlinearity: relative response
            deficit at full well, quadratic (N → N − β N²/FW).
        sky_e_s: diffuse sky background per pixel [photo-e⁻/s], shape ``(P,)``.
        adc_range_v: ADC input range [V]. adc_bias_adu: dark level [ADU].
        conversion_gain_v_e: [V/e⁻]. adc_nonlinearity_adu: σ of the ADC transfer error [ADU]
            (a fixed random offset per output code, drawn in ``SensorState``).
        log10_rate_v0: log10 Q(T) [e⁻ s⁻¹ m⁻²] for a V = 0 star on ``Y_GRID`` (y = 1e4 K/T),
            shape ``(P, 97)``; QE (spectral) folded in, not A, τ, t or the fill factor.
    """

    nx: int = eqx.field(static=True)
    ny: int = eqx.field(static=True)
    planes: tuple[str, ...] = eqx.field(static=True)
    stamp: int = eqx.field(static=True)
    adc_bits: int = eqx.field(static=True)
    spectral_model: str = eqx.field(static=True)
    pitch_m: float = eqx.field(converter=_traced_scalar)
    focal_length_m: float = eqx.field(converter=_traced_scalar)
    psf_sigma_px: Float[Array, " P"]
    fill_factor: float = eqx.field(converter=_traced_scalar)
    aperture_m2: float = eqx.field(converter=_traced_scalar)
    transmittance: float = eqx.field(converter=_traced_scalar)
    exposure_s: float = eqx.field(converter=_traced_scalar)
    dark_current_e_s: float = eqx.field(converter=_traced_scalar)
    dark_log_sigma: float = eqx.field(converter=_traced_scalar)
    read_noise_e: float = eqx.field(converter=_traced_scalar)
    pixel_fpn_e: float = eqx.field(converter=_traced_scalar)
    column_fpn_e: float = eqx.field(converter=_traced_scalar)
    prnu: float = eqx.field(converter=_traced_scalar)
    full_well_e: float = eqx.field(converter=_traced_scalar)
    pixel_nonlinearity: float = eqx.field(converter=_traced_scalar)
    sky_e_s: Float[Array, " P"]
    adc_range_v: float = eqx.field(converter=_traced_scalar)
    adc_bias_adu: float = eqx.field(converter=_traced_scalar)
    conversion_gain_v_e: float = eqx.field(converter=_traced_scalar)
    adc_nonlinearity_adu: float = eqx.field(converter=_traced_scalar)
    log10_rate_v0: Float[Array, "P K"]

    def __check_init__(self) -> None:
        def need(ok: bool | np.bool_, msg: str) -> None:
            if not ok:
                raise ValueError(msg)

        need(
            self.stamp >= 3 and self.stamp % 2 == 1, f"stamp must be odd and >= 3, got {self.stamp}"
        )
        need(
            self.nx >= self.stamp and self.ny >= self.stamp,
            f"the frame ({self.nx} x {self.ny}) must be at least one stamp ({self.stamp})",
        )
        need(len(self.planes) >= 1, "a camera needs at least one plane")
        need(1 <= self.adc_bits <= 24, f"adc_bits must be in 1..24, got {self.adc_bits}")
        need(
            self.spectral_model in ("sun", "blackbody"),
            f"spectral_model must be 'sun' or 'blackbody', not {self.spectral_model!r}",
        )
        for name in (
            "pitch_m",
            "focal_length_m",
            "aperture_m2",
            "exposure_s",
            "full_well_e",
            "adc_range_v",
            "conversion_gain_v_e",
        ):
            v = getattr(self, name)
            need(
                isinstance(v, (int, float)) and v > 0 and math.isfinite(v),
                f"{name} must be positive and finite, got {v}",
            )
        for name in (
            "dark_current_e_s",
            "dark_log_sigma",
            "read_noise_e",
            "pixel_fpn_e",
            "column_fpn_e",
            "prnu",
            "pixel_nonlinearity",
            "adc_nonlinearity_adu",
            "adc_bias_adu",
        ):
            v = getattr(self, name)
            need(
                isinstance(v, (int, float)) and v >= 0 and math.isfinite(v),
                f"{name} must be non-negative and finite, got {v}",
            )
        need(0 < self.fill_factor <= 1, f"fill_factor must be in (0, 1], got {self.fill_factor}")
        need(
            0 < self.transmittance <= 1,
            f"transmittance must be in (0, 1], got {self.transmittance}",
        )
        need(self.pixel_nonlinearity < 0.5, "pixel_nonlinearity must be < 0.5")
        p = len(self.planes)
        need(
            np.shape(self.psf_sigma_px) == (p,) and bool(np.all(np.asarray(self.psf_sigma_px) > 0)),
            f"psf_sigma_px must be {p} positive values",
        )
        need(
            np.shape(self.sky_e_s) == (p,) and bool(np.all(np.asarray(self.sky_e_s) >= 0)),
            f"sky_e_s must be {p} non-negative values",
        )
        need(np.shape(self.log10_rate_v0) == (p, Y_GRID.size), "log10_rate_v0 has a bad shape")

    @property
    def n_planes(self) -> int:
        return len(self.planes)

    @property
    def adu_per_volt(self) -> float | Array:
        """ADC levels per volt: 2^bits / range."""
        return 2.0**self.adc_bits / self.adc_range_v

    @property
    def electrons_per_adu(self) -> float | Array:
        """Photo-electrons per ADU: 1 / (conversion gain · ADU per volt) (171.3 for §4.4)."""
        return 1.0 / (self.conversion_gain_v_e * self.adu_per_volt)

    @property
    def adc_max(self) -> int:
        return 2**self.adc_bits - 1

    @property
    def pixel_angle_rad(self) -> float | Array:
        """Angle subtended by the central pixel [rad]."""
        return self.pitch_m / self.focal_length_m

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Full field of view along x and y [deg]."""
        f = self.focal_length_m
        return tuple(
            2 * math.degrees(math.atan(n * self.pitch_m / 2 / f)) for n in (self.nx, self.ny)
        )

    def electrons_v0(
        self, temperature: Float[ArrayLike, "..."] | float = SUN_TEMPERATURE_K
    ) -> Float[Array, "... P"]:
        """Photo-electrons per exposure for a V = 0 star (before fill factor and PSF) [e⁻],
        per plane: A · τ · t · Q(T). Differentiable in ``temperature`` [K]."""
        y = 1e4 / jnp.asarray(temperature, dtype=float)
        logq = jax.vmap(lambda row: jnp.interp(y, jnp.asarray(Y_GRID), row), out_axes=-1)(
            self.log10_rate_v0
        )
        return self.aperture_m2 * self.transmittance * self.exposure_s * 10.0**logq


# --- photometric response tables --------------------------------------------------------------


@cache
def _v_system():
    return photometric_system(("V",))


def _solar_v0_photon_density() -> tuple[np.ndarray, np.ndarray]:
    """(λ [m], photon flux density [photons s⁻¹ m⁻² m⁻¹]) of the CALSPEC Sun scaled to V = 0."""
    sun = reference_spectrum("sun")
    m_v = float(spectrum_magnitudes(sun, ("V",))[0])
    wl = WAVELENGTH_GRID_M
    e = np.interp(wl, np.asarray(sun.wavelength), np.asarray(sun.flux))  # W m⁻² m⁻¹
    return wl, e * 10.0 ** (0.4 * m_v) * wl / (PLANCK * SPEED_OF_LIGHT)


def response_table(qe: np.ndarray, spectral_model: str) -> np.ndarray:
    """log10 Q(T) [e⁻ s⁻¹ m⁻²] for a V = 0 star on ``Y_GRID``, one row per plane.

    Args:
        qe: quantum efficiency (optics spectral window folded in) on ``WAVELENGTH_GRID_M``,
            shape ``(P, n_wavelengths)``.
        spectral_model: "sun" (constant in T) or "blackbody".
    """
    wl = WAVELENGTH_GRID_M
    qe = np.atleast_2d(np.asarray(qe, dtype=float))
    if qe.shape[1] != wl.size:
        raise ValueError("qe must be sampled on WAVELENGTH_GRID_M")
    if spectral_model == "sun":
        _, n = _solar_v0_photon_density()
        q = np.trapezoid(n[None, :] * qe, wl, axis=1)
        return np.repeat(np.log10(q)[:, None], Y_GRID.size, axis=1)
    if spectral_model != "blackbody":
        raise ValueError(f"unknown spectral_model {spectral_model!r}")
    t = 1e4 / Y_GRID
    m_bb_v = np.asarray(system_magnitudes(_v_system(), jnp.asarray(t)))[:, 0]  # Eq. 7.5–7.6
    n_surface = np.asarray(photon_exitance(jnp.asarray(wl)[None, :], jnp.asarray(t)[:, None]))
    q = np.trapezoid(n_surface[:, None, :] * qe[None, :, :], wl, axis=2)  # (K, P)
    # scale the surface flux to V = 0: × 10^(0.4 m_BB,V(T)) (Eq. 7.5–7.6 inverted)
    return (np.log10(q) + 0.4 * m_bb_v[:, None]).T


def flat_qe(qe: float, window_nm: tuple[float, float] = (400.0, 1000.0)) -> np.ndarray:
    """A flat QE ``qe`` on ``window_nm`` (zero outside), on ``WAVELENGTH_GRID_M``, ``(1, n)``."""
    wl = WAVELENGTH_GRID_M / NANOMETRE
    return np.where((wl >= window_nm[0]) & (wl <= window_nm[1]), qe, 0.0)[None, :]


def foveon_qe(
    efficiency: float = 0.5,
    boundaries_um=DEFAULT_BOUNDARIES_UM,
    window_nm: tuple[float, float] = (400.0, 1000.0),
) -> np.ndarray:
    """QE of the Foveon F13 b, g, r layers (``photometry.foveon``, §3.6.6) with collection
    ``efficiency`` and the thesis' flat 400–1000 nm optics window, ``(3, n)``."""
    wl = WAVELENGTH_GRID_M
    qe = np.asarray(layer_quantum_efficiency(jnp.asarray(wl), boundaries_um, efficiency)).T
    lam = wl / NANOMETRE
    return qe * ((lam >= window_nm[0]) & (lam <= window_nm[1]))[None, :]


# --- the two thesis cameras -----------------------------------------------------------------

# Column FPN of the ch. 6 night image (Fig. 6.1): σ 2.234050 ADU before and 1.738915 ADU after
# column-bias correction; if the correction removed the column component only, that component
# is √(2.234050² − 1.738915²) = 1.40 ADU ≈ 240 e⁻ at the §4.4 ADC scale (171.3 e⁻/ADU).
CH6_COLUMN_FPN_ADU = math.sqrt(2.234050**2 - 1.738915**2)


def star1000_camera(
    *,
    nx: int = 1024,
    ny: int = 1024,
    fov_deg: float = 25.457,
    column_fpn_e: float = 0.0,
    stamp: int = 7,
    **overrides,
) -> Camera:
    """The STAR-1000 camera behind Figs 4.6–4.9 (thesis §4.4, after Fialho 2007).

    From the thesis (§4.4): 1024 × 1024 pixels of 15 µm, PSF σ 0.4065 px per axis, fill factor
    70 % (a centred square), aperture 4.6 cm², transmittance 0.8, QE 14.38 %, 350 ms exposure,
    analog gain 1, ADC 10 bits on 2 V, bias 20.6 ADU, non-linearity 1.4 ADU (1σ), 11.4 µV/e⁻,
    dark current 3135, PRNU 1.34 % (1σ), read noise 50 e⁻, FPN 300 e⁻, solar spectrum for all
    stars.

    Assumed here (the thesis is silent):
      * field of view 25.457° (the ch. 5 FOV, §5.4.2) → focal length 34.2 mm for 15.36 mm;
      * QE flat on the STAR-1000 spectral range 400–1000 nm (datasheet), zero outside;
      * dark current: the thesis lists "3135 e⁻"; the STAR-1000 datasheet's figure is an
        average dark signal of 3135 e⁻/s at room temperature, which we adopt (1097 e⁻ per
        350 ms), log-normal across pixels (App. B.2.7, after Baer 2006; width not given) with
        σ_ln = 0.125, i.e. a DSNU of 12.5 % (≈ 137 e⁻ per frame; the datasheet's DSNU of
        ≈ 390 e⁻/s, as we recall it — the thesis' FPN of 300 e⁻ may already include it);
      * full well 135 000 e⁻ (datasheet saturation charge), linear to 1 % at 70 % of it
        (§B.2.10) → quadratic deficit β = 0.01/0.7 ≈ 0.0143 at full well;
      * column FPN 0 (not in the §4.4 list); ch. 6's night image implies ≈ 240 e⁻
        (``CH6_COLUMN_FPN_ADU``) — pass ``column_fpn_e`` for the column-bias studies;
      * no sky background (space), ADC non-linearity as a fixed random offset per code.
    """
    pitch = 15e-6
    focal = nx * pitch / 2 / math.tan(math.radians(fov_deg) / 2)
    params = dict(
        nx=nx,
        ny=ny,
        planes=("mono",),
        stamp=stamp,
        adc_bits=10,
        spectral_model="sun",
        pitch_m=pitch,
        focal_length_m=focal,
        psf_sigma_px=jnp.array([0.4065]),
        fill_factor=0.70,
        aperture_m2=4.6e-4,
        transmittance=0.80,
        exposure_s=0.350,
        dark_current_e_s=3135.0,
        dark_log_sigma=0.125,
        read_noise_e=50.0,
        pixel_fpn_e=300.0,
        column_fpn_e=column_fpn_e,
        prnu=0.0134,
        full_well_e=135_000.0,
        pixel_nonlinearity=0.01 / 0.7,
        sky_e_s=jnp.array([0.0]),
        adc_range_v=2.0,
        adc_bias_adu=20.6,
        conversion_gain_v_e=11.4e-6,
        adc_nonlinearity_adu=1.4,
    )
    qe = overrides.pop("qe", 0.1438)
    params.update(overrides)
    params["log10_rate_v0"] = jnp.asarray(response_table(flat_qe(qe), params["spectral_model"]))
    return Camera(**params)


def foveon_camera(
    *,
    nx: int = 2652,
    ny: int = 1768,
    psf_sigma_px=(1.6, 1.7, 1.8),
    efficiency: float = 0.5,
    sky_e_s=(6000.0, 9000.0, 9000.0),
    stamp: int = 13,
    **overrides,
) -> Camera:
    """The §3.6 night-test camera: Quest C1-RGB-FV-CL, Foveon X3 F13, Nikon 35 mm f/1.4.

    From the thesis (Table 3.2, §3.6.2, §3.6.6): 2652 × 1768 × 3 planes of 7.8 µm, 35 mm f/1.4
    (entrance pupil 25 mm → 4.91 cm²), 400 ms, 12-bit ADC, the b, g, r responses of
    ``photometry.foveon`` with the thesis' flat 400–1000 nm optics window, black-body spectra.

    Assumed (the thesis gives none of these): layer collection efficiency 0.5 (peak QE ≈ 0.3–0.5
    per layer); lens transmittance 0.8; PSF σ 1.6/1.7/1.8 px in b/g/r (manual focus was poor,
    §3.6.7; chosen so that cluster sizes are of the order of Table 3.3's); full well 77 000 e⁻;
    1 V ADC range and 20 µV/e⁻ (≈ 19 e⁻/ADU, the 12-bit range ≈ full well); read noise 30 e⁻;
    dark current 300 e⁻/s, σ_ln 0.6; pixel FPN 100 e⁻; PRNU 1 %; ADC bias 64 ADU; light-polluted
    sky (§3.6.2) 6000/9000/9000 e⁻ s⁻¹ px⁻¹. Dark frames were subtracted in the thesis (b_ij
    and c_ij of Eq. B.12), so ``night_test`` subtracts the mean dark of this model.
    """
    aperture = math.pi * (35e-3 / 1.4 / 2) ** 2
    params = dict(
        nx=nx,
        ny=ny,
        planes=FOVEON_BANDS,
        stamp=stamp,
        adc_bits=12,
        spectral_model="blackbody",
        pitch_m=7.8e-6,
        focal_length_m=35e-3,
        psf_sigma_px=jnp.asarray(psf_sigma_px, dtype=float),
        fill_factor=1.0,
        aperture_m2=aperture,
        transmittance=0.8,
        exposure_s=0.400,
        dark_current_e_s=300.0,
        dark_log_sigma=0.6,
        read_noise_e=30.0,
        pixel_fpn_e=100.0,
        column_fpn_e=0.0,
        prnu=0.01,
        full_well_e=77_000.0,
        pixel_nonlinearity=0.01 / 0.7,
        sky_e_s=jnp.asarray(sky_e_s, dtype=float),
        adc_range_v=1.0,
        adc_bias_adu=64.0,
        conversion_gain_v_e=20e-6,
        adc_nonlinearity_adu=0.0,
    )
    params.update(overrides)
    params["log10_rate_v0"] = jnp.asarray(response_table(foveon_qe(efficiency), "blackbody"))
    return Camera(**params)
