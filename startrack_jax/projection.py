"""One camera geometry for simulation and solving: pinhole projection with radial distortion.

Pixel convention (the project's one): ``(x, y)`` = (column, row) with the *centre* of the
top-left pixel at ``(0, 0)``, so pixel (row i, column j) covers [j − ½, j + ½] × [i − ½, i + ½]
(numpy/scipy/sep; ``sensor`` uses it too). tetra3/cedar-solve put ``(0.5, 0.5)`` at that centre
(their coordinates = ours + ½); FITS/WCS put it at ``(1, 1)`` (CRPIX = ours + 1).

Tracker frame: +z the boresight (out of the lens towards the sky), +x along increasing column,
+y along increasing row, so (x, y, z) is right-handed for a sky seen through the camera as a
non-mirrored image. A catalogue unit vector r maps into the tracker frame as t = A r (rows of A:
the tracker axes in the catalogue frame, as ``observe.Truth`` and ``attitude``).

Distortion (Brown's radial model, written in the direction SIP uses): with normalised
*measured* coordinates u_d = (x − c_x)/f, v_d = (y − c_y)/f and ρ² = u_d² + v_d², the ideal
pinhole coordinates are

    u = u_d (1 + k₁ ρ² + k₂ ρ⁴),  v = v_d (1 + k₁ ρ² + k₂ ρ⁴),

so pixel → vector is closed form (what solving needs) and vector → pixel inverts the
polynomial by Newton's method (what projection and rendering need). k₁ > 0 is barrel
distortion (measured positions pulled towards the centre). f is the focal length in pixels.
All functions are pure JAX, jit/vmap-able and differentiable in every geometry parameter.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

NEWTON_STEPS = 6  # vector → pixel: |k₁|ρ² ≲ 0.1 converges to ≲ 1e-12 px in 4 steps


class CameraGeometry(eqx.Module):
    """Pinhole camera with radial distortion (module docstring).

    Attributes:
        width, height: image size [px] (static: shapes).
        focal_px: focal length [px] (focal length / pixel pitch).
        cx, cy: principal point [px, project convention]; default the image centre
            ((width − 1)/2, (height − 1)/2).
        k1, k2: radial coefficients of the measured → ideal polynomial (module docstring).
    """

    width: int = eqx.field(static=True)
    height: int = eqx.field(static=True)
    focal_px: Float[Array, ""]
    cx: Float[Array, ""]
    cy: Float[Array, ""]
    k1: Float[Array, ""]
    k2: Float[Array, ""]

    def __init__(
        self,
        width: int,
        height: int,
        focal_px: ArrayLike,
        cx: ArrayLike | None = None,
        cy: ArrayLike | None = None,
        k1: ArrayLike = 0.0,
        k2: ArrayLike = 0.0,
    ):
        if int(width) != width or int(height) != height or width < 1 or height < 1:
            raise ValueError(f"width and height must be positive integers, got {width} x {height}")
        self.width, self.height = int(width), int(height)
        self.focal_px = jnp.asarray(focal_px, jnp.float64)
        self.cx = jnp.asarray((width - 1) / 2 if cx is None else cx, jnp.float64)
        self.cy = jnp.asarray((height - 1) / 2 if cy is None else cy, jnp.float64)
        self.k1 = jnp.asarray(k1, jnp.float64)
        self.k2 = jnp.asarray(k2, jnp.float64)

    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float, **kwargs) -> CameraGeometry:
        """Geometry whose horizontal field of view (edge to edge of the ``width`` pixels,
        undistorted) is ``fov_deg``: f = (width/2) / tan(fov/2)."""
        if not 0 < fov_deg < 180:
            raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg}")
        return cls(width, height, width / 2 / math.tan(math.radians(fov_deg) / 2), **kwargs)

    @property
    def fov_deg(self) -> Float[Array, ""]:
        """Horizontal field of view [deg], pinhole (distortion not included)."""
        return jnp.degrees(2 * jnp.arctan(self.width / 2 / self.focal_px))

    @property
    def diagonal_fov_deg(self) -> Float[Array, ""]:
        """Angle [deg] between the rays of two opposite image corners (pinhole)."""
        return jnp.degrees(2 * jnp.arctan(math.hypot(self.width, self.height) / 2 / self.focal_px))


def _radial(g: CameraGeometry, rho2: Array) -> Array:
    return 1 + g.k1 * rho2 + g.k2 * rho2 * rho2


def pixel_to_vector(g: CameraGeometry, xy: Float[ArrayLike, "... 2"]) -> Float[Array, "... 3"]:
    """Tracker-frame unit vectors of measured pixel positions ``(..., 2)`` = (x, y)."""
    xy = jnp.asarray(xy, jnp.float64)
    ud = (xy[..., 0] - g.cx) / g.focal_px
    vd = (xy[..., 1] - g.cy) / g.focal_px
    s = _radial(g, ud * ud + vd * vd)
    t = jnp.stack([ud * s, vd * s, jnp.ones_like(ud)], axis=-1)
    return t / jnp.linalg.norm(t, axis=-1, keepdims=True)


def vector_to_pixel(
    g: CameraGeometry, vectors: Float[ArrayLike, "... 3"]
) -> tuple[Float[Array, "... 2"], Bool[Array, "..."]]:
    """Measured pixel positions (x, y) of tracker-frame vectors and whether each is in front
    of the camera (z > 0; positions of the others are meaningless but finite).

    Inverts u = u_d·s(ρ_d²) radially: with ρ_u = |(u, v)| solve ρ_d·s(ρ_d²) = ρ_u by Newton
    (``NEWTON_STEPS`` steps from ρ_d = ρ_u).
    """
    t = jnp.asarray(vectors, jnp.float64)
    front = t[..., 2] > 1e-9
    z = jnp.where(front, t[..., 2], 1.0)
    u, v = t[..., 0] / z, t[..., 1] / z
    rho_u = jnp.sqrt(u * u + v * v)
    rho = rho_u
    for _ in range(NEWTON_STEPS):
        r2 = rho * rho
        f = rho * _radial(g, r2) - rho_u
        df = 1 + 3 * g.k1 * r2 + 5 * g.k2 * r2 * r2
        rho = rho - f / df
    scale = jnp.where(rho_u > 0, rho / jnp.where(rho_u > 0, rho_u, 1.0), 1.0)
    x = g.cx + g.focal_px * u * scale
    y = g.cy + g.focal_px * v * scale
    return jnp.stack([x, y], axis=-1), front


def project(
    g: CameraGeometry, attitude: Float[ArrayLike, "3 3"], catalog_vectors: Float[ArrayLike, "n 3"]
) -> tuple[Array, Array]:
    """Pixel positions ``(n, 2)`` of catalogue unit vectors seen at ``attitude`` and whether
    each falls in front of the camera and inside the image (centres within the pixel area)."""
    t = jnp.asarray(catalog_vectors, jnp.float64) @ jnp.asarray(attitude, jnp.float64).T
    xy, front = vector_to_pixel(g, t)
    inside = (
        front
        & (xy[..., 0] >= -0.5)
        & (xy[..., 0] <= g.width - 0.5)
        & (xy[..., 1] >= -0.5)
        & (xy[..., 1] <= g.height - 0.5)
    )
    return xy, inside


__all__ = ["CameraGeometry", "pixel_to_vector", "project", "vector_to_pixel"]
