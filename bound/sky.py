"""The bound for a real tracker's finite field of view, pointed anywhere on the sky.

The per-star information is that of the ideal tracker (Eq. 7.19: aperture D, exposure t), but
only stars inside a square FOV of full width ``fov`` around the boresight contribute to
Eq. 7.21. ``sky_map`` evaluates θ_rms,min for many boresights at once (a Fibonacci lattice,
near-uniform on the sphere), in chunks of pointings, jit-compiled.

Angle convention: every angle argument and result here is in radians (ICRS for ra, dec), as in
``StarTable``; astropy angle Quantities are converted, a ``SkyCoord`` may give the pointing or
the star positions (transformed to ICRS).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from photometry.precision import require_x64
from photometry.units import NumberLike, SkyCoordLike, radec, value_in
from photometry.units import unit_vectors as as_unit_vectors
from startrack_jax.errors import UsageError

from .attitude import trace_of_covariance
from .checks import count_or_none, finite_in, positive_finite


def boresight_frames(
    ra: NumberLike, dec: NumberLike, roll: NumberLike = 0.0
) -> Float[Array, "p 3 3"]:
    """Rotation matrices, shape ``(p, 3, 3)``, whose rows are the tracker x, y, z axes in ICRS.

    ``ra, dec, roll`` [rad] or angle Quantities, each of shape ``(p,)`` or scalar. z is the
    boresight (ra, dec); with roll 0, y points to the north celestial pole's side and
    x = y × z points east; ``roll`` rotates x, y about z.
    """
    ra, dec, roll = (value_in(a, "rad", n) for a, n in ((ra, "ra"), (dec, "dec"), (roll, "roll")))
    ra, dec, roll = (jnp.atleast_1d(jnp.asarray(a, dtype=float)) for a in (ra, dec, roll))
    z = jnp.stack([jnp.cos(dec) * jnp.cos(ra), jnp.cos(dec) * jnp.sin(ra), jnp.sin(dec)], -1)
    east = jnp.stack([-jnp.sin(ra), jnp.cos(ra), jnp.zeros_like(ra)], -1)
    north = jnp.cross(z, east)
    c, s = jnp.cos(roll)[:, None], jnp.sin(roll)[:, None]
    x = c * east + s * north
    y = -s * east + c * north
    return jnp.stack([x, y, z], axis=1)


def fibonacci_pointings(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` near-uniform boresights on the sphere: (ra, dec) [rad]."""
    k = np.arange(n) + 0.5
    dec = np.arcsin(1 - 2 * k / n)
    ra = np.mod(np.pi * (1 + 5**0.5) * k, 2 * np.pi)
    return ra, dec


@jax.jit
def _fov_fisher(frames, unit_vectors, fisher, tan_half):
    local = jnp.einsum("pij,nj->pni", frames, unit_vectors)
    z = local[..., 2]
    inside = (
        (z > 0)
        & (jnp.abs(local[..., 0]) <= tan_half * z)
        & (jnp.abs(local[..., 1]) <= tan_half * z)
    )
    w = jnp.where(inside, fisher[None, :], 0.0)
    outer = jnp.einsum("pn,ni,nj->pij", w, unit_vectors, unit_vectors)
    total = jnp.sum(w, axis=1)
    matrices = total[:, None, None] * jnp.eye(3) - outer  # Eq. 7.21 over the FOV
    return trace_of_covariance(matrices), jnp.sum(inside, axis=1)


def fov_bound(
    unit_vectors: Float[ArrayLike, "n 3"] | SkyCoordLike,
    fisher: Float[ArrayLike, " n"],
    pointing: SkyCoordLike | tuple[NumberLike, NumberLike],
    *,
    fov: float | ArrayLike,
    roll: NumberLike = 0.0,
    chunk: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """θ_rms,min [rad] and the number of stars in the FOV for each boresight, shapes ``(p,)``.

    All angles in radians (or astropy angle Quantities / SkyCoords), e.g.
    ``fov_bound(r, f, SkyCoord(ra=83.6 * u.deg, dec=22.0 * u.deg), fov=20 * u.deg)`` or
    ``fov_bound(r, f, (np.deg2rad(83.6), np.deg2rad(22.0)), fov=np.deg2rad(20))``.

    Args:
        unit_vectors: star directions in ICRS, shape ``(n, 3)``, or a ``SkyCoord`` of n stars.
        fisher: per-star centroid information F_i [rad⁻²] (``bound.centroid_fisher``); stars
            with NaN information must be removed first.
        pointing: boresights: a ``SkyCoord`` (any frame; transformed to ICRS) or a pair
            ``(ra, dec)`` [rad], broadcastable against ``roll``, shape ``(p,)``.
        fov: full width of the square FOV [rad], keyword-only (it was ``fov_deg``, in degrees:
            a call in the old form fails instead of being misread).
        roll: rotation of the tracker about the boresight [rad], shape ``(p,)`` or scalar.
        chunk: pointings per compiled batch (memory ∝ chunk × n).

    A boresight with fewer than two stars in its FOV gets θ = inf (the attitude is not
    determined there), with its star count beside it.

    Raises:
        UsageError (a ``ValueError``): ``fov`` not finite in (0, π], a non-finite boresight or
            |dec| > π/2, unit vectors not ``(n, 3)`` finite, fisher not ``(n,)`` finite and
            ≥ 0, ``chunk`` not a positive integer; ``ValueError``: a Quantity that is not an
            angle.
    """
    require_x64("fov_bound")
    ra, dec = radec(pointing)
    roll = value_in(roll, "rad", "roll")
    unit_vectors = as_unit_vectors(unit_vectors)
    fov = positive_finite(value_in(fov, "rad", "fov"), "fov [rad]")
    if fov > np.pi:
        raise UsageError(
            f"fov must be in (0, π] rad, got {fov!r} (an angle in degrees? pass "
            "np.deg2rad(fov) or a Quantity such as 20 * u.deg)"
        )
    if count_or_none(chunk, "chunk") is None:
        raise UsageError("chunk must be a positive integer, got None")
    finite_in(ra, "ra [rad]", -np.inf, np.inf)
    finite_in(dec, "dec [rad]", -np.pi / 2 - 1e-12, np.pi / 2 + 1e-12)
    finite_in(roll, "roll [rad]", -np.inf, np.inf)
    if (
        np.shape(unit_vectors)[-1:] != (3,)
        or np.ndim(unit_vectors) != 2
        or np.shape(fisher) != np.shape(unit_vectors)[:1]
    ):
        raise UsageError(
            f"unit_vectors must be (n, 3) and fisher (n,), got "
            f"{np.shape(unit_vectors)} and {np.shape(fisher)}"
        )
    finite_in(unit_vectors, "unit_vectors", -1.0 - 1e-9, 1.0 + 1e-9)
    if np.any(np.asarray(fisher) < 0):
        raise UsageError("fisher must be >= 0")
    frames = boresight_frames(
        *jnp.broadcast_arrays(
            jnp.asarray(ra, dtype=float),
            jnp.asarray(dec, dtype=float),
            jnp.asarray(roll, dtype=float),
        )
    )
    r, f = jnp.asarray(unit_vectors), jnp.asarray(fisher)
    if not bool(jnp.all(jnp.isfinite(f))):
        raise UsageError("fisher has non-finite entries: drop stars without photometry first")
    tan_half = jnp.tan(fov / 2)
    traces, counts = [], []
    p = frames.shape[0]
    pad = (-p) % chunk
    frames = jnp.concatenate([frames, jnp.repeat(frames[-1:], pad, axis=0)])
    for s in range(0, p + pad, chunk):
        tr, n = _fov_fisher(frames[s : s + chunk], r, f, tan_half)
        traces.append(np.asarray(tr)), counts.append(np.asarray(n))
    return np.sqrt(np.concatenate(traces)[:p]), np.concatenate(counts)[:p]


def sky_map(
    unit_vectors: Float[ArrayLike, "n 3"] | SkyCoordLike,
    fisher: Float[ArrayLike, " n"],
    *,
    fov: float | ArrayLike,
    n_pointings: int = 768,
    chunk: int = 64,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ra [rad], dec [rad], θ_rms,min [rad], stars in FOV) over ``n_pointings`` near-uniform
    boresights, each shape ``(n_pointings,)``; ``fov`` [rad] or an angle Quantity, keyword-only,
    other arguments as ``fov_bound``."""
    ra, dec = fibonacci_pointings(n_pointings)
    theta, count = fov_bound(unit_vectors, fisher, (ra, dec), fov=fov, chunk=chunk)
    return ra, dec, theta, count
