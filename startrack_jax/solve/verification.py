"""Verification of an attitude hypothesis: project the catalogue into the frame, match the
extracted stars, and the probability that the match is a coincidence (``starid.false_match``).

Given a camera geometry and an attitude, the ``n_catalogue`` brightest verification stars whose
projections fall inside the image are the catalogue the frame is matched against (density ρ =
their number / the image's solid angle; ``near_catalogue`` preselects, on the host, the
brightest stars in a cone around each hypothesis' boresight). Each extracted star (not one of
the stars that fixed the hypothesis) matches its nearest predicted star if that lies within the
match radius r; a catalogue star matched twice counts once. k matches of n tested give the
false-match probability T·P(X ≥ k), X ~ Binomial(n, p(ρ, r)).

Pure JAX, fixed shapes (n padded extracted stars, ``n_catalogue`` static), vmapped over
hypotheses in ``verify_triangles``.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ..projection import CameraGeometry, pixel_to_vector, project
from ..starid.false_match import false_match_probability


class FieldMatch(eqx.Module):
    """Matches of one hypothesis.

    Attributes:
        attitude: ``(3, 3)``, rows = tracker axes in the catalogue frame.
        match: ``(n,)`` verification-catalogue row matched by each extracted star, −1 none.
        n_matched: matches k among the tested stars.
        n_tested: tested stars n.
        density: catalogue stars per steradian used [sr⁻¹].
        probability: false-match probability (with the hypothesis count given).
    """

    attitude: Float[Array, "3 3"]
    match: Int[Array, " n"]
    n_matched: Int[Array, ""]
    n_tested: Int[Array, ""]
    density: Float[Array, ""]
    probability: Float[Array, ""]


def image_solid_angle(g: CameraGeometry) -> Float[Array, ""]:
    """Solid angle [sr] of the pinhole image rectangle: 4 asin(sin(α/2) sin(β/2)) for full
    angles α, β."""
    a = 2 * jnp.arctan(g.width / 2 / g.focal_px)
    b = 2 * jnp.arctan(g.height / 2 / g.focal_px)
    return 4 * jnp.arcsin(jnp.sin(a / 2) * jnp.sin(b / 2))


def near_catalogue(
    verify_vectors: np.ndarray, boresights: np.ndarray, cone_rad: float, size: int
) -> tuple[np.ndarray, np.ndarray]:
    """Host-side preselection: for each boresight ``(T, 3)`` the ``size`` brightest catalogue
    rows within ``cone_rad`` (catalogue brightest first), padded with −1 and +z vectors:
    (vectors ``(T, size, 3)``, rows ``(T, size)``)."""
    cos = np.asarray(verify_vectors) @ np.asarray(boresights).T  # (M, T)
    rows = np.full((len(boresights), size), -1, np.int64)
    for t in range(len(boresights)):
        near = np.flatnonzero(cos[:, t] >= math.cos(cone_rad))[:size]
        rows[t, : len(near)] = near
    vectors = np.where(
        (rows >= 0)[..., None],
        np.asarray(verify_vectors)[np.maximum(rows, 0)],
        np.array([0.0, 0.0, 1.0]),
    )
    return vectors, rows


def match_field(
    g: CameraGeometry,
    attitude: Array,
    xy: Float[ArrayLike, "n 2"],
    mask: Bool[ArrayLike, " n"],
    fixed: Bool[ArrayLike, " n"],
    near_vectors: Float[ArrayLike, "C 3"],
    near_rows: Int[ArrayLike, " C"],
    radius_rad: Array,
    n_trials: Array,
    n_catalogue: int,
) -> FieldMatch:
    """Match the extracted stars ``xy`` (``mask``: real entries; ``fixed``: those that fixed
    the hypothesis, not tested) against the catalogue stars ``near_vectors`` (rows
    ``near_rows``, −1 padding; ``near_catalogue``) seen at ``attitude`` (module docstring)."""
    _, inside = project(g, attitude, near_vectors)
    (slot,) = jnp.nonzero(inside & (near_rows >= 0), size=n_catalogue, fill_value=-1)
    valid = slot >= 0
    rows = jnp.where(valid, near_rows[jnp.maximum(slot, 0)], -1)
    predicted = near_vectors[jnp.maximum(slot, 0)] @ attitude.T  # tracker frame (K, 3)
    observed = pixel_to_vector(g, xy)  # (n, 3)
    cos = jnp.where(valid[None, :], observed @ predicted.T, -2.0)
    nearest = jnp.argmax(cos, axis=1)
    hit = mask & (jnp.max(cos, axis=1) >= jnp.cos(radius_rad))
    row = jnp.where(hit, rows[nearest], -1)
    earlier = jnp.tril(jnp.ones((xy.shape[0],) * 2, bool), -1)
    repeat = jnp.any(earlier & (row[:, None] == row[None, :]) & (row[None, :] >= 0), axis=1)
    tested = mask & ~fixed
    k = jnp.sum(tested & hit & ~repeat)
    n = jnp.sum(tested)
    density = jnp.sum(valid) / image_solid_angle(g)
    prob = false_match_probability(k, n, density, radius_rad, n_trials)
    return FieldMatch(attitude, row, k.astype(jnp.int32), n.astype(jnp.int32), density, prob)


@functools.partial(jax.jit, static_argnames=("width", "height", "n_catalogue"))
def verify_triangles(
    xy: Float[ArrayLike, "n 2"],
    mask: Bool[ArrayLike, " n"],
    obs: Int[ArrayLike, "3"],
    attitudes: Float[ArrayLike, "T 3 3"],
    focal_px: Float[ArrayLike, " T"],
    near_vectors: Float[ArrayLike, "T C 3"],
    near_rows: Int[ArrayLike, "T C"],
    radius_px: Array,
    n_trials: Array,
    *,
    width: int,
    height: int,
    n_catalogue: int,
) -> FieldMatch:
    """``match_field`` for T hypotheses at once (attitude, focal length and preselected
    catalogue each); the kernel's stars ``obs`` are not tested; radius ``radius_px`` pixels
    at each hypothesis' focal length."""
    fixed = jnp.zeros(xy.shape[0], bool).at[obs].set(True)

    def one(att, f, vectors, rows):
        g = CameraGeometry(width, height, f)
        return match_field(
            g, att, xy, mask, fixed, vectors, rows, radius_px / f, n_trials, n_catalogue
        )

    return jax.vmap(one)(attitudes, focal_px, near_vectors, near_rows)


@functools.partial(jax.jit, static_argnames=("width", "height", "n_catalogue"))
def verify_attitude(
    xy: Float[ArrayLike, "n 2"],
    mask: Bool[ArrayLike, " n"],
    attitude: Array,
    focal_px: Array,
    k1: Array,
    k2: Array,
    near_vectors: Float[ArrayLike, "C 3"],
    near_rows: Int[ArrayLike, " C"],
    radius_px: Array,
    n_trials: Array,
    *,
    width: int,
    height: int,
    n_catalogue: int,
) -> FieldMatch:
    """``match_field`` of one refined solution (every extracted star tested)."""
    g = CameraGeometry(width, height, focal_px, k1=k1, k2=k2)
    return match_field(
        g,
        attitude,
        xy,
        mask,
        jnp.zeros(xy.shape[0], bool),
        near_vectors,
        near_rows,
        radius_px / focal_px,
        n_trials,
        n_catalogue,
    )


__all__ = [
    "FieldMatch",
    "image_solid_angle",
    "match_field",
    "near_catalogue",
    "verify_attitude",
    "verify_triangles",
]
