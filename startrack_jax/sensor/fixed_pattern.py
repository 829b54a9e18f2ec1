"""A device's fixed pattern (Eq. B.12, app. B): dark current, offset and gain non-uniformity,
column-amplifier offsets and ADC code errors, drawn once per device and shared by its frames."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .camera import Camera


class SensorState(eqx.Module):
    """A device's fixed pattern (Eq. B.12), drawn once by ``sensor_state``; shared by frames.

    Attributes:
        dark_e_s: dark current per pixel [e⁻/s] (c_ij), shape ``(P, ny, nx)``, log-normal with
            mean ``camera.dark_current_e_s``.
        offset_e: pixel offset FPN [e⁻] (b_ij − mean), ``(P, ny, nx)``.
        column_e: column-amplifier offsets [e⁻], ``(P, nx)``.
        gain: PRNU gain a_ij (mean 1), ``(P, ny, nx)``.
        adc_error_adu: ADC transfer error per output code [ADU], ``(2^bits,)``.
    """

    dark_e_s: Float[Array, "P ny nx"]
    offset_e: Float[Array, "P ny nx"]
    column_e: Float[Array, "P nx"]
    gain: Float[Array, "P ny nx"]
    adc_error_adu: Float[Array, " L"]


def sensor_state(camera: Camera, key: jax.Array) -> SensorState:
    """Draw the fixed pattern of ``camera`` from ``key`` (Eq. B.12: a_ij, b_ij, c_ij; column
    offsets; ADC code errors). Log-normal dark current: ln c ~ N(ln μ − s²/2, s²), so that
    E[c] = μ = ``dark_current_e_s``."""
    kd, ko, kc, kg, ka = jax.random.split(key, 5)
    shape = (camera.n_planes, camera.ny, camera.nx)
    s = camera.dark_log_sigma
    mu = camera.dark_current_e_s
    return SensorState(
        dark_e_s=mu * jnp.exp(s * jax.random.normal(kd, shape) - 0.5 * s * s),  # 0 where μ = 0
        offset_e=camera.pixel_fpn_e * jax.random.normal(ko, shape),
        column_e=camera.column_fpn_e * jax.random.normal(kc, (camera.n_planes, camera.nx)),
        gain=1.0 + camera.prnu * jax.random.normal(kg, shape),
        adc_error_adu=camera.adc_nonlinearity_adu * jax.random.normal(ka, (camera.adc_max + 1,)),
    )


def ideal_state(camera: Camera) -> SensorState:
    """A fixed pattern without non-uniformity: uniform dark current at its mean, no offsets,
    unit gain, an ideal ADC (for tests and noiseless references)."""
    shape = (camera.n_planes, camera.ny, camera.nx)
    return SensorState(
        jnp.full(shape, camera.dark_current_e_s),
        jnp.zeros(shape),
        jnp.zeros((camera.n_planes, camera.nx)),
        jnp.ones(shape),
        jnp.zeros(camera.adc_max + 1),
    )
