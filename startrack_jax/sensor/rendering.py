"""Pixel-level star images: projection, PSF stamps, detector noise and the ADC (§4.4, app. B.2).

Pipeline of ``render`` (all JAX, jit- and vmap-able; differentiable up to the noise):

1. project the catalogue's unit vectors with a pinhole camera (boresight = tracker +z;
   attitude rows = tracker axes in the catalogue frame, as ``observe.Truth``);
2. photo-electrons per star and plane, N_e = A τ t 10^(−0.4 V) Q(T) (``Camera``; Eq. 7.2–7.8,
   B.7 with the QE of B.2.3.1);
3. a Gaussian PSF (σ per plane, §4.4: 0.4065 px) integrated over each pixel's active area — a
   centred square of side √fill · pitch (§4.4: "a square covering 70 % of the total area") —
   in closed form with erf differences, separable:
   E_ij = N_e · [Φ((j + h − x)/σ) − Φ((j − h − x)/σ)] · [Φ((i + h − y)/σ) − Φ((i − h − y)/σ)],
   h = √fill / 2, into a ``stamp × stamp`` patch around the nearest pixel, scattered into the
   frame (out-of-frame pixels are dropped), so the cost is O(n_stars · stamp²) + O(pixels);
4. Eq. B.12 with noise: R_ij = Poisson(a_ij (E_ij + sky t) + c_ij t) (shot noise of signal,
   sky and dark current, Eq. B.7, B.11), pixel non-linearity and full-well clip (B.2.10),
   + read noise (B.2.1, B.2.6) + b_ij (pixel FPN) + column offsets (ch. 6);
5. ADC: volts = e⁻ · conversion gain, ADU = bias + volts · 2^bits / range, a fixed per-code
   transfer error (non-linearity), rounding and clipping to [0, 2^bits − 1] (B.2.8).

``expected_image`` is step 3 alone (times the PRNU gain when a state is given): the noiseless,
differentiable mean photo-electron image. Frames are ``(P, ny, nx)`` (P planes; P = 1 for a
monochrome sensor), which the processing kernels accept as a batch.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr
from jaxtyping import Array, ArrayLike, Float

from ..catalog import StarTable
from ..projection import CameraGeometry, vector_to_pixel
from .camera import SUN_TEMPERATURE_K, Camera
from .fixed_pattern import SensorState, sensor_state
from .shot_noise import poisson

DEFAULT_DEVICE_KEY = 20170801  # the device a ``state=None`` render uses (a fixed pattern)


class StarField(eqx.Module):
    """A working catalogue for rendering, padded to a fixed length with a mask.

    Attributes:
        vectors: catalogue-frame unit vectors, shape ``(n, 3)`` (Eq. 4.4–4.6).
        v_mag: Johnson V magnitudes [mag], ``(n,)``.
        temperature: black-body temperatures [K], ``(n,)`` (from B−V, §7.2.5; the Sun's
            5772 K where a star has no colour). Ignored by ``spectral_model = "sun"`` cameras.
        mask: real entries, ``(n,)``.
        ids: catalogue identifiers (−1 for padding), ``(n,)``.
    """

    vectors: Float[Array, "n 3"]
    v_mag: Float[Array, " n"]
    temperature: Float[Array, " n"]
    mask: Array
    ids: Array

    @classmethod
    def from_arrays(
        cls, vectors, v_mag, temperature=None, mask=None, ids=None, n_max: int | None = None
    ) -> StarField:
        """A field from arrays; ``n_max`` pads (or refuses to cut) to a fixed length."""
        v = np.asarray(vectors, dtype=float).reshape(-1, 3)
        n = v.shape[0]
        m = np.asarray(v_mag, dtype=float).reshape(n)
        t = (
            np.full(n, SUN_TEMPERATURE_K)
            if temperature is None
            else np.asarray(temperature, dtype=float).reshape(n)
        )
        k = np.ones(n, bool) if mask is None else np.asarray(mask, bool).reshape(n)
        i = np.arange(n) if ids is None else np.asarray(ids).reshape(n)
        if np.any(k & ~(np.isfinite(m) & np.isfinite(t) & (t > 0))):
            raise ValueError("unmasked stars need finite magnitudes and temperatures > 0")
        if np.any(k & (np.abs(np.linalg.norm(v, axis=1) - 1) > 1e-9)):
            raise ValueError("vectors must be unit vectors")
        size = n if n_max is None else int(n_max)
        if size < n:
            raise ValueError(f"{n} stars do not fit n_max = {size}")
        pad = size - n
        return cls(
            jnp.asarray(np.vstack([v, np.tile([0.0, 0.0, 1.0], (pad, 1))])),
            jnp.asarray(np.append(np.where(k, m, 99.0), np.full(pad, 99.0))),
            jnp.asarray(
                np.append(np.where(k, t, SUN_TEMPERATURE_K), np.full(pad, SUN_TEMPERATURE_K))
            ),
            jnp.asarray(np.append(k, np.zeros(pad, bool))),
            jnp.asarray(np.append(i, np.full(pad, -1)).astype(np.int64)),
        )

    @classmethod
    def from_table(
        cls,
        table: StarTable,
        *,
        magnitude_limit: float = np.inf,
        camera: Camera | None = None,
        attitude=None,
        margin_px: float = 8.0,
        n_max: int | None = None,
    ) -> StarField:
        """Stars of ``table`` with V ≤ ``magnitude_limit`` and a V magnitude; with ``camera``
        and ``attitude``, only those that project within ``margin_px`` of the frame. B−V gives
        the temperature (``photometry.temperature_from_colour``, clamped to 2000–30000 K)."""
        from photometry import temperature_from_colour

        v = np.asarray(table.magnitude("V"), dtype=float)
        keep = np.isfinite(v) & (v <= magnitude_limit)
        vec = table.unit_vectors()
        if camera is not None and attitude is not None:
            x, y, front = (
                np.asarray(a) for a in project(camera, jnp.asarray(vec), jnp.asarray(attitude))
            )
            keep &= (
                front
                & (x > -margin_px)
                & (x < camera.nx - 1 + margin_px)
                & (y > -margin_px)
                & (y < camera.ny - 1 + margin_px)
            )
        idx = np.flatnonzero(keep)
        bv = np.asarray(table.colour("B", "V"), dtype=float)[idx]
        t = np.full(idx.size, SUN_TEMPERATURE_K)
        ok = np.isfinite(bv)
        if ok.any():
            t[ok] = np.asarray(temperature_from_colour(jnp.asarray(bv[ok]), "B", "V"))
        return cls.from_arrays(vec[idx], v[idx], t, ids=np.asarray(table.ids)[idx], n_max=n_max)


class RenderTruth(eqx.Module):
    """What the renderer knows (the extractor must not see it).

    Attributes:
        x, y: true positions [px] (pixel centre = integer index), ``(n,)``.
        electrons: expected photo-electrons collected by the active areas of the stamp
            (before PRNU), ``(P, n)``.
        visible: in front of the camera, unmasked and its nearest pixel inside the frame.
        ids: catalogue identifiers, ``(n,)``.
    """

    x: Float[Array, " n"]
    y: Float[Array, " n"]
    electrons: Float[Array, "P n"]
    visible: Array
    ids: Array


def project(
    camera: Camera, vectors: Float[ArrayLike, "n 3"], attitude: Float[ArrayLike, "3 3"]
) -> tuple[Array, Array, Array]:
    """Pinhole projection: (x, y) [px] and "in front" (z > 0) of catalogue unit vectors.

    The project's one camera model (``projection.CameraGeometry``, here undistorted with the
    principal point at the array centre): tracker = attitude @ v;
    x = (nx − 1)/2 + (f/p) t_x/t_z, y = (ny − 1)/2 + (f/p) t_y/t_z.
    """
    g = camera_geometry(camera)
    t = jnp.asarray(vectors) @ jnp.asarray(attitude).T
    xy, front = vector_to_pixel(g, t)
    return xy[:, 0], xy[:, 1], front


def camera_geometry(camera: Camera) -> CameraGeometry:
    """The ``CameraGeometry`` of a ``Camera``: focal length f/p [px], centred, no distortion."""
    return CameraGeometry(camera.nx, camera.ny, camera.focal_length_m / camera.pitch_m)


def star_electrons(
    camera: Camera, v_mag: Float[ArrayLike, " n"], temperature: Float[ArrayLike, " n"]
) -> Float[Array, "P n"]:
    """Photo-electrons per exposure reaching the focal plane (before the fill factor) [e⁻]:
    A τ t 10^(−0.4 V) Q_p(T), ``(P, n)``. Differentiable in both inputs."""
    return (camera.electrons_v0(temperature) * 10.0 ** (-0.4 * jnp.asarray(v_mag))[:, None]).T


def pixel_fractions(
    camera: Camera, centre: Float[ArrayLike, " n"], first: Array
) -> Float[Array, "P n S"]:
    """Fraction of a star's light on the active width of pixels ``first … first + S − 1`` along
    one axis, per plane: Φ((j + h − c)/σ) − Φ((j − h − c)/σ), h = √fill/2 [px]."""
    h = 0.5 * jnp.sqrt(camera.fill_factor)
    j = (first[:, None] + jnp.arange(camera.stamp)[None, :]).astype(float)
    d = j[None] - jnp.asarray(centre)[None, :, None]
    s = camera.psf_sigma_px[:, None, None]
    return ndtr((d + h) / s) - ndtr((d - h) / s)


def star_stamps(
    camera: Camera,
    x: Float[ArrayLike, " n"],
    y: Float[ArrayLike, " n"],
    electrons: Float[ArrayLike, "P n"],
) -> tuple[Array, Array, Array]:
    """Noiseless stamps [e⁻], ``(P, n, S, S)`` (rows, columns), and their first row/column.

    The stamp is centred on the pixel nearest (x, y) (integer origin, no gradient); pixel
    values are smooth in (x, y, electrons)."""
    half = camera.stamp // 2
    c0 = jax.lax.stop_gradient(jnp.round(x)).astype(jnp.int32) - half
    r0 = jax.lax.stop_gradient(jnp.round(y)).astype(jnp.int32) - half
    fx = pixel_fractions(camera, x, c0)
    fy = pixel_fractions(camera, y, r0)
    return electrons[:, :, None, None] * fy[..., :, None] * fx[..., None, :], r0, c0


def _scatter(camera: Camera, stamps: Array, r0: Array, c0: Array, keep: Array) -> Array:
    """Add stamps into a ``(P, ny, nx)`` frame; pixels outside the frame are dropped."""
    s = camera.stamp
    rows = r0[:, None] + jnp.arange(s)[None, :]  # (n, S)
    cols = c0[:, None] + jnp.arange(s)[None, :]
    rows = jnp.where(keep[:, None] & (rows >= 0) & (rows < camera.ny), rows, camera.ny)
    cols = jnp.where((cols >= 0) & (cols < camera.nx), cols, camera.nx)
    p = camera.n_planes
    pi = jnp.arange(p)[:, None, None, None]
    ri = rows[None, :, :, None]
    ci = cols[None, :, None, :]
    frame = jnp.zeros((p, camera.ny, camera.nx))
    shape = (p,) + rows.shape + (s,)
    return frame.at[
        jnp.broadcast_to(pi, shape), jnp.broadcast_to(ri, shape), jnp.broadcast_to(ci, shape)
    ].add(stamps, mode="drop")


def expected_image_pixels(
    camera: Camera,
    x: Float[ArrayLike, " n"],
    y: Float[ArrayLike, " n"],
    electrons: Float[ArrayLike, "P n"],
    mask: Array | None = None,
    state: SensorState | None = None,
) -> Float[Array, "P ny nx"]:
    """Noiseless mean photo-electron image of stars at pixel positions (x, y) with
    ``electrons`` [e⁻] each (before the fill factor), × the PRNU gain a_ij of ``state`` if
    given (Eq. B.12, first term). Differentiable in x, y and electrons."""
    x, y = jnp.asarray(x, dtype=float), jnp.asarray(y, dtype=float)
    keep = jnp.ones(x.shape, bool) if mask is None else jnp.asarray(mask, bool)
    stamps, r0, c0 = star_stamps(camera, x, y, jnp.asarray(electrons, dtype=float))
    img = _scatter(camera, jnp.where(keep[None, :, None, None], stamps, 0.0), r0, c0, keep)
    return img if state is None else img * state.gain


def expected_image(
    camera: Camera,
    field: StarField,
    attitude: Float[ArrayLike, "3 3"],
    state: SensorState | None = None,
) -> Float[Array, "P ny nx"]:
    """Noiseless mean photo-electron image [e⁻] of ``field`` at ``attitude``
    (``expected_image_pixels`` after ``project``)."""
    x, y, front = project(camera, field.vectors, attitude)
    e = star_electrons(camera, field.v_mag, field.temperature)
    return expected_image_pixels(camera, x, y, e, field.mask & front, state)


def sample_electrons(
    camera: Camera, state: SensorState, signal_e: Float[ArrayLike, "P ny nx"], key: jax.Array
) -> Float[Array, "P ny nx"]:
    """Electrons at the pixel output (Eq. B.12 with noise), ``(P, ny, nx)``:
    Poisson(a_ij (signal + sky t) + c_ij t) (Eq. B.7, B.11), pixel non-linearity
    N − β N²/FW and full-well clip (B.2.10), + read noise N(0, σ_r²) + b_ij + column offset.
    ``signal_e`` is the mean photo-electron image without PRNU (``expected_image``)."""
    k_shot, k_read = jax.random.split(key)
    t = camera.exposure_s
    mean = state.gain * (signal_e + camera.sky_e_s[:, None, None] * t) + state.dark_e_s * t
    n = poisson(k_shot, jnp.maximum(mean, 0.0))
    fw = camera.full_well_e
    n = jnp.minimum(n - camera.pixel_nonlinearity * n * n / fw, fw)
    return (
        n
        + camera.read_noise_e * jax.random.normal(k_read, n.shape)
        + state.offset_e
        + state.column_e[:, None, :]
    )


def digitise(
    camera: Camera, state: SensorState, electrons: Float[ArrayLike, "..."]
) -> Float[Array, "..."]:
    """ADC (B.2.8): analog level = bias + e⁻ · gain · 2^bits/range [ADU]; the code is the
    rounded level plus the fixed transfer error of its nominal code, clipped to
    [0, 2^bits − 1]. Returns integer-valued floats [ADU]."""
    top = camera.adc_max
    level = camera.adc_bias_adu + electrons * camera.conversion_gain_v_e * camera.adu_per_volt
    nominal = jnp.clip(jnp.round(level), 0, top).astype(jnp.int32)
    return jnp.clip(jnp.round(level + state.adc_error_adu[nominal]), 0, top)


class Frame(eqx.Module):
    """A rendered frame: ``adu`` ``(P, ny, nx)`` [ADU] (integer-valued floats) and the
    noiseless mean photo-electron image ``expected`` [e⁻] it was drawn from."""

    adu: Float[Array, "P ny nx"]
    expected: Float[Array, "P ny nx"]


def _check_attitude(attitude) -> None:
    if jnp.shape(attitude)[-2:] != (3, 3):
        raise ValueError(f"attitude must be a 3 x 3 matrix, got shape {jnp.shape(attitude)}")


@eqx.filter_jit
def _render(camera, field, attitude, key, state):
    x, y, front = project(camera, field.vectors, attitude)
    e = star_electrons(camera, field.v_mag, field.temperature)
    keep = field.mask & front
    stamps, r0, c0 = star_stamps(camera, x, y, e)
    stamps = jnp.where(keep[None, :, None, None], stamps, 0.0)
    signal = _scatter(camera, stamps, r0, c0, keep)
    adu = digitise(camera, state, sample_electrons(camera, state, signal, key))
    xi, yi = jnp.round(x), jnp.round(y)
    visible = keep & (xi >= 0) & (xi <= camera.nx - 1) & (yi >= 0) & (yi <= camera.ny - 1)
    truth = RenderTruth(x, y, jnp.sum(stamps, axis=(2, 3)), visible, field.ids)
    return Frame(adu, signal), truth


def render(
    camera: Camera,
    field: StarField,
    attitude: ArrayLike,  # (3, 3): checked by _check_attitude
    key: jax.Array,
    state: SensorState | None = None,
) -> tuple[Frame, RenderTruth]:
    """Render one noisy frame of ``field`` at ``attitude`` (rows: tracker axes in the
    catalogue frame) with the device ``state``.

    ``state=None`` uses the fixed pattern of a default device, ``sensor_state(camera,
    PRNGKey(DEFAULT_DEVICE_KEY))`` — the same for every call, so frames drawn with different
    keys share it; pass a ``state`` to pick another device (and to avoid redrawing it).
    jit-compiled; ``jax.vmap`` over attitudes and keys works (close over camera and field).

    Returns:
        (Frame, RenderTruth).
    """
    _check_attitude(attitude)
    if state is None:
        state = sensor_state(camera, jax.random.PRNGKey(DEFAULT_DEVICE_KEY))
    return _render(camera, field, jnp.asarray(attitude, dtype=float), key, state)


@eqx.filter_jit
def _render_pixels(camera, x, y, electrons, mask, key, state):
    signal = expected_image_pixels(camera, x, y, electrons, mask)
    return Frame(digitise(camera, state, sample_electrons(camera, state, signal, key)), signal)


def render_pixels(
    camera: Camera,
    x: Float[ArrayLike, " n"],
    y: Float[ArrayLike, " n"],
    v_mag: Float[ArrayLike, " n"],
    key: jax.Array,
    state: SensorState,
    temperature: Float[ArrayLike, " n"] | None = None,
    mask: Array | None = None,
) -> Frame:
    """Render stars given directly in pixel coordinates (x, y) [px] with magnitudes V
    (the Monte Carlo of ``curves`` places stars this way)."""
    x = jnp.asarray(x, dtype=float)
    t = (
        jnp.full(x.shape, SUN_TEMPERATURE_K)
        if temperature is None
        else jnp.asarray(temperature, dtype=float)
    )
    mask = jnp.ones(x.shape, bool) if mask is None else jnp.asarray(mask, bool)
    e = star_electrons(camera, jnp.asarray(v_mag, dtype=float), t)
    return _render_pixels(camera, x, jnp.asarray(y, dtype=float), e, mask, key, state)
