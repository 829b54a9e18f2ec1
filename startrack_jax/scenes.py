"""What the simulator hands an identifier (``Scenes``) and what it keeps back (``Truth``).

Scenes are padded fixed-shape arrays with a validity mask; ``Truth`` holds the catalogue row of
each entry (−1 for false stars and padding) and the true attitude. What counts as a correct or
incorrect identification is defined once, in ``scoring``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Bool, Float, Int

from .errors import UsageError


class Scenes(eqx.Module):
    """Observed scenes, padded: what an identifier sees.

    Attributes:
        vectors: tracker-frame unit vectors, shape ``(B, n_max, 3)``.
        magnitudes: observed magnitudes, ``(B, n_max)``.
        colours: observed colour indices, ``(B, n_max, k)`` (k may be 0).
        mask: True for real entries, ``(B, n_max)``.
    """

    # numpy or jax arrays (``from_arrays`` makes jax arrays; the identifiers take either)
    vectors: Float[ArrayLike, "B n 3"]
    magnitudes: Float[ArrayLike, "B n"]
    colours: Float[ArrayLike, "B n k"]
    mask: Bool[ArrayLike, "B n"]

    @classmethod
    def from_arrays(cls, vectors, magnitudes, mask, colours=None) -> Scenes:
        """Scenes from user arrays (e.g. real centroids converted to unit vectors).

        Where ``mask`` is True, vectors must be finite unit vectors (|‖v‖ − 1| ≤ 1e-9) and
        magnitudes and colours NaN (unknown) or finite, never ±inf. Masked entries are not
        checked: their values are never read (``starid.reference``).

        Raises:
            UsageError (a ``ValueError``): wrong shapes, a mask that is not boolean (0/1), or
                a bad value where mask is True; the message names the first (scene, entry).
        """
        v = np.asarray(vectors, dtype=float)
        m = np.asarray(magnitudes, dtype=float)
        raw = np.asarray(mask)
        if raw.dtype != bool and not (raw.dtype.kind in "iuf" and np.all((raw == 0) | (raw == 1))):
            raise UsageError("mask must be boolean (True for real entries)")
        mask = raw.astype(bool)
        if v.ndim != 3 or v.shape[-1] != 3 or m.shape != v.shape[:2] or mask.shape != m.shape:
            raise UsageError(
                "need vectors (B, n, 3), magnitudes (B, n), mask (B, n), got "
                f"{v.shape}, {m.shape}, {mask.shape}"
            )
        c = np.zeros(m.shape + (0,)) if colours is None else np.asarray(colours, dtype=float)
        if c.ndim != 3 or c.shape[:2] != m.shape:
            raise UsageError(f"colours must be (B, n, k) with (B, n) = {m.shape}, got {c.shape}")
        with np.errstate(invalid="ignore", over="ignore"):
            norms = np.linalg.norm(v, axis=-1)
        checks = (
            (~np.all(np.isfinite(v), axis=-1), "vectors must be finite"),
            (~(np.abs(norms - 1) <= 1e-9), "vectors must be unit vectors"),
            (np.isinf(m), "magnitudes must be finite or NaN (unknown)"),
            (np.any(np.isinf(c), axis=-1), "colours must be finite or NaN (unknown)"),
        )
        for bad, what in checks:
            at = np.argwhere(mask & bad)
            if len(at):
                raise UsageError(
                    f"{what} where mask is True: scene {at[0][0]}, entry "
                    f"{at[0][1]} ({len(at)} such entries)"
                )
        return cls(jnp.asarray(v), jnp.asarray(m), jnp.asarray(c), jnp.asarray(mask))


class Truth(eqx.Module):
    """What the simulator knows and the identifier must not see.

    Attributes:
        ids: catalogue index of each observed star, −1 for false stars and padding, ``(B, n_max)``.
        attitudes: true attitude matrices (rows: tracker axes in the catalogue frame), ``(B,3,3)``.
        n_detected: detections before truncation to n_max / n_brightest, ``(B,)``.
        truncated: True where stars were dropped by a capacity (``n_max`` or ``in_fov_max``),
            not by ``n_brightest``: such scenes must be counted apart, never scored silently.
    """

    ids: Int[ArrayLike, "B n"]
    attitudes: Float[ArrayLike, "B 3 3"]
    n_detected: Int[ArrayLike, " B"]
    truncated: Bool[ArrayLike, " B"]


@runtime_checkable
class PinholeGrid(Protocol):
    """What ``to_pixels`` reads of an ``observe.ObservationConfig``."""

    resolution: int
    pixel_pitch: float


def to_pixels(scenes: Scenes, truth: Truth, config: PinholeGrid) -> np.ndarray:
    """Scenes as pinhole-camera centroids for other solvers: a structured array per star with
    fields scene, x, y [pixels, origin at the array's corner], magnitude, true_id. ``config``:
    an ``observe.ObservationConfig`` (its resolution and pixel pitch)."""
    v = np.asarray(scenes.vectors)
    mask = np.asarray(scenes.mask)
    b, n = np.nonzero(mask)
    z = v[b, n, 2]
    half = config.resolution / 2
    out = np.empty(
        len(b),
        dtype=[("scene", "i8"), ("x", "f8"), ("y", "f8"), ("magnitude", "f8"), ("true_id", "i8")],
    )
    out["scene"], out["x"] = b, v[b, n, 0] / z / config.pixel_pitch + half
    out["y"] = v[b, n, 1] / z / config.pixel_pitch + half
    out["magnitude"] = np.asarray(scenes.magnitudes)[b, n]
    out["true_id"] = np.asarray(truth.ids)[b, n]
    return out
