"""Solving real frames (thesis Fig. 2.1 on real images): read, extract, identify, verify,
refine; ``Solution`` with WCS. See ``solver`` for the steps.

    from startrack_jax.solve import read_image, solver_databases, solve_image
    frame = read_image("frame.png")
    dbs = solver_databases(frame.pixels.shape, fov_deg=11.4, epoch=2019.6)
    sol = solve_image(frame.pixels, dbs, saturation=frame.saturation)
"""

from __future__ import annotations

import math

from .database import SolverDatabase, build_solver_database, load_solver_database
from .extraction import ExtractedStars, extract_real_stars
from .image_io import FrameData, ImageError, read_image
from .solution import Solution, sky_angles
from .solver import SolverConfig, solve_image, solve_stars

FOV_HINT_TOLERANCE = 0.05  # a --fov hint is trusted to ±5 %
BAND_RATIO = 1.3  # --fov-range is searched in bands of at most this FOV ratio


def fov_bands(
    fov_deg: float | None = None, fov_range_deg: tuple[float, float] | None = None
) -> list[tuple[float, float]]:
    """FOV bands [deg] to search: one of ±``FOV_HINT_TOLERANCE`` around a hint, or the range
    cut into geometric bands of ratio ≤ ``BAND_RATIO`` (the hint's band first)."""
    if (fov_deg is None) == (fov_range_deg is None):
        raise ValueError("give exactly one of fov_deg and fov_range_deg")
    if fov_deg is not None:
        if not (isinstance(fov_deg, (int, float)) and 0 < fov_deg < 120):
            raise ValueError(f"fov_deg must be in (0, 120), got {fov_deg!r}")
        return [(fov_deg / (1 + FOV_HINT_TOLERANCE), fov_deg * (1 + FOV_HINT_TOLERANCE))]
    lo, hi = fov_range_deg
    if not (0 < lo < hi < 120):
        raise ValueError(f"fov range must satisfy 0 < LO < HI < 120, got {lo}, {hi}")
    n = max(1, math.ceil(math.log(hi / lo) / math.log(BAND_RATIO)))
    r = (hi / lo) ** (1 / n)
    return [(lo * r**i, lo * r ** (i + 1)) for i in range(n)]


def solver_databases(
    shape: tuple[int, int],
    *,
    fov_deg: float | None = None,
    fov_range_deg: tuple[float, float] | None = None,
    epoch: float,
    cache_dir=None,
    catalog_path: str | None = None,
) -> list[SolverDatabase]:
    """The cached databases for a frame of ``shape`` (rows, cols) and a FOV hint or range."""
    h, w = shape
    return [
        load_solver_database(lo, hi, h / w, epoch, cache_dir=cache_dir, catalog_path=catalog_path)
        for lo, hi in fov_bands(fov_deg, fov_range_deg)
    ]


__all__ = [
    "ExtractedStars",
    "FrameData",
    "ImageError",
    "Solution",
    "SolverConfig",
    "SolverDatabase",
    "build_solver_database",
    "extract_real_stars",
    "fov_bands",
    "load_solver_database",
    "read_image",
    "sky_angles",
    "solve_image",
    "solve_stars",
    "solver_databases",
]
