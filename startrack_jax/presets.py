"""Thesis presets (application layer): the §5.4.2 Monte Carlo setup and curves by name.

``thesis_setup`` loads and merges Hipparcos-2 and builds the observation index and the
identification database of the thesis' runs; ``named_curves`` maps the configs' curve names to
``ObservationCurves``. The library (``observe``, ``montecarlo``, ``starid``) takes these as
arguments and never imports this module.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from . import observe as ob
from .catalog import StarTable, load_hipparcos2, merge_close_stars
from .montecarlo import MonteCarloSetup
from .observation_curves import ObservationCurves, default_curves
from .scoring import identification_rows
from .sensor.curves import default_image_curves
from .starid.config import PyramidConfig
from .starid.pairs import build_database
from .starid.pyramid import identify


def named_curves(name: str) -> ObservationCurves:
    """Curves by source, for configs: ``"analytic"`` (``analytic_curves()``, the default) or
    ``"image"`` (measured on rendered STAR-1000 frames, computed once per process:
    ``sensor.curves.default_image_curves()``)."""
    if name == "analytic":
        return default_curves()
    if name == "image":
        return default_image_curves()
    raise ValueError(f"unknown curve source {name!r}; known: 'analytic', 'image'")


@functools.lru_cache(maxsize=4)
def _merged_hipparcos2(radius_deg: float) -> StarTable:
    return merge_close_stars(load_hipparcos2(), radius_deg)[0]


def thesis_setup(
    order: str = "position",
    pyramid: PyramidConfig | None = None,
    false_star_rate: float = 0.0,
    *,
    observation_limit: float = 7.0,
    identification_limit: float = 5.0,
    fov_deg: float = 25.457,
    resolution: int = 128,
    m_offset: float = -0.42,
    tolerance_arcsec: float = 170.0,
    min_sep_deg: float = 1.06295,
    size_ratio: float = 1.5,
    merge_radius_deg: float = 0.05,
    false_stars: ob.FalseStars | None = None,
    block: int = 100,
    curves: str = "analytic",
    centroid_noise_scale: float = 1.0,
    identifier: Callable[..., Any] = identify,
) -> MonteCarloSetup:
    """The §5.4.2 configuration: merged Hipparcos-2 (PROC_CAT, 0.05°), observation catalogue
    V ≤ 7.0, identification catalogue V ≤ 5.0 (a subset), 25.457° square FOV, 128 px,
    m_offset −0.42, δθ = 170″ (``tolerance_arcsec`` replaces the pyramid's), min_sep 1.06295°,
    k-vector size ratio 1.5.

    Args:
        order: observed list sorted by "position" (Tables 5.3–5.5) or "magnitude" (5.6–5.9).
        pyramid: identifier switches (default ``PyramidConfig.v01()``, Table 5.3).
        false_star_rate: mean false stars per scene (``FalseStars`` defaults otherwise; the
            thesis ran none, §5.4.11.3); ``false_stars`` gives the full model instead.
        curves: observation curves by name (``named_curves``: "analytic", or "image"
            for the curves measured on rendered STAR-1000 frames).
        centroid_noise_scale: factor on the curves' centroid σ only (not detection, not the
            magnitude noise); 1 keeps them as they are. The Tables 5.3–5.9 configs set the
            value calibrated on Table 5.3's mean attitude error (issue 12 item 4).
        identifier: as ``MonteCarloSetup.identifier``.
    """
    pyramid = PyramidConfig.v01() if pyramid is None else pyramid
    pyramid = dataclasses.replace(pyramid, tolerance_arcsec=float(tolerance_arcsec))
    merged = _merged_hipparcos2(float(merge_radius_deg))
    v = merged.magnitude("V")
    observed = merged.select(np.flatnonzero(v <= observation_limit))
    ident = merged.select(np.flatnonzero(v <= identification_limit))
    fs = false_stars if false_stars is not None else ob.FalseStars(rate=float(false_star_rate))
    cfg = ob.ObservationConfig(
        fov_deg=fov_deg,
        resolution=resolution,
        m_offset=m_offset,
        order=order,
        false_stars=fs,
        curves=named_curves(curves).with_centroid_scale(float(centroid_noise_scale)),
    )
    colours = (("B", "V"), ("V", "I"))
    index = ob.build_sky_index(observed, cfg, colours=colours)
    database = build_database(
        ident, fov_deg, min_sep_deg=min_sep_deg, size_ratio=size_ratio, neighbours=observed
    )
    if tuple(database.colour_bands) != colours:
        raise ValueError(f"database colours {database.colour_bands} differ from {colours}")
    id_map = identification_rows(observed.ids, database.ids)
    label = (
        f"thesis §5.4.2: merged HIP2 V<={observation_limit:g} observed, "
        f"V<={identification_limit:g} identified, order={order}, curves={curves}"
        + (f", centroid σ ×{centroid_noise_scale:g}" if centroid_noise_scale != 1.0 else "")
    )
    return MonteCarloSetup(
        index, cfg, database, pyramid, id_map, block=block, label=label, identifier=identifier
    )
